"""Bus benchmarks over the pty emulator: computed wire time, measured tick time, event-loop stall.

Run: `python -m hal.sim.emulators.bench [--ticks N]`. Prints numbers; asserts nothing (speed is measured
here, not in tests). The emulator runs in a child process, as a real bus's servos are not in our process
(in-process it would compete with the SDK's busy-wait for the GIL). Numbers over a pty exclude wire time
and USB latency: on the robot add `bus_time_ms` and the FTDI latency timer (1 ms after the udev rule).
"""

from __future__ import annotations

import argparse
import asyncio
import concurrent.futures
import contextlib
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator

import numpy as np

from hal.dynamixel import control_table as ct
from hal.dynamixel.protocol2 import bus_time_ms

CHILD = """
import signal, sys, threading
from hal.sim.emulators.dynamixel import DynamixelEmulator
stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *a: stop.set())
emu = DynamixelEmulator(link=sys.argv[1], fast_sync_read_supported=sys.argv[2] == "1").start()
print("ready", flush=True)
stop.wait()
emu.stop()
"""


@contextlib.contextmanager
def emulator_process(fast: bool) -> Iterator[str]:
    with tempfile.TemporaryDirectory() as d:
        link = os.path.join(d, "dxl")
        proc = subprocess.Popen([sys.executable, "-c", CHILD, link, "1" if fast else "0"],
                                stdout=subprocess.PIPE, text=True)  # fmt: skip
        try:
            assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
            yield link
        finally:
            proc.terminate()
            proc.wait(timeout=10)


def _bus(port: str, latency_ms: int) -> object:
    from hal.dynamixel.driver import DynamixelServoBus
    from hal.settings import DEFAULT_JOINTS, DynamixelSettings

    return DynamixelServoBus(DynamixelSettings(port=port, latency_timer_ms=latency_ms), DEFAULT_JOINTS,
                             time.monotonic)  # fmt: skip


def _pct(xs: list[float], q: float) -> float:
    return float(np.percentile(xs, q)) if xs else float("nan")


def measure_ticks(port: str, n: int, latency_ms: int) -> tuple[list[float], int]:
    """(tick times in ms of the ticks whose read succeeded, number of failed reads)."""
    from hal.errors import CommError

    bus = _bus(port, latency_ms)
    state = bus.open()  # type: ignore[attr-defined]
    goal = state.position_rad.copy()
    out = []
    errors = 0
    for _ in range(n):
        t0 = time.perf_counter()
        try:
            bus.read()  # type: ignore[attr-defined]
        except CommError:
            errors += 1
            continue
        bus.write_goals(goal)  # type: ignore[attr-defined]
        out.append((time.perf_counter() - t0) * 1e3)
    bus.close()  # type: ignore[attr-defined]
    return out, errors


async def _lateness(duration_s: float) -> list[float]:
    loop = asyncio.get_running_loop()
    late = []
    end = loop.time() + duration_s
    while loop.time() < end:
        t0 = time.perf_counter()
        await asyncio.sleep(0.001)
        late.append((time.perf_counter() - t0 - 0.001) * 1e3)
    return late


async def _with_driver(port: str, duration_s: float, latency_ms: int, period_s: float) -> list[float]:
    loop = asyncio.get_running_loop()
    pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="bus")
    bus = _bus(port, latency_ms)
    state = await loop.run_in_executor(pool, bus.open)  # type: ignore[attr-defined]
    goal = state.position_rad.copy()
    stop = False

    def tick() -> None:
        with contextlib.suppress(Exception):  # a late reply is part of what we measure; keep going
            bus.read()  # type: ignore[attr-defined]
        bus.write_goals(goal)  # type: ignore[attr-defined]

    async def ticker() -> None:
        next_s = loop.time()
        while not stop:
            await loop.run_in_executor(pool, tick)
            next_s += period_s
            await asyncio.sleep(max(0.0, next_s - loop.time()))

    task = loop.create_task(ticker())
    late = await _lateness(duration_s)
    stop = True
    await task
    await loop.run_in_executor(pool, bus.close)  # type: ignore[attr-defined]
    pool.shutdown()
    return late


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ticks", type=int, default=300)
    p.add_argument("--stall-s", type=float, default=3.0)
    p.add_argument("--latency-ms", type=int, default=1)
    args = p.parse_args(argv)
    n6, blk = 6, ct.READ_BLOCK_LEN
    print(f"computed wire time per tick, 6 servos, {blk}-byte read block + 4-byte goal sync write, RDT 0:")
    for baud in (1_000_000, 4_000_000):
        plain, fast = bus_time_ms(baud, n6, blk, False), bus_time_ms(baud, n6, blk, True)
        print(f"  {baud / 1e6:g} Mbps: sync read {plain:.3f} ms, fast sync read {fast:.3f} ms")
    print(f"  (RDT at the 500 us default adds {6 * 0.5:.1f} ms)")
    for fast in (True, False):
        with emulator_process(fast) as link:
            ticks, errors = measure_ticks(link, args.ticks, args.latency_ms)
            print(f"measured read+write over a pty, {'fast' if fast else 'plain'} sync read, "
                  f"{args.ticks} ticks: median {statistics.median(ticks):.3f} ms, "
                  f"p99 {_pct(ticks, 99):.3f} ms, max {max(ticks):.3f} ms, "
                  f"{errors} reads timed out (emulator late)")  # fmt: skip
    idle = asyncio.run(_lateness(args.stall_s))
    print(f"asyncio 1 ms sleep lateness, idle: p50 {_pct(idle, 50):.3f} p99 {_pct(idle, 99):.3f} "
          f"max {max(idle):.3f} ms")  # fmt: skip
    with emulator_process(True) as link:
        for period_s, label in ((1 / 30, "30 Hz ticks"), (0.0, "back-to-back ticks")):
            late = asyncio.run(_with_driver(link, args.stall_s, args.latency_ms, period_s))
            print(f"asyncio 1 ms sleep lateness, driver in a worker thread ({label}): "
                  f"p50 {_pct(late, 50):.3f} "
                  f"p99 {_pct(late, 99):.3f} max {max(late):.3f} ms")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
