"""X-series (XM540-W270, XM430-W350) control table: addresses, sizes, units and raw<->SI conversions.

Rules:
- Addresses and units come from hardware.md section 2.2 (eManual, cross-checked with the SDK's .model
  files); both models share every address used here.
- Raw device integers end in `_raw`; the SDK hands back unsigned values, `signed()` converts them.
- Servo angle 0 rad is tick 2048 (the middle of the 0..4095 position-mode range). The joint frame maps
  as servo_rad = direction * joint_rad + zero_offset_rad (hal.settings.JointSettings).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hal.settings import JointSettings


@dataclass(frozen=True)
class Item:
    name: str
    address: int
    size: int
    signed: bool = False
    eeprom: bool = False


MODEL_NUMBER = Item("model_number", 0, 2, eeprom=True)
FIRMWARE_VERSION = Item("firmware_version", 6, 1, eeprom=True)
ID = Item("id", 7, 1, eeprom=True)
BAUD_RATE = Item("baud_rate", 8, 1, eeprom=True)
RETURN_DELAY_TIME = Item("return_delay_time", 9, 1, eeprom=True)  # unit 2 us
DRIVE_MODE = Item("drive_mode", 10, 1, eeprom=True)  # bit0 reverse, bit2 time-based profile
OPERATING_MODE = Item("operating_mode", 11, 1, eeprom=True)
HOMING_OFFSET = Item("homing_offset", 20, 4, signed=True, eeprom=True)
TEMPERATURE_LIMIT = Item("temperature_limit", 31, 1, eeprom=True)
MAX_VOLTAGE_LIMIT = Item("max_voltage_limit", 32, 2, eeprom=True)
MIN_VOLTAGE_LIMIT = Item("min_voltage_limit", 34, 2, eeprom=True)
PWM_LIMIT = Item("pwm_limit", 36, 2, eeprom=True)
CURRENT_LIMIT = Item("current_limit", 38, 2, eeprom=True)
VELOCITY_LIMIT = Item("velocity_limit", 44, 4, eeprom=True)
MAX_POSITION_LIMIT = Item("max_position_limit", 48, 4, eeprom=True)
MIN_POSITION_LIMIT = Item("min_position_limit", 52, 4, eeprom=True)
STARTUP_CONFIGURATION = Item("startup_configuration", 60, 1, eeprom=True)
SHUTDOWN = Item("shutdown", 63, 1, eeprom=True)
TORQUE_ENABLE = Item("torque_enable", 64, 1)
LED = Item("led", 65, 1)
STATUS_RETURN_LEVEL = Item("status_return_level", 68, 1)
REGISTERED_INSTRUCTION = Item("registered_instruction", 69, 1)
HARDWARE_ERROR_STATUS = Item("hardware_error_status", 70, 1)
VELOCITY_I_GAIN = Item("velocity_i_gain", 76, 2)
VELOCITY_P_GAIN = Item("velocity_p_gain", 78, 2)
POSITION_D_GAIN = Item("position_d_gain", 80, 2)
POSITION_I_GAIN = Item("position_i_gain", 82, 2)
POSITION_P_GAIN = Item("position_p_gain", 84, 2)
BUS_WATCHDOG = Item("bus_watchdog", 98, 1, signed=True)  # unit 20 ms; reads -1 once tripped
GOAL_PWM = Item("goal_pwm", 100, 2, signed=True)
GOAL_CURRENT = Item("goal_current", 102, 2, signed=True)
GOAL_VELOCITY = Item("goal_velocity", 104, 4, signed=True)
PROFILE_ACCELERATION = Item("profile_acceleration", 108, 4)
PROFILE_VELOCITY = Item("profile_velocity", 112, 4)
GOAL_POSITION = Item("goal_position", 116, 4, signed=True)
REALTIME_TICK = Item("realtime_tick", 120, 2)
MOVING = Item("moving", 122, 1)
MOVING_STATUS = Item("moving_status", 123, 1)
PRESENT_PWM = Item("present_pwm", 124, 2, signed=True)
PRESENT_CURRENT = Item("present_current", 126, 2, signed=True)
PRESENT_VELOCITY = Item("present_velocity", 128, 4, signed=True)
PRESENT_POSITION = Item("present_position", 132, 4, signed=True)
VELOCITY_TRAJECTORY = Item("velocity_trajectory", 136, 4, signed=True)
POSITION_TRAJECTORY = Item("position_trajectory", 140, 4, signed=True)
PRESENT_INPUT_VOLTAGE = Item("present_input_voltage", 144, 2)
PRESENT_TEMPERATURE = Item("present_temperature", 146, 1)

ITEMS: tuple[Item, ...] = tuple(v for v in list(globals().values()) if isinstance(v, Item))
TABLE_SIZE = 662  # up to Indirect Data 56 (661)

# The per-tick read block: Present Current (126) .. Present Temperature (146), 21 bytes.
READ_BLOCK_START = PRESENT_CURRENT.address
READ_BLOCK_LEN = PRESENT_TEMPERATURE.address + PRESENT_TEMPERATURE.size - READ_BLOCK_START
# The slow status block: Torque Enable (64) .. Hardware Error Status (70), 7 bytes.
STATUS_BLOCK_START = TORQUE_ENABLE.address
STATUS_BLOCK_LEN = HARDWARE_ERROR_STATUS.address + 1 - STATUS_BLOCK_START

OPERATING_MODE_POSITION = 3
DRIVE_MODE_REVERSE = 0x01
DRIVE_MODE_TIME_PROFILE = 0x04
WATCHDOG_TRIPPED_RAW = 0xFF  # -1 as the unsigned byte the SDK returns
WATCHDOG_UNIT_S = 0.020

# Hardware Error Status (70) bits and their names.
HW_INPUT_VOLTAGE = 0x01
HW_OVERHEATING = 0x04
HW_MOTOR_ENCODER = 0x08
HW_ELECTRICAL_SHOCK = 0x10
HW_OVERLOAD = 0x20
HARDWARE_ERROR_NAMES: dict[int, str] = {
    HW_INPUT_VOLTAGE: "input voltage",
    HW_OVERHEATING: "overheating",
    HW_MOTOR_ENCODER: "motor encoder",
    HW_ELECTRICAL_SHOCK: "electrical shock",
    HW_OVERLOAD: "overload",
}

# Baud Rate (8) codes.
BAUD_CODES: dict[int, int] = {
    9600: 0,
    57600: 1,
    115200: 2,
    1_000_000: 3,
    2_000_000: 4,
    3_000_000: 5,
    4_000_000: 6,
    4_500_000: 7,
}

TICKS_PER_REV = 4096
CENTER_TICK = 2048
RAD_PER_TICK = 2.0 * math.pi / TICKS_PER_REV
VELOCITY_UNIT_RPM = 0.229
RAD_S_PER_VELOCITY_RAW = VELOCITY_UNIT_RPM * 2.0 * math.pi / 60.0
A_PER_CURRENT_RAW = 0.00269
V_PER_VOLTAGE_RAW = 0.1


def signed(value_raw: int, size: int) -> int:
    """Two's-complement view of an unsigned `size`-byte value (the SDK returns unsigned ints)."""
    bits = 8 * size
    value_raw &= (1 << bits) - 1
    return value_raw - (1 << bits) if value_raw >= 1 << (bits - 1) else value_raw


