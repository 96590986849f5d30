"""The emulators on their own: raw eManual packets in, eManual status bytes out (independent of our driver
and of the SDK), Protocol 2.0 servo semantics, and clean start/stop of both emulators."""

from __future__ import annotations

import os
import select
import subprocess
import sys
import textwrap
import time
import tty
from collections.abc import Iterator

import pytest

from hal.dynamixel import control_table as ct
from hal.dynamixel import protocol2 as p2
from hal.sim.emulators.dynamixel import DynamixelEmulator, EmulatedServo
from hal.sim.emulators.sensorboard import SensorBoardEmulator
from tests.fakes import ManualClock
from tests.test_protocol2 import (
    EMANUAL_PING_1,
    EMANUAL_PING_STATUS,
    EMANUAL_READ_132_4,
    EMANUAL_READ_STATUS,
    EMANUAL_REBOOT_1,
    EMANUAL_REBOOT_STATUS,
    EMANUAL_SYNC_READ,
    EMANUAL_SYNC_WRITE,
    EMANUAL_WRITE_116_512,
)


class Frozen:
    def advance(self, now_s, servos) -> None:
        pass


class Wire:
    """A raw client on the pty: write bytes, read whatever comes back within a short window."""

    def __init__(self, path: str) -> None:
        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
        tty.setraw(self.fd)

    def transact(self, packet: bytes, expect: int | None = None, wait_s: float = 0.3) -> bytes:
        os.write(self.fd, packet)
        out = b""
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline and (expect is None or len(out) < expect):
            ready, _, _ = select.select([self.fd], [], [], 0.02)
            if ready:
                out += os.read(self.fd, 1024)
        return out

    def close(self) -> None:
        os.close(self.fd)


@pytest.fixture
def clock() -> ManualClock:
    return ManualClock(10.0)


def emanual_servo(dxl_id: int) -> EmulatedServo:
    """A servo like the eManual examples' (model 1030, firmware 0x26, present position 166)."""
    s = EmulatedServo.factory_default(dxl_id, 1030, position_raw=0xA6)
    s.set(ct.FIRMWARE_VERSION, 0x26)
    return s


@pytest.fixture
def emu(clock: ManualClock) -> Iterator[DynamixelEmulator]:
    servos = {1: emanual_servo(1), 2: emanual_servo(2)}
    e = DynamixelEmulator(servos, plant=Frozen(), clock=clock).start()
    yield e
    e.stop()


@pytest.fixture
def wire(emu: DynamixelEmulator) -> Iterator[Wire]:
    w = Wire(emu.path)
    yield w
    w.close()


def test_emanual_ping_gets_the_emanual_status(wire, emu):
    emu.servo(1).model_number = 1030
    assert wire.transact(EMANUAL_PING_1, len(EMANUAL_PING_STATUS)) == EMANUAL_PING_STATUS


def test_emanual_read_gets_the_emanual_status(wire):
    assert wire.transact(EMANUAL_READ_132_4, len(EMANUAL_READ_STATUS)) == EMANUAL_READ_STATUS


def test_emanual_reboot_gets_the_emanual_status(wire):
    assert wire.transact(EMANUAL_REBOOT_1, len(EMANUAL_REBOOT_STATUS)) == EMANUAL_REBOOT_STATUS


def test_emanual_write_sets_goal_position(wire, emu):
    reply = wire.transact(EMANUAL_WRITE_116_512, 11)
    assert p2.decode_status(reply).error == 0
    assert emu.servo(1).get(ct.GOAL_POSITION) == 512


def test_emanual_sync_write_sets_both_goals_without_a_reply(wire, emu):
    assert wire.transact(EMANUAL_SYNC_WRITE, wait_s=0.1) == b""
    assert (emu.servo(1).get(ct.GOAL_POSITION), emu.servo(2).get(ct.GOAL_POSITION)) == (150, 170)


def test_emanual_sync_read_gets_one_status_per_servo_in_order(wire):
    reply = wire.transact(EMANUAL_SYNC_READ, 2 * 15)
    first, second = p2.decode_status(reply[:15]), p2.decode_status(reply[15:])
    assert (first.dxl_id, second.dxl_id) == (1, 2)
    assert reply[:15] == EMANUAL_READ_STATUS


def test_fast_sync_read_gets_one_packet_from_the_broadcast_id(wire):
    reply = wire.transact(p2.sync_read(132, 4, [1, 2], fast=True), 8 + 2 * 8)
    blocks = p2.decode_fast_sync_status(reply, 4)
    assert [(b.dxl_id, int.from_bytes(b.params, "little")) for b in blocks] == [(1, 166), (2, 166)]


def test_fast_sync_read_is_silent_when_unsupported(wire, emu):
    emu.fast_sync_read_supported = False
    assert wire.transact(p2.sync_read(132, 4, [1, 2], fast=True), wait_s=0.1) == b""


