"""Per-tick telemetry: a bounded buffer filled by the loop, a writer thread appending rows to a .npy file.

Rules:
- Recording never slows the tick. The observer (`Recorder.__call__`) only appends a reference to the frozen
  TickRecord (plus the optional `extra()` dict) to a bounded deque; when the deque is full the row is
  dropped and counted, never waited for (`on_full="flush"` is for the virtual-clock sim only).
- A writer thread converts and appends rows every `flush_interval_s` (and early when the buffer is half
  full), fdatasyncs the rows, then rewrites the fixed-width header in place: a crash (even SIGKILL or power
  loss) leaves a file that loads and lacks at most the rows of the last flush interval.
- Recording errors never reach the control loop: a full disk, an I/O error or the size cap stop recording
  with ONE structlog warning ("telemetry_stopped"); the loop goes on.
- Columns are fixed when the file is created: the loop's fixed columns, then the controller's Trace names
  (given, or taken from the first trace seen), then the extra columns (keys of the first `extra()` dict).
  If a trace first appears after the file was created without trace columns, the writer rewrites the
  file once with the new columns (older rows NaN). Absent values are NaN (floats), -1 (ints), b"" (mode).

File format (one call: `np.load(path)` or `np.load(path, mmap_mode="r")`):
  A standard NumPy .npy v1.0 file holding a 1-D structured array, one row per recorded tick, one named
  8-byte field per column (float64 "<f8", int64 "<i8", or "S8" for `mode`). The header is padded so the
  row count can be rewritten in place. Fixed columns, in order:
    tick <i8, t_s, lateness_s, overrun <i8 (0/1), mode S8 (HOLD/RUN/STOPPING/ESTOP/FAULT),
    interventions <i8 (interlock interventions this tick),
    phase.read_s, phase.step_s, phase.guard_s, phase.write_s,
    present.M0_rad..M5, velocity.M0_rad_s..M5, current.M0_a..M5           (what the servos read)
    sensor.seq <i8 (-1 = no frame), sensor.ir0_mm..ir6_mm (raw, 0 = nothing), sensor.steel_front,
    sensor.steel_hind (1/0), sensor.roll_rad
    proposed.M0_rad..M5, proposed.magnet_front, proposed.magnet_hind (what the controller asked for)
    goal.M0_rad..M5, magnet.front <i8, magnet.hind <i8          (what was written after the interlock)
  then every Trace name as-is ("mose.om", "sisn0.s3", "au1.16+", "mn.M4", ...), then the extra columns
  (the sim runner's ground truth, by convention "world.<point>.x_m" / "world.<point>.z_m" in the pipeline
  plane, see `avisd.plot`). A name that would collide with an earlier column gets a "trace." / "extra."
  prefix. An optional sidecar `<path>.json` holds run metadata (scenario, seed, ...), never the data.

API (for the daemon and `avisd sim`):
    rec = Recorder(path, trace_names=None, extra=None, meta=None, max_bytes=..., flush_interval_s=0.5,
                   buffer_ticks=4096, on_full="drop")
    observers=(rec,)  # rec(tick_record) -> None, once per tick
    rec.close()       # flush, final header, join the writer (bounded)
    rec.stats()       # RecorderStats(rows_written, rows_dropped, rows_pending, bytes, stopped)
    Recorder.from_settings(TelemetrySettings, ...) -> Recorder | None  # None: [telemetry] enabled = false
    sim_pose_extra(hal.world) -> extra hook with the simulated robot's pose (for the side view)
"""

from __future__ import annotations

import ast
import collections
import contextlib
import datetime as dt
import json
import math
import os
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import structlog
from numpy.typing import NDArray

from avisd.records import TickRecord
from hal.ports import JOINT_NAMES, N_IR
from hal.settings import setting_meta as _m

ExtraFn = Callable[[], Mapping[str, float]]
OnFull = Literal["drop", "flush"]

_MAGIC_V1 = b"\x93NUMPY\x01\x00"
_ALIGN = 64
_SHAPE_SLACK = 24  # room for the row count to grow to 21+ digits (numpy's GROWTH_AXIS_MAX_DIGITS)
# np.load refuses headers longer than this without max_header_size= (numpy >= 1.24).
NUMPY_MAX_HEADER_CHARS = 10000


