"""The `avisd sim` runner: the real daemon stack (loop, supervisor, interlock, controller) over hal.sim.

Rules:
- Each trial builds a fresh simulated HAL (seeded by --seed and the trial index), a fresh Daemon and a
  fresh clock: VirtualClock by default (as fast as the physics allows), WallClock with --realtime.
- The daemon is exactly the service's: same tick, same interlock; the controller is started by
  `autostart` unless a control socket is given, in which case the operator starts it (avisctl start).
- The runner reads ground truth from `Hal.world` (the SimWorld) in an observer and in stop_when; the
  daemon's logic never sees it. A trial ends on `SimWorld.check_outcome()`, or on FAULT ("fault").
- Transitions come from the controller's trace: "mose.om" leaving 1 starts one, coming back to 1 ends
  it (success = both feet attached again and no fault by then). Per transition and per trial (issue 5, the
  paper's Experiment 1 columns): duration, travel distance (SimWorld.distance_mm, rearmost foot along the
  centreline), energy (the integral of SimWorld.power_w(): 12 V x servo current + the magnets that are on,
  a model) and cost of transport COT = E / (m g d) with m = 4.5 kg (the paper's 44.15 N); a failed trial
  says why (fell / peeled off in SISN state N, stuck in state N, misclassified, overload fault), led by
  what the ground truth saw in its last 2 s: collided (a link, housing or the obstacle module touching a
  pipe) and slipped (an attached sole moved >= SLIP_MM from where it attached). Both are listed per trial.
- Output: a human summary, or with --json exactly one JSON object on stdout (logs go to stderr).
- Pictures (issue 7): --view syncs MuJoCo's passive viewer from an observer (throttled in hal.sim.render);
  --snapshot-ticks renders offscreen PNGs at those loop ticks. Both live in hal.sim.render (avisd never
  imports mujoco); when the machine cannot render, one line goes to stderr and the run goes on.
"""

from __future__ import annotations

import asyncio
import dataclasses
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import structlog

from avisd.clock import VirtualClock, WallClock
from avisd.config import Config
from avisd.daemon import ControllerPort, Daemon, IAMNCController, running_sisn
from avisd.records import TickRecord
from avisd.sdnotify import Notifier
from hal.ports import Hal

# OM -> the kind of transition the SISN it enables handles (neural.md 3.2 and 3.5).
TRANSITION_KINDS: dict[int, str] = {
    2: "bend_90_to_135",
    3: "bend_0_to_90",
    4: "bend_minus90_to_0",
    5: "obstacle",
}

HalBuilder = Callable[[Config, Callable[[], float], Any, int, int], Hal]
COT_WEIGHT_N = 4.5 * 9.81  # m g of the robot (paper: 4.5 kg, W = 44.15 N)
FOOT_NAMES = ("front", "hind")
# An attached foot that moved this far from where it attached slipped: in 10-trial seed-0 runs of every
# shipped scenario a successful trial's soles moved at most 8.3 mm (exp1-minus45), and with half the magnet
# force the front foot on the +90 wall slides 17 mm before it peels (measured 2026-12-21).
SLIP_MM = 12.0
# A collision or slip that lasted into this window before the trial ended is named as its cause (a fall is
# detected 0.5 s after the last foot contact).
DIAGNOSIS_WINDOW_S = 2.0
MAX_EVENTS = 20  # slips and collisions listed per trial in the JSON (the first ones)


def cost_of_transport(energy_j: float, distance_mm: float) -> float | None:
    """COT = E / (m g d); None when the robot did not move forward."""
    if distance_mm <= 1.0:
        return None
    return round(energy_j / (COT_WEIGHT_N * distance_mm / 1000.0), 2)


def expected_oms(scenario: Any) -> set[int] | None:
    """The OMs the scenario's conditions call for (flange -> 5; bends by angle, paper III-C2), or None."""
    if scenario is None or not hasattr(scenario, "segments"):
        return None
    oms = {5} if getattr(scenario, "flanges", ()) else set()
    for seg in scenario.segments[1:]:
        b = float(seg.bend_deg)
        if b >= 90.0:
            oms.add(2)
        elif b > 0.0:
            oms.add(3)
        elif b < 0.0:
            oms.add(4)
    return oms


