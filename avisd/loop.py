"""The tick loop: absolute deadlines t_k = t0 + k*period on an injected clock, missed slots skipped.

Rules:
- A tick starts at its deadline (or as soon after it as the event loop allows); the next tick is the
  next slot still in the future when this one ends. A late tick never bursts to catch up: the missed
  slots are skipped and counted, and the tick that ran past its successor's deadline is an overrun.
- Tick indices count slots, skipped ones included, so `t0 + tick * period_s` is always the tick's time;
  calling run() again resumes on the same grid.
- Scheduling uses `clock.now()`; phase durations come from the tick's record (measured with the
  clock's perf counter). Lateness is `start - deadline` on the loop clock.
- No per-tick logging: every `stats_interval_s` of loop time one `tick_stats` event with ticks,
  overruns, skipped slots and p50/p99/max of every phase and of lateness over the interval.
- The loop itself never raises for a tick's sake: the tick function owns the catch-all (daemon.py).
"""

from __future__ import annotations

import asyncio
import math
from collections import deque
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import structlog

from avisd.records import TickRecord

PHASES: tuple[str, ...] = ("read", "step", "guard", "write")
# Lateness samples kept for whole-run percentiles in status (10 minutes at 30 Hz).
RUN_SAMPLES = 18_000


class LoopClock(Protocol):
    def now(self) -> float: ...

    def perf_counter(self) -> float: ...

    async def sleep_until(self, t_s: float) -> None: ...


@dataclass(frozen=True)
class TickSlot:
    """The slot a tick runs in: its index, scheduled deadline and how late it started."""

    tick: int
    t_s: float
    lateness_s: float


def _percentiles_ms(samples: Any) -> dict[str, float]:
    if len(samples) == 0:
        return {"p50_ms": 0.0, "p99_ms": 0.0, "max_ms": 0.0}
    arr = np.asarray(samples, dtype=np.float64) * 1e3
    p50, p99 = np.percentile(arr, [50.0, 99.0])
    return {
        "p50_ms": round(float(p50), 4),
        "p99_ms": round(float(p99), 4),
        "max_ms": round(float(arr.max()), 4),
    }


class TickStats:
    """Counters for the whole run plus samples for the current stats interval."""

    def __init__(self) -> None:
        self.ticks = 0
        self.overruns = 0
        self.skipped_slots = 0
        self.max_lateness_s = 0.0
        self._run_lateness_s: deque[float] = deque(maxlen=RUN_SAMPLES)
        self._reset_window()

    def _reset_window(self) -> None:
        self._w_ticks = 0
        self._w_overruns = 0
        self._w_skipped = 0
        self._w_lateness: list[float] = []
        self._w_phases: dict[str, list[float]] = {p: [] for p in PHASES}

    def add(self, record: TickRecord, lateness_s: float, overrun: bool, skipped: int) -> None:
        self.ticks += 1
        self._w_ticks += 1
        if overrun:
            self.overruns += 1
            self._w_overruns += 1
        self.skipped_slots += skipped
        self._w_skipped += skipped
        self.max_lateness_s = max(self.max_lateness_s, lateness_s)
        self._run_lateness_s.append(lateness_s)
        self._w_lateness.append(lateness_s)
        ph = record.phases
        self._w_phases["read"].append(ph.read_s)
        self._w_phases["step"].append(ph.step_s)
        self._w_phases["guard"].append(ph.guard_s)
        self._w_phases["write"].append(ph.write_s)

    def window(self) -> dict[str, Any]:
        """The current interval's summary (what a tick_stats event carries)."""
        out: dict[str, Any] = {
            "ticks": self._w_ticks,
            "overruns": self._w_overruns,
            "skipped_slots": self._w_skipped,
            "lateness": _percentiles_ms(self._w_lateness),
        }
        for p in PHASES:
            out[p] = _percentiles_ms(self._w_phases[p])
        return out

    def take_window(self) -> dict[str, Any]:
        out = self.window()
        self._reset_window()
        return out

    def summary(self) -> dict[str, Any]:
        """Whole-run counters and lateness percentiles (last RUN_SAMPLES ticks), for status()."""
        return {
            "ticks": self.ticks,
            "overruns": self.overruns,
            "skipped_slots": self.skipped_slots,
            "lateness": _percentiles_ms(self._run_lateness_s)
            | {"max_ms": round(self.max_lateness_s * 1e3, 4)},
        }


class TickLoop:
    """Runs a tick function on absolute deadlines of `clock` until told to stop."""

    def __init__(self, clock: LoopClock, period_s: float, *, stats_interval_s: float = 10.0) -> None:
        if period_s <= 0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        self.clock = clock
        self.period_s = period_s
        self.stats_interval_s = stats_interval_s
        self.stats = TickStats()
        self._log = structlog.get_logger("avisd.loop")
        self._t0_s: float | None = None  # the slot grid survives run() being called again
        self._next_k = 0
        self._next_stats_s = 0.0

    async def run(
        self,
        tick: Callable[[TickSlot], Awaitable[TickRecord]],
        *,
        max_ticks: int | None = None,
        stop_when: Callable[[TickRecord], bool] | None = None,
        stop: asyncio.Event | None = None,
    ) -> None:
        clock = self.clock
        period_s = self.period_s
        if self._t0_s is None:
            self._t0_s = clock.now()
            self._next_stats_s = self._t0_s + self.stats_interval_s
        t0_s = self._t0_s
        # Resume on the same grid: the first slot not yet in the past.
        k = max(self._next_k, math.ceil((clock.now() - t0_s) / period_s - 1e-9))
        ran = 0
        next_stats_s = self._next_stats_s
        while stop is None or not stop.is_set():
            deadline_s = t0_s + k * period_s
            await clock.sleep_until(deadline_s)
            if stop is not None and stop.is_set():
                break
            lateness_s = max(0.0, clock.now() - deadline_s)
            record = await tick(TickSlot(k, deadline_s, lateness_s))
            end_s = clock.now()
            next_k = k + 1
            overrun = record.overrun
            if end_s > t0_s + next_k * period_s:
                # Ran past the next deadline: skip every slot already in the past, never burst.
                overrun = True
                next_k = max(next_k, int((end_s - t0_s) // period_s) + 1)
            self.stats.add(record, lateness_s, overrun, next_k - k - 1)
            ran += 1
            next_deadline_s = t0_s + next_k * period_s
            if next_deadline_s >= next_stats_s - 1e-9 * period_s:
                # In the slack before the next deadline, so the log line never delays a tick.
                self._log.info("tick_stats", period_s=period_s, **self.stats.take_window())
                while next_stats_s <= next_deadline_s + 1e-9 * period_s:
                    next_stats_s += self.stats_interval_s
            self._next_k = next_k
            self._next_stats_s = next_stats_s
            if stop_when is not None and stop_when(record):
                break
            if max_ticks is not None and ran >= max_ticks:
                break
            k = next_k
