"""The values that cross the controller boundary: observation in, command and trace out.

Rules:
- Units are in the names; IR in mm with 0 = nothing within range; joint angles in the paper's frame (rad).
- Tuples of two feet are (front, hind); front = the foot with the obstacle module, IND0, M5.
- A Trace names every neuron and unit by the paper's names ("mose.om", "sisn0.s12", "au1.16+", "mn.M4"),
  with the names fixed by the params so telemetry can record them as columns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Obs:
    ir_mm: NDArray[np.float64]  # (7,) IR0..IR6
    steel: NDArray[np.float64]  # (2,) IND0, IND1 as 1.0 = steel under the foot, 0.0 = none
    roll_rad: float  # IMU roll at the hind module
    joint_rad: NDArray[np.float64]  # (6,) present positions M0..M5
    magnet_on: tuple[bool, bool]  # (front, hind) what the magnets are actually doing now
    # (6,) present currents M0..M5 in A, + = driving the joint toward +; None where a caller has none (bench)
    current_a: NDArray[np.float64] | None = None


@dataclass(frozen=True)
class Command:
    joint_goal_rad: NDArray[np.float64]  # (6,) M0..M5
    magnet_on: tuple[bool, bool]  # (front, hind)


@dataclass(frozen=True)
class Trace:
    """The activity of every neuron and unit this tick; `names` is the same object every tick."""

    names: tuple[str, ...]
    values: NDArray[np.float64]

    def __getitem__(self, name: str) -> float:
        return float(self.values[self.names.index(name)])

    def as_dict(self) -> dict[str, float]:
        return dict(zip(self.names, self.values.tolist(), strict=True))
