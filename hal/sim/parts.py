"""The simulated HAL parts: SimServoBus, SimSensorBoard, SimMagnets over one shared SimWorld.

Rules:
- They implement the hal.ports Protocols exactly, so the daemon cannot tell them from the real drivers.
- Physics time is the injected clock's time: every read (servo bus, sensor board) first calls
  `world.advance_to(clock())`; nothing here sleeps or reads another clock.
- Start-up adopts the robot as found: `SimServoBus.open()` sets goal := present before "torque on", and
  `SimMagnets.open()` claims both magnets ON. `close()` drops neither torque nor a magnet.
- Servo semantics follow the Dynamixel: goals are clamped to the position limits (JointSettings min/max,
  the servo's EEPROM limits); the Bus Watchdog, once armed, trips if no goal write arrives within
  SimSettings.watchdog_s and then holds present position and ignores goals until disarmed.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hal.errors import DeviceMissing
from hal.ports import JOINT_NAMES, Clock, JointState, MagnetState, PortStats, SensorFrame
from hal.sim.world import SimWorld


class SimServoBus:
    """Six simulated Dynamixels (XM540-W270 at M1, M2, M4; XM430-W350 at M0, M3, M5)."""

    def __init__(self, world: SimWorld, clock: Clock) -> None:
        self._world = world
        self._clock = clock
        self._open = False
        self._watchdog_armed = False
        self._watchdog_tripped = False
        self._last_write_s = 0.0
        self._counters = {"reads": 0, "writes": 0, "watchdog_trips": 0, "ignored_writes": 0, "reboots": 0}

    def _sync(self) -> float:
        now = self._clock()
        self._world.advance_to(now)
        if (
            self._watchdog_armed
            and not self._watchdog_tripped
            and now - self._last_write_s > self._world.settings.watchdog_s
        ):
            self._watchdog_tripped = True
            self._counters["watchdog_trips"] += 1
            self._world.hold()
        return now

    def open(self) -> JointState:
        self._sync()
        self._world.adopt()
        self._open = True
        self._last_write_s = self._clock()
        return self._world.joint_state()

    def read(self) -> JointState:
        if not self._open:
            raise DeviceMissing("sim servo bus: read before open()")
        self._sync()
        self._counters["reads"] += 1
        return self._world.joint_state()

    def write_goals(self, goal_rad: NDArray[np.float64]) -> None:
        if not self._open:
            raise DeviceMissing("sim servo bus: write before open()")
        now = self._sync()
        if self._watchdog_tripped:
            self._counters["ignored_writes"] += 1
            return
        self._world.set_goals(goal_rad)
        self._last_write_s = now
        self._counters["writes"] += 1

    def hold(self) -> None:
        self._sync()
        self._world.hold()

    def set_watchdog(self, armed: bool) -> None:
        now = self._sync()
        self._watchdog_armed = armed
        self._last_write_s = now
        if not armed:
            self._watchdog_tripped = False

    def reboot(self, joint: str) -> None:
        if joint not in JOINT_NAMES:
            raise ValueError(f"joint: must be one of {', '.join(JOINT_NAMES)}, got {joint!r}")
        self._sync()
        self._world.reboot(JOINT_NAMES.index(joint))
        self._counters["reboots"] += 1

    def close(self) -> None:
        self._open = False  # torque stays on: the world keeps holding the last goal

    def stats(self) -> PortStats:
        return PortStats(counters=dict(self._counters))


class SimSensorBoard:
    """The sensor board: IR0..IR6 (mm, 0 = nothing within 400 mm), IND0/IND1, IMU roll at the hind module."""

    def __init__(self, world: SimWorld, clock: Clock) -> None:
        self._world = world
        self._clock = clock
        self._running = False
        self._frames = 0

    async def start(self) -> None:
        self._running = True

    def latest(self) -> SensorFrame | None:
        if not self._running:
            return None
        now = self._clock()
        self._world.advance_to(now)
        self._frames += 1
        return self._world.sensor_frame(received_s=now)

    async def stop(self) -> None:
        self._running = False

    def stats(self) -> PortStats:
        return PortStats(counters={"frames": self._frames})


class SimMagnets:
    """The two electromagnet drivers; the world applies the force through MuJoCo adhesion actuators."""

    def __init__(self, world: SimWorld, clock: Clock) -> None:
        self._world = world
        self._clock = clock
        self._on = (True, True)

    def open(self) -> MagnetState:
        self._world.advance_to(self._clock())
        self.set((True, True))  # claimed ON: never at the off level, not even for a moment
        return self.state()

    def set(self, on: tuple[bool, bool]) -> None:
        self._world.advance_to(self._clock())
        self._on = (bool(on[0]), bool(on[1]))
        self._world.set_magnets(self._on)

    def state(self) -> MagnetState:
        return MagnetState(on=self._on)

    def close(self) -> None:
        """Give up the outputs without switching anything off (the world keeps the magnets as they are)."""