@dataclass(frozen=True)
class TelemetrySettings:
    """[telemetry]: per-tick recording for the service (the sim uses `avisd sim --record PATH`)."""

    enabled: bool = field(default=False, metadata=_m("record every tick to `path` while the daemon runs"))
    path: str = field(
        default="/var/lib/avisd/telemetry/avisd-{start}.npy",
        metadata=_m(
            "recording file (.npy); {start} becomes the daemon's UTC start time, e.g. 20261211T234800Z"
        ),
    )
    max_mb: float = field(
        default=512.0,
        metadata=_m("size cap of one recording; recording stops at the cap", "MB", min=1.0, max=1e6),
    )
    flush_interval_s: float = field(
        default=0.5,
        metadata=_m(
            "how often rows are written and synced (a crash loses at most this much)", "s", min=0.05, max=1.0
        ),
    )
    buffer_ticks: int = field(
        default=4096,
        metadata=_m(
            "rows buffered between flushes; beyond it rows are dropped and counted", min=16, max=1_000_000
        ),
    )

    def validate(self) -> None:
        if not self.path.endswith(".npy"):
            raise ValueError(f"path: must end in .npy, got {self.path!r}")
        try:
            self.path.format(start="x")
        except (KeyError, IndexError, ValueError) as exc:
            raise ValueError(f"path: only {{start}} may be substituted, got {self.path!r} ({exc})") from None

    def resolved_path(self, start_utc: dt.datetime | None = None) -> Path:
        start = start_utc or dt.datetime.now(dt.UTC)
        return Path(self.path.format(start=start.strftime("%Y%m%dT%H%M%SZ")))


@dataclass(frozen=True)
class RecorderStats:
    rows_written: int
    rows_dropped: int  # buffer full (writer behind) or arrived after recording stopped
    rows_pending: int
    bytes: int
    stopped: str | None  # why recording stopped early (cap, disk full, I/O error), None while healthy
    path: str


# --------------------------------------------------------------------------------------------- columns


def fixed_columns() -> list[tuple[str, str]]:
    """The loop's columns (name, numpy format) that every recording starts with, in file order."""
    cols: list[tuple[str, str]] = [
        ("tick", "<i8"),
        ("t_s", "<f8"),
        ("lateness_s", "<f8"),
        ("overrun", "<i8"),
        ("mode", "S8"),
        ("interventions", "<i8"),
        ("phase.read_s", "<f8"),
        ("phase.step_s", "<f8"),
        ("phase.guard_s", "<f8"),
        ("phase.write_s", "<f8"),
    ]
    cols += [(f"present.{j}_rad", "<f8") for j in JOINT_NAMES]
    cols += [(f"velocity.{j}_rad_s", "<f8") for j in JOINT_NAMES]
    cols += [(f"current.{j}_a", "<f8") for j in JOINT_NAMES]
    cols += [("sensor.seq", "<i8")]
    cols += [(f"sensor.ir{i}_mm", "<f8") for i in range(N_IR)]
    cols += [("sensor.steel_front", "<f8"), ("sensor.steel_hind", "<f8"), ("sensor.roll_rad", "<f8")]
    cols += [(f"proposed.{j}_rad", "<f8") for j in JOINT_NAMES]
    cols += [("proposed.magnet_front", "<f8"), ("proposed.magnet_hind", "<f8")]
    cols += [(f"goal.{j}_rad", "<f8") for j in JOINT_NAMES]
    cols += [("magnet.front", "<i8"), ("magnet.hind", "<i8")]
    return cols


_NAN6 = (math.nan,) * 6
_NAN_IR = (math.nan,) * N_IR


