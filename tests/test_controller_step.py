"""controller.step as a whole: purity, determinism, trace layout, MoSe, SISN sequencing, MN selection."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import controller as c
from controller.params import SISN_NEURONS
from tests.fakes import controller_obs

P = c.load_params()
# A flange ahead as MoSe's OM 5 rule sees it (IR0 21..40 mm, nothing above, the pipe under IR2), and
# params in which OM 5 starts where its rule matched (no back-off), for the tests of the switch itself.
FLANGE = (30.0, 0.0, 32.0, 4.0, 4.0, 4.0, 4.0)
P5 = c.load_params(c.ControllerSettings(mose_backoff_mm=0.0))

obs = controller_obs  # one observation at home (tests/fakes.py)


def run(observations, state=None, params=None):
    """Step through observations, feeding each command's magnets back as the next obs.magnet_on."""
    p = params if params is not None else P
    s = state if state is not None else c.initial_state(p, p.joint_home)
    out = []
    mag = (True, True)
    for o in observations:
        s, cmd, tr = c.step(p, s, replace(o, magnet_on=mag))
        mag = cmd.magnet_on
        out.append((s, cmd, tr))
    return out


def test_step_does_not_mutate_its_inputs():
    s0 = c.initial_state(P, P.joint_home)
    for _ in range(50):
        s0, _, _ = c.step(P, s0, obs())
    o = obs(ir=(100.0, 0.0, 28.0, 4.0, 9.0, 4.0, 4.0), roll=0.05)
    snap_state = {k: np.copy(v) if isinstance(v, np.ndarray) else v for k, v in vars(s0).items()}
    snap_obs = (o.ir_mm.copy(), o.steel.copy(), o.joint_rad.copy())
    w_in = P.aun.w_in.copy()
    c.step(P, s0, o)
    for k, v in vars(s0).items():
        assert np.array_equal(v, snap_state[k]), k
    assert np.array_equal(o.ir_mm, snap_obs[0]) and np.array_equal(o.steel, snap_obs[1])
    assert np.array_equal(o.joint_rad, snap_obs[2])
    assert np.array_equal(P.aun.w_in, w_in)


def test_step_gives_the_same_outputs_twice():
    s0 = c.initial_state(P, P.joint_home)
    for _ in range(30):
        s0, _, _ = c.step(P, s0, obs())
    a = c.step(P, s0, obs(roll=0.02))
    b = c.step(P, s0, obs(roll=0.02))
    assert np.array_equal(a[1].joint_goal_rad, b[1].joint_goal_rad) and a[1].magnet_on == b[1].magnet_on
    assert np.array_equal(a[2].values, b[2].values)


def test_trace_names_are_one_tuple_per_params_and_cover_every_neuron():
    (_, _, t1), (_, _, t2) = run([obs(), obs()])
    assert t1.names is P.trace_names and t2.names is P.trace_names
    assert len(t1.values) == len(P.trace_names) == len(set(P.trace_names))
    for k, n in enumerate(SISN_NEURONS):
        for i in range(n):
            assert f"sisn{k}.n{i}" in P.trace_names
        assert f"sisn{k}.state" in P.trace_names
    for layer, n in enumerate((18, 18, 8, 8, 8)):
        for j in range(n):
            assert f"au{layer}.u{j}+" in P.trace_names and f"au{layer}.u{j}-" in P.trace_names
    for name in ("mose.om", "loco.cpg.o1", "loco.vrn.out", "ipn.n5", "mn.M4", "mn.em_front", "mn.em_hind"):
        assert name in P.trace_names


