"""Figures from recordings: the paper's Fig. 10(b) for any run, a side view of simulated runs, Fig. 4(a).

Rules:
- matplotlib is the optional `plot` extra: it is imported inside the functions, never at module import,
  and only through the object-oriented API (Figure + the Agg canvas): no pyplot, no global state, no
  display needed. A missing matplotlib raises PlotUnavailable with the install hint.
- Everything is drawn from the recording's columns (avisd/telemetry.py), looked up by name; a panel whose
  columns are missing says so instead of failing, so a recording without a controller trace still plots.
- Columns used: `mose.om` (OM); `sisnK.*` (SISN K activity: a heatmap of the state neurons, `sisnK.sN` or
  the controller's even `sisnK.nN`, else every `sisnK.*` column); `mn.M0..M5` (motor neurons; fall back
  to `goal.MK_rad`); `magnet.front` / `magnet.hind` (gait diagram: attached = blue, detached = white);
  `world.<point>.x_m` / `.z_m` (side view: a chain through the points in column order, x-z plane).
- Transitions are the ticks where OM leaves 1; each is marked on every panel in its SISN's colour.

API:
    plot_run(recording, out_png, *, ticks=None, scenario=None, tick_range=None, title=None) -> Path
    plot_mose_scatter(samples, windows, out_png, *, none_mm=400.0, title=None) -> Path
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from avisd.telemetry import load as load_recording
from avisd.telemetry import load_meta
from hal.ports import JOINT_NAMES

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from avisd.calibrate import Box, Samples

# Colours of the paper's Fig. 10(b) / Fig. 3: OM -> the SISN it activates.
OM_COLOURS: dict[int, str] = {1: "#1b7837", 2: "#9acd32", 3: "#2ca02c", 4: "#e377c2", 5: "#7b3294"}
# SISN k's colour: its OM's (SISN4, DEV 8, runs OM 2 at +135: the +135 condition's yellow).
SISN_COLOURS: tuple[str, ...] = (*(OM_COLOURS[k + 2] for k in range(4)), "#e6c300")
OM_LABELS: dict[int, str] = {1: "crawl (LoCo)", 2: "SISN0", 3: "SISN1", 4: "SISN2", 5: "SISN3"}
# Fig. 4(a) colours per condition.
CONDITION_COLOURS: dict[str, str] = {
    "normal": "#222222",
    "obstacle": "#7b3294",
    "plus45": "#1f77b4",
    "plus135": "#e6c300",
    "plus90": "#98df8a",
    "minus45": "#f781bf",
}
EM_BLUE = "#1f4fbf"
MODE_COLOURS: dict[str, str] = {
    "RUN": "#a6dba0",
    "HOLD": "#d9d9d9",
    "STOPPING": "#fee08b",
    "ESTOP": "#fdae61",
    "FAULT": "#f46d43",
}


class PlotUnavailable(RuntimeError):
    """matplotlib is not installed (the `plot` extra)."""


def _figure(width_in: float, height_in: float) -> Figure:
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - the test extra installs matplotlib
        raise PlotUnavailable("plots need matplotlib: pip install 'avisd[plot]'") from exc
    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, out_png: str | Path, dpi: int) -> Path:
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    return out


# ------------------------------------------------------------------------------------------ run data


def om_segments(om: NDArray[np.float64]) -> list[tuple[int, int, int]]:
    """(start index, end index exclusive, OM) of every stretch with OM != 1 (NaN counts as no change)."""
    v = np.where(np.isfinite(om), np.round(om), 1).astype(np.int64)
    segs: list[tuple[int, int, int]] = []
    i, n = 0, len(v)
    while i < n:
        if v[i] != 1:
            j = i
            while j < n and v[j] == v[i]:
                j += 1
            segs.append((i, j, int(v[i])))
            i = j
        else:
            i += 1
    return segs


def _on_runs(on: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(start, length) index runs where `on` is true."""
    if len(on) == 0:
        return []
    d = np.diff(np.concatenate(([0], on.astype(np.int8), [0])))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1)
    return [(int(s), int(e - s)) for s, e in zip(starts, ends, strict=True)]


