"""Autonomous flange crossing (issue 5, SISN3) through the daemon stack over the MuJoCo world."""

from __future__ import annotations

import importlib.util
from typing import Any

import pytest

from tests.sim_trials import one_trial

pytestmark = pytest.mark.skipif(importlib.util.find_spec("mujoco") is None, reason="needs mujoco")


@pytest.fixture(scope="module")
def trial() -> dict[str, Any]:
    return one_trial("exp1-flange")


def test_the_robot_crosses_the_flange_and_reaches_the_goal(trial: dict[str, Any]) -> None:
    assert trial["success"], trial["failure"]


def test_one_foot_is_attached_at_every_tick_of_the_crossing(trial: dict[str, Any]) -> None:
    assert trial["min_attached_feet"] >= 1


def test_the_controller_never_asks_to_drop_the_last_foot(trial: dict[str, Any]) -> None:
    assert trial["interlock_refusals"] == 0


def test_mose_sees_the_flange_and_sisn3_hands_back_to_crawling(trial: dict[str, Any]) -> None:
    assert [(t["om"], t["success"]) for t in trial["transitions"]] == [(5, True)]


def test_the_crossing_is_no_slower_than_the_papers_66_s(trial: dict[str, Any]) -> None:
    (t,) = trial["transitions"]
    assert t["duration_s"] <= 66.0
    assert t["distance_mm"] > 300.0  # the rear foot ends beyond the flange, not stepped in place