def test_broadcast_ping_answers_every_servo(wire):
    reply = wire.transact(p2.ping(p2.BROADCAST_ID), 2 * 14)
    assert [p2.decode_status(reply[i : i + 14]).dxl_id for i in (0, 14)] == [1, 2]


def test_an_instruction_with_a_bad_crc_is_never_executed(wire, emu):
    bad = bytearray(EMANUAL_WRITE_116_512)
    bad[-1] ^= 0xFF
    reply = wire.transact(bytes(bad), 11)
    assert p2.decode_status(reply).error_number == p2.ERR_CRC
    assert emu.servo(1).get(ct.GOAL_POSITION) != 512


def test_garbage_before_a_packet_is_skipped(wire):
    assert wire.transact(b"\x00\xff\x13" + EMANUAL_READ_132_4, 15) == EMANUAL_READ_STATUS


def test_eeprom_is_locked_while_torque_is_on(wire, emu):
    emu.servo(1).set(ct.TORQUE_ENABLE, 1)
    reply = wire.transact(p2.write(1, ct.RETURN_DELAY_TIME.address, b"\x00"), 11)
    assert p2.decode_status(reply).error_number == p2.ERR_ACCESS
    assert emu.servo(1).get(ct.RETURN_DELAY_TIME) == 250


def test_a_goal_outside_the_position_limits_is_a_data_limit_error(wire, emu):
    emu.servo(1).set(ct.MAX_POSITION_LIMIT, 3000)
    reply = wire.transact(p2.write(1, 116, p2.u32(3500)), 11)
    assert p2.decode_status(reply).error_number == p2.ERR_DATA_LIMIT


def test_status_return_level_1_answers_reads_but_not_writes(wire, emu):
    emu.servo(1).set(ct.STATUS_RETURN_LEVEL, 1)
    assert wire.transact(EMANUAL_WRITE_116_512, wait_s=0.1) == b""
    assert wire.transact(EMANUAL_READ_132_4, 15) == EMANUAL_READ_STATUS


def arm_watchdog(wire: Wire, dxl_id: int = 1, value: int = 5) -> None:
    wire.transact(p2.write(dxl_id, ct.TORQUE_ENABLE.address, b"\x01"), 11)
    wire.transact(p2.write(dxl_id, ct.BUS_WATCHDOG.address, bytes((value,))), 11)


def test_watchdog_trips_after_a_gap_and_reads_minus_one(wire, emu, clock):
    arm_watchdog(wire)
    clock.t_s += 0.2  # > 5 * 20 ms
    reply = wire.transact(p2.read(1, ct.BUS_WATCHDOG.address, 1), 12)
    assert ct.signed(p2.decode_status(reply).params[0], 1) == -1


def test_watchdog_does_not_trip_while_packets_keep_coming(wire, emu, clock):
    arm_watchdog(wire)
    for _ in range(5):
        clock.t_s += 0.05
        wire.transact(p2.ping(1), 14)
    assert emu.servo(1).get(ct.BUS_WATCHDOG) == 5


def test_a_tripped_watchdog_rejects_goal_writes_with_data_range_error(wire, emu, clock):
    arm_watchdog(wire)
    clock.t_s += 0.2
    reply = wire.transact(p2.write(1, 116, p2.u32(1000)), 11)
    assert p2.decode_status(reply).error_number == p2.ERR_DATA_RANGE
    assert emu.servo(1).get(ct.GOAL_POSITION) != 1000


def test_a_tripped_watchdog_ignores_sync_written_goals(wire, emu, clock):
    arm_watchdog(wire)
    clock.t_s += 0.2
    wire.transact(p2.ping(1), 14)
    wire.transact(p2.sync_write(116, 4, [(1, p2.u32(1000))]), wait_s=0.05)
    assert emu.servo(1).get(ct.GOAL_POSITION) != 1000


def test_writing_zero_clears_a_tripped_watchdog_and_goals_apply_again(wire, emu, clock):
    arm_watchdog(wire)
    clock.t_s += 0.2
    wire.transact(p2.write(1, ct.BUS_WATCHDOG.address, b"\x00"), 11)
    reply = wire.transact(p2.write(1, 116, p2.u32(1000)), 11)
    assert p2.decode_status(reply).error == 0 and emu.servo(1).get(ct.GOAL_POSITION) == 1000


def test_a_tripped_watchdog_keeps_torque_on(wire, emu, clock):
    arm_watchdog(wire)
    clock.t_s += 0.2
    wire.transact(p2.ping(1), 14)
    assert emu.servo(1).torque_on