def unsigned(value: int, size: int) -> int:
    return value & ((1 << (8 * size)) - 1)


def decode_hardware_error(bits_raw: int) -> list[str]:
    """Names of the set Hardware Error Status bits, e.g. ['overload']; unknown bits as 'bit N'."""
    names = [name for bit, name in HARDWARE_ERROR_NAMES.items() if bits_raw & bit]
    known = sum(HARDWARE_ERROR_NAMES)
    names += [f"bit {i}" for i in range(8) if bits_raw & (1 << i) & ~known]
    return names


def servo_rad_to_tick(servo_rad: float) -> float:
    return CENTER_TICK + servo_rad / RAD_PER_TICK


def joint_to_tick(joint_rad: float, joint: JointSettings) -> int:
    """Goal Position (116) for a joint angle: servo_rad = direction*joint + zero_offset."""
    return round(servo_rad_to_tick(joint.direction * joint_rad + joint.zero_offset_rad))


def tick_to_joint(tick_raw: int, joint: JointSettings) -> float:
    servo_rad = (tick_raw - CENTER_TICK) * RAD_PER_TICK
    return joint.direction * (servo_rad - joint.zero_offset_rad)


def velocity_to_joint(velocity_raw: int, joint: JointSettings) -> float:
    return joint.direction * velocity_raw * RAD_S_PER_VELOCITY_RAW


def current_to_joint(current_raw: int, joint: JointSettings) -> float:
    return joint.direction * current_raw * A_PER_CURRENT_RAW


def rad_s_to_profile_velocity(speed_rad_s: float) -> int:
    """Profile Velocity (112) raw for a speed; 0 means no limit, so a tiny positive speed becomes 1."""
    if speed_rad_s <= 0.0:
        return 0
    return max(1, round(speed_rad_s / RAD_S_PER_VELOCITY_RAW))


def position_limits_raw(joint: JointSettings) -> tuple[int, int]:
    """(min, max) Position Limit (52, 48) that match the joint's [min_rad, max_rad], in ticks."""
    a = joint_to_tick(joint.min_rad, joint)
    b = joint_to_tick(joint.max_rad, joint)
    return min(a, b), max(a, b)
