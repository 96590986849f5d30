"""Every injected servo-bus fault, through the real dynamixel_sdk: the driver raises the right hal.errors
and recovers once the fault clears (the daemon turns the errors into FAULT or a budgeted retry)."""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Iterator

import numpy as np
import pytest

from hal.dynamixel import control_table as ct
from hal.dynamixel.driver import DynamixelServoBus
from hal.errors import CommError, DeviceFault, DeviceMissing
from hal.settings import DEFAULT_JOINTS, DynamixelSettings
from hal.sim.emulators.dynamixel import DynamixelEmulator
from tests.fakes import ManualClock
from tests.test_dynamixel_driver import slow_port  # ~100 ms SDK timeouts: see there why


@pytest.fixture
def clock() -> ManualClock:
    return ManualClock(100.0)


@pytest.fixture(autouse=True)
def _short_gil_switch() -> Iterator[None]:
    # The SDK busy-waits holding the GIL; the emulator thread answering it needs the GIL within the
    # SDK's few-ms timeout, so hand the GIL over more often than the 5 ms default (test process only).
    old = sys.getswitchinterval()
    sys.setswitchinterval(0.0001)
    yield
    sys.setswitchinterval(old)


@pytest.fixture
def emulator(clock: ManualClock) -> Iterator[DynamixelEmulator]:
    emu = DynamixelEmulator(clock=clock, reboot_time_s=0.05).start()
    yield emu
    emu.stop()


@pytest.fixture
def bus(emulator: DynamixelEmulator, clock: ManualClock) -> Iterator[DynamixelServoBus]:
    b = DynamixelServoBus(
        DynamixelSettings(port=emulator.path), DEFAULT_JOINTS, clock, port_handler_factory=slow_port
    )
    b.open()
    yield b
    b.close()


def test_no_reply_is_a_comm_error_naming_nothing_worse(bus, emulator):
    emulator.servo(3).no_reply = -1
    with pytest.raises(CommError, match=r"no status packet|Incorrect status packet"):
        bus.read()


def test_no_reply_clears_and_reads_recover(bus, emulator):
    emulator.servo(3).no_reply = -1
    with pytest.raises(CommError):
        bus.read()
    emulator.servo(3).no_reply = 0
    emulator.wait_idle()
    assert bus.read().position_rad.shape == (6,)


def test_bad_crc_reply_is_a_corrupt_packet_comm_error(bus, emulator):
    emulator.servo(2).bad_crc = 2  # the fast read and the plain fallback both get a bad one
    with pytest.raises(CommError, match="Incorrect status packet"):
        bus.read()
    assert bus.stats().counters["comm_corrupt"] >= 1


def test_bad_crc_reply_recovers_on_the_next_read(bus, emulator):
    emulator.servo(2).bad_crc = 2
    with pytest.raises(CommError):
        bus.read()
    emulator.wait_idle()
    bus.read()


def test_slow_reply_is_a_timeout_and_recovers(bus, emulator):
    emulator.servo(5).slow_reply_s = 0.3  # beyond the ~100 ms timeout the tests give the SDK
    with pytest.raises(CommError, match=r"no status packet|Incorrect status packet"):
        bus.read()
    emulator.servo(5).slow_reply_s = 0.0
    emulator.wait_idle()
    bus.read()
    bus.read()


def test_a_servo_missing_mid_run_is_a_comm_error(bus, emulator):
    emulator.servo(6).missing = True
    with pytest.raises(CommError):
        bus.read()
    emulator.servo(6).missing = False
    emulator.wait_idle()
    bus.read()


def test_a_missing_servo_does_not_disable_fast_sync_read(bus, emulator):
    emulator.servo(6).missing = True
    for _ in range(5):
        with pytest.raises(CommError):
            bus.read()
    assert bus.stats().counters["fast_sync_read"] == 1


def test_overload_is_a_device_fault_naming_joint_and_error(bus, emulator):
    with emulator.locked():
        emulator.servo(3).set_hardware_error(ct.HW_OVERLOAD)
    with pytest.raises(DeviceFault, match=r"M2 \(id 3\): overload; torque OFF"):
        bus.read()


@pytest.mark.parametrize(
    ("bits", "name"),
    [
        (ct.HW_OVERHEATING, "overheating"),
        (ct.HW_INPUT_VOLTAGE, "input voltage"),
        (ct.HW_MOTOR_ENCODER, "motor encoder"),
        (ct.HW_ELECTRICAL_SHOCK, "electrical shock"),
    ],
)
def test_each_hardware_error_is_decoded_by_name(bus, emulator, bits, name):
    with emulator.locked():
        emulator.servo(1).set_hardware_error(bits)
    with pytest.raises(DeviceFault, match=name):
        bus.read()


def test_after_a_hardware_error_reads_go_on_and_carry_it(bus, emulator):
    with emulator.locked():
        emulator.servo(3).set_hardware_error(ct.HW_OVERLOAD)
    with pytest.raises(DeviceFault):
        bus.read()
    state = bus.read()
    assert state.hardware_error_raw[2] == ct.HW_OVERLOAD
    assert state.torque_on[2] is False


