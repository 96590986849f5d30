"""LoCo's roll hold (issue 5, session 25; ControllerSettings loco_roll_hold_rad, controller/core.py).

As a step lands, with the SPN's filtered roll at least loco_roll_hold_rad off the crown and no smaller than at
the same foot's last landing, LoCo lets neither foot go: the CPG waits in that double support, both magnets
stay on, MoSe starts no OM, and M0, M3 and M5 yield to their load. Latched until the roll reads under
loco_roll_resume_rad. Checked in a closed loop over the pure controller: each tick's magnet command is the
next tick's obs.magnet_on, both feet stand on steel, and the frontal IRs see a straight pipe (IR2 on it, IR0
and IR1 nothing).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import controller as c
from controller.settings import ControllerSettings

P = c.load_params()
S = P.settings
STRAIGHT_IR = [0.0, 0.0, 32.0, 4.0, 4.0, 4.0, 4.0]
DROP_IR = [400.0, 400.0, 400.0, 4.0, 4.0, 4.0, 4.0]  # IR0..IR2 all far: MoSe reads a drop ahead (OM 4)
Tick = tuple[tuple[bool, bool], bool, float, int]  # magnets commanded, roll hold, CPG o2, OM


def _obs(
    roll_rad: float, magnet_on: tuple[bool, bool], ir: list[float], current_a: list[float] | None
) -> c.Obs:
    return c.Obs(
        ir_mm=np.array(ir),
        steel=np.array([1.0, 1.0]),
        roll_rad=roll_rad,
        joint_rad=np.array(P.joint_home),
        magnet_on=magnet_on,
        current_a=None if current_a is None else np.array(current_a),
    )


def _run(
    rolls: list[float],
    st: c.State | None = None,
    params: c.Params = P,
    ir: list[float] = STRAIGHT_IR,
    current_a: list[float] | None = None,
) -> tuple[c.State, list[Tick]]:
    st = st or replace(c.initial_state(params, np.array(params.joint_home)), blend=1.0)
    mag = st.em
    out: list[Tick] = []
    for roll in rolls:
        st, cmd, trace = c.step(params, st, _obs(roll, mag, ir, current_a))
        mag = cmd.magnet_on
        out.append((mag, trace["loco.roll_hold"] > 0.5, trace["loco.cpg.o2"], st.om))
    return st, out


def _released_after(ticks: list[Tick], first: int) -> bool:
    return any(m != (True, True) for m, _, _, _ in ticks[first:])


@pytest.mark.parametrize("roll", [0.0, 0.06])
def test_below_the_bound_the_gait_goes_on(roll: float) -> None:
    _, ticks = _run([roll] * 600)
    assert not any(h for _, h, _, _ in ticks)
    assert _released_after(ticks, 300)


def _landings(ticks: list[Tick]) -> list[int]:
    """Ticks whose magnet command puts the swinging foot down (both on after one off)."""
    return [
        i for i in range(1, len(ticks)) if ticks[i][0] == (True, True) and ticks[i - 1][0] != (True, True)
    ]


def test_rolled_past_the_bound_both_feet_hold_from_the_third_landing() -> None:
    _, ticks = _run([S.loco_roll_hold_rad + 0.005] * 900)
    holds = [i for i, (_, h, _, _) in enumerate(ticks) if h]
    assert holds, "the hold never started"
    first = holds[0]
    # the tick after a landing (the first with both magnets on), and the third landing: the first two have
    # no earlier landing of the same foot to compare the roll with
    landed = _landings(ticks[:first])
    assert len(landed) == 3 and landed[-1] == first - 1
    assert holds == list(range(first, 900))  # latched from then on
    assert all(m == (True, True) for m, _, _, _ in ticks[first:])
    assert len({o2 for _, _, o2, _ in ticks[first:]}) == 1  # the CPG waits where it was
    assert all(om == 1 for *_, om in ticks)


def test_a_roll_that_comes_back_at_every_landing_is_no_reason_to_hold() -> None:
    # 0.17 rad (10 deg) coming back 0.0002 rad a tick, about 0.015 a landing, as the AN crab brings it back
    # on a level pipe (test_controller_sim.py); held level at 0.17 instead, the hold starts
    coming_back = [0.17 - 0.0002 * k for k in range(450)]
    _, ticks = _run(coming_back)
    assert coming_back[-1] > S.loco_roll_hold_rad
    assert len(_landings(ticks)) >= 4 and not any(h for _, h, _, _ in ticks)
    _, level = _run([0.17] * 500)
    assert any(h for _, h, _, _ in level)


def test_the_hold_is_latched_until_the_roll_reads_under_the_resume_bound() -> None:
    st, ticks = _run([S.loco_roll_hold_rad + 0.005] * 600)
    assert ticks[-1][1]
    between = (S.loco_roll_resume_rad + S.loco_roll_hold_rad) / 2
    st, ticks = _run([between] * 300, st)
    assert all(h for _, h, _, _ in ticks) and not _released_after(ticks, 0)
    _, ticks = _run([S.loco_roll_resume_rad - 0.02] * 300, st)
    assert not ticks[-1][1]
    assert _released_after(ticks, 0)


def test_mose_starts_no_om_while_the_hold_lasts() -> None:
    held, ticks = _run([S.loco_roll_hold_rad + 0.005] * 600)
    assert ticks[-1][1]
    _, during = _run([S.loco_roll_hold_rad + 0.005] * 200, held, ir=DROP_IR)
    assert all(om == 1 for *_, om in during)
    _, plain = _run([0.0] * 200, replace(held, roll_hold=False, roll=0.0), ir=DROP_IR)
    assert any(om == 4 for *_, om in plain)  # the same IRs start OM 4 without the hold


@pytest.mark.parametrize("joint", [0, 3, 5])
def test_during_the_hold_the_yaw_and_roll_joints_yield_to_their_load(joint: int) -> None:
    held, ticks = _run([S.loco_roll_hold_rad + 0.005] * 600)
    assert ticks[-1][1]
    amps = [0.0] * 6
    amps[joint] = S.loco_roll_hold_current_a + 0.3
    eased, _ = _run([S.loco_roll_hold_rad + 0.005] * 5, held, current_a=amps)
    assert eased.relief[joint] == pytest.approx(held.relief[joint] - 5 * S.loco_relief_rate_rad)
    # without the hold the same current eases nothing on those joints (test_controller_relief.py)
    free, _ = _run([0.0] * 5, replace(held, roll_hold=False, roll=0.0), current_a=amps)
    assert free.relief[joint] == pytest.approx(held.relief[joint])


def test_a_zero_bound_turns_the_hold_off() -> None:
    off = replace(P, settings=replace(S, loco_roll_hold_rad=0.0))
    _, ticks = _run([0.3] * 600, params=off)
    assert not any(h for _, h, _, _ in ticks)
    assert _released_after(ticks, 300)


def test_a_resume_bound_not_below_the_hold_bound_is_refused_by_name() -> None:
    bad = replace(ControllerSettings(), loco_roll_resume_rad=0.08)
    with pytest.raises(ValueError, match="loco_roll_resume_rad"):
        bad.validate()
    replace(bad, loco_roll_hold_rad=0.0).validate()  # no hold: nothing to resume from
