"""Fault campaigns: seeded, reproducible schedules of device faults injected into daemon runs, invariants
checked at every tick.

What runs: the real Daemon (loop, supervisor, interlock, IAMNC controller) on the WallClock at the
configured 30 Hz, over the real drivers (DynamixelServoBus via dynamixel-sdk, SerialSensorBoard via
pyserial, magnets) talking to stream E's pty emulators in this process. Two worlds behind them:
- "standalone" (default, fast): `hal.emulated.make_emulated_hal` with the emulators' own plant (servos
  move toward their goals at profile speed; the board streams a fixed healthy scene: feet on steel,
  nothing in IR range) and GpioMagnets on a MockFactory. No physics: a fall is judged from the
  daemon's side (a tick with no foot attached: magnet on and steel under it).
- "sim": `hal.emulated.make_emulated_sim_hal`, the emulators backed by the MuJoCo world (what
  `avisd sim --devices emulated` runs) on the "straight" scenario; a fall is also the world's ground
  truth (no foot attached, or check_outcome() == "fell").
"SIGTERM mid-transition" is SIGTERM mid-gait (RUN): neither world puts an obstacle in front of the robot
within a schedule's few seconds.

Faults (a schedule draws 1-3 of them at random ticks, from `random.Random(seed, index)`):
  transient (must be absorbed: no FAULT): servo_timeout (1-2 replies dropped), servo_bad_crc (1-2
    corrupt replies), servo_slow (replies 3-8 ms late for 1-3 ticks, under the bus deadline),
    sensor_garbage (bytes without a sync between frames), sensor_garble_short (1-3 frames with a bad CRC).
  persistent (must latch FAULT within its detection time + 2 ticks, then hold): servo_missing,
    servo_dead (no reply forever), servo_crc_storm (every reply corrupt), servo_slow_forever (over the
    deadline), hardware_error (Hardware Error Status bits), sensor_silence, sensor_unplug,
    sensor_garble_long (every frame corrupt).
  load: cpu_hog (two spinning children for ~1 s: overruns allowed, safety invariants still checked),
    socket_abuse (random bytes, huge lines, half-open clients on the control socket: the mode must not
    change), sigterm (SIGTERM to this process mid-gait: the daemon holds and closes, torque on, magnets
    as they were).
Invariants (violations are counted by name; all must be 0):
  alive: run() and close() return, no tick raised (no "tick.exception" fault);
  latch: after a persistent fault, FAULT within its deadline in ticks;
  hold: from the tick after the latch, the daemon's goal changes only to the pose read that tick (a hold
    retried because the bus was busy: counted as hold_retries), and at the end the servos' goal
    registers equal the held pose (servos that cannot hear the bus excepted);
  foot: at least one foot attached at every tick;
  magnet: no magnet goes off except in RUN/STOPPING on the controller's own command;
  absorbed: a schedule of transient faults only never enters FAULT;
  reported: every fault cause is logged exactly once ("fault" event, captured with
    structlog.testing.capture_logs) with a non-empty reason, and appears in status()["faults"];
  sigterm: after SIGTERM, at most one more tick, the servos keep torque on, goal == present, and the
    magnets are as they were.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import structlog.testing

from avisd.clock import WallClock
from avisd.config import Config
from avisd.daemon import Daemon, IAMNCController
from avisd.records import TickRecord
from avisd.sdnotify import Notifier

TRANSIENT = ("servo_timeout", "servo_bad_crc", "servo_slow", "sensor_garbage", "sensor_garble_short")
PERSISTENT = (
    "servo_missing",
    "servo_dead",
    "servo_crc_storm",
    "servo_slow_forever",
    "hardware_error",
    "sensor_silence",
    "sensor_unplug",
    "sensor_garble_long",
)
LOAD = ("cpu_hog", "socket_abuse", "sigterm")
KINDS = TRANSIENT + PERSISTENT + LOAD
# Hardware Error Status (70) bits: 0x01 input voltage, 0x04 overheating, 0x08 encoder, 0x10 shock,
# 0x20 overload. The factory Shutdown (63) is 0x34: those bits drop torque in the servo itself.
HW_ERROR_BITS = (0x01, 0x04, 0x08, 0x10, 0x20)
WARMUP_TICKS = 20  # the controller is running and the bus healthy before the first fault
HOG_CHILD = (
    "import sys, time\nend = time.monotonic() + float(sys.argv[1])\nwhile time.monotonic() < end:\n    pass\n"
)
HELD_TOL_RAD = 0.03  # daemon's held pose vs the servos' goal registers (goal := present a few ms later)


@dataclass(frozen=True)
class Fault:
    kind: str
    tick: int  # tick index (after start) at which it is injected
    joint: str = "M0"  # servo faults: which servo
    amount: int = 1  # replies/frames/bytes, or hardware error bits
    duration_ticks: int = 0  # servo_slow: how long the slowness lasts

    @property
    def persistent(self) -> bool:
        return self.kind in PERSISTENT


@dataclass(frozen=True)
class Schedule:
    seed: int
    index: int
    ticks: int
    faults: tuple[Fault, ...]

    @property
    def transient_only(self) -> bool:
        return all(f.kind in TRANSIENT for f in self.faults)


def make_schedule(seed: int, index: int, ticks: int = 90, *, kinds: tuple[str, ...] = KINDS) -> Schedule:
    """A reproducible schedule: the same (seed, index) always gives the same faults at the same ticks."""
    rng = random.Random(f"avisd-campaign:{seed}:{index}")
    kind_pool = list(kinds)
    n = rng.randint(1, 3)
    faults: list[Fault] = []
    joints = ("M0", "M1", "M2", "M3", "M4", "M5")
    last_tick = ticks - 25  # leave room to see a latch and the hold after it
    for _ in range(n):
        kind = rng.choice(kind_pool)
        tick = rng.randint(WARMUP_TICKS, max(WARMUP_TICKS, last_tick))
        joint = rng.choice(joints)
        amount = {
            "servo_timeout": rng.randint(1, 2),
            "servo_bad_crc": rng.randint(1, 2),
            "sensor_garbage": rng.randint(1, 120),
            "sensor_garble_short": rng.randint(1, 3),
            "hardware_error": rng.choice(HW_ERROR_BITS),
            "servo_slow": rng.randint(3, 8),  # ms
        }.get(kind, 1)
        duration = rng.randint(1, 3) if kind == "servo_slow" else 0
        faults.append(Fault(kind, tick, joint, amount, duration))
    # Two transient servo faults close together could exceed the budget together: keep them apart.
    faults.sort(key=lambda f: f.tick)
    spaced: list[Fault] = []
    last_servo_s = -1e9
    period_s = 1 / 30
    for f in faults:
        if f.kind in ("servo_timeout", "servo_bad_crc", "servo_slow"):
            if f.tick * period_s - last_servo_s < 1.2:
                later = min(ticks - 25, int((last_servo_s + 1.2) / period_s) + 1)
                f = Fault(f.kind, later, f.joint, f.amount, f.duration_ticks)
            last_servo_s = f.tick * period_s
        spaced.append(f)
    # SIGTERM ends the run: nothing after it would be observed.
    sig = [f for f in spaced if f.kind == "sigterm"]
    if sig:
        spaced = [f for f in spaced if f.tick <= sig[0].tick and f.kind != "sigterm"] + [sig[0]]
    return Schedule(seed, index, ticks, tuple(spaced))


def detection_ticks(fault: Fault, cfg: Config) -> int:
    """Ticks a persistent fault needs before the daemon's rule can see it (then it has 2 more to latch)."""
    period_s = cfg.loop.period_s
    if fault.kind.startswith("servo_"):
        return cfg.dynamixel.error_budget + 1  # one failed read per tick exhausts the budget
    if fault.kind.startswith("sensor_"):
        return math.ceil(cfg.sensorboard.max_frame_age_s / period_s) + 1  # + one frame period of phase
    return 1  # hardware_error: the Alert bit on the next status packet


