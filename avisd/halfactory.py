"""Build the Hal bundle from `[hal] kind`: "real" (the robot), "sim" (MuJoCo world), "emulated" (ptys).

Rules: every back end is imported lazily inside its branch, so the robot never imports MuJoCo and a
missing extra or an unfinished back end is one clear HalFactoryError naming the kind and the fix.
The simulation is selected only by config or by `avisd sim`, never as a fallback.
"""

from __future__ import annotations

import importlib
from typing import Any

from avisd.config import Config
from hal.ports import Clock, Hal


class HalFactoryError(RuntimeError):
    """The configured HAL cannot be built (missing extra or back end); one line for the operator."""


def _import(module: str, kind: str, hint: str) -> Any:
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise HalFactoryError(f'[hal] kind = "{kind}": cannot import {module} ({exc}); {hint}') from None


def build_hal(
    config: Config, clock: Clock, *, scenario: Any = None, seed: int | None = None, trial: int = 0
) -> Hal:
    """The Hal for config.hal.kind; `scenario`/`seed` override [hal] for kind = "sim"."""
    kind = config.hal.kind
    if kind == "sim":
        sim = _import("hal.sim", kind, 'install the sim extra: pip install "avisd[sim]"')
        return sim.make_sim_hal(
            config.hal.scenario if scenario is None else scenario,
            seed=config.hal.seed if seed is None else seed,
            trial=trial,
            clock=clock,
            settings=config.sim,
            joints=config.joints,
        )
    if kind == "real":
        real = _import("hal.real", kind, "the real drivers ship with avisd; is the installation complete?")
        return real.make_real_hal(config, clock=clock)
    if kind == "emulated":
        emulated = _import(
            "hal.emulated", kind, "the device emulators ship with avisd; is the installation complete?"
        )
        return emulated.make_emulated_hal(config, clock=clock)
    raise HalFactoryError(f'[hal] kind = "{kind}": unknown kind, expected "real", "sim" or "emulated"')
