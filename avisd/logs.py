"""Logging for the daemon: structlog to stdout, JSON off a TTY and pretty on one.

Rules: a few rich events ("canonical log lines": mode changes, faults, commands, tick_stats), never one
per tick; configure once at start-up (`avisd run`, `avisd sim`); `avisd sim --json` sends logs to
stderr so stdout carries exactly one JSON object. Tests use structlog.testing.capture_logs().
The configuration is process-global (structlog's), so stdout/stderr are looked up at every write, never
bound at configure time: a stream replaced later (pytest's capture, a closed pipe) is never written to.
"""

from __future__ import annotations

import logging
import sys
from typing import Any, TextIO

import structlog

LEVELS = {"debug": logging.DEBUG, "info": logging.INFO, "warning": logging.WARNING, "error": logging.ERROR}


class StdStream:
    """File-like that writes to whatever sys.stdout or sys.stderr is at the time of the write."""

    def __init__(self, name: str) -> None:
        if name not in ("stdout", "stderr"):
            raise ValueError(f"stream must be stdout or stderr, got {name!r}")
        self.name = name

    def _target(self) -> TextIO:
        target: TextIO = getattr(sys, self.name)
        return target

    def write(self, text: str) -> int:
        return self._target().write(text)

    def flush(self) -> None:
        self._target().flush()

    def isatty(self) -> bool:
        return bool(self._target().isatty())


def configure(level: str = "info", fmt: str = "auto", stream: TextIO | StdStream | None = None) -> None:
    """Send structlog events to `stream` (stdout by default) at `level` and above."""
    out: Any
    if stream is None or stream is sys.stdout:
        out = StdStream("stdout")
    elif stream is sys.stderr:
        out = StdStream("stderr")
    else:
        out = stream
    if fmt == "auto":
        isatty = getattr(out, "isatty", None)
        fmt = "console" if callable(isatty) and isatty() else "json"
    renderer: structlog.typing.Processor
    if fmt == "json":
        renderer = structlog.processors.JSONRenderer()
    else:
        renderer = structlog.dev.ConsoleRenderer(colors=False)
    structlog.configure(
        processors=[
            structlog.contextvars.merge_contextvars,
            structlog.processors.add_log_level,
            structlog.processors.TimeStamper(fmt="iso", utc=True),
            structlog.processors.format_exc_info,
            renderer,
        ],
        wrapper_class=structlog.make_filtering_bound_logger(LEVELS.get(level, logging.INFO)),
        logger_factory=structlog.PrintLoggerFactory(file=out),
        cache_logger_on_first_use=False,
    )
