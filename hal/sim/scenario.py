"""Scenario files: a pipeline in one vertical plane, the start, the goal and per-trial randomisation.

Rules:
- Exact keys (issue 3); an unknown key is a ScenarioError naming the file and the key, with a "did you mean".
- No mujoco here: the geometry is plain numbers; hal/sim/model.py turns it into MJCF.
- Conventions (also in the README text of the sim):
  * The pipeline lies in the world x-z plane (x = first crawl direction when level, z up). Segment 1 starts
    at the origin with slope `pitch_deg` (+ rises in the crawl direction; beyond +-90 the crown, the robot's
    side, faces down: an overhang).
  * Segment i >= 2 turns by `bend_deg` from segment i-1: + bends toward the robot's side (concave: the next
    pipe rises in front of a robot on the crown), - bends away (convex).
  * `length_mm` is measured between corners (the intersections of the straight centrelines), as on a pipe
    drawing, so swapping a bevel for an elbow does not move the rest of the pipeline. An elbow replaces the
    corner with an arc of `bend_radius_mm`; its tangent length R*tan(|bend|/2) must fit on both neighbours.
  * Every `at_mm` (flange centre, start, goal) is arc length along the actual centreline from its start.
  * The robot walks on the crown: the side of each segment given by its direction turned +90 degrees.
- Positions computed here are in metres (`_m` suffix), scenario inputs in mm as written.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, replace
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

SCENARIO_PACKAGE = "hal.sim.scenarios"


class ScenarioError(ValueError):
    """A scenario file is missing, malformed or inconsistent; the message names the file and the key."""


@dataclass(frozen=True)
class Segment:
    length_mm: float
    pitch_deg: float = 0.0  # first segment only
    bend_deg: float = 0.0  # segments 2.. only
    joint: str = "bevel"  # "bevel" | "elbow"
    bend_radius_mm: float = 0.0  # elbow only


@dataclass(frozen=True)
class Flange:
    at_mm: float
    outer_diameter_mm: float = 279.0
    thickness_mm: float = 44.0


@dataclass(frozen=True)
class Randomize:
    start_mm: float = 0.0
    ir_noise_mm: float | None = None
    magnet_force_scale: tuple[float, float] = (1.0, 1.0)
    friction_scale: tuple[float, float] = (1.0, 1.0)


@dataclass(frozen=True)
class Piece:
    """One straight run of the centreline (a capsule); arc pieces of elbows are chords."""

    start_m: NDArray[np.float64]  # (3,)
    end_m: NDArray[np.float64]
    s0_m: float  # arc length at start
    s1_m: float


@dataclass(frozen=True)
class Scenario:
    name: str
    path: str
    description: str
    outer_diameter_mm: float
    segments: tuple[Segment, ...]
    flanges: tuple[Flange, ...]
    start_mm: float
    goal_mm: float
    time_limit_s: float
    randomize: Randomize

    @property
    def pipe_radius_m(self) -> float:
        return self.outer_diameter_mm / 2000.0

    def centreline(self) -> tuple[Piece, ...]:
        """The centreline as straight pieces (elbow arcs as chords of <= 4 degrees, at least 12 per elbow)."""
        return _centreline(self)

    @property
    def length_mm(self) -> float:
        return self.centreline()[-1].s1_m * 1000.0


_TOP = {"name", "description", "pipe", "segment", "flange", "start", "goal", "randomize"}
_PIPE = {"outer_diameter_mm"}
_SEGMENT = {"length_mm", "pitch_deg", "bend_deg", "joint", "bend_radius_mm"}
_FLANGE = {"at_mm", "outer_diameter_mm", "thickness_mm"}
_START = {"at_mm"}
_GOAL = {"at_mm", "time_limit_s"}
_RANDOMIZE = {"start_mm", "ir_noise_mm", "magnet_force_scale", "friction_scale"}


def shipped_scenarios() -> list[str]:
    """Names of the scenarios shipped in hal/sim/scenarios/."""
    root = resources.files(SCENARIO_PACKAGE)
    return sorted(p.name[: -len(".toml")] for p in root.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a shipped scenario by name ("exp1-plus90") or a scenario file by path."""
    text: str
    where: str
    candidate = Path(name_or_path)
    if isinstance(name_or_path, Path) or candidate.suffix == ".toml" or "/" in str(name_or_path):
        if not candidate.is_file():
            raise ScenarioError(f"{candidate}: no such scenario file")
        text = candidate.read_text(encoding="utf-8")
        where = str(candidate)
    else:
        name = str(name_or_path)
        res = resources.files(SCENARIO_PACKAGE).joinpath(f"{name}.toml")
        if not res.is_file():
            names = shipped_scenarios()
            hint = difflib.get_close_matches(name, names, n=1)
            extra = f" (did you mean {hint[0]!r}?)" if hint else ""
            raise ScenarioError(f"{name}: no such shipped scenario{extra}; shipped: {', '.join(names)}")
        text = res.read_text(encoding="utf-8")
        where = f"hal/sim/scenarios/{name}.toml"
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: not valid TOML: {exc}") from exc
    return parse_scenario(raw, where)


