"""Plots render from synthetic recordings with the Agg backend; missing columns degrade panels."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from avisd.plot import (
    default_pose_ticks,
    om_segments,
    plot_mose_scatter,
    plot_run,
    sisn_columns,
    world_points,
)
from avisd.telemetry import Recorder, load
from tests.test_telemetry import make_tick

pytest.importorskip("matplotlib")

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SISN_NAMES = tuple(f"sisn{k}.s{i}" for k in range(4) for i in range(8))
NAMES = ("mose.om", *SISN_NAMES, *(f"mn.M{i}" for i in range(6)), "mn.em_front", "mn.em_hind")


def _om_at(t: int) -> int:
    # crawl, obstacle (OM 5) at 100..179, crawl, +45 (OM 3) at 250..309, crawl
    if 100 <= t < 180:
        return 5
    if 250 <= t < 310:
        return 3
    return 1


def write_synthetic_run(path: Path, n_ticks: int = 400, *, world: bool = True) -> Path:
    """A Fig. 10-like run: crawling with a CPG, two transitions stepping through SISN states, magnets."""
    state = {"t": 0}

    def extra() -> dict[str, float]:
        t = state["t"]
        x0 = 0.2 + 0.0005 * t
        pts = {
            "hind_foot": (x0, 0.084),
            "link1": (x0, 0.14),
            "apex": (x0 + 0.12, 0.25),
            "front_ankle": (x0 + 0.24, 0.14),
            "front_foot": (x0 + 0.24, 0.084),
        }
        out: dict[str, float] = {}
        for k, (x, z) in pts.items():
            out[f"world.{k}.x_m"] = x
            out[f"world.{k}.z_m"] = z
        return out

    rec = Recorder(path, extra=extra if world else None, meta={"scenario": "straight"}, start=False)
    for t in range(n_ticks):
        state["t"] = t
        om = _om_at(t)
        vals = np.zeros(len(NAMES))
        vals[0] = om
        if om != 1:
            k = {2: 0, 3: 1, 4: 2, 5: 3}[om]
            start = 100 if om == 5 else 250
            active = min(7, (t - start) // 10)
            vals[1 + 8 * k + active] = 1.0
        phase = 2 * math.pi * t / 150
        vals[33:39] = [
            0.0,
            -0.9 + 0.07 * math.sin(phase),
            1.54 + 0.14 * math.sin(phase),
            0.0,
            -0.85 + 0.07 * math.sin(phase),
            0.0,
        ]
        front = math.cos(phase) < 0.2
        hind = math.cos(phase) > -0.2
        vals[39:41] = [float(front), float(hind)]
        rec(make_tick(t, trace_names=NAMES, trace_values=vals, goal_rad=vals[33:39], magnets=(front, hind)))
    rec.close()
    return path


def test_run_plot_renders_a_png_with_agg(tmp_path: Path) -> None:
    run = write_synthetic_run(tmp_path / "run.npy")
    out = plot_run(run, tmp_path / "run.png")
    assert out.read_bytes()[:8] == PNG_MAGIC
    assert out.stat().st_size > 20_000


def test_run_plot_without_trace_or_world_still_renders(tmp_path: Path) -> None:
    path = tmp_path / "bare.npy"
    rec = Recorder(path, start=False)
    for t in range(50):
        rec(make_tick(t, trace_names=None, mode="HOLD"))
    rec.close()
    out = plot_run(path, tmp_path / "bare.png")
    assert out.read_bytes()[:8] == PNG_MAGIC


def test_run_plot_with_chosen_ticks_and_range(tmp_path: Path) -> None:
    run = write_synthetic_run(tmp_path / "run.npy")
    out = plot_run(run, tmp_path / "part.png", ticks=[120, 150], tick_range=(90, 200))
    assert out.read_bytes()[:8] == PNG_MAGIC


def test_transitions_are_the_stretches_where_om_leaves_1() -> None:
    om = np.array([1, 1, 5, 5, 5, 1, 3, 3, 1, np.nan, 1], dtype=np.float64)
    assert om_segments(om) == [(2, 5, 5), (6, 8, 3)]


def test_side_view_ticks_include_transitions(tmp_path: Path) -> None:
    a = load(write_synthetic_run(tmp_path / "run.npy"))
    ticks = default_pose_ticks(a)
    assert {0, 100, 180, 250, 310, 399} <= set(ticks)


def test_sisn_state_columns_are_ordered_by_index() -> None:
    names = ["sisn1.s10", "sisn1.s2", "sisn1.o2", "sisn0.s1"]
    assert sisn_columns(names, 1) == ["sisn1.s2", "sisn1.s10"]


def test_sisn_state_neurons_are_the_even_n_columns_of_the_controller() -> None:
    names = ["sisn2.n0", "sisn2.n2", "sisn2.n10", "sisn2.n1", "sisn2.n3", "sisn2.state"]
    assert sisn_columns(names, 2) == ["sisn2.n0", "sisn2.n2", "sisn2.n10"]


def test_world_points_need_both_coordinates() -> None:
    names = ["world.hind_foot.x_m", "world.hind_foot.z_m", "world.apex.x_m"]
    assert world_points(names) == ["hind_foot"]


def test_mose_scatter_renders_a_png(tmp_path: Path) -> None:
    from avisd.calibrate import samples_from_arrays

    rng = np.random.default_rng(0)
    s = samples_from_arrays(
        [
            ("normal", np.column_stack([np.full(50, 400.0), np.full(50, 400.0), rng.uniform(50, 90, 50)])),
            (
                "obstacle",
                np.column_stack([rng.uniform(60, 140, 50), np.full(50, 400.0), rng.uniform(50, 90, 50)]),
            ),
        ]
    )
    box = ((0.0, 170.0), (0.0, 400.0), (0.0, 400.0))
    out = plot_mose_scatter(s, {5: box}, tmp_path / "mose.png")
    assert out.read_bytes()[:8] == PNG_MAGIC