def sisn_columns(names: Sequence[str], k: int) -> list[str]:
    """State-neuron columns of SISN k in state order: `sisnK.sN`, else the even `sisnK.nN` (the controller
    alternates state n0, n2, ... and output n1, n3, ... neurons), else every `sisnK.*` column."""
    state = [n for n in names if re.fullmatch(rf"sisn{k}\.s\d+", n)]
    if state:
        return sorted(state, key=lambda n: int(n.rsplit(".s", 1)[1]))
    even = [n for n in names if re.fullmatch(rf"sisn{k}\.n\d*[02468]", n)]
    if even:
        return sorted(even, key=lambda n: int(n.rsplit(".n", 1)[1]))
    return [n for n in names if n.startswith(f"sisn{k}.")]


def world_points(names: Sequence[str]) -> list[str]:
    """Point names with both world.<point>.x_m and world.<point>.z_m columns, in column order."""
    pts: list[str] = []
    for n in names:
        m = re.fullmatch(r"world\.(.+)\.x_m", n)
        if m and f"world.{m.group(1)}.z_m" in names:
            pts.append(m.group(1))
    return pts


def _col(a: NDArray[Any], name: str) -> NDArray[np.float64] | None:
    if a.dtype.names is None or name not in a.dtype.names:
        return None
    return np.asarray(a[name], dtype=np.float64)


