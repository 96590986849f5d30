"""One IAMNC tick: MoSe -> LoCo and TraCo (IPN -> SISN -> AUN) -> MN selection, as a pure function.

Rules:
- `step(params, state, obs)` returns a new State, the Command and the Trace; it never writes into its
  arguments (State holds fresh arrays every tick) and uses no clock, randomness, logging or I/O.
- Update order inside a tick: MoSe (OM[t] from the filtered IR and the SISN reset states at t-1; an
  armed OM 5 waits while LoCo backs off, an armed OM 4 while LoCo stops, see controller/settings.py), LoCo
  (SPN, CPG, VRN, IK, AN), IPN, SISN (enabled by OM[t]), AUN (AU0 reads the SISN states at t, the other
  layers their predecessor at t-1, eq. 1), MN selection (LoCo when OM = 1, else the AU4 gates).
- Magnets: the MN layer never commands both feet off, and releases a foot only while the other foot's
  magnet is on (obs.magnet_on, as driven after the last tick's interlock) AND its inductive sensor reports
  steel, so every switch has double support and a foot that did not land is never relied on. In OM 1
  the CPG waits in the double-support window until that holds (touch-down wait), pressing that foot down.
- LoCo's pipe model (controller/terrain.py, ControllerSettings terrain_*) acts after a touch-down wait
  (the waiting foot is tipped by its toe/heel IRs, steps again if it is stuck, and once it holds the gait
  waits for it to lie flat; the next seated pose then fits a one-bend pipe that later swings follow), or
  when the low bend-angle neuron (IR0 and IR2) reads a gentle concave bend ahead in double support: the
  model is then primed with that bend before the front foot reaches it (prime_clear_m), and MoSe fires no
  rule until LoCo has crossed it. A run with neither (every shipped scenario's nominal crossings) keeps
  State.terrain at STRAIGHT and commands the straight-pipe IK (plus the current relief's offsets below,
  where a joint strains in double support).
- LoCo's current relief (ControllerSettings loco_relief_*): while both feet hold, a pitch joint (M1, M2,
  M4) whose present current (obs.current_a) exceeds the bound has its goal eased against that current, a
  bounded offset that decays once a foot is free; a SISN starts LoCo again from none.
- LoCo's roll hold (ControllerSettings loco_roll_hold_rad): as a step lands with the filtered roll that far
  off the crown and no smaller than at the same foot's last landing, the CPG waits in that double support,
  so neither foot is let go and the robot holds.
- A SISN state's `comply` joints (ControllerSettings sisn_comply_*): while both feet hold, a listed joint
  whose present current exceeds the bound has its AU3 memory stepped against that current each tick, so
  the command follows the seat the magnets pull the sole into; AU3 keeps the result for the next state.
- A SISN's [[branch]] keyframes are chosen once, from the frontal IRs and how long the front foot's
  present landing waited for IND0 steel (State.front_wait) on the tick MoSe enables it, or for a seated
  branch from the measured joints on the tick its state starts (the bend the seated feet span).
- Trace values are one flat float array in `params.trace_names` order (names fixed per Params).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from controller.api import Command, Obs, Trace
from controller.au import au_update
from controller.loco import cpg_step, deadband, fk, ik_pose, magnets, swing_lift, vrn
from controller.params import N_SISN, LoCoParams, Params
from controller.settings import ControllerSettings
from controller.terrain import Terrain, fit, landing_arc, relative_pose

_COS45 = math.sqrt(0.5)  # IR1 looks 45 deg up (neural.md 4)

FloatArray = NDArray[np.float64]
STRAIGHT = Terrain()  # no bend known, no offsets (Terrain is frozen, so one instance serves every State)
_NO_ROLL_DS = (math.inf, math.inf)  # State.roll_ds with no landing since start-up or a hand-back


@dataclass(frozen=True)
class State:
    """Everything the controller remembers between ticks (never mutated; step returns a new one)."""

    primed: bool  # False until the first obs seeded the IR filters
    ir_lp: tuple[float, float, float]  # MoSe low-pass IR0..IR2 (mm, none -> mose_none_mm)
    ir_zeros: tuple[int, int, int]  # raw 0s in a row on IR0..IR2 (mose_dropout_hold_ticks)
    om: int
    cand: int  # MoSe candidate OM (0 = none) and how many ticks it has held
    count: int
    armed: int  # MoSe: an OM whose rule held but that starts only after LoCo backed off (0 = none)
    refractory: int
    speed: float  # SPN neurons
    roll: float
    o1: float  # CPG
    o2: float
    an: float  # AN neuron (M3)
    td: float  # touch-down neuron: + presses the front foot down, - the hind foot (m)
    blend: float  # start-up blend 0 -> 1
    start_rad: FloatArray  # adopted pose at start-up
    lp3: float  # IPN input filters of IR3/IR4 (mm)
    lp4: float
    sisn_s: FloatArray  # (57,) state neurons (flat, SISN0..3)
    sisn_o: FloatArray  # (57,) output neurons
    au: FloatArray  # (2, 60) AU+ / AU- of all five layers
    mn: FloatArray  # (6,) motor neurons M0..M5 (rad), the last command
    em: tuple[bool, bool]  # last magnet command (front, hind)
    branch: int = 0  # the running SISN's sensed branch, 1-based (0: its own keyframes), latched at its start
    # The running SISN (0..4; -1: none), chosen when MoSe enables its OM (DEV 8: SISN4 may run for SISN0).
    run: int = -1
    twist: float = 0.0  # M3 offset from home LoCo keeps: the seated twist a transition handed back (rad)
    terrain: Terrain = STRAIGHT  # LoCo's pipe model (one bend between the feet) and touch-down offsets
    prime_count: int = 0  # ticks in a row the low bend neuron has read a bend LoCo may be primed with
    relief: tuple[float, ...] = (0.0,) * 6  # LoCo's current-relief offsets on the goals M0..M5 (rad)
    front_wait: int = 0  # ticks the front foot's present landing (in LoCo) waited, magnet on, for IND0 steel
    overhang: tuple[float, float] = (0.0, 0.0)  # overhang neurons (A): M1 hind foot alone, M4 front alone
    overhung: bool = False  # latched from the overhang neurons: LoCo presses landings on and crawls folded
    fold: float = 0.0  # LoCo's overhang fold: what it takes off the CPG's feet spacing (m)
    clear_mm: float = (
        0.0  # the swinging foot's nearer toe/heel IR, low-passed over the swing (0 in double support)
    )
    roll_hold: bool = False  # LoCo's roll hold is on (latched; settings.loco_roll_hold_rad)
    in_ds: bool = True  # LoCo in a step's double support (both feet hold, the CPG in its window)
    # |filtered roll| at LoCo's last two landings, older first (inf: none since start-up or a hand-back)
    roll_ds: tuple[float, float] = _NO_ROLL_DS

    def active_states(self, params: Params) -> tuple[str, ...]:
        """Names of the active SISN states, e.g. ("sisn0.s28: idle: wait for OM 2", ...)."""
        return tuple(params.sisn.state_names[i] for i in np.flatnonzero(self.sisn_s > 0.5))


def initial_state(params: Params, joint_rad: NDArray[np.float64]) -> State:
    """Adopt the robot as found: MN = present pose, every SISN idle, CPG on its cycle, both magnets on."""
    q = np.clip(np.asarray(joint_rad, dtype=np.float64).reshape(6), params.joint_min, params.joint_max)
    sp = params.sisn
    s = np.zeros(sp.n_states)
    s[list(sp.idle_idx)] = 1.0
    none = params.settings.mose_none_mm
    for arr in (q, s, au0 := np.zeros((2, params.aun.units.n)), o0 := np.zeros(sp.n_states)):
        arr.flags.writeable = False
    return State(
        primed=False,
        ir_lp=(none, none, none),
        ir_zeros=(0, 0, 0),
        om=1,
        cand=0,
        count=0,
        armed=0,
        refractory=0,
        speed=0.0,
        roll=0.0,
        o1=params.loco.cpg_amp,
        o2=0.0,
        an=0.0,
        td=0.0,
        blend=0.0,
        start_rad=q,
        lp3=none,
        lp4=none,
        sisn_s=s,
        sisn_o=o0,
        au=au0,
        mn=q,
        em=(True, True),
    )


def bend_deg(l0_mm: float, l1_mm: float, none_mm: float, ir1_above_ir0_mm: float) -> float:
    """The bend-angle neuron: the slope (deg, in the front sole's frame) of the line through the points where
    IR0 (forward) and IR1 (45 deg up, ir1_above_ir0_mm higher) meet the surface ahead; 0 when either sees
    nothing (a surface below 45 deg never meets IR1)."""
    if l0_mm >= none_mm or l1_mm >= none_mm:
        return 0.0
    r1 = l1_mm * _COS45
    return math.degrees(math.atan2(ir1_above_ir0_mm + r1, r1 - l0_mm))


def bend_low_deg(l0_mm: float, l2_mm: float, none_mm: float, ir2_below_ir0_mm: float) -> float:
    """The low bend-angle neuron: the slope (deg, in the front sole's frame) of the line through the points
    where IR0 (forward) and IR2 (45 deg down, ir2_below_ir0_mm lower) meet the surface ahead; 0 when either
    sees nothing. It reads the bend only while IR2 meets the new pipe (it reads short of the flat pipe)."""
    if l0_mm >= none_mm or l2_mm >= none_mm:
        return 0.0
    r2 = l2_mm * _COS45
    return math.degrees(math.atan2(ir2_below_ir0_mm + r2, l0_mm - r2))


def corner_ahead_m(l2_mm: float, bend_low: float, s: ControllerSettings) -> float:
    """Where the bend the low neuron reads lies, ahead of the front sole's centre (m, along that sole): the
    line at bend_low through IR2's point, met with the sole plane."""
    r2 = l2_mm * _COS45
    above_mm = s.mose_ir0_height_mm - s.mose_ir2_below_ir0_mm - r2
    return s.mose_ir0_ahead_m + (r2 - above_mm / math.tan(math.radians(bend_low))) / 1000.0


def _sign_db(x: float, db: float) -> float:
    return 1.0 if x > db else (-1.0 if x < -db else 0.0)


_NO_RELIEF = (0.0,) * 6
_RELIEF_JOINTS = (1, 2, 4)  # the pitch joints (XM540) that close the chain between the two seated feet
_HOLD_JOINTS = (0, 3, 5)  # the yaw and roll joints (XM430): they yield only during LoCo's roll hold


def _seated_holds(
    obs: Obs, bend_max_deg: float, when: NDArray[np.float64], s: ControllerSettings, lp: LoCoParams
) -> bool:
    """A seated branch's conditions on the tick its state turns on (params.AUNParams.branches): the bend the
    soles span by FK of the measured joints at most bend_max_deg, and each joint's present current and
    position within `when` (rows: current max A, position min rad, position max rad). A current condition
    does not hold without a current reading."""
    q = obs.joint_rad
    if bend_max_deg < math.inf:
        m1, m2, m4 = (float(q[k]) for k in (1, 2, 4))
        if math.degrees(fk(m1, m2, m4, s.link1_m, s.link2_m, s.ankle_m, lp.offsets)[2]) > bend_max_deg:
            return False
    cur = obs.current_a
    if np.isfinite(when[0]).any() and (cur is None or (np.asarray(cur, dtype=np.float64) > when[0]).any()):
        return False
    qa = np.asarray(q, dtype=np.float64)
    return bool((qa >= when[1]).all() and (qa <= when[2]).all())


def _yield_rad(current_a: float, bound_a: float, rate_rad: float) -> float:
    """A joint that yields to its load: one step of rate_rad against its present current while that exceeds
    bound_a, else 0 (LoCo's current relief and a SISN state's comply joints)."""
    return -math.copysign(rate_rad, current_a) if abs(current_a) > bound_a else 0.0


def _relief(
    prev: tuple[float, ...],
    current_a: FloatArray | None,
    both_hold: bool,
    s: ControllerSettings,
    roll_hold: bool = False,
) -> tuple[float, ...]:
    """LoCo's current relief (ControllerSettings loco_relief_*): in double support a pitch joint drawing more
    than loco_relief_current_a steps its goal offset against its current; in single support the offsets
    decay. No currents (None) leaves the offsets decaying as in single support. During LoCo's roll hold the
    yaw and roll joints (M0, M3, M5) yield too, above loco_roll_hold_current_a."""
    if s.loco_relief_rate_rad == 0.0:
        return _NO_RELIEF
    out = list(prev)
    cur = current_a.tolist() if current_a is not None else None
    joints = _RELIEF_JOINTS + (_HOLD_JOINTS if roll_hold else ())
    for j in range(6):
        if j in joints and both_hold and cur is not None:
            bound_a = s.loco_relief_current_a if j in _RELIEF_JOINTS else s.loco_roll_hold_current_a
            step_rad = _yield_rad(cur[j], bound_a, s.loco_relief_rate_rad)
            if step_rad:
                out[j] = _clip(out[j] + step_rad, s.loco_relief_max_rad)
        else:
            out[j] *= s.loco_relief_decay
    return tuple(out)


def step(params: Params, state: State, obs: Obs) -> tuple[State, Command, Trace]:
    s = params.settings
    sp = params.sisn
    ap = params.aun
    lp = params.loco
    ir = obs.ir_mm.tolist()
    none = s.mose_none_mm

    st0, st1 = obs.steel.tolist()
    f0, h0 = obs.magnet_on  # what the magnets actually do (the interlock may have refused a release)
    front_holds, hind_holds = f0 and st0 > 0.5, h0 and st1 > 0.5

    # ---------------------------------------------------------------- MoSe
    raw = [x if x > 0.0 else none for x in ir]
    zeros = tuple(z + 1 if x <= 0.0 else 0 for x, z in zip(ir[:3], state.ir_zeros, strict=True))
    if state.primed:
        # A dropout (a raw 0 after readings, up to mose_dropout_hold_ticks in a row) holds the filter.
        g = s.mose_ir_lp_gain
        hold = s.mose_dropout_hold_ticks
        p0, p1, p2 = state.ir_lp
        g0, g1, g2 = (0.0 if 0 < z <= hold else g for z in zeros)
        l0, l1, l2 = p0 + g0 * (raw[0] - p0), p1 + g1 * (raw[1] - p1), p2 + g2 * (raw[2] - p2)
        lp3 = state.lp3 + s.ipn_deriv_gain * (raw[3] - state.lp3)
        lp4 = state.lp4 + s.ipn_deriv_gain * (raw[4] - state.lp4)
    else:
        l0, l1, l2 = raw[0], raw[1], raw[2]
        lp3, lp4 = raw[3], raw[4]
    bend = bend_deg(l0, l1, none, s.mose_ir1_above_ir0_mm)
    bend_low = bend_low_deg(l0, l2, none, s.mose_ir2_below_ir0_mm)
    # A gentle concave bend ahead that LoCo's pipe model may be primed with (below): IR2 meets the new pipe.
    sees_bend = (
        l2 <= s.terrain_prime_ir2_max_mm and s.terrain_prime_min_deg <= bend_low <= s.terrain_prime_max_deg
    )
    om = state.om
    holding = state.roll_hold and om == 1  # LoCo's roll hold (below): MoSe starts no OM while it lasts
    # The SISN that runs (DEV 8); a State with an OM but no SISN recorded (built by hand) runs the OM's own.
    run_prev = state.run if state.run >= 0 or om == 1 else sp.om.index(om)
    cand, count, refractory, armed = state.cand, state.count, state.refractory, state.armed
    # How long the front foot's present landing waited for steel (magnet on, IND0 not yet metal): a sole
    # landed over a convex corner finds steel only once pressed (SISN2's late-start [[branch]]). Counted in
    # LoCo only; 0 while the front foot swings; kept once it holds, until its next release.
    landing_wait = 0 if om != 1 or not f0 else state.front_wait + (0 if front_holds else 1)
    both_hold = front_holds and hind_holds
    if holding:
        cand, count = 0, 0
    elif om == 1 and armed in (2, 4):
        # OM 2 or OM 4 armed (its rule held while a foot swung): LoCo stops advancing (SP 0, below) and the OM
        # starts in the first double support, before the next step can put the front foot onto a falling
        # elbow's arc (OM 4) or into a +135 wedge (OM 2).
        if both_hold:
            om, armed, count = armed, 0, 0
    elif om == 1 and armed:
        # OM 5 armed (its rule held nearer than SISN3 can start): LoCo backs off (SP < 0, below) and OM 5
        # starts in the first double support once IR0 has read at least mose_backoff_mm for the persistence
        # time (an IR dropout, raw 0 = nothing, lifts the filtered IR0 above it for a few ticks).
        count = count + 1 if l0 >= s.mose_backoff_mm else 0
        if count >= s.mose_persist_ticks and both_hold:
            om, armed, count = armed, 0, 0
    elif om == 1:
        refractory = refractory - 1 if refractory > 0 else 0
        new_cand = 0
        # A gentle bend LoCo's pipe model is primed with, or may be (below), is LoCo's to cross: no rule fires
        # meanwhile (at +30 OM 3's rule, IR0 <= 75 with IR2 <= 30.5, holds where the prime does).
        gentle = state.terrain.primed or sees_bend
        rules = () if gentle else zip(params.mose_rules, params.mose_bend_rules, strict=True)
        for r, (rule, (ab, bb)) in enumerate(rules):
            (a0, b0), (a1, b1), (a2, b2) = rule
            if a0 <= l0 <= b0 and a1 <= l1 <= b1 and a2 <= l2 <= b2 and ab <= bend <= bb:
                new_cand = r + 2
                break
        count = (count + 1 if new_cand == cand else 1) if new_cand else 0
        cand = new_cand
        # A transition starts only in double support (both feet hold on steel), never mid-swing.
        held = cand and count >= s.mose_persist_ticks and refractory == 0
        if held and cand == 5 and l0 < s.mose_backoff_mm:
            # Arming only changes LoCo's speed command, so it needs no double support (IR dropouts near a
            # flange broke the persistence exactly in the short double-support windows: seen, seed 2).
            armed, cand, count = cand, 0, 0
        elif held and both_hold:
            om, cand, count = cand, 0, 0
        elif held and ((cand == 4 and s.mose_arm_om4) or (cand == 2 and s.mose_arm_om2)):
            armed, cand, count = cand, 0, 0
    else:
        r0, r1 = sp.release_idx[run_prev]
        if state.sisn_s[r0] > 0.5 or state.sisn_s[r1] > 0.5:
            om, refractory = 1, s.mose_refractory_ticks
    entering = state.om == 1 and om != 1
    # A SISN's sensed branch (sisnK.toml [branch], e.g. SISN0's overhang keyframes) is chosen once, from the
    # filtered IR1 - IR0 and the bend-angle neuron on the tick MoSe enables it (the first branch whose
    # conditions hold), and held until MoSe releases the SISN.
    if entering:
        # DEV 8: the OM's own SISN, unless one that replaces it reads its bend (sisn4.toml: +135 and steeper).
        run = sp.om.index(om)
        for k, (rk, bmin) in enumerate(zip(sp.replaces, sp.replace_bend_min_deg, strict=True)):
            if rk == run and bend >= bmin:
                run = k
                break
        conds = params.aun.branches[run]
        branch = 0
        for i, (mx, bmin, _, at, _, wait_min, roll_min, *_) in enumerate(conds):
            sensed = l1 - l0 <= mx and bend >= bmin and state.front_wait >= wait_min
            sensed = sensed and state.roll >= roll_min
            if at < 0 and sensed:  # a seated branch (at >= 0) is chosen below
                branch = i + 1
                break
    else:
        branch = state.branch if om != 1 else 0
        run = run_prev if om != 1 else -1
    leaving = state.om != 1 and om == 1  # back to LoCo: blend from the last TraCo pose, as at start-up
    start_rad = state.mn if leaving else state.start_rad
    # Back to LoCo, M3 keeps the twist the transition's last pose left between the two seated feet (its last
    # state adopts the measured pose), up to loco_keep_twist_max_rad, instead of blending it to home: on a
    # wall, a front foot that seated yawed 1 deg twisted M3 by 0.01 rad, and untwisting it while the first
    # step swung the hind foot landed that foot 5 mm across the crown from the front, on its edge, and it
    # peeled at the next front release (exp1-plus90 seed 0 trial 9). The twist stays until the next
    # transition: each step then lands the free foot in the relative pose both feet were seated in.
    tw_max = s.loco_keep_twist_max_rad
    twist = _clip(float(state.mn[3]) - float(lp.home[3]), tw_max) if leaving else state.twist

    # ---------------------------------------------------------------- LoCo
    # SPN speed target: sp_crawl, or sp_near while MoSe sees something ahead (shorter steps, so a stance
    # falls inside every MoSe window), 0 while a SISN works.
    sp_target = (s.sp_near if l0 < s.mose_near_mm else s.sp_crawl) if om == 1 else 0.0
    if armed:
        sp_target = -s.sp_near if armed == 5 else 0.0
    speed = state.speed + s.spn_speed_gain * (sp_target - state.speed)
    roll = state.roll + s.spn_roll_gain * (obs.roll_rad - state.roll)
    # Back to LoCo: the CPG restarts where start-up starts it (o = (amp, 0), the double-support window), so
    # the first LoCo ticks after a transition keep both feet on while the posture blends from the last
    # TraCo pose, instead of releasing a foot at whatever phase the CPG ran to during the transition.
    o1, o2 = (lp.cpg_amp, 0.0) if leaving else cpg_step(state.o1, state.o2, lp.cpg_w11, lp.cpg_w12)
    fr, hr = magnets(o2 / lp.cpg_amp, s.em_overlap)
    td = state.td
    terrain = STRAIGHT if leaving else state.terrain
    # Overhang neurons (issue 5, session 20). Under a pipe pitched past vertical the stance ankle carries the
    # robot against gravity pulling it off the pipe. Two leaky integrators read it, each only in its own
    # phase of single support (one magnet off, the other foot on steel): M1's current while only the hind
    # foot holds (hind_a), M4's while only the front does (front_a). Measured, unfolded (A, M1 / M4): level
    # -2.9 / -2.5, 45 deg incline -1.8 / -2.1, vertical +0.4 / -0.4, a 15 deg overhang +1.1 / +0.4, 25 deg
    # +1.5 / +0.8, 45 deg +2.3 / +1.6. One neuron on both ankles swung with the gait's phase across its bound
    # (100 deg: -0.2..+0.9 A), and what it enabled toggled every step. LoCo is "overhung" (latched) once
    # either reads above its on bound, and stays so until both read below their off bounds (folded, the
    # loads drop: 105 deg reads +0.95 / -0.04).
    ovh_hind, ovh_front = state.overhang
    single = f0 != h0 and (hind_holds if h0 else front_holds)  # an IND flicker, magnets on, is no swing
    # ... and only in mid-swing with the free foot clear of the pipe: the nearer of its toe and heel IRs,
    # low-passed over the swing (terrain_ir_lp_gain, from 0 at each lift-off; a dropout holds it). On a
    # gentle concave corner crawled as a straight pipe the swinging foot skimmed the rising pipe (its
    # nearer IR 8 mm at the median, 14-16 under an overhang), and the stance ankle read like an overhang
    # (+5 deg: M1 +2.6 A, M4 +1.9 A; LoCo folded there).
    clear_mm = 0.0
    if single:
        near = min(ir[3], ir[4]) if h0 else min(ir[5], ir[6])
        clear_mm = (
            state.clear_mm + s.terrain_ir_lp_gain * (near - state.clear_mm) if near > 0.0 else state.clear_mm
        )
    mid_swing = abs(o2 / lp.cpg_amp) >= s.loco_overhang_swing_min and clear_mm >= s.loco_overhang_clear_mm
    if om == 1 and not leaving and obs.current_a is not None and single and mid_swing:
        g = s.loco_overhang_gain
        if h0:
            ovh_hind += g * (float(obs.current_a[1]) - ovh_hind)
        else:
            ovh_front += g * (float(obs.current_a[4]) - ovh_front)
    handed_over = bool(leaving and state.branch and params.aun.branch_overhung[run_prev][state.branch - 1])
    if handed_over:
        # DEV 8c: a SISN branch that ends under an overhang (sisn4.toml hands_back_overhung) hands LoCo back
        # overhung and folded: the neurons start at their on bounds (they read only in mid-swing, so the
        # first steps, unfolded, would come before them), and the landed feet already stand folded.
        ovh_hind, ovh_front = s.loco_overhang_m1_on_a, s.loco_overhang_m4_on_a
        overhung = True
    elif ovh_hind > s.loco_overhang_m1_on_a or ovh_front > s.loco_overhang_m4_on_a:
        overhung = True
    elif ovh_hind < s.loco_overhang_m1_off_a and ovh_front < s.loco_overhang_m4_off_a:
        overhung = False
    else:
        overhung = state.overhung
    # Seat press: a foot that reports steel is not yet a foot that bears on the pipe. The inductive sensor
    # switches within 4 mm, and under an overhang gravity holds a landed foot off the pipe instead of
    # settling it: the hind sole, carrying the robot alone, tips on its pads by ~0.01 rad, so the front sole
    # stopped 2.8-3.5 mm short with its joints on the command, on steel, and LoCo let the hind foot go
    # (105-135 deg pipes, seed 0: both feet off at the first steps). So, overhung, from the tick a foot's
    # magnet comes on (it lands), once it holds, the touch-down neuron presses it on until its measured
    # height stays terrain_seat_m off the command (the pipe bears on it), and the other foot waits. Not on
    # other pipes: on a 45 deg incline the same press on a hind foot that had landed on three pads left the
    # pipe model its residue, and the feet drifted 5-7 mm off the crown within four steps (exp2-pipeline
    # seed 0: 4/10 reached the end, against 9/10).
    if om == 1 and not leaving and s.terrain_seat_m > 0.0 and overhung:
        if fr and not state.em[0]:
            terrain = replace(terrain, seat=1)
        elif hr and not state.em[1]:
            terrain = replace(terrain, seat=2)
        elif (terrain.seat == 1 and not fr) or (terrain.seat == 2 and not hr):
            terrain = replace(terrain, seat=0)
    elif terrain.seat:
        terrain = replace(terrain, seat=0)
    seat = terrain.seat
    # Touch-down wait: the CPG does not leave a double-support window until the foot that just landed
    # holds on steel (IND), and the touch-down neuron presses that foot down meanwhile, unless the foot
    # already touches at toe and heel or steps again. Once a foot that had to wait holds, the gait stays
    # paused until its toe and heel IRs agree (it lies flat) or terrain_flat_ticks pass: the other foot has
    # let go by then, as at every step, so nothing pushes on the landed foot while its magnet pulls it flat,
    # and the free foot's pitch follows the landed foot's tip (_terrain_wait). Keeping both feet on for it
    # instead did worse (+10 deg 5/10 against 7/10, and -5 deg gained ticks with no foot attached).
    hind_wait = om == 1 and not fr and (not hind_holds or terrain.landing == 2 or seat == 2)
    front_wait = om == 1 and not hr and (not front_holds or terrain.landing == 1 or seat == 1)
    if hind_wait or front_wait:
        foot = 2 if hind_wait else 1
        holds = hind_holds if hind_wait else front_holds
        measured, commanded = _front_poses(s, lp, obs.joint_rad, state.mn)
        terrain, press = _terrain_wait(s, lp, terrain, ir, foot, holds, measured[1] - commanded[1])
        o1, o2 = state.o1, state.o2
        if press:
            td = _press(s, td, hind_wait)
    else:
        td = td * s.touchdown_decay
    # Roll hold (settings.loco_roll_hold_rad): as a step lands (the first tick of its double support), with
    # the filtered roll that far off the crown and no smaller than at the same foot's last landing (the
    # crab is not bringing the robot back), LoCo lets neither foot go. The CPG waits in that window, so both
    # magnets stay on and the pose stays, until the roll reads under loco_roll_resume_rad (latched: standing
    # still, it does not). MoSe starts no OM meanwhile (above), and M0, M3 and M5 yield to their load
    # (_relief), so the closed chain does not wind a servo up to Overload.
    in_ds = both_hold and magnets(state.o2 / lp.cpg_amp, s.em_overlap) == (True, True)
    ds_start = om == 1 and not leaving and in_ds and not state.in_ds  # a step has just landed
    roll_ds = state.roll_ds
    if om != 1 or leaving:
        in_ds, roll_ds = True, _NO_ROLL_DS  # start-up and a hand-back are no step's landing
    elif ds_start:
        roll_ds = (roll_ds[1], abs(roll))
    if om != 1 or leaving or s.loco_roll_hold_rad == 0.0:
        roll_hold = False
    elif state.roll_hold:
        roll_hold = abs(roll) >= s.loco_roll_resume_rad
    else:  # two landings back is the same foot's last landing: the same phase of the gait's roll swing
        roll_hold = ds_start and abs(roll) >= s.loco_roll_hold_rad and abs(roll) >= state.roll_ds[0]
    if roll_hold:
        o1, o2 = state.o1, state.o2
        fr, hr = True, True
    if seat and (front_holds if seat == 1 else hind_holds):
        measured, commanded = _front_poses(s, lp, obs.joint_rad, state.mn)
        bears = (measured[1] - commanded[1]) * (1.0 if seat == 1 else -1.0) >= s.terrain_seat_m
        if bears or abs(state.td) >= s.terrain_seat_max_m:
            terrain = replace(terrain, seat=0)
        else:
            td = _press(s, state.td, seat == 2)
    if terrain.restep == 1:
        # A new step starts without the press: the pipe stopped the foot where it touched, so pressing on
        # while it is carried forward would drag it, magnet on, and lever the other foot off (seen, +10 deg).
        td = 0.0
    x1, x2 = o1 / lp.cpg_amp, o2 / lp.cpg_amp
    v = vrn(x1, speed)
    # Full lift from the slower of the two speed commands on (a start-up ramp lifts gradually; slow steps
    # near an obstacle still clear the pipe).
    sp_lift = min(s.sp_crawl, s.sp_near) if s.sp_near > 0.0 else s.sp_crawl
    # Overhang fold: under an overhang LoCo crawls folded tighter, the CPG's spacing less `fold`. Each front
    # release puts the hind foot alone under the whole robot, and under a 45 deg overhang that load peaked
    # at the magnet's hold (M1 3.1 A, 2.2 A held): 3/10 at 135 deg, the rest peeled at the first release;
    # 0.1 m tighter, the front foot lets go 0.18 m from the hind, and 20/20 (seeds 0-1) crawled on. The fold
    # moves toward its target (overhung or not) only while a foot swings (in double support the chain is
    # closed between the two seated feet), at loco_overhang_fold_rate_m per tick.
    fold = s.loco_overhang_fold_m if handed_over else state.fold
    if om == 1 and single:
        goal = s.loco_overhang_fold_m if overhung else 0.0
        fold += _clip(goal - fold, s.loco_overhang_fold_rate_m)
    d_cpg = lp.d0_m - fold + s.stride_gain_m * v
    # Primed from the frontal IRs (DEV, issue 5: gentle concave bends): the low bend neuron has read a bend
    # ahead with IR2 meeting it for terrain_prime_persist_ticks (never within MoSe's refractory time after a
    # transition: a foot just seated by a SISN may sit nose down, and IR2 then reads short of the flat pipe,
    # seen after SISN3 in exp2-pipeline), so in double support the pipe model takes that bend before the
    # front foot steps onto it (it bridged a +15 corner, IND0 off, and M2 overloaded pressing it).
    prime_count = state.prime_count + 1 if om == 1 and refractory == 0 and sees_bend else 0
    if (
        prime_count >= s.terrain_prime_persist_ticks
        and not leaving
        and both_hold
        and terrain.theta == 0.0
        and terrain.landing == 0
    ):
        a_f = -corner_ahead_m(l2, bend_low, s)
        if a_f <= -prime_clear_m(s, bend_low):
            (x_m, _, _), _ = _front_poses(s, lp, obs.joint_rad, state.mn)
            dx = _clip(x_m - d_cpg, s.terrain_dx_max_m)
            terrain = Terrain(
                theta=math.radians(bend_low),
                a_hind=a_f - d_cpg - dx,
                a_front=a_f,
                dx=dx,
                dx_goal=dx,
                primed=True,
            )
    if om == 1 and not leaving:
        free = (not fr and hind_holds, not hr and front_holds)  # that foot's magnet goes off this tick
        lift_off = (free[0] and state.em[0], free[1] and state.em[1])
        terrain, refit = _terrain_track(
            s,
            lp,
            terrain,
            state.mn,
            obs.joint_rad,
            d_cpg,
            speed,
            free,
            lift_off,
            both_hold and terrain.landing == 0 and terrain.seat == 0,
            not hind_holds,
        )
        td = 0.0 if refit else td
    dz = swing_lift(x2, s.em_overlap, s.lift_m) * min(1.0, abs(speed) / sp_lift if sp_lift > 0 else 0.0) - td
    rx, rz, rp = _terrain_pose(terrain, d_cpg, s.terrain_swing_reach_m if x2 > s.em_overlap else 0.0)
    m1, m2, m4 = ik_pose(rx, rz + dz, rp, s.link1_m, s.link2_m, s.ankle_m, lp.offsets)
    # AN: one leaky-integrator neuron on the filtered roll. Its output c steers a crab step: the yaw joints
    # M0/M5 swing the free foot sideways toward the pipe crown within each CPG cycle (phase u, 0 when
    # contracted, 1 when extended; M0 <= 0 and M5 >= 0 by their limits, so the direction picks the phase).
    # M3 gets the proportional balance term of sim.md (2), m3_gain * roll (0 = off).
    # The AN integrates in OM 1 only, from 0 once MoSe's refractory time after a transition is over:
    # integrating a SISN's roll saturated it, and crab steps on the stance a SISN had just placed peeled the
    # hind foot off the 45-degree incline after SISN1 (exp2-pipeline seed 0 trials 5, 8, 9, narrow dead band).
    roll_db = deadband(roll, s.spn_roll_deadband_rad)
    an = s.an_leak * state.an + s.an_gain * roll_db if om == 1 and refractory == 0 else 0.0
    an = _clip(an, s.an_limit_rad)
    u = 0.5 * (x1 + 1.0)
    yaw = -an * (1.0 - u) if an > 0.0 else an * u  # M0; M5 = -M0 keeps the front foot along the pipe
    bump = swing_lift(x2, s.em_overlap, 1.0)  # +0..1 while the front swings, -0..1 while the hind swings
    m3 = _clip(s.m3_gain * roll_db * bump, s.m3_limit_rad)
    blend = min(1.0, (0.0 if leaving else state.blend) + 1.0 / s.start_blend_ticks)
    home = lp.home

    # ---------------------------------------------------------------- IPN
    db = s.ipn_deriv_deadband_mm
    fb = np.array([*ir, 1.0 - st0, 1.0 - st1, _sign_db(lp3 - state.lp3, db), _sign_db(lp4 - state.lp4, db)])
    ipn = params.ipn_scale * ((params.ipn_w @ fb + params.ipn_nu) > 0.0)

    # ---------------------------------------------------------------- SISN
    es = sp.enable_scale
    src = np.concatenate(
        (
            state.sisn_o,
            ipn,
            [es if k == run else 0.0 for k in range(N_SISN)],
        )
    )
    au_prev = state.au
    busy = 1.0 if au_prev[:, ap.au2_motor].any() else 0.0
    s_prev = state.sisn_s
    # DEV 8c: branch_only states run only under a branch that runs them; otherwise the bypass ring links
    # around them (sisn4.toml s16..s30: the overhang branch's unroll, nothing on a vertical pipe).
    full_ring = bool(branch) and run >= 0 and params.aun.branch_runs[run][branch - 1]
    trig_idx, prev_idx, next_idx = (
        (sp.trig_idx, sp.prev_idx, sp.next_idx)
        if full_ring
        else (sp.bypass_trig_idx, sp.bypass_prev_idx, sp.bypass_next_idx)
    )
    trig = src[trig_idx]
    if busy:  # presynaptic inhibition of the internal trigger synapses while a reflex still drives
        trig = trig * sp.not_wait
    a = sp.lam * trig + sp.beta * s_prev[prev_idx] + sp.gamma * s_prev - sp.zeta
    if not full_ring:
        a = a - sp.branch_only * (sp.lam + sp.beta + sp.gamma)  # kept off
    s_new = ((a - sp.eta * (a[next_idx] > 0.0)) > 0.0).astype(np.float64)
    o_new = state.sisn_o + sp.alpha * (s_new - state.sisn_o)

    # A seated branch (sisnK.toml [[branch]] with at_state) is chosen on the tick its state turns on, from the
    # pitch between the soles the measured joints give: the bend the two seated feet span (SISN2's vertical
    # drop, where the hind foot has just seated on the new pipe; SISN1's shallow bevel, as the front foot
    # lands), and/or from the servos' present currents and positions (SISN4: the load on M2 at the rolled
    # seat tells an overhang from a vertical pipe, and M3 which way the front link was rolled).
    # A seated branch may also ask for the SPN's filtered roll as its state starts to lie within
    # [seated_roll_min_rad, seated_roll_max_rad], and may hold only under one sensed branch (sisn0.toml DEV 7n
    # and 7o: the leaning wall's lift, measured rolled either way, yaws M0 in the reach).
    if om != 1:
        running = branch
        for i, cond in enumerate(params.aun.branches[run]):
            _, _, _, at, bend_max, _, roll_min, when, roll_max, under = cond
            if at < 0 or not (s_new[at] > 0.5 and s_prev[at] < 0.5) or (under and under != running):
                continue
            if roll_min <= state.roll <= roll_max and _seated_holds(obs, bend_max, when, s, lp):
                branch = i + 1
    # ---------------------------------------------------------------- AUN
    sel = run if om >= 2 else N_SISN
    # The running SISN's sensed branch (its W_D / W_E^rs variant and adopt flags), if any.
    variant = ap.branches[sel][branch - 1][2] if branch else -1
    adopt = ap.adopt_branch[variant] if branch else sp.adopt
    jmin, jmax = params.joint_min, ap.joint_max_branch[variant] if branch else params.joint_max
    if entering:  # AU3 integrators start from the last motor command (neural.md 6.8)
        au_prev = au_prev.copy()
        au_prev[0, ap.au3_motor] = state.mn
        au_prev[0, ap.au3_em] = (1.0 if state.em[0] else 0.0, 1.0 if state.em[1] else 0.0)
        au_prev[1, ap.au3_motor.start : ap.au3_em.stop] = 0.0
    elif om != 1 and (adopt * s_new * (1.0 - s_prev)).any():
        # DEV (sisnK.toml adopt_pose): a state that turns on with adopt_pose stores the MEASURED pose in the
        # AU3 memory (paper III-C3: AU3 "stores the final motor position ... as the initial position in the
        # next state"). After a foot was pressed onto the pipe, the command then equals the pose the pipe
        # allows, so no servo keeps pushing against the pipe up to stall (Overload).
        au_prev = au_prev.copy()
        au_prev[0, ap.au3_motor] = np.minimum(
            np.maximum(np.asarray(obs.joint_rad, dtype=np.float64), jmin), jmax
        )
    if om != 1 and both_hold and obs.current_a is not None and s.sisn_comply_rate_rad > 0.0:
        # DEV 8b (sisnK.toml comply): a state's complying joints yield to their present current while both
        # feet hold: the AU3 memory steps against the current, so a seat the pipe allows replaces the pose
        # the servo would otherwise hold against the magnets (SISN4's rolled front sole: 3 pads -> 4).
        yields = sp.comply[s_new > 0.0].any(axis=0)  # no state on: none
        if yields.any():
            cur = obs.current_a
            au_prev = au_prev.copy()
            for j in np.flatnonzero(yields).tolist():
                au_prev[0, ap.au3_motor.start + j] += _yield_rad(
                    float(cur[j]), s.sisn_comply_current_a, s.sisn_comply_rate_rad
                )
    w_in, w_rs = params.aun_w_in[sel], params.aun_w_rs[sel]
    if branch:  # the running SISN's sensed [branch] keyframes
        w_in, w_rs = ap.w_in_branch[variant], ap.w_rs_branch[variant]
    z = np.concatenate((s_new, au_prev.ravel()))
    ai_en = w_in @ z
    n_units = ap.units.n
    bias = ap.en_inhibit * (np.minimum(ai_en[n_units:] + params.aun_en_base, 1.0) - 1.0)
    if sel < N_SISN:  # the running SISN's reflex bands (sisnK.toml reflex_modes)
        bias = bias + ap.reflex_bias[sel]
    gain = params.aun_gain_base.copy()
    gain[ap.au3_motor] = w_rs @ au_prev[0, : w_rs.shape[1]]
    mn_prev = state.mn.tolist()
    fbv = np.array([0.0, raw[3], raw[4], raw[5], raw[6], *mn_prev, 0.0 if om == 1 else 1.0])
    au_new = au_update(
        ap.units, au_prev, fbv[ap.fb0_idx], ai_en[:n_units], fbv[ap.fb1_idx], ai_gain=gain, bias=bias
    )
    # Anti-windup: an integration unit's range is its joint's range (the MN clips there anyway), so a target
    # outside the limits cannot wind AU3 up while the reflex keeps pushing.
    m3s = ap.au3_motor
    au_new[0, m3s] = np.minimum(np.maximum(au_new[0, m3s], jmin), jmax)

    # ---------------------------------------------------------------- MN
    if om == 1:
        b = blend
        st = start_rad.tolist()
        loco_q = (home[0] + yaw, m1, m2, home[3] + twist + m3, m4, home[5] - yaw)
        relief = _relief(state.relief, obs.current_a, both_hold, s, roll_hold)
        q = np.array([(1.0 - b) * st[i] + b * (loco_q[i] + relief[i]) for i in range(6)])
        f_req, h_req = magnets(x2, s.em_overlap)
    else:
        relief = _NO_RELIEF  # a SISN drives the joints; LoCo starts again from no offset
        g4 = au_new[:, ap.au4]
        q = g4[0, :6] - g4[1, :6]
        f_req, h_req = bool(g4[0, 6] > 0.5), bool(g4[0, 7] > 0.5)
    q = np.minimum(np.maximum(q, jmin), jmax)
    if not f_req and not h_req:
        f_req, h_req = f0, h0
    em = (f_req or not hind_holds, h_req or not front_holds)

    # ---------------------------------------------------------------- Trace
    stidx = [-1.0] * N_SISN
    for i in np.flatnonzero(s_new).tolist():
        stidx[sp.owner[i]] = params.sisn_local_n[i]
    values = np.concatenate(
        (
            [
                l0,
                l1,
                l2,
                bend,
                bend_low,
                float(om),
                float(branch),
                float(run),
                float(landing_wait),
                speed,
                roll,
                o1,
                o2,
                v,
                an,
                td,
                terrain.theta,
                terrain.a_hind,
                terrain.dx,
                terrain.dz,
                terrain.pitch,
                relief[1],
                relief[2],
                relief[4],
                ovh_hind,
                ovh_front,
                clear_mm,
                1.0 if overhung else 0.0,
                fold,
                1.0 if roll_hold else 0.0,
            ],
            ipn,
            s_new,
            o_new,
            stidx,
            au_new.ravel(),
            q,
            [1.0 if em[0] else 0.0, 1.0 if em[1] else 0.0],
        )
    )
    for arr in (s_new, o_new, au_new, q):
        arr.flags.writeable = False  # State is immutable all the way down
    new = State(
        primed=True,
        ir_lp=(l0, l1, l2),
        ir_zeros=(zeros[0], zeros[1], zeros[2]),
        om=om,
        cand=cand,
        count=count,
        armed=armed,
        refractory=refractory,
        speed=speed,
        roll=roll,
        roll_hold=roll_hold,
        in_ds=in_ds,
        roll_ds=roll_ds,
        o1=o1,
        o2=o2,
        an=an,
        td=td,
        blend=blend,
        start_rad=start_rad,
        lp3=lp3,
        lp4=lp4,
        sisn_s=s_new,
        sisn_o=o_new,
        au=au_new,
        mn=q,
        em=em,
        run=run,
        branch=branch,
        twist=twist,
        terrain=terrain,
        prime_count=prime_count,
        relief=relief,
        overhang=(ovh_hind, ovh_front),
        overhung=overhung,
        fold=fold,
        clear_mm=clear_mm,
        front_wait=landing_wait,
    )
    return new, Command(joint_goal_rad=q.copy(), magnet_on=em), Trace(params.trace_names, values)


def _terrain_pose(t: Terrain, d_cpg: float, front_reach_m: float) -> tuple[float, float, float]:
    """LoCo's commanded relative pose (front sole in the hind-sole frame) before the swing lift and press;
    front_reach_m > 0 while the front foot swings, which then clears a concave bend (terrain.swing_point)."""
    if t.theta == 0.0:
        x, z, p = d_cpg + t.dx, 0.0, 0.0
    else:
        x, z, p = relative_pose(t.a_hind, t.a_front, t.theta, front_reach_m)
    return x, z + t.dz, p + t.pitch


def _terrain_wait(
    s: ControllerSettings,
    lp: LoCoParams,
    t: Terrain,
    ir: list[float],
    foot: int,
    holds: bool,
    z_err_m: float,
) -> tuple[Terrain, bool]:
    """One tick of a touch-down wait of `foot` (1 front, 2 hind): (terrain, press). `press` says whether
    the touch-down neuron presses the waiting foot this tick; `holds` whether it already holds on steel.

    - not holding: tip the foot about its own sole toward the pipe (filtered toe/heel IRs), and press;
    - not holding and stuck: toe and heel both touch (filtered IRs within terrain_touch_mm), or the press
      is blocked (z_err_m, the measured minus the commanded height of the front sole in the hind frame,
      stays terrain_block_m off): typically a sole bridging a concave corner (neither end can come closer,
      the inductive sensor in the middle stays off, and pressing only stalls the servos). No press; after
      terrain_bridge_ticks of it the foot steps again over terrain_restep_ticks: lifted, carried forward
      (onto the pipe ahead) and put down, then pressed as before; `bridge` counts those ticks;
    - holding (the other foot lets go meanwhile, as at every step): no press; tip until the filtered toe and
      heel IRs agree within terrain_flat_mm, or for at most terrain_flat_ticks; then the wait ends
      (landing 0), the next seated tick fits the model (fresh) and the CPG goes on.
    """
    raw_toe, raw_heel = (ir[3], ir[4]) if foot == 1 else (ir[5], ir[6])
    valid = raw_toe > 0.0 and raw_heel > 0.0  # an IR dropout says nothing about the tilt
    if t.landing != foot:
        t = replace(
            t,
            landing=foot,
            wait=0,
            bridge=0,
            restep=0,
            toe_mm=raw_toe if valid else 0.0,
            heel_mm=raw_heel if valid else 0.0,
        )
    g = s.terrain_ir_lp_gain
    toe = t.toe_mm + g * (raw_toe - t.toe_mm) if valid else t.toe_mm
    heel = t.heel_mm + g * (raw_heel - t.heel_mm) if valid else t.heel_mm
    t = replace(t, wait=t.wait + 1, toe_mm=toe, heel_mm=heel)
    sign = 1.0 if foot == 1 else -1.0  # front: away from the hind and up; hind: toward the front, up
    if holds:
        if abs(toe - heel) <= s.terrain_flat_mm or t.wait > s.terrain_flat_ticks:
            return replace(t, landing=0, wait=0, bridge=0, restep=0, fresh=True), False
        return _tip(s, lp, t, foot, toe - heel), False
    if t.restep > 0:  # stepping again: lift, carry, put down, a third of the ticks each
        n = s.terrain_restep_ticks
        k, third = t.restep - 1, max(1, n // 3)
        lift = s.terrain_restep_lift_m / third
        dz = t.dz + (sign * lift if k < third else (-sign * lift if k >= n - third else 0.0))
        dx = t.dx + (sign * s.terrain_restep_m / max(1, n - 2 * third) if third <= k < n - third else 0.0)
        return replace(t, dz=dz, dx=dx, dx_goal=dx, restep=t.restep + 1 if k < n - 1 else 0), False
    blocked = (z_err_m if foot == 1 else -z_err_m) > s.terrain_block_m
    if blocked or (toe <= s.terrain_touch_mm and heel <= s.terrain_touch_mm):
        bridge = t.bridge + 1
        if (
            bridge >= s.terrain_bridge_ticks
            and abs(t.dx + sign * s.terrain_restep_m) <= stretch_m(s, t.theta)[0] + 1e-9
        ):
            return replace(t, bridge=0, restep=1), False  # the caller drops the press as the step starts
        # still stuck, or no step left within the spacing offset's limit: wait, not pressed
        return _tip(s, lp, replace(t, bridge=min(bridge, s.terrain_bridge_ticks)), foot, toe - heel), False
    return _tip(s, lp, replace(t, bridge=max(0, t.bridge - 1)), foot, toe - heel), True


def _tip(s: ControllerSettings, lp: LoCoParams, t: Terrain, foot: int, toe_minus_heel_mm: float) -> Terrain:
    """Tip the landing foot about its own sole: toe farther than heel tips it toe down."""
    tip = s.terrain_pitch_rate_rad * _clip(
        deadband(toe_minus_heel_mm, s.terrain_ir_deadband_mm) / s.terrain_ir_full_mm, 1.0
    )
    lim = s.terrain_pitch_max_rad
    if foot == 1:
        return replace(t, pitch=_clip(t.pitch - tip, lim))
    # the hind tips toe down: the front, fixed in the world, turns toe up in the hind frame and rises by its
    # distance per rad (of the tip the pitch limit let through)
    pitch = _clip(t.pitch + tip, lim)
    return replace(t, pitch=pitch, dz=_clip(t.dz + lp.d0_m * (pitch - t.pitch), s.terrain_dz_max_m))


def prime_clear_m(s: ControllerSettings, bend_deg: float) -> float:
    """How far before the bend (sole centre, m) the front sole must stand for LoCo's pipe model to be primed:
    terrain_prime_front_clear_m (its toe pads still on the old pipe), less what leaves those pads at most
    terrain_prime_toe_rise_mm up the new pipe, so a shallow bend is primed nearer."""
    if s.terrain_prime_toe_rise_mm <= 0.0 or bend_deg <= 0.0:
        return s.terrain_prime_front_clear_m
    shrink_m = s.terrain_prime_toe_rise_mm / 1000.0 / math.tan(math.radians(bend_deg))
    return max(0.0, s.terrain_prime_front_clear_m - shrink_m)


def _steepness(s: ControllerSettings, theta_rad: float) -> float:
    """0 for bends up to terrain_clear_steep_from_deg, 1 from terrain_clear_steep_full_deg, linear between."""
    lo, hi = s.terrain_clear_steep_from_deg, s.terrain_clear_steep_full_deg
    return min(1.0, max(0.0, (abs(math.degrees(theta_rad)) - lo) / (hi - lo))) if hi > lo else 0.0


def clear_m(s: ControllerSettings, theta_rad: float) -> float:
    """How far (sole centre) a landing keeps from a bend of theta_rad: terrain_clear_m, rising linearly to
    terrain_clear_steep_m between the bends terrain_clear_steep_from_deg and terrain_clear_steep_full_deg."""
    return s.terrain_clear_m + _steepness(s, theta_rad) * (s.terrain_clear_steep_m - s.terrain_clear_m)


def stretch_m(s: ControllerSettings, theta_rad: float) -> tuple[float, float]:
    """(largest spacing offset, largest moved-landing spacing) on a bend of theta_rad, in m: those of a
    straight pipe (terrain_dx_max_m, terrain_spacing_max_m), growing on a concave bend as the clearance does
    to terrain_dx_max_steep_m and terrain_spacing_max_steep_m, so the feet can straddle it with M1 and M4
    off their limits."""
    f = _steepness(s, theta_rad) if theta_rad > 0.0 else 0.0
    return (
        s.terrain_dx_max_m + f * (s.terrain_dx_max_steep_m - s.terrain_dx_max_m),
        s.terrain_spacing_max_m + f * (s.terrain_spacing_max_steep_m - s.terrain_spacing_max_m),
    )


def _press(s: ControllerSettings, td: float, hind: bool) -> float:
    """One tick of the touch-down neuron's press, within touchdown_max_m: + the front foot, - the hind (m)."""
    if hind:
        return max(-s.touchdown_max_m, td - s.touchdown_rate_m)
    return min(s.touchdown_max_m, td + s.touchdown_rate_m)


def _clip(x: float, lim: float) -> float:
    return max(-lim, min(lim, x))


Pose = tuple[float, float, float]


def _front_poses(
    s: ControllerSettings, lp: LoCoParams, joint_rad: FloatArray, mn: FloatArray
) -> tuple[Pose, Pose]:
    """The front sole's (x, z, pitch) in the hind-sole frame: measured (present joints) and commanded (mn)."""
    measured = fk(
        float(joint_rad[1]),
        float(joint_rad[2]),
        float(joint_rad[4]),
        s.link1_m,
        s.link2_m,
        s.ankle_m,
        lp.offsets,
    )
    commanded = fk(float(mn[1]), float(mn[2]), float(mn[4]), s.link1_m, s.link2_m, s.ankle_m, lp.offsets)
    return measured, commanded


def _terrain_track(
    s: ControllerSettings,
    lp: LoCoParams,
    t: Terrain,
    mn: FloatArray,
    joint_rad: FloatArray,
    d_cpg: float,
    speed: float,
    free: tuple[bool, bool],
    lift_off: tuple[bool, bool],
    seated: bool,
    hind_loose: bool,
) -> tuple[Terrain, bool]:
    """One LoCo tick of the pipe model: (terrain, refit). free / lift_off: (front, hind) swings this tick /
    was released this tick; hind_loose: the hind foot does not hold (it swings or waits for steel).

    - seated (both feet hold), on the first seated tick after a touch-down wait (fresh), or while a bend is
      known and the measured relative pose (FK of the present joints) differs from the last command (FK of
      mn) beyond the dead bands: the model is fitted to the measurement, a bend between the feet
      (terrain.fit) or a straight pipe with the measured offsets. The fit reproduces the measured pose, so
      no servo is left straining against a seated foot; `refit` then clears the touch-down press. With no
      wait and no bend (every nominal run) nothing is fitted: fitting every double support changed the
      shipped scenarios' runs and lost trials (flange 9/10, +45 8/10, +90 8/10, seed 0).
    - the arc of the swinging foot follows the CPG's spacing, the stance foot's stays; once the hind is clear
      past the bend both feet are on its second segment, which is the straight pipe again (theta 0).
    - at lift-off, a landing predicted within terrain_clear_m of the bend is moved clear through the spacing
      offset (dx_goal), which dx follows at terrain_dx_rate_m per tick while a foot swings.
    """
    if t == STRAIGHT:  # the nominal case: nothing known, nothing to do (and no FK on the hot path)
        return t, False
    refit = False
    # A primed bend still ahead of both feet is not refitted: their seated pose is that of a straight pipe
    # and says nothing about it (refitting it there lost the bend, and the front foot stepped onto it).
    ahead = t.primed and t.a_front <= 0.0
    if seated and (t.fresh or (t.theta != 0.0 and not ahead)):
        (x_m, z_m, p_m), (x_c, z_c, p_c) = _front_poses(s, lp, joint_rad, mn)
        db_m, db_rad = s.terrain_dz_deadband_m, s.terrain_pitch_deadband_rad
        off = abs(x_m - x_c) > db_m or abs(z_m - z_c) > db_m or abs(p_m - p_c) > db_rad
        if t.fresh or (t.theta != 0.0 and off):
            refit = True
            bend = fit(x_m, z_m, p_m, s.terrain_min_pitch_rad)
            lim_x = s.terrain_dx_max_m
            if (
                bend is not None
                and abs(bend[0]) <= s.terrain_pitch_max_rad
                and abs(bend[2] - bend[1] - d_cpg) <= stretch_m(s, bend[0])[0] + s.terrain_fit_slack_m
            ):
                theta, a_h, a_f = bend
                dx = (a_f - a_h) - d_cpg
                t = Terrain(theta=theta, a_hind=a_h, a_front=a_f, dx=dx, dx_goal=dx)
            else:  # a straight pipe with the measured offsets, each within its limit
                dx = _clip(x_m - d_cpg, lim_x)
                t = Terrain(
                    dx=dx,
                    dx_goal=dx,
                    dz=_clip(z_m, s.terrain_dz_max_m),
                    pitch=_clip(p_m, s.terrain_pitch_max_rad),
                )
    clear = clear_m(s, t.theta)  # the bend is fixed from here on in this tick
    dx_max, spacing_max = stretch_m(s, t.theta)
    if t.theta == 0.0:
        dx_goal = 0.0 if t.dz == 0.0 and t.pitch == 0.0 else t.dx_goal
    else:
        dx_goal = t.dx_goal
        v_a, v_b = vrn(1.0, speed), vrn(-1.0, speed)
        d_e, d_c = lp.d0_m + s.stride_gain_m * max(v_a, v_b), lp.d0_m + s.stride_gain_m * min(v_a, v_b)
        if lift_off[0]:  # the front lands at the extended spacing
            a_land = landing_arc(t.a_hind + d_e + t.dx, clear, True)
            if a_land - t.a_hind > spacing_max:
                a_land = landing_arc(t.a_hind + d_e + t.dx, clear, False)
            dx_goal = a_land - t.a_hind - d_e
        elif lift_off[1]:  # the hind lands at the contracted spacing
            a_land = landing_arc(t.a_front - d_c - t.dx, clear, True)
            if t.a_front - a_land < s.terrain_spacing_min_m:
                a_land = landing_arc(t.a_front - d_c - t.dx, clear, False)
            dx_goal = t.a_front - a_land - d_c
    dx_goal = _clip(dx_goal, dx_max)
    dx = t.dx
    if free[0] or free[1]:
        r = s.terrain_dx_rate_m
        dx += _clip(dx_goal - dx, r)
    t = replace(t, dx=dx, dx_goal=dx_goal)
    if t.theta != 0.0:
        d = d_cpg + t.dx
        # the loose hind's arc (swinging or waiting for steel) follows the spacing behind the front; else
        # the front's ahead of the hind
        t = replace(t, a_hind=t.a_front - d) if hind_loose else replace(t, a_front=t.a_hind + d)
        if t.a_hind > clear and not hind_loose:  # both feet past the bend: straight again
            t = Terrain(dx=t.dx, dx_goal=0.0)
    return t, refit
