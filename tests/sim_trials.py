"""One simulated trial through the whole daemon stack, for the scenario tests (issue 5).

Rules: one trial, seed 0 unless told, shipped weights and settings unless a config is given; variants of a
shipped scenario (another bend angle) are written into the test's own tmp directory, never shipped.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from avisd.config import Config
from avisd.simrun import SimOptions, run_trials, sim_config
from tests.conftest import run


def one_trial(scenario: str | Path, *, seed: int = 0, config: Config | None = None) -> dict[str, Any]:
    """The trial dict `avisd sim SCENARIO --json` reports, for a shipped name or a scenario file."""
    from hal.sim import load_scenario

    name = scenario if isinstance(scenario, str) else scenario.stem
    opts = SimOptions(scenario=load_scenario(scenario), scenario_name=name, trials=1, seed=seed)
    result = run(run_trials(config if config is not None else sim_config(Config()), opts))
    return dict(result["trials"][0])


def bend_variant(shipped: str, bend_deg: float, directory: Path, name: str) -> Path:
    """The shipped scenario `shipped` with its bend at `bend_deg`, written to directory/name.toml."""
    import hal.sim.scenarios as shipped_scenarios

    text = (Path(shipped_scenarios.__file__).parent / f"{shipped}.toml").read_text()
    text, n = re.subn(r"(?m)^bend_deg = [-0-9.]+$", f"bend_deg = {bend_deg:.1f}", text)
    assert n == 1, f"{shipped}: expected one bend_deg line, found {n}"
    path = directory / f"{name}.toml"
    path.write_text(text.replace(f'name = "{shipped}"', f'name = "{name}"'))
    return path
