"""`avisd plot RUN [--out PNG]`: the paper's Fig. 10(b) (and a side view for simulated runs) from a recording.

Rules: reads the recording only; the figure is written with the Agg backend, so no display is needed.
Bad input or a missing matplotlib (the `plot` extra) is one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _ticks(text: str) -> list[int]:
    try:
        return [int(t) for t in text.replace(",", " ").split()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected tick numbers like 100,700,2500, got {text!r}") from None


def _range(text: str) -> tuple[int, int]:
    first, sep, last = text.partition(":")
    try:
        return (int(first) if first else 0, int(last) if last else 2**62) if sep else (int(first), 2**62)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected FIRST:LAST ticks, got {text!r}") from None


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "plot",
        help="draw a recorded run like the paper's Fig. 10(b)",
        description="Draw OM, SISN0..3 activity, M0..M5 commands and the magnets' gait diagram of a "
        "recording (avisd sim --record, or [telemetry] of the service) against ticks, with transitions "
        "marked; simulated runs also get a side view of the robot on the pipeline.",
    )
    p.add_argument("run", type=Path, metavar="RUN", help="recording (.npy) written by the telemetry recorder")
    p.add_argument(
        "--out", type=Path, default=None, metavar="PNG", help="output image (default: RUN with .png)"
    )
    p.add_argument(
        "--ticks",
        type=_ticks,
        default=None,
        metavar="T,T,...",
        help="ticks for the side view (default: start, each transition's start and end, end)",
    )
    p.add_argument(
        "--range",
        dest="tick_range",
        type=_range,
        default=None,
        metavar="FIRST:LAST",
        help="only draw these ticks",
    )
    p.add_argument(
        "--scenario",
        default=None,
        metavar="NAME|PATH",
        help="pipeline for the side view (default: the recording's metadata)",
    )
    p.add_argument("--title", default=None)
    p.add_argument("--dpi", type=int, default=110)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from avisd.plot import PlotUnavailable, plot_run

    out = args.out or args.run.with_suffix(".png")
    try:
        path = plot_run(
            args.run,
            out,
            ticks=args.ticks,
            scenario=args.scenario,
            tick_range=args.tick_range,
            title=args.title,
            dpi=args.dpi,
        )
    except PlotUnavailable as exc:
        print(f"avisd plot: {exc}", file=sys.stderr)
        return 2
    except (OSError, ValueError) as exc:
        print(f"avisd plot: {args.run}: {exc}", file=sys.stderr)
        return 2
    print(path)
    return 0
