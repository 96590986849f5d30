"""The supervisor's transition table, step by step (h11 style): accepted, refused, guards."""

from __future__ import annotations

import pytest

from avisd.supervisor import EVENTS, TABLE, Context, Event, Mode, Refuse, SupervisorState, transition


def at(mode: Mode) -> SupervisorState:
    return SupervisorState(mode, "test")


def test_every_mode_event_pair_is_in_the_table() -> None:
    assert {(m, e) for m in Mode for e in EVENTS} == set(TABLE)


@pytest.mark.parametrize(
    ("mode", "event", "target"),
    [
        (Mode.HOLD, "start", Mode.RUN),
        (Mode.RUN, "stop", Mode.STOPPING),
        (Mode.STOPPING, "both_feet_attached", Mode.HOLD),
        (Mode.RUN, "estop", Mode.ESTOP),
        (Mode.STOPPING, "estop", Mode.ESTOP),
        (Mode.HOLD, "estop", Mode.ESTOP),
        (Mode.RUN, "fault", Mode.FAULT),
        (Mode.ESTOP, "fault", Mode.FAULT),
        (Mode.FAULT, "estop", Mode.ESTOP),
        (Mode.ESTOP, "reset", Mode.HOLD),
        (Mode.FAULT, "reset", Mode.HOLD),
    ],
)
def test_accepted_transition(mode: Mode, event: str, target: Mode) -> None:
    d = transition(at(mode), Event(event))
    assert d.accepted
    assert d.state.mode == target


@pytest.mark.parametrize(
    ("mode", "event"),
    [
        (Mode.RUN, "start"),
        (Mode.ESTOP, "start"),
        (Mode.FAULT, "start"),
        (Mode.STOPPING, "start"),
        (Mode.HOLD, "reset"),
        (Mode.RUN, "reset"),
        (Mode.RUN, "release"),
        (Mode.STOPPING, "release"),
        (Mode.FAULT, "release"),
    ],
)
def test_illegal_transition_is_refused_with_a_reason_and_changes_nothing(mode: Mode, event: str) -> None:
    state = at(mode)
    d = transition(state, Event(event, foot="front", confirm=True))
    assert not d.accepted
    assert d.reason
    assert d.state is state


def test_estop_is_idempotent() -> None:
    d = transition(at(Mode.ESTOP), Event("estop"))
    assert d.accepted and d.state.mode == Mode.ESTOP


def test_both_feet_attached_only_matters_in_stopping() -> None:
    assert transition(at(Mode.RUN), Event("both_feet_attached")).state.mode == Mode.RUN


def test_fault_carries_its_reason() -> None:
    d = transition(at(Mode.RUN), Event("fault", reason="servo M2: overload"))
    assert d.state == SupervisorState(Mode.FAULT, "servo M2: overload")


def test_reset_refused_while_the_fault_cause_is_present() -> None:
    d = transition(at(Mode.FAULT), Event("reset"), Context(fault_causes=("sensors.stale: 0.5 s old",)))
    assert not d.accepted
    assert "sensors.stale" in d.reason
    assert d.state.mode == Mode.FAULT


def test_reset_accepted_once_the_cause_is_gone() -> None:
    assert transition(at(Mode.FAULT), Event("reset"), Context(fault_causes=())).state.mode == Mode.HOLD


def test_release_needs_confirm() -> None:
    d = transition(at(Mode.HOLD), Event("release", foot="front"), Context(attached=(True, True)))
    assert not d.accepted and "confirm" in d.reason


def test_release_of_one_of_two_attached_feet_is_accepted() -> None:
    d = transition(at(Mode.HOLD), Event("release", foot="rear", confirm=True), Context(attached=(True, True)))
    assert d.accepted
    assert d.release_foot == "hind"
    assert not d.forced
    assert d.state.mode == Mode.HOLD


def test_release_of_the_last_attached_foot_is_refused() -> None:
    d = transition(
        at(Mode.ESTOP), Event("release", foot="front", confirm=True), Context(attached=(True, False))
    )
    assert not d.accepted
    assert "last one attached" in d.reason


def test_release_of_the_last_attached_foot_with_force() -> None:
    ctx = Context(attached=(True, False))
    d = transition(at(Mode.ESTOP), Event("release", foot="front", confirm=True, force=True), ctx)
    assert d.accepted and d.forced and d.release_foot == "front"


def test_release_of_a_detached_foot_is_not_the_last_foot() -> None:
    d = transition(
        at(Mode.HOLD), Event("release", foot="hind", confirm=True), Context(attached=(True, False))
    )
    assert d.accepted and not d.forced


def test_release_of_an_unknown_foot_is_refused() -> None:
    assert not transition(at(Mode.HOLD), Event("release", foot="left", confirm=True)).accepted


def test_unknown_event_is_refused() -> None:
    assert not transition(at(Mode.HOLD), Event("jump")).accepted


def test_refusals_in_the_table_are_refuse_values() -> None:
    assert all(isinstance(v, Mode | Refuse) for v in TABLE.values())
