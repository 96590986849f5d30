"""`avisd sim [SCENARIO] [--bend-deg DEG] [--trials N] [--seed S] [--json] [--record PATH] [--realtime]
[--socket PATH] [--devices direct|emulated] [--plot PNG] [--view] [--snapshot-ticks T1,T2,...]`: the daemon
stack against the simulated world.

Rules: a bad scenario or config is one line on stderr and exit 2; exit 0 only if every trial reached the
goal, else 1. With --json stdout carries exactly one JSON object (the issue-3 schema) and logs go to
stderr. With no SCENARIO it runs the paper's Experiment 2 pipeline if it is shipped, else "straight".
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from avisd import config as configmod
from avisd import logs, simrun

DEFAULT_SCENARIO = "exp2-pipeline"
FALLBACK_SCENARIO = "straight"


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("sim", help="run the daemon against the simulated robot on a pipeline")
    p.add_argument("scenario", nargs="?", default=None, help="shipped scenario name or a scenario .toml path")
    p.add_argument(
        "--bend-deg",
        type=float,
        default=None,
        metavar="DEG",
        help="turn the scenario's one bevel to DEG (e.g. exp1-plus90 --bend-deg 95)",
    )
    p.add_argument("--trials", type=int, default=1, help="number of trials (default 1)")
    p.add_argument("--seed", type=int, default=0, help="base random seed (trial i draws from (seed, i))")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object")
    p.add_argument("--record", metavar="PATH", default=None, help="record every tick to PATH (.npy)")
    p.add_argument("--realtime", action="store_true", help="run at wall-clock 30 Hz instead of virtual time")
    p.add_argument(
        "--socket", metavar="PATH", default=None, help="serve the control socket; do not autostart"
    )
    p.add_argument(
        "--devices",
        choices=("direct", "emulated"),
        default="direct",
        help="direct: sim HAL; emulated: the real drivers over pty device emulators",
    )
    p.add_argument("--plot", metavar="PNG", default=None, help="draw the run's Fig. 10(b) panels to PNG")
    p.add_argument(
        "--view",
        action="store_true",
        help="open MuJoCo's viewer on the running simulation (needs a display; --realtime: real speed)",
    )
    p.add_argument(
        "--snapshot-ticks",
        metavar="T1,T2,...",
        type=_ticks,
        default=(),
        help="offscreen PNG side views at these loop ticks (headless: EGL, see README)",
    )
    p.add_argument(
        "--snapshot-dir", metavar="DIR", default="snapshots", help="where snapshots go (%(default)s)"
    )
    p.add_argument(
        "--snapshot-size", metavar="WxH", type=_size, default=(640, 480), help="snapshot pixels (640x480)"
    )
    p.add_argument("--config", metavar="PATH", default=None, help="config file ([sim], [controller], ...)")
    p.add_argument("--max-sim-s", type=float, default=None, help="stop each trial after this much sim time")
    p.add_argument(
        "--bus-thread",
        action="store_true",
        help="virtual time: servo-bus calls in the worker thread as on the robot (default: inline, faster)",
    )
    p.add_argument("--log-level", default="warning", choices=tuple(logs.LEVELS), help="log level (stderr)")
    p.set_defaults(func=_main)


def _ticks(text: str) -> tuple[int, ...]:
    try:
        ticks = tuple(sorted({int(t) for t in text.split(",") if t.strip()}))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected tick numbers like 100,900,2000, got {text!r}") from None
    if not ticks or ticks[0] < 0:
        raise argparse.ArgumentTypeError(f"expected tick numbers >= 0 like 100,900,2000, got {text!r}")
    return ticks


def _size(text: str) -> tuple[int, int]:
    w, _, h = text.lower().partition("x")
    try:
        size = (int(w), int(h))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT like 640x480, got {text!r}") from None
    if not (16 <= size[0] <= 1920 and 16 <= size[1] <= 1080):
        raise argparse.ArgumentTypeError(f"expected 16..1920 x 16..1080 pixels, got {text!r}")
    return size


def _scenario_name(arg: str | None) -> str:
    if arg is not None:
        return arg
    from hal.sim import shipped_scenarios

    return DEFAULT_SCENARIO if DEFAULT_SCENARIO in shipped_scenarios() else FALLBACK_SCENARIO


def _main(args: argparse.Namespace) -> int:
    if args.trials < 1:
        print(f"avisd sim: --trials must be >= 1, got {args.trials}", file=sys.stderr)
        return 2
    cfg = configmod.load(args.config) if args.config else configmod.Config()
    cfg = simrun.sim_config(cfg)
    logs.configure(args.log_level, "json" if args.json else "auto", stream=sys.stderr)
    try:
        from hal.sim import ScenarioError, load_scenario, with_bend
    except ImportError as exc:
        print(
            f'avisd sim: the simulation is not available ({exc}); pip install "avisd[sim]"', file=sys.stderr
        )
        return 2
    name = _scenario_name(args.scenario)
    try:
        scenario = load_scenario(name)
        if args.bend_deg is not None:
            scenario = with_bend(scenario, args.bend_deg)
    except ScenarioError as exc:
        print(f"avisd sim: {exc}", file=sys.stderr)
        return 2
    record = args.record
    tmpdir: tempfile.TemporaryDirectory[str] | None = None
    plot_fn = None
    if args.plot is not None:
        plot_fn = _plot_function()
        if plot_fn is None:
            print("avisd sim: --plot is not available yet (avisd.plot is missing)", file=sys.stderr)
            return 2
        if record is None:
            tmpdir = tempfile.TemporaryDirectory(prefix="avisd-sim-")
            record = str(Path(tmpdir.name) / "run.npy")
    if record is not None and not _module_exists("avisd.telemetry"):
        print("avisd sim: --record is not available yet (avisd.telemetry is missing)", file=sys.stderr)
        return 2
    builder = simrun.sim_hal if args.devices == "direct" else simrun.emulated_hal
    if args.devices == "emulated" and not args.realtime:
        # The emulators move bytes over ptys in threads at wall-clock speed; virtual time would outrun them.
        print("avisd sim: --devices emulated runs in real time (--realtime implied)", file=sys.stderr)
        args.realtime = True
    opts = simrun.SimOptions(
        scenario=scenario,
        scenario_name=getattr(scenario, "name", name),
        trials=args.trials,
        seed=args.seed,
        realtime=args.realtime,
        socket_path=args.socket,
        record=record,
        max_sim_s=args.max_sim_s,
        bus_thread=args.bus_thread,
        view=args.view,
        snapshot_ticks=args.snapshot_ticks,
        snapshot_dir=args.snapshot_dir,
        snapshot_size=args.snapshot_size,
    )
    try:
        result = asyncio.run(simrun.run_trials(cfg, opts, build_hal=builder))
    except (simrun.SimRunError, ScenarioError) as exc:
        print(f"avisd sim: {exc}", file=sys.stderr)
        return 2
    try:
        if plot_fn is not None and record is not None:
            for i in range(args.trials):
                out = simrun.record_path(args.plot, i, args.trials)
                plot_fn(simrun.record_path(record, i, args.trials), out, scenario=scenario)
    finally:
        if tmpdir is not None:
            tmpdir.cleanup()
    if args.json:
        for t in result["trials"]:
            t.pop("loop", None)
        sys.stdout.write(json.dumps(result) + "\n")
    else:
        print(simrun.format_summary(result))
        for t in result["trials"]:
            for path in t.get("snapshots", ()):
                print(f"snapshot: {path}")
    return 0 if all(t["success"] for t in result["trials"]) else 1


def _module_exists(name: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(name) is not None


def _plot_function() -> Any:
    if not _module_exists("avisd.plot"):
        return None
    from avisd import plot

    return getattr(plot, "plot_run", None)