def test_overload_shuts_down_torque_until_reboot(wire, emu):
    wire.transact(p2.write(1, ct.TORQUE_ENABLE.address, b"\x01"), 11)
    with emu.locked():
        emu.servo(1).set_hardware_error(ct.HW_OVERLOAD)
    reply = wire.transact(p2.write(1, ct.TORQUE_ENABLE.address, b"\x01"), 11)
    assert p2.decode_status(reply).alert
    assert not emu.servo(1).torque_on
    wire.transact(EMANUAL_REBOOT_1, 11)
    emu.wait_idle()
    assert emu.servo(1).get(ct.HARDWARE_ERROR_STATUS) == 0


def test_every_status_carries_the_alert_bit_during_a_hardware_error(wire, emu):
    with emu.locked():
        emu.servo(1).set_hardware_error(ct.HW_OVERHEATING)
    assert p2.decode_status(wire.transact(p2.ping(1), 14)).alert


def test_a_rebooting_servo_is_silent_for_a_while(wire, emu):
    emu.reboot_time_s = 0.5
    wire.transact(EMANUAL_REBOOT_1, 11)
    assert wire.transact(p2.ping(1), wait_s=0.1) == b""


def test_a_missing_servo_does_not_answer(wire, emu):
    emu.servo(2).missing = True
    assert wire.transact(p2.ping(2), wait_s=0.1) == b""


def test_no_reply_fault_drops_n_replies_then_answers(wire, emu):
    emu.servo(1).no_reply = 1
    assert wire.transact(p2.ping(1), wait_s=0.1) == b""
    assert p2.decode_status(wire.transact(p2.ping(1), 14)).dxl_id == 1


def test_bad_crc_fault_corrupts_the_reply(wire, emu):
    emu.servo(1).bad_crc = 1
    with pytest.raises(p2.PacketError, match="CRC"):
        p2.decode_status(wire.transact(p2.ping(1), 14))


def test_standalone_servo_moves_toward_its_goal_at_profile_speed(clock):
    s = EmulatedServo.factory_default(1, 1120, position_raw=2048)
    s.set(ct.TORQUE_ENABLE, 1)
    s.set(ct.PROFILE_VELOCITY, 100)  # 22.9 rpm = 1563 ticks/s
    s.set(ct.GOAL_POSITION, 3048)
    from hal.sim.emulators.dynamixel import StandalonePlant

    plant = StandalonePlant()
    plant.advance(0.0, {1: s})
    plant.advance(0.5, {1: s})
    assert s.get(ct.PRESENT_POSITION) == pytest.approx(2048 + 0.5 * 100 * 0.229 / 60 * 4096, abs=1)
    assert s.get(ct.PRESENT_VELOCITY) == 100


def test_a_limp_servo_does_not_move():
    s = EmulatedServo.factory_default(1, 1120, position_raw=2048)
    s.set(ct.GOAL_POSITION, 3048)
    from hal.sim.emulators.dynamixel import StandalonePlant

    plant = StandalonePlant()
    plant.advance(0.0, {1: s})
    plant.advance(1.0, {1: s})
    assert s.get(ct.PRESENT_POSITION) == 2048


def test_a_servo_at_another_baud_does_not_hear_the_bus(wire, emu):
    import termios

    attrs = termios.tcgetattr(wire.fd)
    attrs[4] = attrs[5] = termios.B1000000  # the client runs 1 Mbps; the servos are at 57600 (code 1)
    termios.tcsetattr(wire.fd, termios.TCSANOW, attrs)
    assert wire.transact(p2.ping(1), wait_s=0.1) == b""


def test_the_dynamixel_emulator_stops_its_thread_and_link(tmp_path):
    link = tmp_path / "dxl"
    emu = DynamixelEmulator(link=str(link)).start()
    assert link.is_symlink()
    thread = emu._thread
    emu.stop()
    assert thread is not None and not thread.is_alive()
    assert not link.exists()


def test_the_sensorboard_emulator_stops_its_thread_and_link(tmp_path):
    link = tmp_path / "sb"
    emu = SensorBoardEmulator(link=str(link)).start()
    thread = emu._thread
    emu.stop()
    assert thread is not None and not thread.is_alive()
    assert not link.exists()


def test_running_emulators_do_not_keep_a_process_alive():
    child = textwrap.dedent(
        """
        from hal.sim.emulators.dynamixel import DynamixelEmulator
        from hal.sim.emulators.sensorboard import SensorBoardEmulator
        DynamixelEmulator().start()
        SensorBoardEmulator().start()
        print("started")
        """
    )
    out = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, timeout=30)
    assert out.returncode == 0 and "started" in out.stdout


def test_avisd_emulate_runs_until_sigterm_and_removes_its_link(tmp_path):
    link = tmp_path / "dxl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "avisd", "emulate", "dynamixel", "--link", str(link)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        assert "dynamixel emulator" in proc.stdout.readline()
        assert link.is_symlink()
        proc.terminate()
        assert proc.wait(timeout=10) == 0
    finally:
        proc.kill()
    assert not link.exists()
