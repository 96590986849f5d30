"""One simulated trial through the whole daemon stack, for the scenario tests (issue 5).

Rules: one trial (trial 0 of seed 0 unless told), shipped weights and settings unless a config is given;
variants of a shipped scenario (another bend angle) are built in memory with hal.sim.with_bend, never
shipped.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from avisd.config import Config
from avisd.daemon import IAMNCController
from avisd.simrun import SimOptions, run_trial, sim_config
from tests.conftest import run


def one_trial(
    scenario: str | Path | Any, *, seed: int = 0, trial: int = 0, config: Config | None = None
) -> dict[str, Any]:
    """The trial dict `avisd sim SCENARIO --json` reports as trial `trial` of `--seed seed` (the same draw):
    a shipped name, a scenario file or a Scenario."""
    from hal.sim import load_scenario

    if isinstance(scenario, str | Path):
        sc = load_scenario(scenario)
        name = scenario if isinstance(scenario, str) else scenario.stem
    else:
        sc, name = scenario, scenario.name
    cfg = config if config is not None else sim_config(Config())
    opts = SimOptions(scenario=sc, scenario_name=name, trials=1, seed=seed)
    return dict(run(run_trial(cfg, opts, trial, controller=IAMNCController(cfg.controller))))


def bend_variant(shipped: str, bend_deg: float) -> Any:
    """The shipped scenario `shipped` with its one bevel at `bend_deg` (what `avisd sim --bend-deg` runs)."""
    from hal.sim import load_scenario, with_bend

    return with_bend(load_scenario(shipped), bend_deg)
