"""Sim physics: magnets hold (and fail) on a vertical pipe, stall torque and overload, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from hal.sim.scenario import parse_scenario
from hal.sim.settings import SimSettings
from hal.sim.world import OVERLOAD_BIT, SimWorld

VERTICAL = {
    "segment": [{"length_mm": 2000.0, "pitch_deg": 90.0}],
    "start": {"at_mm": 300.0},
    "goal": {"at_mm": 1500.0},
}
LEVEL = {"segment": [{"length_mm": 2000.0}], "start": {"at_mm": 300.0}, "goal": {"at_mm": 1500.0}}
NOMINAL_N = SimSettings().magnet_force_n


def _hold_on_one_foot(force_n: float, holding: str) -> tuple[float, tuple[str, str] | None]:
    """Release one magnet on the vertical pipe; (slide of the holding foot in mm, outcome) after 2 s."""
    world = SimWorld(parse_scenario(VERTICAL, "vertical.toml"), SimSettings(magnet_force_n=force_n))
    k = 0 if holding == "front" else 1
    before = world.feet_s_mm()[k]
    world.set_magnets((holding == "front", holding == "hind"))
    world.step_ticks(60)
    return before - world.feet_s_mm()[k], world.check_outcome()


@pytest.mark.parametrize("holding", ["hind", "front"])
def test_one_foot_at_nominal_force_holds_the_robot_on_a_vertical_pipe(holding: str) -> None:
    slide_mm, outcome = _hold_on_one_foot(NOMINAL_N, holding)
    assert abs(slide_mm) < 2.0
    assert outcome is None


@pytest.mark.parametrize("holding", ["hind", "front"])
def test_one_foot_at_a_third_of_nominal_force_does_not_hold(holding: str) -> None:
    slide_mm, outcome = _hold_on_one_foot(NOMINAL_N / 3, holding)
    assert slide_mm > 50.0
    assert outcome is not None and outcome[0] == "fell"


def test_a_servo_cannot_exceed_its_stall_torque() -> None:
    world = SimWorld(parse_scenario(LEVEL, "level.toml"), SimSettings())
    goal = world.present_rad()
    goal[2] = 2.25  # fold the apex hard while both feet are attached: M2 pushes against the magnets
    world.set_goals(goal)
    world.step_ticks(30)
    assert world.peak_torque_nm[2] == pytest.approx(world.stall_nm[2], rel=0.02)
    assert np.all(world.peak_torque_nm <= world.stall_nm * 1.0001)
    assert world.present_rad()[2] < 2.0  # it could not get there


def test_a_joint_held_at_stall_trips_overload_and_goes_limp() -> None:
    world = SimWorld(parse_scenario(LEVEL, "level.toml"), SimSettings(overload_s=0.5))
    goal = world.present_rad()
    goal[2] = 2.25
    world.set_goals(goal)
    world.step_ticks(30)  # 1 s at stall
    state = world.joint_state()
    assert state.hardware_error_raw[2] & OVERLOAD_BIT
    assert state.torque_on[2] is False
    assert all(state.torque_on[j] for j in (0, 1, 3, 4, 5))
    world.step_ticks(3)
    assert abs(world.data.actuator_force[world._act[2]]) < 1e-9


def test_reboot_clears_overload_and_re_adopts_the_joint() -> None:
    world = SimWorld(parse_scenario(LEVEL, "level.toml"), SimSettings(overload_s=0.5))
    goal = world.present_rad()
    goal[2] = 2.25
    world.set_goals(goal)
    world.step_ticks(30)
    world.reboot(2)
    state = world.joint_state()
    assert state.hardware_error_raw[2] == 0 and state.torque_on[2] is True
    assert world.goal_rad[2] == pytest.approx(world.present_rad()[2])


def test_goals_are_clamped_to_the_joint_limits() -> None:
    world = SimWorld(parse_scenario(LEVEL, "level.toml"), SimSettings(), place=False)
    world.set_goals(np.array([1.0, -2.0, 3.0, 0.0, 1.0, -1.0]))
    # hal's limits: the published ones, but M0 to +0.03 rad (SISN0's "+" reach bins, sisn0.toml DEV 7o)
    assert world.goal_rad.tolist() == pytest.approx([0.03, -1.4, 2.25, 0.0, 0.8, 0.0])


def test_the_setpoint_moves_no_faster_than_the_profile_velocity() -> None:
    world = SimWorld(parse_scenario(LEVEL, "level.toml"), SimSettings(profile_velocity_rad_s=1.0))
    goal = world.present_rad()
    goal[0] = -1.0  # yaw the body 1 rad on the hind foot: 1 s at 1 rad/s
    world.set_goals(goal)
    world.step_ticks(15)  # 0.5 s
    assert world.setpoint_rad[0] == pytest.approx(-0.5, abs=0.04)


def _scripted_run(seed: int) -> tuple[float, tuple[float, float], bytes]:
    raw = dict(
        LEVEL,
        randomize={
            "start_mm": 30.0,
            "magnet_force_scale": [0.8, 1.2],
            "friction_scale": [0.8, 1.2],
            "ir_noise_mm": 2.0,
        },
    )
    world = SimWorld(parse_scenario(raw, "det.toml"), SimSettings(), seed=seed, trial=1)
    goal = world.present_rad()
    world.set_magnets((False, True))
    goal[1] -= 0.2
    world.set_goals(goal)
    world.step_ticks(40)
    frame = world.sensor_frame(received_s=0.0)
    return world.distance_mm(), world.feet_s_mm(), world.data.qpos.tobytes() + repr(frame.ir_mm).encode()


def test_the_same_seed_gives_the_same_run_twice() -> None:
    assert _scripted_run(5) == _scripted_run(5)


def test_a_different_seed_draws_a_different_trial() -> None:
    assert _scripted_run(5)[1] != _scripted_run(6)[1]
