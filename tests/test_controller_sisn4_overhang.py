"""SISN4's overhang branch (issue 5, session 21; sisn4.toml "Under an overhang", DEV 8c).

The rolled seat's load on M2 as s10 turns on tells a 135-degree overhang (recorded in the MuJoCo world,
exp1-plus135 seed 0 trials 0-3: -1.72..-2.07 A) from Experiment 2's vertical pipe (a 45-degree descent
onto it, trials 0-5: -0.56..-0.72 A), and M3 which way the front link was rolled. The branch then hands
LoCo back overhung and folded. Also here: AU0's DEV actions, and the keys that configure this.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import controller as c
from controller.params import PAPER_ACTIONS, WeightsError
from tests.fakes import weights_copy

P = c.load_params()
S = P.settings
SEAT = (
    0.0,
    -1.4,
    2.02,
    math.pi,
    0.10,
    0.0,
)  # present joints at the rolled seat as s10 turns on (rolled to +pi)


def _idx(name: str) -> int:
    return next(i for i, n in enumerate(P.sisn.state_names) if n.startswith(f"{name}:"))


def _overhang_branches() -> dict[str, list[int]]:
    """1-based branch numbers of SISN4's seated branches, by the side of M3 they ask for (the one chosen by
    M2's load first, then the one chosen by the seat's M2)."""
    out: dict[str, list[int]] = {"+pi": [], "-pi": []}
    for i, (_, _, _, at, _, _, _, when, *_) in enumerate(P.aun.branches[4]):
        if at >= 0:
            out["+pi" if when[1][3] > -math.inf else "-pi"].append(i + 1)
    return out


def _keyframes(branch: int) -> tuple[np.ndarray, np.ndarray]:
    variant = P.aun.branches[4][branch - 1][2]
    return P.aun.w_in_branch[variant], P.aun.w_rs_branch[variant]


def _obs(joints: tuple[float, ...], m2_a: float | None) -> c.Obs:
    cur = None if m2_a is None else np.array([0.0, -1.4, m2_a, 0.3, -0.4, 0.0])
    return c.Obs(
        ir_mm=np.array([400.0, 400.0, 400.0, 2.0, 2.0, 2.0, 2.0]),
        steel=np.array([1.0, 1.0]),
        roll_rad=0.0,
        joint_rad=np.array(joints),
        magnet_on=(True, True),
        current_a=cur,
    )


def _into_s10(joints: tuple[float, ...], m2_a: float | None, branch: int = 0) -> c.State:
    """One tick from SISN4's s8 with its output neuron charged: s10 turns on."""
    st = c.initial_state(P, np.array(joints))
    k = _idx("sisn4.s8")
    on = np.zeros_like(st.sisn_s)
    on[k] = 1.0
    st = replace(st, om=2, run=4, branch=branch, sisn_s=on, sisn_o=on.copy(), au=np.zeros_like(st.au))
    nxt, _, trace = c.step(P, st, _obs(joints, m2_a))
    assert nxt.sisn_s[_idx("sisn4.s10")] == 1.0 and nxt.run == 4
    assert trace["mose.branch"] == nxt.branch
    return nxt


def test_sisn4_has_one_set_of_overhang_keyframes_per_roll_side_chosen_by_load_or_by_seat() -> None:
    br = _overhang_branches()
    assert [len(br[side]) for side in ("+pi", "-pi")] == [2, 2]
    for side in ("+pi", "-pi"):
        by_load, by_seat = (_keyframes(b) for b in br[side])
        assert all(np.array_equal(x, y) for x, y in zip(by_load, by_seat, strict=True))
        assert P.aun.branch_overhung[4][br[side][1] - 1] and P.aun.branch_runs[4][br[side][1] - 1]
    assert not np.array_equal(_keyframes(br["+pi"][0])[0], _keyframes(br["-pi"][0])[0])