def with_bend(scenario: Scenario, bend_deg: float) -> Scenario:
    """The scenario with its one bevel turned to bend_deg (`avisd sim --bend-deg`: a sweep over angles
    without writing scenario files). Its name gains the angle, e.g. "exp1-plus90-bend+95"."""
    bends = [i for i, seg in enumerate(scenario.segments) if i > 0 and seg.bend_deg != 0.0]
    if len(bends) != 1:
        raise ScenarioError(
            f"{scenario.path}: --bend-deg needs a scenario with exactly one bend; "
            f"{scenario.name} has {len(bends)}"
        )
    (i,) = bends
    if scenario.segments[i].joint != "bevel":
        raise ScenarioError(f"{scenario.path}: --bend-deg turns a bevel; segment[{i + 1}] is an elbow")
    if not -150.0 <= bend_deg <= 150.0:
        raise ScenarioError(f"--bend-deg: must be within -150..150 degrees, got {bend_deg:g}")
    segments = list(scenario.segments)
    segments[i] = replace(segments[i], bend_deg=bend_deg)
    return replace(scenario, name=f"{scenario.name}-bend{bend_deg:+g}", segments=tuple(segments))


def _check_keys(table: Any, allowed: set[str], where: str, prefix: str) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise ScenarioError(f"{where}: {prefix.rstrip('.') or 'top level'}: must be a table")
    for key in table:
        if key not in allowed:
            hint = difflib.get_close_matches(key, sorted(allowed), n=1)
            extra = f" (did you mean {hint[0]!r}?)" if hint else f" (allowed: {', '.join(sorted(allowed))})"
            raise ScenarioError(f"{where}: {prefix}{key}: unknown key{extra}")
    return table


def _num(
    table: dict[str, Any],
    key: str,
    where: str,
    prefix: str,
    default: float | None = None,
    lo: float | None = None,
    hi: float | None = None,
) -> float:
    if key not in table:
        if default is None:
            raise ScenarioError(f"{where}: {prefix}{key}: missing")
        return default
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(f"{where}: {prefix}{key}: must be a number, got {value!r}")
    v = float(value)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ScenarioError(f"{where}: {prefix}{key}: must be within [{lo}, {hi}], got {v}")
    return v


def _pair(table: dict[str, Any], key: str, where: str, prefix: str) -> tuple[float, float]:
    if key not in table:
        return (1.0, 1.0)
    value = table[key]
    if (
        not isinstance(value, list)
        or len(value) != 2
        or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)
    ):
        raise ScenarioError(f"{where}: {prefix}{key}: must be [low, high], got {value!r}")
    lo, hi = float(value[0]), float(value[1])
    if not 0.0 < lo <= hi <= 10.0:
        raise ScenarioError(f"{where}: {prefix}{key}: need 0 < low <= high <= 10, got {value!r}")
    return (lo, hi)


