"""MoSe calibration: the window fit, the rule order, the filter, the TOML and the command end to end."""

from __future__ import annotations

import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from avisd.calibrate import (
    CONDITIONS,
    calibrate,
    calibration_toml,
    canonical_condition,
    classify,
    features_and_tails,
    features_from_array,
    fit_windows,
    lowpass_ir,
    samples_from_arrays,
)
from avisd.cli import main
from avisd.config import loads
from avisd.telemetry import Recorder
from controller.settings import ControllerSettings
from tests.test_telemetry import make_tick

NONE = 400.0
# Known generating boxes per condition: (lo, hi) per filtered IR0, IR1, IR2; None = sees nothing (400).
TRUTH: dict[str, tuple[tuple[float, float] | None, ...]] = {
    "normal": (None, None, (50.0, 90.0)),
    "obstacle": ((60.0, 140.0), None, (50.0, 90.0)),
    "plus45": ((200.0, 300.0), None, (20.0, 40.0)),
    "plus90": ((60.0, 140.0), (120.0, 180.0), (50.0, 90.0)),
    "plus135": ((150.0, 250.0), (60.0, 100.0), (50.0, 90.0)),
    "minus45": (None, None, (150.0, 250.0)),
}


def _cluster(rng: np.random.Generator, spec: tuple[tuple[float, float] | None, ...], n: int) -> np.ndarray:
    cols = [np.full(n, NONE) if w is None else rng.uniform(w[0], w[1], n) for w in spec]
    return np.stack(cols, axis=1)