@pytest.mark.parametrize("m2_a", [-1.72, -1.88, -2.07])
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_an_overhang_seat_takes_the_overhang_branch_of_its_roll_side(m2_a: float, side: float) -> None:
    joints = (*SEAT[:3], side * math.pi, *SEAT[4:])
    want = _overhang_branches()["+pi" if side > 0 else "-pi"]
    assert _into_s10(joints, m2_a).branch == want[0]  # by its load: the seat (M2 2.02) is above 1.8
    assert _into_s10(joints, m2_a, branch=1).branch == want[0]  # also after the start's roll branch


@pytest.mark.parametrize("m2_a", [-1.0, -0.5, None])
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_a_shallower_overhangs_seat_takes_the_overhang_keyframes_whatever_m2s_load(
    m2_a: float | None, side: float
) -> None:
    # At 105 deg the rolled seat closed only to M2 1.35, and the press's push on M2 eased to -1.0 A by s10.
    joints = (SEAT[0], SEAT[1], 1.35, side * math.pi, *SEAT[4:])
    assert _into_s10(joints, m2_a).branch == _overhang_branches()["+pi" if side > 0 else "-pi"][1]


@pytest.mark.parametrize("m2_a", [-0.56, -0.72, -1.1])
def test_a_seat_on_a_vertical_pipe_keeps_the_rolled_crossings_own_keyframes(m2_a: float) -> None:
    assert _into_s10(SEAT, m2_a).branch == 0
    assert _into_s10(SEAT, m2_a, branch=1).branch == 1


def test_without_a_current_reading_the_overhang_branch_is_not_taken() -> None:
    assert _into_s10(SEAT, None).branch == 0


def _after_s14(branch: int) -> c.State:
    """One tick from SISN4's s14 with its output neuron charged and no reflex driving."""
    st = c.initial_state(P, np.array(SEAT))
    on = np.zeros_like(st.sisn_s)
    on[_idx("sisn4.s14")] = 1.0
    st = replace(st, om=2, run=4, branch=branch, sisn_s=on, sisn_o=on.copy(), au=np.zeros_like(st.au))
    nxt, _, _ = c.step(P, st, _obs(SEAT, -0.5))
    return nxt


@pytest.mark.parametrize("branch", [0, 1])
def test_on_its_own_keyframes_the_chain_passes_over_the_overhang_states(branch: int) -> None:
    # DEV 8c: s16..s30 are branch_only; without the overhang branch s14 hands on to s32 as it did to s16.
    active = _after_s14(branch).active_states(P)
    assert len(active) == 1 and active[0].startswith("sisn4.s32:"), active


@pytest.mark.parametrize("which", [0, 1])
def test_under_the_overhang_branch_s14_hands_on_to_the_unroll(which: int) -> None:
    active = _after_s14(_overhang_branches()["+pi"][which]).active_states(P)
    assert len(active) == 1 and active[0].startswith("sisn4.s16:"), active


def _leaving(branch: int) -> c.State:
    """One tick from SISN4's reset state: MoSe releases it (OM 1)."""
    st = c.initial_state(P, np.array(P.joint_home))
    on = np.zeros_like(st.sisn_s)
    on[_idx("sisn4.s62")] = 1.0
    st = replace(st, om=2, run=4, branch=branch, sisn_s=on, sisn_o=on.copy(), overhang=(-2.9, -2.5))
    nxt, _, _ = c.step(P, st, _obs(tuple(P.joint_home), -0.5))
    assert nxt.om == 1
    return nxt


def test_the_overhang_branch_hands_loco_back_overhung_and_folded() -> None:
    nxt = _leaving(_overhang_branches()["+pi"][1])
    assert nxt.overhung and nxt.fold == pytest.approx(S.loco_overhang_fold_m)
    # The neurons start at their on bounds (not at the level pipe's readings, which would unlatch it).
    assert nxt.overhang == pytest.approx((S.loco_overhang_m1_on_a, S.loco_overhang_m4_on_a))


