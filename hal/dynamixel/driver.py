"""DynamixelServoBus: hal.ports.ServoBus over dynamixel_sdk (Protocol 2.0, one U2D2 bus, six X-series servos).

Rules:
- Every SDK call happens inside these methods; the daemon runs them in ONE worker thread with a
  deadline, so nothing here spawns threads. No SDK integer result code or pyserial exception leaves
  this module: CommError (timeout, corrupt packet, status error), DeviceMissing (port cannot be opened
  or is lost, servo does not answer ping), ConfigMismatch (model number, EEPROM differs from config),
  DeviceFault (a hardware error, decoded and named).
- Hold is the safe state: nothing here writes Torque Enable = 0 or any EEPROM item (provisioning is
  the explicit `provision()` below, called only by `avisd servos provision` after confirmation).
- Open adopts the robot as found: clear a tripped Bus Watchdog, goal := present, then torque on.
  Then it writes each joint's configured Position P/I/D Gain (RAM; -1 = leave as found; after the adopt,
  so a changed gain acts on no position error) and reads all three back into `gains`; a servo holding
  with Position I Gain 0 is logged as a warning (the transitions were tuned against a servo with an
  integral term). A reboot writes them again.
- Per tick: one read of 126..146 (current, velocity, position, trajectories, voltage, temperature),
  Fast Sync Read first, Sync Read permanently after `FAST_FALLBACK_AFTER` failures that a plain Sync
  Read right after did not share; one Sync Write of Goal Position (116). Torque Enable and Hardware
  Error Status (64..70) are read every `hardware_error_period_s` and at once when a status packet
  carries the Alert bit (0x80). The SDK's values are unsigned: `control_table.signed` converts.
- A hardware error raises DeviceFault once (the daemon latches FAULT); later reads succeed and carry
  hardware_error_raw / torque_on so HOLD can keep observing until an operator `reboot(joint)`.
- Bus Watchdog (98), unit 20 ms, reads -1 once tripped and then rejects goal writes with Data Range
  Error (hardware.md 2.4). Sync Write is broadcast (no reply), so a trip is detected on the read side:
  after a gap in bus traffic longer than half the watchdog period, and at every status check. The
  driver then writes 0, sets goal := present, re-arms, and raises CommError once to say so.
- Timeouts: the SDK's packet timeout is tx_time + 2 * LATENCY_TIMER + 2 ms with LATENCY_TIMER = 16 ms
  as a module constant. Our port handler subclass uses the USB adapter's real latency timer (read from
  /sys/bus/usb-serial/devices/<tty>/latency_timer, falling back to the configured value) per port
  instead of mutating the SDK module (same effect, no process-global state).
"""

from __future__ import annotations

import contextlib
import os
import select
import termios
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import dynamixel_sdk
import numpy as np
import serial
import structlog
from dynamixel_sdk import port_handler as sdk_port_handler
from numpy.typing import NDArray

from hal.dynamixel import control_table as ct
from hal.errors import CommError, ConfigMismatch, DeviceFault, DeviceMissing, SafetyRefused
from hal.ports import JOINT_NAMES, Clock, JointState, PortStats
from hal.settings import MODEL_NUMBERS, DynamixelSettings, JointSettings

log = structlog.get_logger(__name__)

T = TypeVar("T")

FAST_FALLBACK_AFTER = 3  # Fast Sync Read failures (with plain Sync Read fine) before falling back for good
LIMIT_TOLERANCE_TICKS = 2  # EEPROM position limits may differ from the config by rounding only
REBOOT_TIMEOUT_S = 3.0  # how long a rebooted servo may take to answer ping again (~0.8 s on X-series)
LATENCY_SYSFS = Path("/sys/bus/usb-serial/devices")
READ_WAIT_S = 0.0005  # an empty read waits this long for a byte instead of returning at once (readPort)