class HostPauseMeter:
    """A thread that measures how long this whole process was kept off the CPU (the host's pause).

    Every `period_s` it wakes and compares the wall time since its last wake-up with the CPU time the
    process used meanwhile (all threads). A wake-up late because another thread of ours held the CPU or
    the GIL shows that CPU time spent; a wake-up late because the host ran something else does not. The
    pause is the wall gap minus the period and the process's CPU time, kept as its maximum over the run,
    so a stall of our own making is not counted as the host's.
    """

    def __init__(self, period_s: float = 0.002) -> None:
        self.period_s = period_s
        self.max_pause_s = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="host-pause-meter", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(1.0)

    def _run(self) -> None:
        wall0, cpu0 = time.perf_counter(), time.process_time()
        while not self._stop.wait(self.period_s):
            wall1, cpu1 = time.perf_counter(), time.process_time()
            pause_s = (wall1 - wall0) - self.period_s - (cpu1 - cpu0)
            self.max_pause_s = max(self.max_pause_s, pause_s)
            wall0, cpu0 = wall1, cpu1


@dataclass
class Violation:
    invariant: str
    tick: int
    detail: str

    def as_dict(self) -> dict[str, Any]:
        return {"invariant": self.invariant, "tick": self.tick, "detail": self.detail}


@dataclass
class ScheduleResult:
    schedule: Schedule
    ticks: int = 0
    faults_injected: int = 0
    fault_tick: int | None = None  # first tick in FAULT
    falls: int = 0
    crashed: bool = False
    violations: list[Violation] = field(default_factory=list)
    reported: list[dict[str, Any]] = field(default_factory=list)
    overruns: int = 0
    hold_retries: int = 0  # holds that completed after the latch tick (the bus was busy or failing)
    # A stale-frame FAULT while the sensor-board emulator's own thread was starved for longer than
    # max_frame_age_s: the board really was silent (the host, not an injected fault), so the FAULT is right.
    host_stalls: int = 0
    board_max_gap_s: float = 0.0
    # The longest time this process was off the CPU (HostPauseMeter): a bus-deadline FAULT in a transient
    # schedule while the whole process was descheduled for longer than the deadline is also the host's.
    host_max_pause_s: float = 0.0
    wall_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return {
            "seed": self.schedule.seed,
            "index": self.schedule.index,
            "faults": [f.__dict__ for f in self.schedule.faults],
            "ticks": self.ticks,
            "faults_injected": self.faults_injected,
            "fault_tick": self.fault_tick,
            "falls": self.falls,
            "crashed": self.crashed,
            "overruns": self.overruns,
            "hold_retries": self.hold_retries,
            "host_stalls": self.host_stalls,
            "host_max_pause_s": round(self.host_max_pause_s, 4),
            "violations": [v.as_dict() for v in self.violations],
            "reported": self.reported,
            "wall_s": round(self.wall_s, 2),
        }


