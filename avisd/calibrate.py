"""MoSe calibration: fit the rule table's IR windows from labelled recordings (the paper's Fig. 4 procedure).

Rules:
- The fitted structure is exactly the controller's (controller/settings.py): one window [min, max] per
  low-pass filtered IR0, IR1, IR2 for each OM 2..5, tested in the order 2, 3, 4, 5, first match wins,
  no match = OM 1 (crawl). Bounds are inclusive. The output TOML holds `[controller] omK_irS_{min,max}_mm`
  keys, so it loads as ControllerSettings through the normal config loader.
- "0 = nothing detected" is handled explicitly and the same way as the controller: a raw 0 becomes
  `mose_none_mm` (the sensor's range) BEFORE the low-pass filter, so "sees nothing" is the top of the range
  and a window reaching `mose_none_mm` means "this far or nothing".
- Features come from the recording's own filtered MoSe trace columns when they exist ("mose.ir0" ...,
  see `_FILTERED_PATTERNS`), otherwise the raw `sensor.irK_mm` columns are filtered here with the
  controller's gain.
- The fit is a deterministic threshold search in numpy (no sklearn), one OM at a time in rule order:
  coordinate search of the six bounds for the most own minus other samples inside (`fit_box`), then
  each bound moved out to the middle of the gap between the class's edge (its 1 % quantile inside the
  window, so a few IR-dropout tails do not move it) and the nearest other sample, or to the range limit
  when nothing blocks it (soft maximum margin; "don't care" where the data allow).
- IR dropouts (a raw 0 among readings of something) lift the filtered value toward `mose_none_mm` for tens
  of ticks; the controller's persistence rides them out. Such dropout-tail samples (filtered value more
  than `tail_mm` above the same filter with each dropout replaced by the channel's last reading) are left
  out of the FIT, so they cannot drag a window toward a neighbouring condition (a flange's tail reads like
  a +45 bevel farther away); they stay in the held-out evaluation, so the accuracy counts them.
- The controller's bend-angle neuron (controller/settings.py `omK_bend_{min,max}_deg`) is not fitted: its
  windows are kept as configured, and the evaluation applies them as the daemon does (a fourth feature).
- Held-out accuracy uses a seeded split of contiguous blocks of ticks, stratified by condition (neighbouring
  ticks are nearly identical, so a per-tick split would flatter the fit).
- Pure functions; printing and files live in avisd/commands/calibrate.py, the figure in avisd/plot.py.
"""

from __future__ import annotations

import datetime as dt
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
from numpy.typing import NDArray

from avisd.telemetry import load as load_recording
from controller.core import bend_deg
from controller.settings import ControllerSettings

OMS: tuple[int, ...] = (2, 3, 4, 5)  # rule rows in test order
# Labelled conditions (paper Fig. 4(a)) and the OM each must select (neural.md section 4, Exp. 2).
CONDITIONS: dict[str, int] = {
    "normal": 1,
    "obstacle": 5,
    "plus45": 3,
    "plus90": 2,
    "plus135": 2,
    "minus45": 4,
}
CONDITION_ALIASES: dict[str, str] = {
    "flange": "obstacle",
    "+45": "plus45",
    "+90": "plus90",
    "+135": "plus135",
    "-45": "minus45",
    "straight": "normal",
}
_FILTERED_PATTERNS = (
    r"mose\.ir{i}",
    r"mose\.ir{i}_mm",
    r"mose\.ir{i}_lp_mm",
    r"mose\.lp_ir{i}_mm",
    r"mose\.ir{i}_lp",
    r"mose\.lp{i}_mm",
)

Window = tuple[float, float]
Box = tuple[Window, ...]  # one window per feature: filtered IR0, IR1, IR2 (and the bend, when evaluating)


def canonical_condition(name: str) -> str:
    n = name.strip().lower()
    n = CONDITION_ALIASES.get(n, n)
    if n not in CONDITIONS:
        known = ", ".join([*CONDITIONS, *CONDITION_ALIASES])
        raise ValueError(f"unknown condition {name!r}; known: {known}")
    return n


