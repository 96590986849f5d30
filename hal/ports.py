"""The HAL ports (typing.Protocol) and the value types that cross them; no I/O here.

Rules:
- Joint quantities are in the paper's joint frame (rad, M0..M5 order); drivers apply servo id, zero offset
  and direction from `hal.settings.JointSettings`, so the daemon never sees raw ticks.
- Feet are named physically: "front" carries the obstacle module (IR0..IR4, IND0, M5), "hind" carries the
  IMU (IR5, IR6, IND1, M0). Tuples of two are always (front, hind).
- IR distances are in mm with 0 meaning "nothing within range" (paper footnote 1).
- `ServoBus` methods block (dynamixel-sdk busy-waits); the daemon calls them from one worker thread with a
  deadline. `SensorBoard` and `Magnets` methods never block.
- Hold is the safe state: no port has a method that drops torque, and `Magnets.close()` never releases.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray

N_JOINTS = 6
N_IR = 7
JOINT_NAMES: tuple[str, ...] = ("M0", "M1", "M2", "M3", "M4", "M5")
Foot = Literal["front", "hind"]
FEET: tuple[Foot, Foot] = ("front", "hind")

# A monotonic clock in seconds; the daemon injects its (wall or virtual) clock into HAL parts that need time.
Clock = Callable[[], float]


@dataclass(frozen=True)
class JointState:
    """One read of every servo, in the joint frame."""

    position_rad: NDArray[np.float64]
    velocity_rad_s: NDArray[np.float64]
    current_a: NDArray[np.float64]
    voltage_v: NDArray[np.float64]
    temperature_c: NDArray[np.float64]
    # Hardware Error Status (70) per servo, raw bits; 0 = healthy. May be stale (read at a lower rate).
    hardware_error_raw: tuple[int, ...] = (0, 0, 0, 0, 0, 0)
    torque_on: tuple[bool, ...] = (True, True, True, True, True, True)


@dataclass(frozen=True)
class SensorFrame:
    """One frame from the sensor board (Arduino Nano): IR, inductive, IMU roll."""

    seq: int
    ir_mm: tuple[float, ...]  # IR0..IR6, 0 = nothing within range
    steel: tuple[bool, bool]  # IND0 (front), IND1 (hind): steel under the foot
    roll_rad: float  # IMU roll at the hind module, + = right side down (see hal/sim for the convention)
    status: int = 0  # board status bits, 0 = healthy
    received_s: float = 0.0  # host monotonic time the frame was completed


@dataclass(frozen=True)
class MagnetState:
    on: tuple[bool, bool]  # (front, hind): is the magnet driver commanded on


@dataclass(frozen=True)
class PortStats:
    """Counters a port reports for status and tick_stats; names are stable keys."""

    counters: dict[str, int] = field(default_factory=dict)


class ServoBus(Protocol):
    """Six position-controlled servos on one bus. Every method may block; call from the bus worker."""

    def open(self) -> JointState:
        """Open the port, check every servo, set goal := present, torque on. Returns the adopted pose."""

    def read(self) -> JointState:
        """One read of present position/velocity/current/voltage/temperature (+ error status)."""

    def write_goals(self, goal_rad: NDArray[np.float64]) -> None:
        """One write of six goal positions (joint frame, rad)."""

    def hold(self) -> None:
        """Goal := present position with torque on; used on e-stop/FAULT/stop. Never drops torque."""

    def set_watchdog(self, armed: bool) -> None:
        """Arm (RUN) or disarm the servos' own bus watchdog; disarming also clears a tripped one."""

    def reboot(self, joint: str) -> None:
        """Operator command (HOLD only): reboot one servo to clear a hardware error, then re-adopt it."""

    def close(self) -> None:
        """Close the port. Torque stays on: servos keep holding their last goal."""

    def stats(self) -> PortStats: ...


class SensorBoard(Protocol):
    """The sensor board; reading happens in the background (asyncio on the fd, or the sim)."""

    async def start(self) -> None:
        """Begin receiving frames; returns once the port is open (or is being reopened with back-off)."""

    def latest(self) -> SensorFrame | None:
        """The newest complete frame, or None if none has arrived yet. Never blocks."""

    async def stop(self) -> None: ...

    def stats(self) -> PortStats: ...


class Magnets(Protocol):
    """One electromagnet driver output per foot."""

    def open(self) -> MagnetState:
        """Claim both outputs in the ON state (never at the off level, not even for a moment)."""

    def set(self, on: tuple[bool, bool]) -> None:
        """Drive both outputs; the daemon's interlock has already checked the command."""

    def state(self) -> MagnetState: ...

    def close(self) -> None:
        """Give up the devices WITHOUT switching any magnet off (see hardware.md section 4)."""


@dataclass
class Hal:
    """The three ports the daemon drives; built by a factory from `[hal] kind`."""

    servos: ServoBus
    sensors: SensorBoard
    magnets: Magnets
    # Optional hook the sim uses to expose ground truth to the runner (never used by the daemon's logic).
    world: object | None = None