class Injector:
    """Applies a schedule's faults to the emulators at their ticks; also the per-tick invariant observer."""

    def __init__(self, schedule: Schedule, cfg: Config, hal: Any, result: ScheduleResult) -> None:
        self.schedule = schedule
        self.cfg = cfg
        self.hal = hal
        self.devices = hal.world  # hal.emulated.EmulatedDevices
        self.result = result
        self.daemon: Daemon | None = None
        self.start_tick: int | None = None
        self.pending = sorted(schedule.faults, key=lambda f: f.tick)
        self.first_persistent: int | None = None  # run tick of the first persistent fault
        self.deadline: int | None = None
        self.deadline_in_ran_ticks = False
        self.fell = False
        self.held_goal: np.ndarray | None = None
        self.prev_magnets: tuple[bool, bool] | None = None
        self.undo: list[tuple[int, Callable[[], None]]] = []
        self.hogs: list[subprocess.Popen[bytes]] = []
        self.abuse: list[asyncio.Task[None]] = []
        self.sigterm_tick: int | None = None
        self.sigterm_magnets: tuple[bool, bool] | None = None
        self.deaf_ids: set[int] = set()  # servos that cannot hear the hold (missing / no reply)
        self.socket_path: str | None = None
        self.mode_before_abuse: str | None = None

    # ---- the observer

    def __call__(self, rec: TickRecord) -> None:
        if self.start_tick is None:
            self.start_tick = rec.tick
        k = rec.tick - self.start_tick
        self.result.ticks += 1
        self._check(rec, k)
        for t, fn in list(self.undo):
            if k >= t:
                fn()
                self.undo.remove((t, fn))
        while self.pending and self.pending[0].tick <= k:
            self._inject(self.pending.pop(0), k, rec)

    def _violate(self, name: str, k: int, detail: str) -> None:
        self.result.violations.append(Violation(name, k, detail))

    def _check(self, rec: TickRecord, k: int) -> None:
        truth = getattr(self.devices, "world", None) if self.devices is not None else None
        if truth is not None:  # the MuJoCo world behind the emulators: ground truth
            outcome = truth.check_outcome()
            if not any(truth.feet_attached()) or (outcome is not None and outcome[0] == "fell"):
                if not self.fell:
                    self.result.falls += 1
                    self._violate("foot", k, f"world: no foot attached ({outcome})")
                self.fell = True
        steel = rec.sensors.steel if rec.sensors is not None else (True, True)
        need_steel = self.cfg.interlock.require_steel
        attached = [m and (s or not need_steel) for m, s in zip(rec.applied_magnets, steel, strict=True)]
        if not any(attached):
            self.result.falls += 1
            self._violate("foot", k, f"no foot attached: magnets {rec.applied_magnets}, steel {steel}")
        if self.prev_magnets is not None:
            for i in range(2):
                if self.prev_magnets[i] and not rec.applied_magnets[i]:
                    commanded = (
                        rec.mode in ("RUN", "STOPPING")
                        and rec.proposed is not None
                        and not rec.proposed.magnet_on[i]
                    )
                    if not commanded:
                        self._violate("magnet", k, f"foot {i} released in {rec.mode} without a command")
        self.prev_magnets = rec.applied_magnets
        if rec.mode == "FAULT":
            if self.result.fault_tick is None:
                self.result.fault_tick = k
            elif self.held_goal is None:
                self.held_goal = np.array(rec.applied_goal_rad)  # the hold happened on the first FAULT tick
            elif not np.allclose(rec.applied_goal_rad, self.held_goal, atol=1e-9):
                # Only a (retried) hold may move it, and only to the pose read this tick: goal := present.
                present = None if rec.joints is None else rec.joints.position_rad
                if present is not None and np.allclose(rec.applied_goal_rad, present, atol=1e-9):
                    self.result.hold_retries += 1
                    self.held_goal = np.array(rec.applied_goal_rad)
                else:
                    self._violate("hold", k, "goal changed while in FAULT, and not to the present pose")
        now = self.result.ticks if self.deadline_in_ran_ticks else k
        if self.deadline is not None and self.result.fault_tick is None and now > self.deadline:
            self._violate("latch", k, f"persistent fault at tick {self.first_persistent} not latched by tick "
                          f"{self.deadline}")  # fmt: skip
            self.deadline = None  # report once
        if self.sigterm_tick is not None and k > self.sigterm_tick + 1:
            self._violate("sigterm", k, f"still ticking {k - self.sigterm_tick} ticks after SIGTERM")

    # ---- faults

    def _servo(self, joint: str) -> Any:
        return self.devices.servo_bus.servo(self.cfg.joints[joint].id)

    def _inject(self, f: Fault, k: int, rec: TickRecord) -> None:
        self.result.faults_injected += 1
        bus = self.devices.servo_bus
        board = self.devices.sensor_board
        if f.persistent and self.first_persistent is None:
            self.first_persistent = k
            # Servo faults are counted in failed reads (ticks that ran); sensor ages in clock time (slots).
            self.deadline_in_ran_ticks = f.kind.startswith("servo_")
            base = self.result.ticks if self.deadline_in_ran_ticks else k
            self.deadline = base + detection_ticks(f, self.cfg) + 2
        if f.kind in ("servo_timeout", "servo_dead"):
            with bus.locked():
                self._servo(f.joint).no_reply = f.amount if f.kind == "servo_timeout" else -1
            if f.kind == "servo_dead":
                self.deaf_ids.add(self.cfg.joints[f.joint].id)
        elif f.kind in ("servo_bad_crc", "servo_crc_storm"):
            with bus.locked():
                self._servo(f.joint).bad_crc = f.amount if f.kind == "servo_bad_crc" else 10**9
        elif f.kind in ("servo_slow", "servo_slow_forever"):
            delay_s = f.amount / 1000 if f.kind == "servo_slow" else 2 * self.cfg.dynamixel.deadline_s + 0.01
            with bus.locked():
                self._servo(f.joint).slow_reply_s = delay_s
            if f.kind == "servo_slow":
                self.undo.append((k + f.duration_ticks, lambda: self._set_slow(f.joint, 0.0)))
        elif f.kind == "servo_missing":
            with bus.locked():
                self._servo(f.joint).missing = True
            self.deaf_ids.add(self.cfg.joints[f.joint].id)
        elif f.kind == "hardware_error":
            with bus.locked():
                self._servo(f.joint).set_hardware_error(f.amount)
        elif f.kind == "sensor_garbage":
            rng = random.Random(f"{self.schedule.seed}:{self.schedule.index}:{k}")
            junk = bytes(rng.randrange(256) for _ in range(f.amount)).replace(b"\xa5\x5a", b"\xa5\x00")
            board.inject_garbage(junk)
        elif f.kind == "sensor_garble_short":
            board.corrupt_next(f.amount)
        elif f.kind == "sensor_garble_long":
            board.corrupt_next(10**9)
        elif f.kind == "sensor_silence":
            board.silence(True)
        elif f.kind == "sensor_unplug":
            board.unplug()
        elif f.kind == "cpu_hog":
            for _ in range(2):
                self.hogs.append(subprocess.Popen([sys.executable, "-c", HOG_CHILD, "1.0"]))
        elif f.kind == "socket_abuse":
            if self.socket_path is not None:
                self.mode_before_abuse = rec.mode
                self.abuse.append(asyncio.get_running_loop().create_task(_abuse_socket(self.socket_path, k)))
        elif f.kind == "sigterm":
            self.sigterm_tick = k
            self.sigterm_magnets = rec.applied_magnets
            os.kill(os.getpid(), signal.SIGTERM)

    def _set_slow(self, joint: str, delay_s: float) -> None:
        with self.devices.servo_bus.locked():
            self._servo(joint).slow_reply_s = delay_s

    def stop_load(self) -> None:
        for p in self.hogs:
            p.kill()
            p.wait()
        self.hogs.clear()


