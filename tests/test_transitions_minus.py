"""Autonomous convex corners (issue 5, SISN2) through the daemon stack over the MuJoCo world.

The shipped -45 degree corner, a late start at -10 (session 15), and a vertical drop (-90, the steep end of
SISN2's claimed range); the variants are exp1-minus45 with another bend_deg, built with hal.sim.with_bend, not
shipped. Before session 12 the hind foot's search
stopped short of the vertical pipe (stuck in sisn2.s12, holding); with only the search target raised, the
front foot's tuck (s18) dragged its toe on the level pipe and stalled M2 (sisn2.toml's header).
"""

from __future__ import annotations

import importlib.util
from typing import Any

import pytest

from tests.sim_trials import bend_variant, one_trial

pytestmark = pytest.mark.skipif(importlib.util.find_spec("mujoco") is None, reason="needs mujoco")


@pytest.fixture(scope="module")
def trial() -> dict[str, Any]:
    return one_trial("exp1-minus45")


def test_the_robot_crosses_the_minus45_corner_and_reaches_the_goal(trial: dict[str, Any]) -> None:
    assert trial["success"], trial["failure"]


def test_one_foot_is_attached_at_every_tick_of_the_descent(trial: dict[str, Any]) -> None:
    assert trial["min_attached_feet"] >= 1


def test_the_controller_never_asks_to_drop_the_last_foot(trial: dict[str, Any]) -> None:
    assert trial["interlock_refusals"] == 0


def test_mose_sees_the_drop_and_sisn2_hands_back_to_crawling(trial: dict[str, Any]) -> None:
    assert [(t["om"], t["success"]) for t in trial["transitions"]] == [(4, True)]


def test_the_transition_is_no_slower_than_the_papers_87_s(trial: dict[str, Any]) -> None:
    (t,) = trial["transitions"]
    assert t["duration_s"] <= 87.0
    assert t["distance_mm"] > 300.0  # both feet end on the descending pipe, past the corner


def test_sisn2_carries_the_robot_down_a_vertical_drop() -> None:
    trial = one_trial(bend_variant("exp1-minus45", -90.0), seed=0)
    assert trial["success"], trial["failure"]
    assert [(t["om"], t["success"]) for t in trial["transitions"]] == [(4, True)]
    assert trial["min_attached_feet"] >= 1 and trial["interlock_refusals"] == 0
    assert trial["transitions"][0]["duration_s"] <= 87.0


def test_a_late_start_at_minus10_steps_the_front_foot_back_farther_and_keeps_a_foot_attached() -> None:
    # Seed 1, trial 0 (as `avisd sim exp1-minus45 --bend-deg -10 --seed 1`): MoSe sees the shallow drop only
    # after a swing carried the front foot past the corner; its landing waited ~36 ticks for IND0 steel, so
    # SISN2 runs its late-start [[branch]] (sisn2.toml). With the SISN's own 0.221 m step back the front foot
    # stood 54 mm before the corner and peeled in s12, a tick with no foot attached (session 14).
    trial = one_trial(bend_variant("exp1-minus45", -10.0), seed=1)
    assert trial["success"], trial["failure"]
    assert [(t["om"], t["success"]) for t in trial["transitions"]] == [(4, True)]
    assert trial["no_foot_ticks"] == 0, trial["first_no_foot"]
    assert trial["min_attached_feet"] >= 1 and trial["interlock_refusals"] == 0
