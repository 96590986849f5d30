"""`avisd calibrate mose ...`: fit the MoSe rule thresholds from labelled recordings (paper Fig. 4).

`avisd calibrate mose-record DIR`: the labelled recordings for it, from the simulation, placed where the
configured design ([controller] windows, by key: SIM_ZONES) wants each transition decided.

Rules: inputs are CONDITION=PATH (a recording, or a directory of them) or a directory holding one
sub-directory per condition; prints held-out accuracy and the confusion between conditions; writes the
calibration TOML only when the held-out accuracy reaches --min-accuracy (or with --force). Exit codes:
0 written, 1 held-out accuracy below the bar, 2 bad input (one line on stderr) or no matplotlib for --plot.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

CONDITION_HELP = "normal, obstacle (flange), plus45 (+45), plus90 (+90), plus135 (+135), minus45 (-45)"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("calibrate", help="calibrate from recordings (mose: the MoSe thresholds)")
    sub = p.add_subparsers(dest="what", required=True, metavar="WHAT")
    m = sub.add_parser(
        "mose",
        help="fit the MoSe rule thresholds from labelled IR recordings",
        description=textwrap.fill(
            "Fit the [controller] omK_irS_{min,max}_mm windows from recordings labelled by pipe condition "
            f"({CONDITION_HELP}); one recording per condition at least. Print the held-out accuracy and "
            "the confusion, draw the Fig. 4(a) scatter (--plot), write the calibration TOML.",
            78,
        ),
        epilog="examples:\n"
        "  avisd calibrate mose normal=rec/normal.npy flange=rec/flange.npy +45=rec/p45.npy ... \\\n"
        "      --out mose.toml --plot mose.png\n"
        "  avisd calibrate mose rec/      # rec/normal/*.npy, rec/plus45/*.npy, ...",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    m.add_argument(
        "inputs",
        nargs="+",
        metavar="CONDITION=PATH|DIR",
        help="a labelled recording or directory of recordings, or a directory of <condition>/ dirs",
    )
    m.add_argument(
        "--out",
        type=Path,
        default=Path("mose-calibration.toml"),
        metavar="TOML",
        help="calibration file to write (default: %(default)s); include it from the config",
    )
    m.add_argument("--plot", type=Path, default=None, metavar="PNG", help="draw the Fig. 4(a) scatter here")
    m.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="TOML",
        help="base configuration (filter gain, none value, windows of OMs without data)",
    )
    m.add_argument(
        "--skip-ticks",
        type=int,
        default=30,
        help="ticks dropped at the start of each recording "
        "while the low-pass filter settles (default: %(default)s)",
    )
    m.add_argument(
        "--block-ticks",
        type=int,
        default=30,
        help="the held-out split moves whole blocks of this many consecutive ticks (default: %(default)s)",
    )
    m.add_argument("--test-fraction", type=float, default=0.3, help="held-out share (default: %(default)s)")
    m.add_argument("--seed", type=int, default=0, help="seed of the held-out split (default: %(default)s)")
    m.add_argument(
        "--trim",
        type=float,
        default=0.0,
        help="ignore this fraction of each condition's extreme samples per side (default: 0)",
    )
    m.add_argument(
        "--margin-mm",
        type=float,
        default=math.inf,
        help="a window ends at most this far beyond the data of its condition (default: to the middle "
        "of the gap to the next condition, or the range limit: 'don't care')",
    )
    m.add_argument(
        "--edge-quantile",
        type=float,
        default=0.01,
        help="a condition's edge, for placing a bound in the gap, is this quantile of its samples "
        "(robust to IR dropout tails; default: %(default)s)",
    )
    m.add_argument(
        "--dropout-tail-mm",
        type=float,
        default=2.0,
        metavar="MM",
        help="samples an IR dropout still lifts by more than this are left out of the fit, not of the "
        "held-out score (default: %(default)s; inf: use every sample)",
    )
    m.add_argument(
        "--source",
        choices=("auto", "trace", "raw"),
        default="auto",
        help="filtered IR from the controller trace, or filter the raw sensor columns here",
    )
    m.add_argument("--min-accuracy", type=float, default=0.98, help="held-out accuracy needed to write --out")
    m.add_argument("--force", action="store_true", help="write --out even below --min-accuracy")
    m.add_argument("--json", action="store_true", help="print the result as one JSON object")
    m.set_defaults(func=run_mose)

    r = sub.add_parser(
        "mose-record",
        help="record labelled MoSe data in the simulation (robot placed and held before each feature)",
        description=textwrap.fill(
            "Record the labelled recordings `avisd calibrate mose` needs, in the simulation: for each "
            "condition the robot is placed (and held, controller off) where it reads inside the "
            "condition's window of the configured MoSe design ([controller], e.g. OM 5's IR0 window for "
            "the flange; found by a scan), labelled with the condition, and on its approach beyond a "
            "guard band (labelled normal), plus positions on a straight pipe. Writes DIR/<condition>/*.npy.",
            78,
        ),
    )
    r.add_argument("outdir", type=Path, metavar="DIR")
    r.add_argument("--config", type=Path, default=None, metavar="TOML", help="config ([sim], [joints], ...)")
    r.add_argument(
        "--conditions",
        default=",".join(["normal", *SIM_ZONES]),
        help="comma-separated conditions to record (default: all: %(default)s)",
    )
    r.add_argument("--ticks", type=int, default=60, help="ticks held per placement (default: %(default)s)")
    r.add_argument("--seed", type=int, default=0, help="base seed of the sensor noise (default: %(default)s)")
    r.add_argument(
        "--log-level",
        choices=("debug", "info", "warning", "error"),
        default="warning",
        help="daemon log level on stderr while recording (default: %(default)s)",
    )
    r.set_defaults(func=run_mose_record)


def run_mose(args: argparse.Namespace) -> int:
    from avisd import calibrate as cal
    from controller.settings import ControllerSettings

    base = ControllerSettings()
    if args.config is not None:
        from avisd.config import ConfigError, load

        try:
            base = load(args.config).controller
        except ConfigError as exc:
            print(f"avisd calibrate: {exc}", file=sys.stderr)
            return 2
    try:
        specs = cal.labelled_specs(args.inputs)
        samples = cal.load_samples(
            specs,
            settings=base,
            skip_ticks=args.skip_ticks,
            block_ticks=args.block_ticks,
            source=args.source,
            tail_mm=args.dropout_tail_mm,
        )
        result = cal.calibrate(
            samples,
            base=base,
            test_fraction=args.test_fraction,
            seed=args.seed,
            trim=args.trim,
            margin_mm=args.margin_mm,
            edge_quantile=args.edge_quantile,
            sources=[f"{c}={p}" for c, p in specs],
        )
    except (OSError, ValueError, KeyError) as exc:
        print(f"avisd calibrate: {exc}", file=sys.stderr)
        return 2

    ok = result.test_accuracy >= args.min_accuracy
    written = None
    if ok or args.force:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(cal.calibration_toml(result))
        written = str(args.out)
    plotted = None
    if args.plot is not None:
        from avisd.plot import PlotUnavailable, plot_mose_scatter

        try:
            plotted = str(plot_mose_scatter(samples, result.windows, args.plot, none_mm=base.mose_none_mm))
        except PlotUnavailable as exc:
            print(f"avisd calibrate: {exc}", file=sys.stderr)
            return 2

    if args.json:
        print(json.dumps(_as_json(result, written, plotted, base.mose_none_mm)))
    else:
        _print_report(result, base.mose_none_mm, written, plotted, args.min_accuracy)
    return 0 if ok else 1


def include_hint(written: str) -> str:
    """How to make the daemon use a written calibration (the config's top-level `include`)."""
    line = f"include = [{json.dumps(str(Path(written).resolve()))}]"
    return (
        "to run with it, put this line at the top of the config, above any [table] (a path relative to\n"
        "the config file works too; the config's own [controller] keys still win over the file's):\n"
        f"  {line}\n"
        "then check it: avisd config check CONFIG"
    )


def _as_json(result: Any, written: str | None, plotted: str | None, none_mm: float) -> dict[str, Any]:
    return {
        "test_accuracy": result.test_accuracy,
        "test_accuracy_clean": None if math.isnan(result.test_accuracy_clean) else result.test_accuracy_clean,
        "n_test_tail": result.n_test_tail,
        "train_accuracy": result.train_accuracy,
        "n_test": result.n_test,
        "n_train": result.n_train,
        "windows": {str(k): [list(w) for w in box] for k, box in result.windows.items()},
        "confusion": {c: result.confusion[i].tolist() for i, c in enumerate(result.conditions)},
        "none_mm": none_mm,
        "written": written,
        "include": f"include = [{json.dumps(str(Path(written).resolve()))}]" if written else None,
        "plot": plotted,
    }


def _print_report(result: Any, none_mm: float, written: str | None, plotted: str | None, bar: float) -> None:
    from avisd.calibrate import CONDITIONS, OMS, describe_window

    print(
        f"samples: {result.n_train} train, {result.n_test} held out; "
        f"conditions: {', '.join(result.conditions)}"
    )
    print(
        f"held-out accuracy {100 * result.test_accuracy:.2f} %  (train {100 * result.train_accuracy:.2f} %)"
    )
    if result.n_test_tail:
        print(
            f"  {result.n_test_tail} held-out samples are IR dropout tails (left out of the fit, counted "
            f"here); without them {100 * result.test_accuracy_clean:.2f} %"
        )
    print("\nrule table (filtered IR in mm, first match wins, no match = OM 1):")
    print(f"  {'OM':<4}{'ir0':<22}{'ir1':<22}{'ir2':<22}")
    s = result.settings
    for k in OMS:
        cells = [
            describe_window(getattr(s, f"om{k}_ir{i}_min_mm"), getattr(s, f"om{k}_ir{i}_max_mm"), none_mm)
            for i in range(3)
        ]
        note = "" if k in result.windows else "  (no data: kept)"
        print(f"  {k:<4}{cells[0]:<22}{cells[1]:<22}{cells[2]:<22}{note}")
    print("\nconfusion on held-out samples (rows: condition -> expected OM; columns: OM chosen):")
    print(f"  {'condition':<12}{'exp':>4}  " + "".join(f"{'OM' + str(k):>7}" for k in range(1, 6)))
    for i, c in enumerate(result.conditions):
        row = "".join(f"{v:>7d}" for v in result.confusion[i])
        print(f"  {c:<12}{CONDITIONS[c]:>4}  {row}")
    if written:
        print(f"\nwrote {written}\n{include_hint(written)}")
    else:
        print(f"\nnot written: held-out accuracy below {100 * bar:.1f} % (use --force to write anyway)")
    if plotted:
        print(f"plot: {plotted}")


# Where the simulation labels each condition. The zone is not a distance of our own: it is where the
# SHIPPED design (the base config's [controller], by key) wants the transition decided, as a filtered-IR
# window on the channel(s) that say where the robot is; the recorder finds the front-foot distances before
# the scenario's feature where a held robot reads inside it (a scan, then bisection of both edges), so the
# zones follow the design when its windows move. What the fit then learns are the other channels' bounds
# (what tells the conditions apart) and how far each window may reach.
# - flange: OM 5's IR0 window (21..40 mm), where the rule ARMS OM 5 (the arm latch; LoCo then backs off
#   until IR0 reads mose_backoff_mm, where SISN3 starts, and mose_near_mm slows LoCo so a stance falls in
#   the window). So the zone is the arming window, not where SISN3 starts (the old zone, from before the
#   latch). The approach, the back-off stretch included, is labelled normal: that pins the window's top
#   near the design's 40 mm from the flange's own data, short of where a +45 bevel reads like a flange
#   (IR0 ~50 mm on; arming on a bevel there would start SISN3 on it). Nearer than the window's floor the
#   flange face cuts the down ray (IR2 reads like a bevel): never recorded.
# - +45: the same IR0 window. The slow-down puts a stance there, and IR2 (below the pipe reading on a
#   bevel, on it at a flange) is what must tell the two apart at that stance. Its approach is labelled
#   from 5 mm beyond: those readings are the ones OM 5 must not take.
# - +90: OM 2's IR0 window. +135: OM 2's IR0 and IR1 windows (IR1 reads ~0.7 x IR0 there, so a wall seen
#   that near is below the IR1 floor that keeps a flange's rim out of OM 2).
# - -45: IR2 at or above OM 4's floor (the down ray passes the elbow's crown; IR0 sees nothing).
# A zone is cut to SIM_ZONE_DEPTH_MM from its far edge. The approach, labelled normal (it must not trigger
# a transition), starts guard_mm beyond the far edge, or where `approach_from` reads, and is sampled
# at SIM_APPROACH_MM from there.
@dataclass(frozen=True)
class SimZone:
    scenario: str
    # (IR channel, settings key of the lower bound, settings key of the upper bound) on filtered IR in mm
    bounds: tuple[tuple[int, str, str], ...]
    # (IR channel, settings key): the approach starts where that channel reads at least this, if farther
    approach_from: tuple[int, str] | None = None
    guard_mm: float = 5.0  # the approach starts at least this far beyond the zone's far edge

    def windows(self, settings: Any) -> tuple[tuple[int, float, float], ...]:
        return tuple(
            (ch, float(getattr(settings, lo)), float(getattr(settings, hi))) for ch, lo, hi in self.bounds
        )


SIM_ZONES: dict[str, SimZone] = {
    "obstacle": SimZone("exp1-flange", ((0, "om5_ir0_min_mm", "om5_ir0_max_mm"),)),
    "plus45": SimZone("exp1-plus45", ((0, "om5_ir0_min_mm", "om5_ir0_max_mm"),)),
    "plus90": SimZone("exp1-plus90", ((0, "om2_ir0_min_mm", "om2_ir0_max_mm"),), guard_mm=20.0),
    "plus135": SimZone(
        "exp1-plus135",
        ((0, "om2_ir0_min_mm", "om2_ir0_max_mm"), (1, "om2_ir1_min_mm", "om2_ir1_max_mm")),
        guard_mm=20.0,
    ),
    "minus45": SimZone("exp1-minus45", ((2, "om4_ir2_min_mm", "om4_ir2_max_mm"),)),
}
# The guard: the approach is labelled not nearer than 5 mm beyond a zone, because held placements read ~1 mm
# apart from one noise seed to the next, so sharper labels only teach noise. 10 mm for +90 and +135: their
# zones end at the top of OM 2's IR0 window, where an IR0 dropout (raw 0 = 400 mm) lifts the filtered IR0
# ~35 mm, above the window for ~15 ticks, and a 5 mm guard left those ticks in the approach's range.
# Approach placements, mm beyond the approach's start: dense first, because the held-out split moves whole
# placements and a gap it leaves in the training share would let a window reach into the approach.
SIM_APPROACH_MM: tuple[float, ...] = (
    *(1.5 * i for i in range(8)),  # 0..10.5 mm
    *(13, 16, 20, 25, 30, 35, 45, 55, 70, 85, 115, 145),
)
SIM_STRAIGHT_AT_MM: tuple[float, ...] = (200.0, 600.0, 1000.0, 1400.0)  # hind foot on "straight"
SIM_ZONE_POSITIONS = 21
SIM_ZONE_DEPTH_MM = 40.0  # a zone reaches at most this far nearer than its far edge
SIM_SCAN_MM: tuple[float, float, float] = (0.0, 700.0, 5.0)  # front-foot distances scanned: from, to, step


def run_mose_record(args: argparse.Namespace) -> int:
    from avisd import logs
    from avisd.config import ConfigError, load
    from hal.sim.scenario import ScenarioError

    logs.configure(level=args.log_level, stream=sys.stderr)  # one daemon per placement: keep stdout for us
    try:
        conditions = [c.strip() for c in args.conditions.split(",") if c.strip()]
        from avisd.calibrate import canonical_condition

        conditions = [canonical_condition(c) for c in conditions]
        cfg = load(args.config) if args.config is not None else None
        written = record_sim_conditions(
            args.outdir, conditions=conditions, config=cfg, ticks=args.ticks, seed=args.seed, progress=print
        )
    except (ConfigError, ScenarioError, ValueError, OSError) as exc:
        print(f"avisd calibrate: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {len(written)} recordings under {args.outdir}; next: avisd calibrate mose {args.outdir}")
    return 0


def record_sim_conditions(
    outdir: Path,
    *,
    conditions: Sequence[str],
    config: Any = None,
    ticks: int = 60,
    seed: int = 0,
    zone_positions: int = SIM_ZONE_POSITIONS,
    approach_mm: Sequence[float] = SIM_APPROACH_MM,
    straight_at_mm: Sequence[float] = SIM_STRAIGHT_AT_MM,
    scan_mm: tuple[float, float, float] = SIM_SCAN_MM,
    progress: Callable[[str], None] | None = None,
) -> list[Path]:
    """Static labelled recordings in the simulation (see `mose-record`); returns the files written."""
    import asyncio

    return asyncio.run(
        _record_all(
            outdir,
            conditions,
            config,
            ticks,
            seed,
            zone_positions,
            approach_mm,
            straight_at_mm,
            scan_mm,
            progress,
        )
    )


async def find_zone_mm(
    cfg: Any,
    sc: Any,
    zone: SimZone,
    *,
    feature_mm: float,
    span_mm: float,
    scan_mm: tuple[float, float, float],
    ticks: int = 60,
) -> tuple[float, float, float]:
    """(near, far, approach) front-foot distances before the feature, mm: where a held robot reads inside
    the zone, and where its approach starts.

    The first run of matching placements on the scan grid (nearest the feature), both edges bisected to
    0.5 mm, cut to SIM_ZONE_DEPTH_MM from the far edge. A placement where the robot does not fit is no match.
    The approach starts the zone's guard_mm beyond the far edge, or (`approach_from`) where the scan beyond it
    first reads at least the key's value (bisected), if that is farther.
    """
    windows = zone.windows(cfg.controller)
    none_mm = cfg.controller.mose_none_mm
    cache: dict[float, list[float] | None] = {}

    async def reading(d_mm: float) -> list[float] | None:
        if d_mm not in cache:
            cache[d_mm] = await _probe_ir_mm(cfg, sc, feature_mm - d_mm - span_mm, none_mm, ticks)
        return cache[d_mm]

    async def inside(d_mm: float) -> bool:
        ir = await reading(d_mm)
        return ir is not None and all(lo <= ir[ch] <= hi for ch, lo, hi in windows)

    async def edge(out_mm: float, in_mm: float, test: Callable[[float], Any] = inside) -> float:
        while abs(out_mm - in_mm) > 0.5:  # bisect between a miss and a match
            mid = 0.5 * (out_mm + in_mm)
            out_mm, in_mm = (out_mm, mid) if await test(mid) else (mid, in_mm)
        return in_mm

    d0, d1, step = scan_mm
    grid = [d0 + i * step for i in range(int((d1 - d0) / step) + 1)]
    first = None
    for i, d in enumerate(grid):
        if await inside(d):
            first = i
            break
    if first is None:
        shown = ", ".join(f"IR{ch} {lo:g}..{hi:g} mm" for ch, lo, hi in windows)
        raise ValueError(
            f"{sc.name}: no placement {d0:g}..{d1:g} mm before the feature reads {shown} (the zone of {zone})"
        )
    last = first
    while last + 1 < len(grid) and await inside(grid[last + 1]):
        last += 1
    far = await edge(grid[last + 1], grid[last]) if last + 1 < len(grid) else grid[last]
    near = await edge(grid[first - 1], grid[first]) if first > 0 else grid[first]
    approach = far + zone.guard_mm
    if zone.approach_from is not None:
        ch, key = zone.approach_from
        start_mm = float(getattr(cfg.controller, key))

        async def beyond(d_mm: float) -> bool:
            ir = await reading(d_mm)
            return ir is not None and ir[ch] >= start_mm

        prev = far
        for d in (g for g in grid if g > far):
            if await beyond(d):
                approach = max(approach, await edge(prev, d, beyond))
                break
            prev = d
    return max(near, far - SIM_ZONE_DEPTH_MM), far, approach


async def _record_all(
    outdir: Path,
    conditions: Sequence[str],
    config: Any,
    ticks: int,
    seed: int,
    zone_positions: int,
    approach_mm: Sequence[float],
    straight_at_mm: Sequence[float],
    scan_mm: tuple[float, float, float],
    progress: Callable[[str], None] | None,
) -> list[Path]:
    import dataclasses

    import numpy as np

    from avisd.config import Config
    from hal.sim.scenario import ScenarioError, load_scenario

    cfg = config if config is not None else Config()
    plan: list[tuple[str, Any, float, str]] = []  # (label, scenario, hind foot at_mm, file stem)
    for cond in conditions:
        if cond == "normal":
            sc = _fixed_start(load_scenario("straight"))
            plan += [("normal", sc, at, f"straight-{at:.0f}mm") for at in straight_at_mm]
            continue
        zone = SIM_ZONES[cond]
        sc = _fixed_start(load_scenario(zone.scenario))
        feature_mm = sc.flanges[0].at_mm if sc.flanges else sc.segments[0].length_mm
        span_mm = await _foot_span_mm(cfg, sc)
        z0, z1, a0 = await find_zone_mm(
            cfg, sc, zone, feature_mm=feature_mm, span_mm=span_mm, scan_mm=scan_mm, ticks=ticks
        )
        if progress is not None:
            shown = ", ".join(f"IR{ch} {lo:g}..{hi:g}" for ch, lo, hi in zone.windows(cfg.controller))
            progress(
                f"  {cond}: {shown} mm reads at front foot {z0:.1f}..{z1:.1f} mm before the feature;"
                f" approach (normal) from {a0:.1f} mm"
            )
        for d in np.linspace(z0, z1, max(1, zone_positions)).tolist():
            plan.append((cond, sc, feature_mm - d - span_mm, f"{zone.scenario}-{d:.1f}mm"))
        for e in approach_mm:
            plan.append(("normal", sc, feature_mm - (a0 + e) - span_mm, f"{zone.scenario}-{a0 + e:.1f}mm"))
    written: list[Path] = []
    skipped = 0
    for k, (label, sc, at_mm, stem) in enumerate(plan):
        out = outdir / label / f"{stem}.npy"
        out.parent.mkdir(parents=True, exist_ok=True)
        try:
            await _record_held(cfg, dataclasses.replace(sc, start_mm=at_mm), out, seed + k, ticks)
        except ScenarioError:
            skipped += 1  # the robot cannot stand there (e.g. inside the flange): not a condition sample
            continue
        written.append(out)
        if progress is not None and (k + 1) % 20 == 0:
            progress(f"  {k + 1}/{len(plan)} placements recorded")
    if progress is not None and skipped:
        progress(f"  {skipped} placements skipped: the robot does not fit there")
    return written


async def _probe_ir_mm(cfg: Any, sc: Any, at_mm: float, none_mm: float, ticks: int) -> list[float] | None:
    """Median IR0..IR2 (raw 0 = none_mm) of a robot held at hind foot `at_mm` for `ticks` ticks, over their
    second half (the held robot still settles at first, and the fit skips those ticks too); None where the
    robot does not fit."""
    import dataclasses

    import numpy as np

    from avisd.clock import VirtualClock
    from avisd.daemon import Daemon
    from avisd.records import TickRecord
    from avisd.simrun import sim_hal
    from hal.sim.scenario import ScenarioError

    rows: list[tuple[float, ...]] = []

    def keep(rec: TickRecord) -> None:
        if rec.sensors is not None:
            rows.append(tuple(rec.sensors.ir_mm[:3]))

    clock = VirtualClock()
    try:
        hal = sim_hal(cfg, clock.now, dataclasses.replace(sc, start_mm=at_mm), 0, 0)
    except ScenarioError:
        return None
    daemon = Daemon(cfg, hal, clock, observers=(keep,), autostart=False)
    try:
        await daemon.open()
        await daemon.run(max_ticks=ticks)
    finally:
        await daemon.close()
    if not rows:
        return None
    raw = np.asarray(rows[len(rows) // 2 :], dtype=np.float64)
    return np.median(np.where(raw > 0.0, np.minimum(raw, none_mm), none_mm), axis=0).tolist()


def _fixed_start(sc: Any) -> Any:
    """The scenario with the placement fixed: no random start offset, and the magnet force and friction
    not drawn per seed either (they change how the held robot settles, and so its readings, by up to ~5 mm
    on the +135 bevel, and the zone found by the scan must be where the recordings stand). The IR noise
    and dropouts stay random per seed."""
    import dataclasses

    fixed = dataclasses.replace(
        sc.randomize, start_mm=0.0, magnet_force_scale=(1.0, 1.0), friction_scale=(1.0, 1.0)
    )
    return dataclasses.replace(sc, randomize=fixed)


async def _foot_span_mm(cfg: Any, sc: Any) -> float:
    """Front minus hind foot position along the pipe in the home posture (placed at the scenario's start)."""
    from avisd.simrun import sim_hal

    hal = sim_hal(cfg, lambda: 0.0, sc, 0, 0)
    front_mm, hind_mm = hal.world.feet_s_mm()  # type: ignore[attr-defined]
    return float(front_mm - hind_mm)


async def _record_held(cfg: Any, sc: Any, out: Path, seed: int, ticks: int) -> None:
    """Place the robot, hold it (controller off), record `ticks` ticks of raw sensors."""
    from avisd.clock import VirtualClock
    from avisd.daemon import Daemon
    from avisd.simrun import sim_hal
    from avisd.telemetry import Recorder

    clock = VirtualClock()
    hal = sim_hal(cfg, clock.now, sc, seed, 0)
    rec = Recorder(
        out,
        meta={"scenario": sc.name, "start_mm": sc.start_mm, "seed": seed, "held": True},
        on_full="flush",
        start=False,
    )
    daemon = Daemon(cfg, hal, clock, observers=(rec,), autostart=False)
    try:
        await daemon.open()
        await daemon.run(max_ticks=ticks)
    finally:
        await daemon.close()
        rec.close()