@dataclass
class TransitionTracker:
    """Finds transitions in a stream of (t_s, om, both_attached) samples."""

    transitions: list[dict[str, Any]] = field(default_factory=list)
    _open: dict[str, Any] | None = None

    _start: tuple[float, float] = (0.0, 0.0)  # (distance_mm, energy_j) when the open one started
    _last: tuple[float, float] | None = None

    def add(
        self,
        t_s: float,
        om: int | None,
        both_attached: bool,
        *,
        distance_mm: float | None = None,
        energy_j: float | None = None,
        state: str | None = None,
    ) -> None:
        """One tick; distance_mm/energy_j (running totals) and state (the active SISN state) are optional
        and add duration_s, distance_mm, energy_j, cot and last_state to each transition."""
        if distance_mm is not None and energy_j is not None:
            self._last = (distance_mm, energy_j)
        if om is None:
            return
        if self._open is None:
            if om != 1:
                self._open = {
                    "kind": TRANSITION_KINDS.get(om, f"om{om}"),
                    "om": om,
                    "start_s": round(t_s, 4),
                    "end_s": None,
                    "success": False,
                }
                if self._last is not None:
                    self._start = self._last
        elif om == 1:
            self._close(t_s, bool(both_attached))
        if self._open is not None and state is not None:
            self._open["last_state"] = state

    def _close(self, t_s: float, success: bool) -> None:
        assert self._open is not None
        self._open["end_s"] = round(t_s, 4)
        self._open["success"] = success
        if self._last is not None:
            d_mm = self._last[0] - self._start[0]
            e_j = self._last[1] - self._start[1]
            self._open["duration_s"] = round(t_s - self._open["start_s"], 3)
            self._open["distance_mm"] = round(d_mm, 1)
            self._open["energy_j"] = round(e_j, 1)
            self._open["cot"] = cost_of_transport(e_j, d_mm)
        self.transitions.append(self._open)
        self._open = None

    def finish(self, t_s: float) -> list[dict[str, Any]]:
        """Close a transition still open at the end of the trial (as a failure)."""
        if self._open is not None:
            self._close(t_s, False)
        return self.transitions


@dataclass
class ContactEvents:
    """Slips and collisions in a stream of ground-truth samples (one per tick), for the failure diagnosis.

    A slip: an attached foot's sole centre moved at least SLIP_MM from where it was when it attached (one
    event per attachment, with the largest displacement). A collision: a body geom (link, housing, obstacle
    module) touching a pipe, one event per run of consecutive ticks.
    """

    slips: list[dict[str, Any]] = field(default_factory=list)
    collisions: list[dict[str, Any]] = field(default_factory=list)
    max_slip_mm: list[float] = field(default_factory=lambda: [0.0, 0.0])
    _anchor: list[Any] = field(default_factory=lambda: [None, None])  # sole position at attachment, per foot
    _slip: list[dict[str, Any] | None] = field(default_factory=lambda: [None, None])  # open slip, per foot
    _hit: dict[str, Any] | None = None  # the open collision
    last_attached_s: float | None = None  # the last sample with a foot attached (where a fall begins)

    def add(
        self,
        t_s: float,
        attached: Sequence[bool],
        sole_pos_m: Any,
        body_contacts: Sequence[str],
        state: str | None,
    ) -> None:
        if any(attached):
            self.last_attached_s = t_s
        for k in (0, 1):
            if not attached[k]:
                self._anchor[k] = None
                self._slip[k] = None
                continue
            pos = [float(v) for v in sole_pos_m[k]]
            if self._anchor[k] is None:
                self._anchor[k] = pos
                continue
            moved_mm = 1000.0 * sum((a - b) ** 2 for a, b in zip(pos, self._anchor[k], strict=True)) ** 0.5
            self.max_slip_mm[k] = max(self.max_slip_mm[k], round(moved_mm, 1))
            ev = self._slip[k]
            if ev is None and moved_mm >= SLIP_MM:
                ev = {"foot": FOOT_NAMES[k], "start_s": round(t_s, 4), "state": state, "slip_mm": 0.0}
                self._slip[k] = ev
                self.slips.append(ev)
            if ev is not None:
                ev["end_s"] = round(t_s, 4)
                ev["slip_mm"] = max(ev["slip_mm"], round(moved_mm, 1))
        if body_contacts:
            if self._hit is None:
                self._hit = {"start_s": round(t_s, 4), "geoms": [], "state": state}
                self.collisions.append(self._hit)
            self._hit["end_s"] = round(t_s, 4)
            self._hit["geoms"] = sorted({*self._hit["geoms"], *body_contacts})
        else:
            self._hit = None

    def recent(self, end_s: float, window_s: float = DIAGNOSIS_WINDOW_S) -> tuple[dict[str, Any] | None, ...]:
        """(the last collision, the last slip) that began by end_s and lasted into the window_s before it."""

        def last(events: list[dict[str, Any]]) -> dict[str, Any] | None:
            hits = [e for e in events if e["start_s"] <= end_s and e["end_s"] >= end_s - window_s]
            return hits[-1] if hits else None

        return last(self.collisions), last(self.slips)