def parse_scenario(raw: dict[str, Any], where: str) -> Scenario:
    """Validate a parsed TOML document into a Scenario; `where` names the file in error messages."""
    _check_keys(raw, _TOP, where, "")
    name = raw.get("name", Path(where).stem)
    if not isinstance(name, str) or not name:
        raise ScenarioError(f"{where}: name: must be a non-empty string")
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(f"{where}: description: must be a string")
    pipe = _check_keys(raw.get("pipe", {}), _PIPE, where, "pipe.")
    od_mm = _num(pipe, "outer_diameter_mm", where, "pipe.", 168.3, 20.0, 1000.0)

    seg_tables = raw.get("segment")
    if not isinstance(seg_tables, list) or not seg_tables:
        raise ScenarioError(f"{where}: segment: need at least one [[segment]]")
    segments: list[Segment] = []
    for i, tab in enumerate(seg_tables):
        p = f"segment[{i + 1}]."
        _check_keys(tab, _SEGMENT, where, p)
        length = _num(tab, "length_mm", where, p, None, 1.0, 100_000.0)
        if i == 0:
            for key in ("bend_deg", "joint", "bend_radius_mm"):
                if key in tab:
                    raise ScenarioError(
                        f"{where}: {p}{key}: not allowed on the first segment (it has no joint before it)"
                    )
            pitch = _num(tab, "pitch_deg", where, p, 0.0, -180.0, 180.0)
            segments.append(Segment(length_mm=length, pitch_deg=pitch))
            continue
        if "pitch_deg" in tab:
            raise ScenarioError(f"{where}: {p}pitch_deg: first segment only; later segments set bend_deg")
        bend = _num(tab, "bend_deg", where, p, None, -150.0, 150.0)
        joint = tab.get("joint", "bevel")
        if joint not in ("bevel", "elbow"):
            raise ScenarioError(f"{where}: {p}joint: must be 'bevel' or 'elbow', got {joint!r}")
        radius = 0.0
        if joint == "elbow":
            radius = _num(tab, "bend_radius_mm", where, p, None, od_mm / 2 + 1.0, 10_000.0)
        elif "bend_radius_mm" in tab:
            raise ScenarioError(f"{where}: {p}bend_radius_mm: only for joint = 'elbow'")
        segments.append(Segment(length_mm=length, bend_deg=bend, joint=joint, bend_radius_mm=radius))
    # Elbow tangents must fit on both neighbours (at most half of each, so two elbows can share one).
    for i, seg in enumerate(segments):
        if seg.joint == "elbow":
            t_mm = seg.bend_radius_mm * math.tan(math.radians(abs(seg.bend_deg)) / 2)
            for j in (i - 1, i):
                if t_mm > segments[j].length_mm / 2 + 1e-9:
                    raise ScenarioError(
                        f"{where}: segment[{i + 1}].bend_radius_mm: the elbow's tangent length {t_mm:.0f} mm "
                        f"does not fit "
                        f"on segment[{j + 1}] (length_mm {segments[j].length_mm:.0f}, at most half of it)"
                    )

    flange_tables = raw.get("flange", [])
    if not isinstance(flange_tables, list):
        raise ScenarioError(f"{where}: flange: must be an array of tables [[flange]]")
    flanges: list[Flange] = []
    for i, tab in enumerate(flange_tables):
        p = f"flange[{i + 1}]."
        _check_keys(tab, _FLANGE, where, p)
        fod = _num(tab, "outer_diameter_mm", where, p, 279.0, od_mm + 2.0, 2000.0)
        flanges.append(
            Flange(
                at_mm=_num(tab, "at_mm", where, p, None, 0.0, 100_000.0),
                outer_diameter_mm=fod,
                thickness_mm=_num(tab, "thickness_mm", where, p, 44.0, 1.0, 500.0),
            )
        )

    start = _check_keys(raw.get("start", {}), _START, where, "start.")
    goal = _check_keys(raw.get("goal", {}), _GOAL, where, "goal.")
    rnd = _check_keys(raw.get("randomize", {}), _RANDOMIZE, where, "randomize.")
    randomize = Randomize(
        start_mm=_num(rnd, "start_mm", where, "randomize.", 0.0, 0.0, 1000.0),
        ir_noise_mm=_num(rnd, "ir_noise_mm", where, "randomize.", 0.0, 0.0, 100.0)
        if "ir_noise_mm" in rnd
        else None,
        magnet_force_scale=_pair(rnd, "magnet_force_scale", where, "randomize."),
        friction_scale=_pair(rnd, "friction_scale", where, "randomize."),
    )
    sc = Scenario(
        name=name,
        path=where,
        description=description,
        outer_diameter_mm=od_mm,
        segments=tuple(segments),
        flanges=tuple(flanges),
        start_mm=_num(start, "at_mm", where, "start.", 200.0, 0.0, 100_000.0),
        goal_mm=_num(goal, "at_mm", where, "goal.", None, 0.0, 100_000.0),
        time_limit_s=_num(goal, "time_limit_s", where, "goal.", 600.0, 1.0, 100_000.0),
        randomize=randomize,
    )
    total_mm = sc.length_mm
    for i, fl in enumerate(sc.flanges):
        if fl.at_mm > total_mm:
            raise ScenarioError(
                f"{where}: flange[{i + 1}].at_mm: beyond the pipeline's end ({total_mm:.0f} mm), "
                f"got {fl.at_mm}"
            )
    if sc.goal_mm > total_mm:
        raise ScenarioError(
            f"{where}: goal.at_mm: beyond the pipeline's end ({total_mm:.0f} mm), got {sc.goal_mm}"
        )
    if sc.start_mm - sc.randomize.start_mm < 0.0:
        raise ScenarioError(
            f"{where}: start.at_mm: start minus randomize.start_mm must not be before the pipe's start"
        )
    return sc


