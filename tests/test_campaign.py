"""Fault campaigns (avisd/campaign.py): reproducible schedules, invariant checks that can fail, a short
seeded campaign and one schedule per persistent fault kind through the real drivers and pty emulators.

Rules: the campaign runs on the WallClock (the emulators answer in real time), so these tests take real
time (~40 s in all) but assert no timing: only latches, holds, feet, magnets and reports. The invariant
checks are exercised first on synthetic TickRecords, so each one is shown to be able to fail.
"""

from __future__ import annotations

import asyncio
import dataclasses
import multiprocessing
import os
import signal
import time
from types import SimpleNamespace

import numpy as np
import pytest

from avisd import campaign
from avisd.config import Config
from avisd.records import TickRecord
from controller.api import Command
from tests.fakes import joint_state

HOME = np.array([0.0, -0.9, 1.54, 0.0, -0.85, 0.0])


def record(
    tick: int, mode: str = "RUN", magnets=(True, True), goal=HOME, proposed_magnets=None
) -> TickRecord:
    proposed = None if proposed_magnets is None else Command(goal, proposed_magnets)
    return TickRecord(
        tick=tick,
        t_s=tick / 30,
        lateness_s=0.0,
        mode=mode,
        joints=None,
        sensors=None,
        obs=None,
        proposed=proposed,
        applied_goal_rad=np.array(goal),
        applied_magnets=magnets,
        trace=None,
    )


def injector(faults=()) -> campaign.Injector:
    schedule = campaign.Schedule(0, 0, 90, tuple(faults))
    result = campaign.ScheduleResult(schedule)
    return campaign.Injector(schedule, Config(), SimpleNamespace(world=None), result)


def names(inj: campaign.Injector) -> list[str]:
    return [v.invariant for v in inj.result.violations]


# ----------------------------------------------------------------------------------- schedules


def test_the_same_seed_and_index_give_the_same_schedule():
    assert campaign.make_schedule(7, 3) == campaign.make_schedule(7, 3)


def test_different_seeds_give_different_schedules():
    assert [campaign.make_schedule(1, i) for i in range(10)] != [
        campaign.make_schedule(2, i) for i in range(10)
    ]


def test_faults_come_after_the_warm_up_and_leave_room_to_see_the_hold():
    for i in range(50):
        s = campaign.make_schedule(0, i)
        assert all(campaign.WARMUP_TICKS <= f.tick <= s.ticks - 25 for f in s.faults)


def test_nothing_is_scheduled_after_a_sigterm():
    for i in range(200):
        faults = campaign.make_schedule(5, i).faults
        if any(f.kind == "sigterm" for f in faults):
            assert faults[-1].kind == "sigterm"


# ------------------------------------------------------------------------ invariants can fail


def test_a_tick_with_no_foot_attached_is_a_fall_and_a_violation():
    inj = injector()
    inj(record(0, magnets=(False, False)))
    assert inj.result.falls == 1 and names(inj) == ["foot"]


def test_a_magnet_released_in_hold_is_a_violation():
    inj = injector()
    inj(record(0, mode="HOLD"))
    inj(record(1, mode="HOLD", magnets=(False, True)))
    assert names(inj) == ["magnet"]


def test_a_magnet_released_by_the_controller_in_run_is_not_a_violation():
    inj = injector()
    inj(record(0))
    inj(record(1, magnets=(False, True), proposed_magnets=(False, True)))
    assert names(inj) == []


def test_a_goal_that_changes_in_fault_is_a_hold_violation():
    inj = injector()
    inj(record(0, mode="FAULT"))
    inj(record(1, mode="FAULT"))
    inj(record(2, mode="FAULT", goal=HOME + 0.1))
    assert names(inj) == ["hold"]


def test_a_retried_hold_may_move_the_goal_to_the_present_pose_once():
    inj = injector()
    inj(record(0, mode="FAULT"))
    inj(record(1, mode="FAULT"))
    present = HOME + 0.1
    inj(dataclasses.replace(record(2, mode="FAULT", goal=present), joints=joint_state(present)))
    inj(record(3, mode="FAULT", goal=present))
    assert names(inj) == [] and inj.result.hold_retries == 1


def test_a_persistent_fault_not_latched_in_time_is_a_latch_violation():
    inj = injector([campaign.Fault("sensor_silence", 1)])
    inj.devices = SimpleNamespace(sensor_board=SimpleNamespace(silence=lambda on: None), servo_bus=None)
    for k in range(20):
        inj(record(k))
    assert names(inj) == ["latch"]


