"""The simulated world stays honest (issue 5): with half the magnet force the +90 crossing must fail.

The +90 transition hangs the whole robot from the front magnet on the wall while the hind foot is moved
toward the wall and swung onto it (SISN0 s18..s22, sisn0.toml). At nominal force (260 N, x0.9..1.1) that
foot holds the robot's moment with the hind sole 0.34 m from the wall; at 130 N it slides and peels while
the hind foot moves, the robot falls off the pipe, and the trial is reported as a fall ("peeled off in
state sisn0.sN").
"""

from __future__ import annotations

import dataclasses
import importlib.util
from typing import Any

import pytest

from avisd.config import Config
from avisd.simrun import SLIP_MM, sim_config
from tests.sim_trials import one_trial

pytestmark = pytest.mark.skipif(importlib.util.find_spec("mujoco") is None, reason="needs mujoco")


@pytest.fixture(scope="module")
def half_force() -> dict[str, Any]:
    cfg = sim_config(Config())
    cfg = dataclasses.replace(
        cfg, sim=dataclasses.replace(cfg.sim, magnet_force_n=cfg.sim.magnet_force_n / 2)
    )
    return one_trial("exp1-plus90", config=cfg)


def test_half_magnet_force_fails_the_plus90_crossing(half_force: dict[str, Any]) -> None:
    assert not half_force["success"]
    assert [t["success"] for t in half_force["transitions"]] == [False]


def test_half_magnet_force_loses_the_wall(half_force: dict[str, Any]) -> None:
    assert half_force["min_attached_feet"] == 0  # the front magnet peeled off the wall


def test_half_magnet_force_is_reported_as_a_fall(half_force: dict[str, Any]) -> None:
    assert half_force["outcome"] == "fell"


def test_the_half_force_fall_is_a_peel_in_the_sisn0_hind_swing(half_force: dict[str, Any]) -> None:
    failure = str(half_force["failure"])
    assert "peeled off in state sisn0.s" in failure, failure
    state = int(failure.split("peeled off in state sisn0.s")[1].split()[0])
    assert 18 <= state <= 22  # hanging from the front foot: hind released (s18) until it lands (s22)


def test_the_half_force_front_foot_slides_before_it_peels(half_force: dict[str, Any]) -> None:
    failure = str(half_force["failure"])
    assert failure.startswith("slipped: the front foot slid"), failure
    assert any(e["foot"] == "front" and e["slip_mm"] >= SLIP_MM for e in half_force["slips"])
    assert half_force["max_slip_mm"][0] >= SLIP_MM
