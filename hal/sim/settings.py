"""Settings of the simulated world ([sim] in config.toml): geometry, masses, magnets, servos, sensors, solver.

Rules:
- Frozen dataclass with the shared metadata convention ({"doc","unit","min","max","choices"}); the generic
  loader in `avisd/config.py` enforces it and the reference config.toml is generated from it.
- Defaults are the design values of neural.md sections 5 and 6.15 and the proven solver settings of
  shared/reference/sim.md; every number that is a guess says so in its doc.
- Only cross-field checks live in `validate()`, raising ValueError("key: message").
- No mujoco import here: the config loader must be able to import this module without the sim extra.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hal.settings import setting_meta as _m


@dataclass(frozen=True)
class SimSettings:
    """The simulated AVIS-II and its physics (MuJoCo); see hal/sim/model.py for the joint conventions."""

    # --- geometry (neural.md 6.15, LOW estimates until CAD exists) ---
    link_length_m: float = field(
        default=0.24,
        metadata=_m("length of each pitch link M1-M2 and M2-M4 (neural.md 6.15)", "m", min=0.1, max=0.5),
    )
    foot_height_m: float = field(
        default=0.09, metadata=_m("sole (pad plane) to the M1/M4 pitch axis", "m", min=0.04, max=0.2)
    )
    foot_length_m: float = field(
        default=0.12, metadata=_m("foot cap length, toe to heel", "m", min=0.06, max=0.25)
    )
    m3_offset_m: float = field(
        default=0.05,
        metadata=_m("M3 roll joint distance from M2 along the front link", "m", min=0.0, max=0.2),
    )
    pad_radius_m: float = field(
        default=0.005, metadata=_m("radius of the four sphere pads per foot", "m", min=0.002, max=0.02)
    )
    pad_x_m: float = field(
        default=0.045, metadata=_m("pad offset from the sole centre along the foot", "m", min=0.01, max=0.12)
    )
    pad_y_m: float = field(
        default=0.020,
        metadata=_m("pad offset across the foot (pads straddle the crown)", "m", min=0.005, max=0.06),
    )
    magnet_face_height_m: float = field(
        default=0.0035,
        metadata=_m(
            "magnet face above the pad plane (must clear the crown, 2.3 mm on a 6-inch pipe)",
            "m",
            min=0.0,
            max=0.02,
        ),
    )
    plate_height_m: float = field(
        default=0.008,
        metadata=_m(
            "foot plate underside (and the sole sensors) above the pad plane", "m", min=0.004, max=0.03
        ),
    )
    m1_offset_rad: float = field(
        default=0.025,
        metadata=_m(
            "geometric minus paper angle at M1 (makes the asymmetric home flat, neural.md 6.6)",
            "rad",
            min=-0.5,
            max=0.5,
        ),
    )
    m2_offset_rad: float = field(
        default=0.21,
        metadata=_m(
            "geometric minus paper angle at M2 (the -0.21 rad joint-sum offset, neural.md 5/6.6)",
            "rad",
            min=-0.5,
            max=0.5,
        ),
    )
    m4_offset_rad: float = field(
        default=-0.025,
        metadata=_m("geometric minus paper angle at M4 (neural.md 6.6)", "rad", min=-0.5, max=0.5),
    )
    # --- masses (total 4.5 kg, paper; the split is a guess) ---
    foot_mass_kg: float = field(
        default=1.0,
        metadata=_m("each foot: cap, electromagnet, IR and inductive sensors", "kg", min=0.1, max=3.0),
    )
    obstacle_module_mass_kg: float = field(
        default=0.05, metadata=_m("obstacle module IR0..IR2 on the front foot", "kg", min=0.0, max=1.0)
    )
    ankle_mass_kg: float = field(
        default=0.4,
        metadata=_m(
            "each ankle: yaw servo output and the pitch servo M1/M4 with brackets", "kg", min=0.05, max=2.0
        ),
    )
    link_mass_kg: float = field(
        default=0.65, metadata=_m("each pitch link with its brackets", "kg", min=0.05, max=2.0)
    )
    apex_mass_kg: float = field(
        default=0.35, metadata=_m("the apex: M2 output and the M3 servo", "kg", min=0.05, max=2.0)
    )
    # --- electromagnets ---
    magnet_force_n: float = field(
        default=260.0,
        metadata=_m(
            "nominal holding force at contact; 2x the measured one-foot vertical threshold (130 N with "
            "the hind foot holding the arched robot above it, 95 N with the front foot holding it below; "
            "sim.md pitfall 8)",
            "N",
            min=0.0,
            max=2000.0,
        ),
    )
    magnet_full_gap_mm: float = field(
        default=1.5, metadata=_m("air gap up to which the full nominal force acts", "mm", min=0.0, max=10.0)
    )
    magnet_gap_scale_mm: float = field(
        default=2.0,
        metadata=_m("g0 of the fall-off F = F_nom*((g_full+g0)/(g+g0))^2", "mm", min=0.1, max=50.0),
    )
    magnet_range_mm: float = field(
        default=10.0, metadata=_m("no force beyond this air gap", "mm", min=0.5, max=50.0)
    )
    magnet_power_w: float = field(
        default=3.0,
        metadata=_m(
            "electrical power of one magnet that is on (a guess; for cost of transport)",
            "W",
            min=0.0,
            max=100.0,
        ),
    )
    attach_gap_mm: float = field(
        default=4.0,
        metadata=_m("ground truth 'attached': magnet on and air gap below this", "mm", min=0.1, max=20.0),
    )
    # --- contact ---
    friction: float = field(
        default=0.7, metadata=_m("sliding friction pad on steel (silicone ring)", min=0.05, max=2.0)
    )
    # --- servos (ROBOTIS e-manual XM540-W270 / XM430-W350 @ 12 V) ---
    xm540_stall_torque_nm: float = field(
        default=10.6, metadata=_m("XM540-W270 stall torque (M1, M2, M4)", "N*m", min=0.1, max=50.0)
    )
    xm430_stall_torque_nm: float = field(
        default=4.1, metadata=_m("XM430-W350 stall torque (M0, M3, M5)", "N*m", min=0.1, max=50.0)
    )
    xm540_no_load_rpm: float = field(
        default=30.0, metadata=_m("XM540-W270 no-load speed", "rpm", min=1.0, max=300.0)
    )
    xm430_no_load_rpm: float = field(
        default=46.0, metadata=_m("XM430-W350 no-load speed", "rpm", min=1.0, max=300.0)
    )
    xm540_stall_current_a: float = field(
        default=4.4, metadata=_m("XM540-W270 stall current", "A", min=0.1, max=20.0)
    )
    xm430_stall_current_a: float = field(
        default=2.3, metadata=_m("XM430-W350 stall current", "A", min=0.1, max=20.0)
    )
    xm540_kp_nm_rad: float = field(
        default=200.0, metadata=_m("position gain of the XM540 joints", "N*m/rad", min=1.0, max=5000.0)
    )
    xm430_kp_nm_rad: float = field(
        default=80.0, metadata=_m("position gain of the XM430 joints", "N*m/rad", min=1.0, max=5000.0)
    )
    xm540_kv_nms_rad: float = field(
        default=3.0, metadata=_m("damping of the XM540 joints", "N*m*s/rad", min=0.0, max=100.0)
    )
    xm430_kv_nms_rad: float = field(
        default=1.0, metadata=_m("damping of the XM430 joints", "N*m*s/rad", min=0.0, max=100.0)
    )
    xm540_armature_kgm2: float = field(
        default=0.02, metadata=_m("reflected rotor inertia, XM540", "kg*m^2", min=0.0, max=1.0)
    )
    xm430_armature_kgm2: float = field(
        default=0.01, metadata=_m("reflected rotor inertia, XM430", "kg*m^2", min=0.0, max=1.0)
    )
    limp_friction_nm: float = field(
        default=0.3, metadata=_m("gearbox friction of a joint whose torque is off", "N*m", min=0.0, max=10.0)
    )
    integral_time_s: float = field(
        default=0.5,
        metadata=_m(
            "integral time of the servo position loop (removes gravity droop); 0 = pure PD",
            "s",
            min=0.0,
            max=100.0,
        ),
    )
    profile_velocity_rad_s: float = field(
        default=2.0,
        metadata=_m(
            "Profile Velocity (112): setpoint rate limit; 0 = only the no-load speed",
            "rad/s",
            min=0.0,
            max=10.0,
        ),
    )
    overload_s: float = field(
        default=2.0,
        metadata=_m(
            "a joint at stall torque this long trips Overload (Hardware Error bit 5) and goes limp",
            "s",
            min=0.1,
            max=60.0,
        ),
    )
    overload_fraction: float = field(
        default=0.97, metadata=_m("fraction of stall torque that counts as 'at stall'", min=0.5, max=1.0)
    )
    watchdog_s: float = field(
        default=0.2,
        metadata=_m("Bus Watchdog period when armed (hardware.md; 98, unit 20 ms)", "s", min=0.02, max=2.54),
    )
    # --- sensors ---
    ir_range_mm: float = field(
        default=400.0,
        metadata=_m("IR readings beyond this are 0 (paper: en = 400)", "mm", min=10.0, max=2000.0),
    )
    ir_noise_mm: float = field(
        default=1.0,
        metadata=_m("IR gaussian noise sigma ([randomize] ir_noise_mm overrides)", "mm", min=0.0, max=50.0),
    )
    ir_dropout: float = field(
        default=0.005, metadata=_m("probability that one IR reading is 0", min=0.0, max=1.0)
    )
    # The interlock and the controller take "steel under the sole" (IND) as "attached". That is only true
    # if the sensor switches within the gap at which the magnet still holds: at 6 mm (50 N here) LoCo
    # released a foot while the other sat 4.5 mm off the pipe, and for 1-2 ticks no foot was attached
    # (exp2-pipeline seed 1, 2 of 10 trials). So the sensor switches at attach_gap_mm (88 N), as a 4 mm
    # inductive sensor (e.g. LJ12A3-4) mounted flush with the magnet face would; see README "Wiring".
    inductive_range_mm: float = field(
        default=4.0,
        metadata=_m(
            "inductive sensor reports steel within this air gap under the sole centre",
            "mm",
            min=0.5,
            max=30.0,
        ),
    )
    imu_noise_rad: float = field(
        default=0.002, metadata=_m("IMU roll gaussian noise sigma", "rad", min=0.0, max=0.2)
    )
    sensor_period_s: float = field(
        default=0.02,
        metadata=_m("sensor board frame period (seq counts frames at this rate)", "s", min=0.001, max=1.0),
    )
    # --- solver (sim.md section 3; proven settings) ---
    timestep_s: float = field(default=0.002, metadata=_m("MuJoCo timestep", "s", min=0.0005, max=0.005))
    control_chunk_s: float = field(
        default=1.0 / 30.0,
        metadata=_m(
            "longest physics stretch between servo-model updates (one 30 Hz tick)", "s", min=0.002, max=0.1
        ),
    )
    cone: str = field(
        default="elliptic",
        metadata=_m(
            "friction cone (elliptic: no creep, sim.md pitfall 1)", choices=("elliptic", "pyramidal")
        ),
    )
    impratio: float = field(
        default=100.0,
        metadata=_m(
            "friction-to-normal impedance ratio; 100 holds one foot on a vertical pipe with 0.04 mm/s creep",
            min=1.0,
            max=1000.0,
        ),
    )
    noslip_iterations: int = field(
        default=0,
        metadata=_m(
            "no-slip iterations; 0 because 10 (zero creep) breaks left-right symmetry: 9 mrad of "
            "phantom roll "
            "per open-loop crawl cycle",
            min=0,
            max=100,
        ),
    )
    solver_iterations: int = field(default=50, metadata=_m("main solver iterations", min=1, max=1000))
    settle_s: float = field(
        default=0.3, metadata=_m("physics run after placement, before time 0", "s", min=0.0, max=5.0)
    )
    placement_tolerance_mm: float = field(
        default=0.5,
        metadata=_m("placement refuses any robot-pipe penetration deeper than this", "mm", min=0.0, max=10.0),
    )

    def validate(self) -> None:
        if self.plate_height_m <= self.magnet_face_height_m:
            raise ValueError(
                f"plate_height_m: must be above magnet_face_height_m ({self.magnet_face_height_m}), "
                f"got {self.plate_height_m}"
            )
        if self.pad_x_m * 2 >= self.foot_length_m:
            raise ValueError(
                f"pad_x_m: pads must lie within the foot (foot_length_m {self.foot_length_m}), "
                f"got {self.pad_x_m}"
            )
        if self.attach_gap_mm > self.magnet_range_mm:
            raise ValueError(
                f"attach_gap_mm: must not exceed magnet_range_mm ({self.magnet_range_mm}), "
                f"got {self.attach_gap_mm}"
            )

    @property
    def total_mass_kg(self) -> float:
        return (
            2 * (self.foot_mass_kg + self.ankle_mass_kg + self.link_mass_kg)
            + self.apex_mass_kg
            + self.obstacle_module_mass_kg
        )