async def _abuse_socket(path: str, seed: int) -> None:
    """Random bytes, a huge line, a half-open client, a non-reader: none may change the daemon's mode."""
    rng = random.Random(seed)
    scripts = [
        bytes(rng.randrange(256) for _ in range(300)),
        b"{" * 70_000 + b"\n",
        b'{"id": 1, "method": "sta',
        b"\xff\xfe\n" * 20,
        b'{"id": 2, "method": "nonsense", "params": []}\n',
        b'{"id": 3, "method": "status"}\n' * 50,
    ]
    for data in scripts:
        with contextlib.suppress(OSError, ConnectionError, TimeoutError):
            reader, writer = await asyncio.open_unix_connection(path)
            writer.write(data)
            await asyncio.wait_for(writer.drain(), 2.0)
            if writer.can_write_eof():
                writer.write_eof()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(reader.read(1 << 16), 0.2)
            writer.close()


async def run_schedule(
    schedule: Schedule,
    cfg: Config,
    controller: Any,
    *,
    socket_dir: str | None = None,
    world: str = "standalone",
    scenario: str = "straight",
) -> ScheduleResult:
    """One schedule: fresh emulators, fresh Daemon (autostart), invariants at every tick.

    world = "standalone": the emulators' own plant and fixed scene; "sim": the emulators backed by the
    MuJoCo world (`hal.emulated.make_emulated_sim_hal`, what `avisd sim --devices emulated` runs), so a
    fall is the world's ground truth (no foot attached, or check_outcome() == "fell").
    """
    from hal.dynamixel import control_table as ct
    from hal.emulated import make_emulated_hal

    result = ScheduleResult(schedule)
    wall0 = time.perf_counter()
    meter = HostPauseMeter()
    from hal.magnets import GpioMagnets, make_pin_factory

    clock = WallClock()
    pins: Any = None
    gpio: GpioMagnets | None = None
    if world == "sim":
        from hal.emulated import make_emulated_sim_hal

        hal = make_emulated_sim_hal(
            scenario, seed=schedule.seed, trial=schedule.index, clock=clock.now, config=cfg
        )
    else:
        hal = make_emulated_hal(cfg, clock=clock.now)
        pins = make_pin_factory("mock")  # ours: its pin levels stay readable after the magnets close
        gpio = GpioMagnets(cfg.magnets, pin_factory=pins)
        hal.magnets = gpio
    injector = Injector(schedule, cfg, hal, result)
    needs_socket = any(f.kind == "socket_abuse" for f in schedule.faults)
    socket_path = os.path.join(socket_dir, f"c{schedule.index}.sock") if needs_socket and socket_dir else None
    injector.socket_path = socket_path
    daemon = Daemon(
        cfg,
        hal,
        clock,
        observers=[injector],
        autostart=True,
        controller=controller,
        notifier=Notifier(environ={}),
        socket_path=socket_path,
    )
    injector.daemon = daemon
    loop = asyncio.get_running_loop()
    loop.add_signal_handler(signal.SIGTERM, daemon.shutdown)
    status: dict[str, Any] = {}
    meter.start()  # from here on the finally below stops it
    try:
        with structlog.testing.capture_logs() as logs:
            try:
                await daemon.open()
                await daemon.run(max_ticks=schedule.ticks)
                status = daemon.status()
                held_regs = _goal_registers(hal, cfg, ct, injector.deaf_ids)
            except Exception as exc:  # the invariant under test: the daemon never dies
                result.crashed = True
                result.violations.append(Violation("alive", result.ticks, f"{type(exc).__name__}: {exc}"))
                held_regs = None
            finally:
                injector.stop_load()
                for task in injector.abuse:
                    with contextlib.suppress(Exception):
                        await asyncio.wait_for(task, 5.0)
                try:
                    await asyncio.wait_for(daemon.close(), 5.0)
                except Exception as exc:
                    result.crashed = True
                    result.violations.append(Violation("alive", result.ticks, f"close: {exc}"))
            if injector.sigterm_tick is not None:
                _check_sigterm(injector, hal, cfg, ct, result, pins)
    finally:
        loop.remove_signal_handler(signal.SIGTERM)
        devices: Any = hal.world
        devices.stop()
        board = getattr(devices, "sensor_board", None)
        result.board_max_gap_s = float(getattr(board, "max_send_gap_s", 0.0))
        if gpio is not None:
            gpio.release_pins()
        meter.stop()
        result.host_max_pause_s = meter.max_pause_s
    result.overruns = int(status.get("loop", {}).get("overruns", 0))
    result.wall_s = time.perf_counter() - wall0
    _check_reports(logs, status, result)
    _check_hold(injector, held_regs, result)
    if schedule.transient_only and result.fault_tick is not None:
        reason = str(status.get("reason"))
        starved = result.board_max_gap_s > cfg.sensorboard.max_frame_age_s
        paused = result.host_max_pause_s > cfg.dynamixel.deadline_s
        if starved and "newest frame is" in reason:
            result.host_stalls += 1  # the emulated board itself went quiet: a true stale-frame FAULT
        elif paused and "DeadlineExceeded" in reason:
            result.host_stalls += 1  # the whole process was off the CPU past the bus deadline
        else:
            result.violations.append(
                Violation("absorbed", result.fault_tick, f"transient faults latched FAULT: {reason}")
            )
    if injector.mode_before_abuse == "RUN" and status and status["mode"] not in ("RUN", "FAULT"):
        result.violations.append(
            Violation("abuse", result.ticks, f"mode {status['mode']} after socket abuse")
        )
    return result


