"""SimWorld: the MuJoCo state of one trial, its servo and magnet models, sensors and ground truth.

Rules:
- One SimWorld per trial; all state lives on the instance (no module globals). A lock guards MjData because
  the daemon's bus worker thread (servo reads) and the event loop (sensor frames, magnets) both touch it.
- Physics time is loop-clock time: `advance_to(t)` steps until `epoch_s + sim_time_s` reaches t, in
  chunks of at most one 30 Hz tick (SimSettings.control_chunk_s); the servo and magnet models update once
  per chunk, then one `mj_step(nstep=...)` runs the chunk (Python overhead stays per tick, sim.md 4).
- Randomness is drawn only from generators seeded by (seed, trial): the same seed gives the same run.
- The servo model (per joint): the setpoint moves toward the goal at most at min(profile velocity, no-load
  speed); an integral term (time SimSettings.integral_time_s, clamped to stall/kp) removes gravity droop;
  MuJoCo's position actuator applies kp, kv and the stall-torque forcerange. A joint that stays at stall
  for `overload_s` latches Hardware Error Status bit 5 (Overload) and goes limp (torque off, gearbox
  friction only), as a real Dynamixel's Shutdown does. Not modelled: torque-speed droop of the motor
  curve, temperature, voltage sag, backlash.
- The magnet model: an adhesion actuator per foot; its ctrl is set per chunk from the air gap under the
  sole centre, F = F_nom*min(1, ((g_full+g0)/(g+g0))^2), 0 beyond magnet_range_mm (sim.md pitfall 2).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from hal.ports import JOINT_NAMES, JointState, SensorFrame
from hal.settings import DEFAULT_JOINTS, JointSettings
from hal.sim.model import (
    FOOT_BODIES,
    IR_SITES,
    JOINTS,
    PIPE_GROUP,
    SOLE_SITES,
    XM540_JOINTS,
    build_model,
    pad_plane_height_m,
)
from hal.sim.scenario import Centreline, Scenario, ScenarioError
from hal.sim.settings import SimSettings

OVERLOAD_BIT = 0x20  # Hardware Error Status (70) bit 5: Overload
TICK_RAD = 2 * math.pi / 4096  # Present Position (132) resolution
VELOCITY_UNIT_RAD_S = 0.229 * 2 * math.pi / 60  # Present Velocity (128) unit 0.229 rpm
CURRENT_UNIT_A = 0.00269  # Present Current (126) unit 2.69 mA
FALL_NO_CONTACT_S = 0.5
STUCK_S = 120.0
STUCK_PROGRESS_MM = 10.0
CONTACT_DIST_M = 0.0005
SOLE_GEOM_KEYS = ("_pad", "_plate")  # geoms named so are a sole's; every other robot geom is the body's
PROGRESS_EVERY_CHUNKS = 15


def _as_index(ids: NDArray[np.int64]) -> slice | NDArray[np.int64]:
    """A basic slice equal to the index array `ids` when it is a contiguous ascending run, else `ids`."""
    if len(ids) and np.array_equal(ids, np.arange(ids[0], ids[0] + len(ids))):
        return slice(int(ids[0]), int(ids[0]) + len(ids))
    return ids


@dataclass(frozen=True)
class TrialDraw:
    """What (seed, trial) drew for this trial."""

    start_offset_mm: float
    magnet_force_scale: float
    friction_scale: float
    ir_noise_mm: float


def draw_trial(sc: Scenario, settings: SimSettings, seed: int, trial: int) -> TrialDraw:
    rng = np.random.default_rng(np.random.SeedSequence([seed, trial, 0]))
    r = sc.randomize
    start = float(rng.uniform(-r.start_mm, r.start_mm)) if r.start_mm > 0 else 0.0
    mag = float(rng.uniform(*r.magnet_force_scale))
    fric = float(rng.uniform(*r.friction_scale))
    noise = r.ir_noise_mm if r.ir_noise_mm is not None else settings.ir_noise_mm
    return TrialDraw(start_offset_mm=start, magnet_force_scale=mag, friction_scale=fric, ir_noise_mm=noise)


class SimWorld:
    """Ground truth and physics of one trial. The daemon's logic never touches this; the sim parts do."""

    def __init__(
        self,
        scenario: Scenario,
        settings: SimSettings | None = None,
        *,
        seed: int = 0,
        trial: int = 0,
        joints: Mapping[str, JointSettings] | None = None,
        epoch_s: float = 0.0,
        place: bool = True,
    ) -> None:
        self.scenario = scenario
        self.settings = s = settings or SimSettings()
        s.validate()
        self.seed, self.trial = seed, trial
        self.draw = draw_trial(scenario, s, seed, trial)
        self._noise = np.random.default_rng(np.random.SeedSequence([seed, trial, 1]))
        self.epoch_s = epoch_s
        self._lock = threading.RLock()
        js = dict(DEFAULT_JOINTS)
        js.update(joints or {})
        self.joint_min_rad = np.array([js[n].min_rad for n in JOINT_NAMES])
        self.joint_max_rad = np.array([js[n].max_rad for n in JOINT_NAMES])
        self.home_rad = np.array([js[n].home_rad for n in JOINT_NAMES])

        self.model = m = build_model(scenario, s, friction_scale=self.draw.friction_scale)
        self.data = mujoco.MjData(m)
        self.line = Centreline.of(scenario)
        self._qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in JOINTS])
        self._dadr = np.array([m.jnt_dofadr[m.joint(j).id] for j in JOINTS])
        self._act = np.array([m.actuator(j).id for j in JOINTS])
        self._mag_act = np.array([m.actuator("magnet_front").id, m.actuator("magnet_hind").id])
        # The same indices as basic slices where they are contiguous (they are in the shipped model): a
        # slice reads a view instead of copying, which matters at ~10 array reads per tick.
        self._q_ix = _as_index(self._qadr)
        self._d_ix = _as_index(self._dadr)
        self._a_ix = _as_index(self._act)
        self._m_ix = _as_index(self._mag_act)
        self._foot_body = np.array([m.body(b).id for b in FOOT_BODIES])
        self._ir_site = np.array([m.site(n).id for n in IR_SITES])
        self._sole_site = np.array([m.site(n).id for n in SOLE_SITES])
        self._imu_body = m.body("hind_foot").id
        self._root_body = m.body("hind_foot").id
        self._pipe_geoms = np.array([i for i in range(m.ngeom) if m.geom_group[i] == PIPE_GROUP])
        self._is_pipe = np.zeros(m.ngeom, dtype=bool)
        self._is_pipe[self._pipe_geoms] = True
        self._geom_foot = np.full(m.ngeom, -1)
        for k, b in enumerate(self._foot_body):
            self._geom_foot[m.geom_bodyid == b] = k
        self._is_pipe_list: list[bool] = self._is_pipe.tolist()
        self._geom_foot_list: list[int] = self._geom_foot.tolist()
        # Sole pad k of each foot (model.py: pads 0..3 at (+x,+y), (+x,-y), (-x,+y), (-x,-y)) -> its bit.
        self._pad_bit: dict[int, tuple[int, int]] = {
            m.geom(f"{body}_pad{k}").id: (foot, 1 << k)
            for foot, body in enumerate(FOOT_BODIES)
            for k in range(4)
        }
        # The robot's geoms that should never touch a pipe: links, housings and the obstacle module (every
        # robot geom but the sole pads and plates), by name, for the runner's "collided" diagnosis.
        self._body_geom_name: dict[int, str] = {
            i: m.geom(i).name
            for i in range(m.ngeom)
            if not self._is_pipe[i] and not any(k in m.geom(i).name for k in SOLE_GEOM_KEYS)
        }
        self._geomgroup = np.zeros(6, dtype=np.uint8)
        self._geomgroup[PIPE_GROUP] = 1
        self._ray_geom = np.zeros(1, dtype=np.int32)
        # Ray origins are views into MjData (updated in place by every step); the directions (each site's
        # z axis, the third column of site_xmat) are gathered per ray. Plain ints for the site ids.
        self._ir_site_list: list[int] = self._ir_site.tolist()
        self._sole_site_list: list[int] = self._sole_site.tolist()
        m.actuator_gainprm[self._mag_act, 0] = s.magnet_force_n * self.draw.magnet_force_scale

        is540 = np.array([j in XM540_JOINTS for j in JOINTS])
        self.stall_nm = np.where(is540, s.xm540_stall_torque_nm, s.xm430_stall_torque_nm)
        self.stall_current_a = np.where(is540, s.xm540_stall_current_a, s.xm430_stall_current_a)
        self.kp = np.where(is540, s.xm540_kp_nm_rad, s.xm430_kp_nm_rad)
        no_load = np.where(is540, s.xm540_no_load_rpm, s.xm430_no_load_rpm) * 2 * math.pi / 60
        self.max_speed_rad_s = (
            np.minimum(no_load, s.profile_velocity_rad_s) if s.profile_velocity_rad_s > 0 else no_load
        )
        self._stall_over_kp = self.stall_nm / self.kp
        self._overload_nm = s.overload_fraction * self.stall_nm
        # Constant JointState fields, shared read-only (the sim has no voltage sag or heating).
        self._voltage_v = np.full(6, 12.0)
        self._temperature_c = np.full(6, 40.0)
        self._voltage_v.flags.writeable = False
        self._temperature_c.flags.writeable = False
        self._forcerange = m.actuator_forcerange[self._act].copy()

        # Servo model state.
        self.goal_rad = self.home_rad.copy()
        self.setpoint_rad = self.home_rad.copy()
        self.integral_rad = np.zeros(6)
        self.torque_on = np.ones(6, dtype=bool)
        self.hardware_error_raw = np.zeros(6, dtype=np.int64)
        self._stall_time_s = np.zeros(6)
        self.peak_torque_nm = np.zeros(6)
        self.magnet_on = np.array([True, True])
        self._gap_mm = np.array([math.inf, math.inf])

        # Ground-truth bookkeeping.
        self._chunk_steps = max(1, round(s.control_chunk_s / s.timestep_s))
        self._last_contact_s = 0.0
        self._best_mm = 0.0
        self._best_s = 0.0
        self._start_s_m = np.zeros(2)
        self._frame_seq = 0
        self._frame_step = -1
        self._frame: SensorFrame | None = None
        self._steps = 0
        self._chunks = 0
        # Per-physics-step caches (invalidated by the step counter; place() resets them).
        self._gaps_cache: NDArray[np.float64] | None = None
        self._gaps_step = -1
        self._feet_s_cache: NDArray[np.float64] | None = None
        self._feet_s_step = -1
        self._touch_cache: tuple[int, ...] | None = None
        self._touch_step = -1
        if place:
            self.place(scenario.start_mm + self.draw.start_offset_mm)

    # ----------------------------------------------------------------------------------------------- time
    @property
    def sim_time_s(self) -> float:
        return float(self.data.time)

    def advance_to(self, t_s: float) -> None:
        """Step physics until clock time t_s (no-op if already there); chunks of at most one tick."""
        with self._lock:
            dt = self.model.opt.timestep
            target_steps = math.floor((t_s - self.epoch_s) / dt + 1e-6)
            while self._steps < target_steps:
                n = min(self._chunk_steps, target_steps - self._steps)
                self._chunk(n)

    def step_ticks(self, ticks: int) -> None:
        """Run `ticks` whole chunks (tests and benchmarks without a clock)."""
        with self._lock:
            for _ in range(ticks):
                self._chunk(self._chunk_steps)

    def _chunk(self, n: int) -> None:
        # Runs once per tick. The servo model works on plain floats, six joints at a time, where numpy's
        # per-call cost was most of the time; every operation is the one the array form did, in the same
        # order, so the values are the same to the bit (np.clip/np.where written out as conditionals).
        m, d, s = self.model, self.data, self.settings
        dt = n * m.opt.timestep
        q = d.qpos[self._q_ix].tolist()
        on = self.torque_on.tolist()
        goal, sp = self.goal_rad.tolist(), self.setpoint_rad.tolist()
        for k, v_max in enumerate(self.max_speed_rad_s.tolist()):
            if on[k]:
                lim = v_max * dt
                x = goal[k] - sp[k]
                x = x if x >= -lim else -lim
                sp[k] += x if x <= lim else lim
            else:
                sp[k] = q[k]
        integral = self.integral_rad.tolist()
        if s.integral_time_s > 0:
            for k, limit in enumerate(self._stall_over_kp.tolist()):
                if on[k]:
                    x = integral[k] + (sp[k] - q[k]) * dt / s.integral_time_s
                    x = x if x >= -limit else -limit
                    integral[k] = x if x <= limit else limit
                else:
                    integral[k] = 0.0
            self.integral_rad = np.array(integral)
        self.setpoint_rad = np.array(sp)
        d.ctrl[self._a_ix] = [sp[k] + integral[k] for k in range(6)]
        self._update_magnets()
        mujoco.mj_step(m, d, nstep=n)
        self._steps += n
        force = d.actuator_force[self._a_ix].tolist()
        peak, stall_s = self.peak_torque_nm.tolist(), self._stall_time_s.tolist()
        tripped: list[int] = []
        for k, overload_nm in enumerate(self._overload_nm.tolist()):
            f = abs(force[k])
            if not f <= peak[k]:  # np.maximum(peak, |force|)
                peak[k] = f
            if on[k] and f >= overload_nm:  # at stall
                stall_s[k] += dt
                if stall_s[k] > s.overload_s:
                    tripped.append(k)
            else:
                stall_s[k] = 0.0
        self.peak_torque_nm, self._stall_time_s = np.array(peak), np.array(stall_s)
        for j in tripped:
            self._torque_off(j)
        t = float(d.time)
        if any(self.feet_in_contact()):
            self._last_contact_s = t
        self._chunks += 1
        if self._chunks % PROGRESS_EVERY_CHUNKS == 0:  # "stuck" needs 120 s resolution, not one tick
            progress = self.distance_mm()
            if progress > self._best_mm + STUCK_PROGRESS_MM:
                self._best_mm, self._best_s = progress, t

    def _torque_off(self, j: int) -> None:
        self.torque_on[j] = False
        self.hardware_error_raw[j] |= OVERLOAD_BIT
        self.model.actuator_forcerange[self._act[j]] = (0.0, 0.0)
        self.model.dof_frictionloss[self._dadr[j]] = self.settings.limp_friction_nm
        self.integral_rad[j] = 0.0

    # --------------------------------------------------------------------------------------------- servos
    def present_rad(self) -> NDArray[np.float64]:
        with self._lock:
            return np.asarray(self.data.qpos[self._qadr], dtype=np.float64).copy()

    def joint_state(self) -> JointState:
        with self._lock:
            d = self.data
            q = d.qpos[self._q_ix]
            qd = d.qvel[self._d_ix]
            force = d.actuator_force[self._a_ix]
            # np.rint is what np.round(x) (0 decimals) calls, without the Python wrapper.
            return JointState(
                position_rad=np.rint(q / TICK_RAD) * TICK_RAD,
                velocity_rad_s=np.rint(qd / VELOCITY_UNIT_RAD_S) * VELOCITY_UNIT_RAD_S,
                current_a=np.rint(force / self.stall_nm * self.stall_current_a / CURRENT_UNIT_A)
                * CURRENT_UNIT_A,
                voltage_v=self._voltage_v,
                temperature_c=self._temperature_c,
                hardware_error_raw=tuple(self.hardware_error_raw.tolist()),
                torque_on=tuple(self.torque_on.tolist()),
            )

    def set_goals(self, goal_rad: NDArray[np.float64]) -> None:
        """Goal Position of every servo, clamped to the position limits (the servo's EEPROM limits)."""
        goal = np.asarray(goal_rad, dtype=np.float64)
        if goal.shape != (6,) or not all(map(math.isfinite, goal.tolist())):
            raise ValueError(f"goal_rad: need 6 finite angles, got {goal!r}")
        with self._lock:
            self.goal_rad = np.clip(goal, self.joint_min_rad, self.joint_max_rad)

    def hold(self) -> None:
        """Goal := setpoint := present for every joint (torque stays as it is)."""
        with self._lock:
            q = self.present_rad()
            self.goal_rad = q.copy()
            self.setpoint_rad = q.copy()

    def adopt(self) -> None:
        """Start-up: goal := present, integral cleared, torque on for every joint without an error."""
        with self._lock:
            self.hold()
            self.integral_rad = np.zeros(6)

    def reboot(self, j: int) -> None:
        """Clear joint j's hardware error and re-adopt it: goal := present, torque on."""
        with self._lock:
            q = self.present_rad()
            self.hardware_error_raw[j] = 0
            self.torque_on[j] = True
            self._stall_time_s[j] = 0.0
            self.integral_rad[j] = 0.0
            self.goal_rad[j] = self.setpoint_rad[j] = q[j]
            self.model.actuator_forcerange[self._act[j]] = self._forcerange[j]
            self.model.dof_frictionloss[self._dadr[j]] = 0.0

    # -------------------------------------------------------------------------------------------- magnets
    def set_magnets(self, on: tuple[bool, bool]) -> None:
        with self._lock:
            self.magnet_on = np.array([bool(on[0]), bool(on[1])])
            self._update_magnets()

    def _update_magnets(self) -> None:
        s = self.settings
        self._gap_mm = self._sole_gaps_mm()
        g = np.maximum(self._gap_mm, 0.0)
        factor = np.minimum(
            1.0, ((s.magnet_full_gap_mm + s.magnet_gap_scale_mm) / (g + s.magnet_gap_scale_mm)) ** 2
        )
        factor = np.where(g > s.magnet_range_mm, 0.0, factor)
        self.data.ctrl[self._m_ix] = np.where(self.magnet_on, factor, 0.0)

    def power_w(self) -> float:
        """Electrical power estimate for cost of transport: 12 V times the servos' |current| plus the
        magnets that are on (SimSettings.magnet_power_w each). A model, not a measurement."""
        with self._lock:
            force = np.abs(self.data.actuator_force[self._a_ix])
            servo_w = float(np.sum(12.0 * force / self.stall_nm * self.stall_current_a))
            return servo_w + float(np.sum(self.magnet_on)) * self.settings.magnet_power_w

    # -------------------------------------------------------------------------------------------- sensors
    def _ray_m(self, site: int) -> float:
        d = self.data
        dist = mujoco.mj_ray(
            self.model,
            d,
            d.site_xpos[site],
            d.site_xmat[site, 2::3].copy(),  # the site's z axis: column 2 of the row-major 3x3
            self._geomgroup,
            1,
            -1,
            self._ray_geom,
        )
        return float(dist)

    def _rays_m(self, sites: list[int]) -> list[float]:
        """mj_ray along each site's z axis (as _ray_m), origins and directions gathered once."""
        m, d = self.model, self.data
        pnts = d.site_xpos[sites]
        vecs = np.ascontiguousarray(d.site_xmat[sites][:, 2::3])
        group, geom, ray = self._geomgroup, self._ray_geom, mujoco.mj_ray
        return [float(ray(m, d, pnts[k], vecs[k], group, 1, -1, geom)) for k in range(len(sites))]

    def _sole_gaps_mm(self) -> NDArray[np.float64]:
        """Air gap under each magnet face (front, hind), mm; inf = no steel below. Cached per physics step."""
        if self._gaps_step == self._steps and self._gaps_cache is not None:
            return self._gaps_cache
        s = self.settings
        out = np.full(2, math.inf)
        for k, dist in enumerate(self._rays_m(self._sole_site_list)):
            if dist >= 0:
                out[k] = (dist - (s.plate_height_m - s.magnet_face_height_m)) * 1000.0
        self._gaps_cache, self._gaps_step = out, self._steps
        return out

    def ir_true_mm(self) -> NDArray[np.float64]:
        """Noise-free IR0..IR6 in mm (0 = nothing within range)."""
        with self._lock:
            return np.array(self._ir_true_list())

    def _ir_true_list(self) -> list[float]:
        range_mm = self.settings.ir_range_mm
        out = [0.0] * len(self._ir_site_list)
        for k, dist_m in enumerate(self._rays_m(self._ir_site_list)):
            dist_mm = dist_m * 1000.0
            if 0.0 <= dist_mm <= range_mm:
                out[k] = dist_mm
        return out

    def roll_true_rad(self) -> float:
        """IMU roll at the hind module: tilt of the foot's left axis, + = right side down (sim.md 4)."""
        with self._lock:
            r21 = float(self.data.xmat[self._imu_body, 7])  # row 2, column 1 of the row-major 3x3
            return math.asin(max(-1.0, min(1.0, r21)))

    def sensor_frame(self, received_s: float) -> SensorFrame:
        """A sensor-board frame from the current physics state (cached per physics step)."""
        with self._lock:
            if self._frame is not None and self._frame_step == self._steps:
                f = self._frame
                return SensorFrame(
                    seq=f.seq, ir_mm=f.ir_mm, steel=f.steel, roll_rad=f.roll_rad, received_s=received_s
                )
            s = self.settings
            ir = self._ir_true_list()
            n_ir = len(ir)
            # The draws exactly as before (normal, then uniform, one of each per IR); the rest on 7 plain
            # floats, where numpy's per-call cost dominates. round() is np.rint's round-half-to-even.
            noise = self._noise.normal(0.0, 1.0, (n_ir,)).tolist()
            draw = self._noise.random((n_ir,)).tolist()
            noise_mm, dropout, range_mm = self.draw.ir_noise_mm, s.ir_dropout, s.ir_range_mm
            ir_mm = [0.0] * n_ir
            for k in range(n_ir):
                if ir[k] > 0 and not draw[k] < dropout:  # seen and not dropped out
                    v = float(round(ir[k] + noise[k] * noise_mm))
                    ir_mm[k] = 1.0 if v < 1.0 else (range_mm if v > range_mm else v)
            gaps = self._sole_gaps_mm()
            steel = (bool(gaps[0] <= s.inductive_range_mm), bool(gaps[1] <= s.inductive_range_mm))
            roll = self.roll_true_rad() + float(self._noise.normal(0.0, s.imu_noise_rad))
            self._frame_seq = int(self.sim_time_s / s.sensor_period_s)
            self._frame = SensorFrame(
                seq=self._frame_seq % 65536,
                ir_mm=tuple(ir_mm),
                steel=steel,
                roll_rad=roll,
                received_s=received_s,
            )
            self._frame_step = self._steps
            return self._frame

    # ---------------------------------------------------------------------------------------- placement
    def place(self, at_mm: float, *, settle: bool = True) -> None:
        """Put the hind foot at `at_mm` in the home posture, both feet on the pipe, magnets on; refuse
        interpenetration or a foot off the pipe with a ScenarioError naming [start] at_mm."""
        with self._lock:
            m, d, s = self.model, self.data, self.settings
            self._steps_before_place = self._steps
            mujoco.mj_resetData(m, d)
            point, t, n = self.line.frame_at(at_mm / 1000.0)
            y = np.cross(n, t)
            rot = np.column_stack([t, y, n])
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, rot.reshape(-1))
            d.qpos[0:3] = point + n * (
                pad_plane_height_m(s, self.scenario.pipe_radius_m) - 2e-4
            )  # preloaded 0.2 mm: magnets act through contacts
            d.qpos[3:7] = quat
            d.qpos[self._qadr] = self.home_rad
            mujoco.mj_forward(m, d)
            self.invalidate()
            where = f"{self.scenario.path}: start.at_mm"
            for c in d.contact[: d.ncon]:
                if c.dist < -s.placement_tolerance_mm / 1000.0:
                    g1, g2 = m.geom(c.geom[0]).name, m.geom(c.geom[1]).name
                    raise ScenarioError(
                        f"{where}: the robot at {at_mm:.0f} mm in the home posture interpenetrates "
                        f"the pipeline "
                        f"({g1} / {g2}, {-c.dist * 1000:.1f} mm deep); move the start"
                    )
            gaps = self._sole_gaps_mm()
            if not np.all(gaps <= s.magnet_range_mm):
                raise ScenarioError(
                    f"{where}: at {at_mm:.0f} mm a foot in the home posture is not on the pipe "
                    f"(air gaps front/hind {gaps[0]:.1f}/{gaps[1]:.1f} mm); move the start"
                )
            self.goal_rad = self.home_rad.copy()
            self.setpoint_rad = self.home_rad.copy()
            self.integral_rad = np.zeros(6)
            self.magnet_on = np.array([True, True])
            if settle and s.settle_s > 0:
                n_settle = max(1, round(s.settle_s / s.control_chunk_s))
                for _ in range(n_settle):
                    self._chunk(self._chunk_steps)
            d.time = 0.0
            self.epoch_s += self._steps_before_place * m.opt.timestep  # the clock keeps running: re-epoch
            self._steps = 0
            self.invalidate()
            self._last_contact_s = 0.0
            self._start_s_m = self._feet_s_m()
            self._best_mm, self._best_s = 0.0, 0.0
            self.peak_torque_nm = np.zeros(6)

    def invalidate(self) -> None:
        """Drop the per-step caches; call after changing MjData by hand (tests, kinematic sweeps)."""
        with self._lock:
            self._gaps_cache = self._feet_s_cache = self._touch_cache = None
            self._frame = None

    # -------------------------------------------------------------------------------------- ground truth
    def _feet_s_m(self) -> NDArray[np.float64]:
        if self._feet_s_step == self._steps and self._feet_s_cache is not None:
            return self._feet_s_cache
        out = self.line.project_s(self.data.xpos[self._foot_body])
        self._feet_s_cache, self._feet_s_step = out, self._steps
        return out

    def feet_s_mm(self) -> tuple[float, float]:
        """Arc length of each sole centre's nearest centreline point, mm (front, hind)."""
        with self._lock:
            s = self._feet_s_m() * 1000.0
            return float(s[0]), float(s[1])

    def distance_mm(self) -> float:
        """Progress of the rearmost foot along the centreline from where it started."""
        with self._lock:
            return float((self._feet_s_m().min() - self._start_s_m.min()) * 1000.0)

    def _touching_pipe(self) -> tuple[int, ...]:
        """The robot geoms in contact with a pipe now (within CONTACT_DIST_M); call with the lock held.

        Cached per physics step: the world's fall check (feet_in_contact, every chunk) and the runner's
        collision watch (body_contacts, every tick) read the same contacts."""
        if self._touch_step == self._steps and self._touch_cache is not None:
            return self._touch_cache
        d = self.data
        n = d.ncon
        out: list[int] = []
        if n:
            # Plain lists: a handful of contacts per step, where numpy's per-call cost dominates.
            is_pipe = self._is_pipe_list
            for (g0, g1), dist in zip(d.contact.geom[:n].tolist(), d.contact.dist[:n].tolist(), strict=True):
                if dist <= CONTACT_DIST_M and is_pipe[g0] != is_pipe[g1]:
                    out.append(g1 if is_pipe[g0] else g0)
        self._touch_cache, self._touch_step = tuple(out), self._steps
        return self._touch_cache

    def feet_in_contact(self) -> tuple[bool, bool]:
        with self._lock:
            touching = [False, False]
            for g in self._touching_pipe():
                foot = self._geom_foot_list[g]  # 0 front, 1 hind, -1 not a foot's geom
                if foot >= 0:
                    touching[foot] = True
            return (touching[0], touching[1])

    def pads_touching(self) -> tuple[int, int]:
        """Which sole pads touch a pipe now, a bit mask per foot (front, hind): bit k = pad k, at (+x, +y),
        (+x, -y), (-x, +y), (-x, -y) of the foot's frame (model.py); 0b1111 = all four, seated flat."""
        with self._lock:
            out = [0, 0]
            for g in self._touching_pipe():
                hit = self._pad_bit.get(g)
                if hit is not None:
                    out[hit[0]] |= hit[1]
            return (out[0], out[1])

    def body_contacts(self) -> tuple[str, ...]:
        """Names of the robot's non-sole geoms (links, housings, obstacle module) touching a pipe now."""
        with self._lock:
            body = self._body_geom_name
            return tuple(dict.fromkeys(body[g] for g in self._touching_pipe() if g in body))

    def sole_pos_m(self) -> NDArray[np.float64]:
        """World positions of the two sole centres, (2, 3) m (front, hind): a copy."""
        with self._lock:
            return np.array(self.data.site_xpos[self._sole_site], dtype=float)

    def sole_gaps_mm(self) -> tuple[float, float]:
        """The air gap under each magnet face (front, hind), mm; inf = no steel below (ground truth)."""
        with self._lock:
            gaps = self._sole_gaps_mm()
            return (float(gaps[0]), float(gaps[1]))

    def feet_attached(self) -> tuple[bool, bool]:
        """Magnet on and the air gap under the sole centre within attach_gap_mm."""
        with self._lock:
            gaps = self._sole_gaps_mm()
            att = self.magnet_on & (gaps <= self.settings.attach_gap_mm)
            return (bool(att[0]), bool(att[1]))

    def body_below_pipe(self) -> bool:
        with self._lock:
            com = self.data.subtree_com[self._root_body]
            _, offset = self.line.project(com)
            return offset < -self.scenario.pipe_radius_m / 2

    def check_outcome(self) -> tuple[str, str] | None:
        """("reached_goal"|"fell"|"stuck"|"time_limit", reason) once the trial is decided, else None."""
        with self._lock:
            t = self.sim_time_s
            goal_mm = self.scenario.goal_mm
            # Called every tick: the feet's arc lengths (a projection on the centreline) only when needed.
            att = self.feet_attached()
            if all(att) and min(self.feet_s_mm()) >= goal_mm:
                return ("reached_goal", f"both feet attached beyond {goal_mm:.0f} mm at {t:.1f} s")
            if t - self._last_contact_s > FALL_NO_CONTACT_S:
                return (
                    "fell",
                    f"no foot in contact with the pipe for {t - self._last_contact_s:.1f} s "
                    f"(last at {self._last_contact_s:.1f} s, rear foot at {min(self.feet_s_mm()):.0f} mm)",
                )
            if self.body_below_pipe():
                return ("fell", f"the body hangs below the pipe at {min(self.feet_s_mm()):.0f} mm")
            if t - self._best_s > STUCK_S:
                return (
                    "stuck",
                    f"no progress for {t - self._best_s:.0f} s (at {self.distance_mm():.0f} mm "
                    f"from the start since {self._best_s:.0f} s)",
                )
            if t >= self.scenario.time_limit_s:
                return (
                    "time_limit",
                    f"time limit {self.scenario.time_limit_s:.0f} s reached at "
                    f"{self.distance_mm():.0f} mm from the start",
                )
            return None
