"""Settings of the HAL parts, as frozen dataclasses that `avisd.config` fills from TOML and validates.

Rules:
- Every field has a default, a unit in its name where it is a physical quantity, and `metadata` that the
  generic loader in `avisd/config.py` enforces and the reference `config.toml` is generated from:
  {"doc": str, "unit": str, "min": number, "max": number, "choices": tuple}.
- No validation logic lives here except cross-field checks in `validate()` methods, which raise
  ValueError("key.path: message") naming the key relative to this section.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


def setting_meta(doc: str, unit: str = "", **limits: Any) -> dict[str, Any]:
    """A settings field's metadata, in the convention the config loader enforces (see the module header)."""
    return {"doc": doc, "unit": unit, **limits}


_m = setting_meta


@dataclass(frozen=True)
class JointSettings:
    """One joint M0..M5: which servo drives it and how joint angles map onto it."""

    id: int = field(default=1, metadata=_m("Dynamixel ID on the bus", min=0, max=252))
    model: str = field(default="XM540-W270", metadata=_m("servo model", choices=("XM540-W270", "XM430-W350")))
    zero_offset_rad: float = field(
        default=0.0,
        metadata=_m("servo angle (rad from tick 2048) at joint angle 0", "rad", min=-3.1416, max=3.1416),
    )
    direction: int = field(
        default=1, metadata=_m("+1 or -1: servo angle = direction*joint + offset", choices=(1, -1))
    )
    min_rad: float = field(default=-3.14, metadata=_m("lower joint limit", "rad", min=-3.1416, max=3.1416))
    max_rad: float = field(default=3.14, metadata=_m("upper joint limit", "rad", min=-3.1416, max=3.1416))
    home_rad: float = field(
        default=0.0, metadata=_m("home posture (neural.md 2.3)", "rad", min=-3.1416, max=3.1416)
    )
    # Position PID gains (RAM items 84, 82, 80), written when the daemon opens the bus and after a reboot;
    # -1 leaves the servo's own value (the factory's is P 800, I 0, D 0). The transitions were tuned against
    # the simulated servo's integral term (README: "On the robot, mind the integral term").
    position_p_gain: int = field(
        default=-1, metadata=_m("Position P Gain written at open (-1 = leave as found)", min=-1, max=16383)
    )
    position_i_gain: int = field(
        default=-1, metadata=_m("Position I Gain written at open (-1 = leave as found)", min=-1, max=16383)
    )
    position_d_gain: int = field(
        default=-1, metadata=_m("Position D Gain written at open (-1 = leave as found)", min=-1, max=16383)
    )

    def validate(self) -> None:
        if self.min_rad >= self.max_rad:
            raise ValueError(f"min_rad: must be below max_rad ({self.max_rad}), got {self.min_rad}")
        if not self.min_rad <= self.home_rad <= self.max_rad:
            raise ValueError(
                f"home_rad: must be within [{self.min_rad}, {self.max_rad}], got {self.home_rad}"
            )


MODEL_NUMBERS: dict[str, int] = {"XM540-W270": 1120, "XM430-W350": 1020}

# Published home and limits (neural.md section 2.3, S5.2 footnote); M1, M2, M4 are XM540-W270. M0's upper
# limit is +0.03 rad, past the published 0 (the extreme of the W_D targets, not a stated stop; the XM430 turns
# a whole revolution in position mode): SISN0's "+" reach bins yaw it there (controller sisn0.toml DEV 7o).
# The controller's own clamp keeps the published 0 everywhere else (controller/data/joints.toml).
DEFAULT_JOINTS: dict[str, JointSettings] = {
    "M0": JointSettings(id=1, model="XM430-W350", min_rad=-3.14, max_rad=0.03, home_rad=0.0),
    "M1": JointSettings(id=2, model="XM540-W270", min_rad=-1.4, max_rad=0.8, home_rad=-0.9),
    "M2": JointSettings(id=3, model="XM540-W270", min_rad=0.0, max_rad=2.25, home_rad=1.54),
    "M3": JointSettings(id=4, model="XM430-W350", min_rad=-3.14, max_rad=3.14, home_rad=0.0),
    "M4": JointSettings(id=5, model="XM540-W270", min_rad=-1.4, max_rad=0.8, home_rad=-0.85),
    "M5": JointSettings(id=6, model="XM430-W350", min_rad=0.0, max_rad=3.14, home_rad=0.0),
}