# ------------------------------------------------------------------------------------------ features


def lowpass_ir(
    raw_mm: NDArray[np.float64], *, gain: float, none_mm: float, hold_ticks: int = 0
) -> NDArray[np.float64]:
    """The controller's MoSe filter over raw IR columns (n, k): 0 -> none_mm, then lp += gain*(x - lp),
    except that the first `hold_ticks` 0s in a row on a channel hold its value (the controller's
    `mose_dropout_hold_ticks`).

    The filter starts at the first frame (as the controller does); a row without a frame (NaN: the board
    had not sent one) holds the filter and is NaN in the output, so it is dropped, never read as "nothing".
    """
    raw = np.asarray(raw_mm, dtype=np.float64)
    present = np.isfinite(raw).all(axis=1)
    x = np.minimum(np.where(raw > 0.0, raw, none_mm), none_mm)
    out = np.full_like(x, np.nan)
    lp: NDArray[np.float64] | None = None
    zeros = np.zeros(x.shape[1], dtype=np.int64)
    for t in np.flatnonzero(present).tolist():
        zeros = np.where(raw[t] <= 0.0, zeros + 1, 0)
        g = np.where((zeros > 0) & (zeros <= hold_ticks), 0.0, gain)
        lp = x[t].copy() if lp is None else lp + g * (x[t] - lp)
        out[t] = lp
    return out


def dropout_lift_mm(
    raw_mm: NDArray[np.float64],
    *,
    gain: float,
    none_mm: float,
    max_dropout_share: float = 0.05,
    hold_ticks: int = 0,
) -> NDArray[np.float64]:
    """(n, k) how much IR dropouts lift the filtered value: lowpass_ir(raw) - lowpass_ir(raw with each
    dropout replaced by the channel's last reading).

    A 0 is a dropout only on a channel that reads something on all but `max_dropout_share` of the frames:
    where it is 0 more often (nothing there, or a surface at the edge of the range, e.g. a -45 elbow's crown)
    the 0s are readings and the lift is 0. Rows without a frame have no lift."""
    raw = np.asarray(raw_mm, dtype=np.float64)
    held = raw.copy()
    for k in range(raw.shape[1]):
        col = raw[:, k]
        seen = col[np.isfinite(col)]
        if seen.size == 0 or (seen <= 0.0).mean() > max_dropout_share:
            continue
        last = np.nan
        for t in range(len(col)):
            v = col[t]
            if np.isfinite(v) and v > 0.0:
                last = v
            elif np.isfinite(v) and np.isfinite(last):
                held[t, k] = last
    lp = lowpass_ir(raw, gain=gain, none_mm=none_mm, hold_ticks=hold_ticks)
    lift = lp - lowpass_ir(held, gain=gain, none_mm=none_mm, hold_ticks=hold_ticks)
    return np.where(np.isfinite(lift), lift, 0.0)


def filtered_columns(names: Sequence[str]) -> list[str] | None:
    """The recording's own filtered IR0..IR2 trace columns, if it has all three."""
    found: list[str] = []
    for i in range(3):
        hit = next((n for n in names for p in _FILTERED_PATTERNS if re.fullmatch(p.format(i=i), n)), None)
        if hit is None:
            return None
        found.append(hit)
    return found


def features_from_array(
    a: NDArray[Any], *, settings: ControllerSettings, skip_ticks: int = 30, source: str = "auto"
) -> NDArray[np.float64]:
    """(n, 3) filtered IR0..IR2 of a recording, after dropping the first `skip_ticks` (filter settling)."""
    return features_and_tails(a, settings=settings, skip_ticks=skip_ticks, source=source)[0]


