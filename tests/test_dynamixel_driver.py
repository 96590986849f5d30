"""DynamixelServoBus over the real dynamixel_sdk against the pty servo-bus emulator: open, read, write, hold.

The driver and the emulator share one manual clock, so watchdog and status timing need no real sleeps.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Iterator

import numpy as np
import pytest
from structlog.testing import capture_logs

from hal.dynamixel import control_table as ct
from hal.dynamixel.driver import DynamixelServoBus, ExclusivePortHandler, eeprom_differences
from hal.errors import ConfigMismatch, DeviceMissing, SafetyRefused
from hal.ports import JOINT_NAMES
from hal.settings import DEFAULT_JOINTS, DynamixelSettings
from hal.sim.emulators.dynamixel import DynamixelEmulator, EmulatedServo
from tests.fakes import ManualClock


@pytest.fixture
def clock() -> ManualClock:
    return ManualClock(100.0)


@pytest.fixture(autouse=True)
def _short_gil_switch() -> Iterator[None]:
    # The SDK busy-waits holding the GIL; the emulator thread answering it needs the GIL soon, so hand
    # the GIL over more often than the 5 ms default (test process only).
    old = sys.getswitchinterval()
    sys.setswitchinterval(0.0001)
    yield
    sys.setswitchinterval(old)


@pytest.fixture
def emulator(clock: ManualClock) -> Iterator[DynamixelEmulator]:
    emu = DynamixelEmulator(clock=clock).start()
    yield emu
    emu.stop()


# The SDK's reply timeout is 2 * latency + 2 ms. On the robot the latency is 1 ms (udev rule); here the
# "servo" is a Python thread that a loaded 2-core machine may not schedule for tens of ms, so the tests
# give the SDK a 50 ms latency (about 100 ms timeouts): a timeout in a test then means a missing reply.
TEST_LATENCY_MS = 50


def slow_port(port: str, latency_ms: float) -> ExclusivePortHandler:
    return ExclusivePortHandler(port, TEST_LATENCY_MS)


def make_bus(
    emulator: DynamixelEmulator, clock: ManualClock, joints=DEFAULT_JOINTS, **kw
) -> DynamixelServoBus:
    settings = DynamixelSettings(port=emulator.path, **kw)
    return DynamixelServoBus(settings, joints, clock, port_handler_factory=slow_port)


@pytest.fixture
def bus(emulator: DynamixelEmulator, clock: ManualClock) -> Iterator[DynamixelServoBus]:
    b = make_bus(emulator, clock)
    b.open()
    yield b
    b.close()


def make_bus_at(port: str, clock: ManualClock) -> DynamixelServoBus:
    return DynamixelServoBus(
        DynamixelSettings(port=port), DEFAULT_JOINTS, clock, port_handler_factory=slow_port
    )


def test_open_returns_the_pose_the_servos_are_in(emulator, clock):
    bus = make_bus(emulator, clock)
    state = bus.open()
    home = [DEFAULT_JOINTS[n].home_rad for n in JOINT_NAMES]
    np.testing.assert_allclose(state.position_rad, home, atol=2 * ct.RAD_PER_TICK)
    bus.close()


def test_open_writes_goal_equal_present_before_torque_on(emulator, clock):
    servo = emulator.servo(3)
    with emulator.locked():
        servo.set(ct.GOAL_POSITION, 3500)  # a stale goal from a previous process
    make_bus(emulator, clock).open()
    writes = [(addr, data) for (i, addr, data) in emulator.writes if i == 3 and addr in (116, 64)]
    assert writes[0] == (116, ct.unsigned(servo.get(ct.PRESENT_POSITION), 4).to_bytes(4, "little"))
    assert writes[1] == (64, b"\x01")
    assert servo.get(ct.GOAL_POSITION) == servo.get(ct.PRESENT_POSITION)


def test_open_adopts_a_servo_already_holding_with_torque_on(emulator, clock):
    servo = emulator.servo(2)
    with emulator.locked():
        servo.set(ct.TORQUE_ENABLE, 1)
        servo.set(ct.PRESENT_POSITION, 1500)
        servo.position_f = 1500.0
    state = make_bus(emulator, clock).open()
    assert state.position_rad[1] == pytest.approx(ct.tick_to_joint(1500, DEFAULT_JOINTS["M1"]))
    assert servo.torque_on and servo.get(ct.GOAL_POSITION) == 1500


def test_open_turns_every_torque_on(bus, emulator):
    assert all(s.torque_on for s in emulator.servos.values())


def test_open_refuses_a_missing_servo_and_names_it(emulator, clock):
    emulator.servo(4).missing = True
    with pytest.raises(DeviceMissing, match=r"M3 \(id 4\)"):
        make_bus(emulator, clock).open()


def test_open_refuses_a_wrong_model_and_says_what_differs(emulator, clock):
    emulator.servo(2).model_number = 1020
    with pytest.raises(ConfigMismatch, match=r"M1 \(id 2\): model number 1020, expected 1120"):
        make_bus(emulator, clock).open()


def test_open_refuses_a_return_delay_that_is_not_zero(emulator, clock):
    emulator.servo(3).set(ct.RETURN_DELAY_TIME, 250)
    with pytest.raises(ConfigMismatch, match=r"M2 \(id 3\): return_delay_time is 250, expected 0"):
        make_bus(emulator, clock).open()


def test_open_refuses_an_operating_mode_other_than_position(emulator, clock):
    emulator.servo(1).set(ct.OPERATING_MODE, 4)
    with pytest.raises(ConfigMismatch, match="operating_mode is 4, expected 3"):
        make_bus(emulator, clock).open()


def test_open_refuses_position_limits_that_do_not_match_the_joint_range(emulator, clock):
    emulator.servo(2).set(ct.MAX_POSITION_LIMIT, 4095)
    with pytest.raises(ConfigMismatch, match=r"M1 \(id 2\): max_position_limit is 4095"):
        make_bus(emulator, clock).open()


def test_open_does_not_write_eeprom_or_torque_when_it_refuses(emulator, clock):
    emulator.servo(3).set(ct.RETURN_DELAY_TIME, 250)
    with pytest.raises(ConfigMismatch):
        make_bus(emulator, clock).open()
    assert emulator.writes == []


def test_eeprom_check_flags_a_baud_rate_item_that_differs():
    joint = DEFAULT_JOINTS["M0"]
    settings = DynamixelSettings(baud=1_000_000)
    servo = EmulatedServo.provisioned(joint, settings)
    servo.set(ct.BAUD_RATE, 6)
    diffs = eeprom_differences("M0", joint, settings, bytes(servo.table[:64]))
    assert [d.item.name for d in diffs] == ["baud_rate"]


def test_open_refuses_a_port_that_does_not_exist(clock, tmp_path):
    bus = make_bus_at(str(tmp_path / "nope"), clock)
    with pytest.raises(DeviceMissing, match="cannot be opened"):
        bus.open()


def test_open_refuses_a_port_another_process_holds(bus, emulator, clock):
    with pytest.raises(DeviceMissing, match="in use by another process"):
        make_bus(emulator, clock).open()


def test_read_converts_ticks_with_zero_offset_and_direction(emulator, clock):
    joints = dict(DEFAULT_JOINTS)
    joints["M3"] = dataclasses.replace(joints["M3"], zero_offset_rad=0.5, direction=-1)
    emulator.servos[4] = EmulatedServo.provisioned(joints["M3"], DynamixelSettings(), joint_rad=0.3)
    bus = make_bus(emulator, clock, joints=joints)
    bus.open()
    servo_rad = (emulator.servo(4).get(ct.PRESENT_POSITION) - 2048) * ct.RAD_PER_TICK
    assert servo_rad == pytest.approx(-0.3 + 0.5, abs=ct.RAD_PER_TICK)
    assert bus.read().position_rad[3] == pytest.approx(0.3, abs=ct.RAD_PER_TICK)


def test_read_sign_converts_negative_velocity_and_current(bus, emulator):
    with emulator.locked():
        emulator.plant = _Frozen()
        emulator.servo(5).set(ct.PRESENT_VELOCITY, -10)
        emulator.servo(5).set(ct.PRESENT_CURRENT, -100)
    state = bus.read()
    assert state.velocity_rad_s[4] == pytest.approx(-10 * ct.RAD_S_PER_VELOCITY_RAW)
    assert state.current_a[4] == pytest.approx(-0.269)


def test_read_reports_voltage_and_temperature(bus, emulator):
    state = bus.read()
    assert state.voltage_v[0] == pytest.approx(12.0)
    assert state.temperature_c[0] == 30.0


class _Frozen:
    def advance(self, now_s, servos) -> None:
        pass


def test_write_goals_sets_goal_ticks_in_the_joint_frame(bus, emulator):
    goal = np.array([-1.0, -0.5, 1.0, 0.25, -0.5, 2.0])
    bus.write_goals(goal)
    emulator.wait_idle()
    for name, g in zip(JOINT_NAMES, goal, strict=True):
        j = DEFAULT_JOINTS[name]
        assert emulator.servo(j.id).get(ct.GOAL_POSITION) == ct.joint_to_tick(g, j)


def test_write_goals_clamps_to_the_joint_limits(bus, emulator):
    m0 = DEFAULT_JOINTS["M0"]
    bus.write_goals(np.array([m0.max_rad + 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]))
    emulator.wait_idle()
    assert emulator.servo(1).get(ct.GOAL_POSITION) == ct.joint_to_tick(m0.max_rad, m0)
    assert bus.stats().counters["goal_clamped"] >= 1


def test_write_goals_refuses_a_non_finite_goal(bus):
    with pytest.raises(SafetyRefused):
        bus.write_goals(np.array([0.0, np.nan, 0.0, 0.0, 0.0, 0.0]))


def test_servos_move_toward_written_goals(bus, emulator, clock):
    bus.write_goals(np.array([-0.5, -0.5, 1.0, 0.5, -0.5, 0.5]))
    emulator.wait_idle()  # the sync write has no reply: let the emulator apply it before time moves
    clock.t_s += 2.0  # profile velocity 2 rad/s: every joint is there
    np.testing.assert_allclose(bus.read().position_rad, [-0.5, -0.5, 1.0, 0.5, -0.5, 0.5], atol=0.01)


def test_hold_sets_goal_to_present(bus, emulator, clock):
    bus.write_goals(np.array([-1.0, -0.5, 1.0, 1.0, -0.5, 1.0]))
    emulator.wait_idle()
    clock.t_s += 0.1
    emulator.wait_idle()
    bus.hold()
    emulator.wait_idle()
    for s in emulator.servos.values():
        assert s.get(ct.GOAL_POSITION) == s.get(ct.PRESENT_POSITION)


def test_fast_sync_read_is_used_when_the_firmware_answers_it(bus, emulator):
    bus.read()
    assert bus.stats().counters["fast_sync_read"] == 1
    assert emulator.counters.fast_sync_reads > 0 and emulator.counters.sync_reads == 0


def test_fast_sync_read_falls_back_to_sync_read_for_good(emulator, clock):
    emulator.fast_sync_read_supported = False
    bus = make_bus(emulator, clock)
    bus.open()
    for _ in range(4):
        bus.read()  # never raises: each failed fast read is followed by a plain one
    assert bus.stats().counters["fast_sync_read"] == 0
    fast_before = emulator.counters.fast_sync_reads
    bus.read()
    assert emulator.counters.fast_sync_reads == fast_before


def test_set_watchdog_arms_and_clears_address_98(bus, emulator):
    bus.set_watchdog(True)
    assert {s.get(ct.BUS_WATCHDOG) for s in emulator.servos.values()} == {10}  # 0.2 s / 20 ms
    bus.set_watchdog(False)
    assert {s.get(ct.BUS_WATCHDOG) for s in emulator.servos.values()} == {0}


def test_close_never_turns_torque_off(bus, emulator, clock):
    bus.read()
    bus.write_goals(np.zeros(6))
    bus.hold()
    bus.set_watchdog(True)
    bus.set_watchdog(False)
    bus.close()
    emulator.wait_idle()
    assert all(s.torque_on for s in emulator.servos.values())
    assert not [w for w in emulator.writes if w[1] == ct.TORQUE_ENABLE.address and w[2] == b"\x00"]


def test_methods_after_close_raise_device_missing(bus):
    bus.close()
    with pytest.raises(DeviceMissing):
        bus.read()


def fake_sysfs(tmp_path, monkeypatch, latency: str):
    """A /sys/bus/usb-serial/devices/ttyUSB0/latency_timer and a by-id style link to 'ttyUSB0'."""
    import hal.dynamixel.driver as drv

    sysfs = tmp_path / "sys"
    (sysfs / "ttyUSB0").mkdir(parents=True)
    (sysfs / "ttyUSB0" / "latency_timer").write_text(latency + "\n")
    monkeypatch.setattr(drv, "LATENCY_SYSFS", sysfs)
    (tmp_path / "ttyUSB0").write_text("")
    link = tmp_path / "usb-FTDI-if00-port0"
    link.symlink_to(tmp_path / "ttyUSB0")
    return link


def test_latency_timer_is_read_through_the_by_id_link(tmp_path, monkeypatch):
    from hal.dynamixel.driver import usb_latency_timer_ms

    assert usb_latency_timer_ms(str(fake_sysfs(tmp_path, monkeypatch, "16"))) == 16


def test_a_16_ms_latency_timer_warns_and_sets_the_sdk_timeouts_to_match(tmp_path, monkeypatch, clock):
    import structlog

    link = fake_sysfs(tmp_path, monkeypatch, "16")
    seen: list[float] = []

    def factory(port: str, latency_ms: float) -> ExclusivePortHandler:
        seen.append(latency_ms)
        return ExclusivePortHandler(port, latency_ms)

    bus = DynamixelServoBus(
        DynamixelSettings(port=str(link)), DEFAULT_JOINTS, clock, port_handler_factory=factory
    )
    with structlog.testing.capture_logs() as logs, pytest.raises(DeviceMissing):
        bus.open()  # the fake tty is a plain file: opening it as a serial port fails after the check
    assert seen == [16]
    warning = next(e for e in logs if e["event"] == "dynamixel_latency_timer")
    assert warning["latency_timer_ms"] == 16


def test_the_port_handler_timeout_uses_its_latency_not_the_sdk_constant():
    port = ExclusivePortHandler("/dev/null", 1)
    port.tx_time_per_byte = 0.01
    port.setPacketTimeout(100)
    assert port.packet_timeout == pytest.approx(1.0 + 2 * 1 + 2)


def test_open_leaves_the_position_gains_as_found_and_reads_them_back(emulator, clock):
    with emulator.locked():
        emulator.servo(3).set(ct.POSITION_I_GAIN, 70)  # set by someone before us
    bus = make_bus(emulator, clock)
    bus.open()
    assert not [w for w in emulator.writes if w[1] in (80, 82, 84)]  # nothing configured: nothing written
    assert bus.gains["M2"] == (800, 70, 0) and bus.gains["M1"] == (800, 0, 0)
    bus.close()


def test_open_writes_each_joints_configured_position_gains(emulator, clock):
    joints = dict(DEFAULT_JOINTS)
    joints["M2"] = dataclasses.replace(joints["M2"], position_p_gain=1200, position_i_gain=300)
    bus = make_bus(emulator, clock, joints=joints)
    bus.open()
    m2 = emulator.servo(joints["M2"].id)
    written = tuple(m2.get(item) for item in (ct.POSITION_P_GAIN, ct.POSITION_I_GAIN, ct.POSITION_D_GAIN))
    assert written == (1200, 300, 0)
    assert bus.gains["M2"] == (1200, 300, 0) and bus.gains["M4"] == (800, 0, 0)
    bus.close()


def test_open_warns_which_servos_hold_without_an_integral_term(emulator, clock):
    joints = {n: dataclasses.replace(j, position_i_gain=200) for n, j in DEFAULT_JOINTS.items()}
    joints["M4"] = dataclasses.replace(joints["M4"], position_i_gain=0)
    with capture_logs() as logs:
        bus = make_bus(emulator, clock, joints=joints)
        bus.open()
        bus.close()
    (warn,) = [e for e in logs if e["event"] == "dynamixel_integral_off"]
    assert warn["joints"] == ["M4"] and warn["log_level"] == "warning"


def test_open_writes_the_gains_only_after_goal_equals_present_and_torque_is_on(emulator, clock):
    joints = dict(DEFAULT_JOINTS)
    joints["M2"] = dataclasses.replace(joints["M2"], position_i_gain=300)
    make_bus(emulator, clock, joints=joints).open()
    order = [addr for (i, addr, _) in emulator.writes if i == joints["M2"].id and addr in (116, 64, 82)]
    assert order == [116, 64, 82]  # a changed gain never acts on a stale goal
