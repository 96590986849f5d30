"""The interlock: a pure function between the controller's command and the HAL, applied every tick.

Rules:
- Joints: a non-finite goal (NaN/inf) anywhere refuses the whole command: hold the present position,
  keep the magnets, and report a fault. Otherwise each goal is clamped to its joint limits, then
  moved from the last written goal toward it by at most `max_step_rad` per tick. With the last goal
  inside the limits the output always is; a last goal found outside them (a pose adopted at
  start-up) moves toward the limits at the rate limit instead of jumping.
- Magnets: a foot is attached when its magnet is on and its inductive sensor reports steel under it
  (or just when its magnet is on, with require_steel=false). A command that would leave no foot
  attached while one is attached now is refused: every attached foot keeps its magnet on. Only an
  operator's forced release (`allow_no_foot=True`) may leave none.
- Every intervention is named ("clamp.M2", "rate.M4", "refuse.nonfinite.M1", "refuse.last_foot") so the
  daemon can count them; names starting with "refuse." are refusals.
- Pure: no I/O, no clock, no state; inputs are never mutated.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hal.ports import JOINT_NAMES


@dataclass(frozen=True)
class Limits:
    min_rad: NDArray[np.float64]  # (6,)
    max_rad: NDArray[np.float64]  # (6,)
    max_step_rad: float
    require_steel: bool = True


@dataclass(frozen=True)
class Guarded:
    goal_rad: NDArray[np.float64]
    magnet_on: tuple[bool, bool]
    interventions: tuple[str, ...]
    fault: str | None = None  # set when the command had to be refused as a whole (NaN/inf)


def attached(
    magnet_on: Sequence[bool], steel: Sequence[bool], require_steel: bool = True
) -> tuple[bool, bool]:
    """(front, hind): magnet on and (if required) steel under the foot."""
    if require_steel:
        return (bool(magnet_on[0] and steel[0]), bool(magnet_on[1] and steel[1]))
    return (bool(magnet_on[0]), bool(magnet_on[1]))


def guard_magnets(
    proposed_on: Sequence[bool],
    magnet_on: Sequence[bool],
    steel: Sequence[bool],
    *,
    require_steel: bool = True,
    allow_no_foot: bool = False,
) -> tuple[tuple[bool, bool], tuple[str, ...]]:
    """The magnet half of the interlock: never leave no foot attached when one is."""
    out = (bool(proposed_on[0]), bool(proposed_on[1]))
    now = attached(magnet_on, steel, require_steel)
    after = attached(out, steel, require_steel)
    if any(now) and not any(after) and not allow_no_foot:
        kept = (out[0] or now[0], out[1] or now[1])
        return kept, ("refuse.last_foot",)
    return out, ()


def guard(
    limits: Limits,
    proposed_goal_rad: NDArray[np.float64],
    proposed_magnets: Sequence[bool],
    *,
    present_rad: NDArray[np.float64],
    last_goal_rad: NDArray[np.float64],
    magnet_on: Sequence[bool],
    steel: Sequence[bool],
    allow_no_foot: bool = False,
) -> Guarded:
    """Check one command; returns what may be written and the interventions it took."""
    goal = np.asarray(proposed_goal_rad, dtype=np.float64)
    if goal.shape != limits.min_rad.shape:
        return Guarded(
            np.array(present_rad, dtype=np.float64),
            (bool(magnet_on[0]), bool(magnet_on[1])),
            ("refuse.shape",),
            f"controller: joint goal of shape {goal.shape}, expected {limits.min_rad.shape}",
        )
    # Six joints: the element tests run on plain floats (numpy's per-call cost dominates at this size); the
    # arithmetic stays in numpy, so the written goal is the same to the bit.
    goal_l = goal.tolist()
    bad = [JOINT_NAMES[i] for i, x in enumerate(goal_l) if not math.isfinite(x)]
    if bad:
        return Guarded(
            np.array(present_rad, dtype=np.float64),
            (bool(magnet_on[0]), bool(magnet_on[1])),
            tuple(f"refuse.nonfinite.{n}" for n in bad),
            f"controller: non-finite joint goal for {', '.join(bad)}",
        )
    clamped = np.clip(goal, limits.min_rad, limits.max_rad)
    clamped_l = clamped.tolist()
    interventions = [f"clamp.{JOINT_NAMES[i]}" for i, x in enumerate(clamped_l) if x != goal_l[i]]
    last = np.asarray(last_goal_rad, dtype=np.float64)
    delta = clamped - last
    step = np.clip(delta, -limits.max_step_rad, limits.max_step_rad)
    delta_l = delta.tolist()
    interventions += [f"rate.{JOINT_NAMES[i]}" for i, x in enumerate(step.tolist()) if x != delta_l[i]]
    out_goal = last + step
    magnets, refused = guard_magnets(
        proposed_magnets, magnet_on, steel, require_steel=limits.require_steel, allow_no_foot=allow_no_foot
    )
    return Guarded(out_goal, magnets, (*interventions, *refused))
