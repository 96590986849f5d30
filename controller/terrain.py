"""LoCo's pipe model: one bend between the feet, fitted from the pose the feet are seated in (pure math).

Rules:
- Pure functions of floats, like controller/loco.py; the caller (controller/core.py) keeps the state.
- Arc positions are along the pipe's top line, in m, measured from the bend (negative before it, positive
  after it); pitch is the second segment's slope against the first, in rad (+ = rising: a concave corner,
  - = falling: a convex one). theta 0 means "no bend known": the pipe is straight and LoCo's relative pose
  is (d, 0, 0) exactly as without a model.
- A foot's sole centre at arc a sits on the first segment (pitch 0) for a <= 0, on the second (pitch theta)
  for a > 0. Its pads lie +-pad_x along the sole, so a foot whose centre lands within pad_x of the bend
  bridges it (concave: both ends touch, the middle, where the inductive sensor is, stays off the steel);
  `landing_arc` moves such a landing clear. A seated foot follows `point`; a front foot in its swing
  follows `swing_point`, which turns it toward the new pipe and lifts it over the corner.
- Relative pose = the front sole in the hind-sole frame, the (x, z, pitch) of `loco.fk` / `loco.ik_pose`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Terrain:
    """LoCo's pipe model and touch-down offsets (controller/core.py keeps one in its State).

    theta: the bend's pitch (0 = none known: a straight pipe); a_hind / a_front: the feet's arcs from it (m);
    dx: spacing offset added to the CPG's (m), dx_goal: where dx goes while a foot swings; dz / pitch: the
    relative pose's offsets from the model (m, rad: a straight fit's residue, a waiting foot's tip);
    bridge: ticks a waiting foot was stuck (touching at toe and heel, or its press blocked); restep: the tick
    of its new step (0 = none); landing: the foot in a touch-down wait (0 none, 1 front, 2 hind), wait: its
    ticks, toe_mm / heel_mm: its filtered toe and heel IRs; fresh: a wait has just ended, so the next seated
    tick fits the model to the measured pose; primed: the bend was read ahead by the frontal IRs (MoSe
    leaves it to LoCo); seat: the foot that landed and is not yet seated (0 none, 1 front, 2 hind).
    """

    theta: float = 0.0
    a_hind: float = 0.0
    a_front: float = 0.0
    dx: float = 0.0
    dx_goal: float = 0.0
    dz: float = 0.0
    pitch: float = 0.0
    bridge: int = 0
    restep: int = 0
    landing: int = 0
    wait: int = 0
    toe_mm: float = 0.0
    heel_mm: float = 0.0
    fresh: bool = False
    primed: bool = False
    seat: int = 0


def point(a_m: float, theta_rad: float) -> tuple[float, float, float]:
    """(x, z, pitch) of the sole centre at arc a in the frame of the first segment, the bend at the origin."""
    if a_m <= 0.0 or theta_rad == 0.0:
        return a_m, 0.0, 0.0
    return a_m * math.cos(theta_rad), a_m * math.sin(theta_rad), theta_rad


def swing_point(a_m: float, theta_rad: float, reach_m: float) -> tuple[float, float, float]:
    """(x, z, pitch) of a swinging foot's sole centre at arc a over a concave bend: `point`, except while
    one end of the foot (reach_m from the centre along the sole) would be past the bend and the other not
    (|a| < reach_m). There the pitch blends linearly from the first segment's to the second's, and the
    centre rises until both ends clear both segments (the ground max(0, x) tan(theta) is convex, so a sole
    whose two ends clear it clears it everywhere): the toe does not run into the rising pipe."""
    if theta_rad <= 0.0 or reach_m <= 0.0 or abs(a_m) >= reach_m:
        return point(a_m, theta_rad)
    p = theta_rad * (a_m + reach_m) / (2.0 * reach_m)
    x = a_m if a_m <= 0.0 else a_m * math.cos(theta_rad)
    slope = math.tan(theta_rad)
    cp, sp = reach_m * math.cos(p), reach_m * math.sin(p)
    z = max(max(0.0, x + cp) * slope - sp, max(0.0, x - cp) * slope + sp, point(a_m, theta_rad)[1])
    return x, z, p


def relative_pose(
    a_hind_m: float, a_front_m: float, theta_rad: float, front_reach_m: float = 0.0
) -> tuple[float, float, float]:
    """The front sole at arc a_front in the frame of the hind sole at arc a_hind; a front foot in its swing
    (front_reach_m > 0) follows `swing_point` over a concave bend."""
    hx, hz, hp = point(a_hind_m, theta_rad)
    fx, fz, fp = swing_point(a_front_m, theta_rad, front_reach_m)
    dx, dz = fx - hx, fz - hz
    c, s = math.cos(hp), math.sin(hp)
    return dx * c + dz * s, -dx * s + dz * c, fp - hp


def fit(x_m: float, z_m: float, pitch_rad: float, min_pitch_rad: float) -> tuple[float, float, float] | None:
    """(theta, a_hind, a_front) of the one-bend pipe on which the hind sole lies on the first segment and the
    front sole at the measured relative pose (x, z, pitch); None when the pose shows no bend (|pitch| below
    min_pitch) or no bend between the feet fits it (the bend would lie behind the hind or ahead of the
    front)."""
    if abs(pitch_rad) < min_pitch_rad:
        return None
    s_m = z_m / math.sin(pitch_rad)  # the front's arc past the bend
    bend_m = x_m - s_m * math.cos(pitch_rad)  # the bend's distance ahead of the hind
    if s_m <= 0.0 or bend_m < 0.0:
        return None
    return pitch_rad, -bend_m, s_m


def landing_arc(a_land_m: float, clear_m: float, prefer_past: bool) -> float:
    """The arc a foot lands at: a_land, or moved just clear of the bend when within clear_m of it (past the
    bend when prefer_past, else before it)."""
    if abs(a_land_m) >= clear_m:
        return a_land_m
    return clear_m if prefer_past else -clear_m
