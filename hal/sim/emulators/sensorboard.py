"""The sensor board (Arduino Nano) emulated on a pty: frames of hal/sensorboard/codec.py at a fixed rate.

Injectable faults: `inject_garbage(data)` (bytes on the wire between frames), `silence(True)` (the board
stops sending, the link stays up), `skip_frames(n)` (sequence gap), `corrupt_next(n)` (frames with a bad
CRC), `unplug()` (the pty goes away and the link path vanishes; a client reading it sees a hang-up) and
`replug()` (a new pty at the same link path, sequence restarting with the reset status bit).

Sources: `StandaloneSource` sends a fixed scene (feet on steel, nothing in IR range, level roll). Any
object with `sample(now_s) -> SensorSample` can back it instead, e.g. an adapter over stream C's SimWorld.

Rules: one daemon thread, stopped by `stop()`; bytes are dropped rather than blocking when nobody
reads the pty.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from hal.sensorboard import codec
from hal.sim.emulators.pty_link import PtyPair, remove_link, replace_link, write_all

Clock = Callable[[], float]


@dataclass(frozen=True)
class SensorSample:
    ir_mm: tuple[int, ...] = (0, 0, 0, 0, 0, 0, 0)
    steel: tuple[bool, bool] = (True, True)
    roll_rad: float = 0.0
    status: int = 0


class SensorSource(Protocol):
    def sample(self, now_s: float) -> SensorSample: ...


class StandaloneSource:
    """A fixed scene; tests set `.scene` to change what the board reports."""

    def __init__(self, scene: SensorSample | None = None) -> None:
        self.scene = scene or SensorSample()

    def sample(self, now_s: float) -> SensorSample:
        return self.scene


class SensorBoardEmulator:
    def __init__(
        self,
        *,
        source: SensorSource | None = None,
        rate_hz: float = 100.0,
        link: str | None = None,
        clock: Clock = time.monotonic,
    ) -> None:
        self.source: SensorSource = source or StandaloneSource()
        self.period_s = 1.0 / rate_hz
        self._link = link
        self._clock = clock
        self._pty: PtyPair | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._seq = 0
        self._first = True
        self._silent = False
        self._skip = 0
        self._corrupt = 0
        self._pending = bytearray()
        self.frames_sent = 0
        # Longest time the sending thread itself went without a turn (host starvation, not an injected
        # fault): a campaign uses it to tell a starved emulator from a daemon that mis-handled a fault.
        self.max_send_gap_s = 0.0

    @property
    def path(self) -> str:
        if self._link:
            return self._link
        if self._pty is None:
            raise RuntimeError("emulator not started or unplugged")
        return self._pty.path

    def start(self) -> SensorBoardEmulator:
        self._plug()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="sensorboard-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self.unplug()

    def __enter__(self) -> SensorBoardEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ---- faults ----

    def inject_garbage(self, data: bytes) -> None:
        with self._lock:
            self._pending += data

    def silence(self, silent: bool = True) -> None:
        with self._lock:
            self._silent = silent

    def skip_frames(self, n: int) -> None:
        with self._lock:
            self._skip += n

    def corrupt_next(self, n: int = 1) -> None:
        with self._lock:
            self._corrupt += n

    def unplug(self) -> None:
        with self._lock:
            if self._link:
                remove_link(self._link)
            if self._pty is not None:
                self._pty.close()
                self._pty = None

    def replug(self) -> None:
        with self._lock:
            self._seq = 0
            self._first = True
        self._plug()

    def _plug(self) -> None:
        with self._lock:
            self._pty = PtyPair()
            if self._link:
                replace_link(self._pty.path, self._link)

    # ---- thread ----

    def _run(self) -> None:
        next_s = self._clock()
        last_send_s: float | None = None
        while not self._stop.is_set():
            now = self._clock()
            if now < next_s:
                self._stop.wait(next_s - now)
                continue
            if last_send_s is not None:
                self.max_send_gap_s = max(self.max_send_gap_s, now - last_send_s)
            last_send_s = now
            next_s += self.period_s
            if next_s < now:  # fell behind (suspended): skip missed slots, do not burst
                next_s = now + self.period_s
            self._send_one(now)

    def _send_one(self, now_s: float) -> None:
        with self._lock:
            pty = self._pty
            if pty is None:
                return
            data = bytes(self._pending)
            self._pending.clear()
            if not self._silent:
                s = self.source.sample(now_s)
                status = s.status | (codec.STATUS_RESET if self._first else 0)
                if self._skip:
                    self._seq = (self._seq + self._skip) & 0xFFFF
                    self._skip = 0
                frame = bytearray(
                    codec.encode_frame(
                        codec.RawFrame(self._seq, s.ir_mm, s.steel, codec.roll_to_mrad(s.roll_rad), status)
                    )
                )
                if self._corrupt:
                    self._corrupt -= 1
                    frame[-1] ^= 0xFF
                self._seq = (self._seq + 1) & 0xFFFF
                self._first = False
                data += bytes(frame)
                self.frames_sent += 1
            if data:
                with contextlib.suppress(OSError):
                    write_all(pty.master_fd, data, timeout_s=0.0)