@dataclass
class TrialWatch:
    """The runner's observer: ground truth and trace bookkeeping for one trial."""

    world: Any
    min_attached_feet: int = 2
    no_foot_ticks: int = 0  # ticks with no foot attached (magnet on and steel within the attach gap)
    first_no_foot: dict[str, Any] | None = None  # {"t_s", "state"} of the first of them
    ticks: int = 0
    tracker: TransitionTracker = field(default_factory=TransitionTracker)
    outcome: tuple[str, str] | None = None
    energy_j: float = 0.0
    _t_prev_s: float | None = None
    state: str | None = None  # the active SISN state while a transition runs, e.g. "sisn3.s12"
    events: ContactEvents = field(default_factory=ContactEvents)
    # LoCo's roll hold while it lasts: {"since_s", "roll_rad"} (the filtered roll as it began), else None
    roll_hold: dict[str, float] | None = None

    def __call__(self, rec: TickRecord) -> None:
        self.ticks += 1
        attached = self.world.feet_attached()
        self.min_attached_feet = min(self.min_attached_feet, int(sum(attached)))
        t_s = float(self.world.sim_time_s)
        power = getattr(self.world, "power_w", None)
        if callable(power) and self._t_prev_s is not None:
            self.energy_j += float(power()) * max(0.0, t_s - self._t_prev_s)
        self._t_prev_s = t_s
        om = None
        self.state = None
        if rec.trace is not None and "loco.roll_hold" in rec.trace.names:
            if rec.trace["loco.roll_hold"] < 0.5:
                self.roll_hold = None
            elif self.roll_hold is None:
                self.roll_hold = {"since_s": round(t_s, 3), "roll_rad": round(rec.trace["loco.spn.roll"], 4)}
        if rec.trace is not None and "mose.om" in rec.trace.names:
            om = round(rec.trace["mose.om"])
            k = running_sisn(rec.trace, om)
            key = f"sisn{k}.state"
            if k >= 0 and key in rec.trace.names:
                self.state = f"sisn{k}.s{round(rec.trace[key])}"
        if not any(attached):
            self.no_foot_ticks += 1
            if self.first_no_foot is None:
                where = self.state if self.state is not None else ("loco" if om == 1 else None)
                self.first_no_foot = {"t_s": round(t_s, 3), "state": where}
        sole_pos = getattr(self.world, "sole_pos_m", None)
        if callable(sole_pos):
            self.events.add(t_s, attached, sole_pos(), self.world.body_contacts(), self.state)
        distance = self.world.distance_mm() if callable(power) else None
        self.tracker.add(
            t_s,
            om,
            all(attached),
            distance_mm=distance,
            energy_j=self.energy_j if callable(power) else None,
            state=self.state,
        )
        if rec.mode == "FAULT" and self.outcome is None:
            self.outcome = ("fault", "")
        elif self.outcome is None:
            self.outcome = self.world.check_outcome()

    def done(self, rec: TickRecord) -> bool:
        return self.outcome is not None


