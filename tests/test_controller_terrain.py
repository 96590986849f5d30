"""LoCo's pipe model (controller/terrain.py) and the pitched IK it drives (controller/loco.ik_pose).

Rules: pure geometry, no simulation; the gentle-bend crossings that use them are in
test_transitions_gentle.py.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller import load_params
from controller.loco import fk, ik, ik_pose
from controller.terrain import fit, landing_arc, point, relative_pose, swing_point

P = load_params()
S = P.settings
OFF = P.loco.offsets


@settings(max_examples=200, deadline=None)
@given(st.floats(0.22, 0.38), st.floats(-0.05, 0.05), st.floats(-0.3, 0.3).filter(lambda p: abs(p) > 1e-6))
def test_ik_pose_puts_the_front_sole_at_the_pose_asked_for(d, dz, pitch):
    q = ik_pose(d, dz, pitch, S.link1_m, S.link2_m, S.ankle_m, OFF)
    x, z, p = fk(*q, S.link1_m, S.link2_m, S.ankle_m, OFF)
    assert (x, z, p) == pytest.approx((d, dz, pitch), abs=1e-9)


def test_ik_pose_without_pitch_is_the_parallel_ik_exactly():
    assert ik_pose(0.3, 0.01, 0.0, S.link1_m, S.link2_m, S.ankle_m, OFF) == ik(
        0.3, 0.01, S.link1_m, S.link2_m, S.ankle_m, OFF
    )


def test_relative_pose_on_a_straight_pipe_is_the_spacing():
    assert relative_pose(-0.1, 0.2, 0.0) == pytest.approx((0.3, 0.0, 0.0))
    assert relative_pose(0.05, 0.35, 0.2) == pytest.approx((0.3, 0.0, 0.0))  # both past the bend


def test_relative_pose_across_a_bend_pitches_and_lifts_the_front():
    theta = math.radians(10.0)
    x, z, p = relative_pose(-0.2, 0.1, theta)
    assert p == pytest.approx(theta)
    assert z == pytest.approx(0.1 * math.sin(theta))
    assert x == pytest.approx(0.2 + 0.1 * math.cos(theta))


@settings(max_examples=200, deadline=None)
@given(
    st.floats(0.06, 0.4) | st.floats(-0.4, -0.06),
    st.floats(-0.3, -0.01),
    st.floats(0.01, 0.3),
)
def test_fit_recovers_the_bend_a_seated_pose_came_from(theta, a_hind, a_front):
    x, z, p = relative_pose(a_hind, a_front, theta)
    bend = fit(x, z, p, S.terrain_min_pitch_rad)
    assert bend is not None
    assert bend == pytest.approx((theta, a_hind, a_front), abs=1e-9)


def test_fit_sees_no_bend_in_a_pose_too_level_or_one_no_bend_between_the_feet_explains():
    assert fit(0.3, 0.001, 0.01, S.terrain_min_pitch_rad) is None  # level: a straight pipe
    assert fit(0.3, -0.01, 0.17, S.terrain_min_pitch_rad) is None  # pitched up yet lower: no bend ahead
    assert fit(0.05, 0.05, 0.17, S.terrain_min_pitch_rad) is None  # the bend would lie behind the hind


@pytest.mark.parametrize(
    ("a_land", "prefer_past", "expected"),
    [(0.2, True, 0.2), (-0.2, True, -0.2), (0.01, True, 0.06), (-0.01, True, 0.06), (0.01, False, -0.06)],
)
def test_a_landing_within_the_clearance_of_the_bend_is_moved_clear(a_land, prefer_past, expected):
    assert landing_arc(a_land, 0.06, prefer_past) == pytest.approx(expected)


CAP_HALF_M = 0.06  # the simulated foot cap's half-length (hal.sim foot_length_m 0.12): its ends hit first


def _ends_clearance_m(x: float, z: float, p: float, theta: float, half_m: float) -> float:
    """How far the lower of the two ends of a sole at (x, z, pitch), half_m from its centre, stands above the
    ground of a concave bend at x = 0 (max(0, x) tan(theta)); negative: inside a pipe."""
    ends = [(x + k * half_m * math.cos(p), z + k * half_m * math.sin(p)) for k in (-1.0, 1.0)]
    return min(ez - max(0.0, ex) * math.tan(theta) for ex, ez in ends)


@settings(max_examples=300, deadline=None)
@given(st.floats(0.05, 0.7), st.floats(-0.1, 0.1), st.floats(0.03, 0.1))
def test_a_swinging_foot_clears_a_concave_bend_with_both_ends(theta, a, reach):
    x, z, p = swing_point(a, theta, reach)
    assert _ends_clearance_m(x, z, p, theta, reach) >= -1e-9
    assert 0.0 <= p <= theta


@given(st.floats(0.05, 0.7), st.floats(0.03, 0.1))
def test_the_swing_pose_is_the_seated_one_where_the_foot_is_clear_of_the_bend(theta, reach):
    for a in (-reach - 0.02, -reach, reach, reach + 0.02):
        assert swing_point(a, theta, reach) == pytest.approx(point(a, theta), abs=1e-9)
    assert swing_point(-0.01, -theta, reach) == point(-0.01, -theta)  # a convex bend: nothing to run into
    assert swing_point(-0.01, theta, 0.0) == point(-0.01, theta)  # off


def test_a_flat_front_foot_5_cm_before_a_33_degree_corner_would_dig_its_cap_into_the_new_pipe():
    """Why the swing needs it (+33 seed 1, recorded): the seated pose moved forward puts the cap's end into
    the rising pipe, the swing pose does not."""
    theta, a_hind = math.radians(33.0), -0.30
    worst_flat = worst_swing = 1.0
    for i in range(61):
        a_front = -0.065 + i * 0.13 / 60
        fx, fz, fp = relative_pose(a_hind, a_front, theta)
        sx, sz, sp = relative_pose(a_hind, a_front, theta, S.terrain_swing_reach_m)
        worst_flat = min(worst_flat, _ends_clearance_m(a_hind + fx, fz, fp, theta, CAP_HALF_M))
        worst_swing = min(worst_swing, _ends_clearance_m(a_hind + sx, sz, sp, theta, CAP_HALF_M))
    assert worst_flat < -0.005  # 5 mm and more into the pipe
    assert worst_swing >= -1e-9
