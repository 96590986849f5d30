"""Autonomous concave-corner transitions (issue 5, SISN1 / SISN0) through the daemon stack over MuJoCo.

exp1-plus45 runs with the shipped weights and settings: MoSe must tell the +45 bevel from a flange (OM 3,
not OM 5) by itself, from the filtered frontal IRs, and SISN1 must carry the robot across. exp1-plus90:
MoSe picks OM 2 and SISN0 climbs onto the wall (sisn0.toml DEV 7b); a 75-degree bevel is OM 3, told from
a wall by the bend-angle neuron, and SISN1's very steep branch crosses it (sisn1.toml DEV 7g), on a 78-degree
one without prying the front foot open as the hind foot swings and on a 76-degree one with the hind foot
seated flat enough to hold the robot alone (DEV 7k); an 80-degree
bevel is OM 2 and crossed the same way as the wall (DEV 7e), and so is an 85-degree one on a draw where
lifting the hind foot peeled the front (DEV 7f; that a foot stays attached there is a strict xfail). A
37-degree bevel is crossed by SISN1's shallow branch, chosen from the seated soles (DEV 7j). On
a 95- and a 100-degree wall leaning over the robot (built with hal.sim.with_bend, not shipped) SISN0 runs its
leaning wall's branch (DEV 7h), on a 101-degree overhang read at 100 degrees its late leaning wall's (DEV 7l),
and on a 103-degree overhang its overhang branch (DEV 7c), with M0 yawed in the lift for a robot that
arrives rolled (DEV 7m). exp1-plus135 is
SISN4's (sisn4.toml DEV 8): it reads the overhang from M2's load at the rolled seat and runs its overhang
branch (DEV 8c), then LoCo crawls on under it, and so from 104.5 degrees (a 108-degree draw where the hind
release used to peel the front foot); tests/test_transitions_plus135.py crosses +135 from a descent.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import controller as c
from tests.sim_trials import bend_variant, one_trial

pytestmark = pytest.mark.skipif(importlib.util.find_spec("mujoco") is None, reason="needs mujoco")


def _crossed_cleanly(trial: dict[str, Any], *, om: int) -> None:
    """One transition, by OM `om`, crossed; the trial reached the goal with a foot attached at every tick and
    the controller never asked to drop the last one."""
    assert [(t["om"], t["success"]) for t in trial["transitions"]] == [(om, True)], trial["failure"]
    assert trial["success"], trial["failure"]
    assert trial["min_attached_feet"] >= 1 and trial["interlock_refusals"] == 0


def _crossed_with_a_foot_always_attached(trial: dict[str, Any], *, om: int) -> None:
    """`_crossed_cleanly`, and by the world's ground truth no tick had both feet off the pipe."""
    _crossed_cleanly(trial, om=om)
    assert trial["no_foot_ticks"] == 0, trial["first_no_foot"]


@pytest.fixture(scope="module")
def plus45() -> dict[str, Any]:
    return one_trial("exp1-plus45")


def test_the_robot_climbs_onto_the_45_degree_pipe_and_reaches_the_goal(plus45: dict[str, Any]) -> None:
    assert plus45["success"], plus45["reason"]


def test_one_foot_is_attached_at_every_tick_of_the_plus45_crossing(plus45: dict[str, Any]) -> None:
    assert plus45["min_attached_feet"] >= 1


def test_the_controller_never_asks_to_drop_the_last_foot_at_plus45(plus45: dict[str, Any]) -> None:
    assert plus45["interlock_refusals"] == 0


def test_mose_picks_sisn1_and_it_hands_back_to_crawling(plus45: dict[str, Any]) -> None:
    assert [(t["om"], t["success"]) for t in plus45["transitions"]] == [(3, True)]


def test_the_plus45_crossing_is_no_slower_than_the_papers_87_s(plus45: dict[str, Any]) -> None:
    (t,) = plus45["transitions"]
    assert t["duration_s"] <= 87.0
    assert t["distance_mm"] > 300.0  # the rear foot ends on the rising pipe, not stepped in place


@pytest.fixture(scope="module")
def plus90() -> dict[str, Any]:
    return one_trial("exp1-plus90")


