"""`avisd servos check | provision` against the emulator: read-only check, EEPROM written only when
confirmed, factory-default servos at 57600 brought to the configured baud."""

from __future__ import annotations

import sys
from collections.abc import Iterator

import pytest

from avisd.cli import main
from hal.dynamixel import control_table as ct
from hal.dynamixel.provision import check_servos, provision_servos
from hal.settings import DEFAULT_JOINTS, MODEL_NUMBERS, DynamixelSettings
from hal.sim.emulators.dynamixel import DynamixelEmulator, EmulatedServo


@pytest.fixture(autouse=True)
def _short_gil_switch() -> Iterator[None]:
    old = sys.getswitchinterval()
    sys.setswitchinterval(0.0001)
    yield
    sys.setswitchinterval(old)


def factory_servos() -> dict[int, EmulatedServo]:
    return {
        j.id: EmulatedServo.factory_default(
            j.id, MODEL_NUMBERS[j.model], position_raw=ct.joint_to_tick(j.home_rad, j)
        )
        for j in DEFAULT_JOINTS.values()
    }


@pytest.fixture
def emu() -> Iterator[DynamixelEmulator]:
    e = DynamixelEmulator(factory_servos()).start()
    yield e
    e.stop()


def settings(emu: DynamixelEmulator) -> DynamixelSettings:
    return DynamixelSettings(port=emu.path, latency_timer_ms=16)


def test_check_finds_factory_servos_at_57600(emu):
    report = check_servos(settings(emu), DEFAULT_JOINTS, baud=57600)
    assert not report.missing
    assert {d.item.name for d in report.differences} >= {
        "return_delay_time",
        "baud_rate",
        "max_position_limit",
    }


def test_check_at_the_configured_baud_finds_them_missing(emu):
    assert len(check_servos(settings(emu), DEFAULT_JOINTS).missing) == 6


def test_check_writes_nothing(emu):
    check_servos(settings(emu), DEFAULT_JOINTS, baud=57600)
    assert emu.writes == []


def test_provision_writes_nothing_unless_confirmed(emu):
    plans: list[str] = []
    provision_servos(settings(emu), DEFAULT_JOINTS, confirm=lambda plan: plans.append(plan) is not None,
                     from_baud=57600)  # fmt: skip
    assert "torque goes OFF" in plans[0]
    assert emu.writes == []


def test_provision_brings_factory_servos_to_the_config(emu):
    report = provision_servos(settings(emu), DEFAULT_JOINTS, confirm=lambda plan: True, from_baud=57600)
    assert report.ok
    assert check_servos(settings(emu), DEFAULT_JOINTS).ok
    assert {s.get(ct.BAUD_RATE) for s in emu.servos.values()} == {ct.BAUD_CODES[1_000_000]}


def test_provision_writes_the_baud_rate_last_on_each_servo(emu):
    provision_servos(settings(emu), DEFAULT_JOINTS, confirm=lambda plan: True, from_baud=57600)
    per_servo = [addr for dxl_id, addr, _ in emu.writes if dxl_id == 3]
    assert per_servo[0] == ct.TORQUE_ENABLE.address and per_servo[-1] == ct.BAUD_RATE.address


def test_cli_check_exit_codes(emu, tmp_path):
    cfg = tmp_path / "avisd.toml"
    cfg.write_text(f'[dynamixel]\nport = "{emu.path}"\nlatency_timer_ms = 16\n')
    assert main(["servos", "check", "--config", str(cfg)]) == 3  # nobody at 1 Mbps
    assert main(["servos", "check", "--config", str(cfg), "--baud", "57600"]) == 1  # differences
    assert main(["servos", "provision", "--config", str(cfg), "--from-baud", "57600", "--yes"]) == 0
    assert main(["servos", "check", "--config", str(cfg)]) == 0
