"""LoCo building blocks: CPG period/amplitude, VRN product, IK/FK round trip, magnet overlap."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from controller import load_params
from controller.loco import cpg_amplitude, cpg_step, cpg_weights, fk, ik, magnets, vrn

P = load_params()
S = P.settings
OFF = P.loco.offsets


def test_cpg_period_is_two_pi_over_phi():
    w11, w12 = cpg_weights(1.01, 150.0)
    o1, o2 = P.loco.cpg_amp, 0.0
    ups = []
    prev = o1
    for t in range(1200):
        o1, o2 = cpg_step(o1, o2, w11, w12)
        if prev < 0.0 <= o1:
            ups.append(t)
        prev = o1
    periods = np.diff(ups)
    assert abs(periods.mean() - 150.0) < 1.5


def test_cpg_amplitude_is_the_so2_limit_cycle_radius():
    amp = cpg_amplitude(1.01, 150.0)
    assert 0.19 < amp < 0.21  # neural.md 2.1: radius 0.2017 at alpha 1.01
    w11, w12 = cpg_weights(1.01, 150.0)
    o1, o2 = amp, 0.0
    peak = 0.0
    for _ in range(600):
        o1, o2 = cpg_step(o1, o2, w11, w12)
        peak = max(peak, abs(o1))
    assert abs(peak - amp) < 0.005


def test_cpg_second_output_leads_the_first():
    w11, w12 = cpg_weights(1.01, 150.0)
    o1, o2 = P.loco.cpg_amp, 0.0
    for _ in range(40):
        n1, n2 = cpg_step(o1, o2, w11, w12)
        assert (n1 - o1) * n2 >= -1e-9  # o2 has the sign of d o1/dt
        o1, o2 = n1, n2


def test_vrn_matches_the_product_for_a_unit_pattern():
    for y in (0.05, 0.1, 0.15, 0.2, 0.3):
        assert abs(vrn(1.0, y) - y) < 0.02 * max(1.0, y / 0.1)
        assert abs(vrn(-1.0, y) + y) < 0.02 * max(1.0, y / 0.1)


def test_vrn_is_zero_without_speed():
    for x in (-1.0, -0.3, 0.0, 0.5, 1.0):
        assert abs(vrn(x, 0.0)) < 1e-12


@settings(max_examples=200, deadline=None)
@given(d=st.floats(0.18, 0.40), dz=st.floats(-0.04, 0.04))
def test_ik_then_fk_round_trips(d, dz):
    m1, m2, m4 = ik(d, dz, S.link1_m, S.link2_m, S.ankle_m, OFF)
    x, z, pitch = fk(m1, m2, m4, S.link1_m, S.link2_m, S.ankle_m, OFF)
    assert math.isclose(x, d, abs_tol=1e-9)
    assert math.isclose(z, dz, abs_tol=1e-9)
    assert math.isclose(pitch, 0.0, abs_tol=1e-9)


def test_home_posture_is_the_loco_neutral():
    m1, m2, m4 = ik(P.loco.d0_m, 0.0, S.link1_m, S.link2_m, S.ankle_m, OFF)
    assert np.allclose((m1, m2, m4), (-0.9, 1.54, -0.85), atol=1e-9)


@given(o2n=st.floats(-1.2, 1.2), eps=st.floats(0.02, 0.9))
def test_magnet_pattern_never_releases_both_feet(o2n, eps):
    assert any(magnets(o2n, eps))


def test_magnet_pattern_holds_both_around_each_switch():
    assert magnets(0.0, 0.2) == (True, True)
    assert magnets(0.5, 0.2) == (False, True)  # extension: the front swings
    assert magnets(-0.5, 0.2) == (True, False)  # contraction: the hind is dragged
