"""Scripted test doubles for the HAL ports and the controller: fast, deterministic, recording every call.

Rules: fakes over mocks. Each fake implements its port (hal/ports.py) with plain state, records every call
in `calls` (name, args) so tests can assert on what the daemon did, and takes failures to inject as data
(`fail_reads`, `hang`). No real sleeps: `hang` blocks the worker thread on an Event the test releases.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controller.api import Command, Obs, Trace
from hal.ports import Hal, JointState, MagnetState, PortStats, SensorFrame

HOME_RAD = np.array([0.0, -0.9, 1.54, 0.0, -0.85, 0.0])


def controller_obs(
    ir: tuple[float, ...] = (0.0, 0.0, 28.0, 4.0, 4.0, 4.0, 4.0),
    steel: tuple[float, float] = (1.0, 1.0),
    roll: float = 0.0,
    magnets: tuple[bool, bool] = (True, True),
) -> Obs:
    """One controller observation at the published home pose (HOME_RAD): IRs in mm, IND levels, roll."""
    return Obs(
        ir_mm=np.array(ir, dtype=float),
        steel=np.array(steel, dtype=float),
        roll_rad=roll,
        joint_rad=HOME_RAD.copy(),
        magnet_on=magnets,
    )


class ManualClock:
    """A monotonic clock (hal.ports.Clock) that moves only when a test sets `t_s`."""

    def __init__(self, t_s: float = 0.0) -> None:
        self.t_s = t_s

    def __call__(self) -> float:
        return self.t_s


def joint_state(
    position_rad: NDArray[np.float64], hardware_error_raw: tuple[int, ...] = (0,) * 6
) -> JointState:
    z = np.zeros(6)
    return JointState(
        position_rad=np.array(position_rad, dtype=np.float64),
        velocity_rad_s=z.copy(),
        current_a=z.copy(),
        voltage_v=np.full(6, 12.0),
        temperature_c=np.full(6, 30.0),
        hardware_error_raw=hardware_error_raw,
    )


class FakeServoBus:
    """Six servos that track their goal instantly. Records every call (from the worker thread)."""

    def __init__(self, position_rad: NDArray[np.float64] | None = None) -> None:
        self.position_rad = np.array(HOME_RAD if position_rad is None else position_rad, dtype=np.float64)
        self.torque_on = True
        self.calls: list[tuple[str, tuple[Any, ...]]] = []
        self.fail_reads: list[Exception] = []  # raised by the next read() calls, in order
        self.fail_open: Exception | None = None
        self.hardware_error_raw: tuple[int, ...] = (0,) * 6
        self.hang: threading.Event | None = None  # read() blocks until the test sets it
        self.watchdog_armed = False
        self.lock = threading.Lock()

    def _record(self, name: str, *args: Any) -> None:
        with self.lock:
            self.calls.append((name, args))

    def names(self) -> list[str]:
        with self.lock:
            return [c[0] for c in self.calls]

    def open(self) -> JointState:
        self._record("open")
        if self.fail_open is not None:
            raise self.fail_open
        return joint_state(self.position_rad)

    def read(self) -> JointState:
        self._record("read")
        if self.hang is not None:
            self.hang.wait()
        if self.fail_reads:
            raise self.fail_reads.pop(0)
        return joint_state(self.position_rad, self.hardware_error_raw)

    def write_goals(self, goal_rad: NDArray[np.float64]) -> None:
        self._record("write_goals", np.array(goal_rad))
        self.position_rad = np.array(goal_rad, dtype=np.float64)

    def hold(self) -> None:
        self._record("hold")

    def set_watchdog(self, armed: bool) -> None:
        self._record("set_watchdog", armed)
        self.watchdog_armed = armed

    def reboot(self, joint: str) -> None:
        self._record("reboot", joint)

    def close(self) -> None:
        self._record("close")

    def torque_off(self) -> None:  # not part of the port: here so a test would see it if anything called it
        self._record("torque_off")
        self.torque_on = False

    def stats(self) -> PortStats:
        return PortStats({"reads": self.names().count("read")})


class FakeSensorBoard:
    """A board that delivers one fresh frame per latest() call (received now), unless told otherwise."""

    def __init__(self, clock: Callable[[], float], *, steel: tuple[bool, bool] = (True, True)) -> None:
        self.clock = clock
        self.steel = steel
        self.ir_mm: tuple[float, ...] = (0.0,) * 7
        self.seq = 0
        self.frozen = False  # True: latest() keeps returning the last frame (it goes stale)
        self.seq_jump = 0  # added to the next frame's seq (a gap)
        self.status = 0  # board status bits of the next frames
        self.gap_faults: int | None = None  # a driver's count of gaps > max_seq_gap (None: not reported)
        self.started = False
        self.stopped = False
        self._last: SensorFrame | None = None

    async def start(self) -> None:
        self.started = True

    def latest(self) -> SensorFrame | None:
        if self.frozen and self._last is not None:
            return self._last
        self.seq += 1 + self.seq_jump
        self.seq_jump = 0
        self._last = SensorFrame(
            seq=self.seq,
            ir_mm=self.ir_mm,
            steel=self.steel,
            roll_rad=0.0,
            status=self.status,
            received_s=self.clock(),
        )
        return self._last

    async def stop(self) -> None:
        self.stopped = True

    def stats(self) -> PortStats:
        counters = {"frames": self.seq}
        if self.gap_faults is not None:
            counters["gap_faults"] = self.gap_faults
        return PortStats(counters)


class FakeMagnets:
    """Two magnet outputs; `sets` records every set() so a test can prove nothing switched one off."""

    def __init__(self, on: tuple[bool, bool] = (True, True)) -> None:
        self.on = on
        self.opened = False
        self.closed = False
        self.sets: list[tuple[bool, bool]] = []

    def open(self) -> MagnetState:
        self.opened = True
        self.on = (True, True)  # claimed ON
        return MagnetState(self.on)

    def set(self, on: tuple[bool, bool]) -> None:
        self.sets.append((bool(on[0]), bool(on[1])))
        self.on = (bool(on[0]), bool(on[1]))

    def state(self) -> MagnetState:
        return MagnetState(self.on)

    def close(self) -> None:
        self.closed = True

    def switched_off(self) -> bool:
        """True if any set() ever turned a magnet off."""
        return any(not a or not b for a, b in self.sets)


@dataclass
class FakeHal:
    servos: FakeServoBus
    sensors: FakeSensorBoard
    magnets: FakeMagnets

    def as_hal(self) -> Hal:
        return Hal(servos=self.servos, sensors=self.sensors, magnets=self.magnets)


def make_fake_hal(clock: Callable[[], float], **kw: Any) -> FakeHal:
    return FakeHal(FakeServoBus(), FakeSensorBoard(clock, **kw), FakeMagnets())


TRACE_NAMES = ("mose.om", "sisn0.s0", "sisn0.s1", "sisn1.n4", "sisn1.n5")


@dataclass
class FakeController:
    """A scripted controller: goal = present + offset each step, magnets as scripted; counts steps."""

    offset_rad: float = 0.01
    magnets: tuple[bool, bool] = (True, True)
    goal_fn: Callable[[int, NDArray[np.float64]], NDArray[np.float64]] | None = None
    om: float = 1.0
    steps: int = 0
    initial: list[NDArray[np.float64]] = field(default_factory=list)
    raise_at: int | None = None
    # More trace values from step `from_step` on (before it they read 0), e.g. LoCo's roll hold
    extra_trace: dict[str, float] = field(default_factory=dict)
    extra_from_step: int = 1

    names: tuple[str, ...] = field(init=False, default=TRACE_NAMES)  # Trace.names: one object every tick

    def __post_init__(self) -> None:
        self.names = TRACE_NAMES + tuple(self.extra_trace)

    def initial_state(self, joint_rad: NDArray[np.float64]) -> int:
        self.initial.append(np.array(joint_rad))
        return 0

    def step(self, state: int, obs: Obs) -> tuple[int, Command, Trace]:
        self.steps += 1
        if self.raise_at is not None and self.steps == self.raise_at:
            raise RuntimeError("scripted controller failure")
        goal = (
            obs.joint_rad + self.offset_rad
            if self.goal_fn is None
            else self.goal_fn(self.steps, obs.joint_rad)
        )
        values = [self.om, 0.9, 0.1, 0.9, 0.95]  # odd n: an output neuron
        if self.extra_trace:
            on = self.steps >= self.extra_from_step
            values += [v if on else 0.0 for v in self.extra_trace.values()]
        trace = Trace(self.names, np.array(values))
        return state + 1, Command(joint_goal_rad=goal, magnet_on=self.magnets), trace


def weights_copy(tmp_path: Path, name: str, text: str) -> Path:
    """A copy of controller/data in tmp_path with the file `name` (e.g. "sisn2.toml") replaced by `text`."""
    import controller

    for f in (Path(controller.__file__).parent / "data").glob("*.toml"):
        (tmp_path / f.name).write_text(text if f.name == name else f.read_text())
    return tmp_path
