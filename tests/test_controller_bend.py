"""MoSe's bend-angle neuron and the SISN branches it selects (issue 5: +70..+75 bevels are SISN1's).

Readings are built from the geometry, not copied from a run: a plane through the pipe's surface ahead at
angle theta, met by IR0 (forward) and IR1 (45 deg up, mose_ir1_above_ir0_mm higher) from the same module.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import controller as c
from controller.core import bend_deg
from controller.params import WeightsError
from tests.fakes import weights_copy

P = c.load_params()
DZ_MM = P.settings.mose_ir1_above_ir0_mm


def readings(theta_deg: float, ir0_mm: float) -> tuple[float, float]:
    """(IR0, IR1) in mm for a surface rising at theta that IR0 meets ir0_mm ahead."""
    th = math.radians(theta_deg)
    # The plane through (ir0, 0) with direction (cos th, sin th); IR1 starts at (0, DZ) along (1, 1)/sqrt 2:
    # solve (0, DZ) + t (c, c) = (ir0, 0) + u (cos th, sin th) for t.
    cc = math.sqrt(0.5)
    det = cc * (-math.sin(th)) - cc * (-math.cos(th))
    t = ((ir0_mm - 0.0) * (-math.sin(th)) - (0.0 - DZ_MM) * (-math.cos(th))) / det
    return ir0_mm, t


@given(st.floats(50.0, 135.0), st.floats(20.0, 120.0))
def test_the_bend_neuron_reads_the_slope_both_rays_meet(theta_deg: float, ir0_mm: float) -> None:
    r0, r1 = readings(theta_deg, ir0_mm)
    if not 0.0 < r1 < P.settings.mose_none_mm:
        return  # IR1 does not meet this plane within its range
    assert bend_deg(r0, r1, P.settings.mose_none_mm, DZ_MM) == pytest.approx(theta_deg, abs=1e-6)


def test_the_bend_neuron_reads_0_when_either_ray_sees_nothing() -> None:
    none = P.settings.mose_none_mm
    assert bend_deg(40.0, none, none, DZ_MM) == 0.0  # a +45 bevel never meets IR1
    assert bend_deg(none, 60.0, none, DZ_MM) == 0.0


def _double_support(p: c.Params, ir0_mm: float, ir1_mm: float, ir2_mm: float) -> c.Obs:
    """Both feet on steel at home, the frontal IRs as given, the sole IRs touching."""
    return c.Obs(
        ir_mm=np.array([ir0_mm, ir1_mm, ir2_mm, 4.0, 4.0, 4.0, 4.0]),
        steel=np.array([1.0, 1.0]),
        roll_rad=0.0,
        joint_rad=np.array(p.joint_home),
        magnet_on=(True, True),
    )


def _start(theta_deg: float, ir0_mm: float, ir2_mm: float, p: c.Params = P, roll_rad: float = 0.0) -> c.State:
    """Feed MoSe the readings of a theta bevel in double support, IMU roll `roll_rad`, until an OM starts."""
    r0, r1 = readings(theta_deg, ir0_mm)
    st_ = c.initial_state(p, np.array(p.joint_home))
    o = replace(_double_support(p, r0, r1, ir2_mm), roll_rad=roll_rad)
    for _ in range(p.settings.mose_persist_ticks + 5):
        st_, _, trace = c.step(p, st_, o)
        assert trace["mose.bend_deg"] == pytest.approx(theta_deg, abs=0.5)
        if st_.om != 1:
            return st_
    raise AssertionError("no OM started")


@pytest.mark.parametrize("theta_deg", [70.0, 75.0, 79.0])
def test_a_70_to_79_degree_bevel_is_sisn1s_with_its_very_steep_keyframes(theta_deg: float) -> None:
    # IR1 reads <= 100 mm here (inside OM 2's IR box, as a wall does a little farther out): the bend
    # neuron's window, not the boxes, makes it OM 3.
    r0, r1 = readings(theta_deg, 40.0)
    assert r1 <= P.settings.om2_ir1_max_mm and P.settings.om2_ir0_min_mm <= r0 <= P.settings.om2_ir0_max_mm
    st_ = _start(theta_deg, 40.0, ir2_mm=25.0)
    assert (st_.om, st_.branch) == (3, 1)


def test_a_60_degree_bevel_runs_sisn1s_steep_branch_and_a_45_degree_one_its_own_keyframes() -> None:
    assert (_start(60.0, 30.0, ir2_mm=25.0).om, _start(60.0, 30.0, ir2_mm=25.0).branch) == (3, 2)
    none = P.settings.mose_none_mm
    st_ = c.initial_state(P, np.array(P.joint_home))
    o = _double_support(P, 40.0, 0.0, 25.0)  # IR1 sees nothing: raw 0
    for _ in range(P.settings.mose_persist_ticks + 5):
        st_, _, trace = c.step(P, st_, o)
        assert trace["mose.ir1_lp"] == none and trace["mose.bend_deg"] == 0.0
    assert (st_.om, st_.branch) == (3, 0)


@pytest.mark.parametrize("theta_deg", [80.0, 85.0, 90.0])
def test_a_wall_stays_sisn0s(theta_deg: float) -> None:
    assert _start(theta_deg, 50.0, ir2_mm=32.0).om == 2


@pytest.mark.parametrize(
    ("theta_deg", "branch"),
    [(80.0, 0), (85.0, 0), (90.0, 0), (94.0, 7), (95.0, 7), (99.0, 7), (100.5, 3), (102.0, 1), (104.0, 1)],
)
def test_sisn0_runs_the_wall_the_leaning_wall_or_the_overhang_keyframes_by_the_bend(
    theta_deg: float, branch: int
) -> None:
    # sisn0.toml DEV 7h, 7l, 7m: the overhang branch from 101 deg (its yawed copy, 2, only for a robot
    # rolled the SPN's way "-"), the late leaning wall's from 100, the leaning wall's from 92.5, else the
    # wall's own. (Branches 4-6, 8-10 and 11 are seated, DEV 7n: chosen as s8 starts, not here.)
    st_ = _start(theta_deg, 50.0, ir2_mm=32.0)
    assert (st_.om, st_.run, st_.branch) == (2, 0, branch)


@pytest.mark.parametrize(("roll_rad", "branch"), [(0.0, 1), (0.003, 1), (-0.0015, 1), (-0.003, 2)])
def test_sisn0_yaws_m0_in_the_lift_under_an_overhang_when_it_arrives_rolled_the_minus_way(
    roll_rad: float, branch: int
) -> None:
    # sisn0.toml DEV 7m: rolled under -0.0021 rad as OM 2 starts, the overhang's keyframes with M0 yawed in
    # s6, so the front foot lands on the overhang's crown line; M0 cannot yaw the other way (its range ends
    # at 0), so a robot rolled "+" keeps the plain keyframes.
    st_ = _start(102.0, 50.0, ir2_mm=32.0, roll_rad=roll_rad)
    assert (st_.om, st_.run, st_.branch) == (2, 0, branch)
    m0, col = P.aun.layer_start[2] + 0, P.sisn.n_states + P.aun.layer_start[1]
    col += P.aun.action_names.index("lift_rear_leg")
    yawed = P.aun.w_in_branch[P.aun.branches[0][1][2], m0, col]
    plain = P.aun.w_in_branch[P.aun.branches[0][0][2], m0, col]
    assert yawed < 0.0 < plain  # the plain lift yaws M0 back onto its limit at 0


def test_sisn0s_yawed_lift_states_only_its_own_row_and_takes_the_rest_from_the_overhang_branch() -> None:
    # sisn0.toml DEV 7m: keyframes_of = "branch[0]" plus its own lift_rear_leg row, which replaces that row
    # alone; every other weight of the two overhang branches is the same.
    plain_sel, yawed_sel = P.aun.branches[0][0][2], P.aun.branches[0][1][2]
    plain, yawed = P.aun.w_in_branch[plain_sel], P.aun.w_in_branch[yawed_sel]
    col = P.sisn.n_states + P.aun.layer_start[1] + P.aun.action_names.index("lift_rear_leg")
    m0 = P.aun.layer_start[2] + 0
    differ = np.argwhere(plain != yawed)
    assert [tuple(ix) for ix in differ] == [(m0, col)]
    assert np.array_equal(P.aun.w_rs_branch[plain_sel], P.aun.w_rs_branch[yawed_sel])


def test_a_bad_row_of_a_keyframes_of_branch_is_refused_naming_its_key(tmp_path: Path) -> None:
    text = (Path(c.__file__).parent / "data" / "sisn0.toml").read_text()
    old = "lift_rear_leg = { M1 = -1.498, M2 = 1.465, M4 = 0.898, M0 = -0.024, M5 = -0.019 }   # s6, M0 to"
    assert old in text
    bad = text.replace(old, old.replace("M0 = -0.024", "M9 = -0.024"), 1)
    with pytest.raises(WeightsError, match=r"branch\[1\]\.W_D\.lift_rear_leg\.M9"):
        c.load_params(data_dir=weights_copy(tmp_path, "sisn0.toml", bad))


@pytest.mark.parametrize(("roll_rad", "branch"), [(0.0, 0), (-0.003, 0), (0.003, 1)])
def test_sisn4_rolls_to_plus_pi_when_it_arrives_rolled_the_other_way(roll_rad: float, branch: int) -> None:
    # sisn4.toml "The roll's side": a filtered roll above roll_min_rad as OM 2 starts picks the mirrored roll.
    st_ = _start(135.0, 50.0, ir2_mm=32.0, roll_rad=roll_rad)
    assert (st_.om, st_.run, st_.branch) == (2, 4, branch)
    if branch:
        s1, m3 = P.aun.layer_start[1], P.aun.layer_start[2] + 3
        variant = P.aun.branches[4][0][2]
        for action, target in (("turn_around", 3.238), ("cross_obstacle", -0.0675)):
            col = P.sisn.n_states + s1 + P.aun.action_names.index(action)
            assert P.aun.w_in_branch[variant, m3, col] == pytest.approx(target)


@pytest.mark.parametrize("theta_deg", [105.0, 110.0, 118.0, 122.0, 135.0])
def test_from_104_5_degrees_sisn4_runs_om_2_in_sisn0s_place(theta_deg: float) -> None:
    # sisn4.toml DEV 8: replaces = 0 with replace_bend_min_deg = 104.5 (the rolled crossing; 120 until the
    # overhang branch, DEV 8c, crossed +108..+130 with it, 107 until its hind release held from +105).
    st_ = _start(theta_deg, 50.0, ir2_mm=32.0)
    assert (st_.om, st_.run, st_.branch) == (2, 4, 0)
    active = st_.active_states(P)
    assert any(n.startswith("sisn4.s0:") for n in active), active
    assert not any(n.startswith("sisn0.s0:") for n in active), active


def test_the_running_sisn_is_traced_and_cleared_when_its_om_ends() -> None:
    st_ = _start(135.0, 50.0, ir2_mm=32.0)
    _, _, trace = c.step(P, st_, _double_support(P, 50.0, 60.0, 32.0))
    assert trace["mose.sisn"] == 4.0
    idle = c.initial_state(P, np.array(P.joint_home))
    assert idle.run == -1
    _, _, trace = c.step(P, idle, _double_support(P, 400.0, 400.0, 32.0))
    assert trace["mose.sisn"] == -1.0


def _data_copy(tmp_path: Path, sisn1_text: str) -> Path:
    return weights_copy(tmp_path, "sisn1.toml", sisn1_text)


def test_a_branch_without_a_condition_is_refused_naming_it(tmp_path: Path) -> None:
    text = (Path(c.__file__).parent / "data" / "sisn1.toml").read_text()
    assert "bend_min_deg = 67.5\n" in text
    bad = _data_copy(tmp_path, text.replace("bend_min_deg = 67.5\n", "", 1))
    with pytest.raises(WeightsError, match=r"sisn1\.toml: branch\[0\]: needs its condition"):
        c.load_params(data_dir=bad)


def test_the_first_branch_whose_conditions_hold_runs(tmp_path: Path) -> None:
    # Swap the first two [[branch]] tables: the 60-degree one (IR1 - IR0 <= 250) then also takes a +75 bevel.
    # (The third, the shallow bevel's, is a seated branch: chosen later, when s12 starts.)
    text = (Path(c.__file__).parent / "data" / "sisn1.toml").read_text()
    head, first, second, *rest = text.split("\n[[branch]]\n")
    swapped_text = "\n[[branch]]\n".join([head, second.rstrip("\n") + "\n", first, *rest])
    swapped = c.load_params(data_dir=_data_copy(tmp_path, swapped_text))
    assert [b[:2] for b in swapped.aun.branches[1] if b[3] < 0] == [(250.0, 0.0), (400.0, 67.5)]
    assert _start(75.0, 40.0, ir2_mm=25.0, p=swapped).branch == 1


def test_sisn1s_very_steep_branch_adopts_the_measured_pose_where_its_sisn_does_not() -> None:
    p = P
    s20 = [i for i, n in enumerate(p.sisn.state_names) if n.startswith("sisn1.s20:")]
    variant = p.aun.branches[1][0][2]
    changed = np.nonzero(p.aun.adopt_branch[variant] != p.sisn.adopt)[0].tolist()
    assert changed == s20 and p.sisn.adopt[s20[0]] == 0.0
    assert np.array_equal(p.aun.adopt_branch[p.aun.branches[1][1][2]], p.sisn.adopt)  # the other branch


def test_a_branch_adopting_a_state_its_sisn_lacks_is_refused_naming_it(tmp_path: Path) -> None:
    text = (Path(c.__file__).parent / "data" / "sisn1.toml").read_text()
    assert 'adopt_pose = ["s20"]' in text
    bad = text.replace('adopt_pose = ["s20"]', 'adopt_pose = ["s99"]', 1)
    with pytest.raises(WeightsError, match=r"sisn1\.toml: branch\[0\]\.adopt_pose: no state 's99'"):
        c.load_params(data_dir=_data_copy(tmp_path, bad))
