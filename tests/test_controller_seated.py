"""Seated branches (issue 5): keyframes chosen as a state starts, from the soles, the joints or the roll.

SISN2 (session 12): steep drops get their own front tuck, chosen when s18 starts (sisn2.toml's header).
SISN1 (session 13): shallow bevels press from the measured pose and fold slower in the hind swing, chosen
when s12 starts, as the front foot has landed (sisn1.toml DEV 7j).
SISN0 (session 26): under the leaning walls' and the plain overhang's keyframes, a robot measured rolled as
s8 (the reach) starts yaws M0 in it, chosen by the SPN's filtered roll (sisn0.toml DEV 7n).

The poses are the seats the MuJoCo world gave (present M1, M2, M4 as the state started, seed 0). SISN2, at
s18: -45 and a -45 elbow span about -47 deg, -80 -82.5, -90 -92 (controller.loco.fk). SISN1, at s12: +37
spans 37.6 deg, +45 45.4. The branch decision is checked on the one tick the state turns on, from a state
built so that the previous state's output neuron has charged and no reflex still drives.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import controller as c
from controller.loco import fk
from controller.params import JOINTS, FloatArray, WeightsError
from tests.fakes import weights_copy

P = c.load_params()
SEATS = {-45.0: (-0.04, 0.64, 0.01), -80.0: (0.33, 0.65, 0.25), -90.0: (0.43, 0.65, 0.32)}
SISN1_SEATS = {37.0: (-0.565, 0.186, -0.488), 45.0: (-0.695, 0.310, -0.618)}


def _idx(p: c.Params, name: str) -> int:
    return next(i for i, n in enumerate(p.sisn.state_names) if n.startswith(f"{name}:"))


def _seat_obs(p: c.Params, m1: float, m2: float, m4: float) -> c.Obs:
    q = np.array(p.joint_home)
    q[[0, 1, 2, 4, 5]] = (-math.pi, m1, m2, m4, math.pi)
    return c.Obs(
        ir_mm=np.array([400.0, 400.0, 400.0, 4.0, 4.0, 4.0, 4.0]),
        steel=np.array([1.0, 1.0]),
        roll_rad=0.0,
        joint_rad=q,
        magnet_on=(True, True),
    )


def _step_into(p: c.Params, om: int, prev: str, state: str, seat: tuple[float, float, float]) -> c.State:
    """One tick from a SISN in state `prev` with its output neuron charged: `state` turns on in it."""
    st_ = c.initial_state(p, np.array(p.joint_home))
    k = _idx(p, prev)
    sisn_s = np.zeros_like(st_.sisn_s)
    sisn_s[k] = 1.0
    sisn_o = np.zeros_like(st_.sisn_o)
    sisn_o[k] = 1.0  # its output neuron (one per state)
    st_ = replace(st_, om=om, sisn_s=sisn_s, sisn_o=sisn_o, au=np.zeros_like(st_.au))
    nxt, _, trace = c.step(p, st_, _seat_obs(p, *seat))
    assert nxt.om == om and nxt.sisn_s[_idx(p, state)] == 1.0
    assert trace["mose.branch"] == nxt.branch  # the trace shows which keyframes run
    return nxt


def _step_into_s18(p: c.Params, seat: tuple[float, float, float]) -> c.State:
    return _step_into(p, 4, "sisn2.s16", "sisn2.s18", seat)


def test_the_seats_span_the_bend_they_were_measured_on() -> None:
    s = P.settings
    for bend, (m1, m2, m4) in SEATS.items():
        pitch = math.degrees(fk(m1, m2, m4, s.link1_m, s.link2_m, s.ankle_m, P.loco.offsets)[2])
        assert pitch == pytest.approx(bend, abs=3.0)


@pytest.mark.parametrize(("bend", "branch"), [(-45.0, 0), (-80.0, 1), (-90.0, 1)])
def test_sisn2_runs_the_steep_drops_tuck_only_from_a_steep_seat(bend: float, branch: int) -> None:
    assert _step_into_s18(P, SEATS[bend]).branch == branch


def test_the_sisn1_seats_span_the_bevel_they_were_measured_on() -> None:
    s = P.settings
    for bend, (m1, m2, m4) in SISN1_SEATS.items():
        pitch = math.degrees(fk(m1, m2, m4, s.link1_m, s.link2_m, s.ankle_m, P.loco.offsets)[2])
        assert pitch == pytest.approx(bend, abs=1.0)


@pytest.mark.parametrize(("bend", "shallow"), [(37.0, True), (45.0, False)])
def test_sisn1_presses_from_the_measured_pose_only_on_a_shallow_seat(bend: float, shallow: bool) -> None:
    seated = [i + 1 for i, (_, _, _, at, *_) in enumerate(P.aun.branches[1]) if at >= 0]
    assert len(seated) == 1
    nxt = _step_into(P, 3, "sisn1.s10", "sisn1.s12", SISN1_SEATS[bend])
    assert nxt.branch == (seated[0] if shallow else 0)
    # The adopt: the press's AU3 integrators start from the measured joints, not from the search's goals.
    assert (np.allclose(nxt.mn[[1, 2, 4]], SISN1_SEATS[bend], atol=1e-6)) == shallow


def test_the_seated_branch_is_chosen_on_the_tick_s18_turns_on_and_then_kept() -> None:
    ((_, _, _, at, bend_max, *_),) = [b for b in P.aun.branches[2] if b[3] >= 0]
    assert at == _idx(P, "sisn2.s18") and bend_max == -75.0
    st_ = c.initial_state(P, np.array(P.joint_home))
    s18 = np.eye(len(st_.sisn_s))[at]
    in_s18 = replace(st_, om=4, sisn_s=s18, sisn_o=s18, au=np.zeros_like(st_.au))
    # s18 already on: a steep seat read now does not switch, nor does a gentle one switch back.
    assert c.step(P, in_s18, _seat_obs(P, *SEATS[-90.0]))[0].branch == 0
    assert c.step(P, replace(in_s18, branch=1), _seat_obs(P, *SEATS[-45.0]))[0].branch == 1


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ('at_state = "s18"\n', 'at_state = "s40"\n', r"branch\[0\]\.at_state: no state 's40'"),
        ("seated_bend_max_deg = -75.0\n", "", r"branch\[0\]: a seated branch needs at_state and one of"),
        ("seated_bend_max_deg = -75.0\n", "seated_bend_max_deg = -75.0\nbend_min_deg = 10.0\n", "one kind"),
        ("seated_bend_max_deg = -75.0\n", "seated_bend_max_deg = -275.0\n", r"seated_bend_max_deg"),
    ],
)
def test_a_bad_seated_branch_is_refused_naming_its_key(
    tmp_path: Path, old: str, new: str, match: str
) -> None:
    text = (Path(c.__file__).parent / "data" / "sisn2.toml").read_text()
    assert old in text
    with pytest.raises(WeightsError, match=match):
        c.load_params(data_dir=weights_copy(tmp_path, "sisn2.toml", text.replace(old, new, 1)))


# SISN0's yaw for a robot measured rolled as the leaning wall's reach starts (sisn0.toml DEV 7n, session 26):
# seated branches at s8 under the (late) leaning wall's sensed branch, chosen by the SPN's filtered roll.
def _sisn0_branch(doc_start: str) -> int:
    """The 1-based number of SISN0's branch whose doc starts so (its sensed branches by their keyframes)."""
    data = tomllib.loads((Path(c.__file__).parent / "data" / "sisn0.toml").read_text())
    (i,) = [k for k, br in enumerate(data["branch"]) if br["doc"].startswith(doc_start)]
    return i + 1


