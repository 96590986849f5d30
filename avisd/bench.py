"""`avisd bench`: measure what avisd promises, on the machine at hand; asserts nothing, prints figures.

How each figure is measured (the README table quotes these):
- controller_step_us: `controller.step` over N ticks (10,000) of a closed kinematic loop (present := last
  goal, magnets as commanded, feet on steel, IR sweeping through an obstacle approach), so the OM, SISN
  and AU paths are exercised as in a crawl; perf_counter around each call.
- tick_us: the daemon's whole tick (read + step + guard + write phases of each TickRecord, which include
  the bus-worker hand-off) over the simulated HAL on a VirtualClock, minus the time the tick spent in
  `SimWorld.advance_to` (the physics), which is timed by wrapping that method on the world instance.
- tick_emulated_us: the same phases through the real drivers (DynamixelServoBus, SerialSensorBoard,
  GpioMagnets on gpiozero's MockFactory) over the pty emulators, on the WallClock at 30 Hz. The
  emulators run in a child process, as the robot's servos and Nano are not in our process (in-process
  they would compete with the SDK's busy-wait for the GIL).
- loop_lateness_ms / overruns: the same emulated daemon on the WallClock for D s (60 s) with a CPU-hog
  child spinning on the other core (sched_setaffinity: hog on the last CPU, this process on the first, for
  the duration; the hog has its own deadline and is killed at the end); the worst tick is named (tick,
  mode) and the garbage collector's pauses are recorded beside it; `stalls` lists ticks later than 5 ms
  (or overrun) with the loop thread's CPU time since the previous tick against the wall time, which tells
  a stall in our code from a descheduled process, and `steal_ms` is each CPU's steal time over the run (a
  virtual machine's vCPU held by the hypervisor: every process stalls). `machine_pauses`: an independent
  witness process on the hog's CPU (SCHED_FIFO where allowed) notes every gap > 20 ms of its own 0.5 ms
  sleeps; each overrun is marked as during a pause (its window overlaps a witness gap: a real-time process
  on the other CPU could not run either) or unexplained (a stall of our own). The daemon runs as `avisd
  run` runs it (freeze_gc: the start-up heap frozen out of the collector). Lateness is tick start minus
  its absolute deadline. Beside it, `naive`: a research-script loop doing the same work per tick (sync
  read, sensor frame, controller.step, interlock guard, goal write, all on the loop thread) and then
  `time.sleep(1/30)`; its lateness is measured against the same 30 Hz grid, so it shows the drift.
- bus_time_ms: `hal.dynamixel.bus_time_ms` at the configured baud (one Fast Sync Read or Sync Read of
  the per-tick block + one Sync Write of goals, 6 servos, Return Delay Time 0); wire time only.
- sim_speedup: simulated seconds per wall second of the full daemon stack over hal.sim on a
  VirtualClock on `exp2-pipeline`, as `avisd sim` runs it (bus calls inline), for S simulated seconds
  or until FAULT or the world's outcome (world construction excluded; `ended_by` says which).
- rss_mb / ready_s: `avisd run` in a child process, once with [hal] kind = "sim" (MuJoCo) and once with
  kind = "real" over the pty emulators and MockFactory pins (mujoco never imported: checked in
  /proc/<pid>/maps). ready_s is Popen to the READY=1 datagram on a NOTIFY_SOCKET this bench listens
  on; then `start` over the control socket, a few seconds of RUN, VmRSS from /proc/<pid>/status, SIGTERM.
Rules: figures only, never a pass/fail exit on timing (exit 0 unless a measurement could not run);
--quick shortens every duration (tests run only --quick and check the shape); every child process is
bounded and killed at the end.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import gc
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from avisd.clock import VirtualClock, WallClock
from avisd.config import Config
from avisd.daemon import Daemon, IAMNCController
from avisd.records import TickRecord
from avisd.sdnotify import Notifier

TARGETS: dict[str, str] = {
    "controller_step_us.median": "<= 100",
    "loop_lateness_ms.p99": "<= 2",
    "overruns": "== 0 in 60 s",
    "sim_speedup": ">= 60",
    "rss_mb.sim": "<= 120",
    "rss_mb.no_sim": "<= 70",
    "ready_s": "<= 2",
}
SPEEDUP_SCENARIO = "exp2-pipeline"
STALL_S = 0.005  # a tick this late (or an overrun) is listed in loop.stalls with its CPU-vs-wall split
MAX_STALLS = 20
TICK_SCENARIO = "straight"

EMULATORS_CHILD = """
import signal, sys, threading
from hal.sim.emulators.dynamixel import DynamixelEmulator
from hal.sim.emulators.sensorboard import SensorBoardEmulator
stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *a: stop.set())
bus = DynamixelEmulator(link=sys.argv[1]).start()
board = SensorBoardEmulator(link=sys.argv[2]).start()
print("ready", flush=True)
stop.wait(float(sys.argv[3]))
bus.stop()
board.stop()
"""
# The pause witness: an independent process on the hog's CPU, SCHED_FIFO where allowed (it preempts the
# hog; it never runs on the loop's CPU), waking every 0.5 ms and writing down every gap of its own
# monotonic clock longer than PAUSE_S. A daemon overrun during one of its gaps happened while a
# process on the OTHER CPU, at real-time priority, could not run either: the whole machine (a
# virtual machine's vCPUs held by the hypervisor) paused, which no code in the guest can prevent.
PAUSE_S = 0.02
WITNESS_CHILD = """
import json, os, signal, sys, time
stop = []
signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
policy = "SCHED_OTHER"
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    policy = "SCHED_FIFO"
except (OSError, AttributeError):
    pass
