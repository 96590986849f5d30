"""MJCF builder: AVIS-II (from SimSettings) on a pipeline (from a Scenario), as one MuJoCo model.

Rules:
- mujoco is imported under hal/sim/ only. This module builds text and compiles it; it holds no state.
- Model qpos of each hinge IS the paper's joint angle (the joint frame of hal.ports): the zero offsets are
  built into the bodies' rest orientation, so no conversion is ever needed between sim and daemon.

Joint conventions (world/crawl frame: x forward along the pipe, z = crown normal, y = left):

    hind foot (root, free) -M0 yaw- hind ankle -M1 pitch- link1 -M2 pitch- apex -M3 roll- link2
        -M4 pitch- front ankle -M5 yaw- front foot (obstacle module IR0..IR2 at its toe)

- M1, M2, M4 (pitch) rotate about the +y (left) axis, so + is nose-down: + M1 lowers link1 toward the
  hind foot's toe, + M2 folds link2 down (closes the apex), + M4 tips the front foot's toe down.
  Geometric angle = paper angle + offset: M1 +0.025, M2 +0.21, M4 -0.025 rad (SimSettings m*_offset_rad).
  With these, the published home (M0..M5 = 0, -0.9, 1.54, 0, -0.85, 0) is a symmetric arch, both links
  0.875 rad above the pipe, feet parallel and flat: the M1-M4 axis distance is 2 L cos(0.875) = 0.308 m
  and the apex is h + L sin(0.875) = 0.274 m above the soles (L = 0.24 m, h = 0.09 m).
  Planar IK for both feet parallel on a straight pipe (neural.md 6.6) with the M4 axis at (dx, dz) from the
  M1 axis in the hind-foot frame and front-foot pitch beta (+ = toe up relative to the hind foot):
      D = hypot(dx, dz); a1 = atan2(dz, dx) + acos(D / 2L); a2 = atan2(dz, dx) - acos(D / 2L)
      M1 = -a1 - 0.025;  M2 = (a1 - a2) - 0.21;  M4 = (a2 - beta) + 0.025
  (a1, a2 = elevation of link1, link2; for a hind swing use the same IK with dz < 0, the hind foot lifted).
- M0 (hind) and M5 (front) yaw about their foot's normal (+z, out of the sole): + turns the part beyond the
  joint counter-clockwise seen from above the sole (M0: the whole body relative to the hind foot;
  M5: the front foot relative to the front ankle).
- M3 rolls about link2's axis pointing from the apex toward the front foot: + lowers the front foot's
  right side (right-hand rule about the forward-pointing link). Because link2 points about 0.875 rad below
  the horizontal at home, M3 is part roll, part yaw for the front foot: measured at home, M3 = +0.1 rad gives
  the front foot roll +0.064 rad (right side down), yaw -0.077 rad (toe turns right) and moves its sole
  5.8 mm to the left.
- Roll is unstable without feedback: on the crown, an open-loop crawl (tests/sim_gait.py) turns a 1e-3 rad
  roll into a fall in about 45 cycles (~15 % growth per cycle). The controller's AN has to correct it.
- IMU roll (SensorFrame.roll_rad) is the hind foot's lateral tilt, asin(y_foot . z_world): + = right side
  down (sim.md pitfall 4). It equals the roll about the pipe on a level pipe, does not depend on the links'
  pitch, shrinks with cos(slope) on a sloped pipe and is 0 on a vertical one (gravity has no lateral part).
- Feet: the body origin is the pad-plane centre; four sphere pads (r 5 mm) at (+-45, +-20) mm straddle the
  crown (it rises 2.3 mm above the pad plane on a 6-inch pipe); the plate underside and the sole sensors are
  8 mm up, the magnet face 3.5 mm up (air gap about 1.2 mm seated, 0.5 mm under magnet load).
- Sensors (rays; mm): IR0 forward, IR1 45 deg up, IR2 45 deg down from the obstacle module at the front
  toe; IR3 front-foot toe, IR4 front-foot heel, IR5 hind-foot toe, IR6 hind-foot heel, all pointing into
  the surface from the plate; IND0/IND1 at the sole centres. Rays see only pipe geoms (group 1).
- Visual only (no effect on physics): robot geoms orange, pads dark, pipe steel grey, a brighter headlight
  and a 1920x1080 offscreen buffer for hal/sim/render.py's snapshots.
- Collisions: the robot collides with the pipeline only (no self-collision). Geoms have no contact margin:
  in MuJoCo 4.0.1 a contact within margin is active whatever `gap` says (measured: a pad with margin = gap
  = 2 mm rests 1.5 mm above the pipe), so the magnets pull only through touching pads (sim.md pitfall 2).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from hal.sim.scenario import Scenario
from hal.sim.settings import SimSettings

JOINTS = ("M0", "M1", "M2", "M3", "M4", "M5")
XM540_JOINTS = ("M1", "M2", "M4")
IR_SITES = ("ir0", "ir1", "ir2", "ir3", "ir4", "ir5", "ir6")
SOLE_SITES = ("sole_front", "sole_hind")  # IND0, IND1 and the magnet air gap
FOOT_BODIES = ("front_foot", "hind_foot")
PIPE_GROUP = 1


def _f(*values: float) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def _roty(angle_rad: float) -> str:
    return _f(math.cos(angle_rad / 2), 0.0, math.sin(angle_rad / 2), 0.0)


def _box_inertia(mass: float, sx: float, sy: float, sz: float) -> str:
    return _f(mass * (sy**2 + sz**2) / 12, mass * (sx**2 + sz**2) / 12, mass * (sx**2 + sy**2) / 12)


def pad_plane_height_m(settings: SimSettings, pipe_radius_m: float) -> float:
    """Height of a foot's pad plane above the pipe axis when the four pads rest on a straight pipe."""
    rho, py = settings.pad_radius_m, settings.pad_y_m
    return math.sqrt((pipe_radius_m + rho) ** 2 - py**2) - rho


