"""The supervisor's modes as a pure transition table (no I/O, no clock): HOLD, RUN, STOPPING, ESTOP, FAULT.

Rules (the whole behaviour is the TABLE below plus three guards):
- HOLD is where start-up lands: goal := present, torque on, magnets as found (claimed on); nothing moves.
- RUN: the controller drives. STOPPING: the controller keeps stepping until both feet are attached,
  then HOLD. ESTOP and FAULT are latched holds: servos hold present position, magnets unchanged,
  controller frozen; FAULT carries a reason.
- Every (mode, event) pair is in TABLE. A pair mapped to a mode is accepted; a pair mapped to a
  `Refuse` is refused with its reason and changes nothing. Accepted events that keep the mode are
  idempotent no-ops (a second estop, stop while already held).
- Guards: `reset` leaves ESTOP/FAULT for HOLD only when no fault cause is still present;
  `release` (one foot off the pipe, by hand) needs confirm=true, and is refused for the last attached
  foot unless force=true too; `fault` always latches (from any mode, FAULT wins over ESTOP).
- The supervisor decides; the daemon acts (hold on entering a hold mode, arm the bus watchdog on
  entering RUN, switch the released foot's magnet off through the interlock).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from enum import StrEnum


class Mode(StrEnum):
    HOLD = "HOLD"
    RUN = "RUN"
    STOPPING = "STOPPING"
    ESTOP = "ESTOP"
    FAULT = "FAULT"


HOLD_MODES: frozenset[Mode] = frozenset({Mode.HOLD, Mode.ESTOP, Mode.FAULT})
DRIVE_MODES: frozenset[Mode] = frozenset({Mode.RUN, Mode.STOPPING})
EVENTS: tuple[str, ...] = ("start", "stop", "estop", "reset", "fault", "both_feet_attached", "release")
FOOT_ALIASES: Mapping[str, str] = {"front": "front", "hind": "hind", "rear": "hind"}


@dataclass(frozen=True)
class Refuse:
    reason: str


_LATCHED = "is latched: send reset once the cause is gone"

# (mode, event) -> next mode, or Refuse(reason). Guards for reset and release are applied after lookup.
TABLE: Mapping[tuple[Mode, str], Mode | Refuse] = {
    (Mode.HOLD, "start"): Mode.RUN,
    (Mode.HOLD, "stop"): Mode.HOLD,
    (Mode.HOLD, "estop"): Mode.ESTOP,
    (Mode.HOLD, "reset"): Refuse("nothing to reset: mode is HOLD"),
    (Mode.HOLD, "fault"): Mode.FAULT,
    (Mode.HOLD, "both_feet_attached"): Mode.HOLD,
    (Mode.HOLD, "release"): Mode.HOLD,
    (Mode.RUN, "start"): Refuse("already running"),
    (Mode.RUN, "stop"): Mode.STOPPING,
    (Mode.RUN, "estop"): Mode.ESTOP,
    (Mode.RUN, "reset"): Refuse("nothing to reset: mode is RUN"),
    (Mode.RUN, "fault"): Mode.FAULT,
    (Mode.RUN, "both_feet_attached"): Mode.RUN,
    (Mode.RUN, "release"): Refuse("release only from HOLD or ESTOP: stop first"),
    (Mode.STOPPING, "start"): Refuse("stopping: wait for HOLD, then start"),
    (Mode.STOPPING, "stop"): Mode.STOPPING,
    (Mode.STOPPING, "estop"): Mode.ESTOP,
    (Mode.STOPPING, "reset"): Refuse("nothing to reset: mode is STOPPING"),
    (Mode.STOPPING, "fault"): Mode.FAULT,
    (Mode.STOPPING, "both_feet_attached"): Mode.HOLD,
    (Mode.STOPPING, "release"): Refuse("release only from HOLD or ESTOP: wait for HOLD"),
    (Mode.ESTOP, "start"): Refuse(f"ESTOP {_LATCHED}"),
    (Mode.ESTOP, "stop"): Mode.ESTOP,
    (Mode.ESTOP, "estop"): Mode.ESTOP,
    (Mode.ESTOP, "reset"): Mode.HOLD,
    (Mode.ESTOP, "fault"): Mode.FAULT,
    (Mode.ESTOP, "both_feet_attached"): Mode.ESTOP,
    (Mode.ESTOP, "release"): Mode.ESTOP,
    (Mode.FAULT, "start"): Refuse(f"FAULT {_LATCHED}"),
    (Mode.FAULT, "stop"): Mode.FAULT,
    (Mode.FAULT, "estop"): Mode.ESTOP,
    (Mode.FAULT, "reset"): Mode.HOLD,
    (Mode.FAULT, "fault"): Mode.FAULT,
    (Mode.FAULT, "both_feet_attached"): Mode.FAULT,
    (Mode.FAULT, "release"): Refuse("release only from HOLD or ESTOP: reset the FAULT first"),
}


@dataclass(frozen=True)
class SupervisorState:
    mode: Mode = Mode.HOLD
    reason: str = "started: holding the pose as found"


@dataclass(frozen=True)
class Event:
    name: str
    reason: str = ""  # why (fault reason, "estop by uid 1000")
    foot: str | None = None  # release: front | hind (rear = hind)
    confirm: bool = False
    force: bool = False


@dataclass(frozen=True)
class Context:
    """What the guards need to know about the world, supplied by the daemon."""

    fault_causes: tuple[str, ...] = ()  # fault causes still present now
    attached: tuple[bool, bool] = (True, True)  # (front, hind): magnet on and steel under it


@dataclass(frozen=True)
class Decision:
    accepted: bool
    state: SupervisorState  # the state after the event (unchanged when refused)
    reason: str = ""  # why it was refused, or a note on an accepted event
    release_foot: str | None = None  # accepted release: which foot's magnet goes off
    forced: bool = False  # accepted release that overrides the last-foot rule


def _refuse(state: SupervisorState, reason: str) -> Decision:
    return Decision(False, state, reason)


def transition(state: SupervisorState, event: Event, ctx: Context = Context()) -> Decision:
    """The one pure function: (state, event, context) -> decision. Never raises for a known event."""
    if event.name not in EVENTS:
        return _refuse(state, f"unknown event {event.name!r}")
    target = TABLE[(state.mode, event.name)]
    if isinstance(target, Refuse):
        return _refuse(state, target.reason)
    if event.name == "reset" and ctx.fault_causes:
        return _refuse(state, f"cannot reset: cause still present: {'; '.join(ctx.fault_causes)}")
    if event.name == "release":
        return _release(state, event, ctx)
    if event.name == "fault":
        reason = event.reason or "fault"
        return Decision(True, SupervisorState(Mode.FAULT, reason))
    if target == state.mode:
        return Decision(True, state, f"already {state.mode.value}")
    reason = event.reason or _default_reason(event.name, target)
    return Decision(True, SupervisorState(target, reason))


def _default_reason(event: str, target: Mode) -> str:
    return {
        "start": "started by request",
        "stop": "stopping by request",
        "estop": "e-stop",
        "reset": "reset: holding",
        "both_feet_attached": "stopped: both feet attached",
    }.get(event, f"{event} -> {target.value}")


def _release(state: SupervisorState, event: Event, ctx: Context) -> Decision:
    foot = FOOT_ALIASES.get(event.foot or "")
    if foot is None:
        return _refuse(state, f"release needs foot front or rear (hind), got {event.foot!r}")
    if not event.confirm:
        return _refuse(state, "release switches a magnet off: repeat with confirm=true")
    i = 0 if foot == "front" else 1
    other_attached = ctx.attached[1 - i]
    last_foot = ctx.attached[i] and not other_attached
    if last_foot and not event.force:
        return _refuse(
            state,
            f"the {foot} foot is the last one attached: releasing it drops the robot (force=true overrides)",
        )
    return Decision(True, replace(state), f"releasing the {foot} foot", release_foot=foot, forced=last_foot)