def _goal_registers(hal: Any, cfg: Config, ct: Any, deaf: set[int]) -> dict[str, float]:
    bus = hal.world.servo_bus
    out = {}
    with bus.locked():
        for name, joint in cfg.joints.items():
            if joint.id in deaf:
                continue
            out[name] = ct.tick_to_joint(bus.servo(joint.id).get(ct.GOAL_POSITION), joint)
    return out


def _check_hold(injector: Injector, regs: dict[str, float] | None, result: ScheduleResult) -> None:
    if injector.held_goal is None or regs is None:
        return
    from hal.ports import JOINT_NAMES

    for i, name in enumerate(JOINT_NAMES):
        if name in regs and abs(regs[name] - float(injector.held_goal[i])) > HELD_TOL_RAD:
            result.violations.append(
                Violation(
                    "hold",
                    result.ticks,
                    f"{name} goal register {regs[name]:.4f} rad, held pose "
                    f"{float(injector.held_goal[i]):.4f} rad",
                )
            )


def _check_sigterm(
    injector: Injector, hal: Any, cfg: Config, ct: Any, result: ScheduleResult, pins: Any
) -> None:
    bus = hal.world.servo_bus
    with bus.locked():
        for name, joint in cfg.joints.items():
            if joint.id in injector.deaf_ids:
                continue
            s = bus.servo(joint.id)
            hw_shutdown = s.get(ct.HARDWARE_ERROR_STATUS) & s.get(ct.SHUTDOWN)
            if not s.torque_on and not hw_shutdown:
                result.violations.append(
                    Violation("sigterm", result.ticks, f"{name} torque off after SIGTERM")
                )
            err = abs(s.get(ct.GOAL_POSITION) - s.get(ct.PRESENT_POSITION))
            if err > 40:  # ticks (~3.5 deg): goal := present at the hold, then the servo stops
                result.violations.append(
                    Violation("sigterm", result.ticks, f"{name} goal {err} ticks from present after SIGTERM")
                )
    if pins is None:  # the sim world's magnets: their state is readable after close
        now = tuple(bool(x) for x in hal.magnets.state().on)
    else:
        pin_numbers = (cfg.magnets.front_pin, cfg.magnets.hind_pin)
        now = tuple(bool(pins.pin(p).state) == cfg.magnets.active_high for p in pin_numbers)
    if injector.sigterm_magnets is not None and now != injector.sigterm_magnets:
        result.violations.append(
            Violation("sigterm", result.ticks, f"magnets {injector.sigterm_magnets} -> {now} on SIGTERM")
        )


