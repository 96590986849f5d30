"""Gentle bends that MoSe leaves to LoCo (issue 5): LoCo's pipe model and touch-down reflexes carry the robot.

A -5 degree bevel (exp1-minus45 with bend_deg -5, built with hal.sim.with_bend, not shipped) reads as a
straight pipe to MoSe, so no SISN runs: the front foot lands past the crest lower than LoCo's
straight-pipe pose puts it, and before the terrain adoption (ControllerSettings terrain_*) the touch-down
press ran M1/M2 into Overload there (0 of 10 trials, seed 0). The draw below is one that failed.

Gentle concave bends, +10 to +30 degrees (exp1-plus45 with another bend_deg): the low bend-angle neuron
(IR0 and IR2) primes LoCo's pipe model before the front foot reaches the bend, and MoSe leaves it to LoCo.
Before, the front foot landed bridging a +15 bend and M2 overloaded pressing it, and from +20 MoSe started
SISN1, whose reach is pitched for 45 degrees (M1 overload in its search, 0 of 3 at +20 and +30). A +5 bend,
below the prime, is crawled as a straight pipe: LoCo's current relief (ControllerSettings loco_relief_*)
keeps the chain from springing a foot off at a release.
"""

from __future__ import annotations

import importlib.util
from typing import Any

import pytest

from tests.sim_trials import bend_variant, one_trial

pytestmark = pytest.mark.skipif(importlib.util.find_spec("mujoco") is None, reason="needs mujoco")


def _assert_loco_crossed_with_a_foot_always_attached(trial: dict[str, Any]) -> None:
    assert trial["success"], trial["failure"]
    assert trial["transitions"] == []  # no SISN ran: LoCo crossed it
    assert trial["no_foot_ticks"] == 0, trial["first_no_foot"]
    assert trial["min_attached_feet"] >= 1 and trial["interlock_refusals"] == 0


@pytest.fixture(scope="module")
def minus5() -> dict[str, Any]:
    return one_trial(bend_variant("exp1-minus45", -5.0), seed=0)


def test_loco_crawls_over_a_5_degree_crest_by_itself(minus5: dict[str, Any]) -> None:
    assert minus5["success"], minus5["failure"]
    assert minus5["transitions"] == []  # no SISN ran: LoCo crossed it


def test_the_5_degree_crest_is_crossed_with_a_foot_attached_at_every_tick(minus5: dict[str, Any]) -> None:
    assert minus5["min_attached_feet"] >= 1
    assert minus5["interlock_refusals"] == 0


@pytest.mark.parametrize("bend", [20.0, 30.0])
def test_loco_crosses_a_gentle_concave_bend_it_was_primed_with(bend: float) -> None:
    trial = one_trial(bend_variant("exp1-plus45", bend), seed=0)
    assert trial["success"], trial["failure"]
    assert trial["transitions"] == []  # no SISN ran: LoCo crossed it
    assert trial["min_attached_feet"] >= 1 and trial["interlock_refusals"] == 0


def test_a_5_degree_concave_bend_is_crawled_with_a_foot_attached_at_every_tick() -> None:
    # Below the prime (7.5 deg) LoCo crawls a +5 bend as a straight pipe; in double support across it M2
    # strained at 4.4 A against the two magnets, and the front release sprang the chain off the hind seat
    # (this draw, seed 0 trial 0, had ticks with no foot attached before the current relief).
    _assert_loco_crossed_with_a_foot_always_attached(one_trial(bend_variant("exp1-plus45", 5.0), seed=0))


def test_a_front_foot_swinging_from_just_before_a_33_degree_corner_clears_it() -> None:
    # The front foot, primed, stood 5..6 cm before the corner; lifted flat, its cap's end ran into the rising
    # pipe, M2 stalled, the toe dragged and the pull pried the hind sole off (this draw, seed 1 trial 1: 3
    # ticks with no foot attached, at 83.9 s, before the front swing followed terrain.swing_point).
    trial = one_trial(bend_variant("exp1-plus45", 33.0), seed=1, trial=1)
    _assert_loco_crossed_with_a_foot_always_attached(trial)


def test_the_feet_straddle_a_35_degree_corner_stretched_enough_for_the_hind_to_cross() -> None:
    # Straddling a steep concave corner with the spacing offset capped at 6 cm and the spacing at 0.40 m, the
    # front foot got no farther than about 25 cm past it and the hind no nearer than 14 cm before it; the
    # hind's crossing then left M1 on its limit and its landing short, bridging the corner (recorded at +33
    # seed 0 trial 7). This draw, +35 seed 0 trial 1, ended in an M2 overload. With the steep limits
    # (ControllerSettings terrain_*_steep_m) the front stands 31..34 cm past the corner (+33, 8 trials) and
    # the hind crosses from 7..9 cm before it.
    trial = one_trial(bend_variant("exp1-plus45", 35.0), seed=0, trial=1)
    _assert_loco_crossed_with_a_foot_always_attached(trial)
