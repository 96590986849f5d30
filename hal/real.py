"""make_real_hal: the robot's Hal from the config sections (Dynamixel bus, sensor board, GPIO magnets).

Rules: builds objects only; nothing is opened here (the daemon opens the bus in its worker, starts the
sensor board on its loop and claims the magnets). Takes either the whole config object (anything with
`.dynamixel`, `.sensorboard`, `.magnets`, `.joints` attributes: hal never imports avisd) or the parts.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from hal.dynamixel.driver import DynamixelServoBus
from hal.magnets import GpioMagnets
from hal.ports import Clock, Hal
from hal.sensorboard.driver import SerialSensorBoard
from hal.settings import DEFAULT_JOINTS, DynamixelSettings, JointSettings, MagnetSettings, SensorBoardSettings


def make_real_hal(
    config: Any = None,
    *,
    clock: Clock,
    dynamixel: DynamixelSettings | None = None,
    sensorboard: SensorBoardSettings | None = None,
    magnets: MagnetSettings | None = None,
    joints: Mapping[str, JointSettings] | None = None,
    pin_factory: Any = None,
) -> Hal:
    """The real Hal; explicit parts override the ones taken from `config`."""
    dynamixel = dynamixel or getattr(config, "dynamixel", None) or DynamixelSettings()
    sensorboard = sensorboard or getattr(config, "sensorboard", None) or SensorBoardSettings()
    magnets = magnets or getattr(config, "magnets", None) or MagnetSettings()
    joints = joints or getattr(config, "joints", None) or DEFAULT_JOINTS
    return Hal(
        servos=DynamixelServoBus(dynamixel, joints, clock),
        sensors=SerialSensorBoard(sensorboard, clock),
        magnets=GpioMagnets(magnets, pin_factory=pin_factory),
    )