@dataclass(frozen=True)
class DynamixelSettings:
    """The U2D2 bus (Protocol 2.0). Filled in by the real-HAL work (issue 6)."""

    port: str = field(
        default="/dev/serial/by-id/usb-FTDI_USB__-__Serial_Converter-if00-port0",
        metadata=_m("serial device of the U2D2; use a /dev/serial/by-id path or the udev symlink"),
    )
    baud: int = field(
        default=1_000_000,
        metadata=_m(
            "bus baud rate", "bit/s", choices=(57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000)
        ),
    )
    latency_timer_ms: int = field(
        default=1, metadata=_m("expected FTDI latency timer (udev sets it)", "ms", min=1, max=16)
    )
    deadline_s: float = field(
        default=0.020, metadata=_m("per-call deadline of the bus worker", "s", min=0.002, max=0.5)
    )
    watchdog_s: float = field(
        default=0.2, metadata=_m("Bus Watchdog (98) armed in RUN, unit 20 ms", "s", min=0.02, max=2.54)
    )
    error_budget: int = field(
        default=5,
        metadata=_m("transient comm errors tolerated within budget_window_s before FAULT", min=0, max=1000),
    )
    budget_window_s: float = field(
        default=1.0, metadata=_m("window of the comm-error budget", "s", min=0.1, max=60.0)
    )
    hardware_error_period_s: float = field(
        default=0.5, metadata=_m("how often Hardware Error Status (70) is read", "s", min=0.0, max=10.0)
    )
    profile_velocity_rad_s: float = field(
        default=2.0, metadata=_m("Profile Velocity (112) written at open", "rad/s", min=0.0, max=10.0)
    )
    fast_sync_read: bool = field(
        default=True, metadata=_m("try Fast Sync Read (0x8A) first, fall back to Sync Read")
    )


@dataclass(frozen=True)
class SensorBoardSettings:
    """The Arduino Nano sensor board link. Filled in by the real-HAL work (issue 6)."""

    port: str = field(default="/dev/avis-sensors", metadata=_m("serial device (udev symlink)"))
    baud: int = field(
        default=115_200,
        metadata=_m("serial baud rate", "bit/s", choices=(57600, 115200, 230400, 500000, 1_000_000)),
    )
    max_frame_age_s: float = field(
        default=0.1, metadata=_m("older newest frame = sensor fault", "s", min=0.01, max=5.0)
    )
    max_seq_gap: int = field(
        default=3, metadata=_m("missing frames in a row tolerated before a sensor fault", min=0, max=255)
    )
    reopen_backoff_s: float = field(
        default=0.5, metadata=_m("first back-off when reopening an unplugged board", "s", min=0.05, max=10.0)
    )
    reopen_backoff_max_s: float = field(
        default=5.0, metadata=_m("largest reopen back-off", "s", min=0.1, max=60.0)
    )


@dataclass(frozen=True)
class MagnetSettings:
    """The MOSFET electromagnet drivers on the Pi's GPIO."""

    front_pin: int = field(default=17, metadata=_m("BCM GPIO of the front-foot magnet driver", min=0, max=27))
    hind_pin: int = field(default=27, metadata=_m("BCM GPIO of the hind-foot magnet driver", min=0, max=27))
    active_high: bool = field(default=True, metadata=_m("True: GPIO high = magnet on"))
    pin_factory: str = field(
        default="lgpio", metadata=_m("gpiozero pin factory", choices=("lgpio", "rpigpio", "native", "mock"))
    )

    def validate(self) -> None:
        if self.front_pin == self.hind_pin:
            raise ValueError(f"hind_pin: duplicate pin {self.hind_pin}, already front_pin")
