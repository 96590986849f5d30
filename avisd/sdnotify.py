"""sd_notify(3) for avisd with the standard library only: READY, STATUS, STOPPING, WATCHDOG.

Rules (hardware.md 5.1, 5.2):
- One AF_UNIX/SOCK_DGRAM datagram per call to $NOTIFY_SOCKET; a leading '@' names the abstract
  namespace ('@' becomes NUL). The payload is newline-separated KEY=VALUE lines.
- Without NOTIFY_SOCKET (not started by systemd, tests, `avisd sim`) every call returns False and
  does nothing. A failed send returns False and never raises: systemd going away must not crash the
  daemon, because a process death releases the magnet GPIO lines.
- WATCHDOG=1 only when the unit asked for a watchdog: WATCHDOG_USEC set and > 0, and WATCHDOG_PID
  (if set) is our pid. The unit ships without WatchdogSec (see systemd/avisd.service), so by default
  the daemon never pings. Ping at least every interval_s / 2.
- Values are one line each: newlines in a value are replaced by spaces (STATUS is one line).
- The non-blocking send never waits on a full systemd queue; it drops the message and says so.
"""

from __future__ import annotations

import os
import re
import socket
from collections.abc import Mapping
from types import TracebackType

_KEY_RE = re.compile(r"^[A-Z][A-Z0-9_]*$")


def socket_address(value: str) -> str | bytes:
    """The sendto() address for a NOTIFY_SOCKET value ('@name' is abstract: b'\\0name')."""
    if value.startswith("@"):
        return b"\0" + value[1:].encode()
    return value


def format_payload(fields: Mapping[str, object]) -> bytes:
    """KEY=VALUE lines; bools become 1/0, newlines in values become spaces. Raises ValueError on a bad key."""
    lines = []
    for key, value in fields.items():
        if not _KEY_RE.match(key):
            raise ValueError(f"sd_notify key must be upper-case KEY, got {key!r}")
        text = ("1" if value else "0") if isinstance(value, bool) else str(value)
        text = text.replace("\r", " ").replace("\n", " ")
        lines.append(f"{key}={text}")
    return "\n".join(lines).encode()


def watchdog_interval_s(environ: Mapping[str, str], pid: int) -> float | None:
    """The unit's WatchdogSec in seconds if the watchdog is meant for `pid`, else None."""
    raw_usec = environ.get("WATCHDOG_USEC", "")
    try:
        usec = int(raw_usec)
    except ValueError:
        return None
    if usec <= 0:
        return None
    raw_pid = environ.get("WATCHDOG_PID", "")
    if raw_pid:
        try:
            if int(raw_pid) != pid:
                return None
        except ValueError:
            return None
    return usec / 1_000_000


class Notifier:
    """What the daemon holds: one datagram socket to systemd, opened on first use.

    `environ` defaults to os.environ (read once, at construction); tests pass their own mapping.
    """

    def __init__(self, environ: Mapping[str, str] | None = None, *, pid: int | None = None) -> None:
        env = os.environ if environ is None else environ
        self._address: str | bytes | None = None
        raw = env.get("NOTIFY_SOCKET", "")
        if raw and (raw.startswith("@") or raw.startswith("/")):
            self._address = socket_address(raw)
        self._pid = os.getpid() if pid is None else pid
        self._watchdog_interval_s = watchdog_interval_s(env, self._pid)
        self._sock: socket.socket | None = None
        self.sent = 0
        self.failed = 0
        self.last_error: str | None = None

    @property
    def enabled(self) -> bool:
        """True when NOTIFY_SOCKET was set (we run under systemd with Type=notify)."""
        return self._address is not None

    def watchdog_enabled(self) -> float | None:
        """WatchdogSec in seconds if the unit asked for a watchdog for this process, else None."""
        return self._watchdog_interval_s

    def notify(self, **fields: object) -> bool:
        """Send one datagram with `fields` as KEY=VALUE lines; False if disabled or the send failed."""
        if self._address is None or not fields:
            return False
        payload = format_payload(fields)
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
                self._sock.setblocking(False)
            self._sock.sendto(payload, self._address)
        except OSError as exc:
            self.failed += 1
            self.last_error = f"{type(exc).__name__}: {exc}"
            return False
        self.sent += 1
        return True

    def ready(self, status: str | None = None) -> bool:
        """READY=1 (with STATUS= in the same datagram): the HAL is open and the robot is held."""
        if status is None:
            return self.notify(READY=1)
        return self.notify(READY=1, STATUS=status)

    def status(self, text: str) -> bool:
        """STATUS=<one line>, shown by `systemctl status avisd`."""
        return self.notify(STATUS=text)

    def stopping(self, status: str | None = None) -> bool:
        """STOPPING=1: shutdown has begun (the daemon holds, then closes the HAL)."""
        if status is None:
            return self.notify(STOPPING=1)
        return self.notify(STOPPING=1, STATUS=status)

    def watchdog(self) -> bool:
        """WATCHDOG=1, only if the unit asked for a watchdog; call it from healthy ticks only."""
        if self._watchdog_interval_s is None:
            return False
        return self.notify(WATCHDOG=1)

    def extend_timeout(self, seconds: float) -> bool:
        """EXTEND_TIMEOUT_USEC=: ask systemd for more start or stop time."""
        return self.notify(EXTEND_TIMEOUT_USEC=max(0, int(seconds * 1_000_000)))

    def stats(self) -> dict[str, object]:
        return {
            "enabled": self.enabled,
            "watchdog_s": self._watchdog_interval_s,
            "sent": self.sent,
            "failed": self.failed,
            "last_error": self.last_error,
        }

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> Notifier:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


# Module-level helpers: each builds a Notifier from os.environ for one call (no state kept here).


def notify(**fields: object) -> bool:
    """Send one datagram to $NOTIFY_SOCKET; False (and nothing sent) without NOTIFY_SOCKET."""
    with Notifier() as notifier:
        return notifier.notify(**fields)


def ready(status: str | None = None) -> bool:
    with Notifier() as notifier:
        return notifier.ready(status)


def status(text: str) -> bool:
    with Notifier() as notifier:
        return notifier.status(text)


def stopping() -> bool:
    with Notifier() as notifier:
        return notifier.stopping()


def watchdog_enabled() -> float | None:
    """WatchdogSec in seconds if systemd asked this process for keep-alives, else None."""
    return watchdog_interval_s(os.environ, os.getpid())


def watchdog() -> bool:
    with Notifier() as notifier:
        return notifier.watchdog()