def test_a_fault_logged_twice_is_a_report_violation():
    result = campaign.ScheduleResult(campaign.Schedule(0, 0, 90, ()))
    logs = [{"event": "fault", "cause": "sensors.stale", "reason": "old"}] * 2
    campaign._check_reports(logs, {"faults": [{"cause": "sensors.stale", "reason": "old"}]}, result)
    assert [v.invariant for v in result.violations] == ["reported"]


def test_a_fault_missing_from_status_is_a_report_violation():
    result = campaign.ScheduleResult(campaign.Schedule(0, 0, 90, ()))
    logs = [{"event": "fault", "cause": "sensors.stale", "reason": "old"}]
    campaign._check_reports(logs, {"faults": [], "mode": "FAULT"}, result)
    assert [v.invariant for v in result.violations] == ["reported"]


# ------------------------------------------------------------------ the host-pause meter


def _meter_in_child(conn, spin_s: float) -> None:
    meter = campaign.HostPauseMeter()
    meter.start()
    conn.send("ready")
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < spin_s:
        sum(range(15_000_000))  # one C call that holds the GIL (~0.3 s): the meter's wake-up waits for it
    meter.stop()
    conn.send(meter.max_pause_s)


@pytest.mark.parametrize("stop_s", [0.0, 0.25])
def test_host_pause_meter_counts_the_process_stopped_not_its_own_busy_threads(stop_s):
    # The child's main thread holds the GIL in long C calls for 0.8 s (the meter's wake-ups are late, but
    # the process is on the CPU); the parent SIGSTOPs it for stop_s in the middle: only that is a host pause.
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_meter_in_child, args=(child, 0.8))
    proc.start()
    try:
        assert parent.poll(10) and parent.recv() == "ready"
        time.sleep(0.2)
        if stop_s:
            os.kill(proc.pid, signal.SIGSTOP)
            time.sleep(stop_s)
            os.kill(proc.pid, signal.SIGCONT)
        assert parent.poll(10)
        pause_s = parent.recv()
    finally:
        proc.join(5)
    if stop_s:
        assert pause_s > 0.6 * stop_s
    else:
        assert pause_s < 0.6 * 0.25


# ------------------------------------------------------------------ campaigns over the emulators


@pytest.mark.slow
def test_short_seeded_campaign_has_no_crashes_falls_or_invariant_violations():
    report = asyncio.run(campaign.run_campaign(6, seed=0, ticks=80))
    s = report.summary()
    assert s["faults_injected"] >= 6
    assert (s["crashes"], s["falls"], s["invariant_violations"]) == (0, 0, 0), campaign.format_report(report)


@pytest.mark.slow
@pytest.mark.parametrize("kind", campaign.PERSISTENT)
def test_each_persistent_fault_latches_fault_holds_and_is_reported_once(kind):
    report = asyncio.run(campaign.run_campaign(1, seed=11, ticks=55, kinds=(kind,)))
    (r,) = report.results
    assert r.fault_tick is not None, f"{kind} never latched FAULT"
    assert r.violations == [], campaign.format_report(report)
    assert r.reported and all(x["reason"] for x in r.reported)


@pytest.mark.slow
@pytest.mark.parametrize("kind", campaign.TRANSIENT)
def test_each_transient_fault_is_absorbed_without_fault(kind):
    # A host stall (this VM pauses for up to ~200 ms) makes a FAULT that is the machine's, not the fault's:
    # the emulator's own thread starved past max_frame_age_s (a stale frame), or the whole process kept off
    # the CPU past the bus deadline (HostPauseMeter; a DeadlineExceeded). Such a run is repeated, and the
    # assertion holds for the first run without one.
    for _attempt in range(3):
        report = asyncio.run(campaign.run_campaign(1, seed=12, ticks=50, kinds=(kind,)))
        (r,) = report.results
        if r.host_stalls == 0:
            break
    assert r.host_stalls == 0, f"every attempt saw a host stall: {campaign.format_report(report)}"
    assert r.fault_tick is None and r.violations == [], campaign.format_report(report)


@pytest.mark.slow
def test_campaign_over_the_emulators_backed_by_the_mujoco_world_has_no_falls_or_violations():
    report = asyncio.run(campaign.run_campaign(2, seed=4, ticks=60, world="sim"))
    s = report.summary()
    assert (s["crashes"], s["falls"], s["invariant_violations"]) == (0, 0, 0), campaign.format_report(report)
    assert "MuJoCo" in s["what_runs"]
