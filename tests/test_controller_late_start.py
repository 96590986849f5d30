"""SISN2's late start (issue 5, session 15): a front foot that landed over a convex corner steps back farther.

At -10 deg MoSe can see the drop only after a swing has carried the front foot past the corner; that foot
lands over the edge and its inductive sensor finds steel only once pressed. The controller counts how long
the front foot's present landing waited for steel (State.front_wait), and SISN2's [[branch]] with
front_wait_min_ticks puts the foot down 0.21 m ahead of the hind one instead of 0.221 (sisn2.toml).
"""

from __future__ import annotations

import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import controller as c
from controller.loco import fk
from controller.params import WeightsError
from tests.fakes import controller_obs, weights_copy

P = c.load_params()
DROP = (0.0, 0.0, 120.0, 4.0, 4.0, 4.0, 4.0)  # IR0/IR1 see nothing, IR2 far below: the pipe falls away
FLAT = (0.0, 0.0, 32.0, 4.0, 4.0, 4.0, 4.0)  # the straight pipe ahead


def _late_branch(p: c.Params) -> int:
    """The 1-based number of SISN2's late-start branch (the one with a front-wait condition)."""
    (i,) = [i for i, b in enumerate(p.aun.branches[2]) if b[5] > 0]
    return i + 1


def test_the_front_landing_wait_counts_ticks_without_steel_and_ends_at_the_next_release() -> None:
    st_ = c.initial_state(P, np.array(P.joint_home))
    mag = (True, True)
    waits, mags = [], []
    no_steel = 0
    for _ in range(900):
        # The front foot's sole finds no steel for its first 20 ticks down after every landing.
        landed = mag[0] and not mags[-1][0] if mags else False
        no_steel = 20 if landed else max(no_steel - 1, 0)
        steel = (0.0 if no_steel else 1.0, 1.0)
        st_, cmd, trace = c.step(P, st_, controller_obs(ir=FLAT, steel=steel, magnets=mag))
        assert trace["mose.front_wait"] == st_.front_wait  # a recording shows it
        mags.append(mag)
        waits.append(st_.front_wait)
        mag = cmd.magnet_on
    fronts = [m[0] for m in mags]
    downs = [k for k in range(1, len(fronts)) if fronts[k] and not fronts[k - 1]]
    assert len(downs) >= 2, "the test needs two front landings"
    k0, k1 = downs[0], downs[1]
    up = next(k for k in range(k0, k1) if not fronts[k])  # the next front release
    assert waits[k0 - 1] == 0  # swinging: nothing counted
    assert max(waits[k0:up]) >= 20  # the landing waited (the gait also waits for steel)
    assert waits[up - 1] == max(waits[k0:up])  # kept while the foot holds
    assert waits[up] == 0  # released


@pytest.mark.parametrize(("wait", "late"), [(0, False), (9, False), (10, True), (36, True)])
def test_an_armed_om4_starts_with_the_late_branch_only_after_a_waited_front_landing(
    wait: int, late: bool
) -> None:
    st_ = c.initial_state(P, np.array(P.joint_home))
    st_ = replace(st_, armed=4, front_wait=wait)
    nxt, _, trace = c.step(P, st_, controller_obs(ir=DROP))
    assert nxt.om == 4
    assert nxt.branch == (_late_branch(P) if late else 0)
    assert trace["mose.branch"] == nxt.branch


def test_the_late_branch_puts_the_front_foot_down_nearer_the_hind_foot() -> None:
    # The lowering's targets (touch_pipe's M1 and M4, find_pipe's M2 held) of the branch against the SISN's
    # own, through the controller's planar kinematics: about 2 cm shorter (0.20 m against 0.221 at the stops).
    data = tomllib.loads((Path(c.__file__).parent / "data" / "sisn2.toml").read_text())
    (late,) = [b["W_D"] for b in data["branch"] if "front_wait_min_ticks" in b]
    s = P.settings

    def stance_m(wd: dict[str, dict[str, float]]) -> float:
        m1, m4, m2 = wd["touch_pipe"]["M1"], wd["touch_pipe"]["M4"], wd["find_pipe"]["M2"]
        return fk(m1, m2, m4, s.link1_m, s.link2_m, s.ankle_m, P.loco.offsets)[0]

    shorter_m = stance_m(data["W_D"]) - stance_m(late)
    assert 0.015 <= shorter_m <= 0.03


@pytest.mark.parametrize(
    ("new", "match"),
    [
        ("front_wait_min_ticks = 2.5\n", "whole ticks"),
        ("front_wait_min_ticks = -1\n", "front_wait_min_ticks"),
    ],
)
def test_a_bad_front_wait_condition_is_refused_naming_its_key(tmp_path: Path, new: str, match: str) -> None:
    text = (Path(c.__file__).parent / "data" / "sisn2.toml").read_text()
    old = "front_wait_min_ticks = 10\n"
    assert old in text
    with pytest.raises(WeightsError, match=match):
        c.load_params(data_dir=weights_copy(tmp_path, "sisn2.toml", text.replace(old, new, 1)))
