"""Telemetry recorder: file format, crash safety, never-blocking buffer, cap and full-disk behaviour."""

from __future__ import annotations

import errno
import math
import os
import signal
import subprocess
import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray
from structlog.testing import capture_logs

from avisd.records import PhaseTimes, TickRecord
from avisd.telemetry import (
    SIM_POSE_BODIES,
    Recorder,
    TelemetrySettings,
    fixed_columns,
    load,
    load_meta,
    sim_pose_extra,
)
from controller.api import Command, Trace
from hal.ports import JointState, SensorFrame

TRACE_NAMES: tuple[str, ...] = (
    "mose.ir0",
    "mose.ir1",
    "mose.ir2",
    "mose.om",
    *(f"sisn{k}.s{i}" for k in range(4) for i in range(6)),
    *(f"mn.M{i}" for i in range(6)),
    "mn.em_front",
    "mn.em_hind",
)

REPO = Path(__file__).resolve().parents[1]


def make_tick(
    tick: int,
    *,
    trace_names: Sequence[str] | None = TRACE_NAMES,
    trace_values: Sequence[float] | NDArray[np.float64] | None = None,
    mode: str = "RUN",
    joints: bool = True,
    sensors: bool = True,
    magnets: tuple[bool, bool] = (True, True),
    goal_rad: Sequence[float] | NDArray[np.float64] | None = None,
    ir_mm: Sequence[float] = (300.0, 0.0, 80.0, 20.0, 20.0, 20.0, 20.0),
    period_s: float = 1 / 30,
) -> TickRecord:
    """A plausible TickRecord; the trace values default to tick + column index so rows are checkable."""
    z = np.zeros(6)
    goal = np.asarray(goal_rad if goal_rad is not None else np.full(6, 0.01 * tick), dtype=np.float64)
    trace = None
    if trace_names is not None:
        names = tuple(trace_names)
        vals = (
            np.asarray(trace_values, dtype=np.float64)
            if trace_values is not None
            else tick + np.arange(len(names), dtype=np.float64)
        )
        trace = Trace(names, vals)
    return TickRecord(
        tick=tick,
        t_s=tick * period_s,
        lateness_s=0.0005,
        mode=mode,
        joints=JointState(goal - 0.001, z, z + 0.2, z + 12.0, z + 35.0) if joints else None,
        sensors=SensorFrame(tick, tuple(ir_mm), (True, True), 0.01) if sensors else None,
        obs=None,
        proposed=Command(goal, magnets),
        applied_goal_rad=goal,
        applied_magnets=magnets,
        trace=trace,
        interventions=("clamp.M2",) if tick % 10 == 0 else (),
        phases=PhaseTimes(read_s=0.002, step_s=0.001, guard_s=0.0001, write_s=0.002),
        overrun=False,
    )


def _trace_names_of(a: np.ndarray) -> list[str]:
    n_fixed = len(fixed_columns())
    return list((a.dtype.names or ())[n_fixed:])


def test_recording_loads_in_one_numpy_call_with_column_names(tmp_path: Path) -> None:
    path = tmp_path / "run.npy"
    rec = Recorder(path, start=False)
    for t in range(50):
        rec(make_tick(t))
    rec.close()
    a = np.load(path)
    assert a.shape == (50,)
    assert a.dtype.names is not None
    assert list(a.dtype.names[: len(fixed_columns())]) == [n for n, _ in fixed_columns()]
    assert _trace_names_of(a) == list(TRACE_NAMES)
    np.testing.assert_array_equal(a["tick"], np.arange(50))
    np.testing.assert_allclose(a["mose.om"], np.arange(50) + TRACE_NAMES.index("mose.om"))
    assert a["mode"][0] == b"RUN"
    assert a["interventions"][0] == 1 and a["interventions"][1] == 0
    np.testing.assert_allclose(a["goal.M3_rad"], 0.01 * np.arange(50))
    np.testing.assert_array_equal(a["magnet.front"], 1)
    np.testing.assert_allclose(a["sensor.ir0_mm"], 300.0)


def test_every_column_is_an_8_byte_int_float_or_mode_string(tmp_path: Path) -> None:
    path = tmp_path / "run.npy"
    rec = Recorder(path, start=False)
    rec(make_tick(0))
    rec.close()
    a = np.load(path)
    kinds = {a.dtype[n].str for n in a.dtype.names or ()}
    assert kinds <= {"<f8", "<i8", "|S8"}
    assert a.dtype["tick"] == np.int64 and a.dtype["t_s"] == np.float64 and a.dtype["mode"].str == "|S8"


