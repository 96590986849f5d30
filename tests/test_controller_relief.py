"""LoCo's current relief (issue 5, session 13; ControllerSettings loco_relief_*, controller/core.py).

While both feet hold, a pitch joint (M1, M2, M4) whose present current exceeds loco_relief_current_a has
its goal stepped loco_relief_rate_rad per tick against that current, up to loco_relief_max_rad; in single
support the offset decays by loco_relief_decay per tick. Checked one tick at a time from LoCo fully
blended in (the start-up blend would hide the offset), against the same tick without currents.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import controller as c

P = c.load_params()
S = P.settings


def _state(relief: tuple[float, ...] = (0.0,) * 6, om: int = 1) -> c.State:
    st_ = c.initial_state(P, np.array(P.joint_home))
    return replace(st_, blend=1.0, relief=relief, om=om)


def _obs(current_a: list[float] | None, hind_steel: float = 1.0) -> c.Obs:
    return c.Obs(
        ir_mm=np.array([400.0, 400.0, 400.0, 4.0, 4.0, 4.0, 4.0]),
        steel=np.array([1.0, hind_steel]),
        roll_rad=0.0,
        joint_rad=np.array(P.joint_home),
        magnet_on=(True, True),
        current_a=None if current_a is None else np.array(current_a),
    )


def _amps(j: int, a: float) -> list[float]:
    out = [0.0] * 6
    out[j] = a
    return out


@pytest.mark.parametrize("joint", [1, 2, 4])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_straining_pitch_joint_in_double_support_eases_its_goal_against_its_current(
    joint: int, sign: float
) -> None:
    amps = sign * (S.loco_relief_current_a + 0.5)
    eased, cmd, trace = c.step(P, _state(), _obs(_amps(joint, amps)))
    _, plain, _ = c.step(P, _state(), _obs(None))
    want = -sign * S.loco_relief_rate_rad
    assert want != 0.0  # the shipped relief is on
    assert eased.relief[joint] == pytest.approx(want)
    assert cmd.joint_goal_rad[joint] - plain.joint_goal_rad[joint] == pytest.approx(want)
    others = [k for k in range(6) if k != joint]
    assert np.allclose(cmd.joint_goal_rad[others], plain.joint_goal_rad[others])
    assert trace[f"loco.relief.M{joint}_rad"] == pytest.approx(want)


def test_below_the_bound_and_on_the_yaw_and_roll_joints_nothing_eases() -> None:
    below = c.step(P, _state(), _obs(_amps(2, S.loco_relief_current_a - 0.1)))[0]
    assert below.relief == (0.0,) * 6
    for j in (0, 3, 5):
        assert c.step(P, _state(), _obs(_amps(j, 4.0)))[0].relief == (0.0,) * 6


def test_the_offset_is_capped_and_held_while_both_feet_hold() -> None:
    near = -(S.loco_relief_max_rad - S.loco_relief_rate_rad / 2)
    st_ = _state((0.0, 0.0, near, 0.0, 0.0, 0.0))
    capped = c.step(P, st_, _obs(_amps(2, 4.0)))[0]
    assert capped.relief[2] == pytest.approx(-S.loco_relief_max_rad)
    held = c.step(P, capped, _obs(_amps(2, 1.0)))[0]  # no longer straining: the offset stays
    assert held.relief[2] == pytest.approx(-S.loco_relief_max_rad)


def test_the_offset_decays_once_a_foot_is_free_and_a_sisn_starts_from_none() -> None:
    st_ = _state((0.0, 0.05, -0.1, 0.0, 0.02, 0.0))
    free = c.step(P, st_, _obs(_amps(2, 4.0), hind_steel=0.0))[0]  # the hind foot holds no steel
    assert free.relief == pytest.approx(
        (0.0, 0.05 * S.loco_relief_decay, -0.1 * S.loco_relief_decay, 0.0, 0.02 * S.loco_relief_decay, 0.0)
    )
    s8 = next(i for i, n in enumerate(P.sisn.state_names) if n.startswith("sisn1.s8:"))
    on = np.eye(len(st_.sisn_s))[s8]  # SISN1 reaching (OM 3): a SISN drives the joints
    in_sisn = replace(st_, om=3, sisn_s=on, sisn_o=on, au=np.zeros_like(st_.au))
    nxt = c.step(P, in_sisn, _obs(_amps(2, 4.0)))[0]
    assert nxt.om == 3 and nxt.relief == (0.0,) * 6


def test_a_zero_rate_turns_the_relief_off() -> None:
    off = replace(P, settings=replace(S, loco_relief_rate_rad=0.0))
    st_ = replace(c.initial_state(off, np.array(off.joint_home)), blend=1.0)
    assert c.step(off, st_, _obs(_amps(2, 4.0)))[0].relief == (0.0,) * 6
