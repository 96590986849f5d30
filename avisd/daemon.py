"""The daemon: one asyncio process that opens the HAL, holds, and runs the tick (read, step, guard, write).

Rules:
- Hold is the safe state. Open adopts the robot as found: magnets claimed ON first, then the servo bus
  opens in the bus worker (goal := present before torque-on), then HOLD and READY=1. Nothing on any
  path (start-up, stop, e-stop, FAULT, SIGTERM, close) drops torque or switches a magnet off; only an
  operator's confirmed `release` of one foot does, through the interlock.
- One tick = read (servos in the bus worker with a deadline; sensor frame and magnet state on the loop),
  step (the controller, only in RUN and STOPPING), guard (the pure interlock), write (one goal write or,
  on entering a hold mode, one `hold()`). The mode is re-read just before the write, so an e-stop that
  arrives at any point takes effect at the next write (at most one tick of latency).
- In HOLD, ESTOP and FAULT the goal stays the held pose and the magnets stay as they are; the servos'
  bus watchdog is armed while the controller drives (RUN, STOPPING) and disarmed on entering a hold mode.
- Faults: DeviceFault/DeviceMissing, a servo hardware error, an exhausted CommError budget
  ([dynamixel] error_budget within budget_window_s), a stale sensor frame, a sensor seq gap, a
  non-finite controller goal, or any exception in the tick (the one catch-all, at the top of the tick)
  latch FAULT with a reason. Each is reported once per latch (one "fault" log event, one entry in
  status); `reset` is refused while any cause is still present.
- The controller is injectable (`initial_state(joint_rad)`, `step(state, obs)`); by default it is the
  IAMNC from `controller`, loaded on the first start. Observers get one TickRecord per tick.
- No per-tick logs; structlog events on mode changes, faults, open and close; the loop logs tick_stats.
- With `freeze_gc` (the service: `avisd run`), open() ends with one full collection and `gc.freeze()`:
  what start-up loaded (modules, the MuJoCo model, the controller's params) lives as long as the process,
  and the collector no longer scans it, so a full collection during the loop costs what the ticks
  allocate, not the whole heap (measured with the sim loaded: 10-28 ms before, 0.1-0.6 ms after). A controller
  loaded later by a `start` request is frozen too (no collection then: it would stall that tick).
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import re
from collections import Counter, deque
from collections.abc import Callable, Iterable
from typing import Any, Protocol, TypeVar

import numpy as np
import structlog
from numpy.typing import NDArray

from avisd.busworker import BusWorker
from avisd.config import Config
from avisd.control import INVALID_PARAMS, METHOD_NOT_FOUND, REFUSED, ControlServer, PeerCred, RequestError
from avisd.interlock import Limits, attached, guard, guard_magnets
from avisd.loop import LoopClock, TickLoop, TickSlot
from avisd.records import PhaseTimes, TickRecord
from avisd.sdnotify import Notifier
from avisd.supervisor import (
    DRIVE_MODES,
    HOLD_MODES,
    Context,
    Decision,
    Event,
    Mode,
    SupervisorState,
    transition,
)
from controller.api import Command, Obs, Trace
from hal.errors import CommError, DeadlineExceeded, HalError
from hal.ports import FEET, JOINT_NAMES, Hal, JointState, SensorFrame
from hal.sensorboard.codec import STATUS_IMU_FAULT, STATUS_IR_FAULT, status_names

T = TypeVar("T")

# In virtual time the "bus" is the physics engine, which may take longer than a real bus per call on a
# loaded machine; a deadline there only guards against a hang.
VIRTUAL_BUS_DEADLINE_S = 30.0
MAX_FAULT_HISTORY = 50
SENSOR_FAULT_BITS = STATUS_IMU_FAULT | STATUS_IR_FAULT  # the board's other status bits are informational
OPEN_ATTEMPTS = 3  # servo-bus open retried on a transient CommError (not a deadline or a missing device)
# SISN state neurons in a trace: "sisnK.sN", or the controller's "sisnK.nN" with N even (odd N are outputs).
_SISN_STATE = re.compile(r"^sisn(\d+)\.([sn])(\d+)$")


def running_sisn(trace: Trace, om: int | None) -> int:
    """The SISN that runs by the trace: `mose.sisn` (DEV 8: SISN4 may run OM 2), or for a trace without it the
    OM's own (OM k enables SISN k-2, neural.md 3.5); -1 in LoCo (OM 1) or without an OM."""
    if om is None or om == 1:
        return -1
    return round(trace["mose.sisn"]) if "mose.sisn" in trace.names else om - 2