class ExclusivePortHandler(dynamixel_sdk.PortHandler):
    """The SDK's PortHandler, opened with exclusive=True and timeouts from this port's latency timer."""

    def __init__(self, port_name: str, latency_timer_ms: float) -> None:
        super().__init__(port_name)
        self.is_open: bool = False
        self.latency_timer_ms = float(latency_timer_ms)

    def setupPort(self, cflag_baud: int) -> bool:
        if self.is_open:
            self.closePort()
        self.ser = serial.Serial(
            port=self.port_name, baudrate=self.baudrate, bytesize=serial.EIGHTBITS, timeout=0, exclusive=True
        )
        self.is_open = True
        self.ser.reset_input_buffer()
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        return True

    def setPacketTimeout(self, packet_length: int) -> None:
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + self.latency_timer_ms * 2.0 + 2.0

    def readPort(self, length: int) -> bytes:
        """As the SDK's, but a read that finds nothing waits in select() up to READ_WAIT_S for a byte.
        The SDK calls readPort in a loop until the packet is complete or its timeout passes; with the port's
        timeout=0 that loop spun, holding the CPU and the GIL the event loop thread needs (a 20-80 ms spin
        per slow reply was seen in the loop benchmark). The wait ends as soon as a byte arrives."""
        data: bytes = self.ser.read(length)
        if not data:
            select.select([self.ser.fileno()], [], [], READ_WAIT_S)
            data = self.ser.read(length)
        return data


def usb_latency_timer_ms(port: str) -> int | None:
    """The ftdi_sio latency timer of the tty behind `port` (symlinks followed), or None if not exposed."""
    tty = os.path.basename(os.path.realpath(port))
    try:
        return int((LATENCY_SYSFS / tty / "latency_timer").read_text().strip())
    except (OSError, ValueError):
        return None


@dataclass(frozen=True)
class Difference:
    """One EEPROM item of one servo that differs from what the config expects."""

    joint: str
    dxl_id: int
    item: ct.Item
    actual_raw: int
    expected_raw: int
    note: str = ""

    def __str__(self) -> str:
        extra = f" ({self.note})" if self.note else ""
        return (
            f"{self.joint} (id {self.dxl_id}): {self.item.name} is {self.actual_raw}, "
            f"expected {self.expected_raw}{extra}"
        )


def expected_eeprom(settings: DynamixelSettings, joint: JointSettings) -> dict[ct.Item, int]:
    """The EEPROM values the config implies for one servo (what `provision` writes)."""
    lo, hi = ct.position_limits_raw(joint)
    return {
        ct.OPERATING_MODE: ct.OPERATING_MODE_POSITION,
        ct.RETURN_DELAY_TIME: 0,
        ct.BAUD_RATE: ct.BAUD_CODES[settings.baud],
        ct.DRIVE_MODE: 0,  # direction lives in the config, velocity-based profile
        ct.HOMING_OFFSET: 0,  # zero offset lives in the config (and SDK issue #584)
        ct.MIN_POSITION_LIMIT: lo,
        ct.MAX_POSITION_LIMIT: hi,
    }


def eeprom_differences(
    name: str, joint: JointSettings, settings: DynamixelSettings, eeprom: bytes
) -> list[Difference]:
    """Compare one servo's EEPROM block (addresses 0..63) with the config."""
    out = []
    for item, want in expected_eeprom(settings, joint).items():
        raw = int.from_bytes(eeprom[item.address : item.address + item.size], "little")
        got = ct.signed(raw, item.size) if item.signed else raw
        tolerance = LIMIT_TOLERANCE_TICKS if item in (ct.MIN_POSITION_LIMIT, ct.MAX_POSITION_LIMIT) else 0
        if abs(got - want) > tolerance:
            note = ""
            if item is ct.RETURN_DELAY_TIME:
                note = f"{2 * got} us per reply"
            elif item is ct.BAUD_RATE:
                note = f"code {want} = {settings.baud} bit/s"
            elif item in (ct.MIN_POSITION_LIMIT, ct.MAX_POSITION_LIMIT):
                note = f"joint range [{joint.min_rad}, {joint.max_rad}] rad"
            out.append(Difference(name, joint.id, item, got, want, note))
    return out


class _Servo:
    """Per-servo bookkeeping of the driver (not a device model)."""

    def __init__(self, name: str, joint: JointSettings) -> None:
        self.name = name
        self.joint = joint
        self.dxl_id = joint.id
        self.hardware_error_raw = 0
        self.reported_error_raw = 0  # the bits already raised as DeviceFault
        self.torque_on = True
        self.alert = False