def _into_s8(branch: int, roll_rad: float) -> c.State:
    """One tick from SISN0's s6 (the lift) with its output neuron charged, running `branch`, the SPN's
    filtered roll `roll_rad`: s8 (the reach) turns on."""
    st_ = c.initial_state(P, np.array(P.joint_home))
    k = _idx(P, "sisn0.s6")
    on = np.zeros_like(st_.sisn_s)
    on[k] = 1.0
    st_ = replace(st_, om=2, run=0, branch=branch, roll=roll_rad, sisn_s=on, sisn_o=on.copy())
    nxt, _, trace = c.step(P, replace(st_, au=np.zeros_like(st_.au)), _seat_obs(P, -1.5, 1.46, 0.9))
    assert nxt.sisn_s[_idx(P, "sisn0.s8")] == 1.0 and (nxt.om, nxt.run) == (2, 0)
    assert trace["mose.branch"] == nxt.branch
    return nxt


LEAN = _sisn0_branch("leaning wall:")
LATE = _sisn0_branch("late leaning wall:")


@pytest.mark.parametrize(
    ("under", "roll_rad", "bin_"),
    [
        (LEAN, 0.0, 0),
        (LEAN, 0.0015, 0),
        (LEAN, -0.0015, 0),
        (LEAN, -0.0025, 1),
        (LEAN, -0.004, 2),
        (LEAN, -0.006, 3),
        (LATE, -0.0025, 1),
        (LATE, -0.006, 3),
    ],
)
def test_sisn0s_leaning_wall_yaws_m0_in_the_reach_by_the_roll_measured_as_s8_starts(
    under: int, roll_rad: float, bin_: int
) -> None:
    assert _into_s8(under, roll_rad).branch == under + bin_