class ControllerPort(Protocol):
    """What the daemon needs from a controller (the IAMNC, or a scripted one in tests)."""

    def initial_state(self, joint_rad: NDArray[np.float64]) -> Any: ...

    def step(self, state: Any, obs: Obs) -> tuple[Any, Command, Trace]: ...


class IAMNCController:
    """The `controller` package's pure functions bound to its loaded params."""

    def __init__(self, settings: Any = None) -> None:
        import controller

        self._ctl: Any = controller
        self._params = self._ctl.load_params(settings)

    def initial_state(self, joint_rad: NDArray[np.float64]) -> Any:
        return self._ctl.initial_state(self._params, joint_rad)

    def step(self, state: Any, obs: Obs) -> tuple[Any, Command, Trace]:
        return self._ctl.step(self._params, state, obs)

    @property
    def joint_max_rad(self) -> NDArray[np.float64]:
        """The highest goal per joint the controller may command: its clamp, or a branch's opened one."""
        p = self._params
        return np.asarray(np.max(np.vstack([p.joint_max, p.aun.joint_max_branch]), axis=0), dtype=np.float64)


def _bool_pair(values: Iterable[Any]) -> tuple[bool, bool]:
    a, b = values
    return (bool(a), bool(b))


class Daemon:
    """The avisd daemon core; see the module header for its rules."""

    def __init__(
        self,
        config: Config,
        hal: Hal,
        clock: LoopClock,
        *,
        observers: Iterable[Callable[[TickRecord], None]] = (),
        autostart: bool = False,
        controller: ControllerPort | None = None,
        notifier: Notifier | None = None,
        socket_path: str | None = None,
        bus_deadline_s: float | None = None,
        bus_inline: bool = False,
        freeze_gc: bool = False,
    ) -> None:
        self.config = config
        self.hal = hal
        self.clock = clock
        self.observers = list(observers)
        self.autostart = autostart
        self._controller = controller
        self._notifier = notifier if notifier is not None else Notifier()
        self._socket_path = socket_path
        if bus_deadline_s is None:
            realtime = bool(getattr(clock, "realtime", True))
            bus_deadline_s = config.dynamixel.deadline_s if realtime else VIRTUAL_BUS_DEADLINE_S
        self._deadline_s = bus_deadline_s
        if bus_inline and bool(getattr(clock, "realtime", True)):
            raise ValueError(
                "bus_inline is for virtual time only: in real time the bus must not block the loop"
            )
        self._bus_inline = bus_inline
        self._freeze_gc = freeze_gc
        self._log = structlog.get_logger("avisd.daemon")
        self._loop = TickLoop(clock, config.loop.period_s, stats_interval_s=config.loop.tick_stats_interval_s)
        self._worker: BusWorker | None = None
        self._server: ControlServer | None = None
        joints = [config.joints[n] for n in JOINT_NAMES]
        self._limits = Limits(
            np.array([j.min_rad for j in joints]),
            np.array([j.max_rad for j in joints]),
            config.interlock.max_step_rad,
            config.interlock.require_steel,
        )
        self._warn_narrow_limits()  # an injected controller; the IAMNC is checked when a start loads it
        self._sup = SupervisorState()
        self._stop_event = asyncio.Event()
        self._opened = False
        self._hal_claimed = False  # set just before the first device is touched
        self._closed = False
        self._bus_open = False
        self._bus_open_error = ""
        self._opened_at_s = 0.0
        self._pending_hold = False
        self._watchdog_armed = False
        self._ctrl_state: Any = None
        self._last_goal = np.array([j.home_rad for j in joints], dtype=np.float64)
        self._last_joints: JointState | None = None
        self._last_frame: SensorFrame | None = None
        self._last_trace: Trace | None = None
        self._last_tick = -1
        self._gap_faults: int | None = None
        self._release: tuple[str, bool] | None = None
        self._causes: dict[str, str] = {}  # fault causes present as of the latest tick
        self._reported: set[str] = set()  # causes already reported in the current latch
        self._faults: deque[dict[str, Any]] = deque(maxlen=MAX_FAULT_HISTORY)
        self._comm_errors_s: deque[float] = deque()
        self._comm_errors_total = 0
        self._last_comm_error = ""
        self._interventions: Counter[str] = Counter()
        self._refusals = 0
        self._last_watchdog_ping_s = -1e9

    # ------------------------------------------------------------------------------------ lifecycle

    @property
    def mode(self) -> Mode:
        return self._sup.mode

    @property
    def interlock_refusals(self) -> int:
        return self._refusals

    async def open(self) -> None:
        """Open the HAL as found (magnets claimed on, goal := present, torque on), HOLD, READY=1."""
        if self._opened:
            return
        self._opened = True
        if self._socket_path is not None:
            # Before any device is touched: a socket failure then exits without ever claiming the magnets.
            ctl = self.config.control
            self._server = ControlServer(
                self._socket_path,
                self._handle,
                mode=ctl.socket_mode,
                group=ctl.socket_group or None,
                max_line=ctl.max_line_bytes,
                idle_timeout_s=ctl.idle_timeout_s,
            )
            await self._server.start()
        self._worker = BusWorker(inline=self._bus_inline)
        self._opened_at_s = self.clock.now()
        self._hal_claimed = True
        state = self.hal.magnets.open()
        self._log.info("magnets_claimed", front=state.on[0], hind=state.on[1])
        await self._open_bus(self.config.loop.open_deadline_s)
        try:
            await self.hal.sensors.start()
        except HalError as exc:
            self._latch_fault("sensors.start", f"sensor board: {exc}")
        self._notifier.ready(self._status_line())
        self._log.info("ready", mode=self.mode.value, reason=self._sup.reason, bus_open=self._bus_open)
        if self.autostart and self.mode == Mode.HOLD:
            refusal = self._start_refusal()
            if refusal:
                self._latch_fault("controller.load", refusal)
            else:
                self._apply(Event("start", reason="autostart"))
        if self._freeze_gc:
            gc.collect()
            gc.freeze()

    async def _open_bus(self, deadline_s: float) -> bool:
        assert self._worker is not None
        try:
            for attempt in range(1, OPEN_ATTEMPTS + 1):
                try:
                    joints = await self._worker.call(self.hal.servos.open, deadline_s=deadline_s)
                    break
                except CommError as exc:  # transient: a lost status packet must not keep the bus shut
                    if attempt == OPEN_ATTEMPTS or isinstance(exc, DeadlineExceeded):
                        raise
                    self._log.warning("servos_open_retry", attempt=attempt, error=str(exc))
        except HalError as exc:
            self._bus_open_error = f"servo bus did not open: {type(exc).__name__}: {exc}"
            self._causes["bus.open"] = self._bus_open_error
            self._latch_fault("bus.open", self._bus_open_error)
            return False
        self._bus_open = True
        self._causes.pop("bus.open", None)
        self._last_joints = joints
        self._last_goal = np.array(joints.position_rad, dtype=np.float64)
        self._log.info("servos_adopted", position_rad=[round(float(x), 4) for x in joints.position_rad])
        return True

    async def run(
        self, *, max_ticks: int | None = None, stop_when: Callable[[TickRecord], bool] | None = None
    ) -> None:
        """Tick until shutdown(), max_ticks ticks, or stop_when(record) is true."""
        if not self._opened:
            await self.open()
        await self._loop.run(self._tick, max_ticks=max_ticks, stop_when=stop_when, stop=self._stop_event)

    def shutdown(self) -> None:
        """Ask run() to return after the current tick (the SIGTERM/SIGINT handler calls this)."""
        self._stop_event.set()

    async def close(self) -> None:
        """Hold, close the HAL without releasing magnets or torque. Idempotent, every wait bounded."""
        if self._closed:
            return
        self._closed = True
        self._stop_event.set()
        self._notifier.stopping(f"stopping: holding ({self.mode.value})")
        self._log.info("stopping", mode=self.mode.value)
        deadline_s = self.config.loop.close_deadline_s
        if self._worker is not None and self._bus_open:
            await self._bus(self.hal.servos.hold, deadline_s=deadline_s)
            if self._watchdog_armed:
                ok, _ = await self._bus(self.hal.servos.set_watchdog, False, deadline_s=deadline_s)
                self._watchdog_armed = not ok
        if self._hal_claimed:
            try:
                await asyncio.wait_for(self.hal.sensors.stop(), deadline_s)
            except (TimeoutError, HalError) as exc:
                self._log.warning("sensors_stop_failed", error=f"{type(exc).__name__}: {exc}")
            if self._worker is not None and self._bus_open:
                await self._bus(self.hal.servos.close, deadline_s=deadline_s)
            try:
                self.hal.magnets.close()  # gives up the pins WITHOUT switching a magnet off
            except HalError as exc:
                self._log.warning("magnets_close_failed", error=str(exc))
        if self._server is not None:
            await self._server.close()
        if self._worker is not None:
            self._worker.close()
        self._log.info("closed", mode=self.mode.value, **self._loop.stats.summary())
        self._notifier.close()

    # ----------------------------------------------------------------------------------- requests

    async def _handle(self, method: str, params: dict[str, Any], peer: PeerCred) -> dict[str, Any]:
        return await self.request(method, params)

    async def request(self, method: str, params: dict[str, Any]) -> dict[str, Any]:
        """status, start, stop, estop, reset, release: the control socket's semantics.

        Raises RequestError(1, reason) when refused, (-32602) for bad params, (-32601) for unknown methods.
        """
        params = params or {}
        if method == "status":
            return self.status()
        if method == "estop":
            # No await before the transition: the e-stop is in force from here on.
            return self._result(
                self._apply(Event("estop", reason=str(params.get("reason") or "e-stop by request")))
            )
        if method == "start":
            refusal = self._start_refusal() if self.mode == Mode.HOLD else ""
            if refusal:
                raise RequestError(REFUSED, refusal)
            return self._result(self._apply(Event("start")))
        if method == "stop":
            return self._result(self._apply(Event("stop")))
        if method == "reset":
            if self.mode in (Mode.ESTOP, Mode.FAULT) and not self._bus_open and self._worker is not None:
                await self._open_bus(min(self.config.loop.open_deadline_s, 4.0))
            return self._result(self._apply(Event("reset")))
        if method == "release":
            foot = params.get("foot")
            confirm = params.get("confirm", False)
            force = params.get("force", False)
            if not isinstance(foot, str) or not isinstance(confirm, bool) or not isinstance(force, bool):
                raise RequestError(
                    INVALID_PARAMS, "release takes foot (front|rear), confirm (bool), force (bool)"
                )
            return self._result(self._apply(Event("release", foot=foot, confirm=confirm, force=force)))
        raise RequestError(METHOD_NOT_FOUND, f"unknown method {method!r}")

    def _result(self, decision: Decision) -> dict[str, Any]:
        if not decision.accepted:
            raise RequestError(REFUSED, f"refused: {decision.reason}")
        out: dict[str, Any] = {"mode": self.mode.value, "reason": self._sup.reason}
        if decision.reason:
            out["note"] = decision.reason
        return out

    def _start_refusal(self) -> str:
        if not self._bus_open:
            return "servo bus is not open"
        if self._controller is None:
            try:
                self._controller = IAMNCController(self.config.controller)
            except Exception as exc:  # loading shipped weight files: any failure refuses the start
                return f"controller not available: {type(exc).__name__}: {exc}"
            if self._freeze_gc and self._opened:
                gc.freeze()  # the params live as long as the process (module header)
            self._warn_narrow_limits()
        return ""

    def _warn_narrow_limits(self) -> None:
        """Say once, naming the key, where a servo limit is tighter than what the controller may command
        (SISN0's "+" reach bins open M0 to +0.03 rad): the interlock clamps those goals at the servo limit."""
        wants = getattr(self._controller, "joint_max_rad", None)
        if wants is None:
            return
        for name, want, have in zip(JOINT_NAMES, wants, self._limits.max_rad, strict=True):
            if want > have + 1e-9:
                self._log.warning(
                    "joint_limit_below_controller",
                    key=f"joints.{name}.max_rad",
                    max_rad=float(have),
                    controller_max_rad=round(float(want), 4),
                    note="goals past the servo limit are clamped there",
                )

    def _context(self) -> Context:
        return Context(
            fault_causes=tuple(f"{k}: {v}" for k, v in sorted(self._causes.items())),
            attached=self._attached_now(),
        )

    def _attached_now(self) -> tuple[bool, bool]:
        # Without a frame the steel is unknown: a magnet that is on counts as attached (refuse more).
        steel = self._last_frame.steel if self._last_frame is not None else (True, True)
        return attached(self.hal.magnets.state().on, steel, self._limits.require_steel)

    def _apply(self, event: Event) -> Decision:
        decision = transition(self._sup, event, self._context())
        if decision.accepted:
            self._enter(decision, event)
        return decision

    def _enter(self, decision: Decision, event: Event) -> None:
        old = self._sup.mode
        self._sup = decision.state
        new = self._sup.mode
        if decision.release_foot is not None:
            self._release = (decision.release_foot, decision.forced)
            self._log.warning(
                "release_requested", foot=decision.release_foot, forced=decision.forced, mode=new.value
            )
        if event.name == "reset":
            self._reported.clear()
        if new == old:
            return
        if new in HOLD_MODES:
            self._pending_hold = True
        if new == Mode.RUN and old == Mode.HOLD:
            self._ctrl_state = None  # the controller starts afresh from the present pose
        self._log.info(
            "mode", mode=new.value, previous=old.value, reason=self._sup.reason, tick=self._last_tick
        )
        self._notifier.status(self._status_line())

    def _status_line(self) -> str:
        return f"{self.mode.value}: {self._sup.reason}"

    def _latch_fault(self, cause: str, reason: str) -> None:
        """Latch FAULT for `cause`; each cause is reported once per latch."""
        if cause in self._reported:
            return
        self._reported.add(cause)
        entry = {
            "cause": cause,
            "reason": reason,
            "t_s": round(self.clock.now(), 6),
            "tick": self._last_tick,
            "mode": self.mode.value,
        }
        self._faults.append(entry)
        self._log.error("fault", **entry)
        if self.mode != Mode.FAULT:
            self._apply(Event("fault", reason=reason))

    # ---------------------------------------------------------------------------------------- tick

    async def _bus(
        self, fn: Callable[..., T], *args: Any, deadline_s: float | None = None
    ) -> tuple[bool, T | None]:
        """One ServoBus call in the worker -> (ok, result); CommError counted against the budget, device
        errors latch FAULT."""
        assert self._worker is not None
        try:
            value = await self._worker.call(
                fn, *args, deadline_s=self._deadline_s if deadline_s is None else deadline_s
            )
        except CommError as exc:
            self._count_comm_error(exc)
        except HalError as exc:
            reason = f"servo bus: {type(exc).__name__}: {exc}"
            self._causes["bus.device"] = reason
            self._latch_fault("bus.device", reason)
        else:
            return True, value
        return False, None

    def _count_comm_error(self, exc: Exception) -> None:
        self._comm_errors_total += 1
        self._last_comm_error = f"{type(exc).__name__}: {exc}"
        self._comm_errors_s.append(self.clock.now())

    def _comm_budget_cause(self, now_s: float) -> str | None:
        window_s = self.config.dynamixel.budget_window_s
        while self._comm_errors_s and self._comm_errors_s[0] < now_s - window_s:
            self._comm_errors_s.popleft()
        n = len(self._comm_errors_s)
        if n > self.config.dynamixel.error_budget:
            return (
                f"servo bus: {n} communication errors within {window_s:g} s "
                f"(budget {self.config.dynamixel.error_budget}); last: {self._last_comm_error}"
            )
        return None

    def _sensor_causes(self, frame: SensorFrame | None, now_s: float, causes: dict[str, str]) -> None:
        cfg = self.config.sensorboard
        if frame is None:
            grace_s = self.config.loop.sensor_grace_s
            if now_s - self._opened_at_s > grace_s:
                causes["sensors.no_frame"] = f"sensor board: no frame within {grace_s:g} s of start-up"
            return
        age_s = now_s - frame.received_s
        if age_s > cfg.max_frame_age_s:
            causes["sensors.stale"] = (
                f"sensor board: newest frame is {age_s:.3f} s old (max {cfg.max_frame_age_s:g} s)"
            )
        counters = self.hal.sensors.stats().counters
        # Lost frames are judged by the driver, which sees every frame (hal/sensorboard counts gaps longer
        # than max_seq_gap as gap_faults and reports last_gap always). The tick sees only the newest frame:
        # a board faster than the tick, or a late tick, skips frames that were never lost, so comparing
        # the seq of consecutive newest frames would fault a healthy board.
        if "gap_faults" in counters or "last_gap" in counters:
            gap_faults = counters.get("gap_faults", 0)
            if self._gap_faults is not None and gap_faults > self._gap_faults:
                causes["sensors.seq_gap"] = (
                    f"sensor board: more than {cfg.max_seq_gap} frames lost in a row "
                    f"(last gap {counters.get('last_gap', '?')} frames)"
                )
            self._gap_faults = gap_faults
        if frame.status & SENSOR_FAULT_BITS:
            causes["sensors.status"] = f"sensor board reports {', '.join(status_names(frame.status))}"

    async def _tick(self, slot: TickSlot) -> TickRecord:
        self._last_tick = slot.tick
        try:
            return await self._tick_body(slot)
        except Exception as exc:  # THE catch-all: latch FAULT, keep ticking and holding
            if "tick.exception" not in self._reported:  # the traceback once per latch, never per tick
                self._log.exception("tick_exception", tick=slot.tick)
            self._latch_fault("tick.exception", f"tick {slot.tick}: {type(exc).__name__}: {exc}")
            if self._pending_hold and self._bus_open:
                with contextlib.suppress(Exception):  # already latched; the next tick retries the hold
                    await self._hold_now(None)
            return TickRecord(
                tick=slot.tick,
                t_s=slot.t_s,
                lateness_s=slot.lateness_s,
                mode=self.mode.value,
                joints=None,
                sensors=None,
                obs=None,
                proposed=None,
                applied_goal_rad=self._last_goal.copy(),
                applied_magnets=self._safe_magnet_state(),
                trace=None,
                overrun=self.clock.now() > slot.t_s + self._loop.period_s,
            )

    def _safe_magnet_state(self) -> tuple[bool, bool]:
        try:
            return _bool_pair(self.hal.magnets.state().on)
        except Exception:  # only used while reporting a failed tick
            return (True, True)

    async def _tick_body(self, slot: TickSlot) -> TickRecord:
        clock = self.clock
        perf = clock.perf_counter
        hal = self.hal
        # ---- read
        p0 = perf()
        causes: dict[str, str] = {}
        joints: JointState | None = None
        self._causes.pop("bus.device", None)  # present again only if this tick's bus calls fail
        if self._bus_open:
            _, joints = await self._bus(hal.servos.read)
        else:
            causes["bus.open"] = self._bus_open_error
        if "bus.device" in self._causes:  # set by this tick's read; a successful read clears it
            causes["bus.device"] = self._causes["bus.device"]
        frame = hal.sensors.latest()
        magnet_on = _bool_pair(hal.magnets.state().on)
        now_s = clock.now()
        budget = self._comm_budget_cause(now_s)
        if budget is not None:
            causes["bus.comm_budget"] = budget
        if joints is not None:
            self._last_joints = joints
            for name, err in zip(JOINT_NAMES, joints.hardware_error_raw, strict=False):
                if err:
                    causes[f"servo.{name}"] = f"servo {name}: hardware error status 0x{err:02x}"
        self._sensor_causes(frame, now_s, causes)
        if frame is not None:
            self._last_frame = frame
        self._causes = causes
        for cause, reason in causes.items():
            self._latch_fault(cause, reason)
        steel = frame.steel if frame is not None else (True, True)
        if self.mode == Mode.STOPPING and all(attached(magnet_on, steel, self._limits.require_steel)):
            self._apply(Event("both_feet_attached"))
        # ---- step
        p1 = perf()
        obs: Obs | None = None
        proposed: Command | None = None
        trace: Trace | None = None
        if (
            self.mode in DRIVE_MODES
            and joints is not None
            and frame is not None
            and self._controller is not None
        ):
            if self._ctrl_state is None:
                self._ctrl_state = self._controller.initial_state(
                    np.array(joints.position_rad, dtype=np.float64)
                )
                self._last_goal = np.array(joints.position_rad, dtype=np.float64)
            obs = Obs(
                ir_mm=np.asarray(frame.ir_mm, dtype=np.float64),
                steel=np.array([1.0 if s else 0.0 for s in frame.steel]),
                roll_rad=float(frame.roll_rad),
                joint_rad=np.array(joints.position_rad, dtype=np.float64),
                magnet_on=magnet_on,
                current_a=np.asarray(joints.current_a, dtype=np.float64),
            )
            self._ctrl_state, proposed, trace = self._controller.step(self._ctrl_state, obs)
            self._last_trace = trace
        # ---- guard
        p2 = perf()
        interventions: tuple[str, ...] = ()
        goal_out: NDArray[np.float64] | None = None
        magnets_out = magnet_on
        if proposed is not None and joints is not None:
            g = guard(
                self._limits,
                proposed.joint_goal_rad,
                proposed.magnet_on,
                present_rad=joints.position_rad,
                last_goal_rad=self._last_goal,
                magnet_on=magnet_on,
                steel=steel,
            )
            interventions = g.interventions
            if g.fault is not None:
                self._latch_fault("controller.nonfinite", g.fault)
            else:
                goal_out = g.goal_rad
                magnets_out = g.magnet_on
        release = self._release
        if release is not None:
            self._release = None
            if self.mode in (Mode.HOLD, Mode.ESTOP):
                foot, forced = release
                wanted = list(magnet_on)
                wanted[FEET.index(foot)] = False
                magnets_out, refused = guard_magnets(
                    wanted, magnet_on, steel, require_steel=self._limits.require_steel, allow_no_foot=forced
                )
                interventions = (*interventions, *refused)
        for name in interventions:
            self._interventions[name] += 1
            if name.startswith("refuse."):
                self._refusals += 1
        # ---- write (mode re-read: an e-stop during the awaits above wins here)
        p3 = perf()
        mode = self.mode
        if mode in DRIVE_MODES:
            if not self._watchdog_armed and self._bus_open:
                self._watchdog_armed, _ = await self._bus(hal.servos.set_watchdog, True)
            if goal_out is not None and self.mode in DRIVE_MODES:
                ok, _ = await self._bus(hal.servos.write_goals, goal_out)
                if ok:
                    self._last_goal = goal_out
            if magnets_out != magnet_on and self.mode in DRIVE_MODES:
                hal.magnets.set(magnets_out)
        else:
            if self._pending_hold and self._bus_open:
                await self._hold_now(joints)
            if release is not None and magnets_out != magnet_on and mode in (Mode.HOLD, Mode.ESTOP):
                hal.magnets.set(magnets_out)
                self._log.warning("released", front=magnets_out[0], hind=magnets_out[1])
        p4 = perf()
        applied = _bool_pair(hal.magnets.state().on)
        record = TickRecord(
            tick=slot.tick,
            t_s=slot.t_s,
            lateness_s=slot.lateness_s,
            mode=self.mode.value,
            joints=joints,
            sensors=frame,
            obs=obs,
            proposed=proposed,
            applied_goal_rad=self._last_goal.copy(),
            applied_magnets=applied,
            trace=trace,
            interventions=interventions,
            phases=PhaseTimes(read_s=p1 - p0, step_s=p2 - p1, guard_s=p3 - p2, write_s=p4 - p3),
            overrun=clock.now() > slot.t_s + self._loop.period_s,
        )
        for observer in self.observers:
            observer(record)
        self._ping_watchdog(slot, now_s)
        return record

    async def _hold_now(self, joints: JointState | None) -> None:
        """Goal := present, torque on, bus watchdog disarmed; what fails is retried at the next write."""
        ok, _ = await self._bus(self.hal.servos.hold)
        if ok:
            self._pending_hold = False
            if joints is not None:
                self._last_goal = np.array(joints.position_rad, dtype=np.float64)
        if self._watchdog_armed:
            disarmed, _ = await self._bus(self.hal.servos.set_watchdog, False)
            self._watchdog_armed = not disarmed

    def _ping_watchdog(self, slot: TickSlot, now_s: float) -> None:
        interval_s = self._notifier.watchdog_enabled()
        if interval_s is None or slot.lateness_s > self.config.loop.healthy_lateness_s:
            return
        if now_s - self._last_watchdog_ping_s >= interval_s / 4:
            self._last_watchdog_ping_s = now_s
            self._notifier.watchdog()

    # -------------------------------------------------------------------------------------- status

    def status(self) -> dict[str, Any]:
        """Mode, reason, OM and SISN state, faults, interlock counts, magnets and feet, loop stats."""
        magnet_on = _bool_pair(self.hal.magnets.state().on)
        frame = self._last_frame
        steel = frame.steel if frame is not None else None
        att = attached(magnet_on, steel if steel is not None else (True, True), self._limits.require_steel)
        out: dict[str, Any] = {
            "mode": self.mode.value,
            "reason": self._sup.reason,
            "tick": self._last_tick,
            "t_s": round(self.clock.now(), 6),
            "om": None,
            "sisn_state": None,
            "loco_roll_hold": None,
            "fault_causes": dict(self._causes),
            "faults": list(self._faults),
            "interlock": {"refusals": self._refusals, "interventions": dict(self._interventions)},
            "magnets": {"front": magnet_on[0], "hind": magnet_on[1]},
            "feet": {
                foot: {
                    "magnet_on": magnet_on[i],
                    "steel": None if steel is None else bool(steel[i]),
                    "attached": att[i],
                }
                for i, foot in enumerate(FEET)
            },
            "joints": {
                "names": list(JOINT_NAMES),
                "present_rad": None
                if self._last_joints is None
                else [float(x) for x in self._last_joints.position_rad],
                "goal_rad": [float(x) for x in self._last_goal],
            },
            "loop": {"period_s": self._loop.period_s, **self._loop.stats.summary()},
            "bus": {
                "open": self._bus_open,
                "watchdog_armed": self._watchdog_armed,
                "comm_errors": self._comm_errors_total,
                "comm_errors_in_window": len(self._comm_errors_s),
                **(self._worker.stats() if self._worker is not None else {}),
            },
        }
        trace = self._last_trace
        if trace is not None:
            if "mose.om" in trace.names:
                out["om"] = round(trace["mose.om"])
            if "loco.roll_hold" in trace.names:  # LoCo holds both feet, rolled off the crown (core.py)
                out["loco_roll_hold"] = trace["loco.roll_hold"] > 0.5
            active: list[tuple[int, str]] = []
            for name, value in zip(trace.names, trace.values.tolist(), strict=True):
                m = _SISN_STATE.match(name)
                if m and value > 0.5 and (m.group(2) == "s" or int(m.group(3)) % 2 == 0):
                    active.append((int(m.group(1)), name))
            out["sisn_active"] = [name for _, name in active]
            om = out["om"]
            # The running SISN's active state is the one worth showing.
            run = running_sisn(trace, om)
            current = [name for k, name in active if k == run]
            out["sisn_state"] = current[0] if current else None
        ports: dict[str, Any] = {}
        for name, port in (("servos", self.hal.servos), ("sensors", self.hal.sensors)):
            try:
                ports[name] = dict(port.stats().counters)
            except Exception as exc:  # a port's stats must never break status
                ports[name] = {"error": f"{type(exc).__name__}: {exc}"}
        out["ports"] = ports
        if self._server is not None:
            out["control"] = self._server.stats()
        return out
