"""The convex conditions of the paper's Experiment 2 pipeline (issue 5, SISN2), each on a pipe of its own.

exp2-pipeline meets its -45 bevel coming off a 45-degree incline (the hind foot lands on a level pipe, where
the second 180-degree turn has the whole body's roll moment on it) and then a -45 long-radius elbow (a falling
arc a flat sole cannot seat on). The whole pipeline takes ~25 s of wall time per trial, so each condition runs
here on a pipe built for the test (one trial through the daemon stack, ~3 s each).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import pytest

from tests.sim_trials import one_trial

pytestmark = pytest.mark.skipif(importlib.util.find_spec("mujoco") is None, reason="needs mujoco")

_HEAD = """
[pipe]
outer_diameter_mm = 168.3

[start]
at_mm = 500.0

[goal]
at_mm = 2100.0
time_limit_s = 600.0

[randomize]
start_mm = 30.0
ir_noise_mm = 2.0
magnet_force_scale = [0.9, 1.1]
friction_scale = [0.8, 1.2]
"""

INCLINE_TO_LEVEL = f"""
name = "test-incline-minus45"
description = "45-degree incline, then a -45 bevel onto a level pipe (exp2-pipeline's second bevel)"
{_HEAD}
[[segment]]
length_mm = 1500.0
pitch_deg = 45.0

[[segment]]
length_mm = 1500.0
bend_deg = -45.0
joint = "bevel"
"""

ELBOW = f"""
name = "test-elbow-minus45"
description = "level pipe, then a -45 long-radius elbow onto a descending pipe (exp2-pipeline's elbow)"
{_HEAD}
[[segment]]
length_mm = 1500.0
pitch_deg = 0.0

[[segment]]
length_mm = 1500.0
bend_deg = -45.0
joint = "elbow"
bend_radius_mm = 229.0
"""


def _trial(path: Path, text: str) -> dict[str, Any]:
    path.write_text(text)
    return one_trial(path)


@pytest.fixture(scope="module")
def incline(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return _trial(tmp_path_factory.mktemp("pipe") / "incline-minus45.toml", INCLINE_TO_LEVEL)


@pytest.fixture(scope="module")
def elbow(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return _trial(tmp_path_factory.mktemp("pipe") / "elbow-minus45.toml", ELBOW)


def test_the_robot_crosses_a_minus45_bevel_from_an_incline_onto_a_level_pipe(incline: dict[str, Any]) -> None:
    assert incline["success"], incline["failure"]
    assert [(t["om"], t["success"]) for t in incline["transitions"]] == [(4, True)]


def test_one_foot_is_attached_at_every_tick_off_the_incline(incline: dict[str, Any]) -> None:
    assert incline["min_attached_feet"] >= 1
    assert incline["interlock_refusals"] == 0


def test_the_bevel_off_the_incline_is_no_slower_than_the_papers_87_s(incline: dict[str, Any]) -> None:
    (t,) = incline["transitions"]
    assert t["duration_s"] <= 87.0


def test_the_robot_crosses_a_minus45_elbow(elbow: dict[str, Any]) -> None:
    assert elbow["success"], elbow["failure"]
    assert [(t["om"], t["success"]) for t in elbow["transitions"]] == [(4, True)]


def test_one_foot_is_attached_at_every_tick_over_the_elbow(elbow: dict[str, Any]) -> None:
    assert elbow["min_attached_feet"] >= 1
    assert elbow["interlock_refusals"] == 0


def test_the_elbow_is_no_slower_than_the_papers_87_s(elbow: dict[str, Any]) -> None:
    (t,) = elbow["transitions"]
    assert t["duration_s"] <= 87.0
