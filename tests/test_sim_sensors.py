"""Sim sensors: IR rays against analytic distances, 0 beyond range, inductive steel, IMU roll convention."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from hal.sim.scenario import parse_scenario
from hal.sim.settings import SimSettings
from hal.sim.world import SimWorld

EXACT = SimSettings(ir_noise_mm=0.0, ir_dropout=0.0, imu_noise_rad=0.0)
R_M = 0.168_3 / 2


def _world(raw: dict, at_mm: float) -> SimWorld:
    world = SimWorld(parse_scenario(raw, "test.toml"), EXACT, place=False)
    world.place(at_mm, settle=False)
    return world


def _ir0_x_m(world: SimWorld) -> float:
    return float(world.data.site_xpos[world.model.site("ir0").id][0])


@pytest.mark.parametrize("hind_mm", [250.0, 350.0, 450.0, 550.0])
def test_forward_ir_reads_the_analytic_distance_to_a_flange_face(hind_mm: float) -> None:
    raw = {
        "segment": [{"length_mm": 2000.0}],
        "flange": [{"at_mm": 1000.0, "thickness_mm": 44.0}],
        "goal": {"at_mm": 1500.0},
    }
    world = _world(raw, hind_mm)
    expected_mm = (1.0 - 0.022 - _ir0_x_m(world)) * 1000.0
    frame = world.sensor_frame(received_s=0.0)
    assert 0 < expected_mm < 400
    assert frame.ir_mm[0] == pytest.approx(expected_mm, abs=2.0)


@pytest.mark.parametrize("hind_mm", [700.0, 800.0, 900.0])
def test_forward_ir_reads_the_analytic_distance_to_a_plus90_bend(hind_mm: float) -> None:
    raw = {
        "segment": [{"length_mm": 1500.0}, {"length_mm": 1000.0, "bend_deg": 90.0}],
        "goal": {"at_mm": 1400.0},
    }
    world = _world(raw, hind_mm)
    expected_mm = (1.5 - R_M - _ir0_x_m(world)) * 1000.0  # the vertical pipe's face toward the robot
    assert 0 < expected_mm < 400
    assert world.sensor_frame(received_s=0.0).ir_mm[0] == pytest.approx(expected_mm, abs=2.0)


def test_down_ir_reads_the_analytic_distance_to_the_crown() -> None:
    world = _world({"segment": [{"length_mm": 2000.0}], "goal": {"at_mm": 1500.0}}, 500.0)
    z = float(world.data.site_xpos[world.model.site("ir2").id][2])
    expected_mm = (z - R_M) * math.sqrt(2) * 1000.0  # 45 degrees down onto the crown line
    assert world.sensor_frame(received_s=0.0).ir_mm[2] == pytest.approx(expected_mm, abs=2.0)


def test_ir_reads_zero_when_nothing_is_within_400_mm() -> None:
    world = _world({"segment": [{"length_mm": 3000.0}], "goal": {"at_mm": 1500.0}}, 500.0)
    ir = world.sensor_frame(received_s=0.0).ir_mm
    assert ir[0] == 0.0 and ir[1] == 0.0  # forward and up: open pipe ahead


def test_rays_do_not_see_the_robot_itself() -> None:
    world = _world({"segment": [{"length_mm": 3000.0}], "goal": {"at_mm": 1500.0}}, 500.0)
    # Move the hind toe sensor 200 mm up, over the hind ankle housing: its ray must pass the robot's own
    # housing and read the pipe below, not the housing.
    site = world.model.site("ir5").id
    world.model.site_pos[site] = (0.0, 0.0, 0.2)
    mujoco.mj_forward(world.model, world.data)
    world.invalidate()
    z = float(world.data.site_xpos[site][2])
    assert world.ir_true_mm()[5] == pytest.approx((z - R_M) * 1000.0, abs=1.0)


def test_inductive_sensors_report_steel_on_the_pipe_and_none_when_lifted() -> None:
    world = _world({"segment": [{"length_mm": 3000.0}], "goal": {"at_mm": 1500.0}}, 500.0)
    assert world.sensor_frame(received_s=0.0).steel == (True, True)
    world.data.qpos[2] += 0.01  # lift the whole robot 10 mm
    mujoco.mj_forward(world.model, world.data)
    world.invalidate()
    assert world.sensor_frame(received_s=0.0).steel == (False, False)


def _roll_root(world: SimWorld, roll_rad: float) -> None:
    """Rotate the placed robot by roll_rad about the hind foot's forward axis (the pipe axis when level)."""
    q = world.data.qpos[3:7].copy()
    r = np.zeros(4)
    mujoco.mju_axisAngle2Quat(r, np.array([1.0, 0.0, 0.0]), roll_rad)
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, q, r)  # body-frame rotation about the foot's own x axis
    world.data.qpos[3:7] = out
    mujoco.mj_forward(world.model, world.data)
    world.invalidate()


