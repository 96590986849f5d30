"""`avisd bench [--json] [--quick] [--config PATH]`: measure avisd's figures on this machine (avisd/bench.py).

Rules: imports avisd.bench (and so numpy, the controller, the sim) only when run, so `avisd run` never
pays for it; progress goes to stderr; with --json stdout carries exactly one JSON object. Exit 0 when
every measurement ran (the figures are reported, never judged here), 1 when one could not run.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("bench", help="measure step/tick times, loop lateness, sim speed, RSS, READY")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object")
    p.add_argument("--quick", action="store_true", help="short durations (tests): 3 s loop instead of 60 s")
    p.add_argument("--config", metavar="PATH", default=None, help="config file ([loop], [dynamixel], ...)")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    from avisd import bench, logs
    from avisd import config as configmod

    cfg = configmod.load(args.config) if args.config else configmod.Config()
    logs.configure("error", "json", stream=sys.stderr)
    try:
        result = bench.run_bench(
            cfg, bench.BenchOptions.make(args.quick), progress=lambda m: print(f"bench: {m}", file=sys.stderr)
        )
    except (RuntimeError, OSError) as exc:
        print(f"avisd bench: a measurement could not run: {exc}", file=sys.stderr)
        return 1
    if args.json:
        sys.stdout.write(json.dumps(result) + "\n")
    else:
        print(bench.format_table(result))
    return 0
