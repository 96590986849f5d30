"""LoCo under an overhang (issue 5, session 20): the overhang neurons, the seat press and the fold (core.py).

Two overhang neurons low-pass the stance ankle's present current while LoCo holds by one foot, in mid-swing
with the free foot clear of the pipe: M1's while only the hind foot holds, M4's while only the front does
(level pipe about -2.9 / -2.5 A, vertical +0.4 / -0.4, 45 deg overhang +2.3 / +1.6, measured in the simulated
world, README). LoCo is overhung (latched) once either reads above its on bound, and stays so until both read
below their off bounds. Overhung, a foot that lands (its magnet comes on) and holds is pressed on by the
touch-down neuron until its measured height stays terrain_seat_m off the command, and the other foot waits for
that; and the fold grows, in single support, toward loco_overhang_fold_m taken off the CPG's spacing. The
plants here: `run` reads the joints at home whatever is commanded (the pipe stops the landed foot at once),
`run_following` reads them where the last command put them (nothing stops it: free air).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import controller as c
from controller.loco import fk
from tests.fakes import controller_obs as obs

P = c.load_params()
S = P.settings
OVER = (S.loco_overhang_m1_on_a + 1.0, S.loco_overhang_m4_on_a + 1.0)  # well above both on bounds


def _amps(m1: float = 0.0, m4: float = 0.0) -> np.ndarray:
    return np.array([0.0, m1, 0.0, 0.0, m4, 0.0])


def _run(
    n: int, overhang: tuple[float, float], follow: bool, overhung: bool = False
) -> list[tuple[c.State, c.Command, c.Trace]]:
    """n ticks of crawling from home with the overhang neurons preset (no currents read: they hold)."""
    s = replace(c.initial_state(P, P.joint_home), overhang=overhang, overhung=overhung)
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


CLEAR_MM = 20.0  # the swinging foot's toe and heel IRs, well clear of the pipe


def _mid_swing(k: int, clear_mm: float = CLEAR_MM) -> c.State:
    """At home, the CPG in the middle of the swing of the foot that k's neuron does not stand on (k = 0: the
    hind neuron, the front foot swings), its clearance filter settled at clear_mm."""
    s0 = c.initial_state(P, P.joint_home)
    o2 = P.loco.cpg_amp * (
        0.9 if k == 0 else -0.9
    )  # front swings while o2n > overlap, the hind below -overlap
    return replace(s0, o1=0.0, o2=o2, clear_mm=clear_mm)


def _swing_obs(k: int, amps: np.ndarray, free_ir_mm: float = CLEAR_MM) -> c.Obs:
    """Single support on the stance foot of neuron k, the free foot's toe and heel IRs at free_ir_mm."""
    ir = [0.0, 0.0, 28.0, 4.0, 4.0, 4.0, 4.0]
    if k == 0:
        ir[3] = ir[4] = free_ir_mm
    else:
        ir[5] = ir[6] = free_ir_mm
    hind = 1.0 if k == 0 else 0.0
    o = obs(ir=tuple(ir), steel=(1.0 - hind, hind), magnets=(hind == 0.0, hind == 1.0))
    return replace(o, current_a=amps)


@pytest.mark.parametrize("k", [0, 1])
def test_the_overhang_neurons_read_only_in_mid_swing_with_the_free_foot_clear(k: int) -> None:
    amps = _amps(m1=2.0, m4=2.0)
    assert c.step(P, _mid_swing(k), _swing_obs(k, amps))[0].overhang[k] > 0.0
    early = replace(_mid_swing(k), o1=P.loco.cpg_amp, o2=0.0)  # the CPG at the start of the window
    assert c.step(P, early, _swing_obs(k, amps))[0].overhang[k] == 0.0
    skimming = _mid_swing(k, clear_mm=S.loco_overhang_clear_mm - 2.0)
    assert c.step(P, skimming, _swing_obs(k, amps, free_ir_mm=6.0))[0].overhang[k] == 0.0


def test_the_clearance_filter_low_passes_the_free_foot_over_a_swing_and_restarts_in_double_support() -> None:
    s1 = c.step(P, _mid_swing(0, clear_mm=10.0), _swing_obs(0, _amps(), free_ir_mm=20.0))[0]
    assert s1.clear_mm == pytest.approx(10.0 + S.terrain_ir_lp_gain * 10.0)
    dropout = c.step(P, _mid_swing(0, clear_mm=10.0), _swing_obs(0, _amps(), free_ir_mm=0.0))[0]
    assert dropout.clear_mm == 10.0
    assert c.step(P, _mid_swing(0, clear_mm=10.0), obs())[0].clear_mm == 0.0  # both feet hold


@pytest.mark.parametrize("k", [0, 1])  # 0: the hind neuron (the hind foot holds alone), 1: the front one
def test_each_overhang_neuron_low_passes_its_stance_ankle_current_in_its_own_single_support(k: int) -> None:
    s0 = _mid_swing(k)
    amps = _amps(m1=2.0, m4=-3.0)
    o = _swing_obs(k, amps)
    s1, _, tr = c.step(P, s0, o)
    reading = float(amps[1] if k == 0 else amps[4])
    want = S.loco_overhang_gain * reading
    assert s1.overhang[k] == pytest.approx(want) and s1.overhang[1 - k] == 0.0
    assert tr["loco.overhang.hind_a" if k == 0 else "loco.overhang.front_a"] == pytest.approx(want)
    s2 = c.step(P, s1, o)[0]
    assert s2.overhang[k] == pytest.approx(want + S.loco_overhang_gain * (reading - want))