def test_the_robot_climbs_onto_the_90_degree_wall_and_reaches_the_goal(plus90: dict[str, Any]) -> None:
    assert plus90["success"], plus90["failure"]


def test_one_foot_is_attached_at_every_tick_of_the_plus90_crossing(plus90: dict[str, Any]) -> None:
    assert plus90["min_attached_feet"] >= 1


def test_the_controller_never_asks_to_drop_the_last_foot_at_plus90(plus90: dict[str, Any]) -> None:
    assert plus90["interlock_refusals"] == 0


def test_mose_picks_sisn0_at_plus90_and_it_hands_back_to_crawling(plus90: dict[str, Any]) -> None:
    assert [(t["om"], t["success"]) for t in plus90["transitions"]] == [(2, True)]


def test_the_plus90_crossing_is_no_slower_than_the_papers_87_s(plus90: dict[str, Any]) -> None:
    (t,) = plus90["transitions"]
    assert t["duration_s"] <= 87.0
    assert t["distance_mm"] > 500.0  # the rear foot ends on the wall, not stepped in place


def test_an_80_degree_bevel_is_climbed_by_sisn0_with_a_foot_attached_at_every_tick() -> None:
    # MoSe reads a wall leaning back 10 deg as OM 2; the fold of s12 raises M1 as it folds so the sole still
    # reaches it (sisn0.toml DEV 7e), and the hind swing holds M4 so the front heel does not peel.
    trial = one_trial(bend_variant("exp1-plus45", 80.0))
    _crossed_cleanly(trial, om=2)


def test_a_79_degree_bevel_read_as_a_wall_lands_the_hind_foot_on_it_not_on_the_corner() -> None:
    # sisn0.toml DEV 7i: with the hind swing of s20 ending at M2 1.62 this draw (seed 0, trial 0; SISN0 runs,
    # the bend reads above SISN1's 79.5) brought the hind foot down on the corner in s22 and M2 overloaded.
    trial = one_trial(bend_variant("exp1-plus45", 79.0))
    _crossed_cleanly(trial, om=2)


def test_a_37_degree_bevel_is_crossed_by_sisn1s_shallow_branch() -> None:
    # sisn1.toml DEV 7j: with the 45-degree keyframes this draw (seed 0, trial 0) dragged the released hind
    # foot along the old pipe in the swing (s14) and M4 overloaded; the seated soles span ~38 deg, so from
    # the landing on SISN1 presses from the measured pose and folds M2 slower in the swing.
    trial = one_trial(bend_variant("exp1-plus45", 37.0))
    _crossed_cleanly(trial, om=3)


def test_sisn1_contracts_over_a_37_degree_bevel_with_a_foot_attached_at_every_tick() -> None:
    # sisn1.toml [W_E_rs] head_look_up: this draw (seed 1 trial 1) dragged the released hind foot along the
    # pipe in s2 with M2 at stall, and the front foot, gripped just after sliding back, peeled: 44 ticks
    # without a foot attached, then an M1 overload in s12. M2 now folds faster, so the hind foot lifts first.
    trial = one_trial(bend_variant("exp1-plus45", 37.0), seed=1, trial=1)
    _crossed_with_a_foot_always_attached(trial, om=3)


@pytest.fixture(scope="module")
def plus85() -> dict[str, Any]:
    # Seed 17 draws a trial in which the 3.5 cm hind lift of s18 (before sisn0.toml DEV 7f) pried the front
    # toe off the 85 deg wall and the robot fell in the swing; skimming the hind toward the wall crosses it.
    return one_trial(bend_variant("exp1-plus90", 85.0), seed=17)


def test_an_85_degree_bevel_is_climbed_where_lifting_the_hind_foot_peeled(plus85: dict[str, Any]) -> None:
    assert [(t["om"], t["success"]) for t in plus85["transitions"]] == [(2, True)], plus85["failure"]
    assert plus85["success"], plus85["failure"]
    assert plus85["interlock_refusals"] == 0


