"""+135 degrees (issue 5): SISN4's rolled crossing (sisn4.toml DEV 8) through the daemon stack over MuJoCo.

Experiment 2's last condition: a 45-degree descent onto a vertical pipe. The scenario is written to tmp_path
(Experiment 2's last two segments, shortened), not shipped. MoSe must pick OM 2 and, from the bend-angle
neuron, SISN4 in SISN0's place; SISN4 rolls the front foot onto the vertical pipe, brings the hind foot over
it, turns the robot 180 degrees and hands back to LoCo, which climbs on. On a level pipe onto a 135-degree
overhang (exp1-plus135) SISN4 takes its overhang branch instead (tests/test_transitions_plus.py); here the
rolled seat's load on M2 must keep it on its own keyframes.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import pytest

from tests.sim_trials import one_trial

pytestmark = pytest.mark.skipif(importlib.util.find_spec("mujoco") is None, reason="needs mujoco")

DESCENT_ONTO_VERTICAL = """
name = "descent-onto-vertical"
description = "exp2-pipeline's +135: a 45-degree descent onto a vertical pipe, climbed 1.1 m"
[pipe]
outer_diameter_mm = 168.3
[[segment]]
length_mm = 1500.0
pitch_deg = -45.0
[[segment]]
length_mm = 1500.0
bend_deg = 135.0
joint = "bevel"
[start]
at_mm = 500.0
[goal]
at_mm = 2600.0   # both feet 1.1 m up the vertical pipe: LoCo has climbed on
time_limit_s = 300.0
[randomize]
start_mm = 30.0
ir_noise_mm = 2.0
magnet_force_scale = [0.9, 1.1]
friction_scale = [0.8, 1.2]
"""


@pytest.fixture(scope="module")
def onto_vertical(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    path = tmp_path_factory.mktemp("plus135") / "descent-onto-vertical.toml"
    path.write_text(DESCENT_ONTO_VERTICAL)
    return one_trial(Path(path))


def test_sisn4_carries_the_robot_from_a_descent_onto_a_vertical_pipe(onto_vertical: dict[str, Any]) -> None:
    trial = onto_vertical
    assert [(t["om"], t["success"]) for t in trial["transitions"]] == [(2, True)], trial["failure"]
    assert trial["transitions"][0]["last_state"].startswith("sisn4."), trial["transitions"]
    assert trial["success"], trial["failure"]


def test_a_foot_is_attached_at_every_tick_of_the_rolled_crossing(onto_vertical: dict[str, Any]) -> None:
    trial = onto_vertical
    assert trial["min_attached_feet"] >= 1 and trial["no_foot_ticks"] == 0, trial["first_no_foot"]
    assert trial["interlock_refusals"] == 0
