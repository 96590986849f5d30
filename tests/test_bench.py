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


def test_bench_reports_how_many_overruns_fell_in_a_machine_pause(quick_bench):
    mp = quick_bench["loop"]["machine_pauses"]
    assert mp["overruns_during_a_pause"] + mp["overruns_unexplained"] == quick_bench["overruns"], mp


def test_an_overrun_is_attributed_to_a_witness_gap_only_when_they_overlap():
    from avisd.bench import attribute_to_pauses

    windows = [(10.0, 10.2), (20.0, 20.05), (30.0, 30.1)]
    gaps = [(10.05, 0.12), (10.1, 0.03), (29.0, 0.5), (30.09, 0.2)]
    assert attribute_to_pauses(windows, gaps) == [0.12, None, 0.2]