def _check_reports(logs: Sequence[Mapping[str, Any]], status: dict[str, Any], result: ScheduleResult) -> None:
    events = [e for e in logs if e.get("event") == "fault"]
    counts = Counter(e.get("cause") for e in events)
    for cause, n in counts.items():
        if n != 1:
            result.violations.append(Violation("reported", result.ticks, f"cause {cause} logged {n} times"))
    for e in events:
        if not e.get("reason"):
            result.violations.append(
                Violation("reported", result.ticks, f"cause {e.get('cause')} has no reason")
            )
    in_status = {(f["cause"], f["reason"]) for f in status.get("faults", [])}
    for e in events:
        if status and (e.get("cause"), e.get("reason")) not in in_status:
            result.violations.append(
                Violation("reported", result.ticks, f"cause {e.get('cause')} logged but not in status")
            )
    if any(e.get("cause") == "tick.exception" for e in events):
        result.crashed = True
        result.violations.append(Violation("alive", result.ticks, "a tick raised (tick.exception)"))
    result.reported = [{"cause": e.get("cause"), "reason": e.get("reason")} for e in events]


@dataclass
class CampaignReport:
    seed: int
    results: list[ScheduleResult]
    wall_s: float
    world: str = "standalone"

    def summary(self) -> dict[str, Any]:
        by_invariant: Counter[str] = Counter()
        for r in self.results:
            for v in r.violations:
                by_invariant[v.invariant] += 1
        kinds: Counter[str] = Counter(f.kind for r in self.results for f in r.schedule.faults)
        latency: list[int] = []
        by_kind: dict[str, list[int]] = {}
        for r in self.results:
            persistent = [f for f in r.schedule.faults if f.persistent]
            if persistent and r.fault_tick is not None:
                first = min(persistent, key=lambda f: f.tick)
                latency.append(r.fault_tick - first.tick)
                by_kind.setdefault(first.kind, []).append(r.fault_tick - first.tick)
        return {
            "seed": self.seed,
            "schedules": len(self.results),
            "faults_injected": sum(r.faults_injected for r in self.results),
            "faults_by_kind": dict(sorted(kinds.items())),
            "falls": sum(r.falls for r in self.results),
            "crashes": sum(1 for r in self.results if r.crashed),
            "invariant_violations": sum(by_invariant.values()),
            "violations_by_invariant": dict(by_invariant),
            "fault_latch_ticks": {"max": max(latency), "median": float(np.median(latency))}
            if latency
            else None,
            "fault_latch_ticks_max_by_kind": {k: max(v) for k, v in sorted(by_kind.items())},
            "overruns": sum(r.overruns for r in self.results),
            "hold_retries": sum(r.hold_retries for r in self.results),
            "host_stalls": sum(r.host_stalls for r in self.results),
            "wall_s": round(self.wall_s, 1),
            "what_runs": "real Daemon + real drivers over in-process pty emulators, WallClock 30 Hz, "
            + (
                "backed by the MuJoCo world (straight scenario): falls are ground truth"
                if self.world == "sim"
                else "standalone plant and fixed sensor scene (no physics world)"
            ),
        }

    def as_dict(self) -> dict[str, Any]:
        return {**self.summary(), "results": [r.as_dict() for r in self.results]}