gap_s, end = float(sys.argv[1]), time.monotonic() + float(sys.argv[2])
gaps = []
prev = time.monotonic()
while not stop and prev < end:
    time.sleep(0.0005)
    now = time.monotonic()
    if now - prev > gap_s and len(gaps) < 10000:
        gaps.append([prev, now - prev])
    prev = now
print(json.dumps({"policy": policy, "gaps": gaps}), flush=True)
"""

HOG_CHILD = """
import sys, time
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    pass
"""


@dataclass(frozen=True)
class BenchOptions:
    quick: bool = False
    controller_ticks: int = 10_000
    sim_ticks: int = 900
    emulated_ticks: int = 300
    loop_s: float = 60.0
    speedup_sim_s: float = 120.0
    process_settle_s: float = 3.0

    @classmethod
    def make(cls, quick: bool) -> BenchOptions:
        if not quick:
            return cls()
        return cls(True, 1000, 60, 30, 3.0, 3.0, 0.5)


def pct(samples: Any, qs: dict[str, float], scale: float = 1.0, ndigits: int = 3) -> dict[str, Any]:
    """Percentiles of `samples` * scale; None for each when there are no samples (strict JSON: no NaN)."""
    arr = np.asarray(samples, dtype=np.float64) * scale
    if arr.size == 0:
        return {k: None for k in qs}
    return {k: round(float(np.percentile(arr, q)), ndigits) for k, q in qs.items()}


MED_P99 = {"median": 50.0, "p99": 99.0}
P50_P99_MAX = {"p50": 50.0, "p99": 99.0, "max": 100.0}


# ------------------------------------------------------------------------------------- controller


def realistic_obs_stream(n: int, joint_rad: Any) -> Iterator[Any]:
    """IR sweeping an obstacle approach (400 mm -> 60 mm on IR0..IR4), feet on steel, small roll."""
    from controller.api import Obs

    for k in range(n):
        phase = (k % 600) / 600.0
        ir = np.zeros(7)
        if phase > 0.3:
            ir[:5] = 400.0 - 340.0 * (phase - 0.3) / 0.7
        yield Obs(
            ir_mm=ir,
            steel=np.array([1.0, 1.0]),
            roll_rad=0.02 * np.sin(k / 50.0),
            joint_rad=joint_rad,
            magnet_on=(True, True),
        )


def bench_controller(cfg: Config, n: int) -> dict[str, Any]:
    import controller
    from controller.api import Obs

    params = controller.load_params(cfg.controller)
    joint = np.array([cfg.joints[name].home_rad for name in sorted(cfg.joints)], dtype=np.float64)
    state = controller.initial_state(params, joint)
    times: list[float] = []
    magnets: tuple[bool, bool] = (True, True)
    for obs in realistic_obs_stream(n, joint):
        obs = Obs(obs.ir_mm, obs.steel, obs.roll_rad, joint, magnets)
        t0 = time.perf_counter()
        state, cmd, _ = controller.step(params, state, obs)
        times.append(time.perf_counter() - t0)
        joint = np.asarray(cmd.joint_goal_rad, dtype=np.float64)  # kinematic plant: servos reach goals
        magnets = (bool(cmd.magnet_on[0]), bool(cmd.magnet_on[1]))
    return pct(times, MED_P99, 1e6, 2)


# ------------------------------------------------------------------------------------ sim tick


class PhysicsTimer:
    """Wraps `world.advance_to` on the instance; accumulates the time spent in physics."""

    def __init__(self, world: Any) -> None:
        self.spent_s = 0.0
        inner = world.advance_to

        def timed(t_s: float) -> None:
            t0 = time.perf_counter()
            try:
                inner(t_s)
            finally:
                self.spent_s += time.perf_counter() - t0

        world.advance_to = timed

    def take(self) -> float:
        spent, self.spent_s = self.spent_s, 0.0
        return spent


def _tick_total_s(rec: TickRecord) -> float:
    ph = rec.phases
    return ph.read_s + ph.step_s + ph.guard_s + ph.write_s


def _sim_config(cfg: Config) -> Config:
    return dataclasses.replace(cfg, hal=dataclasses.replace(cfg.hal, kind="sim"))


async def _sim_tick_run(cfg: Config, n: int, scenario: str, *, inline: bool = False) -> dict[str, Any]:
    from hal.sim import make_sim_hal

    clock = VirtualClock()
    hal = make_sim_hal(scenario, seed=0, clock=clock.now, settings=cfg.sim, joints=cfg.joints)
    timer = PhysicsTimer(hal.world)
    timer.take()  # the world's settling at construction is not a tick
    ticks: list[float] = []
    physics: list[float] = []
    phases: dict[str, list[float]] = {"read": [], "step": [], "guard": [], "write": []}

    def observe(rec: TickRecord) -> None:
        spent = timer.take()
        if rec.obs is not None:  # the controller ran: a whole RUN tick
            ticks.append(_tick_total_s(rec) - spent)
            physics.append(spent)
            ph = rec.phases
            phases["read"].append(ph.read_s - spent)  # the physics runs inside the servo read
            phases["step"].append(ph.step_s)
            phases["guard"].append(ph.guard_s)
            phases["write"].append(ph.write_s)

    daemon = Daemon(
        cfg, hal, clock, observers=[observe], autostart=True, notifier=Notifier(environ={}), bus_inline=inline
    )
    try:
        await daemon.open()
        await daemon.run(max_ticks=n)
    finally:
        await daemon.close()
    return {
        **pct(ticks, MED_P99, 1e6, 1),
        "bus": "inline (as avisd sim runs)" if inline else "bus worker thread (as on the robot)",
        "ticks": len(ticks),
        "physics_excluded_us": pct(physics, MED_P99, 1e6, 1),
        "phases_median_us": {k: pct(v, {"m": 50.0}, 1e6, 1)["m"] for k, v in phases.items()},
        "scenario": scenario,
        "how": "TickRecord phases minus time inside SimWorld.advance_to, VirtualClock",
    }


# ------------------------------------------------------------------------------- emulated devices


@contextlib.contextmanager
def emulators_process(
    lifetime_s: float, cpus: set[int] | None = None, *, nice: int = 0
) -> Iterator[tuple[str, str]]:
    """Both pty emulators in a child (pinned to `cpus`, at `nice` if allowed); yields (bus, board) links."""
    with tempfile.TemporaryDirectory(prefix="avb", dir="/tmp") as d:
        dxl, sb = os.path.join(d, "dxl"), os.path.join(d, "sensors")
        proc = subprocess.Popen(
            [sys.executable, "-c", EMULATORS_CHILD, dxl, sb, str(lifetime_s)],
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            if cpus:
                with contextlib.suppress(OSError):
                    os.sched_setaffinity(proc.pid, cpus)
            if nice:
                with contextlib.suppress(OSError):  # needs CAP_SYS_NICE; without it the child runs at 0
                    os.setpriority(os.PRIO_PROCESS, proc.pid, nice)
            assert proc.stdout is not None
            if proc.stdout.readline().strip() != "ready":
                raise RuntimeError("the emulator child did not start")
            yield dxl, sb
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def emulated_config(cfg: Config, dxl: str, sb: str) -> Config:
    """The config pointed at the emulators. Like hal.emulated, the SDK gets its default 16 ms latency
    timer (34 ms reply timeouts) instead of the U2D2's 1 ms: the "servos" are a Python thread on a
    shared host, and a late emulator is not a missing servo (the bus deadline still bounds each call)."""
    latency_ms = max(cfg.dynamixel.latency_timer_ms, 16)
    return dataclasses.replace(
        cfg,
        hal=dataclasses.replace(cfg.hal, kind="real"),
        dynamixel=dataclasses.replace(cfg.dynamixel, port=dxl, latency_timer_ms=latency_ms),
        sensorboard=dataclasses.replace(cfg.sensorboard, port=sb),
        magnets=dataclasses.replace(cfg.magnets, pin_factory="mock"),
    )


async def _emulated_daemon_run(cfg: Config, n_ticks: int) -> dict[str, Any]:
    from hal.real import make_real_hal

    clock = WallClock()
    hal = make_real_hal(cfg, clock=clock.now)
    ticks: list[float] = []
    lateness: list[float] = []
    run_lateness: list[float] = []
    worst: dict[str, Any] = {"lateness_s": -1.0}
    stalls: list[dict[str, Any]] = []
    overrun_windows: list[tuple[float, float]] = []  # monotonic [previous tick's end, this tick's end]
    last = [time.perf_counter(), time.thread_time(), time.monotonic()]

    def observe(rec: TickRecord) -> None:
        # A late or overrun tick: wall time vs the loop thread's CPU time since the previous tick ended
        # (CPU near the wall time: the loop computed; near zero: it was blocked or descheduled).
        now = [time.perf_counter(), time.thread_time(), time.monotonic()]
        if rec.overrun:
            overrun_windows.append((last[2], now[2]))
        if (rec.lateness_s > STALL_S or rec.overrun) and len(stalls) < MAX_STALLS:
            stalls.append(
                {
                    "tick": rec.tick,
                    "late_ms": round(rec.lateness_s * 1e3, 2),
                    "overrun": rec.overrun,
                    "since_last_tick_ms": round((now[0] - last[0]) * 1e3, 2),
                    "loop_thread_cpu_ms": round((now[1] - last[1]) * 1e3, 2),
                    "read_ms": round(rec.phases.read_s * 1e3, 2),
                }
            )
        last[:] = now
        lateness.append(rec.lateness_s)
        if rec.obs is not None:
            ticks.append(_tick_total_s(rec))
            run_lateness.append(rec.lateness_s)
        if rec.lateness_s > worst["lateness_s"]:
            worst.update(lateness_s=rec.lateness_s, tick=rec.tick, mode=rec.mode)

    # As `avisd run` runs it: the start-up heap frozen out of the garbage collector (Daemon freeze_gc).
    daemon = Daemon(
        cfg, hal, clock, observers=[observe], autostart=True, notifier=Notifier(environ={}), freeze_gc=True
    )
    try:
        await daemon.open()
        await daemon.run(max_ticks=n_ticks)
        status = daemon.status()
    finally:
        await daemon.close()
    return {
        "ticks": ticks,
        "lateness": lateness,
        "run_lateness": run_lateness,
        "worst": {
            "ms": round(worst["lateness_s"] * 1e3, 3),
            "tick": worst.get("tick"),
            "mode": worst.get("mode"),
        },
        "stalls": stalls,
        "overrun_windows": overrun_windows,
        "status": status,
    }


def bench_tick_emulated(cfg: Config, n: int, attempts: int = 2) -> dict[str, Any]:
    """One retry when the run ended outside RUN (a lost ping at open on a loaded machine): say so."""
    faults: list[str] = []
    attempt = 0
    while attempt < attempts:
        attempt += 1
        with emulators_process(n * cfg.loop.period_s + 60.0) as (dxl, sb):
            out = asyncio.run(_emulated_daemon_run(emulated_config(cfg, dxl, sb), n))
        if out["status"]["mode"] == "RUN":
            break
        faults += [f["reason"] for f in out["status"]["faults"]]
    return {
        "attempts": attempt,
        "faults_in_failed_attempts": faults,
        **pct(out["ticks"], MED_P99, 1e6, 1),
        "ticks": len(out["ticks"]),
        "mode": out["status"]["mode"],
        "servo_port": out["status"].get("ports", {}).get("servos", {}),  # e.g. a fall-back to Sync Read
        "how": "TickRecord phases, real drivers over pty emulators in a child process, WallClock 30 Hz",
    }


@contextlib.contextmanager
def cpu_hog(lifetime_s: float) -> Iterator[dict[str, Any]]:
    """A child spinning on the last CPU while this process is pinned to the first; both undone at exit."""
    cpus = sorted(os.sched_getaffinity(0))
    info: dict[str, Any] = {"cpus": len(cpus)}
    saved = set(cpus)
    hog_cpu = cpus[-1]
    proc = subprocess.Popen([sys.executable, "-c", HOG_CHILD, str(lifetime_s)])
    try:
        if len(cpus) > 1:
            with contextlib.suppress(OSError):
                os.sched_setaffinity(proc.pid, {hog_cpu})
            os.sched_setaffinity(0, {cpus[0]})
            info.update(hog_cpu=hog_cpu, loop_cpu=cpus[0])
        else:
            info.update(hog_cpu=hog_cpu, loop_cpu=hog_cpu, note="one CPU: the hog shares it")
        yield info
    finally:
        os.sched_setaffinity(0, saved)
        proc.kill()
        proc.wait()


@contextlib.contextmanager
def pause_witness(lifetime_s: float, cpu: int | None) -> Iterator[dict[str, Any]]:
    """Run WITNESS_CHILD pinned to `cpu` while the block runs; afterwards `out` holds its policy and gaps
    ([start_s, length_s] on the system-wide monotonic clock, comparable with this process's)."""
    out: dict[str, Any] = {"policy": None, "gaps": []}
    proc = subprocess.Popen(
        [sys.executable, "-c", WITNESS_CHILD, str(PAUSE_S), str(lifetime_s)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        if cpu is not None:
            with contextlib.suppress(OSError):
                os.sched_setaffinity(proc.pid, {cpu})
        yield out
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            stdout, _ = proc.communicate(timeout=10.0)
            out.update(json.loads(stdout.strip().splitlines()[-1]))
        except (subprocess.TimeoutExpired, ValueError, IndexError):
            proc.kill()
            proc.wait()
            out["error"] = "the witness did not report"
        out["cpu"] = cpu


def attribute_to_pauses(
    windows: list[tuple[float, float]], gaps: list[tuple[float, float]]
) -> list[float | None]:
    """For each late tick's window [start_s, end_s] (from the end of the previous tick to this one's end),
    the length of the longest witness gap [start_s, length_s] overlapping it, or None: the tick was late
    while the machine was paused (a gap) or for a reason of its own (None)."""
    out: list[float | None] = []
    for w0, w1 in windows:
        overlap = [g_len for g0, g_len in gaps if g0 < w1 and g0 + g_len > w0]
        out.append(max(overlap) if overlap else None)
    return out


@contextlib.contextmanager
def gc_pauses() -> Iterator[dict[str, Any]]:
    """Collect the garbage collector's pauses while the block runs (a loop stall suspect)."""
    starts: dict[int, float] = {}
    pauses: list[tuple[int, float]] = []

    def callback(phase: str, info: dict[str, int]) -> None:
        gen = info.get("generation", -1)
        if phase == "start":
            starts[gen] = time.perf_counter()
        elif gen in starts:
            pauses.append((gen, time.perf_counter() - starts.pop(gen)))

    out: dict[str, Any] = {}
    gc.callbacks.append(callback)
    try:
        yield out
    finally:
        gc.callbacks.remove(callback)
        out["collections"] = len(pauses)
        out["gen2_collections"] = sum(1 for g, _ in pauses if g == 2)
        out["max_pause_ms"] = round(max((d for _, d in pauses), default=0.0) * 1e3, 3)


async def _naive_loop(cfg: Config, duration_s: float) -> dict[str, Any]:
    """The research-script baseline: the same work on the loop thread, then time.sleep(1/30)."""
    from avisd.interlock import Limits, guard
    from controller.api import Obs
    from hal.errors import HalError
    from hal.ports import JOINT_NAMES
    from hal.real import make_real_hal

    hal = make_real_hal(cfg, clock=time.monotonic)
    ctl = IAMNCController(cfg.controller)
    joints = [cfg.joints[n] for n in JOINT_NAMES]
    limits = Limits(
        np.array([j.min_rad for j in joints]),
        np.array([j.max_rad for j in joints]),
        cfg.interlock.max_step_rad,
        cfg.interlock.require_steel,
    )
    period_s = cfg.loop.period_s
    hal.magnets.open()
    js = None
    for attempt in range(1, 4):  # a ping lost on a loaded machine; the daemon retries its open too
        try:
            js = hal.servos.open()
            break
        except HalError as exc:
            if attempt == 3:
                hal.magnets.close()
                return {"error": f"servo bus did not open: {type(exc).__name__}: {exc}"}
    assert js is not None
    await hal.sensors.start()
    state = ctl.initial_state(np.array(js.position_rad))
    last_goal = np.array(js.position_rad)
    lateness: list[float] = []
    periods: list[float] = []
    overruns = 0
    k = 0
    errors = 0
    try:
        await asyncio.sleep(0.2)  # first frames
        t0 = time.monotonic()
        prev = t0
        while True:
            start = time.monotonic()
            if start - t0 >= duration_s:
                break
            lateness.append(max(0.0, start - (t0 + k * period_s)))
            if k:
                periods.append(start - prev)
            prev = start
            try:
                js = hal.servos.read()
            except Exception:  # a research script would crash here; count and go on for the baseline
                errors += 1
            frame = hal.sensors.latest()
            if frame is not None:
                obs = Obs(
                    ir_mm=np.asarray(frame.ir_mm, dtype=np.float64),
                    steel=np.array([1.0 if s else 0.0 for s in frame.steel]),
                    roll_rad=float(frame.roll_rad),
                    joint_rad=np.array(js.position_rad),
                    magnet_on=(True, True),
                )
                state, cmd, _ = ctl.step(state, obs)
                g = guard(
                    limits,
                    cmd.joint_goal_rad,
                    cmd.magnet_on,
                    present_rad=js.position_rad,
                    last_goal_rad=last_goal,
                    magnet_on=(True, True),
                    steel=frame.steel,
                )
                if g.fault is None:
                    hal.servos.write_goals(g.goal_rad)
                    last_goal = g.goal_rad
            if time.monotonic() > t0 + (k + 1) * period_s:
                overruns += 1
            k += 1
            await asyncio.sleep(0)  # let the serial reader callback run, as a script's poll would
            time.sleep(period_s)  # the baseline on purpose: sleep(period) after the work
    finally:
        await hal.sensors.stop()
        hal.servos.close()
        hal.magnets.close()
    expected = int(duration_s / period_s)
    return {
        **pct(lateness, P50_P99_MAX, 1e3, 3),
        "overruns": overruns,
        "ticks": k,
        "ticks_expected": expected,
        "period_ms": pct(periods, P50_P99_MAX, 1e3, 3),
        "read_errors": errors,
    }


def steal_ms() -> dict[str, float]:
    """Per-CPU steal time so far (ms): time the hypervisor ran something else while this VM's vCPU was
    runnable (the 8th field of /proc/stat's cpuN lines; 0 on bare metal); empty where unreadable."""
    out: dict[str, float] = {}
    tick_ms = 1000.0 / os.sysconf("SC_CLK_TCK")
    try:
        with open("/proc/stat", encoding="ascii") as f:
            for line in f:
                parts = line.split()
                if parts and parts[0].startswith("cpu") and parts[0] != "cpu" and len(parts) > 8:
                    out[parts[0]] = int(parts[8]) * tick_ms
    except OSError:
        pass
    return out


def bench_loop(cfg: Config, duration_s: float) -> dict[str, Any]:
    n = max(1, int(duration_s / cfg.loop.period_s))
    # On the robot the servos and the Nano are separate hardware: here the emulators run unpinned at a
    # higher priority (nice -10 when allowed), so the hog loads the other core without starving the
    # devices the loop waits for, and the SDK's busy-wait on the loop's core does not starve them either.
    with emulators_process(2 * duration_s + 120.0, nice=-10) as (dxl, sb):
        ecfg = emulated_config(cfg, dxl, sb)
        with (
            cpu_hog(duration_s + 30.0) as hog,
            pause_witness(duration_s + 60.0, hog.get("hog_cpu") if hog["cpus"] > 1 else None) as witness,
            gc_pauses() as gc_info,
        ):
            steal0 = steal_ms()
            daemon = asyncio.run(_emulated_daemon_run(ecfg, n))
            steal1 = steal_ms()
        with cpu_hog(duration_s + 30.0):
            naive = asyncio.run(_naive_loop(ecfg, duration_s))
    loop = daemon["status"]["loop"]
    gaps = [(float(a), float(b)) for a, b in witness["gaps"]]
    paused = attribute_to_pauses(daemon["overrun_windows"], gaps)
    return {
        "loop_lateness_ms": pct(daemon["lateness"], P50_P99_MAX, 1e3, 3),
        "overruns": loop["overruns"],
        "skipped_slots": loop["skipped_slots"],
        "ticks": loop["ticks"],
        "duration_s": duration_s,
        "mode": daemon["status"]["mode"],
        "faults": [f"tick {f['tick']}: {f['reason']}" for f in daemon["status"]["faults"]],
        "run_ticks": len(daemon["run_lateness"]),
        "run_lateness_ms": pct(daemon["run_lateness"], P50_P99_MAX, 1e3, 3),
        "worst_tick": daemon["worst"],
        "stalls": daemon["stalls"],
        "machine_pauses": {
            "how": f"gaps > {PAUSE_S * 1e3:g} ms of an independent witness process on the hog's CPU "
            "(see avisd/bench.py WITNESS_CHILD)",
            "witness_policy": witness.get("policy"),
            "witness_cpu": witness.get("cpu"),
            "error": witness.get("error"),
            "count": len(gaps),
            "max_ms": round(max((g for _, g in gaps), default=0.0) * 1e3, 1),
            "total_ms": round(sum(g for _, g in gaps) * 1e3, 1),
            "overruns_during_a_pause": sum(1 for p in paused if p is not None),
            "overruns_unexplained": sum(1 for p in paused if p is None),
            "pause_ms_per_overrun": [None if p is None else round(p * 1e3, 1) for p in paused][:MAX_STALLS],
        },
        "gc": gc_info,
        "steal_ms": {cpu: round(steal1[cpu] - t, 1) for cpu, t in steal0.items() if cpu in steal1},
        "hog": hog,
        "naive_sleep_loop": naive,
    }


# ----------------------------------------------------------------------------------- bus, sim speed


def bench_bus_time(cfg: Config) -> dict[str, Any]:
    from hal.dynamixel import bus_time_ms
    from hal.dynamixel import control_table as ct

    baud = cfg.dynamixel.baud
    fast = bus_time_ms(baud, 6, ct.READ_BLOCK_LEN, True)
    plain = bus_time_ms(baud, 6, ct.READ_BLOCK_LEN, False)
    return {
        "ms": round(fast if cfg.dynamixel.fast_sync_read else plain, 4),
        "fast_sync_read_ms": round(fast, 4),
        "sync_read_ms": round(plain, 4),
        "baud": baud,
        "read_block_bytes": ct.READ_BLOCK_LEN,
    }


async def _speedup_run(cfg: Config, sim_s: float, scenario: str) -> dict[str, Any]:
    from hal.sim import make_sim_hal

    clock = VirtualClock()
    hal = make_sim_hal(scenario, seed=0, clock=clock.now, settings=cfg.sim, joints=cfg.joints)
    world: Any = hal.world
    # As `avisd sim` runs it: bus calls inline (virtual time), ended by FAULT or the world's outcome,
    # so the figure is for ticks in which the controller drives.
    daemon = Daemon(cfg, hal, clock, autostart=True, notifier=Notifier(environ={}), bus_inline=True)
    n = max(1, int(sim_s / cfg.loop.period_s))
    ended: list[str] = []

    def stop_when(rec: TickRecord) -> bool:
        if rec.mode == "FAULT":
            ended.append("FAULT")
        else:
            outcome = world.check_outcome()
            if outcome is not None:
                ended.append(outcome[0])
        return bool(ended)

    try:
        await daemon.open()
        sim0 = float(world.sim_time_s)
        wall0 = time.perf_counter()
        await daemon.run(max_ticks=n, stop_when=stop_when)
        wall_s = time.perf_counter() - wall0
        sim_time_s = float(world.sim_time_s) - sim0
    finally:
        await daemon.close()
    return {
        "speedup": round(sim_time_s / wall_s, 1) if wall_s > 0 else float("inf"),
        "sim_s": round(sim_time_s, 2),
        "wall_s": round(wall_s, 2),
        "scenario": scenario,
        "distance_mm": round(float(world.distance_mm()), 1),
        "ended_by": ended[0] if ended else f"{sim_s:g} s simulated",
        "faults": [f["reason"] for f in daemon.status()["faults"]],
    }


# -------------------------------------------------------------------------------- daemon processes


def _proc_status_kb(pid: int, key: str) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(key + ":"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def _maps_mention(pid: int, word: str) -> bool:
    try:
        return word in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


def _control_call(path: str, method: str, timeout_s: float = 5.0) -> dict[str, Any]:
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(timeout_s)
        s.connect(path)
        s.sendall(json.dumps({"id": 1, "method": method}).encode() + b"\n")
        buf = b""
        while not buf.endswith(b"\n"):
            chunk = s.recv(65536)
            if not chunk:
                break
            buf += chunk
    reply: dict[str, Any] = json.loads(buf or b"{}")
    return reply


def bench_process(config_toml: str, settle_s: float, *, ready_timeout_s: float = 30.0) -> dict[str, Any]:
    """`avisd run` in a child: ready_s (Popen -> READY=1), RSS after start + settle, SIGTERM exit."""
    with tempfile.TemporaryDirectory(prefix="avr", dir="/tmp") as d:
        cfg_path, ctl_path, notify_path = (os.path.join(d, n) for n in ("config.toml", "ctl", "notify"))
        Path(cfg_path).write_text(config_toml, encoding="utf-8")
        with (
            socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as notify,
            open(os.path.join(d, "stderr"), "w+b") as err,
        ):
            notify.bind(notify_path)
            env = dict(os.environ, NOTIFY_SOCKET=notify_path)
            env.pop("WATCHDOG_USEC", None)
            t0 = time.monotonic()
            proc = subprocess.Popen(
                [sys.executable, "-m", "avisd", "run", "--config", cfg_path, "--socket", ctl_path],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=err,
            )
            out: dict[str, Any] = {}
            try:
                ready_s = None
                deadline = t0 + ready_timeout_s
                while ready_s is None and time.monotonic() < deadline and proc.poll() is None:
                    notify.settimeout(max(0.01, min(0.5, deadline - time.monotonic())))
                    try:
                        msg = notify.recv(4096)
                    except TimeoutError:
                        continue
                    if b"READY=1" in msg.split(b"\n"):
                        ready_s = time.monotonic() - t0
                if ready_s is None:
                    err.seek(0)
                    tail = err.read().decode(errors="replace")[-400:]
                    raise RuntimeError(f"avisd run never sent READY=1 (exit {proc.poll()}): {tail}")
                out["ready_s"] = round(ready_s, 3)
                reply = _control_call(ctl_path, "start")
                out["mode_after_start"] = reply.get("result", {}).get("mode", reply.get("error"))
                time.sleep(settle_s)  # let it tick in RUN before reading its memory
                rss_kb = _proc_status_kb(proc.pid, "VmRSS")
                hwm_kb = _proc_status_kb(proc.pid, "VmHWM")
                out["rss_mb"] = None if rss_kb is None else round(rss_kb / 1024, 1)
                out["peak_rss_mb"] = None if hwm_kb is None else round(hwm_kb / 1024, 1)
                out["mujoco_loaded"] = _maps_mention(proc.pid, "mujoco")
                out["status_mode"] = _control_call(ctl_path, "status").get("result", {}).get("mode")
                t_stop = time.monotonic()
                proc.send_signal(signal.SIGTERM)
                out["exit_code"] = proc.wait(timeout=15)
                out["stop_s"] = round(time.monotonic() - t_stop, 3)
            finally:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
    return out


def _toml_sim() -> str:
    return '[hal]\nkind = "sim"\nscenario = "straight"\n\n[logging]\nlevel = "warning"\nformat = "json"\n'


def _toml_real(dxl: str, sb: str) -> str:
    return (
        '[hal]\nkind = "real"\n\n[logging]\nlevel = "warning"\nformat = "json"\n\n'
        f'[dynamixel]\nport = "{dxl}"\nlatency_timer_ms = 16\n\n'
        f'[sensorboard]\nport = "{sb}"\n\n[magnets]\npin_factory = "mock"\n'
    )


def bench_processes(settle_s: float) -> dict[str, Any]:
    sim = bench_process(_toml_sim(), settle_s)
    with emulators_process(settle_s + 120.0) as (dxl, sb):
        real = bench_process(_toml_real(dxl, sb), settle_s)
    return {"sim": sim, "no_sim": real}


# ------------------------------------------------------------------------------------------ driver


def _machine() -> dict[str, Any]:
    model = ""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    load = os.getloadavg()
    return {
        "cpu": model,
        "cpus": os.cpu_count(),
        "python": sys.version.split()[0],
        "loadavg_1m_at_start": round(load[0], 2),
    }


def run_bench(
    cfg: Config | None = None,
    opts: BenchOptions | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Every figure; returns the one JSON object `avisd bench --json` prints."""
    cfg = _sim_config(cfg or Config())
    opts = opts or BenchOptions()
    say = progress or (lambda _msg: None)
    result: dict[str, Any] = {"quick": opts.quick, "machine": _machine()}
    say(f"controller.step x {opts.controller_ticks}")
    result["controller_step_us"] = bench_controller(cfg, opts.controller_ticks)
    # The robot-side figures first, in a process that has not loaded the simulation (its heap makes
    # the garbage collector's pauses longer than the daemon's own would be).
    say(f"daemon tick through the real drivers and pty emulators x {opts.emulated_ticks}")
    result["tick_emulated_us"] = bench_tick_emulated(cfg, opts.emulated_ticks)
    say(f"loop lateness, {opts.loop_s:g} s with a CPU hog, then the naive sleep(1/30) loop")
    loop = bench_loop(cfg, opts.loop_s)
    result["loop_lateness_ms"] = loop.pop("loop_lateness_ms")
    result["overruns"] = loop.pop("overruns")
    result["loop"] = loop
    say(f"daemon tick over the sim HAL x {opts.sim_ticks} (physics excluded)")
    result["tick_us"] = asyncio.run(_sim_tick_run(cfg, opts.sim_ticks, TICK_SCENARIO))
    result["tick_us"]["inline"] = asyncio.run(_sim_tick_run(cfg, opts.sim_ticks, TICK_SCENARIO, inline=True))
    result["bus_time_ms"] = bench_bus_time(cfg)
    say(f"sim speed-up on {SPEEDUP_SCENARIO}, {opts.speedup_sim_s:g} s simulated")
    result["sim_speedup"] = asyncio.run(_speedup_run(cfg, opts.speedup_sim_s, SPEEDUP_SCENARIO))
    say("avisd run in a child: READY time and RSS, with and without the sim")
    procs = bench_processes(opts.process_settle_s)
    result["rss_mb"] = {"sim": procs["sim"]["rss_mb"], "no_sim": procs["no_sim"]["rss_mb"]}
    result["ready_s"] = {"sim": procs["sim"]["ready_s"], "no_sim": procs["no_sim"]["ready_s"]}
    result["processes"] = procs
    result["targets"] = TARGETS
    result["machine"]["loadavg_1m_at_end"] = round(os.getloadavg()[0], 2)
    return result


def _pause_cell(mp: dict[str, Any]) -> str:
    if not mp or mp.get("error"):
        return str(mp.get("error", "not measured"))
    return (
        f"{mp['overruns_during_a_pause']} ({mp['overruns_unexplained']} unexplained); witness "
        f"({mp['witness_policy']}) saw {mp['count']} pauses, max {mp['max_ms']} ms"
    )


def format_table(r: dict[str, Any]) -> str:
    c, t, e = r["controller_step_us"], r["tick_us"], r["tick_emulated_us"]
    lat, naive = r["loop_lateness_ms"], r["loop"]["naive_sleep_loop"]
    sp, bus = r["sim_speedup"], r["bus_time_ms"]
    m = r["machine"]
    rows = [
        ("controller_step_us", f"median {c['median']}, p99 {c['p99']}", "median <= 100"),
        ("tick_us (sim HAL, physics excluded)", f"median {t['median']}, p99 {t['p99']}", ""),
        ("tick_emulated_us (drivers + ptys)", f"median {e['median']}, p99 {e['p99']}", ""),
        (
            f"loop_lateness_ms ({r['loop']['duration_s']:g} s, CPU hog)",
            f"p50 {lat['p50']}, p99 {lat['p99']}, max {lat['max']}; overruns {r['overruns']}",
            "p99 <= 2, 0 overruns",
        ),
        (
            "  of which during a machine pause",
            _pause_cell(r["loop"].get("machine_pauses", {})),
            "",
        ),
        (
            "naive sleep(1/30) loop, same work",
            naive["error"]
            if "error" in naive
            else f"p50 {naive['p50']}, p99 {naive['p99']}, max {naive['max']}; overruns {naive['overruns']}; "
            f"{naive['ticks']}/{naive['ticks_expected']} ticks",
            "(baseline)",
        ),
        (f"bus_time_ms ({bus['baud']} bit/s)", f"{bus['ms']} (sync read {bus['sync_read_ms']})", ""),
        (
            f"sim_speedup ({sp['scenario']})",
            f"{sp['speedup']}x ({sp['sim_s']} s in {sp['wall_s']} s)",
            ">= 60",
        ),
        ("rss_mb", f"sim {r['rss_mb']['sim']}, no sim {r['rss_mb']['no_sim']}", "<= 120 / <= 70"),
        ("ready_s", f"sim {r['ready_s']['sim']}, no sim {r['ready_s']['no_sim']}", "<= 2"),
    ]
    w0 = max(len(a) for a, _, _ in rows)
    w1 = max(len(b) for _, b, _ in rows)
    lines = [f"avisd bench{' --quick' if r['quick'] else ''}: {m['cpu']} x {m['cpus']}, Python {m['python']}"]
    lines += [f"  {a:<{w0}}  {b:<{w1}}  {c}" for a, b, c in rows]
    return "\n".join(lines)
