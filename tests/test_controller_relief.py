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


# --- SISN compliance (DEV 8b; sisnK.toml comply, ControllerSettings sisn_comply_*): while both feet hold, a
# running state's complying joint whose present current exceeds sisn_comply_current_a has its AU3 memory
# stepped sisn_comply_rate_rad against that current. SISN4's rolled seat (s8) complies on M3 and M4.
ROLLED = -3.12  # M3 rolled to about -pi (sisn4.toml s2), inside the limits so the step is not clipped


def _in_sisn4_s8(m3_rad: float = ROLLED) -> c.State:
    st_ = c.initial_state(P, np.array(P.joint_home))
    s8 = next(i for i, n in enumerate(P.sisn.state_names) if n.startswith("sisn4.s8:"))
    on = np.eye(len(st_.sisn_s))[s8]
    au = st_.au.copy()
    au[0, P.aun.au3_motor.start + 3] = m3_rad
    return replace(st_, om=2, run=4, sisn_s=on, sisn_o=np.zeros_like(on), au=au)


def _m3_memory(st_: c.State) -> float:
    return float(st_.au[0, P.aun.au3_motor.start + 3])


def test_sisn4s_rolled_seat_complies_on_m3_and_m4_as_the_data_says() -> None:
    s8 = next(i for i, n in enumerate(P.sisn.state_names) if n.startswith("sisn4.s8:"))
    assert P.sisn.comply[s8].tolist() == [0.0, 0.0, 0.0, 1.0, 1.0, 0.0]
    assert not P.sisn.comply[np.arange(len(P.sisn.state_names)) != s8].any()


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_complying_joint_steps_its_memory_against_its_current_while_both_feet_hold(sign: float) -> None:
    amps = sign * (S.sisn_comply_current_a + 0.2)
    pushed, _, _ = c.step(P, _in_sisn4_s8(), _obs(_amps(3, amps)))
    plain, _, _ = c.step(P, _in_sisn4_s8(), _obs(None))
    assert pushed.active_states(P) == plain.active_states(P)
    assert pushed.active_states(P)[0].startswith("sisn4.s8:")
    assert S.sisn_comply_rate_rad > 0.0  # shipped on
    assert _m3_memory(pushed) - _m3_memory(plain) == pytest.approx(-sign * S.sisn_comply_rate_rad)
    m = P.aun.au3_motor
    others = [m.start + k for k in range(6) if k != 3]
    assert np.allclose(pushed.au[0, others], plain.au[0, others])  # the other joints do not yield


def test_no_compliance_below_the_bound_on_one_foot_or_on_a_joint_the_state_does_not_list() -> None:
    plain = _m3_memory(c.step(P, _in_sisn4_s8(), _obs(None))[0])
    below = c.step(P, _in_sisn4_s8(), _obs(_amps(3, S.sisn_comply_current_a - 0.05)))[0]
    assert _m3_memory(below) == pytest.approx(plain)
    one_foot = c.step(P, _in_sisn4_s8(), _obs(_amps(3, -2.0), hind_steel=0.0))[0]
    assert _m3_memory(one_foot) == pytest.approx(plain)
    m1 = c.step(P, _in_sisn4_s8(), _obs(_amps(1, -2.0)))[0]  # M1 strains, but s8 complies on M3 and M4
    p1 = c.step(P, _in_sisn4_s8(), _obs(None))[0]
    assert np.allclose(m1.au[0, P.aun.au3_motor], p1.au[0, P.aun.au3_motor])


def test_compliance_stops_at_the_joint_limit() -> None:
    at_limit = _in_sisn4_s8(m3_rad=float(P.joint_min[3]))
    nxt = c.step(P, at_limit, _obs(_amps(3, 2.0)))[0]  # pushes M3 further negative, past its limit
    assert _m3_memory(nxt) == pytest.approx(float(P.joint_min[3]))