def features_and_tails(
    a: NDArray[Any],
    *,
    settings: ControllerSettings,
    skip_ticks: int = 30,
    source: str = "auto",
    tail_mm: float = 2.0,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """features_from_array, and per kept row whether it is a dropout tail (see the module rules).

    A recording without the raw sensor columns has no tails."""
    names = list(a.dtype.names or ())
    cols = filtered_columns(names) if source in ("auto", "trace") else None
    has_raw = all(f"sensor.ir{i}_mm" in names for i in range(3))
    raw = (
        np.stack([np.asarray(a[f"sensor.ir{i}_mm"], dtype=np.float64) for i in range(3)], axis=1)
        if has_raw
        else None
    )
    if cols is not None:
        x = np.stack([np.asarray(a[c], dtype=np.float64) for c in cols], axis=1)
        x = np.where(np.isfinite(x), x, np.nan)
    elif source == "trace":
        raise ValueError("recording has no filtered MoSe trace columns (mose.ir0..2)")
    else:
        if raw is None:
            raise ValueError("recording has neither filtered MoSe trace columns nor sensor.ir0..2_mm")
        x = lowpass_ir(
            raw,
            gain=settings.mose_ir_lp_gain,
            none_mm=settings.mose_none_mm,
            hold_ticks=settings.mose_dropout_hold_ticks,
        )
    tail: NDArray[np.bool_] = np.zeros(len(x), dtype=bool)
    if raw is not None and math.isfinite(tail_mm):
        lift = dropout_lift_mm(
            raw,
            gain=settings.mose_ir_lp_gain,
            none_mm=settings.mose_none_mm,
            hold_ticks=settings.mose_dropout_hold_ticks,
        )
        tail = np.asarray((lift > tail_mm).any(axis=1), dtype=bool)
    x, tail = x[skip_ticks:], tail[skip_ticks:]
    ok = np.isfinite(x).all(axis=1)
    return x[ok], tail[ok]


@dataclass(frozen=True)
class Samples:
    x: NDArray[np.float64]  # (n, 3) filtered IR0..IR2 in mm, none_mm = nothing seen
    condition: NDArray[np.str_]  # (n,)
    block: NDArray[np.int64]  # (n,) id of the contiguous block of ticks a sample belongs to (for the split)
    tail: NDArray[np.bool_] | None = None  # (n,) dropout-tail samples, left out of the fit (None: none)

    @property
    def om(self) -> NDArray[np.int64]:
        return np.array([CONDITIONS[c] for c in self.condition], dtype=np.int64)


def samples_from_arrays(
    labelled: Sequence[tuple[str, NDArray[np.float64]] | tuple[str, NDArray[np.float64], NDArray[np.bool_]]],
    *,
    block_ticks: int = 30,
) -> Samples:
    """Stack (condition, (n, 3) features[, (n,) dropout-tail mask]) pieces; each piece is cut into blocks
    of `block_ticks`."""
    xs, cs, bs, ts = [], [], [], []
    next_block = 0
    for piece in labelled:
        cond, x = piece[0], piece[1]
        c = canonical_condition(cond)
        n = len(x)
        xs.append(np.asarray(x, dtype=np.float64).reshape(n, 3))
        cs.append(np.full(n, c))
        ts.append(np.asarray(piece[2], dtype=bool) if len(piece) > 2 else np.zeros(n, dtype=bool))
        b = np.arange(n) // max(1, block_ticks)
        bs.append(b + next_block)
        next_block += int(b.max()) + 1 if n else 0
    if not xs:
        raise ValueError("no labelled samples")
    return Samples(
        np.concatenate(xs), np.concatenate(cs), np.concatenate(bs).astype(np.int64), np.concatenate(ts)
    )


def recording_paths(spec: str) -> list[Path]:
    """A file, or every .npy in a directory (sorted)."""
    p = Path(spec)
    if p.is_dir():
        files = sorted(p.glob("*.npy"))
        if not files:
            raise ValueError(f"{p}: no .npy recordings in this directory")
        return files
    if not p.exists():
        raise ValueError(f"{p}: no such recording")
    return [p]


def labelled_specs(args: Sequence[str]) -> list[tuple[str, Path]]:
    """CLI inputs -> (condition, file): CONDITION=PATH (file or dir), or DIR holding <condition>/ dirs."""
    out: list[tuple[str, Path]] = []
    for arg in args:
        if "=" in arg:
            cond, _, spec = arg.partition("=")
            c = canonical_condition(cond)
            out += [(c, f) for f in recording_paths(spec)]
            continue
        root = Path(arg)
        if not root.is_dir():
            raise ValueError(f"{arg}: expected CONDITION=PATH or a directory of <condition>/ sub-directories")
        subs = sorted(d for d in root.iterdir() if d.is_dir())
        if not subs:
            raise ValueError(f"{root}: no <condition>/ sub-directories")
        for d in subs:
            c = canonical_condition(d.name)
            out += [(c, f) for f in recording_paths(str(d))]
    return out


def load_samples(
    specs: Sequence[tuple[str, Path]],
    *,
    settings: ControllerSettings,
    skip_ticks: int = 30,
    block_ticks: int = 30,
    source: str = "auto",
    tail_mm: float = 2.0,
) -> Samples:
    pieces: list[tuple[str, NDArray[np.float64], NDArray[np.bool_]]] = []
    for cond, path in specs:
        a = load_recording(path)
        x, tail = features_and_tails(
            a, settings=settings, skip_ticks=skip_ticks, source=source, tail_mm=tail_mm
        )
        pieces.append((cond, x, tail))
    return samples_from_arrays(pieces, block_ticks=block_ticks)


# ------------------------------------------------------------------------------------------ fit


def classify(windows: Mapping[int, Box], x: NDArray[np.float64]) -> NDArray[np.int64]:
    """OM per sample under the rule table: rows in the order 2, 3, 4, 5, first match wins, else 1."""
    om = np.ones(len(x), dtype=np.int64)
    free = np.ones(len(x), dtype=bool)
    for k in OMS:
        if k not in windows:
            continue
        hit = free & _inside(windows[k], x)
        om[hit] = k
        free &= ~hit
    return om


def _inside(box: Box, x: NDArray[np.float64]) -> NDArray[np.bool_]:
    ok = np.ones(len(x), dtype=bool)
    for d, (lo, hi) in enumerate(box):
        ok &= (x[:, d] >= lo) & (x[:, d] <= hi)
    return ok


def _best_bound(own: NDArray[np.float64], oth: NDArray[np.float64], side: str, weight: float) -> float | None:
    """The own value that, as the lower ("lo") or upper ("hi") bound, maximises own_in - weight*others_in."""
    if len(own) == 0:
        return None
    cand = np.unique(own)
    o, q = np.sort(own), np.sort(oth)
    if side == "lo":
        n_own = len(o) - np.searchsorted(o, cand, "left")
        n_oth = len(q) - np.searchsorted(q, cand, "left")
        score = n_own - weight * n_oth
        return float(cand[int(np.argmax(score))])  # first max = the smallest bound = the widest window
    n_own = np.searchsorted(o, cand, "right")
    n_oth = np.searchsorted(q, cand, "right")
    score = n_own - weight * n_oth
    return float(cand[len(cand) - 1 - int(np.argmax(score[::-1]))])  # the largest bound among the maxima


def _inside_except(
    lo: NDArray[np.float64], hi: NDArray[np.float64], x: NDArray[np.float64], d: int
) -> NDArray[np.bool_]:
    ok = np.ones(len(x), dtype=bool)
    for e in range(3):
        if e != d:
            ok &= (x[:, e] >= lo[e]) & (x[:, e] <= hi[e])
    return ok


def _inside_arr(
    lo: NDArray[np.float64], hi: NDArray[np.float64], x: NDArray[np.float64]
) -> NDArray[np.bool_]:
    return np.all((x >= lo) & (x <= hi), axis=1)


def _coordinate_search(
    own: NDArray[np.float64],
    others: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    other_weight: float,
    rounds: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    lo, hi = lo.copy(), hi.copy()
    for _ in range(rounds):
        before = (lo.copy(), hi.copy())
        for d in range(3):
            ro, rq = _inside_except(lo, hi, own, d), _inside_except(lo, hi, others, d)
            o, q = own[ro, d], others[rq, d]
            new_lo = _best_bound(o[o <= hi[d]], q[q <= hi[d]], "lo", other_weight)
            if new_lo is not None:
                lo[d] = new_lo
            o2, q2 = own[ro, d], others[rq, d]
            new_hi = _best_bound(o2[o2 >= lo[d]], q2[q2 >= lo[d]], "hi", other_weight)
            if new_hi is not None:
                hi[d] = new_hi
        if np.array_equal(before[0], lo) and np.array_equal(before[1], hi):
            break
    return lo, hi


def fit_box(
    own: NDArray[np.float64],
    others: NDArray[np.float64],
    *,
    none_mm: float,
    trim: float = 0.0,
    other_weight: float = 1.0,
    margin_mm: float = math.inf,
    edge_quantile: float = 0.0,
    rounds: int = 8,
    margin_others: NDArray[np.float64] | None = None,
    dropout: tuple[float, int] | None = None,
) -> Box:
    """One OM's window: a threshold search over its six bounds, then soft maximum-margin bound placement.

    From several starts (the class's range, or its `trim` quantiles, and tighter quantile cores), bound by
    bound until nothing changes, move each bound to the own sample value that maximises (own samples
    inside) - other_weight * (other samples inside); keep the best. Then each bound moves out to the middle
    of the gap between the class's edge (its `edge_quantile` inside the window) and the nearest other
    sample beyond it (within the window in the other two channels), by at most `margin_mm` and never past
    the range limits (0, none_mm): where nothing blocks, the window ends `margin_mm` beyond the data
    (math.inf: at the limit, "don't care"). `margin_others` (default: `others`) are the samples the gaps
    are measured to: fit_windows passes every other condition's samples there, also those an earlier rule
    row captures, so a window keeps its own margin to them instead of leaning on the rule order.
    `dropout` = (the filter's gain, the rule's persistence in ticks): a dropout lifts a filtered reading v
    to v + gain*(none_mm - v), and it decays by (1 - gain) a tick, so another condition's reading below a
    lower bound reaches into the window for the whole persistence unless the bound is above
    v + gain*(none_mm - v)*(1 - gain)**(persist - 1). A lower bound is kept above that reach of the nearest
    other sample below, up to the class's own edge (readings only ever rise in a dropout, so upper bounds
    need no such care).
    """

    def score(lo: NDArray[np.float64], hi: NDArray[np.float64]) -> float:
        return float(_inside_arr(lo, hi, own).sum() - other_weight * _inside_arr(lo, hi, others).sum())

    # Coordinate search from several starts (the class's full range, then ever tighter cores), so a wide
    # start swollen by outliers (IR dropouts pull the filtered values) cannot trap the search.
    best: tuple[float, NDArray[np.float64], NDArray[np.float64]] | None = None
    for q in sorted({trim, 0.05, 0.15, 0.3}):
        lo = np.quantile(own, q, axis=0).astype(np.float64)
        hi = np.quantile(own, 1.0 - q, axis=0).astype(np.float64)
        lo, hi = _coordinate_search(own, others, lo, hi, other_weight, rounds)
        sc = score(lo, hi)
        if best is None or sc > best[0]:
            best = (sc, lo, hi)
    assert best is not None
    _, lo, hi = best
    # Soft margin: each bound sits in the middle between the class's edge, taken at the `edge_quantile`
    # of its samples inside the window (so a few dropout tails do not push it), and the nearest other
    # sample beyond that edge.
    inside = own[_inside_arr(lo, hi, own)]
    if edge_quantile > 0 and len(inside):
        lo = np.maximum(lo, np.quantile(inside, edge_quantile, axis=0))
        hi = np.minimum(hi, np.quantile(inside, 1.0 - edge_quantile, axis=0))
    near = others if margin_others is None else margin_others
    for d in range(3):
        cand = near[_inside_except(lo, hi, near, d), d]
        below = cand[cand < lo[d]]
        above = cand[cand > hi[d]]
        gap_lo = 0.5 * (lo[d] - below.max()) if below.size else math.inf
        gap_hi = 0.5 * (above.min() - hi[d]) if above.size else math.inf
        edge_lo = lo[d]
        lo[d] = max(0.0, lo[d] - min(gap_lo, margin_mm))
        if dropout is not None and below.size:
            gain, persist = dropout
            v = float(below.max())
            reach = v + gain * (none_mm - v) * (1.0 - gain) ** (persist - 1)
            lo[d] = max(lo[d], min(reach + 0.1, edge_lo))
        hi[d] = min(none_mm, hi[d] + min(gap_hi, margin_mm))
    w = [(float(np.clip(lo[d], 0.0, none_mm)), float(np.clip(hi[d], 0.0, none_mm))) for d in range(3)]
    return (w[0], w[1], w[2])


def fit_windows(
    x: NDArray[np.float64],
    om: NDArray[np.int64],
    *,
    none_mm: float,
    trim: float = 0.0,
    other_weight: float = 1.0,
    margin_mm: float = math.inf,
    edge_quantile: float = 0.0,
    dropout: tuple[float, int] | None = None,
) -> dict[int, Box]:
    """Windows per OM 2..5 (only for OMs present in `om`), fitted in rule order: a sample an earlier row
    already captures is out of reach of the later rows, so it neither counts for nor against them in the
    search; the margins are still kept to it (fit_box's margin_others), so a window that borders an
    earlier row's condition does not end right at its samples."""
    windows: dict[int, Box] = {}
    captured = np.zeros(len(x), dtype=bool)
    for k in OMS:
        cls = om == k
        own = x[cls & ~captured]
        if len(own) == 0:
            continue
        windows[k] = fit_box(
            own,
            x[~cls & ~captured],
            none_mm=none_mm,
            trim=trim,
            other_weight=other_weight,
            margin_mm=margin_mm,
            edge_quantile=edge_quantile,
            margin_others=x[~cls],
            dropout=dropout,
        )
        captured |= _inside(windows[k], x)
    return windows


def split_blocks(
    block: NDArray[np.int64], condition: NDArray[np.str_], *, test_fraction: float, seed: int
) -> NDArray[np.bool_]:
    """Seeded held-out mask, stratified by condition: a share `test_fraction` of each condition's blocks."""
    rng = np.random.default_rng(seed)
    test_ids: list[int] = []
    for c in sorted(set(condition.tolist())):
        ids = np.unique(block[condition == c])
        n_test = min(len(ids) - 1, max(1, round(test_fraction * len(ids)))) if len(ids) > 1 else 0
        if n_test > 0:
            test_ids += rng.choice(ids, size=n_test, replace=False).tolist()
    return np.isin(block, np.array(test_ids, dtype=np.int64))


@dataclass(frozen=True)
class Calibration:
    windows: dict[int, Box]  # fitted rows (OMs with data)
    settings: ControllerSettings  # the base settings with the fitted windows applied
    train_accuracy: float
    test_accuracy: float
    n_train: int
    n_test: int
    conditions: tuple[str, ...]  # rows of `confusion`, in CONDITIONS order
    confusion: NDArray[np.int64]  # (conditions, 5): held-out samples of each condition classified as OM 1..5
    sources: tuple[str, ...] = ()
    n_test_tail: int = 0  # held-out samples in a dropout tail (counted in test_accuracy)
    test_accuracy_clean: float = float("nan")  # held-out accuracy without them


def apply_windows(base: ControllerSettings, windows: Mapping[int, Box]) -> ControllerSettings:
    kw: dict[str, float] = {}
    for k, box in windows.items():
        for s, (lo, hi) in enumerate(box):
            kw[f"om{k}_ir{s}_min_mm"] = round(lo, 1)
            kw[f"om{k}_ir{s}_max_mm"] = round(hi, 1)
    out = replace(base, **kw)  # type: ignore[arg-type]
    out.validate()
    return out


def calibrate(
    samples: Samples,
    *,
    base: ControllerSettings | None = None,
    test_fraction: float = 0.3,
    seed: int = 0,
    trim: float = 0.0,
    margin_mm: float = math.inf,
    edge_quantile: float = 0.01,
    sources: Sequence[str] = (),
    dropout_aware: bool = True,
) -> Calibration:
    base = base or ControllerSettings()
    test = split_blocks(samples.block, samples.condition, test_fraction=test_fraction, seed=seed)
    train = ~test
    fit = train if samples.tail is None else train & ~samples.tail
    om = samples.om
    windows = fit_windows(
        samples.x[fit],
        om[fit],
        none_mm=base.mose_none_mm,
        trim=trim,
        margin_mm=margin_mm,
        edge_quantile=edge_quantile,
        dropout=(base.mose_ir_lp_gain, base.mose_persist_ticks) if dropout_aware else None,
    )
    settings = apply_windows(base, windows)
    # Evaluate the rounded table, exactly as the daemon will use it: with the bend-angle neuron's windows
    # (configured, not fitted here) as a fourth feature.
    none, dz = base.mose_none_mm, base.mose_ir1_above_ir0_mm
    bend = np.array([bend_deg(float(a), float(b), none, dz) for a, b in samples.x[:, :2]], dtype=np.float64)
    table: dict[int, Box] = {
        k: (w[0], w[1], w[2], bw)
        for k, w, bw in zip(OMS, settings.mose_windows(), settings.mose_bend_windows(), strict=True)
    }
    pred = classify(table, np.column_stack((samples.x, bend)))
    conds = tuple(c for c in CONDITIONS if c in set(samples.condition.tolist()))
    confusion = np.zeros((len(conds), 5), dtype=np.int64)
    for i, c in enumerate(conds):
        sel = test & (samples.condition == c)
        confusion[i] = np.bincount(pred[sel] - 1, minlength=5)[:5]

    tails = np.zeros(len(om), dtype=bool) if samples.tail is None else samples.tail

    def acc(mask: NDArray[np.bool_]) -> float:
        return float((pred[mask] == om[mask]).mean()) if mask.any() else float("nan")

    return Calibration(
        windows=windows,
        settings=settings,
        train_accuracy=acc(train),
        test_accuracy=acc(test),
        n_train=int(train.sum()),
        n_test=int(test.sum()),
        conditions=conds,
        confusion=confusion,
        sources=tuple(sources),
        n_test_tail=int((test & tails).sum()),
        test_accuracy_clean=acc(test & ~tails),
    )


# ------------------------------------------------------------------------------------------ output


def calibration_toml(cal: Calibration, *, now_utc: dt.datetime | None = None) -> str:
    """The calibration file: a [controller] table with every omK_irS_{min,max}_mm key (comments say how)."""
    when = (now_utc or dt.datetime.now(dt.UTC)).strftime("%Y-%m-%dT%H:%M:%SZ")
    s = cal.settings
    keys = [f"om{k}_ir{i}_{b}_mm" for k in OMS for i in range(3) for b in ("min", "max")]
    table = {key: getattr(s, key) for key in keys}
    missing = [k for k in OMS if k not in cal.windows]
    head = [
        "# MoSe rule thresholds fitted by `avisd calibrate mose` at " + when,
        f"# held-out accuracy {100 * cal.test_accuracy:.2f} % on {cal.n_test} samples "
        f"(train {100 * cal.train_accuracy:.2f} % on {cal.n_train}); conditions: {', '.join(cal.conditions)}",
        f"# filtered IR in mm; {s.mose_none_mm:g} = nothing detected (raw 0); "
        "rows tested OM 2, 3, 4, 5, first match wins",
    ]
    if missing:
        kept = ", ".join(map(str, missing))
        head.append(f"# OM {kept}: no labelled data, kept the base configuration's values")
    head += [f"# source: {src}" for src in cal.sources[:50]]
    return "\n".join(head) + "\n\n" + tomli_w.dumps({"controller": table})


def describe_window(lo: float, hi: float, none_mm: float) -> str:
    if lo <= 0.0 and hi >= none_mm:
        return "any"
    if lo >= none_mm:
        return "nothing"
    tail = " or nothing" if hi >= none_mm else ""
    return f"{lo:.0f}..{min(hi, none_mm):.0f}{tail}"
