"""LoCo under an overhang (issue 5, session 20): the overhang neuron and the seat press (controller/core.py).

The overhang neuron low-passes the stance ankle's present current while LoCo holds by one foot (M1 while
only the hind foot holds, M4 while only the front does): about -2.5 A on a level pipe, 0 on a vertical one,
+1 to +2.3 A under a 15 to 45 deg overhang (measured, tests/test_transitions_overhang.py). Above
loco_overhang_current_a, a foot that lands (its magnet comes on) and holds is pressed on by the touch-down
neuron until its measured height stays terrain_seat_m off the command, and the other foot waits for that.
The plants here: `run` reads the joints at home whatever is commanded (the pipe stops the landed foot at
once), `run_following` reads them where the last command put them (nothing stops it: free air).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import controller as c
from tests.fakes import controller_obs as obs

P = c.load_params()
S = P.settings
OVER = S.loco_overhang_current_a + 1.0  # a reading well above the bound


def _amps(m1: float = 0.0, m4: float = 0.0) -> np.ndarray:
    return np.array([0.0, m1, 0.0, 0.0, m4, 0.0])


def _run(n: int, overhang: float, follow: bool) -> list[tuple[c.State, c.Command, c.Trace]]:
    """n ticks of crawling from home with the overhang neuron preset (no currents read: it holds)."""
    s = replace(c.initial_state(P, P.joint_home), overhang=overhang)
    mag, q = (True, True), P.joint_home.copy()
    out = []
    for _ in range(n):
        s, cmd, tr = c.step(P, s, replace(obs(), magnet_on=mag, joint_rad=q))
        mag = cmd.magnet_on
        if follow:
            q = cmd.joint_goal_rad.copy()
        out.append((s, cmd, tr))
    return out


def _first_landing(out: list[tuple[c.State, c.Command, c.Trace]], foot: int) -> int:
    """The tick at which foot (0 front, 1 hind) lands: its magnet command comes back on."""
    for i in range(1, len(out)):
        if out[i][1].magnet_on[foot] and not out[i - 1][1].magnet_on[foot]:
            return i
    raise AssertionError("no landing")


@pytest.mark.parametrize(("hind", "front", "ankle"), [(1.0, 0.0, 1), (0.0, 1.0, 4)])
def test_the_overhang_neuron_low_passes_the_stance_ankle_current_in_single_support(
    hind: float, front: float, ankle: int
) -> None:
    s0 = c.initial_state(P, P.joint_home)
    amps = _amps(m1=2.0, m4=-3.0)
    o = replace(obs(steel=(front, hind)), current_a=amps)
    s1, _, tr = c.step(P, s0, o)
    want = S.loco_overhang_gain * float(amps[ankle])
    assert s1.overhang == pytest.approx(want)
    assert tr["loco.overhang_a"] == pytest.approx(want)
    s2 = c.step(P, s1, o)[0]
    assert s2.overhang == pytest.approx(want + S.loco_overhang_gain * (float(amps[ankle]) - want))


def test_in_double_support_or_without_currents_the_overhang_neuron_holds() -> None:
    s0 = replace(c.initial_state(P, P.joint_home), overhang=1.5)
    both = c.step(P, s0, replace(obs(), current_a=_amps(m1=-2.0, m4=-2.0)))[0]
    assert both.overhang == 1.5
    blind = c.step(P, s0, obs(steel=(0.0, 1.0)))[0]  # single support, no currents read
    assert blind.overhang == 1.5


def test_under_an_overhang_a_landed_front_foot_in_free_air_is_pressed_up_to_the_limit() -> None:
    out = _run(400, OVER, follow=True)
    i = _first_landing(out, 0)
    td = [tr["loco.touchdown"] for _, _, tr in out[i : i + 60]]
    assert max(td) == pytest.approx(S.terrain_seat_max_m, abs=S.touchdown_rate_m)
    # the hind magnet stays on while the front foot is being seated
    seating = [k for k in range(i, i + 60) if out[k][0].terrain.seat == 1]
    released = next(k for k in range(i, len(out)) if not out[k][1].magnet_on[1])
    assert seating and released > seating[-1]


def test_under_an_overhang_the_press_stops_once_the_pipe_bears_on_the_foot() -> None:
    out = _run(400, OVER, follow=False)  # the joints stay put: the pipe stops the foot
    i = _first_landing(out, 0)
    td = [tr["loco.touchdown"] for _, _, tr in out[i : i + 60]]
    assert S.terrain_seat_m <= max(td) < S.terrain_seat_max_m / 2


def test_the_hind_foot_is_pressed_on_too() -> None:
    out = _run(400, OVER, follow=True)
    i = _first_landing(out, 1)
    td = [tr["loco.touchdown"] for _, _, tr in out[i : i + 60]]
    assert min(td) == pytest.approx(-S.terrain_seat_max_m, abs=S.touchdown_rate_m)


@pytest.mark.parametrize("overhang", [-2.5, 0.0, S.loco_overhang_current_a - 0.05])
def test_on_a_level_or_vertical_pipe_no_landing_is_pressed(overhang: float) -> None:
    out = _run(400, overhang, follow=True)
    assert _first_landing(out, 0) and _first_landing(out, 1)
    assert all(tr["loco.touchdown"] == 0.0 for _, _, tr in out)
    assert all(s.terrain.seat == 0 for s, _, _ in out)


def test_the_seat_press_off_leaves_crawling_as_it_was() -> None:
    p0 = c.load_params(c.ControllerSettings(terrain_seat_m=0.0))
    s = replace(c.initial_state(p0, p0.joint_home), overhang=OVER)
    mag, q = (True, True), p0.joint_home.copy()
    for _ in range(400):
        s, cmd, tr = c.step(p0, s, replace(obs(), magnet_on=mag, joint_rad=q))
        mag, q = cmd.magnet_on, cmd.joint_goal_rad.copy()
        assert tr["loco.touchdown"] == 0.0