@pytest.mark.xfail(
    strict=True,
    reason="the front toe still pries open while the hind heel drags in s18: IND0 drops for 0.2 s, so no "
    "foot counts as attached for those ticks (sisn0.toml DEV 7f; 3 of 50 trials at +85)",
)
def test_the_85_degree_crossing_keeps_a_foot_attached_at_every_tick(plus85: dict[str, Any]) -> None:
    assert plus85["min_attached_feet"] >= 1


def test_a_sisn_without_a_branch_table_loads_exactly_its_own_keyframes(tmp_path: Path) -> None:
    data = Path(c.__file__).parent / "data"
    for f in data.glob("*.toml"):  # every SISN with a [branch] table or tables (sisn0, sisn1) loses them
        text = f.read_text()
        for table in ("\n[branch]\n", "\n[[branch]]\n"):
            if table in text:
                text = text[: text.index(table)] + "\n"
        (tmp_path / f.name).write_text(text)
    shipped, plain = c.load_params(), c.load_params(data_dir=tmp_path)
    assert plain.aun.branches == ((), (), (), (), ())
    assert np.array_equal(plain.aun_w_in, shipped.aun_w_in)
    assert np.array_equal(plain.aun_w_rs, shipped.aun_w_rs)


@pytest.fixture(scope="module")
def plus75() -> dict[str, Any]:
    # IR1 reads a 75 deg bevel inside OM 2's IR box; the bend-angle neuron makes it OM 3 (before: OM 2 and a
    # failed wall sequence), and SISN1 runs its very steep branch (sisn1.toml DEV 7g).
    return one_trial(bend_variant("exp1-plus45", 75.0))


def test_a_75_degree_bevel_is_crossed_by_sisn1_and_the_robot_reaches_the_goal(plus75: dict[str, Any]) -> None:
    assert [(t["om"], t["success"]) for t in plus75["transitions"]] == [(3, True)], plus75["failure"]
    assert plus75["success"], plus75["failure"]
    assert plus75["min_attached_feet"] >= 1 and plus75["interlock_refusals"] == 0


def test_the_hind_swing_off_a_78_degree_seat_does_not_pry_the_front_foot_open() -> None:
    # sisn1.toml DEV 7k: M2 alone swung the released hind foot's heel into the old pipe, and the pipe pried
    # the front sole 4.1 mm open at its lower end: this draw (seed 0, trial 4) crossed with 10 ticks without
    # a foot attached in s14. The swing now raises the apex with M4 as M2 folds.
    trial = one_trial(bend_variant("exp1-plus45", 78.0), trial=4)
    _crossed_with_a_foot_always_attached(trial, om=3)


def test_the_hind_foot_seats_flat_enough_on_a_76_degree_pipe_to_hold_the_robot_alone() -> None:
    # aun.toml hind_exteroceptive_reflex: with the published 5 mm band the hind foot seated toe up 1.4 deg,
    # on its heel pads, and peeled when the front foot let go (s20) on this draw (seed 0, trial 7).
    trial = one_trial(bend_variant("exp1-plus45", 76.0), trial=7)
    _crossed_with_a_foot_always_attached(trial, om=3)


def test_the_hind_press_on_a_39_degree_pipe_does_not_pry_the_seated_foot_off() -> None:
    # sisn1.toml [W_E_rs] turn_around_2: the press turned M1 at the reflex's rate plus turn_around_2's shared
    # 0.01 rad/tick, so a noise-fired tick pried the seated hind foot 2.3 mm off, and on this draw (seed 0,
    # trial 4) no foot was attached for a tick as the front foot let go.
    trial = one_trial(bend_variant("exp1-plus45", 39.0), trial=4)
    _crossed_with_a_foot_always_attached(trial, om=3)


def test_a_95_degree_wall_leaning_over_the_robot_is_crossed_by_sisn0s_leaning_wall_branch() -> None:
    # The wall's keyframes drove the front housing into a +95 wall in the reach (sisn0.s8), and the overhang
    # branch's fold stuck (0/20 each); the leaning wall's branch contracts the hind to 0.235 m (DEV 7h).
    trial = one_trial(bend_variant("exp1-plus90", 95.0))
    _crossed_cleanly(trial, om=2)