def test_recording_loads_memory_mapped(tmp_path: Path) -> None:
    path = tmp_path / "run.npy"
    rec = Recorder(path, start=False)
    for t in range(10):
        rec(make_tick(t))
    rec.close()
    m = np.load(path, mmap_mode="r")
    assert isinstance(m, np.memmap)
    np.testing.assert_array_equal(m["tick"], np.arange(10))


def test_header_is_rewritten_in_place_on_each_flush(tmp_path: Path) -> None:
    path = tmp_path / "run.npy"
    rec = Recorder(path, start=False)
    for t in range(3):
        rec(make_tick(t))
    rec.flush()
    assert np.load(path).shape == (3,)
    for t in range(3, 8):
        rec(make_tick(t))
    rec.flush()
    assert np.load(path).shape == (8,)
    rec.close()


def test_ticks_without_trace_or_reads_are_nan(tmp_path: Path) -> None:
    path = tmp_path / "run.npy"
    rec = Recorder(path, trace_names=TRACE_NAMES, start=False)
    rec(make_tick(0, trace_names=None, joints=False, sensors=False, mode="HOLD"))
    rec(make_tick(1))
    rec.close()
    a = np.load(path)
    assert np.isnan(a["mose.om"][0]) and not np.isnan(a["mose.om"][1])
    assert np.isnan(a["present.M2_rad"][0]) and np.isnan(a["sensor.ir0_mm"][0])
    assert a["sensor.seq"][0] == -1
    assert a["mode"][0] == b"HOLD"


def test_trace_names_come_from_the_first_trace(tmp_path: Path) -> None:
    path = tmp_path / "run.npy"
    names = ("a.x", "b.y")
    rec = Recorder(path, start=False)
    rec(make_tick(0, trace_names=None))
    rec(make_tick(1, trace_names=names))
    rec.close()
    assert _trace_names_of(np.load(path)) == list(names)


def test_trace_appearing_after_the_file_exists_adds_its_columns_with_nan_history(tmp_path: Path) -> None:
    path = tmp_path / "run.npy"
    rec = Recorder(path, start=False)
    for t in range(5):
        rec(make_tick(t, trace_names=None, mode="HOLD"))
    rec.flush()
    assert _trace_names_of(np.load(path)) == []
    for t in range(5, 9):
        rec(make_tick(t))
    rec.close()
    a = np.load(path)
    assert _trace_names_of(a) == list(TRACE_NAMES)
    np.testing.assert_array_equal(a["tick"], np.arange(9))
    assert np.isnan(a["mose.om"][:5]).all()
    np.testing.assert_allclose(a["mose.om"][5:], np.arange(5, 9) + TRACE_NAMES.index("mose.om"))
    assert not path.with_name(path.name + ".tmp").exists()


def test_trace_with_other_names_is_mapped_by_name(tmp_path: Path) -> None:
    path = tmp_path / "run.npy"
    rec = Recorder(path, trace_names=("a", "b"), start=False)
    rec(make_tick(0, trace_names=("b", "c"), trace_values=(2.0, 3.0)))
    rec.close()
    a = np.load(path)
    assert np.isnan(a["a"][0]) and a["b"][0] == 2.0


def test_extra_columns_follow_the_trace(tmp_path: Path) -> None:
    path = tmp_path / "run.npy"
    state = {"x": 0.0}

    def extra() -> dict[str, float]:
        state["x"] += 1.0
        return {"world.hind.x_m": state["x"], "world.hind.z_m": -state["x"]}

    rec = Recorder(path, extra=extra, start=False)
    for t in range(3):
        rec(make_tick(t))
    rec.close()
    a = np.load(path)
    assert list(a.dtype.names or ())[-2:] == ["world.hind.x_m", "world.hind.z_m"]
    np.testing.assert_allclose(a["world.hind.x_m"], [1.0, 2.0, 3.0])


def test_failing_extra_hook_records_nan_and_never_raises(tmp_path: Path) -> None:
    path = tmp_path / "run.npy"
    calls = {"n": 0}

    def extra() -> dict[str, float]:
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("runner bug")
        return {"world.x_m": 1.0}

    rec = Recorder(path, extra=extra, start=False)
    for t in range(3):
        rec(make_tick(t))
    rec.close()
    a = np.load(path)
    assert np.isnan(a["world.x_m"][1]) and a["world.x_m"][2] == 1.0


def test_trace_name_colliding_with_a_fixed_column_is_prefixed(tmp_path: Path) -> None:
    path = tmp_path / "run.npy"
    rec = Recorder(path, start=False)
    rec(make_tick(0, trace_names=("tick", "mose.om"), trace_values=(7.0, 1.0)))
    rec.close()
    a = np.load(path)
    assert a["trace.tick"][0] == 7.0 and a["tick"][0] == 0


