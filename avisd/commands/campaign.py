"""`avisd campaign [--schedules N] [--seed S] [--ticks T] [--world W] [--json]`: the fault campaign.

Rules: imports avisd.campaign only when run; logs from the daemons under test are captured (they are
checked, not printed); one line per schedule on stderr as it finishes; with --json stdout carries exactly
one JSON object (the report with every schedule). Exit 0 when there were no crashes and no invariant
violations, 1 otherwise; the same seed gives the same schedules.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
from typing import Any


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("campaign", help="seeded fault campaign: faults injected, invariants checked")
    p.add_argument("--schedules", type=int, default=50, help="number of schedules (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="campaign seed (default %(default)s)")
    p.add_argument("--ticks", type=int, default=90, help="ticks per schedule at 30 Hz (default %(default)s)")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object")
    p.add_argument(
        "--world",
        choices=("standalone", "sim"),
        default="standalone",
        help="standalone: the emulators' own plant; sim: emulators backed by the MuJoCo world",
    )
    p.add_argument("--config", metavar="PATH", default=None, help="config file ([loop], [dynamixel], ...)")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    from avisd import campaign, logs
    from avisd import config as configmod

    if args.schedules < 1 or args.ticks < 40:
        print("avisd campaign: --schedules must be >= 1 and --ticks >= 40", file=sys.stderr)
        return 2
    cfg = configmod.load(args.config) if args.config else configmod.Config()
    logs.configure("error", "json", stream=sys.stderr)

    def progress(r: campaign.ScheduleResult) -> None:
        kinds = ", ".join(f.kind for f in r.schedule.faults)
        bad = f", {len(r.violations)} VIOLATIONS" if r.violations else ""
        print(
            f"campaign: schedule {r.schedule.index}: {kinds}: fault_tick {r.fault_tick}{bad}", file=sys.stderr
        )

    report = asyncio.run(
        campaign.run_campaign(
            args.schedules, args.seed, cfg, ticks=args.ticks, on_result=progress, world=args.world
        )
    )
    if args.json:
        sys.stdout.write(campaign.report_json(report) + "\n")
    else:
        print(campaign.format_report(report))
    s = report.summary()
    return 0 if s["crashes"] == 0 and s["invariant_violations"] == 0 else 1