@pytest.mark.parametrize("roll_deg", [-15.0, 5.0, 10.0])
def test_imu_roll_reads_back_a_known_roll_with_right_side_down_positive(roll_deg: float) -> None:
    world = _world({"segment": [{"length_mm": 2000.0}], "goal": {"at_mm": 1500.0}}, 500.0)
    _roll_root(world, math.radians(roll_deg))
    assert world.roll_true_rad() == pytest.approx(math.radians(roll_deg), abs=1e-6)
    pads = world.model
    right = world.data.geom_xpos[pads.geom("hind_foot_pad1").id][2]  # y = -pad_y: the right side
    left = world.data.geom_xpos[pads.geom("hind_foot_pad0").id][2]
    assert (right < left) == (roll_deg > 0)


def test_imu_roll_ignores_the_pitch_of_the_links() -> None:
    world = _world({"segment": [{"length_mm": 2000.0}], "goal": {"at_mm": 1500.0}}, 500.0)
    _roll_root(world, math.radians(10.0))
    world.data.qpos[
        world._qadr[1]
    ] = -1.3  # link1 pitched up strongly: the IMU at the hind module must not care
    mujoco.mj_forward(world.model, world.data)
    world.invalidate()
    assert world.roll_true_rad() == pytest.approx(math.radians(10.0), abs=1e-6)


def test_ir_noise_is_seeded() -> None:
    raw = {"segment": [{"length_mm": 2000.0}], "goal": {"at_mm": 1500.0}, "randomize": {"ir_noise_mm": 3.0}}
    frames = []
    for _ in range(2):
        world = SimWorld(parse_scenario(raw, "n.toml"), SimSettings(), seed=7, trial=2)
        frames.append(world.sensor_frame(0.0).ir_mm)
    other = SimWorld(parse_scenario(raw, "n.toml"), SimSettings(), seed=8, trial=2).sensor_frame(0.0).ir_mm
    assert frames[0] == frames[1]
    assert other != frames[0]


@pytest.mark.parametrize("hind_mm", [540.0, 570.0, 600.0])
def test_down_ir_reads_the_analytic_distance_to_a_convex_elbow(hind_mm: float) -> None:
    raw = {
        "segment": [
            {"length_mm": 1000.0},
            {"length_mm": 1000.0, "bend_deg": -45.0, "joint": "elbow", "bend_radius_mm": 229.0},
        ],
        "goal": {"at_mm": 1500.0},
    }
    world = _world(raw, hind_mm)
    site = world.model.site("ir2").id
    o = world.data.site_xpos[site][[0, 2]]
    d = np.array([1.0, -1.0]) / math.sqrt(2)
    # The extrados in the x-z plane: a circle about the elbow's centre, radius R + r.
    arc_start_x = 1.0 - 0.229 * math.tan(math.radians(22.5))
    c = np.array([arc_start_x, -0.229])
    rho = 0.229 + R_M
    f = o - c
    b = float(f @ d)
    u = -b - math.sqrt(b * b - (float(f @ f) - rho * rho))  # first hit of the ray with the circle
    hit = o + u * d
    assert hit[0] > arc_start_x  # the ray really lands on the elbow, not on the straight before it
    assert world.sensor_frame(received_s=0.0).ir_mm[2] == pytest.approx(u * 1000.0, abs=2.0)


def test_the_inductive_sensor_reports_steel_only_where_the_world_counts_the_foot_attached() -> None:
    # The interlock takes IND as "attached": a sensor that switches farther out than the magnet holds would
    # let the controller release the other foot while this one is not attached.
    s = SimSettings()
    assert s.inductive_range_mm <= s.attach_gap_mm
    force_n = (
        s.magnet_force_n
        * ((s.magnet_full_gap_mm + s.magnet_gap_scale_mm) / (s.inductive_range_mm + s.magnet_gap_scale_mm))
        ** 2
    )
    assert force_n > 4.5 * 9.81  # it still carries the robot's weight at the switching gap


def test_a_placed_robot_touches_the_pipe_with_its_soles_only() -> None:
    world = _world({"segment": [{"length_mm": 3000.0}], "goal": {"at_mm": 1500.0}}, 500.0)
    assert world.body_contacts() == ()


def test_a_robot_pushed_into_the_pipe_reports_its_housings_touching_it() -> None:
    world = _world({"segment": [{"length_mm": 3000.0}], "goal": {"at_mm": 1500.0}}, 500.0)
    world.data.qpos[2] -= 0.06  # sink the whole robot 60 mm: the ankle housings meet the pipe
    mujoco.mj_forward(world.model, world.data)
    world.invalidate()
    hits = world.body_contacts()
    assert hits and all("_pad" not in g and "_plate" not in g for g in hits), hits


def test_sole_positions_follow_the_robot() -> None:
    world = _world({"segment": [{"length_mm": 3000.0}], "goal": {"at_mm": 1500.0}}, 500.0)
    before = world.sole_pos_m()
    world.data.qpos[0] += 0.012
    mujoco.mj_forward(world.model, world.data)
    assert np.allclose(world.sole_pos_m() - before, [[0.012, 0.0, 0.0]] * 2, atol=1e-9)
