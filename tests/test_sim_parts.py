"""Sim HAL parts: the clock drives physics, open() adopts the pose, hold/close keep torque, magnets on."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from hal.sim import make_sim_hal
from hal.sim.parts import SimServoBus
from hal.sim.scenario import parse_scenario
from hal.sim.world import SimWorld
from tests.sim_gait import TickClock

LEVEL = {"segment": [{"length_mm": 2000.0}], "start": {"at_mm": 300.0}, "goal": {"at_mm": 1500.0}}


def _hal(clock: TickClock):
    return make_sim_hal(parse_scenario(LEVEL, "level.toml"), clock=clock)


def test_physics_time_follows_the_injected_clock_from_its_epoch() -> None:
    clock = TickClock(now_s=1000.0)
    hal = _hal(clock)
    hal.servos.open()
    for _ in range(30):
        clock.tick()
        hal.servos.read()
    assert hal.world.sim_time_s == pytest.approx(1.0, abs=0.002)


def test_open_adopts_the_present_pose_without_a_jump() -> None:
    clock = TickClock()
    hal = _hal(clock)
    world = hal.world
    assert isinstance(world, SimWorld)
    # The robot as found: a posture that is not home, held by the servos' last goal before this daemon ran.
    found = world.present_rad() + np.array([0.0, -0.1, 0.1, 0.0, 0.0, 0.0])
    world.set_goals(found)
    world.step_ticks(40)
    as_found = world.present_rad()
    bus = SimServoBus(world, clock)
    adopted = bus.open()
    assert np.allclose(adopted.position_rad, as_found, atol=0.002)
    for _ in range(15):
        clock.tick()
        state = bus.read()
    assert np.max(np.abs(state.position_rad - as_found)) < 0.01


def test_hold_sets_goal_to_present_and_keeps_torque() -> None:
    clock = TickClock()
    hal = _hal(clock)
    hal.servos.open()
    goal = hal.servos.read().position_rad.copy()
    goal[0] = -1.0
    hal.servos.write_goals(goal)
    for _ in range(5):
        clock.tick()
        hal.servos.read()
    hal.servos.hold()
    here = hal.servos.read().position_rad
    for _ in range(30):
        clock.tick()
        state = hal.servos.read()
    assert abs(state.position_rad[0] - here[0]) < 0.05
    assert all(state.torque_on)


def test_close_keeps_torque_and_magnets() -> None:
    clock = TickClock()
    hal = _hal(clock)
    hal.servos.open()
    hal.magnets.open()
    hal.servos.close()
    hal.magnets.close()
    world = hal.world
    assert isinstance(world, SimWorld)
    world.step_ticks(30)
    assert all(world.torque_on) and world.feet_attached() == (True, True)


def test_magnets_open_claims_both_on() -> None:
    clock = TickClock()
    hal = _hal(clock)
    hal.magnets.set((False, True))
    assert hal.magnets.open().on == (True, True)
    assert hal.world.magnet_on.tolist() == [True, True]


def test_sensor_frames_carry_the_clock_time_and_start_only_after_start() -> None:
    clock = TickClock(now_s=50.0)
    hal = _hal(clock)
    assert hal.sensors.latest() is None
    asyncio.run(hal.sensors.start())
    clock.tick()
    frame = hal.sensors.latest()
    assert frame is not None and frame.received_s == pytest.approx(clock.now_s)
    assert frame.steel == (True, True)


def test_present_position_is_quantised_to_4096_ticks_per_turn() -> None:
    clock = TickClock()
    hal = _hal(clock)
    pos = hal.servos.open().position_rad
    ticks = pos / (2 * np.pi / 4096)
    assert np.allclose(ticks, np.round(ticks))


def test_an_armed_watchdog_without_writes_trips_and_holds() -> None:
    clock = TickClock()
    hal = _hal(clock)
    bus = hal.servos
    bus.open()
    bus.set_watchdog(True)
    for _ in range(10):  # 0.33 s without a goal write
        clock.tick()
        bus.read()
    goal = bus.read().position_rad.copy()
    goal[0] = -1.0
    bus.write_goals(goal)
    assert bus.stats().counters["watchdog_trips"] == 1
    assert bus.stats().counters["ignored_writes"] == 1
    bus.set_watchdog(False)
    bus.write_goals(goal)
    assert hal.world.goal_rad[0] == pytest.approx(-1.0)