def sim_hal(config: Config, clock: Callable[[], float], scenario: Any, seed: int, trial: int) -> Hal:
    """The simulated HAL for one trial (hal.sim, stream C)."""
    from hal.sim import make_sim_hal

    return make_sim_hal(
        scenario, seed=seed, trial=trial, clock=clock, settings=config.sim, joints=config.joints
    )


def emulated_hal(config: Config, clock: Callable[[], float], scenario: Any, seed: int, trial: int) -> Hal:
    """The real drivers over pty device emulators backed by the simulated world (stream E)."""
    import importlib

    try:
        module: Any = importlib.import_module("hal.emulated")
    except ImportError as exc:
        raise SimRunError(f"--devices emulated is not available yet: {exc}") from None
    builder = getattr(module, "make_emulated_sim_hal", None)
    if builder is None:
        raise SimRunError(
            "--devices emulated is not available yet: hal.emulated has no make_emulated_sim_hal"
        )
    return builder(scenario, seed=seed, trial=trial, clock=clock, config=config)


class SimRunError(RuntimeError):
    """A sim run cannot start (bad option, missing back end); one line for the user."""


@dataclass
class SimOptions:
    scenario: Any
    scenario_name: str
    trials: int = 1
    seed: int = 0
    realtime: bool = False
    socket_path: str | None = None
    record: str | None = None
    max_sim_s: float | None = None  # safety cap on simulated time per trial (None: the scenario decides)
    bus_thread: bool = False  # virtual time: run the servo bus in the worker thread anyway (as on the robot)
    view: bool = False  # MuJoCo's viewer on the running simulation (needs a display)
    snapshot_ticks: tuple[int, ...] = ()  # offscreen PNG snapshots at these loop ticks
    snapshot_dir: str = "snapshots"
    snapshot_size: tuple[int, int] = (640, 480)  # width, height in pixels


def record_path(base: str, trial: int, trials: int) -> Path:
    p = Path(base)
    if trials <= 1:
        return p
    return p.with_name(f"{p.stem}-trial{trial}{p.suffix or '.npy'}")


