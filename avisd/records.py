"""Per-tick records the loop hands to observers (telemetry, the sim runner, tests); plain values only.

Rules: a TickRecord is built once per tick after the write phase and never mutated; observers must not
block (the telemetry recorder copies it into a bounded buffer and writes off the loop).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from controller.api import Command, Obs, Trace
from hal.ports import JointState, SensorFrame


@dataclass(frozen=True)
class PhaseTimes:
    read_s: float = 0.0
    step_s: float = 0.0
    guard_s: float = 0.0
    write_s: float = 0.0


@dataclass(frozen=True)
class TickRecord:
    tick: int  # tick index since the loop started (skipped slots count)
    t_s: float  # the tick's scheduled deadline on the loop's clock
    lateness_s: float  # how late the tick started after its deadline
    mode: str  # supervisor mode: HOLD, RUN, STOPPING, ESTOP, FAULT
    joints: JointState | None  # what was read this tick (None if the read failed)
    sensors: SensorFrame | None
    obs: Obs | None  # what the controller saw (None when the controller did not run)
    proposed: Command | None  # what the controller asked for
    applied_goal_rad: NDArray[np.float64]  # what was written after the interlock
    applied_magnets: tuple[bool, bool]  # (front, hind) after the interlock
    trace: Trace | None  # every neuron's activity (None when the controller did not run)
    interventions: tuple[str, ...] = field(default=())  # interlock interventions this tick, e.g. "clamp.M2"
    phases: PhaseTimes = field(default_factory=PhaseTimes)
    overrun: bool = False
