"""Check and (explicitly) provision the servos' EEPROM so the daemon's open() accepts them.

Rules:
- `check_servos` only reads. `provision_servos` writes EEPROM and only after `confirm(plan)` returned
  True; EEPROM is writable only with torque off, so provisioning turns torque OFF on every servo it
  changes (the joint goes limp: the plan says so, and the robot must be on the bench or supported).
  Torque stays off afterwards; the daemon's open() adopts the pose and turns it on.
- The Baud Rate item is written last on each servo; then the bus is switched to the new rate and every
  servo is checked again there.
- Every SDK result becomes a hal.errors exception (same boundary rule as the driver).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import dynamixel_sdk
import serial

from hal.dynamixel import control_table as ct
from hal.dynamixel.driver import Difference, ExclusivePortHandler, eeprom_differences, expected_eeprom
from hal.errors import CommError, DeviceMissing
from hal.ports import JOINT_NAMES
from hal.settings import MODEL_NUMBERS, DynamixelSettings, JointSettings


@dataclass
class CheckReport:
    missing: list[str] = field(default_factory=list)  # "M2 (id 3): no status packet"
    wrong_model: list[str] = field(default_factory=list)
    differences: list[Difference] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not (self.missing or self.wrong_model or self.differences)

    def lines(self) -> list[str]:
        return (
            [f"missing: {m}" for m in self.missing]
            + [f"model: {m}" for m in self.wrong_model]
            + [f"differs: {d}" for d in self.differences]
        )


class _Bus:
    def __init__(self, port: str, baud: int, latency_timer_ms: int) -> None:
        self.port: Any = ExclusivePortHandler(port, latency_timer_ms)
        self.ph: Any = dynamixel_sdk.PacketHandler(2.0)
        try:
            self.port.openPort()
        except (serial.SerialException, OSError) as exc:
            raise DeviceMissing(f"dynamixel.port: {port} cannot be opened: {exc}") from exc
        self.set_baud(baud)

    def set_baud(self, baud: int) -> None:
        if not self.port.setBaudRate(baud):
            raise DeviceMissing(f"the SDK cannot set {baud} bit/s")

    def ping(self, dxl_id: int) -> int | None:
        model, result, _ = self.ph.ping(self.port, dxl_id)
        return int(model) if result == dynamixel_sdk.COMM_SUCCESS else None

    def read(self, dxl_id: int, address: int, length: int) -> bytes:
        data, result, err = self.ph.readTxRx(self.port, dxl_id, address, length)
        if result != dynamixel_sdk.COMM_SUCCESS or err & 0x7F:
            raise CommError(
                f"read id {dxl_id} @{address}: {self.ph.getTxRxResult(result)} "
                f"{self.ph.getRxPacketError(err)}"
            )
        return bytes(data)

    def write(self, dxl_id: int, item: ct.Item, value: int) -> None:
        data = list(ct.unsigned(value, item.size).to_bytes(item.size, "little"))
        result, err = self.ph.writeTxRx(self.port, dxl_id, item.address, item.size, data)
        if result != dynamixel_sdk.COMM_SUCCESS or err & 0x7F:
            raise CommError(
                f"write {item.name} = {value} to id {dxl_id}: {self.ph.getTxRxResult(result)} "
                f"{self.ph.getRxPacketError(err)}"
            )

    def close(self) -> None:
        self.port.closePort()


def _check(bus: _Bus, settings: DynamixelSettings, joints: Mapping[str, JointSettings]) -> CheckReport:
    report = CheckReport()
    for name in JOINT_NAMES:
        j = joints[name]
        model = bus.ping(j.id)
        if model is None:
            report.missing.append(f"{name} (id {j.id}): no answer at {bus.port.getBaudRate()} bit/s")
            continue
        if model != MODEL_NUMBERS[j.model]:
            report.wrong_model.append(f"{name} (id {j.id}): model {model}, expected {MODEL_NUMBERS[j.model]}")
            continue
        report.differences += eeprom_differences(name, j, settings, bus.read(j.id, 0, 64))
    return report


def check_servos(
    settings: DynamixelSettings, joints: Mapping[str, JointSettings], *, baud: int | None = None
) -> CheckReport:
    bus = _Bus(settings.port, baud or settings.baud, settings.latency_timer_ms)
    try:
        return _check(bus, settings, joints)
    finally:
        bus.close()


def plan_text(report: CheckReport) -> str:
    by_joint: dict[str, list[Difference]] = {}
    for d in report.differences:
        by_joint.setdefault(d.joint, []).append(d)
    lines = ["EEPROM changes (torque goes OFF on these servos: the joints go limp):"]
    for joint, diffs in by_joint.items():
        lines.append(
            f"  {joint} (id {diffs[0].dxl_id}): "
            + ", ".join(f"{d.item.name} {d.actual_raw} -> {d.expected_raw}" for d in diffs)
        )
    return "\n".join(lines)


def provision_servos(
    settings: DynamixelSettings,
    joints: Mapping[str, JointSettings],
    *,
    confirm: Callable[[str], bool],
    from_baud: int | None = None,
) -> CheckReport:
    """Write the differing EEPROM items after confirmation; returns the check report afterwards."""
    bus = _Bus(settings.port, from_baud or settings.baud, settings.latency_timer_ms)
    try:
        report = _check(bus, settings, joints)
        if report.missing or report.wrong_model:
            return report
        if not report.differences or not confirm(plan_text(report)):
            return report
        by_id: dict[int, list[Difference]] = {}
        for d in report.differences:
            by_id.setdefault(d.dxl_id, []).append(d)
        for dxl_id, diffs in by_id.items():
            bus.write(dxl_id, ct.TORQUE_ENABLE, 0)  # explicit and confirmed: EEPROM is locked with torque on
            for d in sorted(diffs, key=lambda d: d.item is ct.BAUD_RATE):  # baud last
                bus.write(dxl_id, d.item, d.expected_raw)
        bus.set_baud(settings.baud)
        return _check(bus, settings, joints)
    finally:
        bus.close()


__all__ = ["CheckReport", "check_servos", "expected_eeprom", "plan_text", "provision_servos"]
