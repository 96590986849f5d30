"""Closed loop: controller.step driving the simulated world directly (no daemon), on the straight pipe."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import controller as c

sim = pytest.importorskip("hal.sim")


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def roll_off_crown(world, deg: float) -> None:
    """Turn the placed robot about the pipe axis (the straight pipe runs along world x)."""
    a = math.radians(deg)
    q = np.array([math.cos(a / 2), math.sin(a / 2), 0.0, 0.0])
    point, _, _ = world.line.frame_at(world.scenario.start_mm / 1000.0)
    rot = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    qpos = world.data.qpos
    qpos[0:3] = point + rot @ (qpos[0:3] - point)
    qpos[3:7] = _quat_mul(q, qpos[3:7].copy())
    world.set_magnets((True, True))
    world.step_ticks(1)


def crawl(
    roll_deg: float, ticks: int, p: c.Params | None = None, holds: list[tuple[bool, bool]] | None = None
):
    """Crawl `ticks` from `roll_deg` off the crown; `holds` (if given) collects, per tick, loco.roll_hold and
    whether both feet are attached (ground truth)."""
    world = sim.make_world("straight", seed=0, trial=0)
    if roll_deg:
        roll_off_crown(world, roll_deg)
    p = p or c.load_params()
    st = c.initial_state(p, world.present_rad())
    both_off, rolls, outcome = 0, [], None
    for _ in range(ticks):
        f = world.sensor_frame(0.0)
        obs = c.Obs(
            ir_mm=np.array(f.ir_mm),
            steel=np.array([float(x) for x in f.steel]),
            roll_rad=f.roll_rad,
            joint_rad=world.present_rad(),
            magnet_on=(bool(world.magnet_on[0]), bool(world.magnet_on[1])),
        )
        st, cmd, trace = c.step(p, st, obs)
        if holds is not None:
            holds.append((trace["loco.roll_hold"] > 0.5, all(world.feet_attached())))
        both_off += not any(cmd.magnet_on)
        world.set_goals(cmd.joint_goal_rad)
        world.set_magnets(cmd.magnet_on)
        world.step_ticks(1)
        rolls.append(math.degrees(world.roll_true_rad()))
        outcome = world.check_outcome()
        if outcome is not None:
            break
    return world, both_off, np.array(rolls), outcome


def test_loco_crawls_the_straight_pipe_at_about_1_cm_per_s():
    world, both_off, rolls, outcome = crawl(0.0, 1200)  # 40 s
    assert outcome is None or outcome[0] != "fell"
    assert both_off == 0
    assert world.distance_mm() >= 0.9 * 10 * 40  # >= 0.9 cm/s including the start-up ramp
    assert np.abs(rolls).max() < 5.0


def test_an_steps_back_to_the_crown_from_a_10_degree_roll():
    _world, both_off, rolls, outcome = crawl(10.0, 2100)  # 70 s
    assert outcome is None or outcome[0] != "fell"
    assert both_off == 0
    assert rolls[0] > 9.0
    assert np.abs(rolls[-300:]).max() < 5.0  # the last 10 s within 5 degrees


def test_with_the_crab_off_a_10_degree_roll_stays_and_the_roll_hold_stands_the_robot_on_both_feet():
    # The AN crab (above) brings the roll back, so LoCo's roll hold never starts there (its landings read less
    # each time). With the crab off it does not come back: the hold starts as a step lands (from the third
    # landing: two before it to compare with), and both feet stay attached from then on.
    p = c.load_params()
    no_crab = dataclasses.replace(p, settings=dataclasses.replace(p.settings, an_limit_rad=0.0))
    held: list[tuple[bool, bool]] = []
    world, both_off, rolls, outcome = crawl(10.0, 900, no_crab, held)  # 30 s
    assert outcome is None and both_off == 0
    first = next(i for i, (h, _) in enumerate(held) if h)
    assert all(h and both for h, both in held[first:])
    assert rolls[-1] > 9.0  # still rolled: held, not recovered
    no_hold = dataclasses.replace(
        no_crab, settings=dataclasses.replace(no_crab.settings, loco_roll_hold_rad=0.0)
    )
    moved: list[tuple[bool, bool]] = []
    world_on, *_ = crawl(10.0, 900, no_hold, moved)
    assert not any(h for h, _ in moved)
    assert world.distance_mm() < world_on.distance_mm() / 2
    shipped: list[tuple[bool, bool]] = []
    crawl(10.0, 900, p, shipped)
    assert not any(h for h, _ in shipped)  # the crab at work: no hold
