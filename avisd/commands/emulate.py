"""`avisd emulate dynamixel|sensorboard --link PATH`: run one device emulator standalone until killed.

Rules: the emulator lives in hal (avisd never imports a device library); the pty's slave path is
symlinked at PATH (replaced atomically, removed on exit) so a driver or the daemon can be pointed at
PATH like at a /dev/serial/by-id link. SIGINT/SIGTERM stop it cleanly (exit 0).
"""

from __future__ import annotations

import argparse
import signal
import threading
from typing import Any

from avisd import config


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("emulate", help="run a device emulator on a pty (servo bus or sensor board)")
    sub = p.add_subparsers(dest="device", metavar="DEVICE", required=True)
    dxl = sub.add_parser("dynamixel", help="six emulated X-series servos (ids and EEPROM from the config)")
    dxl.add_argument("--link", required=True, help="symlink to create for the pty, e.g. /tmp/avis-dxl")
    dxl.add_argument(
        "--config", default=None, help="config file for joints and [dynamixel] (default: defaults)"
    )
    dxl.add_argument("--no-fast-sync-read", action="store_true", help="behave like firmware without 0x8A")
    dxl.set_defaults(func=_dynamixel)
    sb = sub.add_parser("sensorboard", help="the Arduino sensor board streaming frames")
    sb.add_argument("--link", required=True, help="symlink to create for the pty, e.g. /tmp/avis-sensors")
    sb.add_argument("--rate-hz", type=float, default=100.0, help="frame rate (default %(default)s)")
    sb.set_defaults(func=_sensorboard)


class _StopOnSignal:
    """SIGINT/SIGTERM set an event; installed before the emulator announces itself."""

    def __init__(self) -> None:
        self.stop = threading.Event()
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _StopOnSignal:
        for s in (signal.SIGINT, signal.SIGTERM):
            self._old[s] = signal.signal(s, lambda signum, frame: self.stop.set())
        return self

    def wait(self) -> None:
        while not self.stop.wait(1.0):
            pass

    def __exit__(self, *exc: object) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


def _dynamixel(args: argparse.Namespace) -> int:
    from hal.sim.emulators.dynamixel import DynamixelEmulator

    cfg = config.load(args.config) if args.config else config.Config()
    servos = DynamixelEmulator.for_joints(cfg.joints, cfg.dynamixel)
    emu = DynamixelEmulator(servos, link=args.link, fast_sync_read_supported=not args.no_fast_sync_read)
    with _StopOnSignal() as stopper, emu:
        ids = ", ".join(str(i) for i in sorted(servos))
        print(f"dynamixel emulator: ids {ids} on {args.link} (Ctrl-C to stop)", flush=True)
        stopper.wait()
    return 0


def _sensorboard(args: argparse.Namespace) -> int:
    from hal.sim.emulators.sensorboard import SensorBoardEmulator

    with _StopOnSignal() as stopper, SensorBoardEmulator(link=args.link, rate_hz=args.rate_hz):
        print(f"sensor-board emulator: {args.rate_hz:g} Hz on {args.link} (Ctrl-C to stop)", flush=True)
        stopper.wait()
    return 0
