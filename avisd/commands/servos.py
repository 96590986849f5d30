"""`avisd servos check | provision`: compare the servos' EEPROM with the config; write it only when asked.

Rules: `check` only reads (exit 0 all match, 1 differences, 2 bad input, 3 servos missing or the port
cannot be opened). `provision` shows the plan and writes only after the operator types "yes" (or
`--yes`); it turns torque OFF on the servos it changes, so run it on the bench, never on a hanging
robot. Rebooting a servo is not here: it is a daemon command, only in HOLD (ServoBus.reboot). The
dynamixel SDK is used through hal only.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from avisd import config
from hal.errors import HalError


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("servos", help="check or provision the servos' EEPROM against the config")
    sub = p.add_subparsers(dest="servos_command", metavar="ACTION", required=True)
    check = sub.add_parser("check", help="read every servo's EEPROM and list what differs (read-only)")
    check.add_argument(
        "--config", default=config.DEFAULT_CONFIG_PATH, help="config file (default %(default)s)"
    )
    check.add_argument("--baud", type=int, default=None, help="talk at this baud instead of [dynamixel] baud")
    check.set_defaults(func=_check)
    prov = sub.add_parser("provision", help="write the EEPROM the config expects (asks first; torque OFF)")
    prov.add_argument(
        "--config", default=config.DEFAULT_CONFIG_PATH, help="config file (default %(default)s)"
    )
    prov.add_argument(
        "--from-baud",
        type=int,
        default=None,
        help="the servos' current baud (factory default 57600) if not [dynamixel] baud",
    )
    prov.add_argument("--yes", action="store_true", help="do not ask (scripts on the bench)")
    prov.set_defaults(func=_provision)


def _check(args: argparse.Namespace) -> int:
    from hal.dynamixel.provision import check_servos

    cfg = config.load(args.config)
    try:
        report = check_servos(cfg.dynamixel, cfg.joints, baud=args.baud)
    except HalError as exc:
        print(f"avisd servos check: {exc}", file=sys.stderr)
        return 3
    for line in report.lines():
        print(line)
    if report.missing or report.wrong_model:
        return 3
    if report.differences:
        print("run `avisd servos provision` to write these (turns torque off)")
        return 1
    print("all servos match the config")
    return 0


def _provision(args: argparse.Namespace) -> int:
    from hal.dynamixel.provision import provision_servos

    cfg = config.load(args.config)

    def confirm(plan: str) -> bool:
        print(plan)
        if args.yes:
            return True
        try:
            answer = input('Robot on the bench or supported? Type "yes" to write: ')
        except EOFError:
            return False
        return answer.strip() == "yes"

    try:
        report = provision_servos(cfg.dynamixel, cfg.joints, confirm=confirm, from_baud=args.from_baud)
    except HalError as exc:
        print(f"avisd servos provision: {exc}", file=sys.stderr)
        return 3
    for line in report.lines():
        print(line)
    if report.missing or report.wrong_model:
        return 3
    if report.differences:
        print("not written (not confirmed) or still different")
        return 1
    print("all servos match the config; torque is off on the provisioned servos until avisd adopts them")
    return 0
