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
from controller.terrain import fit, landing_arc, relative_pose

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
