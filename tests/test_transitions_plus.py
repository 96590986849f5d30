"""Autonomous concave-corner transitions (issue 5, SISN1 / SISN0) through the daemon stack over MuJoCo.

exp1-plus45 runs with the shipped weights and settings: MoSe must tell the +45 bevel from a flange (OM 3,
not OM 5) by itself, from the filtered frontal IRs, and SISN1 must carry the robot across.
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
