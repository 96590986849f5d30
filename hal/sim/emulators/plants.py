"""Back the emulators by another HAL's ports, e.g. stream C's MuJoCo sim HAL: the whole hardware path
(real drivers, wire protocols, ptys) with the physics world behind it (`avisd sim --devices emulated`).

Rules:
- `HalPlant` is a ServoPlant: each time the bus emulator advances, the goals in the emulated control
  tables (ticks) go to the backing ServoBus as joint angles, and its JointState comes back as present
  position / velocity / current / voltage / temperature ticks. The backing bus is opened on the first
  advance and the tables adopt its pose (goal := present), as the real servos would be found.
- `HalSensorSource` is a SensorSource: each emulated frame carries the backing board's newest frame.
- Both run in the emulators' threads; the backing parts read their own injected clock (the sim parts
  advance the world to it), so physics time stays the daemon's clock time.
- What is not carried across: servo torque-off by Shutdown and reboots act on the emulated tables only.
"""

from __future__ import annotations

import asyncio
from collections.abc import Mapping
from typing import Any

import numpy as np

from hal.dynamixel import control_table as ct
from hal.ports import JOINT_NAMES, SensorBoard, SensorFrame, ServoBus
from hal.settings import JointSettings
from hal.sim.emulators.dynamixel import EmulatedServo
from hal.sim.emulators.sensorboard import SensorSample


class HalPlant:
    advance_before_reply = False  # physics is costly: the bus advances it between packets

    def __init__(self, servos: ServoBus, joints: Mapping[str, JointSettings]) -> None:
        self._servos = servos
        self._joints = [joints[n] for n in JOINT_NAMES]
        self._opened = False
        self._last_goal_ticks: list[int] | None = None

    def advance(self, now_s: float, servos: Mapping[int, EmulatedServo]) -> None:
        if not self._opened:
            state = self._servos.open()
            self._opened = True
            self._write_present(servos, state.position_rad, state.velocity_rad_s, state.current_a,
                                state.voltage_v, state.temperature_c, adopt=True)  # fmt: skip
            return
        ticks = [servos[j.id].get(ct.GOAL_POSITION) for j in self._joints]
        if ticks != self._last_goal_ticks:
            goal = np.array([ct.tick_to_joint(t, j) for t, j in zip(ticks, self._joints, strict=True)])
            self._servos.write_goals(goal)
            self._last_goal_ticks = ticks
        state = self._servos.read()
        self._write_present(servos, state.position_rad, state.velocity_rad_s, state.current_a,
                            state.voltage_v, state.temperature_c, adopt=False)  # fmt: skip

    def _write_present(
        self,
        servos: Mapping[int, EmulatedServo],
        pos: np.ndarray,
        vel: np.ndarray,
        cur: np.ndarray,
        volt: np.ndarray,
        temp: np.ndarray,
        *,
        adopt: bool,
    ) -> None:
        for i, j in enumerate(self._joints):
            s = servos[j.id]
            tick = ct.joint_to_tick(float(pos[i]), j)
            s.set(ct.PRESENT_POSITION, tick)
            s.position_f = float(tick)
            s.set(ct.PRESENT_VELOCITY, round(j.direction * float(vel[i]) / ct.RAD_S_PER_VELOCITY_RAW))
            s.set(ct.PRESENT_CURRENT, round(j.direction * float(cur[i]) / ct.A_PER_CURRENT_RAW))
            s.set(ct.PRESENT_INPUT_VOLTAGE, round(float(volt[i]) / ct.V_PER_VOLTAGE_RAW))
            s.set(ct.PRESENT_TEMPERATURE, round(float(temp[i])))
            if adopt:
                s.set(ct.GOAL_POSITION, tick)


class HalSensorSource:
    """Frames from the backing board; with a `world` that has `sensor_frame(received_s)` (SimWorld) the
    frame is taken from the physics state as the servo path last advanced it, so the sensor thread
    never runs physics itself (two threads stepping MuJoCo would starve the frame stream)."""

    def __init__(self, sensors: SensorBoard, world: Any = None) -> None:
        self._sensors = sensors
        self._world = world if hasattr(world, "sensor_frame") else None
        self._started = False

    def sample(self, now_s: float) -> SensorSample:
        if self._world is not None:
            frame: SensorFrame | None = self._world.sensor_frame(received_s=now_s)
        else:
            if not self._started:
                asyncio.run(self._sensors.start())  # the emulator thread has no loop of its own
                self._started = True
            frame = self._sensors.latest()
        if frame is None:
            return SensorSample()
        return SensorSample(
            ir_mm=tuple(max(0, min(0xFFFF, round(d))) for d in frame.ir_mm),
            steel=frame.steel,
            roll_rad=frame.roll_rad,
            status=frame.status,
        )