def _synthetic(seed: int = 1, n: int = 600) -> list[tuple[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(c, _cluster(rng, spec, n)) for c, spec in TRUTH.items()]


# The synthetic clusters are boxes, not geometry: their IR0/IR1 pairs need not read a slope, so the
# bend-angle neuron's windows (which the evaluation applies, as the daemon does) are opened for them.
OPEN_BEND = replace(ControllerSettings(), om2_bend_min_deg=0.0, om3_bend_max_deg=180.0)


def test_fit_recovers_known_thresholds_with_98_percent_held_out_accuracy() -> None:
    cal = calibrate(samples_from_arrays(_synthetic()), seed=0, base=OPEN_BEND)
    assert cal.test_accuracy >= 0.98
    w = cal.windows
    assert 40.0 < w[3][2][1] < 50.0  # +45: IR2 closer than every other condition's
    assert 90.0 < w[4][2][0] < 150.0  # -45: IR2 farther than the crawl reading
    assert 180.0 < w[2][1][1] < NONE  # 90..135: IR1 sees the next pipe, others see nothing above
    assert 140.0 < w[5][0][1] < NONE  # flange: IR0 close ahead
    assert w[5][1][1] == NONE  # and IR1 "don't care up to nothing"


def test_fit_generalises_to_fresh_samples_of_the_same_conditions() -> None:
    cal = calibrate(samples_from_arrays(_synthetic(seed=1)), seed=0)
    fresh = samples_from_arrays(_synthetic(seed=7))
    table = dict(zip((2, 3, 4, 5), cal.settings.mose_windows(), strict=True))
    assert (classify(table, fresh.x) == fresh.om).mean() >= 0.98


def test_the_held_out_accuracy_is_the_daemons_with_the_bend_windows_applied() -> None:
    # Synthetic "plus90" pairs such as IR0 60 / IR1 180 mm read a 64 deg slope: the daemon's OM 2 rule
    # (bend >= 79.5) refuses them, and so must the evaluation.
    samples = samples_from_arrays(_synthetic())
    opened, shipped = calibrate(samples, seed=0, base=OPEN_BEND), calibrate(samples, seed=0)
    assert opened.windows == shipped.windows  # the fit itself does not see the bend
    assert shipped.test_accuracy < opened.test_accuracy - 0.01


def test_a_few_dropout_tails_do_not_drag_a_boundary_toward_the_next_condition() -> None:
    rng = np.random.default_rng(2)
    n = 2000
    flange = _cluster(rng, ((60.0, 140.0), None, (50.0, 90.0)), n)
    flange[:10, 0] = 190.0  # 0.5 %: filter tails after IR dropouts
    normal = _cluster(rng, ((200.0, 300.0), None, (50.0, 90.0)), n)
    x = np.concatenate([flange, normal])
    om = np.array([5] * n + [1] * n)
    robust = fit_windows(x, om, none_mm=NONE, edge_quantile=0.01)[5][0][1]
    naive = fit_windows(x, om, none_mm=NONE, edge_quantile=0.0)[5][0][1]
    assert 160.0 < robust < 180.0  # the middle of the gap between the cores (140 | 200)
    assert naive > 190.0  # pulled to the middle of 190 | 200 by ten samples


def test_margin_cap_keeps_windows_near_the_data() -> None:
    rng = np.random.default_rng(3)
    x = np.concatenate([_cluster(rng, TRUTH["normal"], 300), _cluster(rng, TRUTH["minus45"], 300)])
    om = np.array([1] * 300 + [4] * 300)
    box = fit_windows(x, om, none_mm=NONE, margin_mm=20.0)[4]
    assert box[0] == (NONE - 20.0, NONE)  # "sees nothing ahead", not "don't care"
    assert box[2][1] == pytest.approx(250.0 + 20.0, abs=1.0)  # 20 mm beyond the farthest reading
    assert 90.0 < box[2][0] < 150.0  # below: the middle of the gap to the crawl readings


def _flange_and_bevel(rng: np.random.Generator, n: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """A flange (OM 5) and a +45 bevel (OM 3) seen at the same IR0: only IR2 tells them apart."""
    flange = _cluster(rng, ((21.0, 40.0), None, (30.0, 31.0)), n)
    bevel = _cluster(rng, ((21.0, 40.0), None, (10.0, 22.0)), n)
    x = np.concatenate([flange, bevel])
    return x, np.array([5] * n + [3] * n)


def test_a_window_keeps_its_margin_to_samples_an_earlier_row_captures() -> None:
    x, om = _flange_and_bevel(np.random.default_rng(5))
    w = fit_windows(x, om, none_mm=NONE)
    assert w[3][2][1] == pytest.approx(26.0, abs=1.0)  # OM 3 (tested first): the middle of 22 | 30
    assert 24.0 < w[5][2][0] < 28.0  # OM 5's IR2 floor in that gap too, not "any" behind OM 3


def test_a_lower_bound_stays_above_where_a_dropout_tail_below_it_lasts_the_persistence() -> None:
    x, om = _flange_and_bevel(np.random.default_rng(6))
    # A dropout lifts a bevel's 22 mm IR2 to 22 + 0.1 * 378 and it takes 15 ticks to fall back under
    # 22 + 37.8 * 0.9**14 = 30.7: above the flange's own readings, so the floor goes to the flange's edge.
    aware = fit_windows(x, om, none_mm=NONE, dropout=(0.1, 15))[5][2][0]
    plain = fit_windows(x, om, none_mm=NONE)[5][2][0]
    assert aware == pytest.approx(30.0, abs=0.15)
    assert plain < 28.0
    # With a long persistence the tail is gone in time: the floor stays in the middle of the gap.
    assert fit_windows(x, om, none_mm=NONE, dropout=(0.1, 60))[5][2][0] == pytest.approx(plain)


def test_dropout_tails_are_marked_but_a_channel_that_sees_nothing_is_not() -> None:
    n = 80
    raw = np.zeros((n, 3))
    raw[:, 0] = 40.0
    raw[50, 0] = 0.0  # one dropout on IR0
    raw[:, 2] = 31.0
    a = np.zeros(n, dtype=[(f"sensor.ir{i}_mm", "f8") for i in range(3)])
    for i in range(3):
        a[f"sensor.ir{i}_mm"] = raw[:, i]
    unheld = ControllerSettings(mose_dropout_hold_ticks=0)  # as before the controller held over dropouts
    x, tail = features_and_tails(a, settings=unheld, skip_ticks=30)
    assert len(x) == 50 and x[0, 1] == NONE  # IR1 saw nothing throughout: 400, no tail
    assert not tail[:20].any() and tail[20]  # row 20 = tick 50, the dropout
    assert x[20, 0] == pytest.approx(40.0 + 0.1 * (NONE - 40.0))
    assert tail[20:40].all() and not tail[-1]  # 36 mm decays under 2 mm within ~28 ticks


def test_the_fit_filter_holds_over_dropouts_as_the_controller_does() -> None:
    raw = np.full((40, 1), 40.0)
    raw[10, 0] = 0.0  # an isolated dropout: held
    raw[20:23, 0] = 0.0  # three in a row with a hold of 2: the third reads as nothing
    out = lowpass_ir(raw, gain=0.1, none_mm=NONE, hold_ticks=2)
    assert out[10, 0] == pytest.approx(40.0) and out[21, 0] == pytest.approx(40.0)
    assert out[22, 0] == pytest.approx(40.0 + 0.1 * (NONE - 40.0))


def test_calibrate_fits_without_the_dropout_tails_but_scores_them() -> None:
    rng = np.random.default_rng(8)
    n = 600
    flange = _cluster(rng, ((21.0, 40.0), None, (50.0, 90.0)), n)  # clear of the base's other rows
    normal = _cluster(rng, ((70.0, 150.0), None, (50.0, 90.0)), n)
    flange[::10, 0] = rng.uniform(60.0, 62.0, n // 10)  # every tenth flange sample lifted by a dropout
    tail = np.zeros(n, dtype=bool)
    tail[::10] = True
    cal = calibrate(samples_from_arrays([("obstacle", flange, tail), ("normal", normal)]), seed=0)
    assert cal.windows[5][0][1] == pytest.approx(55.0, abs=1.0)  # the middle of 40 | 70: tails ignored
    assert cal.test_accuracy == pytest.approx(1.0 - 0.05, abs=0.02)  # and scored: they are the misses
    unmarked = calibrate(samples_from_arrays([("obstacle", flange), ("normal", normal)]), seed=0)
    assert unmarked.windows[5][0][1] > 62.0  # taken as flange readings, they drag the top out


def test_confusion_rows_are_conditions_and_columns_oms() -> None:
    cal = calibrate(samples_from_arrays(_synthetic()), seed=0)
    assert cal.conditions == tuple(CONDITIONS)
    assert cal.confusion.shape == (6, 5)
    assert cal.confusion.sum() == cal.n_test
    i = cal.conditions.index("plus135")
    assert cal.confusion[i].argmax() == CONDITIONS["plus135"] - 1


def test_rules_are_tested_in_om_order_and_the_first_match_wins() -> None:
    everything = ((0.0, NONE), (0.0, NONE), (0.0, NONE))
    x = np.array([[100.0, 100.0, 100.0]])
    assert classify({3: everything, 5: everything}, x)[0] == 3
    assert classify({}, x)[0] == 1


def test_window_bounds_are_inclusive() -> None:
    box = ((100.0, 200.0), (0.0, NONE), (0.0, NONE))
    x = np.array([[100.0, NONE, NONE], [200.0, 0.0, 0.0], [200.1, 0.0, 0.0]])
    assert classify({5: box}, x).tolist() == [5, 5, 1]


def test_oms_without_data_are_left_out_of_the_fit() -> None:
    rng = np.random.default_rng(0)
    x = np.concatenate([_cluster(rng, TRUTH["normal"], 50), _cluster(rng, TRUTH["obstacle"], 50)])
    om = np.array([1] * 50 + [5] * 50)
    assert set(fit_windows(x, om, none_mm=NONE)) == {5}


def test_lowpass_maps_nothing_to_the_sensor_range_before_filtering() -> None:
    raw = np.array([[0.0], [0.0], [100.0]])
    out = lowpass_ir(raw, gain=0.5, none_mm=NONE)
    np.testing.assert_allclose(out[:, 0], [NONE, NONE, 250.0])


def test_lowpass_skips_ticks_without_a_frame_instead_of_reading_nothing() -> None:
    raw = np.array([[np.nan], [100.0], [np.nan], [200.0]])
    out = lowpass_ir(raw, gain=0.5, none_mm=NONE)
    assert np.isnan(out[0, 0]) and np.isnan(out[2, 0])
    np.testing.assert_allclose(out[[1, 3], 0], [100.0, 150.0])


def test_condition_names_accept_the_papers_spelling() -> None:
    assert canonical_condition("+45") == "plus45"
    assert canonical_condition("flange") == "obstacle"
    with pytest.raises(ValueError, match="unknown condition"):
        canonical_condition("+60")


def test_calibration_toml_loads_as_the_controller_settings() -> None:
    cal = calibrate(samples_from_arrays(_synthetic()), seed=0)
    text = calibration_toml(cal)
    cfg = loads(text, "mose-calibration.toml")
    assert cfg.controller == cal.settings
    assert cfg.controller.om3_ir2_max_mm == pytest.approx(cal.windows[3][2][1], abs=0.05)


def _record_condition(path: Path, cond: str, rng: np.random.Generator, n: int = 150) -> Path:
    spec = TRUTH[cond]
    rec = Recorder(path, start=False)
    # Raw readings in the middle of the known box, with small noise; "nothing" is a raw 0.
    centre = [0.0 if w is None else 0.5 * (w[0] + w[1]) for w in spec]
    for t in range(n):
        ir = [0.0 if c == 0.0 else c + rng.normal(0.0, 3.0) for c in centre]
        rec(make_tick(t, trace_names=None, ir_mm=(*ir, 20.0, 20.0, 20.0, 20.0)))
    rec.close()
    return path


def test_calibrate_command_writes_a_loadable_toml_and_the_scatter(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    rng = np.random.default_rng(3)
    for cond in TRUTH:
        d = tmp_path / "rec" / cond
        d.mkdir(parents=True)
        _record_condition(d / "a.npy", cond, rng)
    out, png = tmp_path / "mose.toml", tmp_path / "mose.png"
    rc = main(["calibrate", "mose", str(tmp_path / "rec"), "--out", str(out), "--plot", str(png)])
    assert rc == 0
    with out.open("rb") as f:
        table = tomllib.load(f)
    assert set(table) == {"controller"}
    cfg = loads(out.read_text(), str(out))
    assert isinstance(cfg.controller, ControllerSettings)
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_calibrate_command_refuses_to_write_below_the_accuracy_bar(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    a = _record_condition(tmp_path / "n.npy", "normal", rng)
    b = _record_condition(tmp_path / "m.npy", "normal", rng)  # labelled -45 but identical readings
    out = tmp_path / "mose.toml"
    rc = main(["calibrate", "mose", f"normal={a}", f"minus45={b}", "--out", str(out)])
    assert rc == 1
    assert not out.exists()


def test_calibrate_command_rejects_an_unknown_condition(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a = _record_condition(tmp_path / "n.npy", "normal", np.random.default_rng(0), n=40)
    assert main(["calibrate", "mose", f"sideways={a}"]) == 2
    assert "unknown condition" in capsys.readouterr().err


def test_sim_recording_labels_the_zone_the_shipped_window_reads_and_the_approach(tmp_path: Path) -> None:
    from avisd.commands.calibrate import record_sim_conditions

    files = record_sim_conditions(
        tmp_path,
        conditions=["minus45", "normal"],
        ticks=40,
        zone_positions=2,
        approach_mm=(100.0,),
        straight_at_mm=(400.0,),
        scan_mm=(0.0, 100.0, 10.0),
    )
    labels = sorted(p.parent.name for p in files)
    assert labels == ["minus45", "minus45", "normal", "normal"]
    held = np.load(files[0])
    assert len(held) == 40 and set(held["mode"].tolist()) == {b"HOLD"}
    # The -45 zone is where the held robot's filtered IR2 reads inside the shipped OM 4 window; 100 mm
    # before it, the down sensor sees the pipe.
    settings = ControllerSettings()

    def ir2_mm(path: Path) -> float:
        return float(np.median(features_from_array(np.load(path), settings=settings, skip_ticks=20)[:, 2]))

    assert all(ir2_mm(f) >= settings.om4_ir2_min_mm for f in files if f.parent.name == "minus45")
    approach = [f for f in files if f.parent.name == "normal" and f.stem.startswith("exp1-minus45")]
    assert len(approach) == 1 and ir2_mm(approach[0]) < settings.om4_ir2_min_mm


def test_sim_zones_read_the_windows_from_the_given_settings() -> None:
    from avisd.commands.calibrate import SIM_ZONES

    moved = replace(ControllerSettings(), om5_ir0_min_mm=50.0, om5_ir0_max_mm=70.0)
    assert SIM_ZONES["obstacle"].windows(moved) == ((0, 50.0, 70.0),)
    assert SIM_ZONES["obstacle"].windows(ControllerSettings()) == (
        (0, ControllerSettings().om5_ir0_min_mm, ControllerSettings().om5_ir0_max_mm),
    )
