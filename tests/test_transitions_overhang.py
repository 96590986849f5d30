"""LoCo under an overhang (issue 5, session 20) through the daemon stack over MuJoCo: `straight-overhang`.

A pipe pitched at 135 degrees: the robot crawls up its underside, as it must after exp1-plus135's bend.
Gravity pulls each landed foot off the pipe instead of settling it, so the inductive sensor reports steel
(within 4 mm) over a sole that does not bear on the pipe. The overhang neuron (the stance ankle's current)
enables the seat press, which presses such a foot on before the other foot lets go, and the fold, which
crawls 0.1 m tighter so the hind foot alone holds the robot at each front release. Without the seat press
the robot falls at its first front landing; with both it crawls on with a foot attached at every tick
(tests/test_controller_overhang.py has the neurons' rules).
"""

from __future__ import annotations

import dataclasses
import importlib.util
from typing import Any

import pytest

from avisd.config import Config
from avisd.simrun import sim_config
from tests.sim_trials import one_trial

pytestmark = pytest.mark.skipif(importlib.util.find_spec("mujoco") is None, reason="needs mujoco")


@pytest.fixture(scope="module")
def under() -> dict[str, Any]:
    return one_trial("straight-overhang")


@pytest.fixture(scope="module")
def unseated() -> dict[str, Any]:
    cfg = sim_config(Config())
    cfg = dataclasses.replace(cfg, controller=dataclasses.replace(cfg.controller, terrain_seat_m=0.0))
    return one_trial("straight-overhang", config=cfg)


def test_loco_crawls_up_a_45_degree_overhang_with_a_foot_held_at_every_tick(under: dict[str, Any]) -> None:
    assert under["success"], under["failure"]
    assert under["distance_mm"] >= 650.0
    assert under["min_attached_feet"] >= 1 and under["no_foot_ticks"] == 0, under["first_no_foot"]
    assert under["interlock_refusals"] == 0 and under["transitions"] == []


def test_without_the_seat_press_the_robot_falls_at_its_first_steps(unseated: dict[str, Any]) -> None:
    assert not unseated["success"]
    assert unseated["outcome"] == "fell" and unseated["sim_time_s"] < 15.0, unseated["failure"]
