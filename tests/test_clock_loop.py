"""The clocks and the deadline loop: absolute deadlines, skipped slots, overruns, tick_stats."""

from __future__ import annotations

import numpy as np
import pytest
from structlog.testing import capture_logs

from avisd.clock import VirtualClock, WallClock
from avisd.loop import TickLoop, TickSlot
from avisd.records import PhaseTimes, TickRecord
from tests.conftest import run

PERIOD_S = 0.1


def record(slot: TickSlot, phases: PhaseTimes | None = None) -> TickRecord:
    return TickRecord(
        tick=slot.tick,
        t_s=slot.t_s,
        lateness_s=slot.lateness_s,
        mode="HOLD",
        joints=None,
        sensors=None,
        obs=None,
        proposed=None,
        applied_goal_rad=np.zeros(6),
        applied_magnets=(True, True),
        trace=None,
        phases=phases or PhaseTimes(),
    )


def test_virtual_clock_moves_only_when_the_loop_sleeps() -> None:
    clock = VirtualClock()
    assert clock.now() == 0.0
    run(clock.sleep_until(2.5))
    assert clock.now() == 2.5
    run(clock.sleep_until(1.0))  # a deadline in the past never moves time back
    assert clock.now() == 2.5


def test_virtual_clock_never_goes_back() -> None:
    with pytest.raises(ValueError):
        VirtualClock().advance(-1.0)


def test_wall_clock_is_monotonic() -> None:
    clock = WallClock()
    a = clock.now()
    assert clock.now() >= a
    assert clock.realtime and not VirtualClock.realtime


def test_ticks_run_on_absolute_deadlines() -> None:
    clock = VirtualClock(start_s=100.0)
    loop = TickLoop(clock, PERIOD_S)
    slots: list[TickSlot] = []

    async def tick(slot: TickSlot) -> TickRecord:
        slots.append(slot)
        clock.advance(0.03)  # every tick costs 30 ms of the 100 ms period
        return record(slot)

    run(loop.run(tick, max_ticks=5))
    assert [s.tick for s in slots] == [0, 1, 2, 3, 4]
    assert [s.t_s for s in slots] == pytest.approx([100.0, 100.1, 100.2, 100.3, 100.4])
    assert loop.stats.overruns == 0
    assert loop.stats.skipped_slots == 0


def test_late_tick_skips_missed_slots_and_counts_one_overrun() -> None:
    clock = VirtualClock()
    loop = TickLoop(clock, PERIOD_S)
    slots: list[TickSlot] = []

    async def tick(slot: TickSlot) -> TickRecord:
        slots.append(slot)
        if slot.tick == 2:
            clock.advance(2.5 * PERIOD_S)  # an injected slow phase: 250 ms in a 100 ms slot
        return record(slot)

    run(loop.run(tick, max_ticks=5))
    # Tick 2 ended at t = 0.45: slots 3 and 4 are skipped (no burst), the next tick runs in slot 5.
    assert [s.tick for s in slots] == [0, 1, 2, 5, 6]
    assert [s.t_s for s in slots] == pytest.approx([0.0, 0.1, 0.2, 0.5, 0.6])
    assert loop.stats.overruns == 1
    assert loop.stats.skipped_slots == 2
    assert loop.stats.ticks == 5


def test_a_tick_that_exactly_fills_its_slot_is_not_an_overrun() -> None:
    clock = VirtualClock()
    loop = TickLoop(clock, 0.125)

    async def tick(slot: TickSlot) -> TickRecord:
        clock.advance(0.125)
        return record(slot)

    run(loop.run(tick, max_ticks=4))
    assert loop.stats.overruns == 0


def test_stop_when_ends_the_run_after_that_tick() -> None:
    clock = VirtualClock()
    loop = TickLoop(clock, PERIOD_S)
    seen: list[int] = []

    async def tick(slot: TickSlot) -> TickRecord:
        seen.append(slot.tick)
        return record(slot)

    run(loop.run(tick, stop_when=lambda rec: rec.tick == 3))
    assert seen == [0, 1, 2, 3]


def test_tick_stats_once_per_interval_and_no_per_tick_logs() -> None:
    clock = VirtualClock()
    loop = TickLoop(clock, PERIOD_S, stats_interval_s=1.0)

    async def tick(slot: TickSlot) -> TickRecord:
        clock.advance(0.01)
        return record(slot, PhaseTimes(read_s=0.001, step_s=0.002, guard_s=0.0001, write_s=0.003))

    with capture_logs() as logs:
        run(loop.run(tick, max_ticks=35))  # 3.5 s of loop time
    assert [e["event"] for e in logs] == ["tick_stats"] * 3
    first = logs[0]
    assert first["ticks"] == 10
    assert first["overruns"] == 0
    assert first["write"]["p99_ms"] == pytest.approx(3.0)
    assert set(first) >= {"read", "step", "guard", "write", "lateness", "skipped_slots"}


def test_summary_reports_lateness_percentiles() -> None:
    clock = VirtualClock()
    loop = TickLoop(clock, PERIOD_S)

    async def tick(slot: TickSlot) -> TickRecord:
        return record(slot)

    run(loop.run(tick, max_ticks=3))
    summary = loop.stats.summary()
    assert summary["ticks"] == 3
    assert summary["lateness"]["p99_ms"] == 0.0
