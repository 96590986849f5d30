"""The interlock: properties over random commands (hypothesis) and the named interventions."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from avisd.interlock import Limits, attached, guard, guard_magnets
from hal.settings import DEFAULT_JOINTS

NAMES = ("M0", "M1", "M2", "M3", "M4", "M5")
LIMITS = Limits(
    np.array([DEFAULT_JOINTS[n].min_rad for n in NAMES]),
    np.array([DEFAULT_JOINTS[n].max_rad for n in NAMES]),
    max_step_rad=0.05,
)
HOME = np.array([DEFAULT_JOINTS[n].home_rad for n in NAMES])

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
finite = st.floats(-10.0, 10.0)
pair = st.tuples(st.booleans(), st.booleans())


def within_limits_vec() -> st.SearchStrategy[np.ndarray]:
    return st.tuples(
        *[st.floats(float(lo), float(hi)) for lo, hi in zip(LIMITS.min_rad, LIMITS.max_rad, strict=True)]
    ).map(np.array)


@settings(max_examples=300)
@given(goal=st.lists(finite, min_size=6, max_size=6), last=within_limits_vec())
def test_output_always_within_limits(goal: list[float], last: np.ndarray) -> None:
    g = guard(
        LIMITS,
        np.array(goal),
        (True, True),
        present_rad=last,
        last_goal_rad=last,
        magnet_on=(True, True),
        steel=(True, True),
    )
    assert np.all(g.goal_rad >= LIMITS.min_rad - 1e-12)
    assert np.all(g.goal_rad <= LIMITS.max_rad + 1e-12)


@settings(max_examples=300)
@given(goal=st.lists(finite, min_size=6, max_size=6), last=within_limits_vec())
def test_output_moves_at_most_max_step_per_tick(goal: list[float], last: np.ndarray) -> None:
    g = guard(
        LIMITS,
        np.array(goal),
        (True, True),
        present_rad=last,
        last_goal_rad=last,
        magnet_on=(True, True),
        steel=(True, True),
    )
    assert np.all(np.abs(g.goal_rad - last) <= LIMITS.max_step_rad + 1e-12)


@settings(max_examples=300)
@given(
    goal=st.lists(floats, min_size=6, max_size=6),
    present=within_limits_vec(),
    proposed=pair,
    now=pair,
    steel=pair,
)
def test_output_is_always_finite_and_nonfinite_holds_present(
    goal: list[float],
    present: np.ndarray,
    proposed: tuple[bool, bool],
    now: tuple[bool, bool],
    steel: tuple[bool, bool],
) -> None:
    g = guard(
        LIMITS,
        np.array(goal),
        proposed,
        present_rad=present,
        last_goal_rad=present,
        magnet_on=now,
        steel=steel,
    )
    assert np.all(np.isfinite(g.goal_rad))
    if not np.all(np.isfinite(goal)):
        assert g.fault is not None
        np.testing.assert_array_equal(g.goal_rad, present)
        assert g.magnet_on == now


@settings(max_examples=500)
@given(proposed=pair, now=pair, steel=pair)
def test_never_both_feet_detached_when_one_was_attached(
    proposed: tuple[bool, bool], now: tuple[bool, bool], steel: tuple[bool, bool]
) -> None:
    out, _ = guard_magnets(proposed, now, steel)
    if any(attached(now, steel)):
        assert any(attached(out, steel))


@settings(max_examples=500)
@given(proposed=pair, now=pair, steel=pair)
def test_a_command_keeping_a_foot_attached_passes_unchanged(
    proposed: tuple[bool, bool], now: tuple[bool, bool], steel: tuple[bool, bool]
) -> None:
    out, refused = guard_magnets(proposed, now, steel)
    if any(attached(proposed, steel)) or not any(attached(now, steel)):
        assert out == proposed and refused == ()


@settings(max_examples=200)
@given(goal=st.lists(finite, min_size=6, max_size=6), last=within_limits_vec())
def test_the_interlock_never_mutates_its_inputs(goal: list[float], last: np.ndarray) -> None:
    arr = np.array(goal)
    before_goal, before_last = arr.copy(), last.copy()
    guard(
        LIMITS,
        arr,
        (True, False),
        present_rad=last,
        last_goal_rad=last,
        magnet_on=(True, True),
        steel=(True, True),
    )
    np.testing.assert_array_equal(arr, before_goal)
    np.testing.assert_array_equal(last, before_last)


def test_refuses_releasing_the_last_attached_foot() -> None:
    out, refused = guard_magnets((False, False), (True, False), (True, True))
    assert out == (True, False)
    assert refused == ("refuse.last_foot",)


def test_refuses_swapping_to_a_foot_that_is_not_on_steel() -> None:
    # Hind magnet on but no steel under it: releasing the front would leave nothing attached.
    out, refused = guard_magnets((False, True), (True, False), (True, False))
    assert out == (True, True)
    assert refused == ("refuse.last_foot",)


def test_releasing_one_of_two_attached_feet_passes() -> None:
    assert guard_magnets((True, False), (True, True), (True, True)) == ((True, False), ())


def test_forced_release_may_leave_no_foot() -> None:
    assert guard_magnets((False, False), (True, False), (True, True), allow_no_foot=True) == (
        (False, False),
        (),
    )


def test_attached_without_steel_requirement() -> None:
    assert attached((True, False), (False, False), require_steel=False) == (True, False)


def test_clamp_and_rate_interventions_are_named() -> None:
    goal = HOME.copy()
    goal[2] = 5.0  # M2 beyond its 2.25 rad limit
    g = guard(
        LIMITS,
        goal,
        (True, True),
        present_rad=HOME,
        last_goal_rad=HOME,
        magnet_on=(True, True),
        steel=(True, True),
    )
    assert g.interventions == ("clamp.M2", "rate.M2")
    assert g.goal_rad[2] == HOME[2] + 0.05


def test_nan_goal_holds_present_and_faults() -> None:
    goal = HOME.copy()
    goal[4] = np.nan
    present = HOME + 0.01
    g = guard(
        LIMITS,
        goal,
        (False, False),
        present_rad=present,
        last_goal_rad=HOME,
        magnet_on=(True, True),
        steel=(True, True),
    )
    assert g.fault is not None and "M4" in g.fault
    assert g.interventions == ("refuse.nonfinite.M4",)
    np.testing.assert_array_equal(g.goal_rad, present)
    assert g.magnet_on == (True, True)


def test_wrong_shape_goal_is_refused() -> None:
    g = guard(
        LIMITS,
        np.zeros(5),
        (True, True),
        present_rad=HOME,
        last_goal_rad=HOME,
        magnet_on=(True, True),
        steel=(True, True),
    )
    assert g.fault is not None
    np.testing.assert_array_equal(g.goal_rad, HOME)


def test_goal_adopted_outside_limits_moves_toward_them_at_the_rate_limit() -> None:
    last = HOME.copy()
    last[2] = 2.5  # adopted beyond M2's max of 2.25
    g = guard(
        LIMITS,
        last,
        (True, True),
        present_rad=last,
        last_goal_rad=last,
        magnet_on=(True, True),
        steel=(True, True),
    )
    assert g.goal_rad[2] == 2.45