def default_pose_ticks(a: NDArray[Any], n: int = 6) -> list[int]:
    """Ticks for the side view: the start, each transition's start, two inside and end, the end (<= 12)."""
    ticks = np.asarray(a["tick"])
    idx = {0, len(a) - 1}
    om = _col(a, "mose.om")
    if om is not None:
        for s, e, _ in om_segments(om):  # start, two poses inside (the climb itself), end
            e = min(e, len(a) - 1)
            idx.update((s, s + (e - s) // 3, s + 2 * (e - s) // 3, e))
    if len(idx) < n:
        idx.update(np.linspace(0, len(a) - 1, n).astype(int).tolist())
    chosen = sorted(idx)
    if len(chosen) > 12:
        chosen = [chosen[i] for i in np.linspace(0, len(chosen) - 1, 12).astype(int)]
    return [int(ticks[i]) for i in chosen]


# ------------------------------------------------------------------------------------------ Fig. 10(b)


def plot_run(
    recording: str | Path,
    out_png: str | Path,
    *,
    ticks: Sequence[int] | None = None,
    scenario: Any = None,
    tick_range: tuple[int, int] | None = None,
    title: str | None = None,
    dpi: int = 110,
) -> Path:
    """Draw the Fig. 10(b) panels (and the side view when the run has world columns) to `out_png`.

    `ticks`: ticks for the side view (default: start, transitions, end). `scenario`: a hal.sim Scenario or
    a scenario name/path for the pipeline (default: the recording's sidecar metadata "scenario").
    `tick_range`: (first, last) ticks to draw.
    """
    a = load_recording(recording)
    if tick_range is not None:
        t = np.asarray(a["tick"])
        a = a[(t >= tick_range[0]) & (t <= tick_range[1])]
    if len(a) == 0:
        raise ValueError(f"{recording}: no rows to plot")
    names = list(a.dtype.names or ())
    meta = load_meta(recording)
    pts = world_points(names)
    has_side = bool(pts)
    # SISN0..3 (the paper's), and SISN4 (DEV 8, +135) where the recording has its columns
    sisn = [sisn_columns(names, k) for k in range(5)]
    if not sisn[4]:
        sisn = sisn[:4]
    n_s = len(sisn)
    run = _col(a, "mose.sisn")

    heights = [0.3, 1.2] + [1.0] * n_s + [0.7] * 6 + [0.8]
    n_rows = len(heights)
    from matplotlib.ticker import MaxNLocator

    pose_ticks = (list(ticks) if ticks else default_pose_ticks(a)) if has_side else []
    # The side view is drawn to scale: give it the height its zoomed extent needs at the figure's width.
    side_in = _side_height_in(a, pts, pose_ticks, width_in=12.0) if has_side else 0.0
    fig = _figure(13.0, 14.0 + side_in)
    outer = fig.add_gridspec(
        2 if has_side else 1, 1, height_ratios=[14.0, side_in] if has_side else None, hspace=0.02
    )
    grid = outer[0].subgridspec(n_rows, 1, height_ratios=heights, hspace=0.08)
    axes: list[Axes] = []
    for r in range(n_rows):
        axes.append(fig.add_subplot(grid[r], sharex=axes[0] if axes else None))
    x = np.asarray(a["tick"], dtype=np.float64)

    # Supervisor mode (the controller only runs, and the trace only exists, in RUN)
    ax = axes[0]
    modes = np.char.decode(np.asarray(a["mode"]).astype("S8"), "ascii", "replace")
    changes = np.flatnonzero(np.concatenate(([True], modes[1:] != modes[:-1])))
    for n, start in enumerate(changes.tolist()):
        end = int(changes[n + 1]) if n + 1 < len(changes) else len(x)
        m = str(modes[start])
        ax.broken_barh([(x[start], x[end - 1] - x[start] + 1)], (0, 1), facecolors=MODE_COLOURS.get(m, "0.6"))
        if (end - start) > 0.04 * len(x):
            ax.text(x[start], 0.5, f" {m}", fontsize=7, va="center", ha="left")
    ax.set_yticks([])
    ax.set_ylim(0, 1)
    ax.set_ylabel("mode", rotation=0, labelpad=16)

    # OM
    ax = axes[1]
    om = _col(a, "mose.om")
    segs = om_segments(om) if om is not None else []
    if om is not None:
        ax.step(x, om, where="post", color="black", lw=1.0)
        ax.set_ylim(0.5, 5.5)
        ax.set_yticks([1, 2, 3, 4, 5])
    else:
        _missing(ax, "no mose.om column (controller trace absent)")
    ax.set_ylabel("OM")

    # SISN0..3: state neurons in the SISN's colour while its OM is on, light grey while it idles (an idle
    # SISN rests in its last state neuron, which would otherwise draw a black bar along the whole run)
    for k in range(n_s):
        ax = axes[2 + k]
        cols = sisn[k]
        colour = SISN_COLOURS[k]
        if cols:
            img = np.stack([np.nan_to_num(np.asarray(a[c], dtype=np.float64)) for c in cols])
            if run is not None:
                active = np.round(np.nan_to_num(run, nan=-1.0)) == k
            else:
                active = (
                    np.round(np.nan_to_num(om, nan=1.0)) == k + 2 if om is not None else np.ones(len(x), bool)
                )
            ax.imshow(
                _sisn_rgba(img, active, colour),
                aspect="auto",
                interpolation="nearest",
                origin="lower",
                extent=(x[0], x[-1] + 1, -0.5, len(cols) - 0.5),
            )
            rows = _tick_rows(len(cols))
            ax.set_yticks(rows, [_state_label(cols[r]) for r in rows])
            ax.tick_params(axis="y", labelsize=6)
        else:
            _missing(ax, f"no sisn{k}.* columns")
            ax.set_yticks([])
        ax.set_ylabel(f"SISN{k}", color=colour, rotation=0, labelpad=18)

    # M0..M5
    for i, j in enumerate(JOINT_NAMES):
        ax = axes[2 + n_s + i]
        mn = _col(a, f"mn.{j}")
        goal = _col(a, f"goal.{j}_rad")
        present = _col(a, f"present.{j}_rad")
        if present is not None and np.isfinite(present).any():
            ax.plot(x, present, color="0.7", lw=0.8)
        if mn is not None and np.isfinite(mn).any():
            ax.plot(x, mn, color="#d62728", lw=1.0)
        elif goal is not None:
            ax.plot(x, goal, color="#d62728", lw=1.0)
        ax.set_ylabel(f"{j}\n(rad)", rotation=0, labelpad=16, fontsize=8, va="center")
        ax.tick_params(axis="y", labelsize=7)
        ax.yaxis.set_major_locator(MaxNLocator(3))

    # Gait diagram
    ax = axes[2 + n_s + 6]
    for row, foot in enumerate(("front", "hind")):
        on = _col(a, f"magnet.{foot}")
        if on is None:
            continue
        y = 1 - row
        ax.broken_barh(
            [(x[0], x[-1] - x[0] + 1)], (y - 0.4, 0.8), facecolors="white", edgecolors="0.5", lw=0.5
        )
        runs = _on_runs(on > 0.5)
        ax.broken_barh([(x[s], x[s + n - 1] - x[s] + 1) for s, n in runs], (y - 0.4, 0.8), facecolors=EM_BLUE)
    ax.set_yticks([1, 0], ["front", "hind"])
    ax.set_ylim(-0.6, 1.6)
    ax.set_ylabel("EM")
    ax.set_xlabel("tick")

    # Transitions on every panel
    for s, e, k in segs:
        for ax in axes:
            ax.axvspan(x[s], x[min(e, len(x) - 1)], color=OM_COLOURS.get(k, "0.5"), alpha=0.12, lw=0)
            ax.axvline(x[s], color=OM_COLOURS.get(k, "0.5"), ls="--", lw=1.0)
        axes[1].annotate(
            OM_LABELS.get(k, f"OM {k}"),
            (x[s], 5.3),
            fontsize=7,
            color=OM_COLOURS.get(k, "0.3"),
            ha="left",
            va="top",
        )
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    axes[0].set_xlim(x[0], x[-1] + 1)

    head = title or f"{Path(recording).name}: OM, SISN activity, motor commands, gait"
    if meta.get("scenario"):
        head += f"  (scenario {meta['scenario']})"
    axes[0].set_title(head, fontsize=10, loc="left")

    if has_side:
        sc = _scenario(scenario if scenario is not None else meta.get("scenario"))
        side = fig.add_subplot(outer[1])
        draw_side_view(side, a, pts, pose_ticks, sc)
        for ax in axes:
            for pt in pose_ticks:
                ax.axvline(float(pt), color="0.3", lw=0.5, ls=":")
    return _save(fig, out_png, dpi)


def _sisn_rgba(img: NDArray[np.float64], active: NDArray[np.bool_], colour: str) -> NDArray[np.float64]:
    """RGBA for a SISN raster: opacity = activity / max; its colour where `active` (per tick), grey else."""
    from matplotlib.colors import to_rgb

    v = np.clip(img / max(1e-9, float(img.max()) if img.size else 1.0), 0.0, 1.0)
    rgba = np.zeros((*img.shape, 4))
    rgba[..., :3] = np.where(active[None, :, None], np.array(to_rgb(colour)), np.array([0.55, 0.55, 0.55]))
    rgba[..., 3] = np.where(active[None, :], v, 0.35 * v)
    return rgba


def _tick_rows(n: int) -> list[int]:
    """Rows to label on a SISN raster: about four, always the first and the last."""
    step = max(1, round((n - 1) / 3)) if n > 1 else 1
    rows = list(range(0, n, step))
    if rows[-1] != n - 1:
        rows.append(n - 1)
    return rows


def _state_label(column: str) -> str:
    """`sisn3.n12` or `sisn3.s12` -> `s12`: the name `avisd sim` uses for the state (sisnK.sN)."""
    return "s" + re.split(r"\.[sn]", column, maxsplit=1)[-1] if re.search(r"\.[sn]\d+$", column) else column


SIDE_PAD_M = 0.25  # margin around the robot's poses in the side view


def _pose_extent(
    a: NDArray[Any], pts: Sequence[str], pose_ticks: Sequence[int]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(lo, hi) x-z corners of the robot's points over the chosen ticks (inf/-inf if none)."""
    ticks = np.asarray(a["tick"])
    idx = [int(i) for i in np.searchsorted(ticks, pose_ticks) if i < len(a)]
    lo, hi = np.array([np.inf, np.inf]), np.array([-np.inf, -np.inf])
    for i in idx:
        xs = np.array([a[f"world.{p}.x_m"][i] for p in pts], dtype=np.float64)
        zs = np.array([a[f"world.{p}.z_m"][i] for p in pts], dtype=np.float64)
        if np.isfinite(xs).any() and np.isfinite(zs).any():
            lo = np.fmin(lo, [np.nanmin(xs), np.nanmin(zs)])
            hi = np.fmax(hi, [np.nanmax(xs), np.nanmax(zs)])
    return lo, hi


def _side_height_in(
    a: NDArray[Any], pts: Sequence[str], pose_ticks: Sequence[int], *, width_in: float
) -> float:
    lo, hi = _pose_extent(a, pts, pose_ticks)
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        return 4.5
    span = hi - lo + 2 * SIDE_PAD_M
    return float(np.clip(width_in * span[1] / span[0] + 0.8, 2.5, 10.0))  # + title and x labels


def _missing(ax: Axes, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=8, color="0.4")


def _scenario(spec: Any) -> Any:
    """A Scenario from an object, a name or a path; None if it cannot be loaded (side view without pipe)."""
    if spec is None or hasattr(spec, "centreline"):
        return spec
    try:
        from hal.sim.scenario import load_scenario
    except ImportError:
        return None
    try:
        return load_scenario(str(spec))
    except (ValueError, OSError):
        return None


def _pipe_outline(ax: Axes, sc: Any) -> None:
    pieces = sc.centreline()
    r = float(sc.pipe_radius_m)
    pts = np.array([pieces[0].start_m] + [p.end_m for p in pieces])
    ax.plot(pts[:, 0], pts[:, 2], color="0.55", lw=0.8, ls="-.", label="centreline")
    for p in pieces:
        a, b = np.asarray(p.start_m), np.asarray(p.end_m)
        t = (b - a) / max(float(np.linalg.norm(b - a)), 1e-9)
        nrm = np.array([-t[2], 0.0, t[0]])
        quad = np.array([a + r * nrm, b + r * nrm, b - r * nrm, a - r * nrm])
        ax.fill(quad[:, 0], quad[:, 2], color="0.85", lw=0)
    for fl in getattr(sc, "flanges", ()):
        s_m = fl.at_mm / 1000.0
        for p in pieces:
            if p.s0_m <= s_m <= p.s1_m:
                a, b = np.asarray(p.start_m), np.asarray(p.end_m)
                t = (b - a) / max(float(np.linalg.norm(b - a)), 1e-9)
                nrm = np.array([-t[2], 0.0, t[0]])
                c = a + t * (s_m - p.s0_m)
                rf, ht = fl.outer_diameter_mm / 2000.0, fl.thickness_mm / 2000.0
                quad = np.array(
                    [
                        c - ht * t + rf * nrm,
                        c + ht * t + rf * nrm,
                        c + ht * t - rf * nrm,
                        c - ht * t - rf * nrm,
                    ]
                )
                ax.fill(quad[:, 0], quad[:, 2], color="0.6", lw=0)
                break


def draw_side_view(ax: Axes, a: NDArray[Any], pts: Sequence[str], pose_ticks: Sequence[int], sc: Any) -> None:
    """The robot as a chain through its world points at each chosen tick, over the pipeline (x-z plane)."""
    if sc is not None:
        _pipe_outline(ax, sc)
    ticks = np.asarray(a["tick"])
    try:
        from matplotlib import colormaps

        cmap = colormaps["viridis"]
    except ImportError:  # pragma: no cover
        cmap = None
    om = _col(a, "mose.om")
    lo = np.array([np.inf, np.inf])
    hi = -lo
    for n, t in enumerate(pose_ticks):
        i = int(np.searchsorted(ticks, t))
        if i >= len(a) or ticks[i] != t:
            continue
        xs = np.array([a[f"world.{p}.x_m"][i] for p in pts], dtype=np.float64)
        zs = np.array([a[f"world.{p}.z_m"][i] for p in pts], dtype=np.float64)
        if not np.isfinite(xs).any():
            continue
        lo = np.fmin(lo, [np.nanmin(xs), np.nanmin(zs)])
        hi = np.fmax(hi, [np.nanmax(xs), np.nanmax(zs)])
        colour = cmap(n / max(1, len(pose_ticks) - 1)) if cmap is not None else "C0"
        ax.plot(xs, zs, "-o", color=colour, lw=2.0, ms=3)
        lab = f"{t}"
        if om is not None and np.isfinite(om[i]):
            lab += f" (OM {round(float(om[i]))})"
        ax.annotate(
            lab,
            (xs[len(xs) // 2], zs[len(zs) // 2]),
            fontsize=7,
            color=colour,
            xytext=(4, 6 + 9 * (n % 4)),
            textcoords="offset points",
        )
    if np.isfinite(lo).all():  # zoom on the robot, with the pipe around it
        pad = SIDE_PAD_M
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title("side view at ticks " + ", ".join(str(t) for t in pose_ticks), fontsize=9, loc="left")


# ------------------------------------------------------------------------------------------ Fig. 4(a)


def plot_mose_scatter(
    samples: Samples,
    windows: Mapping[int, Box],
    out_png: str | Path,
    *,
    none_mm: float = 400.0,
    title: str | None = None,
    max_points: int = 3000,
    dpi: int = 110,
) -> Path:
    """Filtered IR0/IR1/IR2 of each labelled condition in three projections, with the fitted windows."""
    from matplotlib.patches import Rectangle

    fig = _figure(15.0, 5.2)
    axs = [fig.add_subplot(1, 3, i + 1) for i in range(3)]
    pairs = ((0, 1), (0, 2), (1, 2))
    rng = np.random.default_rng(0)
    band = 0.06 * none_mm  # "nothing" (the filtered reading at none_mm) is drawn as a jittered band above
    top = none_mm + 2 * band

    def shown(v: NDArray[np.float64]) -> NDArray[np.float64]:
        nothing = v >= none_mm - 0.5
        jitter = rng.uniform(-0.35, 0.35, len(v)) * band
        return np.where(nothing, none_mm + band + jitter, v)

    def edge(v: float) -> float:
        return top if v >= none_mm else v

    conds = [c for c in CONDITION_COLOURS if c in set(samples.condition.tolist())]
    for c in conds:
        sel = np.flatnonzero(samples.condition == c)
        if len(sel) > max_points:
            sel = rng.choice(sel, max_points, replace=False)
        for ax, (p, q) in zip(axs, pairs, strict=True):
            ax.scatter(
                shown(samples.x[sel, p]),
                shown(samples.x[sel, q]),
                s=4,
                alpha=0.5,
                color=CONDITION_COLOURS[c],
                label=c,
            )
    for ax, (p, q) in zip(axs, pairs, strict=True):
        for k, box in windows.items():
            (x0, x1), (y0, y1) = box[p], box[q]
            colour = OM_COLOURS.get(k, "0.3")
            ax.add_patch(
                Rectangle(
                    (x0, y0), edge(x1) - x0, edge(y1) - y0, fill=False, lw=1.5, ls="--", edgecolor=colour
                )
            )
            ax.annotate(
                f"OM {k}",
                (x0, edge(y1)),
                xytext=(3, -3),
                textcoords="offset points",
                fontsize=7,
                color=colour,
                va="top",
            )
        ax.set_xlim(-band / 2, top)
        ax.set_ylim(-band / 2, top)
        ticks = [t for t in np.arange(0.0, none_mm, 100.0)] + [none_mm + band]
        labels = [f"{t:g}" for t in ticks[:-1]] + ["none"]
        ax.set_xticks(ticks, labels)
        ax.set_yticks(ticks, labels)
        ax.axvline(none_mm, color="0.85", lw=0.6)
        ax.axhline(none_mm, color="0.85", lw=0.6)
        ax.set_xlabel(f"filtered ir{p} (mm)")
        ax.set_ylabel(f"filtered ir{q} (mm)")
    axs[0].legend(fontsize=7, markerscale=3, loc="lower right")
    axs[0].set_title(
        title or "MoSe calibration (Fig. 4(a)): labelled IR data and fitted OM windows",
        fontsize=10,
        loc="left",
    )
    return _save(fig, out_png, dpi)
