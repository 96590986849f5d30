"""The daemon over the real drivers and the pty emulators (`[hal] kind = "emulated"`): start-up, e-stop, a
servo FAULT and close never turn torque off and never switch a magnet off (pin history on MockFactory)."""

from __future__ import annotations

import asyncio
import dataclasses
import sys
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from avisd.clock import WallClock
from avisd.config import Config
from avisd.daemon import Daemon
from hal.dynamixel import control_table as ct
from hal.emulated import EmulatedDevices, make_emulated_hal
from hal.ports import JOINT_NAMES, Hal
from tests.fakes import FakeController


@pytest.fixture(autouse=True)
def _short_gil_switch() -> Iterator[None]:
    old = sys.getswitchinterval()
    sys.setswitchinterval(0.0001)  # the emulator thread shares the GIL with the SDK's busy-wait
    yield
    sys.setswitchinterval(old)


@pytest.fixture
def hal() -> Iterator[Hal]:
    cfg = Config()
    cfg = dataclasses.replace(cfg, dynamixel=dataclasses.replace(cfg.dynamixel, latency_timer_ms=16))
    h = make_emulated_hal(cfg, clock=time.monotonic)
    yield h
    devices(h).stop()
    h.magnets.release_pins()  # type: ignore[attr-defined]


def devices(hal: Hal) -> EmulatedDevices:
    assert isinstance(hal.world, EmulatedDevices)
    return hal.world


def pin_history(hal: Hal, pin: int) -> list[bool]:
    factory: Any = hal.magnets._factory  # type: ignore[attr-defined]
    return [bool(s.state) for s in factory.pin(pin).states]


def torque_off_writes(hal: Hal) -> list[tuple[int, int, bytes]]:
    return [w for w in devices(hal).servo_bus.writes if w[1] == ct.TORQUE_ENABLE.address and w[2] == b"\x00"]


def run(coro: Any) -> Any:
    return asyncio.run(asyncio.wait_for(coro, 60.0))


def daemon_for(hal: Hal) -> Daemon:
    cfg = Config()
    return Daemon(cfg, hal, WallClock(), bus_deadline_s=0.2)


def test_startup_holds_with_torque_on_and_magnets_on(hal):
    async def main() -> None:
        d = daemon_for(hal)
        await d.open()
        await d.run(max_ticks=5)
        assert d.status()["mode"] == "HOLD"
        await d.close()

    run(main())
    assert all(s.torque_on for s in devices(hal).servo_bus.servos.values())
    assert pin_history(hal, 17) == [False, True] and pin_history(hal, 27) == [False, True]
    assert torque_off_writes(hal) == []


def test_estop_keeps_torque_and_magnets_on(hal):
    async def main() -> None:
        d = daemon_for(hal)
        await d.open()
        await d.run(max_ticks=3)
        await d.request("estop", {"reason": "test"})
        await d.run(max_ticks=5)
        assert d.status()["mode"] == "ESTOP"
        await d.close()

    run(main())
    assert all(s.torque_on for s in devices(hal).servo_bus.servos.values())
    assert pin_history(hal, 17) == [False, True] and pin_history(hal, 27) == [False, True]
    assert torque_off_writes(hal) == []


def test_a_servo_overload_faults_without_releasing_anything(hal):
    async def main() -> None:
        d = daemon_for(hal)
        await d.open()
        await d.run(max_ticks=3)
        bus = devices(hal).servo_bus
        with bus.locked():
            bus.servo(3).set_hardware_error(ct.HW_OVERLOAD)
        await d.run(max_ticks=10)
        status = d.status()
        assert status["mode"] == "FAULT"
        await d.close()

    run(main())
    servos = devices(hal).servo_bus.servos
    assert [s.torque_on for i, s in sorted(servos.items())] == [True, True, False, True, True, True]
    assert pin_history(hal, 17) == [False, True] and pin_history(hal, 27) == [False, True]
    assert torque_off_writes(hal) == []  # M2 went limp by its own Shutdown, not by a write


def test_the_sim_world_backs_the_emulators_end_to_end():
    from hal.sim import make_sim_hal

    cfg = Config()
    cfg = dataclasses.replace(cfg, dynamixel=dataclasses.replace(cfg.dynamixel, latency_timer_ms=16))
    clock = WallClock()
    sim = make_sim_hal("straight", clock=clock.now, settings=cfg.sim, joints=cfg.joints)
    hal = make_emulated_hal(cfg, clock=clock.now, backing=sim)
    records: list[Any] = []
    home = np.array([cfg.joints[n].home_rad for n in JOINT_NAMES])
    target = home + np.array([-0.1, 0.1, -0.1, 0.1, 0.1, 0.1])
    ctrl = FakeController(goal_fn=lambda k, q: target)  # scripted: independent of the IAMNC's state

    async def main() -> None:
        d = Daemon(cfg, hal, clock, bus_deadline_s=0.2, observers=[records.append], controller=ctrl)
        await d.open()
        await d.request("start", {})
        await d.run(max_ticks=45)
        assert d.status()["mode"] == "RUN"
        await d.close()

    try:
        run(main())
    finally:
        devices(hal).stop()
    read = [r.joints.position_rad for r in records if r.joints is not None]
    assert len(read) > 30
    # The goals went over the pty into the MuJoCo joints, and their angles came back over the pty.
    assert abs(read[-1] - target).max() < 0.05
    assert abs(sim.servos.read().position_rad - read[-1]).max() < 0.02