def _direction(angle_rad: float) -> NDArray[np.float64]:
    return np.array([math.cos(angle_rad), 0.0, math.sin(angle_rad)])


def _centreline(sc: Scenario) -> tuple[Piece, ...]:
    """Straight pieces of the centreline, in order, with arc length."""
    # Corners first: vertex i is where segment i ends (vertex 0 = origin).
    headings = []
    angle = math.radians(sc.segments[0].pitch_deg)
    for i, seg in enumerate(sc.segments):
        if i > 0:
            angle += math.radians(seg.bend_deg)
        headings.append(angle)
    vertices = [np.zeros(3)]
    for seg, heading in zip(sc.segments, headings, strict=True):
        vertices.append(vertices[-1] + _direction(heading) * seg.length_mm / 1000.0)
    # Straight runs trimmed by the elbow tangents at both ends; arcs in between.
    pts: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = []
    cursor = vertices[0]
    for i, _seg in enumerate(sc.segments):
        nxt = sc.segments[i + 1] if i + 1 < len(sc.segments) else None
        end = vertices[i + 1]
        if nxt is not None and nxt.joint == "elbow":
            bend = math.radians(nxt.bend_deg)
            r_m = nxt.bend_radius_mm / 1000.0
            t_m = r_m * math.tan(abs(bend) / 2)
            d_in = _direction(headings[i])
            arc_start = end - d_in * t_m
            pts.append((cursor, arc_start))
            # Centre of the arc: to the left (+90 deg) of the direction for a + bend, to the right for -.
            sign = 1.0 if bend > 0 else -1.0
            normal = _direction(headings[i] + sign * math.pi / 2)
            centre = arc_start + normal * r_m
            n_chords = max(12, math.ceil(abs(math.degrees(bend)) / 4.0))
            prev = arc_start
            for k in range(1, n_chords + 1):
                phi = headings[i] + bend * k / n_chords
                point = centre - _direction(phi + sign * math.pi / 2) * r_m
                pts.append((prev, point))
                prev = point
            cursor = prev
        else:
            pts.append((cursor, end))
            cursor = end
    pieces: list[Piece] = []
    s = 0.0
    for a, b in pts:
        length = float(np.linalg.norm(b - a))
        if length < 1e-9:
            continue
        pieces.append(Piece(start_m=a, end_m=b, s0_m=s, s1_m=s + length))
        s += length
    return tuple(pieces)