def test_a_hardware_error_is_seen_at_once_through_the_alert_bit(bus, emulator, clock):
    bus.read()  # status checked at open; the next periodic check is 0.5 s away on the clock
    with emulator.locked():
        emulator.servo(4).set_hardware_error(ct.HW_OVERHEATING)
    with pytest.raises(DeviceFault, match="overheating"):
        bus.read()


def test_reboot_clears_a_hardware_error_and_readopts_with_torque_on(bus, emulator):
    with emulator.locked():
        emulator.servo(3).set_hardware_error(ct.HW_OVERLOAD)
    with pytest.raises(DeviceFault):
        bus.read()
    bus.reboot("M2")
    servo = emulator.servo(3)
    assert servo.torque_on and servo.get(ct.HARDWARE_ERROR_STATUS) == 0
    assert servo.get(ct.GOAL_POSITION) == servo.get(ct.PRESENT_POSITION)
    state = bus.read()
    assert state.hardware_error_raw == (0,) * 6 and all(state.torque_on)


def test_reboot_restores_the_profile_velocity_ram_item(bus, emulator):
    before = emulator.servo(3).get(ct.PROFILE_VELOCITY)
    bus.reboot("M2")
    assert emulator.servo(3).get(ct.PROFILE_VELOCITY) == before != 0


def test_reboot_rearms_the_watchdog_when_armed(bus, emulator):
    bus.set_watchdog(True)
    bus.reboot("M2")
    assert emulator.servo(3).get(ct.BUS_WATCHDOG) == 10


def test_reboot_of_an_unknown_joint_is_refused(bus):
    with pytest.raises(ValueError, match="unknown joint"):
        bus.reboot("M9")


def test_a_stall_trips_the_watchdog_and_the_next_read_recovers_it(bus, emulator, clock):
    bus.set_watchdog(True)
    clock.t_s += 0.5  # the daemon stalled for 0.5 s > 0.2 s
    with pytest.raises(CommError, match="bus watchdog tripped on M0, M1, M2, M3, M4, M5"):
        bus.read()
    assert {s.get(ct.BUS_WATCHDOG) for s in emulator.servos.values()} == {10}  # cleared and re-armed
    assert bus.stats().counters["watchdog_trips"] == 1


def test_goals_apply_again_after_watchdog_recovery(bus, emulator, clock):
    bus.set_watchdog(True)
    clock.t_s += 0.5
    with pytest.raises(CommError):
        bus.read()
    bus.read()
    bus.write_goals(np.array([-0.2, -0.5, 1.0, 0.3, -0.5, 0.3]))
    emulator.wait_idle()
    assert emulator.servo(4).get(ct.GOAL_POSITION) == ct.joint_to_tick(0.3, DEFAULT_JOINTS["M3"])


def test_watchdog_recovery_holds_where_the_servos_stopped(bus, emulator, clock):
    bus.set_watchdog(True)
    clock.t_s += 0.5
    with pytest.raises(CommError):
        bus.read()
    for s in emulator.servos.values():
        assert s.get(ct.GOAL_POSITION) == s.get(ct.PRESENT_POSITION)


def test_a_watchdog_tripped_elsewhere_is_found_by_the_status_check(bus, emulator, clock):
    bus.set_watchdog(True)
    with emulator.locked():
        emulator.servo(2).table[ct.BUS_WATCHDOG.address] = ct.WATCHDOG_TRIPPED_RAW
    clock.t_s += 0.09  # no gap worth checking, but the 0.5 s status period is not due either
    bus.read()
    clock.t_s += 0.09
    bus.read()
    clock.t_s += 0.09
    bus.read()
    clock.t_s += 0.09
    bus.read()
    clock.t_s += 0.09
    bus.read()
    clock.t_s += 0.09
    with pytest.raises(CommError, match="tripped on M1"):
        bus.read()


def test_open_clears_a_watchdog_left_tripped_by_a_previous_process(emulator, clock):
    with emulator.locked():
        for s in emulator.servos.values():
            s.table[ct.BUS_WATCHDOG.address] = ct.WATCHDOG_TRIPPED_RAW
    bus = DynamixelServoBus(
        DynamixelSettings(port=emulator.path), DEFAULT_JOINTS, clock, port_handler_factory=slow_port
    )
    bus.open()
    assert {s.get(ct.BUS_WATCHDOG) for s in emulator.servos.values()} == {0}


def test_a_vanished_port_is_device_missing(bus, emulator):
    emulator.stop()
    with pytest.raises((DeviceMissing, CommError)):
        bus.read()


def test_reboot_writes_the_configured_position_gains_again(emulator, clock):
    joints = dict(DEFAULT_JOINTS)
    joints["M2"] = dataclasses.replace(joints["M2"], position_i_gain=300)
    bus = DynamixelServoBus(
        DynamixelSettings(port=emulator.path), joints, clock, port_handler_factory=slow_port
    )
    bus.open()
    bus.reboot("M2")  # RAM back at the factory's: Position I Gain 0
    assert emulator.servo(joints["M2"].id).get(ct.POSITION_I_GAIN) == 300
    bus.close()