@pytest.fixture(scope="module")
def plus100() -> dict[str, Any]:
    return one_trial(bend_variant("exp1-plus90", 100.0))


def test_the_robot_climbs_onto_a_100_degree_overhang_and_reaches_the_goal(plus100: dict[str, Any]) -> None:
    assert plus100["success"], plus100["failure"]


def test_sisn0_crosses_the_100_degree_overhang_and_hands_back(plus100: dict[str, Any]) -> None:
    assert [(t["om"], t["success"]) for t in plus100["transitions"]] == [(2, True)]
    assert plus100["min_attached_feet"] >= 1
    assert plus100["interlock_refusals"] == 0


def test_a_101_degree_overhang_read_at_100_is_crossed_by_sisn0s_late_leaning_wall_branch() -> None:
    # The bend read 100.1 deg as OM 2 started (trial 1), under the overhang branch's 101: the leaning wall's
    # reach, contracted to 0.235 m, drove the obstacle module into the overhang (sisn0.s8, M2 overload); the
    # late leaning wall's 0.24 m clears it (DEV 7l).
    trial = one_trial(bend_variant("exp1-plus135", 101.0), trial=1)
    _crossed_with_a_foot_always_attached(trial, om=2)


def test_a_103_degree_overhang_reached_rolled_is_crossed_with_m0_yawed_in_the_lift() -> None:
    # Trial 9 arrives rolled -0.0022 rad: the plain overhang keyframes landed its front foot 1.9 mm off the
    # overhang's crown line, the sole seated rolled with M3 twisted, and the hind release peeled it (s20).
    # Yawing M0 in the lift lands it on the line (sisn0.toml DEV 7m).
    trial = one_trial(bend_variant("exp1-plus135", 103.0), trial=9)
    _crossed_with_a_foot_always_attached(trial, om=2)


def test_a_103_degree_overhang_is_crossed_by_sisn0s_overhang_branch() -> None:
    trial = one_trial(bend_variant("exp1-plus90", 103.0))
    _crossed_cleanly(trial, om=2)


def test_a_60_degree_bevel_is_om_3_and_sisn1_crosses_it() -> None:
    trial = one_trial(bend_variant("exp1-plus45", 60.0))
    assert [(t["om"], t["success"]) for t in trial["transitions"]] == [(3, True)], trial["failure"]
    assert trial["success"], trial["failure"]


@pytest.fixture(scope="module")
def plus135() -> dict[str, Any]:
    return one_trial("exp1-plus135")


def test_a_120_degree_overhang_is_crossed_by_sisn4s_overhang_branch() -> None:
    # From 104.5 deg SISN4 runs OM 2 (its close searches to M2 1.1): a 120-degree overhang, once SISN0's
    # reach collided there, is crossed by the overhang branch as +135 is.
    _crossed_with_a_foot_always_attached(one_trial(bend_variant("exp1-plus135", 120.0)), om=2)


def test_the_hind_release_under_a_108_degree_overhang_keeps_the_front_foot_seated() -> None:
    # The shallower the overhang, the farther the rolled seat leaves the centre of mass from the front sole
    # (0.21 m at 108 deg). On this draw the front foot peeled as s10 lifted the hind foot, until the
    # overhang branch folded M2 fast enough to draw the hind foot in as it lifts (sisn4.toml, session 22).
    _crossed_with_a_foot_always_attached(one_trial(bend_variant("exp1-plus135", 108.0), trial=1), om=2)


def test_the_robot_crosses_the_135_degree_overhang_and_crawls_on_under_it(plus135: dict[str, Any]) -> None:
    # SISN4 seats the rolled front foot, reads the overhang in M2's load as the hind foot is released (its
    # seated branch, sisn4.toml "Under an overhang"), unrolls beside the pipes, lands the hind foot up the
    # overhang, turns, and hands LoCo back folded; LoCo crawls on to 0.9 m past the corner.
    _crossed_with_a_foot_always_attached(plus135, om=2)
    assert [t["last_state"] for t in plus135["transitions"]] == ["sisn4.s62"]  # it ran to its reset
