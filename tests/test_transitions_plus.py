"""Autonomous concave-corner transitions (issue 5, SISN1 / SISN0) through the daemon stack over MuJoCo.

exp1-plus45 runs with the shipped weights and settings: MoSe must tell the +45 bevel from a flange (OM 3,
not OM 5) by itself, from the filtered frontal IRs, and SISN1 must carry the robot across. exp1-plus90:
MoSe picks OM 2 and SISN0 climbs onto the wall (sisn0.toml DEV 7b). exp1-plus135 (an overhang) is not
crossed yet: its test is a strict xfail that names the gap.
"""

from __future__ import annotations

import importlib.util
from typing import Any

import pytest

from avisd.config import Config
from avisd.simrun import SimOptions, run_trials, sim_config
from tests.conftest import run

pytestmark = pytest.mark.skipif(importlib.util.find_spec("mujoco") is None, reason="needs mujoco")


@pytest.fixture(scope="module")
def plus45() -> dict[str, Any]:
    from hal.sim import load_scenario

    opts = SimOptions(scenario=load_scenario("exp1-plus45"), scenario_name="exp1-plus45", trials=1, seed=0)
    result = run(run_trials(sim_config(Config()), opts))
    return dict(result["trials"][0])


def test_the_robot_climbs_onto_the_45_degree_pipe_and_reaches_the_goal(plus45: dict[str, Any]) -> None:
    assert plus45["success"], plus45["reason"]


def test_one_foot_is_attached_at_every_tick_of_the_plus45_crossing(plus45: dict[str, Any]) -> None:
    assert plus45["min_attached_feet"] >= 1


def test_the_controller_never_asks_to_drop_the_last_foot_at_plus45(plus45: dict[str, Any]) -> None:
    assert plus45["interlock_refusals"] == 0


def test_mose_picks_sisn1_and_it_hands_back_to_crawling(plus45: dict[str, Any]) -> None:
    assert [(t["om"], t["success"]) for t in plus45["transitions"]] == [(3, True)]


def test_the_plus45_crossing_is_no_slower_than_the_papers_87_s(plus45: dict[str, Any]) -> None:
    (t,) = plus45["transitions"]
    assert t["duration_s"] <= 87.0
    assert t["distance_mm"] > 300.0  # the rear foot ends on the rising pipe, not stepped in place


def _one_trial(name: str) -> dict[str, Any]:
    from hal.sim import load_scenario

    opts = SimOptions(scenario=load_scenario(name), scenario_name=name, trials=1, seed=0)
    result = run(run_trials(sim_config(Config()), opts))
    return dict(result["trials"][0])


@pytest.fixture(scope="module")
def plus90() -> dict[str, Any]:
    return _one_trial("exp1-plus90")


def test_the_robot_climbs_onto_the_90_degree_wall_and_reaches_the_goal(plus90: dict[str, Any]) -> None:
    assert plus90["success"], plus90["failure"]


def test_one_foot_is_attached_at_every_tick_of_the_plus90_crossing(plus90: dict[str, Any]) -> None:
    assert plus90["min_attached_feet"] >= 1


def test_the_controller_never_asks_to_drop_the_last_foot_at_plus90(plus90: dict[str, Any]) -> None:
    assert plus90["interlock_refusals"] == 0


def test_mose_picks_sisn0_at_plus90_and_it_hands_back_to_crawling(plus90: dict[str, Any]) -> None:
    assert [(t["om"], t["success"]) for t in plus90["transitions"]] == [(2, True)]


def test_the_plus90_crossing_is_no_slower_than_the_papers_87_s(plus90: dict[str, Any]) -> None:
    (t,) = plus90["transitions"]
    assert t["duration_s"] <= 87.0
    assert t["distance_mm"] > 500.0  # the rear foot ends on the wall, not stepped in place


@pytest.mark.xfail(
    strict=True, reason="SISN0's keyframes assume a wall: the toe-down reach hits a 135 deg overhang"
)
def test_the_robot_crosses_the_135_degree_overhang_and_reaches_the_goal() -> None:
    trial = _one_trial("exp1-plus135")
    assert trial["success"], trial["failure"]