async def run_trial(
    config: Config,
    opts: SimOptions,
    trial: int,
    *,
    controller: ControllerPort | None,
    build_hal: HalBuilder = sim_hal,
    observers: Sequence[Callable[[TickRecord], None]] = (),
) -> dict[str, Any]:
    clock = WallClock() if opts.realtime else VirtualClock()
    hal = build_hal(config, clock.now, opts.scenario, opts.seed, trial)
    world: Any = hal.world
    devices: Any = None
    if world is not None and not hasattr(world, "check_outcome") and hasattr(world, "world"):
        devices, world = world, world.world  # emulated devices backed by the sim world (hal.emulated)
    if world is None:
        raise SimRunError("the HAL has no world: ground truth is needed to judge a trial")
    watch = TrialWatch(world)
    recorder = _recorder(opts, trial, world)
    all_observers: list[Callable[[TickRecord], None]] = [watch, *observers]
    if recorder is not None:
        all_observers.append(recorder)
    pictures = Pictures.start(opts, trial, world)
    all_observers.append(pictures)
    period_s = config.loop.period_s
    bus_deadline_s = max(config.dynamixel.deadline_s, period_s) if opts.realtime else None
    daemon = Daemon(
        config,
        hal,
        clock,
        observers=all_observers,
        autostart=opts.socket_path is None,
        controller=controller,
        notifier=Notifier(environ={}),
        socket_path=opts.socket_path,
        bus_deadline_s=bus_deadline_s,
        bus_inline=not opts.realtime and not opts.bus_thread,
    )
    t0_s = clock.now()
    max_ticks = None if opts.max_sim_s is None else max(1, int(opts.max_sim_s / period_s))
    interrupted: list[int] = []
    loop = asyncio.get_running_loop()

    def on_signal(signum: int) -> None:
        interrupted.append(signum)
        daemon.shutdown()

    # Signal handlers only exist in the main thread (a caller running trials elsewhere keeps its own).
    signals = (signal.SIGINT, signal.SIGTERM) if threading.current_thread() is threading.main_thread() else ()
    for sig in signals:
        loop.add_signal_handler(sig, on_signal, sig)
    try:
        await daemon.open()
        await daemon.run(max_ticks=max_ticks, stop_when=watch.done)
    finally:
        for sig in signals:
            loop.remove_signal_handler(sig)
        await daemon.close()
        if recorder is not None:
            recorder.close()
        pictures.close()
        if devices is not None and callable(getattr(devices, "stop", None)):
            devices.stop()
    elapsed_s = clock.now() - t0_s
    if interrupted:
        stopped = f"interrupted by {signal.Signals(interrupted[0]).name} after {elapsed_s:.1f} s"
    else:
        stopped = f"stopped by --max-sim-s after {elapsed_s:.1f} s"
    outcome, reason = watch.outcome or ("time_limit", stopped)
    if outcome == "fault":
        reason = daemon.status()["reason"]
    elif outcome in ("stuck", "time_limit") and watch.roll_hold is not None:
        h = watch.roll_hold
        reason += (
            f"; LoCo holds both feet since {h['since_s']:.1f} s, rolled {h['roll_rad']:+.3f} rad off the"
            " crown (controller.loco_roll_hold_rad)"
        )
    sim_time_s = float(world.sim_time_s)
    distance_mm = float(world.distance_mm())
    transitions = watch.tracker.finish(sim_time_s)
    return {
        "seed": opts.seed,
        "trial": trial,
        "success": outcome == "reached_goal",
        "outcome": outcome,
        "reason": reason,
        "failure": failure_reason(
            outcome, reason, transitions, expected_oms(opts.scenario), watch.events, sim_time_s
        ),
        "sim_time_s": round(sim_time_s, 4),
        "distance_mm": round(distance_mm, 2),
        "energy_j": round(watch.energy_j, 1),
        "cot": cost_of_transport(watch.energy_j, distance_mm),
        "min_attached_feet": watch.min_attached_feet,
        "no_foot_ticks": watch.no_foot_ticks,
        "first_no_foot": watch.first_no_foot,
        "interlock_refusals": daemon.interlock_refusals,
        "transitions": transitions,
        "max_slip_mm": watch.events.max_slip_mm,  # (front, hind): largest move of an attached sole
        "slips": watch.events.slips[:MAX_EVENTS],
        "collisions": watch.events.collisions[:MAX_EVENTS],
        "ticks": watch.ticks,
        "loop": daemon.status()["loop"],
        **({"snapshots": pictures.written} if opts.snapshot_ticks else {}),
    }


def failure_reason(
    outcome: str,
    reason: str,
    transitions: list[dict[str, Any]],
    expected: set[int] | None,
    events: ContactEvents | None = None,
    end_s: float | None = None,
) -> str | None:
    """Why a trial failed, in the issue's words (None if it reached the goal).

    A misclassification is the cause whatever followed. Otherwise a collision and/or a slip that lasted into
    the last DIAGNOSIS_WINDOW_S before end_s come first ("collided: ...; slipped: ...; then ..."), then what
    ended the trial: peeled off in state N (a fall during a transition), fell while crawling, fault, stuck.
    """
    if outcome == "reached_goal":
        return None
    wrong = [tr for tr in transitions if expected is not None and tr["om"] not in expected]
    if wrong:
        return f"misclassified: OM {wrong[0]['om']} ({wrong[0]['kind']}) at {wrong[0]['start_s']:.1f} s"
    base = _ending(outcome, reason, transitions)
    if events is None or end_s is None:
        return base
    # A fall's causes happened while a foot still held: what the body hit on the way down is not one.
    if outcome == "fell" and events.last_attached_s is not None:
        end_s = min(end_s, events.last_attached_s)
    hit, slip = events.recent(end_s)
    causes = []
    if hit is not None:
        causes.append(f"collided: {', '.join(hit['geoms'])} against the pipe {_during(hit['state'])}")
    if slip is not None:
        slid = f"the {slip['foot']} foot slid {slip['slip_mm']:.0f} mm while attached"
        causes.append(f"slipped: {slid} {_during(slip['state'])}")
    return "; ".join(causes) + "; then " + base if causes else base


