"""`avisd bench --quick --json`: one JSON object with every figure's keys; shape only, never timing."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


@pytest.fixture(scope="module")
def quick_bench() -> dict:
    out = subprocess.run(
        [sys.executable, "-m", "avisd", "bench", "--quick", "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout)


def test_bench_prints_exactly_one_json_object(quick_bench):
    assert isinstance(quick_bench, dict) and quick_bench["quick"] is True


@pytest.mark.parametrize(
    ("key", "fields"),
    [
        ("controller_step_us", ("median", "p99")),
        ("tick_us", ("median", "p99")),
        ("tick_emulated_us", ("median", "p99")),
        ("loop_lateness_ms", ("p50", "p99", "max")),
        ("bus_time_ms", ("ms",)),
        ("sim_speedup", ("speedup", "scenario")),
        ("rss_mb", ("sim", "no_sim")),
        ("ready_s", ("sim", "no_sim")),
    ],
)
def test_bench_reports_each_figure_with_its_fields(quick_bench, key, fields):
    assert all(f in quick_bench[key] for f in fields), quick_bench[key]


def test_bench_reports_overruns_and_the_naive_baseline(quick_bench):
    assert isinstance(quick_bench["overruns"], int)
    naive = quick_bench["loop"]["naive_sleep_loop"]
    assert "error" in naive or {"p50", "p99", "max", "overruns"} <= set(naive)  # error: bus not opened


def test_bench_daemon_without_the_sim_never_loads_mujoco(quick_bench):
    assert quick_bench["processes"]["no_sim"]["mujoco_loaded"] is False
    assert quick_bench["processes"]["sim"]["mujoco_loaded"] is True


def test_bench_daemons_exit_0_on_sigterm(quick_bench):
    assert quick_bench["processes"]["sim"]["exit_code"] == 0
    assert quick_bench["processes"]["no_sim"]["exit_code"] == 0