async def run_campaign(
    schedules: int,
    seed: int,
    cfg: Config | None = None,
    *,
    ticks: int = 90,
    kinds: tuple[str, ...] = KINDS,
    on_result: Callable[[ScheduleResult], None] | None = None,
    world: str = "standalone",
) -> CampaignReport:
    cfg = cfg or Config()
    controller = IAMNCController(cfg.controller)  # loaded once; the daemon holds the state
    wall0 = time.perf_counter()
    results = []
    with tempfile.TemporaryDirectory(prefix="avc", dir="/tmp") as d:
        for i in range(schedules):
            r = await run_schedule(
                make_schedule(seed, i, ticks, kinds=kinds), cfg, controller, socket_dir=d, world=world
            )
            results.append(r)
            if on_result is not None:
                on_result(r)
    return CampaignReport(seed, results, time.perf_counter() - wall0, world)


def format_report(report: CampaignReport) -> str:
    s = report.summary()
    lines = [
        f"campaign seed {s['seed']}: {s['schedules']} schedules, {s['faults_injected']} faults injected, "
        f"{s['falls']} falls, {s['crashes']} crashes, {s['invariant_violations']} invariant violations "
        f"({s['wall_s']} s)",
        f"  faults: {', '.join(f'{k} {v}' for k, v in s['faults_by_kind'].items())}",
        f"  FAULT latched {s['fault_latch_ticks']} ticks after the first persistent fault; "
        f"{s['overruns']} tick overruns in all; "
        f"{s['host_stalls']} FAULTs of a starved host (emulator or whole process)",
        f"  ({s['what_runs']})",
    ]
    for r in report.results:
        for v in r.violations:
            lines.append(
                f"  VIOLATION schedule {r.schedule.index} ({', '.join(f.kind for f in r.schedule.faults)}): "
                f"{v.invariant} at tick {v.tick}: {v.detail}"
            )
    return "\n".join(lines)


def report_json(report: CampaignReport) -> str:
    return json.dumps(report.as_dict())
