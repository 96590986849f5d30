"""LoCo's pipe model primed from the frontal IRs (issue 5: gentle concave bends, +10..+33 deg, are LoCo's).

The low bend-angle neuron reads the slope through the points where IR0 (forward) and IR2 (45 deg down) meet
the pipe ahead; while IR2 meets the new pipe, LoCo's one-bend model (controller/terrain.py) takes the bend
before the front foot steps onto it, and MoSe leaves that bend to LoCo. Readings are built from the
geometry of a bend ahead of the front sole, not copied from a run.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import controller as c
from controller.core import _terrain_track, bend_low_deg, clear_m, corner_ahead_m, prime_clear_m, stretch_m
from controller.loco import vrn
from controller.settings import ControllerSettings
from controller.terrain import Terrain

P = c.load_params()
S = P.settings


def readings(theta_deg: float, corner_m: float) -> tuple[float, float]:
    """(IR0, IR2) in mm with the front sole on the first segment and a bend rising at theta corner_m ahead
    of its centre (the sole plane is z = 0; IR0 and IR2 start on the module mose_ir0_ahead_m ahead)."""
    tan = math.tan(math.radians(theta_deg))
    x0, c_mm = S.mose_ir0_ahead_m * 1000.0, corner_m * 1000.0
    h0, h2 = S.mose_ir0_height_mm, S.mose_ir0_height_mm - S.mose_ir2_below_ir0_mm
    r0 = c_mm + h0 / tan - x0  # IR0 meets z = (x - c) tan(theta) at height h0
    t = (h2 - (x0 - c_mm) * tan) / (1.0 + tan)  # IR2 runs (x0 + t, h2 - t)
    if x0 + t <= c_mm:
        t = h2  # it meets the first segment
    return r0, t * math.sqrt(2.0)


@given(st.floats(8.0, 60.0), st.floats(0.03, 0.12))
def test_the_low_bend_neuron_reads_the_slope_and_the_corner_both_rays_meet(
    theta: float, corner_m: float
) -> None:
    r0, r2 = readings(theta, corner_m)
    if r0 <= 0.0:
        return  # the module would be inside the rising pipe
    if r2 >= (S.mose_ir0_height_mm - S.mose_ir2_below_ir0_mm) * math.sqrt(2.0) - 1e-9:
        return  # IR2 still meets the first segment: the pair reads no bend
    bend = bend_low_deg(r0, r2, S.mose_none_mm, S.mose_ir2_below_ir0_mm)
    assert bend == pytest.approx(theta, abs=1e-6)
    assert corner_ahead_m(r2, bend, S) == pytest.approx(corner_m, abs=1e-9)


def test_the_low_bend_neuron_reads_0_when_either_ray_sees_nothing() -> None:
    none = S.mose_none_mm
    assert bend_low_deg(none, 20.0, none, S.mose_ir2_below_ir0_mm) == 0.0  # a straight pipe: IR0 sees nothing
    assert bend_low_deg(80.0, none, none, S.mose_ir2_below_ir0_mm) == 0.0


def _run(
    ir0_mm: float, ir2_mm: float, ticks: int = 40, state: c.State | None = None, params: c.Params = P
) -> tuple[c.State, c.Trace]:
    """Double support at home with the frontal IRs as given (IR1 sees nothing), the sole IRs touching."""
    st_ = state if state is not None else c.initial_state(params, np.array(params.joint_home))
    o = c.Obs(
        ir_mm=np.array([ir0_mm, S.mose_none_mm, ir2_mm, 4.0, 4.0, 4.0, 4.0]),
        steel=np.array([1.0, 1.0]),
        roll_rad=0.0,
        joint_rad=np.array(P.joint_home),
        magnet_on=(True, True),
    )
    trace = None
    for _ in range(ticks):
        st_, _, trace = c.step(params, st_, o)
    assert trace is not None
    return st_, trace


@pytest.mark.parametrize(
    ("theta", "corner_m"), [(10.0, 0.05), (15.0, 0.06), (20.0, 0.06), (30.0, 0.06), (33.0, 0.06)]
)
def test_a_gentle_bend_ahead_primes_locos_pipe_model_where_it_is(theta: float, corner_m: float) -> None:
    n = S.terrain_prime_persist_ticks
    before, _ = _run(*readings(theta, corner_m), ticks=n - 1)
    assert not before.terrain.primed  # the reading must persist
    first, trace = _run(*readings(theta, corner_m), ticks=1, state=before)
    assert trace["mose.bend_low_deg"] == pytest.approx(theta, abs=1e-6)
    t = first.terrain
    assert t.primed and math.degrees(t.theta) == pytest.approx(theta, abs=1e-6)
    assert t.a_front == pytest.approx(
        -corner_m, abs=1e-6
    )  # the front sole centre is that far before the bend
    later, _ = _run(*readings(theta, corner_m), state=first)
    assert later.terrain.primed and later.terrain.theta == t.theta  # held while both feet stay before it
    assert later.om == 1  # no transition: MoSe leaves it to LoCo


@pytest.mark.parametrize(("theta", "corner_m", "primed"), [(10.0, 0.035, True), (10.0, 0.028, False)])
def test_a_shallow_bend_is_primed_nearer_its_corner(theta: float, corner_m: float, primed: bool) -> None:
    # +10: the toe pads may stand 2.5 mm up the new pipe (terrain_prime_toe_rise_mm), so the front sole
    # centre may be 31 mm before the corner, not 45 (a 45 mm clearance missed the prime at +10, session 15).
    assert prime_clear_m(S, theta) == pytest.approx(0.045 - 0.0025 / math.tan(math.radians(theta)))
    st_, _ = _run(*readings(theta, corner_m))
    assert st_.terrain.primed == primed
    fixed = c.load_params(replace(S, terrain_prime_toe_rise_mm=0.0))
    with_clearance_only, _ = _run(*readings(theta, corner_m), params=fixed)
    assert not with_clearance_only.terrain.primed


def test_the_prime_clearance_stays_whole_on_steeper_bends() -> None:
    full = S.terrain_prime_front_clear_m
    assert prime_clear_m(S, 30.0) > prime_clear_m(S, 20.0) > prime_clear_m(S, 10.0)
    assert prime_clear_m(S, 30.0) >= full - 0.005  # at +30, 5 mm past the corner is 2.9 mm up
    assert prime_clear_m(replace(S, terrain_prime_toe_rise_mm=0.0), 10.0) == full


def test_no_prime_within_moses_refractory_time_after_a_transition() -> None:
    start = replace(c.initial_state(P, np.array(P.joint_home)), refractory=S.mose_refractory_ticks)
    during, _ = _run(*readings(20.0, 0.06), ticks=S.mose_refractory_ticks - 1, state=start)
    assert not during.terrain.primed
    after, _ = _run(*readings(20.0, 0.06), ticks=S.terrain_prime_persist_ticks + 1, state=during)
    assert after.terrain.primed


@pytest.mark.parametrize(
    ("theta", "corner_m", "why"),
    [
        (45.0, 0.08, "a +45 bevel is SISN1's"),
        (5.0, 0.08, "below the priming window"),
        (20.0, 0.15, "IR2 still meets the first segment"),
        (20.0, 0.03, "the front sole already reaches the bend"),
    ],
)
def test_no_prime_outside_its_window(theta: float, corner_m: float, why: str) -> None:
    st_, _ = _run(*readings(theta, corner_m))
    assert not st_.terrain.primed, why
    assert st_.terrain.theta == 0.0, why


def test_a_straight_pipe_primes_nothing() -> None:
    st_, _ = _run(S.mose_none_mm, 33.0)
    assert st_.terrain == c.initial_state(P, np.array(P.joint_home)).terrain


def test_mose_leaves_a_gentle_bend_to_loco_and_a_45_degree_bevel_to_sisn1() -> None:
    # +30 readings near the bend meet OM 3's rule (IR0 <= 75, IR2 <= 30.5), as a +45 bevel's do; MoSe fires
    # on the +45 one only, and leaves the +30 one to LoCo, primed or not.
    n = S.mose_persist_ticks + 10
    for theta, corner_m, om in ((30.0, 0.04, 1), (30.0, 0.06, 1), (45.0, 0.08, 3)):
        r0, r2 = readings(theta, corner_m)
        assert r0 <= S.om3_ir0_max_mm and r2 <= S.om3_ir2_max_mm
        assert _run(r0, r2, ticks=n)[0].om == om, (theta, corner_m)
    primed, _ = _run(*readings(30.0, 0.06))
    assert primed.terrain.primed
    assert _run(*readings(30.0, 0.04), ticks=n, state=primed)[0].om == 1


@pytest.mark.parametrize(("spacing_min_m", "past"), [(0.18, True), (0.22, False)])
def test_the_hind_foot_lands_past_the_corner_when_the_spacing_allows_it(
    spacing_min_m: float, past: bool
) -> None:
    # The front foot is 0.25 m up a +34 deg pipe and the hind lifts off: its landing at the contracted
    # spacing falls within terrain_clear_m of the bend, so it moves forward past the bend (a spacing of
    # 0.19 m), or back before it when that is under terrain_spacing_min_m. Before it, on a +34 bend, the
    # step needs M1 past its limit and M2 stalls (README, "Transitions").
    s = replace(S, terrain_spacing_min_m=spacing_min_m)
    speed = 0.15
    d_c = P.loco.d0_m + S.stride_gain_m * min(vrn(1.0, speed), vrn(-1.0, speed))
    a_front = 0.25
    assert abs(a_front - d_c) < S.terrain_clear_m  # the unmoved landing is within the clear zone
    t = Terrain(theta=math.radians(34.0), a_hind=-0.10, a_front=a_front)
    home = np.array(P.joint_home)
    out, _ = _terrain_track(
        s, P.loco, t, home, home, d_c, speed, (False, True), (False, True), seated=False, hind_loose=True
    )
    assert (out.dx_goal < 0.0) == past  # a negative spacing offset lands the hind foot farther forward


def test_landings_keep_farther_clear_of_steeper_bends() -> None:
    # The clearance is terrain_clear_m up to terrain_clear_steep_from_deg, terrain_clear_steep_m from
    # terrain_clear_steep_full_deg, and grows in between, whichever way the bend turns.
    lo, hi = S.terrain_clear_steep_from_deg, S.terrain_clear_steep_full_deg
    assert lo < hi and S.terrain_clear_m < S.terrain_clear_steep_m
    degs = np.linspace(0.0, 60.0, 241)
    c = [clear_m(S, math.radians(d)) for d in degs]
    assert all(b >= a for a, b in itertools.pairwise(c))
    assert clear_m(S, math.radians(lo)) == pytest.approx(S.terrain_clear_m)
    assert clear_m(S, math.radians(hi)) == pytest.approx(S.terrain_clear_steep_m)
    assert S.terrain_clear_m < clear_m(S, math.radians((lo + hi) / 2)) < S.terrain_clear_steep_m
    assert clear_m(S, math.radians(-45.0)) == clear_m(S, math.radians(45.0))
    assert clear_m(S, 0.0) == S.terrain_clear_m  # gentle bends and straight pipes: unchanged


def test_the_feet_may_stretch_farther_apart_only_on_steep_concave_bends() -> None:
    # (spacing offset, spacing) limits: a straight pipe's up to terrain_clear_steep_from_deg and on convex
    # bends, the steep ones from terrain_clear_steep_full_deg, growing in between like the clearance.
    flat = (S.terrain_dx_max_m, S.terrain_spacing_max_m)
    steep = (S.terrain_dx_max_steep_m, S.terrain_spacing_max_steep_m)
    assert flat[0] < steep[0] and flat[1] < steep[1]
    lo, hi = S.terrain_clear_steep_from_deg, S.terrain_clear_steep_full_deg
    for deg in (0.0, 10.0, 30.0, lo, -45.0, -90.0):
        assert stretch_m(S, math.radians(deg)) == pytest.approx(flat)
    for deg in (hi, 36.0, 45.0):
        assert stretch_m(S, math.radians(deg)) == pytest.approx(steep)
    mid = stretch_m(S, math.radians((lo + hi) / 2))
    assert flat[0] < mid[0] < steep[0] and flat[1] < mid[1] < steep[1]


def test_a_steep_limit_below_the_straight_one_is_refused_by_its_key() -> None:
    with pytest.raises(ValueError, match="terrain_spacing_max_steep_m"):
        ControllerSettings(terrain_spacing_max_steep_m=0.3).validate()
    with pytest.raises(ValueError, match="terrain_dx_max_steep_m"):
        ControllerSettings(terrain_dx_max_steep_m=0.02).validate()
