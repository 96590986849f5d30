"""The simulated world: AVIS-II on a steel pipeline in MuJoCo, behind the same HAL ports as the real robot.

Rules:
- mujoco is imported under hal/sim/ only, and only when a world is built (this module imports it lazily,
  so `hal.sim.settings` and `hal.sim.scenario` load without the sim extra).
- `make_sim_hal` returns a `hal.ports.Hal` whose `world` is the SimWorld (ground truth for the runner;
  the daemon's logic never touches it). Physics time == the injected clock's time, from the moment the
  HAL is made (the world's epoch).
- What is modelled and what is not: see hal/sim/world.py and hal/sim/model.py (module headers).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from hal.ports import Clock, Hal
from hal.settings import JointSettings
from hal.sim.scenario import Scenario, ScenarioError, load_scenario, shipped_scenarios, with_bend
from hal.sim.settings import SimSettings

if TYPE_CHECKING:
    from hal.sim.world import SimWorld

__all__ = [
    "Scenario",
    "ScenarioError",
    "SimSettings",
    "load_scenario",
    "make_sim_hal",
    "make_world",
    "shipped_scenarios",
    "with_bend",
]


def make_world(
    scenario: Scenario | str | Path,
    *,
    seed: int = 0,
    trial: int = 0,
    settings: SimSettings | None = None,
    joints: Mapping[str, JointSettings] | None = None,
    epoch_s: float = 0.0,
) -> SimWorld:
    """A placed, settled SimWorld for one trial (raises ScenarioError if the start is not placeable)."""
    from hal.sim.world import SimWorld

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    return SimWorld(sc, settings, seed=seed, trial=trial, joints=joints, epoch_s=epoch_s)


def make_sim_hal(
    scenario: Scenario | str | Path,
    *,
    seed: int = 0,
    trial: int = 0,
    clock: Clock,
    settings: SimSettings | None = None,
    joints: Mapping[str, JointSettings] | None = None,
) -> Hal:
    """The simulated HAL for one trial; randomisation is drawn from (seed, trial) deterministically."""
    from hal.sim.parts import SimMagnets, SimSensorBoard, SimServoBus

    world = make_world(scenario, seed=seed, trial=trial, settings=settings, joints=joints, epoch_s=clock())
    return Hal(
        servos=SimServoBus(world, clock),
        sensors=SimSensorBoard(world, clock),
        magnets=SimMagnets(world, clock),
        world=world,
    )
