"""SISN2's seated branch (issue 5, session 12): steep drops get their own front tuck, chosen from the bend the
two seated soles span when s18 starts, measured by the joints (sisn2.toml's header).

The poses are the seats the MuJoCo world gave (present M1, M2, M4 as s18 started, seed 0): -45 and a -45
elbow span about -47 deg, -80 -82.5, -90 -92 (controller.loco.fk). The branch decision is checked on the one
tick s18 turns on, from a state built so that s16's output neuron has charged and no reflex still drives.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import controller as c
from controller.loco import fk
from controller.params import WeightsError
from tests.fakes import weights_copy

P = c.load_params()
SEATS = {-45.0: (-0.04, 0.64, 0.01), -80.0: (0.33, 0.65, 0.25), -90.0: (0.43, 0.65, 0.32)}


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


def _step_into_s18(p: c.Params, seat: tuple[float, float, float]) -> c.State:
    """One tick from SISN2 in s16 with its output neuron charged: s18 turns on in it."""
    st_ = c.initial_state(p, np.array(p.joint_home))
    s16 = _idx(p, "sisn2.s16")
    sisn_s = np.zeros_like(st_.sisn_s)
    sisn_s[s16] = 1.0
    sisn_o = np.zeros_like(st_.sisn_o)
    sisn_o[s16] = 1.0  # its output neuron (one per state)
    st_ = replace(st_, om=4, sisn_s=sisn_s, sisn_o=sisn_o, au=np.zeros_like(st_.au))
    nxt, _, trace = c.step(p, st_, _seat_obs(p, *seat))
    assert nxt.om == 4 and nxt.sisn_s[_idx(p, "sisn2.s18")] == 1.0
    assert trace["mose.branch"] == nxt.branch  # the trace shows which keyframes run
    return nxt


def test_the_seats_span_the_bend_they_were_measured_on() -> None:
    s = P.settings
    for bend, (m1, m2, m4) in SEATS.items():
        pitch = math.degrees(fk(m1, m2, m4, s.link1_m, s.link2_m, s.ankle_m, P.loco.offsets)[2])
        assert pitch == pytest.approx(bend, abs=3.0)


@pytest.mark.parametrize(("bend", "branch"), [(-45.0, 0), (-80.0, 1), (-90.0, 1)])
def test_sisn2_runs_the_steep_drops_tuck_only_from_a_steep_seat(bend: float, branch: int) -> None:
    assert _step_into_s18(P, SEATS[bend]).branch == branch


def test_the_seated_branch_is_chosen_on_the_tick_s18_turns_on_and_then_kept() -> None:
    ((_, _, _, at, bend_max),) = P.aun.branches[2]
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
        ("seated_bend_max_deg = -75.0\n", "", r"branch\[0\]: a seated branch needs both"),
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
