"""`avisd run [--config PATH]`: the service. Wall clock, control socket, SIGTERM/SIGINT -> hold and exit 0.

Rules: the config is validated before anything is touched (exit 2 on a bad one); the control socket is
created before any device is opened; SIGTERM/SIGINT send STOPPING=1, hold, close the HAL without
releasing magnets or torque, and exit 0, every wait bounded so the whole stop takes under 5 s.
"""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

import structlog

from avisd import config, logs
from avisd.clock import WallClock
from avisd.control import ControlSocketError
from avisd.daemon import Daemon
from avisd.halfactory import HalFactoryError, build_hal
from avisd.loop import LoopClock
from avisd.records import TickRecord
from avisd.sdnotify import Notifier
from hal.errors import HalError
from hal.ports import Hal

CLOSE_BUDGET_S = 4.0  # systemd's stop timeout is longer; the issue asks for exit within 5 s


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("run", help="run the daemon (wall clock, control socket)")
    p.add_argument("--config", default=config.DEFAULT_CONFIG_PATH, help="config file (default %(default)s)")
    p.add_argument("--socket", default=None, help="control socket path (default: [control] socket_path)")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    cfg = config.load(args.config)
    logs.configure(cfg.logging.level, cfg.logging.format)
    try:
        return asyncio.run(
            run_daemon(cfg, socket_path=args.socket or cfg.control.socket_path, freeze_gc=True)
        )
    except (HalFactoryError, ControlSocketError, HalError) as exc:
        # Raised before the robot is held (socket, HAL factory, magnets not claimable): nothing to release.
        print(f"avisd: cannot start: {exc}", file=sys.stderr)
        return 1


async def run_daemon(
    cfg: config.Config,
    *,
    socket_path: str | None,
    hal: Hal | None = None,
    clock: LoopClock | None = None,
    notifier: Notifier | None = None,
    observers: Sequence[Callable[[TickRecord], None]] = (),
    freeze_gc: bool = False,
) -> int:
    """The service's life: open, tick until SIGTERM/SIGINT, close. hal/clock/notifier are for tests;
    the service passes freeze_gc=True (see Daemon)."""
    clock = WallClock() if clock is None else clock
    hal = build_hal(cfg, clock.now) if hal is None else hal
    all_observers = list(observers)
    recorder = _recorder(cfg)
    if recorder is not None:
        all_observers.append(recorder)
    daemon = Daemon(
        cfg,
        hal,
        clock,
        observers=all_observers,
        socket_path=socket_path,
        notifier=notifier,
        freeze_gc=freeze_gc,
    )
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, daemon.shutdown)
    try:
        await daemon.open()
        await daemon.run()
    finally:
        try:
            await asyncio.wait_for(daemon.close(), CLOSE_BUDGET_S)
        except TimeoutError:
            structlog.get_logger("avisd.run").error("close_timeout", budget_s=CLOSE_BUDGET_S)
        if recorder is not None:
            recorder.close()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.remove_signal_handler(sig)
    return 0


def _recorder(cfg: config.Config) -> Any:
    """The [telemetry] recorder when enabled (avisd/telemetry.py), else None."""
    from avisd.telemetry import Recorder

    return Recorder.from_settings(cfg.telemetry)
