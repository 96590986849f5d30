"""LoCo building blocks: SPN, SO(2) CPG, VRN, AN, IK/FK and the magnet pattern (scalar math, no state).

Rules:
- Pure functions of floats; the caller keeps the state. Plain `math` is used because every signal here is a
  scalar and numpy's per-call overhead would dominate the 100 us tick budget.
- Joint frame as in the paper: a pitch joint's positive direction folds the chain downward; each pitch joint
  reads the geometric angle plus a fixed offset (ControllerSettings m1/m2/m4_offset_rad, neural.md 6.6).
- Planar kinematics in the hind-sole frame: x forward along the hind sole, z up its normal; the origin is the
  sole point under the M1 axis. IK returns the elbow-up solution with the front sole parallel to the hind.
"""

from __future__ import annotations

import math

# VRN constants of the Manoonpong lab (gorobots_edu utils/ann-library/vrn.cpp; neural.md 2.2).
VRN_A = 1.7246
VRN_B = -2.48285
VRN_C = 0.5


def cpg_step(o1: float, o2: float, w11: float, w12: float) -> tuple[float, float]:
    """SO(2) oscillator o[t+1] = tanh(W o[t]), W = alpha*[[cos phi, sin phi], [-sin phi, cos phi]]."""
    return math.tanh(w11 * o1 + w12 * o2), math.tanh(-w12 * o1 + w11 * o2)


def cpg_weights(alpha: float, period_ticks: float) -> tuple[float, float]:
    phi = 2.0 * math.pi / period_ticks
    return alpha * math.cos(phi), alpha * math.sin(phi)


def cpg_amplitude(alpha: float, period_ticks: float) -> float:
    """Radius of the SO(2) limit cycle (max |o1| once settled), found by running the oscillator."""
    w11, w12 = cpg_weights(alpha, period_ticks)
    o1, o2 = 0.2, 0.0
    n = math.ceil(period_ticks)
    for _ in range(20 * n):
        o1, o2 = cpg_step(o1, o2, w11, w12)
    amp = 0.0
    for _ in range(n + 1):
        o1, o2 = cpg_step(o1, o2, w11, w12)
        amp = max(amp, math.hypot(o1, o2))
    return amp


def vrn(x: float, y: float) -> float:
    """Velocity regulating network: out ~ x*y for |x| <= 1, |y| <= 0.3 (4 hidden tanh neurons)."""
    s, d = VRN_A * (x + y), VRN_A * (x - y)
    h = math.tanh(s + VRN_B) + math.tanh(-s + VRN_B) - math.tanh(d + VRN_B) - math.tanh(-d + VRN_B)
    return math.tanh(VRN_C * h)


def lowpass(prev: float, x: float, gain: float) -> float:
    return prev + gain * (x - prev)


def deadband(x: float, width: float) -> float:
    if x > width:
        return x - width
    if x < -width:
        return x + width
    return 0.0


def ik(
    d_m: float, dz_m: float, l1: float, l2: float, h: float, off: tuple[float, float, float]
) -> tuple[float, float, float]:
    """(M1, M2, M4) in rad that put the front sole at (d, dz) in the hind-sole frame, parallel to it."""
    # M1 axis at (0, h); M4 axis at (d, dz + h) because the front sole is parallel (pitch 0).
    dist = math.hypot(d_m, dz_m)
    dist = min(max(dist, abs(l1 - l2) + 1e-6), l1 + l2 - 1e-6)
    c1 = (l1 * l1 + dist * dist - l2 * l2) / (2.0 * l1 * dist)
    e1 = math.atan2(dz_m, d_m) + math.acos(max(-1.0, min(1.0, c1)))
    px, pz = l1 * math.cos(e1), l1 * math.sin(e1)
    e2 = math.atan2(dz_m - pz, d_m - px)
    return -e1 + off[0], e1 - e2 + off[1], e2 + off[2]


def ik_pose(
    d_m: float,
    dz_m: float,
    pitch_rad: float,
    l1: float,
    l2: float,
    h: float,
    off: tuple[float, float, float],
) -> tuple[float, float, float]:
    """(M1, M2, M4) in rad that put the front sole at (d, dz) in the hind-sole frame, pitched by pitch_rad
    (+ = front toe up against the hind sole, the fk pitch). pitch 0 is `ik` exactly."""
    if pitch_rad == 0.0:
        return ik(d_m, dz_m, l1, l2, h, off)
    # M4 axis = sole point + h along the front sole's normal; solve the 2-link chain to it, then M4 turns
    # the sole to the pitch.
    ax, az = d_m - h * math.sin(pitch_rad), dz_m + h * math.cos(pitch_rad) - h
    m1, m2, m4 = ik(ax, az, l1, l2, h, off)
    return m1, m2, m4 - pitch_rad


def fk(
    m1: float, m2: float, m4: float, l1: float, l2: float, h: float, off: tuple[float, float, float]
) -> tuple[float, float, float]:
    """Front sole (x, z, pitch) in the hind-sole frame from (M1, M2, M4) in rad."""
    e1 = -(m1 - off[0])
    e2 = e1 - (m2 - off[1])
    ef = e2 - (m4 - off[2])
    x4 = l1 * math.cos(e1) + l2 * math.cos(e2)
    z4 = h + l1 * math.sin(e1) + l2 * math.sin(e2)
    return x4 + h * math.sin(ef), z4 - h * math.cos(ef), ef


def magnets(o2n: float, overlap: float) -> tuple[bool, bool]:
    """(front, hind) from the normalised 2nd CPG output; both hold while |o2n| < overlap, never both off."""
    return o2n < overlap, o2n > -overlap


def swing_lift(o2n: float, overlap: float, lift_m: float) -> float:
    """dz of the front sole relative to the hind: + while the front swings (o2n > overlap), - for the hind."""
    if o2n > overlap:
        return lift_m * (o2n - overlap) / (1.0 - overlap)
    if o2n < -overlap:
        return lift_m * (o2n + overlap) / (1.0 - overlap)
    return 0.0