def _during(state: str | None) -> str:
    return f"in state {state}" if state else "while crawling"


def _ending(outcome: str, reason: str, transitions: list[dict[str, Any]]) -> str:
    last = transitions[-1] if transitions and not transitions[-1]["success"] else None
    where = f" in state {last.get('last_state', '?')} of the {last['kind']} transition" if last else ""
    if outcome == "fell":
        return ("peeled off" if last else "fell while crawling") + where + f": {reason}"
    if outcome in ("stuck", "time_limit"):
        return f"{outcome}{where or ' while crawling'}: {reason}"
    if outcome == "fault":
        return f"fault{where}: {reason}"
    return f"{outcome}{where}: {reason}"


def warn(message: str) -> None:
    """One line for the user on stderr (stdout may carry the --json object)."""
    print(f"avisd sim: {message}", file=sys.stderr, flush=True)


@dataclass
class Pictures:
    """The observer behind --view and --snapshot-ticks; a no-op when neither is asked for."""

    world: Any
    opts: SimOptions
    trial: int
    pending: set[int] = field(default_factory=set)
    viewer: Any = None
    renderer: Any = None
    written: list[str] = field(default_factory=list)

    @classmethod
    def start(cls, opts: SimOptions, trial: int, world: Any) -> Pictures:
        pics = cls(world, opts, trial, pending=set(opts.snapshot_ticks))
        if opts.view and hasattr(world, "model"):
            from hal.sim.render import PassiveViewer, RenderUnavailable

            try:
                pics.viewer = PassiveViewer(world)
            except RenderUnavailable as exc:
                warn(str(exc))
        if pics.pending:
            pics._open_renderer()  # before the first tick: making the GL context takes ~0.3 s
        return pics

    def _open_renderer(self) -> None:
        from hal.sim.render import RenderUnavailable, SnapshotRenderer

        try:
            w, h = self.opts.snapshot_size
            self.renderer = SnapshotRenderer(self.world, w, h)
        except RenderUnavailable as exc:
            warn(f"{exc}; no snapshots")
            self.pending.clear()

    def __call__(self, rec: TickRecord) -> None:
        if self.viewer is not None:
            self.viewer.sync()
        if rec.tick in self.pending:
            self.pending.discard(rec.tick)
            self._snapshot(rec)

    def _snapshot(self, rec: TickRecord) -> None:
        from hal.sim.render import RenderUnavailable

        if self.renderer is None:
            return
        try:
            om = (
                round(rec.trace["mose.om"])
                if rec.trace is not None and "mose.om" in rec.trace.names
                else None
            )
            label = f"{self.opts.scenario_name}  tick {rec.tick}  t {rec.t_s:.1f} s  {rec.mode}  OM {om}"
            trial = f"-trial{self.trial}" if self.opts.trials > 1 else ""
            name = f"{self.opts.scenario_name}{trial}-tick{rec.tick:06d}.png"
            path = self.renderer.snapshot(Path(self.opts.snapshot_dir) / name, label=label)
            self.written.append(str(path))
        except RenderUnavailable as exc:
            warn(f"{exc}; no snapshots")
            self.pending.clear()

    def close(self) -> None:
        if self.pending:
            ticks = ", ".join(str(t) for t in sorted(self.pending))
            warn(f"trial {self.trial} ended before snapshot tick(s) {ticks}")
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None
        if self.viewer is not None:
            self.viewer.close()
            self.viewer = None