@dataclass(frozen=True)
class Centreline:
    """Vectorised centreline queries: point at arc length, tangent, crown normal, projection."""

    a_m: NDArray[np.float64]  # (n, 3) piece starts
    b_m: NDArray[np.float64]  # (n, 3) piece ends
    s0_m: NDArray[np.float64]  # (n,)
    length_m: NDArray[np.float64]  # (n,)

    @classmethod
    def of(cls, sc: Scenario) -> Centreline:
        pieces = sc.centreline()
        a = np.array([p.start_m for p in pieces])
        b = np.array([p.end_m for p in pieces])
        return cls(
            a_m=a, b_m=b, s0_m=np.array([p.s0_m for p in pieces]), length_m=np.linalg.norm(b - a, axis=1)
        )

    @property
    def total_m(self) -> float:
        return float(self.s0_m[-1] + self.length_m[-1])

    def frame_at(self, s_m: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(point, tangent, crown normal) at arc length s (clamped to the pipeline)."""
        s_m = min(max(s_m, 0.0), self.total_m)
        i = int(np.searchsorted(self.s0_m, s_m, side="right") - 1)
        i = min(max(i, 0), len(self.s0_m) - 1)
        t = (self.b_m[i] - self.a_m[i]) / self.length_m[i]
        point = self.a_m[i] + t * (s_m - self.s0_m[i])
        normal = np.array([-t[2], 0.0, t[0]])  # tangent turned +90 deg in the x-z plane
        return point, t, normal

    # The piece vectors and squared lengths, computed once (the ground truth projects every tick).
    @cached_property
    def _ab_m(self) -> NDArray[np.float64]:
        return self.b_m - self.a_m  # (n, 3)

    @cached_property
    def _length2_m2(self) -> NDArray[np.float64]:
        return self.length_m**2  # (n,)

    @cached_property
    def _normal_m(self) -> NDArray[np.float64]:
        t = self._ab_m / self.length_m[:, None]  # unit tangents, (n, 3)
        return np.column_stack((-t[:, 2], np.zeros(len(t)), t[:, 0]))  # as frame_at's crown normal

    def project_s(self, points_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """Arc length of the nearest centreline point for each of (k, 3) points."""
        ab = self._ab_m
        rel = points_m[:, None, :] - self.a_m[None, :, :]  # (k, n, 3)
        u = np.clip(np.einsum("knj,nj->kn", rel, ab) / self._length2_m2, 0.0, 1.0)
        dist2 = np.add.reduce((rel - ab[None, :, :] * u[:, :, None]) ** 2, axis=2)  # = np.sum, no wrapper
        i = dist2.argmin(axis=1)
        rows = np.arange(len(points_m))
        return np.asarray(self.s0_m[i] + u[rows, i] * self.length_m[i], dtype=np.float64)

    def project(self, p_m: NDArray[np.float64]) -> tuple[float, float]:
        """(arc length of the nearest centreline point, signed offset along the crown normal there)."""
        ab = self._ab_m
        u = np.clip(np.einsum("ij,ij->i", p_m - self.a_m, ab) / self._length2_m2, 0.0, 1.0)
        nearest = self.a_m + ab * u[:, None]
        dist2 = np.add.reduce((p_m - nearest) ** 2, axis=1)
        i = int(dist2.argmin())
        offset_m = float(np.dot(p_m - nearest[i], self._normal_m[i]))
        return float(self.s0_m[i] + u[i] * self.length_m[i]), offset_m