class DynamixelServoBus:
    """Six position-controlled X-series servos on one Protocol 2.0 bus (see the module rules)."""

    def __init__(
        self,
        settings: DynamixelSettings,
        joints: Mapping[str, JointSettings],
        clock: Clock,
        *,
        port_handler_factory: Callable[[str, float], Any] = ExclusivePortHandler,
    ) -> None:
        self._settings = settings
        self._clock = clock
        self._servos = [_Servo(name, joints[name]) for name in JOINT_NAMES]
        self._ids = [s.dxl_id for s in self._servos]
        if len(set(self._ids)) != len(self._ids):
            raise ConfigMismatch(f"joints: duplicate Dynamixel ids {self._ids}")
        self._port_handler_factory = port_handler_factory
        self._port: Any = None
        self._ph: Any = dynamixel_sdk.PacketHandler(2.0)
        self._use_fast = settings.fast_sync_read
        self._fast_failures = 0
        self._watchdog_armed = False
        self._last_traffic_s = 0.0
        self._next_status_s = 0.0
        self._counters: Counter[str] = Counter()
        self.latency_timer_ms: int | None = None
        self.gains: dict[str, tuple[int, int, int]] = {}  # joint -> (P, I, D) as read back at open

    # ---- ServoBus ----

    def open(self) -> JointState:
        self._open_port()
        try:
            self._check_servos()
            self._write_each(ct.BUS_WATCHDOG, 0)  # clear a trip left by a previous process
            profile_raw = ct.rad_s_to_profile_velocity(self._settings.profile_velocity_rad_s)
            self._write_each(ct.PROFILE_VELOCITY, profile_raw)
            self._adopt(self._servos)
            self._write_gains(self._servos)  # after goal := present, so a new gain acts on no error
            self._read_status()
            state = self._read_state()
        except BaseException:
            self._close_port()
            raise
        log.info(
            "dynamixel_open",
            port=self._settings.port,
            baud=self._settings.baud,
            ids=self._ids,
            latency_timer_ms=self.latency_timer_ms,
            fast_sync_read=self._use_fast,
        )
        return state

    def read(self) -> JointState:
        self._require_open()
        self._check_watchdog_gap()
        state = self._read_state()
        if any(s.alert for s in self._servos) or self._clock() >= self._next_status_s:
            self._read_status()
            state = JointState(
                state.position_rad,
                state.velocity_rad_s,
                state.current_a,
                state.voltage_v,
                state.temperature_c,
                hardware_error_raw=tuple(s.hardware_error_raw for s in self._servos),
                torque_on=tuple(s.torque_on for s in self._servos),
            )
        self._raise_new_hardware_errors()
        return state

    def write_goals(self, goal_rad: NDArray[np.float64]) -> None:
        self._require_open()
        goal = np.asarray(goal_rad, dtype=np.float64)
        if goal.shape != (len(self._servos),) or not np.all(np.isfinite(goal)):
            raise SafetyRefused(f"goal_rad: need {len(self._servos)} finite angles, got {goal!r}")
        ticks = []
        for servo, g in zip(self._servos, goal, strict=True):
            j = servo.joint
            clamped = min(max(float(g), j.min_rad), j.max_rad)
            if clamped != g:
                self._counters["goal_clamped"] += 1
            ticks.append(ct.joint_to_tick(clamped, j))
        self._sync_write_goals(ticks)
        self._counters["writes"] += 1

    def hold(self) -> None:
        self._require_open()
        raw = self._sync_read(ct.PRESENT_POSITION.address, ct.PRESENT_POSITION.size)
        self._sync_write_goals([ct.signed(int.from_bytes(raw[s.dxl_id], "little"), 4) for s in self._servos])
        self._counters["holds"] += 1

    def set_watchdog(self, armed: bool) -> None:
        self._require_open()
        self._write_each(ct.BUS_WATCHDOG, 0)  # 0 also clears a tripped watchdog
        if armed:
            self._write_each(ct.BUS_WATCHDOG, self._watchdog_raw())
        self._watchdog_armed = armed

    def reboot(self, joint: str) -> None:
        self._require_open()
        servo = self._servo(joint)
        result, _ = self._sdk(self._ph.reboot, self._port, servo.dxl_id)
        self._check_result(result, f"reboot {servo.name} (id {servo.dxl_id})")
        deadline = time.monotonic() + REBOOT_TIMEOUT_S  # I/O timeout, not control timing
        while True:
            _, result, _ = self._sdk(self._ph.ping, self._port, servo.dxl_id)
            if result == dynamixel_sdk.COMM_SUCCESS:
                break
            if time.monotonic() > deadline:
                raise DeviceMissing(
                    f"{servo.name} (id {servo.dxl_id}) did not answer within "
                    f"{REBOOT_TIMEOUT_S} s after reboot"
                )
        self._check_servos([servo])
        # After a reboot RAM is back at defaults: watchdog 0, profile 0, torque off.
        self._write_one(
            servo, ct.PROFILE_VELOCITY, ct.rad_s_to_profile_velocity(self._settings.profile_velocity_rad_s)
        )
        servo.hardware_error_raw = servo.reported_error_raw = 0
        servo.alert = False
        self._adopt([servo])
        self._write_gains([servo])
        if self._watchdog_armed:
            self._write_one(servo, ct.BUS_WATCHDOG, self._watchdog_raw())
        self._read_status()
        self._counters["reboots"] += 1
        log.warning(
            "dynamixel_reboot",
            joint=servo.name,
            dxl_id=servo.dxl_id,
            hardware_error_raw=servo.hardware_error_raw,
            torque_on=servo.torque_on,
        )

    def close(self) -> None:
        # Never torque off and never touch the watchdog: the servos keep holding their last goal.
        self._close_port()

    def stats(self) -> PortStats:
        counters = dict(self._counters)
        counters["fast_sync_read"] = int(self._use_fast)
        counters["watchdog_armed"] = int(self._watchdog_armed)
        counters["latency_timer_ms"] = -1 if self.latency_timer_ms is None else self.latency_timer_ms
        return PortStats(counters)

    # ---- open, check, adopt ----

    def _open_port(self) -> None:
        measured = usb_latency_timer_ms(self._settings.port)
        self.latency_timer_ms = measured
        expected = self._settings.latency_timer_ms
        if measured is not None and measured != expected:
            log.warning(
                "dynamixel_latency_timer",
                port=self._settings.port,
                latency_timer_ms=measured,
                expected_ms=expected,
                hint='udev: ATTR{device/latency_timer}="1" (README, udev notes)',
            )
        latency = max(measured or expected, 1)
        self._port = self._port_handler_factory(self._settings.port, latency)
        try:
            ok = self._port.openPort()
        except (serial.SerialException, OSError) as exc:
            self._port = None
            busy = "exclusively lock" in str(exc)
            what = "is in use by another process" if busy else "cannot be opened"
            raise DeviceMissing(f"dynamixel.port: {self._settings.port} {what}: {exc}") from exc
        if not ok or not self._port.setBaudRate(self._settings.baud):
            self._close_port()
            raise ConfigMismatch(f"dynamixel.baud: {self._settings.baud} is not a baud rate the SDK can set")

    def _check_servos(self, servos: Sequence[_Servo] | None = None) -> None:
        servos = self._servos if servos is None else servos
        missing = []
        differences: list[str] = []
        for s in servos:
            model, result, _ = self._sdk(self._ph.ping, self._port, s.dxl_id)
            if result != dynamixel_sdk.COMM_SUCCESS:
                missing.append(f"{s.name} (id {s.dxl_id}): {self._ph.getTxRxResult(result)}")
                continue
            want_model = MODEL_NUMBERS[s.joint.model]
            if model != want_model:
                differences.append(
                    f"{s.name} (id {s.dxl_id}): model number {model}, expected {want_model} ({s.joint.model})"
                )
                continue
            eeprom = self._read_one(s, 0, 64)
            differences += [str(d) for d in eeprom_differences(s.name, s.joint, self._settings, eeprom)]
        if missing:
            raise DeviceMissing(f"servos do not answer ping on {self._settings.port}: " + "; ".join(missing))
        if differences:
            raise ConfigMismatch(
                "servo settings differ from the config (`avisd servos provision` writes the "
                "EEPROM after confirmation): " + "; ".join(differences)
            )

    def _write_gains(self, servos: Sequence[_Servo]) -> None:
        """Write the configured Position P/I/D Gains (-1 = leave), read all three back into `gains`."""
        for s in servos:
            j = s.joint
            for item, value in (
                (ct.POSITION_P_GAIN, j.position_p_gain),
                (ct.POSITION_I_GAIN, j.position_i_gain),
                (ct.POSITION_D_GAIN, j.position_d_gain),
            ):
                if value >= 0:
                    self._write_one(s, item, value)
            raw = self._read_one(s, ct.POSITION_D_GAIN.address, 6)  # D 80, I 82, P 84
            d, i, p = (int.from_bytes(raw[k : k + 2], "little") for k in (0, 2, 4))
            self.gains[s.name] = (p, i, d)
        no_integral = [s.name for s in servos if self.gains[s.name][1] == 0]
        log.info("dynamixel_gains", gains={s.name: self.gains[s.name] for s in servos})
        if no_integral:
            log.warning(
                "dynamixel_integral_off",
                joints=no_integral,
                hint="Position I Gain 0: the transitions were tuned against an integral term; set "
                "[joints.Mk] position_i_gain (README: On the robot, mind the integral term)",
            )

    def _adopt(self, servos: Sequence[_Servo]) -> None:
        """Goal := present, then torque on (a no-op for a servo already holding)."""
        for s in servos:
            present = ct.signed(
                int.from_bytes(self._read_one(s, ct.PRESENT_POSITION.address, 4), "little"), 4
            )
            self._write_one(s, ct.GOAL_POSITION, present)
            self._write_one(s, ct.TORQUE_ENABLE, 1)

    # ---- per-tick I/O ----

    def _read_state(self) -> JointState:
        raw = self._sync_read(ct.READ_BLOCK_START, ct.READ_BLOCK_LEN)
        n = len(self._servos)
        pos, vel, cur, volt, temp = (np.zeros(n) for _ in range(5))
        base = ct.READ_BLOCK_START
        for i, s in enumerate(self._servos):
            block = raw[s.dxl_id]

            def field(item: ct.Item, block: bytes = block) -> int:
                value = int.from_bytes(block[item.address - base : item.address - base + item.size], "little")
                return ct.signed(value, item.size) if item.signed else value

            pos[i] = ct.tick_to_joint(field(ct.PRESENT_POSITION), s.joint)
            vel[i] = ct.velocity_to_joint(field(ct.PRESENT_VELOCITY), s.joint)
            cur[i] = ct.current_to_joint(field(ct.PRESENT_CURRENT), s.joint)
            volt[i] = field(ct.PRESENT_INPUT_VOLTAGE) * ct.V_PER_VOLTAGE_RAW
            temp[i] = float(field(ct.PRESENT_TEMPERATURE))
        self._counters["reads"] += 1
        return JointState(
            pos,
            vel,
            cur,
            volt,
            temp,
            hardware_error_raw=tuple(s.hardware_error_raw for s in self._servos),
            torque_on=tuple(s.torque_on for s in self._servos),
        )

    def _sync_read(self, address: int, length: int) -> dict[int, bytes]:
        """One sync read of every servo; Fast Sync Read first with permanent fallback (module rules)."""
        if self._use_fast:
            try:
                out = self._fast_sync_read(address, length)
            except CommError as exc:
                fast_error: CommError | None = exc
            else:
                self._fast_failures = 0
                return out
            out = self._plain_sync_read(address, length)  # raises if the bus itself is unhappy
            self._fast_failures += 1
            self._counters["fast_sync_read_failures"] += 1
            if self._fast_failures >= FAST_FALLBACK_AFTER:
                self._use_fast = False
                log.warning(
                    "dynamixel_fast_sync_read_disabled",
                    failures=self._fast_failures,
                    last_error=str(fast_error),
                )
            return out
        return self._plain_sync_read(address, length)

    def _fast_sync_read(self, address: int, length: int) -> dict[int, bytes]:
        ids = self._ids
        result = self._sdk(self._ph.syncReadTx, self._port, address, length, ids, len(ids), True)
        self._check_result(result, "fast sync read")
        data, result, _ = self._sdk(
            self._ph.fastSyncReadRx, self._port, dynamixel_sdk.BROADCAST_ID, (length + 4) * len(ids)
        )
        self._check_result(result, "fast sync read")
        data = bytes(data)
        out: dict[int, bytes] = {}
        step = length + 4
        if len(data) != step * len(ids):
            self._counters["comm_corrupt"] += 1
            raise CommError(f"fast sync read: {len(data)} bytes, expected {step * len(ids)}")
        for k in range(len(ids)):
            err, dxl_id = data[k * step], data[k * step + 1]
            if dxl_id not in ids or dxl_id in out:
                self._counters["comm_corrupt"] += 1
                raise CommError(f"fast sync read: unexpected id {dxl_id} in block {k}")
            self._note_status_error(dxl_id, err)
            out[dxl_id] = data[k * step + 2 : k * step + 2 + length]
        self._counters["fast_reads"] += 1
        return out

    def _plain_sync_read(self, address: int, length: int) -> dict[int, bytes]:
        ids = self._ids
        result = self._sdk(self._ph.syncReadTx, self._port, address, length, ids, len(ids), False)
        self._check_result(result, "sync read")
        out: dict[int, bytes] = {}
        for s in self._servos:
            data, result, err = self._sdk(self._ph.readRx, self._port, s.dxl_id, length)
            self._check_result(result, f"sync read of {s.name} (id {s.dxl_id})")
            self._note_status_error(s.dxl_id, err)
            out[s.dxl_id] = bytes(data)
        self._counters["plain_reads"] += 1
        return out

    def _sync_write_goals(self, ticks: Sequence[int]) -> None:
        params = bytearray()
        for s, t in zip(self._servos, ticks, strict=True):
            params.append(s.dxl_id)
            params += ct.unsigned(int(t), 4).to_bytes(4, "little")
        result = self._sdk(
            self._ph.syncWriteTxOnly, self._port, ct.GOAL_POSITION.address, 4, list(params), len(params)
        )
        self._check_result(result, "sync write of goal positions")

    # ---- hardware errors and the watchdog ----

    def _read_status(self) -> None:
        """Torque Enable .. Hardware Error Status (64..70) of every servo, and 98 when armed."""
        raw = self._sync_read(ct.STATUS_BLOCK_START, ct.STATUS_BLOCK_LEN)
        for s in self._servos:
            block = raw[s.dxl_id]
            s.torque_on = bool(block[ct.TORQUE_ENABLE.address - ct.STATUS_BLOCK_START])
            s.hardware_error_raw = block[ct.HARDWARE_ERROR_STATUS.address - ct.STATUS_BLOCK_START]
            s.alert = False
        self._next_status_s = self._clock() + self._settings.hardware_error_period_s
        self._counters["status_checks"] += 1
        if self._watchdog_armed:
            self._recover_watchdog()

    def _raise_new_hardware_errors(self) -> None:
        new = [s for s in self._servos if s.hardware_error_raw & ~s.reported_error_raw]
        if not new:
            return
        parts = []
        for s in new:
            s.reported_error_raw |= s.hardware_error_raw
            names = ", ".join(ct.decode_hardware_error(s.hardware_error_raw))
            torque = "torque on" if s.torque_on else "torque OFF (limp until reboot)"
            parts.append(f"{s.name} (id {s.dxl_id}): {names}; {torque}")
        self._counters["hardware_errors"] += len(new)
        raise DeviceFault("servo hardware error: " + "; ".join(parts))

    def _check_watchdog_gap(self) -> None:
        if self._watchdog_armed and self._clock() - self._last_traffic_s > 0.5 * self._settings.watchdog_s:
            self._recover_watchdog()

    def _recover_watchdog(self) -> None:
        raw = self._sync_read(ct.BUS_WATCHDOG.address, 1)
        tripped = [s for s in self._servos if raw[s.dxl_id][0] == ct.WATCHDOG_TRIPPED_RAW]
        if not tripped:
            return
        gap_s = self._clock() - self._last_traffic_s
        for s in tripped:
            self._write_one(s, ct.BUS_WATCHDOG, 0)
        self.hold()
        for s in tripped:
            self._write_one(s, ct.BUS_WATCHDOG, self._watchdog_raw())
        self._counters["watchdog_trips"] += 1
        names = ", ".join(s.name for s in tripped)
        log.warning("dynamixel_watchdog_tripped", joints=names, gap_s=round(gap_s, 3))
        raise CommError(
            f"bus watchdog tripped on {names} (no bus traffic for about {gap_s:.2f} s); "
            "cleared, goal := present, re-armed"
        )

    def _watchdog_raw(self) -> int:
        return min(127, max(1, round(self._settings.watchdog_s / ct.WATCHDOG_UNIT_S)))

    def _note_status_error(self, dxl_id: int, err: int) -> None:
        if err & 0x80:
            self._servo_by_id(dxl_id).alert = True

    # ---- single-servo transactions ----

    def _read_one(self, s: _Servo, address: int, length: int) -> bytes:
        data, result, err = self._sdk(self._ph.readTxRx, self._port, s.dxl_id, address, length)
        what = f"read {length} bytes at {address} of {s.name} (id {s.dxl_id})"
        self._check_result(result, what)
        self._note_status_error(s.dxl_id, err)
        if err & 0x7F:
            self._counters["status_errors"] += 1
            raise CommError(f"{what}: servo answered {self._ph.getRxPacketError(err)}")
        return bytes(data)

    def _write_one(self, s: _Servo, item: ct.Item, value: int) -> None:
        data = list(ct.unsigned(value, item.size).to_bytes(item.size, "little"))
        result, err = self._sdk(self._ph.writeTxRx, self._port, s.dxl_id, item.address, item.size, data)
        what = f"write {item.name} = {value} to {s.name} (id {s.dxl_id})"
        self._check_result(result, what)
        self._note_status_error(s.dxl_id, err)
        if err & 0x7F:
            self._counters["status_errors"] += 1
            raise CommError(f"{what}: servo answered {self._ph.getRxPacketError(err)}")

    def _write_each(self, item: ct.Item, value: int) -> None:
        for s in self._servos:
            self._write_one(s, item, value)

    # ---- plumbing ----

    def _sdk(self, fn: Callable[..., T], *args: Any) -> T:
        """Call the SDK; a vanished port (USB unplugged) becomes DeviceMissing."""
        try:
            out = fn(*args)
        except (serial.SerialException, OSError, termios.error) as exc:
            self._counters["port_lost"] += 1
            raise DeviceMissing(f"dynamixel.port: {self._settings.port} lost: {exc}") from exc
        finally:
            if self._port is not None:
                self._port.is_using = False  # the SDK leaves it set when a call raises half way
        self._last_traffic_s = self._clock()
        return out

    def _check_result(self, result: int, what: str) -> None:
        if result == dynamixel_sdk.COMM_SUCCESS:
            return
        key = {dynamixel_sdk.COMM_RX_TIMEOUT: "comm_timeout", dynamixel_sdk.COMM_RX_CORRUPT: "comm_corrupt"}
        self._counters[key.get(result, "comm_other")] += 1
        raise CommError(f"{what}: {self._ph.getTxRxResult(result)}")

    def _require_open(self) -> None:
        if self._port is None:
            raise DeviceMissing("dynamixel bus is not open")

    def _close_port(self) -> None:
        if self._port is not None:
            with contextlib.suppress(serial.SerialException, OSError, AttributeError):
                self._port.closePort()
            self._port = None

    def _servo(self, joint: str) -> _Servo:
        for s in self._servos:
            if s.name == joint:
                return s
        raise ValueError(f"joint: unknown joint {joint!r}, expected one of {JOINT_NAMES}")

    def _servo_by_id(self, dxl_id: int) -> _Servo:
        return next(s for s in self._servos if s.dxl_id == dxl_id)


def sdk_latency_timer_ms() -> int:
    """The SDK module's default latency constant (16 ms), for reports."""
    return int(sdk_port_handler.LATENCY_TIMER)