# The wall's own keyframes (0), and the overhang's already yawed in the lift (2, DEV 7m).
@pytest.mark.parametrize("other", [0, 2])
def test_sisn0s_reach_yaw_holds_only_under_a_leaning_wall_or_the_plain_overhang_branch(other: int) -> None:
    assert _into_s8(other, -0.006).branch == other


OVERHANG = _sisn0_branch("overhang:")


@pytest.mark.parametrize(
    ("roll_rad", "yawed"), [(0.0, False), (-0.002, False), (-0.003, True), (0.002, False), (0.003, True)]
)
def test_sisn0s_plain_overhang_yaws_m0_in_the_reach_when_measured_rolled_as_s8_starts(
    roll_rad: float, yawed: bool
) -> None:
    # DEV 7n under the overhang: read -0.0021 or more as OM 2 started (so no yawed lift, DEV 7m), but
    # -0.0025 or less as the reach starts; DEV 7o: +0.0025 or more.
    b = _into_s8(OVERHANG, roll_rad).branch
    assert (b != OVERHANG) == yawed
    if yawed:  # M0 yaws the roll's way (DEV 7o: past 0 for a roll "+")
        assert math.copysign(1.0, _reach_m0_weight(b)[0]) == math.copysign(1.0, roll_rad)


def _reach_m0_weight(branch: int) -> tuple[float, FloatArray]:
    """SISN0 `branch`'s M0 target in the reach (max_stretching; 0: no connection), and all its W_D weights."""
    col = P.sisn.n_states + P.aun.layer_start[1] + P.aun.action_names.index("max_stretching")
    w = P.aun.w_in_branch[P.aun.branches[0][branch - 1][2]]
    return float(w[P.aun.layer_start[2] + 0, col]), w


def test_sisn0s_reach_yaw_grows_with_the_roll_and_changes_m0_alone() -> None:
    col = P.sisn.n_states + P.aun.layer_start[1] + P.aun.action_names.index("max_stretching")
    m0, n = P.aun.layer_start[2] + 0, P.aun.units.n  # a unit's au+ row, then its au- row n later
    plain = _reach_m0_weight(LEAN)[1]
    yaws = []
    for b in (LEAN + 1, LEAN + 2, LEAN + 3):
        yaw, w = _reach_m0_weight(b)
        assert [tuple(ix) for ix in np.argwhere(w != plain)] == [(m0, col), (m0 + n, col)]
        yaws.append(yaw)
    assert yaws == sorted(yaws, reverse=True) and yaws[0] < 0.0


# DEV 7o (session 27): the "+" side. Bins for a roll of at least +0.002 / +0.0035 / +0.005 yaw M0 past 0, the
# only branches that open its upper limit (joints.toml's published 0) while they run.
PLUS = {
    u: _sisn0_branch(f"{w}, rolled >= +0.002")
    for u, w in ((LEAN, "leaning wall"), (LATE, "late leaning wall"))
}


@pytest.mark.parametrize(
    ("under", "roll_rad", "bin_"),
    [
        (LEAN, 0.0015, -1),
        (LEAN, 0.0025, 0),
        (LEAN, 0.004, 1),
        (LEAN, 0.006, 2),
        (LATE, 0.0025, 0),
        (LATE, 0.006, 2),
    ],
)
def test_sisn0s_leaning_wall_yaws_m0_past_zero_for_a_robot_rolled_plus_as_s8_starts(
    under: int, roll_rad: float, bin_: int
) -> None:
    assert _into_s8(under, roll_rad).branch == (under if bin_ < 0 else PLUS[under] + bin_)