@pytest.mark.parametrize("branch", [0, 1])
def test_its_own_keyframes_and_the_roll_branch_hand_back_as_before(branch: int) -> None:
    nxt = _leaving(branch)
    assert not nxt.overhung and nxt.fold == 0.0


def test_aun_keeps_the_papers_18_actions_first_and_adds_sisn4s_ten() -> None:
    names = P.aun.action_names
    assert names[:PAPER_ACTIONS][-2:] == ("align_front_foot", "align_reverse_rear_foot")
    assert len(names) == PAPER_ACTIONS + 10 and P.aun.w_rs.shape[2] == len(names)
    assert f"au0.u{len(names) - 1}+" in P.trace_names and f"au1.u{len(names) - 1}+" in P.trace_names


def _sisn4_text() -> str:
    return (Path(c.__file__).parent / "data" / "sisn4.toml").read_text()


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        (
            "current_max_a = { M2 = -1.2 }",
            "current_max_a = { M9 = -1.2 }",
            r"current_max_a\.M9: unknown joint",
        ),
        ("current_max_a = { M2 = -1.2 }", "current_max_a = { M2 = -12.0 }", r"current_max_a\.M2"),
        ("joint_min_rad = { M3 = 0.0 }", 'joint_min_rad = { M3 = "up" }', r"joint_min_rad\.M3"),
        (
            "hands_back_overhung = true",
            "hands_back_overhung = 1",
            r"hands_back_overhung: must be true or false",
        ),
        ('at_state = "s10"\n', "", r"a seated branch needs at_state and one of"),
        (
            "runs_branch_only_states = true",
            "runs_branch_only_states = 1",
            r"runs_branch_only_states: must be",
        ),
        ("branch_only = true   #", "branch_only = 1   #", r"s16\.branch_only: must be true or false"),
        (
            'keyframes_of = "branch[1]"',
            'keyframes_of = "branch[4]"',
            r"branch\[3\]\.keyframes_of: must name an earlier branch",
        ),
        (
            'keyframes_of = "branch[1]"',
            'keyframes_of = "branch[1]"\nhands_back_overhung = true',
            r"branch\[3\]\.hands_back_overhung: comes from branch\[1\]",
        ),
        (
            'keyframes_of = "branch[2]"',
            'keyframes_of = "branch[3]"',
            r"branch\[4\]\.keyframes_of: branch\[3\] takes its own keyframes from another branch; name it",
        ),
    ],
)
def test_a_bad_overhang_branch_is_refused_naming_its_key(
    tmp_path: Path, old: str, new: str, match: str
) -> None:
    text = _sisn4_text()
    assert old in text
    with pytest.raises(WeightsError, match=match):
        c.load_params(data_dir=weights_copy(tmp_path, "sisn4.toml", text.replace(old, new, 1)))


def test_fewer_than_the_papers_actions_are_refused(tmp_path: Path) -> None:
    text = (Path(c.__file__).parent / "data" / "aun.toml").read_text()
    start = text.index("units = [", text.index("[au0]"))
    end = text.index("]", start) + 1
    short = "units = [" + ", ".join(f'"{a}"' for a in P.aun.action_names[: PAPER_ACTIONS - 1]) + "]"
    with pytest.raises(WeightsError, match=r"au0\.units: must be at least the paper's 18"):
        c.load_params(data_dir=weights_copy(tmp_path, "aun.toml", text[:start] + short + text[end:]))


def test_a_branch_only_state_must_be_internally_triggered(tmp_path: Path) -> None:
    text = _sisn4_text()
    old = 'trigger = "ipn1"\nactions = ["hind_hold", "front_hold", "touch_pipe", "align_front_foot"]\n'
    assert old in text
    bad = text.replace(old, old + "branch_only = true\n", 1)
    with pytest.raises(WeightsError, match=r"s6\.branch_only: only an internally triggered state"):
        c.load_params(data_dir=weights_copy(tmp_path, "sisn4.toml", bad))