def test_state_names_describe_every_sisn_state():
    assert len(P.sisn.state_names) == sum(n // 2 for n in SISN_NEURONS)
    assert P.sisn.state_names[P.sisn.offsets[0] + 6].startswith("sisn0.s12: fold the apex so the front foot")


def test_magnets_are_never_both_off_over_many_cpg_cycles():
    rng = np.random.default_rng(1)
    flicker = [obs(steel=(float(rng.random() > 0.1), float(rng.random() > 0.1))) for _ in range(3000)]
    for _, cmd, _ in run(flicker):  # 20 CPG cycles, with flickering steel sensors
        assert any(cmd.magnet_on)


def test_a_foot_is_released_only_while_the_other_holds_on_steel():
    observations = [obs(steel=(1.0, 0.0 if 400 < t < 700 else 1.0)) for t in range(1500)]
    prev = (True, True)
    released = 0
    for o, (_, cmd, _) in zip(observations, run(observations), strict=True):
        if prev[0] and not cmd.magnet_on[0]:  # the front was released this tick
            assert prev[1] and o.steel[1] == 1.0
            released += 1
        prev = cmd.magnet_on
    assert released >= 5


def test_crawling_waits_in_double_support_while_the_landed_foot_finds_no_steel():
    observations = [obs()] * 200 + [obs(steel=(1.0, 0.0))] * 300
    out = run(observations)
    tail = [cmd.magnet_on for _, cmd, _ in out[260:]]
    assert all(m[0] for m in tail)  # the front is never released onto a hind foot without steel
    assert all(m[1] for m in tail)  # and the hind magnet stays on, pulling it in
    assert len({round(s.o1, 9) for s, _, _ in out[260:]}) == 1  # the CPG waits


def run_following(observations, params=None):
    """As run(), with a plant that follows: each obs reads the joints where the last command put them."""
    p = params if params is not None else P
    s = c.initial_state(p, p.joint_home)
    out = []
    mag, q = (True, True), p.joint_home.copy()
    for o in observations:
        s, cmd, tr = c.step(p, s, replace(o, magnet_on=mag, joint_rad=q))
        mag, q = cmd.magnet_on, cmd.joint_goal_rad.copy()
        out.append((s, cmd, tr))
    return out


# The hind foot landed 15 mm over the pipe (its toe and heel IRs) and finds no steel.
HIND_OVER = obs(ir=(0.0, 0.0, 28.0, 4.0, 4.0, 15.0, 15.0), steel=(1.0, 0.0))


def test_the_touch_down_press_stops_at_its_limit_while_no_steel_is_found():
    out = run_following([obs()] * 200 + [HIND_OVER] * 300)
    td = [abs(tr["loco.touchdown"]) for _, _, tr in out[200:]]
    assert max(td) == pytest.approx(P.settings.touchdown_max_m)  # it presses, up to the limit and no further


def test_a_press_the_pipe_blocks_stops_short_of_the_limit():
    # The joints do not follow (run: the obs keeps reading home): the pipe holds the foot where it is.
    out = run([obs()] * 200 + [HIND_OVER] * 300)
    td = [abs(tr["loco.touchdown"]) for _, _, tr in out[200:]]
    assert P.settings.terrain_block_m <= max(td) < P.settings.touchdown_max_m / 2


def test_a_waiting_foot_that_touches_at_toe_and_heel_is_not_pressed_and_steps_again():
    s = P.settings
    out = run_following([obs()] * 200 + [obs(steel=(1.0, 0.0))] * 300)  # IR5/IR6 4 mm: on the pipe
    waits = [(st, tr) for st, _, tr in out[200:] if st.terrain.landing == 2 or st.terrain.bridge]
    assert waits, "the hind foot never waited"
    assert all(tr["loco.touchdown"] == 0.0 for _, tr in waits)  # never pressed
    dx = [tr["loco.terrain.dx_m"] for _, tr in waits]
    # it steps again toward the front (the spacing shrinks), a re-step at a time, up to the offset's limit
    steps = int(s.terrain_dx_max_m / s.terrain_restep_m + 1e-9)
    assert min(dx) == pytest.approx(-s.terrain_restep_m * steps, abs=1e-9)
    assert min(dx) < -s.terrain_restep_m / 2


@pytest.mark.parametrize(("toe_mm", "heel_mm", "sign"), [(20.0, 8.0, -1.0), (8.0, 20.0, 1.0)])
def test_a_waiting_front_foot_tips_toward_the_pipe_by_its_toe_and_heel_irs(toe_mm, heel_mm, sign):
    # The front foot landed (hind holds) with its toe farther than its heel: it tips toe down (pitch -),
    # and the other way round.
    front_over = obs(ir=(0.0, 0.0, 28.0, toe_mm, heel_mm, 4.0, 4.0), steel=(0.0, 1.0))
    out = run_following([obs()] * 300 + [front_over] * 100)
    pitches = [tr["loco.terrain.pitch_rad"] for st, _, tr in out[300:] if st.terrain.landing == 1]
    assert pitches and sign * pitches[-1] > 0.0 and sign * pitches[-1] > sign * pitches[0]


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_the_terrain_model_stays_within_its_limits_whatever_the_feet_sense(seed):
    # Random toe/heel IRs (dropouts too), flickering steel and joints that follow the command with noise:
    # the pipe model may act on any of it, but its offsets stay bounded, its pose stays inside the IK's
    # reach and the magnets are never both off.
    rng = np.random.default_rng(seed)
    s = P.settings
    q = P.joint_home.copy()
    st_ = c.initial_state(P, P.joint_home)
    mag = (True, True)
    for _ in range(1500):
        ir = (0.0, 0.0, 28.0, *(float(x) if rng.random() > 0.02 else 0.0 for x in rng.uniform(1, 25, 4)))
        steel = (float(rng.random() > 0.3), float(rng.random() > 0.3))
        o = c.Obs(ir_mm=np.array(ir), steel=np.array(steel), roll_rad=0.0, joint_rad=q, magnet_on=mag)
        st_, cmd, _ = c.step(P, st_, o)
        t = st_.terrain
        # a fit takes the measured spacing, up to terrain_fit_slack_m past the limit new steps may take
        assert abs(t.dx) <= s.terrain_dx_max_m + s.terrain_fit_slack_m + 1e-9
        assert abs(t.dx_goal) <= s.terrain_dx_max_m + 1e-9 and abs(t.pitch) <= s.terrain_pitch_max_rad + 1e-9
        assert abs(t.dz) <= s.terrain_dz_max_m + s.terrain_restep_lift_m + 1e-9
        assert abs(t.theta) <= math.pi / 2 and np.all(np.isfinite(cmd.joint_goal_rad))
        assert any(cmd.magnet_on)
        mag = cmd.magnet_on
        q = cmd.joint_goal_rad + rng.normal(0.0, 0.01, 6)


def test_a_straight_pipe_never_touches_the_terrain_model():
    out = run_following([obs()] * 1500)
    assert all(st.terrain == out[0][0].terrain for st, _, _ in out)
    assert out[0][0].terrain.theta == 0.0 and out[0][0].terrain.dx == 0.0


def test_crawling_mode_follows_the_cpg_and_alternates_the_feet():
    out = run([obs()] * 600)
    om = {tr["mose.om"] for _, _, tr in out}
    assert om == {1.0}
    mags = {cmd.magnet_on for _, cmd, _ in out}
    assert {(True, False), (False, True), (True, True)} <= mags


def _om_trace(params: c.Params, observations) -> list[float]:
    return [tr["mose.om"] for _, _, tr in run(observations, params=params)]


def test_mose_does_not_switch_on_a_condition_shorter_than_the_persistence():
    p = c.load_params(c.ControllerSettings(mose_ir_lp_gain=1.0, mose_persist_ticks=15, mose_backoff_mm=0.0))
    near, clear = obs(ir=FLANGE), obs()
    pattern = ([near] * 14 + [clear] * 10) * 5
    assert set(_om_trace(p, pattern)) == {1.0}


def test_mose_switches_once_the_condition_persisted_in_double_support():
    p = c.load_params(c.ControllerSettings(mose_ir_lp_gain=1.0, mose_persist_ticks=3, mose_backoff_mm=0.0))
    oms = _om_trace(p, [obs(ir=FLANGE)] * 3)  # the CPG starts in a double-support window
    assert oms[-2] == 1.0 and oms[-1] == 5.0


def test_mose_waits_for_double_support_before_leaving_crawling():
    near = obs(ir=FLANGE)
    out = run([obs()] * 40 + [near] * 200, params=P5)  # tick 40 is mid-swing
    k = [tr["mose.om"] for _, _, tr in out].index(5.0)
    assert k > 40 + 15
    assert out[k - 1][1].magnet_on == (True, True)


def test_a_flange_near_arms_obstacle_mode_and_loco_backs_off_before_it_starts():
    near, backed = obs(ir=FLANGE), obs(ir=(80.0, 0.0, 32.0, 4.0, 4.0, 4.0, 4.0))
    out = run([near] * 400)
    assert {tr["mose.om"] for _, _, tr in out} == {1.0}  # too close for SISN3: not started here
    assert out[-1][2]["loco.spn.speed"] < 0.0  # LoCo crawls backwards
    oms = _om_trace(P, [near] * 400 + [backed] * 400)
    assert 5.0 in oms[400:]


def test_obstacle_mode_starts_only_after_ir0_read_the_back_off_distance_for_the_persistence_time():
    near = obs(ir=FLANGE)
    dropout = obs(ir=(0.0, 0.0, 32.0, 4.0, 4.0, 4.0, 4.0))  # raw 0 = nothing: lifts the filtered IR0 briefly
    oms = _om_trace(P, [near] * 400 + ([dropout] * 2 + [near] * 40) * 10)
    assert set(oms) == {1.0}


@pytest.mark.parametrize("arm", [True, False])
def test_an_om2_rule_seen_only_mid_swing_arms_om2_and_stops_loco(arm):
    # A wall ahead (IR1 ~ 1.41 x IR0) seen only while a foot swings, then a wedge read below the IR1 floor
    # (the +135 approach of exp1-plus135 seed 0 trial 5): armed, LoCo stops and OM 2 starts in the next
    # double support; without the latch MoSe never leaves crawling.
    p = c.load_params(c.ControllerSettings(mose_ir_lp_gain=1.0, mose_arm_om2=arm))
    clear = [s[1].magnet_on for s in run([obs()] * 200, params=p)]
    k0 = next(k for k in range(1, 200) if clear[k] != (True, True) and clear[k - 1] == (True, True))
    k1 = next(k for k in range(k0, 200) if clear[k] == (True, True))
    n = p.settings.mose_persist_ticks + 2
    assert k1 - k0 > n + 2, "the test needs a swing longer than the persistence time"
    wall = obs(ir=(50.0, 70.0, 32.0, 4.0, 4.0, 4.0, 4.0))
    wedge = obs(ir=(45.0, 20.0, 32.0, 4.0, 4.0, 4.0, 4.0))
    out = run([obs()] * (k0 + 1) + [wall] * n + [wedge] * 300, params=p)
    oms = [tr["mose.om"] for _, _, tr in out]
    if arm:
        k = oms.index(2.0)
        assert k >= k1 and out[k - 1][1].magnet_on == (True, True)
        assert abs(out[k - 1][2]["loco.spn.speed"]) < 0.5 * p.settings.sp_crawl  # LoCo stopped meanwhile
    else:
        assert set(oms) == {1.0}


def test_a_plus45_bevel_cue_picks_sisn1_not_the_flange_rule():
    bevel = obs(ir=(35.0, 0.0, 20.0, 4.0, 4.0, 4.0, 4.0))  # IR2 below the pipe reading: the rising pipe
    oms = _om_trace(P, [bevel] * 200)
    assert 3.0 in oms and 5.0 not in oms


def test_loco_slows_down_while_something_is_near_ahead():
    near = obs(ir=(100.0, 0.0, 32.0, 4.0, 4.0, 4.0, 4.0))  # nearer than mose_near_mm, no rule matches
    out = run([near] * 300)
    assert {tr["mose.om"] for _, _, tr in out} == {1.0}
    assert out[-1][2]["loco.spn.speed"] == pytest.approx(P.settings.sp_near, abs=1e-3)


def test_mose_treats_nothing_detected_as_out_of_range_not_as_near():
    p = c.load_params(c.ControllerSettings(mose_ir_lp_gain=1.0))
    assert set(_om_trace(p, [obs(ir=(0, 0, 28, 4, 4, 4, 4))] * 100)) == {1.0}


def test_mose_holds_its_filter_over_an_isolated_ir_dropout_but_not_over_a_run_of_zeros():
    seen = obs(ir=(60.0, 0.0, 32.0, 4.0, 4.0, 4.0, 4.0))
    gone = obs(ir=(0.0, 0.0, 32.0, 4.0, 4.0, 4.0, 4.0))
    hold = P.settings.mose_dropout_hold_ticks
    assert hold >= 1
    out = run([seen] * 50 + [gone] * hold + [seen] * 5 + [gone] * (hold + 1))
    ir0 = [tr["mose.ir0_lp"] for _, _, tr in out]
    assert max(ir0[49 : 55 + hold]) == pytest.approx(60.0, abs=1e-6)  # the dropout did not lift IR0
    assert ir0[-1] > 60.0 + 0.5 * P.settings.mose_ir_lp_gain * (P.settings.mose_none_mm - 60.0)


def test_mose_enters_obstacle_mode_and_sisn3_runs_to_completion_then_releases():
    out = run([obs(ir=FLANGE)] * 150 + [obs()] * 2000, params=P5)
    oms = [tr["mose.om"] for _, _, tr in out]
    assert 5.0 in oms
    first5 = oms.index(5.0)
    assert 1.0 in oms[first5:], "SISN3 never released MoSe"
    seq = [tr["sisn3.state"] for _, _, tr in out]
    visited = [x for i, x in enumerate(seq) if i == 0 or x != seq[i - 1]]
    assert visited[:2] == [22.0, 0.0]
    assert visited[1:] == [float(2 * i) for i in range(12)][: len(visited) - 1]


def test_each_sisn_keeps_exactly_one_state_active():
    out = run([obs(ir=FLANGE)] * 150 + [obs()] * 1500, params=P5)
    for s, _, _ in out:
        for off, n in zip(P.sisn.offsets, P.sisn.counts, strict=True):
            assert s.sisn_s[off : off + n].sum() == 1.0


def test_sisn0_slides_in_s0_until_its_ipn3_trigger():
    near = obs(ir=(50.0, 70.0, 28.0, 4.0, 4.0, 4.0, 4.0))  # a wall 50 mm ahead: OM 2, IPN3 silent
    out = run([near] * 3000)
    seq = [tr["sisn0.state"] for _, _, tr in out]
    started = seq[seq.index(0.0) :]
    assert started[-1] == 0.0 and max(started) == 0.0
    assert all(tr["ipn.n3"] == 0.0 for _, _, tr in out)
    back = obs(ir=(100.0, 140.0, 28.0, 4.0, 4.0, 4.0, 4.0))  # IR0 farther than 75 mm: IPN3 fires
    out2 = run([back] * 5, state=out[-1][0])
    assert out2[-1][2]["sisn0.state"] == 2.0


def test_gate_blocks_traco_while_om_is_1():
    for _, _cmd, tr in run([obs()] * 300):
        for j in range(8):
            assert tr[f"au4.u{j}+"] == 0.0 and tr[f"au4.u{j}-"] == 0.0


def test_entering_traco_starts_from_the_last_motor_command():
    out = run([obs()] * 200 + [obs(ir=FLANGE)] * 100, params=P5)
    oms = [tr["mose.om"] for _, _, tr in out]
    k = oms.index(5.0)
    before = out[k - 1][1].joint_goal_rad
    assert np.allclose(out[k][1].joint_goal_rad, before, atol=1e-9)


@pytest.mark.parametrize("roll", [0.1, -0.1])
def test_an_output_follows_the_sign_of_roll(roll):
    out = run([obs(roll=roll)] * 200)
    an = out[-1][2]["loco.an.out"]
    assert np.sign(an) == np.sign(roll)


def test_returning_to_loco_blends_from_the_last_traco_pose():
    out = run([obs(ir=FLANGE)] * 150 + [obs()] * 2000, params=P5)
    oms = [tr["mose.om"] for _, _, tr in out]
    k = oms.index(5.0)
    back = oms.index(1.0, k)
    jump = np.abs(out[back][1].joint_goal_rad - out[back - 1][1].joint_goal_rad).max()
    assert jump < 0.03


@pytest.mark.parametrize(
    ("offset_rad", "keep_max_rad", "kept_rad"),
    [(0.01, 0.05, 0.01), (-0.2, 0.05, -0.05), (0.01, 0.0, 0.0)],
)
def test_back_in_loco_m3_keeps_the_twist_the_feet_were_seated_in(offset_rad, keep_max_rad, kept_rad):
    p = c.load_params(c.ControllerSettings(mose_backoff_mm=0.0, loco_keep_twist_max_rad=keep_max_rad))
    out = run([obs(ir=FLANGE)] * 150 + [obs()] * 2000, params=p)
    oms = [tr["mose.om"] for _, _, tr in out]
    back = oms.index(1.0, oms.index(5.0))
    last = out[back - 1][0]  # the last TraCo state: its mn is the pose LoCo blends from
    mn = last.mn.copy()
    mn[3] = p.joint_home[3] + offset_rad
    s = replace(last, mn=mn)
    s.mn.setflags(write=False)
    m3 = []
    for _ in range(p.settings.start_blend_ticks + 300):
        s, cmd, _ = c.step(p, s, obs())
        m3.append(float(cmd.joint_goal_rad[3]))
    # roll is 0 and the M3 roll term is off by default, so after the blend M3 is home plus the kept twist
    assert np.allclose(m3[p.settings.start_blend_ticks :], p.joint_home[3] + kept_rad, atol=1e-9)


_ir = st.sampled_from([0.0, 3.0, 30.0, 100.0, 140.0, 200.0, 300.0, 399.0])


@settings(max_examples=25, deadline=None)
@given(
    seq=st.lists(
        st.tuples(
            st.tuples(_ir, _ir, _ir, _ir, _ir, _ir, _ir),
            st.sampled_from([0.0, 1.0]),
            st.sampled_from([0.0, 1.0]),
        ),
        min_size=1,
        max_size=12,
    ),
    hold=st.integers(1, 120),
)
def test_any_sensor_sequence_keeps_exactly_one_state_per_sisn(seq, hold):
    observations = [obs(ir=ir, steel=(s0, s1)) for ir, s0, s1 in seq for _ in range(hold)]
    for s, cmd, _ in run(observations):
        assert any(cmd.magnet_on)
        for off, n in zip(P.sisn.offsets, P.sisn.counts, strict=True):
            assert s.sisn_s[off : off + n].sum() == 1.0


def test_state_arrays_are_read_only():
    s, _, _ = c.step(P, c.initial_state(P, P.joint_home), obs())
    for arr in (s.sisn_s, s.sisn_o, s.au, s.mn, s.start_rad):
        with pytest.raises(ValueError):
            arr[0] = 1.0