def _foot(s: SimSettings, name: str, sites: str, extra_mass: float) -> str:
    half_l = s.foot_length_m / 2
    rho, px, py = s.pad_radius_m, s.pad_x_m, s.pad_y_m
    pads = "\n".join(
        f'<geom name="{name}_pad{i}" class="pad" type="sphere" size="{rho}" pos="{_f(x, y, rho)}"/>'
        for i, (x, y) in enumerate(((px, py), (px, -py), (-px, py), (-px, -py)))
    )
    mass = s.foot_mass_kg + extra_mass
    return f"""
      <inertial pos="0 0 0.02" mass="{mass}" diaginertia="{_box_inertia(mass, s.foot_length_m, 0.08, 0.04)}"/>
      {pads}
      <geom name="{name}_plate" class="robot" type="box" size="{_f(half_l, 0.04, 0.006)}"
            pos="{_f(0, 0, s.plate_height_m + 0.006)}"/>
      <site name="sole_{name.split("_")[0]}" pos="{_f(0, 0, s.plate_height_m)}" zaxis="0 0 -1" size="0.004"/>
      {sites}"""


def robot_xml(s: SimSettings) -> str:
    """The robot's bodies, rooted at the hind foot (pad-plane centre = body origin)."""
    L, h, m3 = s.link_length_m, s.foot_height_m, s.m3_offset_m
    toe = s.foot_length_m / 2 - 0.005
    ph = s.plate_height_m
    hind_sites = (
        f'<site name="ir5" pos="{_f(toe, 0, ph)}" zaxis="0 0 -1" size="0.003"/>'
        f'<site name="ir6" pos="{_f(-toe, 0, ph)}" zaxis="0 0 -1" size="0.003"/>'
        f'<site name="imu" pos="{_f(0, 0, 0.03)}" size="0.005"/>'
    )
    mod_x = s.foot_length_m / 2 + 0.01
    front_sites = (
        f'<site name="ir3" pos="{_f(toe, 0, ph)}" zaxis="0 0 -1" size="0.003"/>'
        f'<site name="ir4" pos="{_f(-toe, 0, ph)}" zaxis="0 0 -1" size="0.003"/>'
        f'<geom name="obstacle_module" class="robot" type="box" size="0.01 0.03 0.02"'
        f' pos="{_f(mod_x - 0.01, 0, 0.035)}"/>'
        f'<site name="ir0" pos="{_f(mod_x, 0, 0.035)}" zaxis="1 0 0" size="0.003"/>'
        f'<site name="ir1" pos="{_f(mod_x, 0, 0.045)}" zaxis="1 0 1" size="0.003"/>'
        f'<site name="ir2" pos="{_f(mod_x, 0, 0.025)}" zaxis="1 0 -1" size="0.003"/>'
    )
    ankle_inertia = _box_inertia(s.ankle_mass_kg, 0.05, 0.05, 0.08)
    link_inertia = _box_inertia(s.link_mass_kg, L, 0.04, 0.04)
    apex_inertia = _box_inertia(s.apex_mass_kg, 0.06, 0.05, 0.05)
    return f"""
    <body name="hind_foot" pos="0 0 0">
      <freejoint name="root"/>
      {_foot(s, "hind_foot", hind_sites, 0.0)}
      <body name="hind_ankle">
        <joint name="M0" class="xm430" axis="0 0 1"/>
        <inertial pos="{_f(0, 0, 0.6 * h)}" mass="{s.ankle_mass_kg}" diaginertia="{ankle_inertia}"/>
        <geom name="hind_housing" class="robot" type="box" size="0.022 0.03 0.025"
              pos="{_f(0, 0, h - 0.01)}"/>
        <body name="link1" pos="{_f(0, 0, h)}" quat="{_roty(s.m1_offset_rad)}">
          <joint name="M1" class="xm540" axis="0 1 0"/>
          <inertial pos="{_f(L / 2, 0, 0)}" mass="{s.link_mass_kg}" diaginertia="{link_inertia}"/>
          <geom name="link1_geom" class="robot" type="capsule" size="0.016"
                fromto="{_f(0.03, 0, 0, L - 0.03, 0, 0)}"/>
          <body name="apex" pos="{_f(L, 0, 0)}" quat="{_roty(s.m2_offset_rad)}">
            <joint name="M2" class="xm540" axis="0 1 0"/>
            <inertial pos="{_f(m3 / 2, 0, 0)}" mass="{s.apex_mass_kg}" diaginertia="{apex_inertia}"/>
            <geom name="apex_housing" class="robot" type="box" size="0.03 0.03 0.025" pos="0 0 0"/>
            <body name="link2" pos="{_f(m3, 0, 0)}">
              <joint name="M3" class="xm430" axis="1 0 0"/>
              <inertial pos="{_f((L - m3) / 2, 0, 0)}" mass="{s.link_mass_kg}" diaginertia="{link_inertia}"/>
              <geom name="link2_geom" class="robot" type="capsule" size="0.016"
                    fromto="{_f(0.02, 0, 0, L - m3 - 0.03, 0, 0)}"/>
              <body name="front_ankle" pos="{_f(L - m3, 0, 0)}" quat="{_roty(s.m4_offset_rad)}">
                <joint name="M4" class="xm540" axis="0 1 0"/>
                <inertial pos="{_f(0, 0, -0.4 * h)}" mass="{s.ankle_mass_kg}" diaginertia="{ankle_inertia}"/>
                <geom name="front_housing" class="robot" type="box" size="0.022 0.03 0.025"
                      pos="{_f(0, 0, -0.01)}"/>
                <body name="front_foot" pos="{_f(0, 0, -h)}">
                  <joint name="M5" class="xm430" axis="0 0 1"/>
                  {_foot(s, "front_foot", front_sites, s.obstacle_module_mass_kg)}
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>"""