def test_full_buffer_drops_and_counts_without_blocking(tmp_path: Path) -> None:
    path = tmp_path / "run.npy"
    rec = Recorder(path, buffer_ticks=100, start=False)  # writer stalled: nobody drains the buffer
    for t in range(1000):
        rec(make_tick(t))  # returns every time: the producer is never blocked
    st = rec.stats()
    assert st.rows_pending == 100
    assert st.rows_dropped == 900
    assert st.rows_written == 0
    rec.close()
    np.testing.assert_array_equal(np.load(path)["tick"], np.arange(100))


def test_flush_mode_writes_inline_instead_of_dropping(tmp_path: Path) -> None:
    path = tmp_path / "run.npy"
    rec = Recorder(path, buffer_ticks=16, on_full="flush", start=False)
    for t in range(100):
        rec(make_tick(t))
    st = rec.close()
    assert st.rows_dropped == 0
    np.testing.assert_array_equal(np.load(path)["tick"], np.arange(100))


def test_size_cap_stops_recording_with_one_warning(tmp_path: Path) -> None:
    path = tmp_path / "run.npy"
    rec = Recorder(path, max_bytes=64 * 1024, buffer_ticks=10_000, start=False)
    with capture_logs() as logs:
        for t in range(200):
            rec(make_tick(t))
            if t % 20 == 19:
                rec.flush()
        st = rec.close()
    warnings = [e for e in logs if e["event"] == "telemetry_stopped"]
    assert len(warnings) == 1 and "cap" in warnings[0]["reason"]
    assert st.stopped is not None and path.stat().st_size <= 64 * 1024
    a = np.load(path)
    assert 0 < len(a) < 200
    np.testing.assert_array_equal(a["tick"], np.arange(len(a)))
    assert st.rows_dropped == 200 - len(a)


def test_full_disk_stops_recording_with_one_warning_and_keeps_a_valid_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "run.npy"
    rec = Recorder(path, start=False)
    for t in range(10):
        rec(make_tick(t))
    rec.flush()
    real_pwrite = os.pwrite

    def full_disk(fd: int, data: bytes, offset: int) -> int:
        if offset > 0:  # data rows; let a header rewrite through so the test sees what the recorder does
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_pwrite(fd, data, offset)

    monkeypatch.setattr(os, "pwrite", full_disk)
    with capture_logs() as logs:
        for t in range(10, 30):
            rec(make_tick(t))
            rec.flush()
        rec.close()
    monkeypatch.setattr(os, "pwrite", real_pwrite)
    warnings = [e for e in logs if e["event"] == "telemetry_stopped"]
    assert len(warnings) == 1 and "No space left" in warnings[0]["reason"]
    np.testing.assert_array_equal(np.load(path)["tick"], np.arange(10))


def test_unwritable_path_stops_with_one_warning(tmp_path: Path) -> None:
    rec = Recorder(tmp_path / "missing-dir" / "run.npy", start=False)
    with capture_logs() as logs:
        for t in range(5):
            rec(make_tick(t))
            rec.flush()
        st = rec.close()
    assert [e["event"] for e in logs].count("telemetry_stopped") == 1
    assert st.stopped is not None


def test_writer_thread_writes_everything_by_close(tmp_path: Path) -> None:
    path = tmp_path / "run.npy"
    rec = Recorder(path, flush_interval_s=0.05, buffer_ticks=64, on_full="flush")
    for t in range(500):
        rec(make_tick(t))
    st = rec.close()
    assert st.rows_written == 500 and st.rows_dropped == 0
    np.testing.assert_array_equal(np.load(path)["tick"], np.arange(500))


def test_many_trace_columns_still_load_with_the_helper(tmp_path: Path) -> None:
    path = tmp_path / "run.npy"
    names = tuple(f"sisn{k}.state_neuron_{i:03d}" for k in range(4) for i in range(150))
    rec = Recorder(path, trace_names=names, start=False)
    rec(make_tick(0, trace_names=names))
    rec.close()
    assert load(path)["sisn3.state_neuron_149"][0] == float(len(names) - 1)


def test_meta_sidecar_is_written_next_to_the_recording(tmp_path: Path) -> None:
    path = tmp_path / "run.npy"
    Recorder(path, meta={"scenario": "exp2-pipeline", "seed": 3}, start=False).close()
    assert load_meta(path) == {"scenario": "exp2-pipeline", "seed": 3}


def test_disabled_settings_give_no_recorder() -> None:
    assert Recorder.from_settings(TelemetrySettings(enabled=False)) is None