def _fixed_row(rec: TickRecord) -> tuple[Any, ...]:
    j = rec.joints
    s = rec.sensors
    p = rec.proposed
    ph = rec.phases
    joints: tuple[float, ...] = (
        (*j.position_rad.tolist(), *j.velocity_rad_s.tolist(), *j.current_a.tolist())
        if j is not None
        else _NAN6 * 3
    )
    sensors: tuple[Any, ...] = (
        (s.seq, *[float(v) for v in s.ir_mm], float(s.steel[0]), float(s.steel[1]), float(s.roll_rad))
        if s is not None
        else (-1, *_NAN_IR, math.nan, math.nan, math.nan)
    )
    proposed: tuple[float, ...] = (
        (*p.joint_goal_rad.tolist(), float(p.magnet_on[0]), float(p.magnet_on[1]))
        if p is not None
        else (*_NAN6, math.nan, math.nan)
    )
    return (
        rec.tick,
        rec.t_s,
        rec.lateness_s,
        int(rec.overrun),
        rec.mode.encode("ascii", "replace")[:8],
        len(rec.interventions),
        ph.read_s,
        ph.step_s,
        ph.guard_s,
        ph.write_s,
        *joints,
        *sensors,
        *proposed,
        *rec.applied_goal_rad.tolist(),
        int(rec.applied_magnets[0]),
        int(rec.applied_magnets[1]),
    )


def _unique_names(fixed: Sequence[str], names: Sequence[str], prefix: str) -> list[str]:
    taken = set(fixed)
    out: list[str] = []
    for n in names:
        name = n if n not in taken else f"{prefix}.{n}"
        while name in taken:
            name = f"{prefix}.{name}"
        taken.add(name)
        out.append(name)
    return out


def _fill_value(fmt: str) -> Any:
    return {"<f8": np.nan, "<i8": -1, "S8": b""}[fmt]


# Bodies of the simulated robot (hal/sim/model.py) whose origins make the side-view chain, hind to front:
# hind sole centre, M1 axis, M2 axis (apex), M4 axis, front sole centre.
SIM_POSE_BODIES: tuple[str, ...] = ("hind_foot", "link1", "apex", "front_ankle", "front_foot")


def sim_pose_extra(world: Any) -> ExtraFn:
    """An `extra` hook for `avisd sim --record`: the robot's pose in the pipeline's x-z plane from a SimWorld.

    Columns: world.<body>.x_m / .y_m / .z_m for SIM_POSE_BODIES (y: across the pipeline's plane, off the crown
    line), world.distance_mm, and where the world
    offers them world.{front,hind}_attached (1 = magnet on and steel within the attach gap: what
    `min_attached_feet` counts), world.{front,hind}_gap_mm (the air gap under each sole, inf = none) and
    world.{front,hind}_pads (which of the sole's four pads touch a pipe, a bit mask; 15 = seated flat). Uses
    `world.pose_points_m()` ({name: (x, y, z)}) if the world offers it, else the body origins of its MuJoCo
    model (`world.model.body(name).id`, `world.data.xpos`), read without importing mujoco. Called on the
    loop thread after the write phase, when the physics is not stepping.
    """
    pose_fn = getattr(world, "pose_points_m", None)
    ids: list[tuple[str, int]] = []
    if not callable(pose_fn):
        model = world.model
        ids = [(b, int(model.body(b).id)) for b in SIM_POSE_BODIES]
    distance_fn = getattr(world, "distance_mm", None)
    attached_fn = getattr(world, "feet_attached", None)
    gaps_fn = getattr(world, "sole_gaps_mm", None)
    pads_fn = getattr(world, "pads_touching", None)

    def extra() -> dict[str, float]:
        out: dict[str, float] = {}
        if callable(pose_fn):
            points = pose_fn()
            for name, p in points.items():
                out[f"world.{name}.x_m"] = float(p[0])
                out[f"world.{name}.y_m"] = float(p[1])
                out[f"world.{name}.z_m"] = float(p[2])
        else:
            xpos = world.data.xpos
            for name, i in ids:
                out[f"world.{name}.x_m"] = float(xpos[i, 0])
                out[f"world.{name}.y_m"] = float(xpos[i, 1])
                out[f"world.{name}.z_m"] = float(xpos[i, 2])
        if callable(distance_fn):
            out["world.distance_mm"] = float(distance_fn())
        if callable(attached_fn):
            front, hind = attached_fn()
            out["world.front_attached"], out["world.hind_attached"] = float(front), float(hind)
        if callable(gaps_fn):
            out["world.front_gap_mm"], out["world.hind_gap_mm"] = (float(g) for g in gaps_fn())
        if callable(pads_fn):
            out["world.front_pads"], out["world.hind_pads"] = (float(b) for b in pads_fn())
        return out

    return extra


# --------------------------------------------------------------------------------------------- header


