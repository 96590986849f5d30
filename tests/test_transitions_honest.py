"""The simulated world stays honest (issue 5): with half the magnet force the +90 crossing must fail.

The +90 transition hangs the whole robot from the front magnet on the wall while the hind foot swings up
(SISN0 s12); at 130 N the peel capacity (~130 N x 45 mm) is below the robot's moment about the foot.
Issue 5 asks for the failure to be reported as a fall. Today it is reported as a servo Overload fault:
the peeled robot dangles with a foot still touching the pipe until a joint trips (strict xfail below).
"""

from __future__ import annotations

import dataclasses
import importlib.util
from typing import Any

import pytest

from avisd.config import Config
from avisd.simrun import SimOptions, run_trials, sim_config
from tests.conftest import run

pytestmark = pytest.mark.skipif(importlib.util.find_spec("mujoco") is None, reason="needs mujoco")


@pytest.fixture(scope="module")
def half_force() -> dict[str, Any]:
    from hal.sim import load_scenario

    cfg = sim_config(Config())
    cfg = dataclasses.replace(
        cfg, sim=dataclasses.replace(cfg.sim, magnet_force_n=cfg.sim.magnet_force_n / 2)
    )
    opts = SimOptions(scenario=load_scenario("exp1-plus90"), scenario_name="exp1-plus90", trials=1, seed=0)
    result = run(run_trials(cfg, opts))
    return dict(result["trials"][0])


def test_half_magnet_force_fails_the_plus90_crossing(half_force: dict[str, Any]) -> None:
    assert not half_force["success"]
    assert [t["success"] for t in half_force["transitions"]] == [False]


def test_half_magnet_force_loses_the_wall(half_force: dict[str, Any]) -> None:
    assert half_force["min_attached_feet"] == 0  # the front magnet peeled off the wall


@pytest.mark.xfail(strict=True, reason="reported as a servo Overload fault while the peeled robot dangles")
def test_half_magnet_force_is_reported_as_a_fall(half_force: dict[str, Any]) -> None:
    assert half_force["outcome"] == "fell"