def test_settings_path_template_takes_the_start_time(tmp_path: Path) -> None:
    import datetime as dt

    s = TelemetrySettings(enabled=True, path=str(tmp_path / "tel" / "avisd-{start}.npy"))
    s.validate()
    start = dt.datetime(2026, 12, 11, 23, 48, 0, tzinfo=dt.UTC)
    rec = Recorder.from_settings(s, start_utc=start)
    assert rec is not None
    assert rec.path == tmp_path / "tel" / "avisd-20261211T234800Z.npy"
    rec.close()


def test_settings_reject_a_path_that_is_not_npy() -> None:
    with pytest.raises(ValueError, match="path"):
        TelemetrySettings(path="/tmp/x.csv").validate()


_CHILD = textwrap.dedent(
    """
    import sys, time
    sys.path.insert(0, {repo!r})
    from tests.test_telemetry import make_tick
    from avisd.telemetry import Recorder
    rec = Recorder({path!r}, flush_interval_s=0.2)
    rate_hz = 200.0
    t0 = time.monotonic()
    for i in range(100000):
        rec(make_tick(i))
        print(i, flush=True)
        delay = t0 + (i + 1) / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    """
)


def test_sigkill_mid_run_loses_at_most_the_last_second(tmp_path: Path) -> None:
    path = tmp_path / "run.npy"
    code = _CHILD.format(repo=str(REPO), path=str(path))
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, cwd=REPO)
    assert proc.stdout is not None
    last = -1
    for line in proc.stdout:
        last = int(line)
        if last >= 400:  # ~2 s of 200 Hz ticks, several flushes
            break
    proc.send_signal(signal.SIGKILL)
    rest, _ = proc.communicate()
    for line in rest.split():
        last = int(line)
    assert proc.returncode == -signal.SIGKILL
    a = np.load(path)
    np.testing.assert_array_equal(a["tick"], np.arange(len(a)))  # every row on disk is whole and in order
    assert len(a) >= last + 1 - 200  # at most one second (200 ticks) lost


class FakePoseWorld:
    def pose_points_m(self) -> dict[str, tuple[float, float, float]]:
        return {"hind_foot": (0.1, -0.002, 0.08), "front_foot": (0.4, 0.003, 0.08)}

    def distance_mm(self) -> float:
        return 12.5


class FakeModelWorld:
    """Looks like SimWorld's MuJoCo model/data: body(name).id and data.xpos (n, 3)."""

    class _Body:
        def __init__(self, i: int) -> None:
            self.id = i

    class _Model:
        def body(self, name: str) -> FakeModelWorld._Body:
            return FakeModelWorld._Body(SIM_POSE_BODIES.index(name) + 1)

    class _Data:
        xpos = np.array([[0.0, 0.0, 0.0]] + [[0.1 * i, 0.0, 0.01 * i] for i in range(1, 6)])

    model = _Model()
    data = _Data()


def test_sim_pose_extra_uses_the_worlds_pose_points() -> None:
    extra = sim_pose_extra(FakePoseWorld())()
    assert extra == {
        "world.hind_foot.x_m": 0.1,
        "world.hind_foot.y_m": -0.002,  # across the pipeline's plane: how far off the crown line
        "world.hind_foot.z_m": 0.08,
        "world.front_foot.x_m": 0.4,
        "world.front_foot.y_m": 0.003,
        "world.front_foot.z_m": 0.08,
        "world.distance_mm": 12.5,
    }


class FakeAttachWorld(FakePoseWorld):
    def feet_attached(self) -> tuple[bool, bool]:
        return (False, True)

    def sole_gaps_mm(self) -> tuple[float, float]:
        return (math.inf, 0.4)

    def pads_touching(self) -> tuple[int, int]:
        return (0, 0b0111)


def test_sim_pose_extra_records_which_feet_are_attached_their_gaps_and_pads() -> None:
    extra = sim_pose_extra(FakeAttachWorld())()
    assert extra["world.front_attached"] == 0.0 and extra["world.hind_attached"] == 1.0
    assert extra["world.front_gap_mm"] == math.inf and extra["world.hind_gap_mm"] == 0.4
    assert extra["world.front_pads"] == 0.0 and extra["world.hind_pads"] == 7.0  # three pads down


def test_sim_pose_extra_falls_back_to_the_model_body_origins() -> None:
    extra = sim_pose_extra(FakeModelWorld())()
    assert list(extra) == [f"world.{b}.{c}" for b in SIM_POSE_BODIES for c in ("x_m", "y_m", "z_m")]
    assert extra["world.apex.x_m"] == pytest.approx(0.3) and extra["world.apex.z_m"] == pytest.approx(0.03)
