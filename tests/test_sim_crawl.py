"""Open-loop inchworm crawl on the straight pipe through the sim HAL ports (IK from hal/sim/model.py).

Also a benchmark driver: `python -m tests.test_sim_crawl --ticks 20000` prints ticks/s and the speed-up over
real time for a scripted gait through the full HAL (servo read, sensor frame, goal write, magnets per tick).
"""

from __future__ import annotations

import argparse
import asyncio
import itertools
import time

from hal.sim import make_sim_hal
from hal.sim.scenario import parse_scenario
from hal.sim.world import SimWorld
from tests.sim_gait import TICK_S, TickClock, crawl_cycle, home_distance_m


def _run(
    scenario: object, ticks: int | None, cycles: int | None, stride_m: float = 0.06, replace_every: int = 0
) -> dict[str, float]:
    clock = TickClock()
    hal = make_sim_hal(scenario, seed=0, clock=clock)  # type: ignore[arg-type]
    world = hal.world
    assert isinstance(world, SimWorld)
    hal.servos.open()
    hal.magnets.open()
    asyncio.run(hal.sensors.start())
    d0 = home_distance_m(world.settings, world.home_rad)
    min_attached = 2
    gait = itertools.chain.from_iterable(crawl_cycle(world.settings, d0, stride_m) for _ in itertools.count())
    cycle_ticks = sum(1 for _ in crawl_cycle(world.settings, d0, stride_m))
    n = ticks if ticks is not None else (cycles or 1) * cycle_ticks
    t0 = time.perf_counter()
    for k, (goal, magnets) in enumerate(itertools.islice(gait, n)):
        if k and replace_every and k % (replace_every * cycle_ticks) == 0:
            # The open-loop gait has no roll feedback (the robot's AN): a tiny roll grows ~15 % per cycle,
            # so a long benchmark puts the robot back at the start instead of letting it roll off.
            world.place(world.scenario.start_mm)
            hal.servos.open()
        hal.servos.read()
        assert hal.sensors.latest() is not None
        hal.servos.write_goals(goal)
        hal.magnets.set(magnets)
        clock.tick()
        min_attached = min(min_attached, sum(world.feet_attached()))
    wall_s = time.perf_counter() - t0
    outcome = world.check_outcome()
    return {
        "ticks": n,
        "wall_s": wall_s,
        "distance_mm": world.distance_mm(),
        "min_attached": min_attached,
        "fell": float(outcome is not None and outcome[0] == "fell"),
        "sim_s": world.sim_time_s,
    }


def test_open_loop_crawl_advances_on_the_straight_pipe_with_magnets_switching() -> None:
    result = _run("straight", None, cycles=2)
    assert result["distance_mm"] > 100.0  # 2 cycles x 60 mm commanded
    assert result["min_attached"] >= 1
    assert result["fell"] == 0.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--ticks", type=int, default=20_000)
    parser.add_argument("--stride-mm", type=float, default=20.0)
    args = parser.parse_args()
    raw = {
        "segment": [{"length_mm": 12_000.0}],
        "start": {"at_mm": 200.0},
        "goal": {"at_mm": 11_000.0},
        "randomize": {"ir_noise_mm": 2.0},
    }
    result = _run(
        parse_scenario(raw, "bench.toml"),
        args.ticks,
        None,
        stride_m=args.stride_mm / 1000.0,
        replace_every=30,
    )
    rate = result["ticks"] / result["wall_s"]
    print(
        f"{result['ticks']:.0f} ticks in {result['wall_s']:.2f} s wall: {rate:.0f} ticks/s, "
        f"{rate * TICK_S:.0f}x real time; crawled {result['distance_mm']:.0f} mm since the last "
        f"re-placement, "
        f"min attached feet {result['min_attached']:.0f}, fell {bool(result['fell'])}"
    )


if __name__ == "__main__":
    main()