def _recorder(opts: SimOptions, trial: int, world: Any) -> Any:
    if opts.record is None:
        return None
    from avisd.telemetry import Recorder

    path = record_path(opts.record, trial, opts.trials)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"scenario": opts.scenario_name, "seed": opts.seed, "trial": trial, "realtime": opts.realtime}
    from avisd import telemetry

    hook = getattr(telemetry, "sim_pose_extra", None)
    extra = hook(world) if callable(hook) and hasattr(world, "model") else None
    return Recorder(
        path,
        meta=meta,
        extra=extra,
        on_full="drop" if opts.realtime else "flush",
    )


async def run_trials(
    config: Config,
    opts: SimOptions,
    *,
    controller: ControllerPort | None = None,
    build_hal: HalBuilder = sim_hal,
    on_trial: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Run every trial; returns the issue-3 JSON object."""
    if controller is None:
        controller = IAMNCController(config.controller)  # loaded once, shared: the daemon holds the state
    wall0_s = time.perf_counter()
    trials = []
    for i in range(opts.trials):
        result = await run_trial(config, opts, i, controller=controller, build_hal=build_hal)
        trials.append(result)
        if on_trial is not None:
            on_trial(result)
    wall_s = time.perf_counter() - wall0_s
    ok = sum(1 for t in trials if t["success"])
    return {
        "scenario": opts.scenario_name,
        "success_rate": ok / len(trials) if trials else 0.0,
        "wall_time_s": round(wall_s, 3),
        "trials": trials,
    }


def sim_config(config: Config) -> Config:
    """The config with [hal] kind = "sim" (what `avisd sim` runs, whatever the file says)."""
    return dataclasses.replace(config, hal=dataclasses.replace(config.hal, kind="sim"))


def format_summary(result: dict[str, Any]) -> str:
    trials = result["trials"]
    ok = sum(1 for t in trials if t["success"])
    lines = [
        f"scenario {result['scenario']}: {ok}/{len(trials)} trials reached the goal "
        f"({100 * result['success_rate']:.0f} %), wall time {result['wall_time_s']:.1f} s"
    ]
    for t in trials:
        speed = t["sim_time_s"] / result["wall_time_s"] * len(trials) if result["wall_time_s"] > 0 else 0.0
        lines.append(
            f"  trial {t['trial']} (seed {t['seed']}): {t['outcome']}: {t['reason']}; "
            f"{t['sim_time_s']:.1f} s simulated (~{speed:.0f}x real time), {t['distance_mm']:.0f} mm, "
            f"min attached feet {t['min_attached_feet']}, interlock refusals {t['interlock_refusals']}"
        )
        for tr in t["transitions"]:
            extra = ""
            if "distance_mm" in tr:
                extra = f", {tr['distance_mm']:.0f} mm, {tr['energy_j']:.0f} J, COT {tr['cot']}"
            lines.append(
                f"    transition {tr['kind']} (OM {tr['om']}) {tr['start_s']:.1f}-{tr['end_s']:.1f} s: "
                f"{'ok' if tr['success'] else 'FAILED'}{extra}"
            )
        if t.get("failure"):
            lines.append(f"    failure: {t['failure']}")
        if t.get("no_foot_ticks"):
            first = t.get("first_no_foot") or {}
            n = t["no_foot_ticks"]
            lines.append(
                f"    no foot attached on {n} tick{'s' if n > 1 else ''}, the first at "
                f"{first.get('t_s', 0.0):.2f} s ({first.get('state') or 'state unknown'})"
            )
        loop = t["loop"]
        lines.append(
            f"    loop: {loop['ticks']} ticks, {loop['overruns']} overruns, "
            f"p99 lateness {loop['lateness']['p99_ms']:.2f} ms"
        )
    return "\n".join(lines)


def log() -> Any:
    return structlog.get_logger("avisd.sim")


def run_sync(config: Config, opts: SimOptions, **kw: Any) -> dict[str, Any]:
    return asyncio.run(run_trials(config, opts, **kw))
