"""`avisd calibrate mose ...`: fit the MoSe rule thresholds from labelled recordings (paper Fig. 4).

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
        "--source",
        choices=("auto", "trace", "raw"),
        default="auto",
        help="filtered IR from the controller trace, or filter the raw sensor columns here",
    )
    m.add_argument("--min-accuracy", type=float, default=0.98, help="held-out accuracy needed to write --out")
    m.add_argument("--force", action="store_true", help="write --out even below --min-accuracy")
    m.add_argument("--json", action="store_true", help="print the result as one JSON object")
    m.set_defaults(func=run_mose)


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
            specs, settings=base, skip_ticks=args.skip_ticks, block_ticks=args.block_ticks, source=args.source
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


def _as_json(result: Any, written: str | None, plotted: str | None, none_mm: float) -> dict[str, Any]:
    return {
        "test_accuracy": result.test_accuracy,
        "train_accuracy": result.train_accuracy,
        "n_test": result.n_test,
        "n_train": result.n_train,
        "windows": {str(k): [list(w) for w in box] for k, box in result.windows.items()},
        "confusion": {c: result.confusion[i].tolist() for i, c in enumerate(result.conditions)},
        "none_mm": none_mm,
        "written": written,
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
        print(f"\nwrote {written}  (include it from the config: its [controller] keys override the defaults)")
    else:
        print(f"\nnot written: held-out accuracy below {100 * bar:.1f} % (use --force to write anyway)")
    if plotted:
        print(f"plot: {plotted}")