def test_sisn0s_plus_reach_yaw_grows_with_the_roll_and_changes_m0_alone() -> None:
    m0, n = P.aun.layer_start[2] + 0, P.aun.units.n
    col = P.sisn.n_states + P.aun.layer_start[1] + P.aun.action_names.index("max_stretching")
    plain = _reach_m0_weight(LEAN)[1]
    yaws = []
    for b in range(PLUS[LEAN], PLUS[LEAN] + 3):
        yaw, w = _reach_m0_weight(b)
        assert [tuple(ix) for ix in np.argwhere(w != plain)] == [(m0, col), (m0 + n, col)]
        yaws.append(yaw)
    assert yaws == sorted(yaws) and yaws[0] > 0.0


def _reach_m0_goals(p: c.Params, roll_rad: float, ticks: int = 12) -> list[float]:
    """M0's goal over the first ticks of the leaning wall's reach, entered with that filtered roll."""
    st_ = _into_s8(LEAN, roll_rad)  # chosen with the shipped params; `p` runs the ticks after
    obs = _seat_obs(p, -1.5, 1.46, 0.9)
    goals = []
    for _ in range(ticks):
        st_, cmd, _ = c.step(p, st_, obs)
        goals.append(float(cmd.joint_goal_rad[0]))
    return goals


def test_only_the_plus_bins_command_m0_past_its_published_limit() -> None:
    jmax = P.aun.joint_max_branch
    opened = sorted(
        {i + 1 for i, row in enumerate(jmax[: len(P.aun.branches[0])]) if (row != P.joint_max).any()}
    )
    bins = range(PLUS[LEAN], PLUS[LEAN] + 3), range(PLUS[LATE], PLUS[LATE] + 3)
    assert opened == sorted([*bins[0], *bins[1], _sisn0_branch("overhang, rolled >= +")])
    assert all(row[0] == 0.03 and (row[1:] == P.joint_max[1:]).all() for row in jmax[[b - 1 for b in opened]])
    assert (jmax[len(P.aun.branches[0]) :] == P.joint_max).all()  # no other SISN opens a joint
    assert 0.004 < max(_reach_m0_goals(P, 0.0025)) <= 0.03
    # The same ticks with the branch's limit closed to the published one: M0 stops at 0.
    closed = replace(P, aun=replace(P.aun, joint_max_branch=np.broadcast_to(P.joint_max, jmax.shape).copy()))
    assert max(_reach_m0_goals(closed, 0.0025)) == 0.0


def test_the_servos_allow_every_limit_a_branch_opens() -> None:
    from hal.settings import DEFAULT_JOINTS

    servo_max = np.array([DEFAULT_JOINTS[j].max_rad for j in JOINTS])
    assert (P.aun.joint_max_branch <= servo_max).all()


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        (
            "opens_joint_max_rad = { M0 = 0.03 }",
            "opens_joint_max_rad = { M0 = -0.1 }",
            r"opens_joint_max_rad\.M0",
        ),
        ("opens_joint_max_rad = { M0 = 0.03 }", "opens_joint_max_rad = { M9 = 0.03 }", r"M9: unknown joint"),
    ],
)
def test_a_bad_opened_limit_is_refused_naming_its_key(tmp_path: Path, old: str, new: str, match: str) -> None:
    text = (Path(c.__file__).parent / "data" / "sisn0.toml").read_text()
    with pytest.raises(WeightsError, match=match):
        c.load_params(data_dir=weights_copy(tmp_path, "sisn0.toml", text.replace(old, new, 1)))


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ('under_branch = "branch[6]"', 'under_branch = "branch[12]"', r"under_branch: must name an earlier"),
        ('under_branch = "branch[6]"', 'under_branch = "branch[3]"', r"branch\[3\] is a seated branch"),
        ("seated_roll_max_rad = -0.002\n", "seated_roll_max_rad = -0.9\n", r"\.seated_roll_max_rad"),
        ('at_state = "s8"\nunder_branch', "under_branch", r"a seated branch needs at_state and one of"),
    ],
)
def test_a_bad_roll_seated_branch_is_refused_naming_its_key(
    tmp_path: Path, old: str, new: str, match: str
) -> None:
    text = (Path(c.__file__).parent / "data" / "sisn0.toml").read_text()
    i = text.index('doc = "leaning wall, rolled')  # the first yaw bin under the leaning wall
    assert old in text[i:]
    bad = text[:i] + text[i:].replace(old, new, 1)
    with pytest.raises(WeightsError, match=match):
        c.load_params(data_dir=weights_copy(tmp_path, "sisn0.toml", bad))