def _header_text(dtype: np.dtype[Any], n_rows: int) -> str:
    descr = np.lib.format.dtype_to_descr(dtype)
    return "{'descr': %r, 'fortran_order': False, 'shape': (%d,), }" % (descr, n_rows)  # noqa: UP031


def _header_bytes(dtype: np.dtype[Any], n_rows: int, total_len: int | None = None) -> bytes:
    """The magic, the length and the padded header dict; `total_len` fixes the size for in-place rewrites."""
    text = _header_text(dtype, n_rows)
    if total_len is None:
        raw = len(_MAGIC_V1) + 2 + len(text) + 1 + _SHAPE_SLACK
        total_len = -(-raw // _ALIGN) * _ALIGN
    pad = total_len - len(_MAGIC_V1) - 2 - len(text) - 1
    if pad < 0:
        raise ValueError("header does not fit its reserved size")
    hlen = total_len - len(_MAGIC_V1) - 2
    if hlen > 0xFFFF:
        raise ValueError(f"too many columns for a .npy v1.0 header ({hlen} bytes)")
    return _MAGIC_V1 + hlen.to_bytes(2, "little") + (text + " " * pad + "\n").encode("latin1")


def read_header(path: str | Path) -> tuple[np.dtype[Any], int, int]:
    """(dtype, n_rows, data offset) of a recording, without numpy's header size limit."""
    with open(path, "rb") as f:
        magic = f.read(8)
        if magic[:6] != _MAGIC_V1[:6]:
            raise ValueError(f"{path}: not a .npy file")
        hlen = int.from_bytes(f.read(2 if magic[6] == 1 else 4), "little")
        d = ast.literal_eval(f.read(hlen).decode("latin1"))
        offset = f.tell()
    return np.lib.format.descr_to_dtype(d["descr"]), int(d["shape"][0]), offset


def load(path: str | Path, *, mmap: bool = True) -> NDArray[Any]:
    """Load a recording (same as np.load, but also beyond numpy's default header size limit)."""
    if mmap:
        return np.load(path, mmap_mode="r", max_header_size=1 << 20)
    return np.load(path, max_header_size=1 << 20)


def load_meta(path: str | Path) -> dict[str, Any]:
    """The sidecar metadata of a recording ({} if there is none)."""
    side = Path(str(path) + ".json")
    try:
        data = json.loads(side.read_text())
    except FileNotFoundError:
        return {}
    return data if isinstance(data, dict) else {}


# --------------------------------------------------------------------------------------------- recorder


class _Stop(Exception):
    """Recording must stop (cap, disk full, I/O error); carries the reason."""


class Recorder:
    """Per-tick observer that records TickRecords to a .npy file off the loop (see the module header)."""

    def __init__(
        self,
        path: str | Path,
        *,
        trace_names: Sequence[str] | None = None,
        extra: ExtraFn | None = None,
        meta: Mapping[str, Any] | None = None,
        max_bytes: int = 512 * 1024 * 1024,
        flush_interval_s: float = 0.5,
        buffer_ticks: int = 4096,
        on_full: OnFull = "drop",
        start: bool = True,
    ) -> None:
        self._path = Path(path)
        self._trace_names: tuple[str, ...] | None = tuple(trace_names) if trace_names is not None else None
        self._extra = extra
        self._extra_names: tuple[str, ...] | None = None
        self._max_bytes = int(max_bytes)
        self._flush_interval_s = float(flush_interval_s)
        self._capacity = max(1, int(buffer_ticks))
        self._on_full: OnFull = on_full
        self._log = structlog.get_logger("avisd.telemetry")

        self._buf: collections.deque[tuple[TickRecord, Mapping[str, float] | None]] = collections.deque()
        self._dropped = 0
        self._dropped_logged = 0
        self._extra_errors = 0
        self._stopped: str | None = None  # set once, by the writer side (or __init__ on open failure)
        self._wake = threading.Event()
        self._closing = threading.Event()
        self._io_lock = threading.Lock()

        # Writer-side state (guarded by _io_lock).
        self._fd: int | None = None
        self._dtype: np.dtype[Any] | None = None
        self._columns: list[tuple[str, str]] = []
        self._n_fixed = len(fixed_columns())
        self._has_trace_cols = False
        self._trace_index: tuple[tuple[str, ...], NDArray[np.intp] | None] | None = None
        self._header_len = 0
        self._rows = 0
        self._unknown_trace_logged = False

        if meta is not None:
            try:
                Path(str(self._path) + ".json").write_text(json.dumps(dict(meta), indent=1, default=str))
            except OSError as exc:
                self._log.warning("telemetry_meta_failed", path=str(self._path), error=str(exc))

        self._thread: threading.Thread | None = None
        if start:
            self._thread = threading.Thread(target=self._writer, name="telemetry-writer", daemon=True)
            self._thread.start()

    @classmethod
    def from_settings(
        cls,
        settings: TelemetrySettings,
        *,
        trace_names: Sequence[str] | None = None,
        extra: ExtraFn | None = None,
        meta: Mapping[str, Any] | None = None,
        start_utc: dt.datetime | None = None,
    ) -> Recorder | None:
        """The service's recorder from [telemetry], or None when recording is disabled."""
        if not settings.enabled:
            return None
        path = settings.resolved_path(start_utc)
        with contextlib.suppress(OSError):  # an unwritable directory is reported by the first flush
            path.parent.mkdir(parents=True, exist_ok=True)
        return cls(
            path,
            trace_names=trace_names,
            extra=extra,
            meta=meta,
            max_bytes=int(settings.max_mb * 1024 * 1024),
            flush_interval_s=settings.flush_interval_s,
            buffer_ticks=settings.buffer_ticks,
        )

    @property
    def path(self) -> Path:
        return self._path

    # ------------------------------------------------------------------ loop side (must never block)

    def __call__(self, rec: TickRecord) -> None:
        if self._stopped is not None or self._closing.is_set():
            self._dropped += 1
            return
        extra_values: Mapping[str, float] | None = None
        if self._extra is not None:
            try:
                extra_values = self._extra()
            except Exception:  # the hook is the runner's code; a bug there must not stop the loop
                self._extra_errors += 1
        n = len(self._buf)
        if n >= self._capacity:
            if self._on_full == "flush":
                self.flush()
            else:
                self._dropped += 1
                self._wake.set()
                return
        self._buf.append((rec, extra_values))
        if n + 1 == self._capacity // 2:
            self._wake.set()

    # ------------------------------------------------------------------ writer side

    def _writer(self) -> None:
        while not self._closing.is_set():
            self._wake.wait(self._flush_interval_s)
            self._wake.clear()
            self.flush()
        self.flush()

    def flush(self) -> None:
        """Write every buffered row now (the writer thread calls this; tests and close() may too)."""
        with self._io_lock:
            if self._dropped != self._dropped_logged and self._dropped_logged == 0 and self._stopped is None:
                self._log.warning(
                    "telemetry_dropping",
                    path=str(self._path),
                    dropped=self._dropped,
                    buffer_ticks=self._capacity,
                )
            self._dropped_logged = self._dropped
            n = len(self._buf)
            if n == 0 or self._stopped is not None:
                return
            items = [self._buf.popleft() for _ in range(n)]
            rows_before = self._rows
            try:
                self._write_items(items)
            except _Stop as stop:
                self._stop(str(stop), lost=n - (self._rows - rows_before))
            except OSError as exc:
                self._stop(f"I/O error: {exc}", lost=n - (self._rows - rows_before))
            except Exception as exc:  # a malformed record must not kill the writer thread silently
                self._stop(f"internal error: {exc!r}", lost=n - (self._rows - rows_before))

    def _stop(self, reason: str, lost: int) -> None:
        self._stopped = reason
        self._dropped += lost + len(self._buf)
        self._buf.clear()
        self._log.warning(
            "telemetry_stopped",
            path=str(self._path),
            reason=reason,
            rows=self._rows,
            dropped=self._dropped,
            hint="control goes on; free space or raise [telemetry] max_mb for the next run",
        )
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.close(self._fd)
            self._fd = None

    def _write_items(self, items: list[tuple[TickRecord, Mapping[str, float] | None]]) -> None:
        if self._fd is None:
            self._create(items)
        elif not self._has_trace_cols and any(r.trace is not None for r, _ in items):
            self._migrate_with_trace(items)
        chunk = self._to_rows(items)
        assert self._dtype is not None and self._fd is not None
        itemsize = self._dtype.itemsize
        room = (self._max_bytes - self._header_len) // itemsize - self._rows
        n_items = len(chunk)
        cap_hit = n_items > room
        if cap_hit:
            chunk = chunk[: max(0, room)]
        if len(chunk):
            data = chunk.tobytes()
            offset = self._header_len + self._rows * itemsize
            try:
                written = 0
                while written < len(data):
                    k = os.pwrite(self._fd, data[written:], offset + written)
                    if k <= 0:
                        raise OSError("short write")
                    written += k
                os.fdatasync(self._fd)
            except OSError as exc:
                # Rows past the last header stay invisible to np.load; the file stays valid.
                raise _Stop(f"write failed ({exc.strerror or exc})") from None
            self._rows += len(chunk)
            self._write_header()
        if cap_hit:
            raise _Stop(f"size cap reached ({self._max_bytes} bytes)")

    def _write_header(self) -> None:
        assert self._fd is not None and self._dtype is not None
        hdr = _header_bytes(self._dtype, self._rows, self._header_len)
        os.pwrite(self._fd, hdr, 0)

    def _decide_columns(self, items: list[tuple[TickRecord, Mapping[str, float] | None]]) -> None:
        fixed = fixed_columns()
        fixed_names = [n for n, _ in fixed]
        trace_names = self._trace_names
        if trace_names is None:
            first = next((r.trace for r, _ in items if r.trace is not None), None)
            if first is not None:
                trace_names = tuple(first.names)
                self._trace_names = trace_names
        if self._extra_names is None:
            first_extra = next((e for _, e in items if e is not None), None)
            self._extra_names = tuple(first_extra.keys()) if first_extra is not None else ()
        cols = list(fixed)
        tr = _unique_names(fixed_names, trace_names or (), "trace")
        cols += [(n, "<f8") for n in tr]
        ex = _unique_names([n for n, _ in cols], self._extra_names, "extra")
        cols += [(n, "<f8") for n in ex]
        self._columns = cols
        self._has_trace_cols = trace_names is not None
        self._dtype = np.dtype([(n, f) for n, f in cols])
        self._trace_index = None

    def _create(self, items: list[tuple[TickRecord, Mapping[str, float] | None]]) -> None:
        self._decide_columns(items)
        assert self._dtype is not None
        hdr = _header_bytes(self._dtype, 0)
        self._header_len = len(hdr)
        if self._header_len > self._max_bytes:
            raise _Stop(f"size cap reached ({self._max_bytes} bytes)")
        if len(hdr) - 10 > NUMPY_MAX_HEADER_CHARS:
            self._log.warning(
                "telemetry_header_large",
                path=str(self._path),
                columns=len(self._columns),
                hint="load with np.load(path, max_header_size=1 << 20) or avisd.telemetry.load",
            )
        try:
            fd = os.open(self._path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
        except OSError as exc:
            raise _Stop(f"cannot open ({exc.strerror or exc})") from None
        self._fd = fd
        try:
            os.pwrite(fd, hdr, 0)
        except OSError as exc:
            raise _Stop(f"write failed ({exc.strerror or exc})") from None
        self._rows = 0

    def _migrate_with_trace(self, items: list[tuple[TickRecord, Mapping[str, float] | None]]) -> None:
        """The first trace arrived after the file was created without trace columns: rewrite it once."""
        assert self._fd is not None and self._dtype is not None
        old_dtype, old_rows, old_header_len = self._dtype, self._rows, self._header_len
        self._decide_columns(items)
        new_dtype = self._dtype
        tmp = self._path.with_name(self._path.name + ".tmp")
        hdr = _header_bytes(new_dtype, old_rows)
        header_len = len(hdr)
        if header_len + old_rows * new_dtype.itemsize > self._max_bytes:
            raise _Stop(f"size cap reached ({self._max_bytes} bytes)")
        fd = os.open(tmp, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            os.pwrite(fd, hdr, 0)
            step = 4096
            for start in range(0, old_rows, step):
                n = min(step, old_rows - start)
                raw = os.pread(self._fd, n * old_dtype.itemsize, old_header_len + start * old_dtype.itemsize)
                old = np.frombuffer(raw, dtype=old_dtype)
                new = np.empty(n, dtype=new_dtype)
                for name, fmt in self._columns:
                    new[name] = old[name] if name in old_dtype.names else _fill_value(fmt)  # type: ignore[operator]
                os.pwrite(fd, new.tobytes(), header_len + start * new_dtype.itemsize)
            os.fdatasync(fd)
            os.replace(tmp, self._path)
        except OSError as exc:
            os.close(fd)
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise _Stop(f"rewrite with trace columns failed ({exc.strerror or exc})") from None
        os.close(self._fd)
        self._fd = fd
        self._header_len = header_len

    def _trace_cols_for(self, names: tuple[str, ...]) -> NDArray[np.intp] | None:
        """Index of each recorded trace column in `names` (-1 if absent); None means identical order."""
        cached = self._trace_index
        if cached is not None and cached[0] is names:
            return cached[1]
        assert self._trace_names is not None
        idx: NDArray[np.intp] | None
        if names == self._trace_names:
            idx = None
        else:
            pos = {n: i for i, n in enumerate(names)}
            idx = np.array([pos.get(n, -1) for n in self._trace_names], dtype=np.intp)
            if not self._unknown_trace_logged:
                self._unknown_trace_logged = True
                self._log.warning(
                    "telemetry_trace_names_changed",
                    path=str(self._path),
                    missing=int((idx < 0).sum()),
                    new=len(set(names) - set(self._trace_names)),
                )
        self._trace_index = (names, idx)
        return idx

    def _to_rows(self, items: list[tuple[TickRecord, Mapping[str, float] | None]]) -> NDArray[Any]:
        assert self._dtype is not None
        n = len(items)
        fixed = self._columns[: self._n_fixed]
        fixed_arr = np.array([_fixed_row(r) for r, _ in items], dtype=np.dtype(fixed))
        out = np.empty(n, dtype=self._dtype)
        raw = out.view(np.uint8).reshape(n, self._dtype.itemsize)
        raw[:, : fixed_arr.dtype.itemsize] = fixed_arr.view(np.uint8).reshape(n, -1)
        o = fixed_arr.dtype.itemsize
        n_trace = len(self._trace_names or ()) if self._has_trace_cols else 0
        if n_trace:
            tr = np.full((n, n_trace), np.nan)
            for i, (r, _) in enumerate(items):
                if r.trace is None:
                    continue
                idx = self._trace_cols_for(r.trace.names)
                vals = np.asarray(r.trace.values, dtype=np.float64)
                if idx is None:
                    tr[i] = vals
                else:
                    ok = idx >= 0
                    tr[i, ok] = vals[idx[ok]]
            raw[:, o : o + 8 * n_trace] = tr.view(np.uint8).reshape(n, -1)
            o += 8 * n_trace
        names = self._extra_names or ()
        if names:
            ex = np.array(
                [[e.get(k, math.nan) if e is not None else math.nan for k in names] for _, e in items],
                dtype=np.float64,
            ).reshape(n, len(names))
            raw[:, o : o + 8 * len(names)] = ex.view(np.uint8).reshape(n, -1)
        return out

    # ------------------------------------------------------------------ lifecycle

    def stats(self) -> RecorderStats:
        itemsize = self._dtype.itemsize if self._dtype is not None else 0
        return RecorderStats(
            rows_written=self._rows,
            rows_dropped=self._dropped,
            rows_pending=len(self._buf),
            bytes=self._header_len + self._rows * itemsize,
            stopped=self._stopped,
            path=str(self._path),
        )

    def close(self, timeout_s: float = 5.0) -> RecorderStats:
        """Stop accepting rows, write what is buffered, close the file. Bounded wait for the writer."""
        self._closing.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                self._log.warning("telemetry_writer_stuck", path=str(self._path), timeout_s=timeout_s)
                return self.stats()
        self.flush()
        with self._io_lock:
            if self._fd is not None:
                with contextlib.suppress(OSError):
                    os.fsync(self._fd)
                os.close(self._fd)
                self._fd = None
        st = self.stats()
        self._log.info(
            "telemetry_closed",
            path=st.path,
            rows=st.rows_written,
            dropped=st.rows_dropped,
            bytes=st.bytes,
            stopped=st.stopped,
            extra_errors=self._extra_errors,
        )
        return st

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