def pipeline_xml(sc: Scenario, friction: float) -> str:
    """Static pipe geoms: capsules per centreline piece (chords on elbows), cylinders for flanges."""
    r = sc.pipe_radius_m
    parts = []
    for i, p in enumerate(sc.centreline()):
        parts.append(
            f'<geom name="pipe{i}" class="pipe" type="capsule" size="{r}" fromto="{_f(*p.start_m, *p.end_m)}"'
            f' friction="{friction} 0.005 0.0001"/>'
        )
    from hal.sim.scenario import Centreline  # local: keeps the module's import list short

    line = Centreline.of(sc)
    for i, fl in enumerate(sc.flanges):
        centre, t, _ = line.frame_at(fl.at_mm / 1000.0)
        half = fl.thickness_mm / 2000.0
        a, b = centre - t * half, centre + t * half
        parts.append(
            f'<geom name="flange{i}" class="pipe" type="cylinder" size="{fl.outer_diameter_mm / 2000.0}"'
            f' fromto="{_f(*a, *b)}" friction="{friction} 0.005 0.0001"/>'
        )
    return "\n    ".join(parts)


def model_xml(sc: Scenario, s: SimSettings, *, friction_scale: float = 1.0) -> str:
    mu = s.friction * friction_scale
    act = []
    for j in JOINTS:
        cls = "xm540" if j in XM540_JOINTS else "xm430"
        act.append(f'<position name="{j}" joint="{j}" class="{cls}"/>')
    act.append(f'<adhesion name="magnet_front" body="front_foot" ctrlrange="0 1" gain="{s.magnet_force_n}"/>')
    act.append(f'<adhesion name="magnet_hind" body="hind_foot" ctrlrange="0 1" gain="{s.magnet_force_n}"/>')
    acts = "\n    ".join(act)
    return f"""<mujoco model="avis2-{sc.name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{s.timestep_s}" integrator="implicitfast" cone="{s.cone}" impratio="{s.impratio}"
          noslip_iterations="{s.noslip_iterations}" iterations="{s.solver_iterations}"/>
  <visual>
    <!-- visual only (hal/sim/render.py): a brighter headlight, an offscreen buffer for snapshots -->
    <headlight ambient="0.35 0.35 0.35" diffuse="0.65 0.65 0.65" specular="0.1 0.1 0.1"/>
    <global offwidth="1920" offheight="1080"/>
  </visual>
  <default>
    <default class="robot">
      <geom contype="0" conaffinity="1" group="2" friction="{mu} 0.005 0.0001" rgba="0.95 0.5 0.1 1"/>
    </default>
    <default class="pad">
      <geom contype="0" conaffinity="1" group="2" condim="3" friction="{mu} 0.005 0.0001"
            rgba="0.15 0.15 0.15 1"/>
    </default>
    <default class="pipe">
      <geom contype="1" conaffinity="0" group="{PIPE_GROUP}" rgba="0.5 0.5 0.55 1"/>
    </default>
    <default class="xm540">
      <joint armature="{s.xm540_armature_kgm2}" damping="0"/>
      <position kp="{s.xm540_kp_nm_rad}" kv="{s.xm540_kv_nms_rad}" forcelimited="true"
                forcerange="{_f(-s.xm540_stall_torque_nm, s.xm540_stall_torque_nm)}"/>
    </default>
    <default class="xm430">
      <joint armature="{s.xm430_armature_kgm2}" damping="0"/>
      <position kp="{s.xm430_kp_nm_rad}" kv="{s.xm430_kv_nms_rad}" forcelimited="true"
                forcerange="{_f(-s.xm430_stall_torque_nm, s.xm430_stall_torque_nm)}"/>
    </default>
  </default>
  <worldbody>
    {pipeline_xml(sc, mu)}
    {robot_xml(s)}
  </worldbody>
  <actuator>
    {acts}
  </actuator>
</mujoco>"""


def build_model(sc: Scenario, s: SimSettings, *, friction_scale: float = 1.0) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(model_xml(sc, s, friction_scale=friction_scale))


def home_arch(s: SimSettings, home_rad: np.ndarray) -> tuple[float, float]:
    """(dx, dz) of the front sole centre from the hind sole centre at a planar posture (M1, M2, M4 only)."""
    L = s.link_length_m
    a1 = -(home_rad[1] + s.m1_offset_rad)
    a2 = a1 - (home_rad[2] + s.m2_offset_rad)
    dx = L * math.cos(a1) + L * math.cos(a2)
    dz = L * math.sin(a1) + L * math.sin(a2)
    return dx, dz
