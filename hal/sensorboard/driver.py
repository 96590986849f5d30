"""SerialSensorBoard: hal.ports.SensorBoard over pyserial, read with asyncio on the serial fd.

Rules:
- No threads and no blocking: the port is opened with timeout=0 and read from a `loop.add_reader`
  callback; frames go through the pure `codec.FrameDecoder` (which never raises).
- An unplugged board (read error, hang-up, vanished device) is never a crash: the reader is removed,
  the port closed, and a background task reopens it with exponential back-off from `reopen_backoff_s`
  to `reopen_backoff_max_s`, counting `unplugs`, `open_failures` and `reopens`.
- The daemon decides what is a fault; this driver reports it: `fault()` names the reason (no board,
  newest frame older than `max_frame_age_s`, more than `max_seq_gap` frames lost before the newest
  one), and `stats()` carries counters the daemon can diff between ticks (`gap_faults`, `unplugs`).
- Timestamps (`SensorFrame.received_s`, frame age) use the injected clock.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import serial
import structlog

from hal.ports import Clock, PortStats, SensorFrame
from hal.sensorboard import codec
from hal.settings import SensorBoardSettings

log = structlog.get_logger(__name__)


@dataclass(frozen=True)
class SensorHealth:
    connected: bool
    age_s: float | None  # age of the newest frame, None before the first one
    last_gap: int  # frames lost right before the newest frame
    status: int  # the newest frame's board status bits


class SerialSensorBoard:
    """The Arduino Nano sensor board on a serial port (see the module rules and codec.py)."""

    def __init__(
        self,
        settings: SensorBoardSettings,
        clock: Clock,
        *,
        serial_factory: Callable[..., Any] = serial.Serial,
    ) -> None:
        self._settings = settings
        self._clock = clock
        self._serial_factory = serial_factory
        self._ser: Any = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._reopen_task: asyncio.Task[None] | None = None
        self._decoder = codec.FrameDecoder()
        self._latest: SensorFrame | None = None
        self._last_seq: int | None = None
        self._last_gap = 0
        self._counters: Counter[str] = Counter()
        self._stopping = False

    # ---- SensorBoard ----

    async def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._stopping = False
        if not self._try_open():
            self._schedule_reopen()

    def latest(self) -> SensorFrame | None:
        return self._latest

    async def stop(self) -> None:
        self._stopping = True
        if self._reopen_task is not None:
            self._reopen_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._reopen_task
            self._reopen_task = None
        self._close()

    def stats(self) -> PortStats:
        d = self._decoder.stats
        counters = dict(self._counters)
        counters.update(
            frames=d.frames,
            bad_crc=d.bad_crc,
            bad_length=d.bad_length,
            bad_version=d.bad_version,
            garbage_bytes=d.garbage_bytes,
            connected=int(self._ser is not None),
            stale=int(self._stale()),
            last_gap=self._last_gap,
        )
        return PortStats(counters)

    # ---- health for the daemon ----

    def health(self) -> SensorHealth:
        age = None if self._latest is None else self._clock() - self._latest.received_s
        status = 0 if self._latest is None else self._latest.status
        return SensorHealth(self._ser is not None, age, self._last_gap, status)

    def fault(self) -> str | None:
        """Why the sensor data cannot be trusted right now, or None."""
        h = self.health()
        if not h.connected:
            return f"sensor board {self._settings.port}: disconnected, reopening"
        if h.age_s is None:
            return f"sensor board {self._settings.port}: no frame yet"
        if h.age_s > self._settings.max_frame_age_s:
            return (
                f"sensor board {self._settings.port}: newest frame is {h.age_s:.3f} s old "
                f"(max_frame_age_s {self._settings.max_frame_age_s})"
            )
        if h.last_gap > self._settings.max_seq_gap:
            return (
                f"sensor board {self._settings.port}: {h.last_gap} frames lost before the newest "
                f"(max_seq_gap {self._settings.max_seq_gap})"
            )
        if h.status & (codec.STATUS_IMU_FAULT | codec.STATUS_IR_FAULT):
            return f"sensor board reports {', '.join(codec.status_names(h.status))}"
        return None

    # ---- port handling ----

    def _try_open(self) -> bool:
        try:
            ser = self._serial_factory(self._settings.port, self._settings.baud, timeout=0, exclusive=True)
            ser.reset_input_buffer()
        except (serial.SerialException, OSError, ValueError) as exc:
            self._counters["open_failures"] += 1
            if self._counters["open_failures"] == 1:
                log.warning("sensorboard_open_failed", port=self._settings.port, error=str(exc))
            return False
        assert self._loop is not None
        self._ser = ser
        self._decoder = codec.FrameDecoder(stats=self._decoder.stats)  # drop a half frame, keep counts
        self._loop.add_reader(ser.fileno(), self._on_readable)
        self._counters["opens"] += 1
        log.info("sensorboard_open", port=self._settings.port, baud=self._settings.baud)
        return True

    def _close(self) -> None:
        ser, self._ser = self._ser, None
        if ser is None:
            return
        if self._loop is not None:
            with contextlib.suppress(ValueError, OSError):
                self._loop.remove_reader(ser.fileno())
        with contextlib.suppress(serial.SerialException, OSError):
            ser.close()

    def _on_readable(self) -> None:
        ser = self._ser
        if ser is None:
            return
        try:
            chunk = ser.read(4096)
        except (serial.SerialException, OSError) as exc:
            self._unplugged(str(exc))
            return
        if not chunk:
            return
        now = self._clock()
        for raw in self._decoder.feed(chunk):
            self._accept(raw, now)

    def _accept(self, raw: codec.RawFrame, now_s: float) -> None:
        if self._last_seq is not None:
            gap = codec.seq_gap(self._last_seq, raw.seq)
            if raw.status & codec.STATUS_RESET:
                gap = 0  # the board rebooted: its count starts again
                self._counters["board_resets"] += 1
            self._last_gap = gap
            if gap:
                self._counters["seq_gaps"] += 1
                self._counters["frames_lost"] += gap
                if gap > self._settings.max_seq_gap:
                    self._counters["gap_faults"] += 1
        self._last_seq = raw.seq
        self._latest = SensorFrame(
            seq=raw.seq,
            ir_mm=tuple(float(d) for d in raw.ir_mm),
            steel=raw.steel,
            roll_rad=raw.roll_rad,
            status=raw.status,
            received_s=now_s,
        )

    def _unplugged(self, reason: str) -> None:
        self._counters["unplugs"] += 1
        log.warning("sensorboard_lost", port=self._settings.port, reason=reason)
        self._close()
        self._last_seq = None  # a replugged board restarts its count
        if not self._stopping:
            self._schedule_reopen()

    def _schedule_reopen(self) -> None:
        if self._loop is None or (self._reopen_task is not None and not self._reopen_task.done()):
            return
        self._reopen_task = self._loop.create_task(self._reopen(), name="sensorboard-reopen")

    async def _reopen(self) -> None:
        backoff_s = self._settings.reopen_backoff_s
        while not self._stopping:
            await asyncio.sleep(backoff_s)
            if self._try_open():
                self._counters["reopens"] += 1
                return
            backoff_s = min(2.0 * backoff_s, self._settings.reopen_backoff_max_s)

    def _stale(self) -> bool:
        h = self.health()
        return h.age_s is None or h.age_s > self._settings.max_frame_age_s
