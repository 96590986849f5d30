"""Open-loop inchworm gait over the sim HAL ports: planar IK from hal/sim/model.py's conventions.

Rules:
- A test helper and benchmark driver, not a controller: fixed phases, no sensing, both feet parallel.
- Speaks only the hal.ports interfaces (servos, magnets, sensors) plus a virtual clock it owns.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hal.sim.settings import SimSettings

TICK_S = 1.0 / 30.0


@dataclass
class TickClock:
    """A virtual clock advanced by the driver, one 30 Hz tick at a time."""

    now_s: float = 0.0

    def __call__(self) -> float:
        return self.now_s

    def tick(self) -> None:
        self.now_s += TICK_S


def ik(s: SimSettings, dx_m: float, dz_m: float, beta_rad: float = 0.0) -> NDArray[np.float64]:
    """Joint goals M0..M5 with the front M4 axis at (dx, dz) from the hind M1 axis (hind-foot frame)."""
    L = s.link_length_m
    dist = math.hypot(dx_m, dz_m)
    c = math.acos(min(1.0, dist / (2 * L)))
    phi = math.atan2(dz_m, dx_m)
    a1, a2 = phi + c, phi - c
    return np.array(
        [0.0, -a1 - s.m1_offset_rad, (a1 - a2) - s.m2_offset_rad, 0.0, (a2 - beta_rad) - s.m4_offset_rad, 0.0]
    )


def home_distance_m(s: SimSettings, home_rad: NDArray[np.float64]) -> float:
    a1 = -(home_rad[1] + s.m1_offset_rad)
    return 2 * s.link_length_m * math.cos(a1)


def crawl_cycle(
    s: SimSettings, d0_m: float, stride_m: float, *, lift_m: float = 0.025, press_m: float = 0.004
) -> Iterator[tuple[NDArray[np.float64], tuple[bool, bool]]]:
    """One inchworm cycle as (goal, magnets) per tick: front swings forward, then hind is dragged up."""
    d1 = d0_m + stride_m

    def move(
        a: tuple[float, float], b: tuple[float, float], n: int, mags: tuple[bool, bool]
    ) -> Iterator[tuple[NDArray[np.float64], tuple[bool, bool]]]:
        for k in range(1, n + 1):
            u = k / n
            yield ik(s, a[0] + (b[0] - a[0]) * u, a[1] + (b[1] - a[1]) * u), mags

    hind_only, front_only, both = (False, True), (True, False), (True, True)
    yield from move((d0_m, 0.0), (d0_m, 0.0), 4, hind_only)  # release the front magnet
    yield from move((d0_m, 0.0), (d0_m, lift_m), 12, hind_only)
    yield from move((d0_m, lift_m), (d1, lift_m), 24, hind_only)
    yield from move((d1, lift_m), (d1, -press_m), 12, hind_only)
    yield from move((d1, -press_m), (d1, -press_m), 8, both)  # front magnet on, both attached
    yield from move((d1, -press_m), (d1, 0.0), 4, front_only)  # release the hind magnet
    yield from move((d1, 0.0), (d1, -lift_m), 12, front_only)
    yield from move((d1, -lift_m), (d0_m, -lift_m), 24, front_only)
    yield from move((d0_m, -lift_m), (d0_m, press_m), 12, front_only)
    yield from move((d0_m, press_m), (d0_m, press_m), 8, both)