def test_in_double_support_or_without_currents_the_overhang_neurons_hold() -> None:
    s0 = replace(c.initial_state(P, P.joint_home), overhang=(1.5, 0.5))
    both = c.step(P, s0, replace(obs(), current_a=_amps(m1=-2.0, m4=-2.0)))[0]
    assert both.overhang == (1.5, 0.5)
    blind = c.step(P, s0, obs(steel=(0.0, 1.0), magnets=(False, True)))[0]  # single support, no currents
    assert blind.overhang == (1.5, 0.5)
    # a front IND that flickers off with both magnets on is no swing
    flicker = c.step(P, s0, replace(obs(steel=(0.0, 1.0)), current_a=_amps(m1=3.0)))[0]
    assert flicker.overhang == (1.5, 0.5)


@pytest.mark.parametrize(
    ("readings", "before", "after"),
    [
        ((S.loco_overhang_m1_on_a + 0.1, -2.5), False, True),  # the hind neuron alone turns it on
        ((-2.9, S.loco_overhang_m4_on_a + 0.1), False, True),  # the front one alone too
        ((S.loco_overhang_m1_on_a - 0.1, S.loco_overhang_m4_on_a - 0.1), False, False),
        ((S.loco_overhang_m1_off_a + 0.1, S.loco_overhang_m4_off_a - 0.1), True, True),  # latched
        ((S.loco_overhang_m1_off_a - 0.1, S.loco_overhang_m4_off_a + 0.1), True, True),
        ((S.loco_overhang_m1_off_a - 0.1, S.loco_overhang_m4_off_a - 0.1), True, False),  # both below: off
    ],
)
def test_overhung_is_latched_between_the_on_and_off_bounds(
    readings: tuple[float, float], before: bool, after: bool
) -> None:
    s0 = replace(c.initial_state(P, P.joint_home), overhang=readings, overhung=before)
    s1, _, tr = c.step(P, s0, obs())
    assert s1.overhung is after
    assert tr["loco.overhung"] == (1.0 if after else 0.0)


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


@pytest.mark.parametrize("overhang", [(-2.9, -2.5), (0.4, -0.4)])
def test_on_a_level_or_vertical_pipe_no_landing_is_pressed_and_nothing_folds(
    overhang: tuple[float, float],
) -> None:
    out = _run(400, overhang, follow=True)
    assert _first_landing(out, 0) and _first_landing(out, 1)
    assert all(tr["loco.touchdown"] == 0.0 for _, _, tr in out)
    assert all(s.terrain.seat == 0 and s.fold == 0.0 and not s.overhung for s, _, _ in out)


def test_the_seat_press_off_leaves_crawling_as_it_was() -> None:
    p0 = c.load_params(c.ControllerSettings(terrain_seat_m=0.0))
    s = replace(c.initial_state(p0, p0.joint_home), overhang=OVER)
    mag, q = (True, True), p0.joint_home.copy()
    for _ in range(400):
        s, cmd, tr = c.step(p0, s, replace(obs(), magnet_on=mag, joint_rad=q))
        mag, q = cmd.magnet_on, cmd.joint_goal_rad.copy()
        assert tr["loco.touchdown"] == 0.0


def _fold_step(overhang: tuple[float, float], fold: float, steel: tuple[float, float]) -> c.State:
    s0 = replace(c.initial_state(P, P.joint_home), overhang=overhang, fold=fold)
    magnets = (steel[0] > 0.0, steel[1] > 0.0)
    return c.step(P, s0, obs(steel=steel, magnets=magnets))[0]  # no currents read: the neuron holds


@pytest.mark.parametrize("steel", [(0.0, 1.0), (1.0, 0.0)])
def test_under_an_overhang_the_fold_grows_while_a_foot_swings_up_to_its_limit(
    steel: tuple[float, float],
) -> None:
    grown = _fold_step(OVER, 0.0, steel)
    assert grown.fold == pytest.approx(S.loco_overhang_fold_rate_m)
    near = S.loco_overhang_fold_m - S.loco_overhang_fold_rate_m / 2
    assert _fold_step(OVER, near, steel).fold == pytest.approx(S.loco_overhang_fold_m)


def test_in_double_support_the_fold_holds_whatever_the_neurons_read() -> None:
    assert _fold_step(OVER, 0.02, (1.0, 1.0)).fold == 0.02
    assert _fold_step((-2.9, -2.5), 0.02, (1.0, 1.0)).fold == 0.02


def test_once_no_longer_overhung_the_fold_shrinks_while_a_foot_swings() -> None:
    assert _fold_step((-2.9, -2.5), 0.05, (0.0, 1.0)).fold == pytest.approx(
        0.05 - S.loco_overhang_fold_rate_m
    )


def test_the_fold_shortens_the_feet_spacing_the_cpg_asks_for() -> None:
    s0 = replace(c.initial_state(P, P.joint_home), blend=1.0)
    plain = c.step(P, s0, obs())[1]
    folded = c.step(P, replace(s0, fold=0.05), obs())[1]
    x_plain = fk(*(plain.joint_goal_rad[[1, 2, 4]]), S.link1_m, S.link2_m, S.ankle_m, P.loco.offsets)[0]
    x_fold = fk(*(folded.joint_goal_rad[[1, 2, 4]]), S.link1_m, S.link2_m, S.ankle_m, P.loco.offsets)[0]
    assert x_plain - x_fold == pytest.approx(0.05, abs=1e-4)
