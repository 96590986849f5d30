"""The loop's clocks: a monotonic wall clock for the robot and a virtual clock for simulation.

Rules:
- Both expose `now() -> float` (seconds, monotonic) and `async sleep_until(t_s)`; the loop schedules on
  absolute deadlines of `now()`, never on `sleep(period)`.
- `WallClock` is `time.monotonic` plus an asyncio sleep to the deadline (never `time.time()`).
- `VirtualClock.now()` advances only when the loop sleeps to a deadline: no real sleeping, so a
  simulation runs as fast as the HAL allows. `sleep_until` still yields to the event loop once, so
  other tasks (the control socket) keep running.
- `perf_counter()` measures durations (phase timings); in virtual mode it is the real perf counter,
  because phase durations are about the host's CPU, not simulated time.
- `realtime` says whether deadlines are real time; the daemon uses it to size blocking-call deadlines.
"""

from __future__ import annotations

import asyncio
import time


class WallClock:
    """time.monotonic, with an asyncio sleep until an absolute deadline."""

    realtime = True

    def now(self) -> float:
        return time.monotonic()

    def perf_counter(self) -> float:
        return time.perf_counter()

    async def sleep_until(self, t_s: float) -> None:
        delay_s = t_s - time.monotonic()
        if delay_s > 0:
            await asyncio.sleep(delay_s)
        else:
            await asyncio.sleep(0)


class VirtualClock:
    """Simulated time: jumps to each deadline the loop sleeps to; never sleeps for real."""

    realtime = False

    def __init__(self, start_s: float = 0.0) -> None:
        self._now_s = start_s

    def now(self) -> float:
        return self._now_s

    def perf_counter(self) -> float:
        return time.perf_counter()

    def advance(self, dt_s: float) -> None:
        """Move time forward by dt_s (tests use it to inject a slow phase)."""
        if dt_s < 0:
            raise ValueError(f"a clock never goes back, got dt_s={dt_s}")
        self._now_s += dt_s

    async def sleep_until(self, t_s: float) -> None:
        if t_s > self._now_s:
            self._now_s = t_s
        await asyncio.sleep(0)
