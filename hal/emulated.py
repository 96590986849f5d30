"""make_emulated_hal: the real drivers over the pty device emulators (`[hal] kind = "emulated"`).

Rules: the whole hardware path except the wires: DynamixelServoBus over the servo-bus emulator,
SerialSensorBoard over the sensor-board emulator, GpioMagnets on gpiozero's MockFactory. The emulators
run standalone (servos move toward their goals at profile speed, a fixed sensor scene) unless a plant
and a sensor source are given. With `backing=` another Hal (e.g. `hal.sim.make_sim_hal(...)`), the
emulators are backed by its servo bus and sensor board (hal/sim/emulators/plants.py) and its magnets
port is used directly: `avisd sim --devices emulated`. `Hal.world` is the `EmulatedDevices` bundle
(stop the emulators, inspect them); it forwards any other attribute to the backing world, so a runner
that reads `hal.world.distance_mm()` works unchanged.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from hal.ports import Clock, Hal
from hal.real import make_real_hal
from hal.settings import DEFAULT_JOINTS, DynamixelSettings, JointSettings, MagnetSettings, SensorBoardSettings
from hal.sim.emulators.dynamixel import DynamixelEmulator, ServoPlant
from hal.sim.emulators.sensorboard import SensorBoardEmulator, SensorSource


@dataclass
class EmulatedDevices:
    servo_bus: DynamixelEmulator
    sensor_board: SensorBoardEmulator
    world: Any = None  # the plant's world, when one backs the emulators

    def stop(self) -> None:
        self.servo_bus.stop()
        self.sensor_board.stop()

    def __getattr__(self, name: str) -> Any:
        # Only reached for names EmulatedDevices lacks: ground truth of the backing world.
        world = self.__dict__.get("world")
        if world is None:
            raise AttributeError(name)
        return getattr(world, name)


def make_emulated_hal(
    config: Any = None,
    *,
    clock: Clock,
    plant: ServoPlant | None = None,
    source: SensorSource | None = None,
    emulator_clock: Clock = time.monotonic,
    world: Any = None,
    backing: Hal | None = None,
) -> Hal:
    dyn: DynamixelSettings = getattr(config, "dynamixel", None) or DynamixelSettings()
    sb: SensorBoardSettings = getattr(config, "sensorboard", None) or SensorBoardSettings()
    mag: MagnetSettings = getattr(config, "magnets", None) or MagnetSettings()
    joints: Mapping[str, JointSettings] = getattr(config, "joints", None) or DEFAULT_JOINTS
    if backing is not None:
        from hal.sim.emulators.plants import HalPlant, HalSensorSource

        plant = plant or HalPlant(backing.servos, joints)
        source = source or HalSensorSource(backing.sensors, backing.world)
        world = world if world is not None else backing.world
    bus = DynamixelEmulator(
        DynamixelEmulator.for_joints(joints, dyn), plant=plant, clock=emulator_clock
    ).start()
    board = SensorBoardEmulator(source=source, clock=emulator_clock).start()
    hal = make_real_hal(
        clock=clock,
        # The "servos" are a Python thread: give the SDK its default 16 ms latency (34 ms reply timeouts),
        # not the 1 ms of a U2D2 with the udev rule, so a busy emulator is not a missing servo.
        dynamixel=dataclasses.replace(dyn, port=bus.path, latency_timer_ms=max(dyn.latency_timer_ms, 16)),
        sensorboard=dataclasses.replace(sb, port=board.path),
        magnets=dataclasses.replace(mag, pin_factory="mock"),
        joints=joints,
    )
    if backing is not None:
        hal.magnets = backing.magnets
    hal.world = EmulatedDevices(bus, board, world)
    return hal


def make_emulated_sim_hal(
    scenario: Any, *, seed: int = 0, trial: int = 0, clock: Clock, config: Any = None
) -> Hal:
    """`avisd sim --devices emulated`: the real drivers over the emulators, backed by the sim world.

    The emulators run on the daemon's clock, so the Bus Watchdog and the frame rate follow physics time.
    Use it at wall-clock speed (`--realtime`): with a virtual clock the loop races ahead of the threads
    that move bytes over the ptys, and sensor frames arrive late (the daemon faults them as stale).
    """
    from hal.sim import make_sim_hal

    sim = make_sim_hal(
        scenario,
        seed=seed,
        trial=trial,
        clock=clock,
        settings=getattr(config, "sim", None),
        joints=getattr(config, "joints", None),
    )
    return make_emulated_hal(config, clock=clock, backing=sim, emulator_clock=clock)
