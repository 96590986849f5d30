"""A stateful Dynamixel Protocol 2.0 servo bus on a pty, for tests and for users without a robot.

What it emulates (hardware.md sections 2.1-2.4), per servo id: a control table with the real
addresses, model number and firmware version; PING (also broadcast), READ, WRITE, SYNC READ, SYNC WRITE,
FAST SYNC READ (switchable, like firmware without it), REBOOT; Status Return Level (68); the Alert bit
(0x80) while Hardware Error Status (70) is non-zero; Shutdown (63): a hardware error whose bit is set
there clears Torque Enable until REBOOT; EEPROM items (< 64) writable only with torque off (Access
Error otherwise); Goal Position outside the position limits answers Data Limit Error; Bus Watchdog (98):
with torque on and 98 = N > 0, a gap of more than N * 20 ms between instruction packets trips it: 98
reads -1, the servo stops (goal := present) and goal writes (100..119) answer Data Range Error (sync
writes are ignored) until 0 is written to 98. An instruction with a bad CRC is never executed (a servo
addressed by it answers CRC Error).

Injectable faults, per servo: `missing` (absent from the bus), `no_reply` (executes, does not answer,
for N replies or forever), `bad_crc` (the next N replies carry a corrupt CRC), `slow_reply_s` (answers
late), `set_hardware_error(bits)`; per bus: `fast_sync_read_supported`.

What it does not emulate: wire timing and Return Delay Time (bytes arrive at pty speed), bulk
read/write, indirect addressing, reg write/action, multi-turn, velocity/current modes, PID dynamics.

Plants: the bus calls `plant.advance(now_s, servos)` before it answers anything and every few ms, so
present values follow goals. `StandalonePlant` moves each servo toward its goal at its Profile
Velocity (or the model's no-load speed when 0). Any object with that method can back the bus instead,
e.g. an adapter that pushes goals into stream C's MuJoCo SimWorld and writes back present positions
(see `ServoPlant`).

Rules: it runs in one daemon thread and stops cleanly on `stop()` (or leaving the `with` block); the
thread never keeps the process alive. Its codec is hal.dynamixel.protocol2, whose bytes tests check
against the eManual examples, so the emulator is not merely checked against our own driver.
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import termios
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Protocol

from hal.dynamixel import control_table as ct
from hal.dynamixel import protocol2 as p2
from hal.settings import MODEL_NUMBERS, DynamixelSettings, JointSettings
from hal.sim.emulators.pty_link import PtyPair, remove_link, replace_link, write_all

Clock = Callable[[], float]
NO_LOAD_RPM = {1120: 30.0, 1020: 46.0}  # at 12 V (hardware.md 2.6)
FIRMWARE_VERSION = 48
POLL_S = 0.005


def _le(value: int, size: int) -> bytes:
    return ct.unsigned(value, size).to_bytes(size, "little")


@dataclass
class EmulatedServo:
    """One servo's control table plus its injectable faults."""

    dxl_id: int
    model_number: int
    table: bytearray = field(default_factory=lambda: bytearray(ct.TABLE_SIZE))
    missing: bool = False
    no_reply: int = 0  # replies to drop; -1 = every reply until set back to 0
    bad_crc: int = 0  # replies to send with a corrupt CRC
    slow_reply_s: float = 0.0
    reboot_until_s: float = 0.0
    position_f: float = 2048.0  # the plant's continuous position, ticks
    watchdog_trips: int = 0

    def get(self, item: ct.Item) -> int:
        raw = int.from_bytes(self.table[item.address : item.address + item.size], "little")
        return ct.signed(raw, item.size) if item.signed else raw

    def set(self, item: ct.Item, value: int) -> None:
        self.table[item.address : item.address + item.size] = _le(value, item.size)

    @property
    def torque_on(self) -> bool:
        return bool(self.table[ct.TORQUE_ENABLE.address])

    @property
    def watchdog_tripped(self) -> bool:
        return self.table[ct.BUS_WATCHDOG.address] == ct.WATCHDOG_TRIPPED_RAW

    def set_hardware_error(self, bits_raw: int) -> None:
        """Raise a hardware error; a bit enabled in Shutdown (63) drops torque until REBOOT."""
        self.set(ct.HARDWARE_ERROR_STATUS, bits_raw)
        if bits_raw & self.get(ct.SHUTDOWN):
            self.set(ct.TORQUE_ENABLE, 0)

    def reset_ram(self) -> None:
        """What REBOOT leaves behind: RAM at defaults, torque off, no error, goal := present."""
        present = self.get(ct.PRESENT_POSITION)
        self.table[64 : ct.TABLE_SIZE] = bytes(ct.TABLE_SIZE - 64)
        self.set(ct.STATUS_RETURN_LEVEL, 2)
        self.set(ct.POSITION_P_GAIN, 800)
        self.set(ct.VELOCITY_P_GAIN, 100)
        self.set(ct.VELOCITY_I_GAIN, 1920)
        self.set(ct.PRESENT_POSITION, present)
        self.set(ct.GOAL_POSITION, present)
        self.set(ct.PRESENT_INPUT_VOLTAGE, 120)
        self.set(ct.PRESENT_TEMPERATURE, 30)

    @classmethod
    def factory_default(cls, dxl_id: int, model_number: int, *, position_raw: int = 2048) -> EmulatedServo:
        s = cls(dxl_id, model_number)
        s.set(ct.MODEL_NUMBER, model_number)
        s.set(ct.FIRMWARE_VERSION, FIRMWARE_VERSION)
        s.set(ct.ID, dxl_id)
        s.set(ct.BAUD_RATE, 1)
        s.set(ct.RETURN_DELAY_TIME, 250)
        s.set(ct.OPERATING_MODE, ct.OPERATING_MODE_POSITION)
        s.set(ct.TEMPERATURE_LIMIT, 80)
        s.set(ct.MAX_VOLTAGE_LIMIT, 160)
        s.set(ct.MIN_VOLTAGE_LIMIT, 95)
        s.set(ct.PWM_LIMIT, 885)
        s.set(ct.CURRENT_LIMIT, 2047 if model_number == 1120 else 1193)
        s.set(ct.VELOCITY_LIMIT, 200)
        s.set(ct.MAX_POSITION_LIMIT, 4095)
        s.set(ct.MIN_POSITION_LIMIT, 0)
        s.set(ct.SHUTDOWN, 0x34)
        s.set(ct.PRESENT_POSITION, position_raw)
        s.position_f = float(position_raw)
        s.reset_ram()
        return s

    @classmethod
    def provisioned(
        cls,
        joint: JointSettings,
        settings: DynamixelSettings,
        *,
        joint_rad: float | None = None,
    ) -> EmulatedServo:
        """A servo whose EEPROM matches the config (what `avisd servos provision` leaves)."""
        start = joint.home_rad if joint_rad is None else joint_rad
        s = cls.factory_default(
            joint.id, MODEL_NUMBERS[joint.model], position_raw=ct.joint_to_tick(start, joint)
        )
        lo, hi = ct.position_limits_raw(joint)
        s.set(ct.BAUD_RATE, ct.BAUD_CODES[settings.baud])
        s.set(ct.RETURN_DELAY_TIME, 0)
        s.set(ct.MIN_POSITION_LIMIT, lo)
        s.set(ct.MAX_POSITION_LIMIT, hi)
        return s


class ServoPlant(Protocol):
    """What moves the servos: reads goals/torque/profile from the tables, writes present values.

    A plant may set `advance_before_reply = False` when advancing is costly (physics): the bus then
    advances it between packets (every few ms) instead of before each reply.
    """

    def advance(self, now_s: float, servos: Mapping[int, EmulatedServo]) -> None: ...


class StandalonePlant:
    """Kinematic servos: present position moves toward goal at Profile Velocity (no-load speed if 0)."""

    def __init__(self) -> None:
        self._last_s: float | None = None

    def advance(self, now_s: float, servos: Mapping[int, EmulatedServo]) -> None:
        dt = 0.0 if self._last_s is None else max(0.0, now_s - self._last_s)
        self._last_s = now_s
        for s in servos.values():
            goal = s.get(ct.GOAL_POSITION)
            velocity_raw = 0
            if s.torque_on and dt > 0.0:
                profile_raw = s.get(ct.PROFILE_VELOCITY)
                rpm = (
                    profile_raw * ct.VELOCITY_UNIT_RPM
                    if profile_raw
                    else NO_LOAD_RPM.get(s.model_number, 30.0)
                )
                max_step = rpm / 60.0 * ct.TICKS_PER_REV * dt
                err = goal - s.position_f
                step = max(-max_step, min(max_step, err))
                s.position_f += step
                velocity_raw = round(step / dt / ct.TICKS_PER_REV * 60.0 / ct.VELOCITY_UNIT_RPM) if dt else 0
            s.set(ct.PRESENT_POSITION, round(s.position_f))
            s.set(ct.PRESENT_VELOCITY, velocity_raw)
            s.set(ct.POSITION_TRAJECTORY, goal)
            s.set(ct.MOVING, int(velocity_raw != 0))
            s.set(ct.PRESENT_CURRENT, 0)


_TERMIOS_BAUD = {
    getattr(termios, f"B{b}"): b
    for b in (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000)
    if hasattr(termios, f"B{b}")
}

# Writable ranges (address, end exclusive) of the X-series table; everything else answers Access Error.
_WRITABLE = ((7, 64), (64, 70), (76, 120), (168, 252), (578, 662))
_GOALS = (ct.GOAL_PWM.address, ct.GOAL_POSITION.address + 4)


@dataclass
class BusCounters:
    packets: int = 0
    bad_crc: int = 0
    garbage_bytes: int = 0
    replies: int = 0
    fast_sync_reads: int = 0
    sync_reads: int = 0
    sync_writes: int = 0


class DynamixelEmulator:
    """A Protocol 2.0 bus of emulated servos on a pty; `path` is what a client opens."""

    def __init__(
        self,
        servos: Mapping[int, EmulatedServo] | None = None,
        *,
        plant: ServoPlant | None = None,
        clock: Clock = time.monotonic,
        link: str | None = None,
        fast_sync_read_supported: bool = True,
        reboot_time_s: float = 0.2,
    ) -> None:
        if servos is None:
            servos = self.for_joints()
        self.servos: dict[int, EmulatedServo] = dict(servos)
        self.plant: ServoPlant = plant or StandalonePlant()
        self.fast_sync_read_supported = fast_sync_read_supported
        self.reboot_time_s = reboot_time_s
        self.counters = BusCounters()
        self._clock = clock
        self._link = link
        self._pty: PtyPair | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._wake_r, self._wake_w = -1, -1
        self._lock = threading.RLock()  # guards servos' tables between the thread and test code
        self._idle = threading.Event()
        self._last_rx_s = clock()
        self.log: list[tuple[int, int]] = []  # (id, instruction) of every executed packet
        self.writes: list[tuple[int, int, bytes]] = []  # (id, address, data) of every applied write

    @staticmethod
    def for_joints(
        joints: Mapping[str, JointSettings] | None = None,
        settings: DynamixelSettings | None = None,
    ) -> dict[int, EmulatedServo]:
        from hal.settings import DEFAULT_JOINTS

        joints = DEFAULT_JOINTS if joints is None else joints
        settings = settings or DynamixelSettings()
        return {j.id: EmulatedServo.provisioned(j, settings) for j in joints.values()}

    # ---- lifecycle ----

    @property
    def path(self) -> str:
        if self._pty is None:
            raise RuntimeError("emulator not started")
        return self._link or self._pty.path

    def start(self) -> DynamixelEmulator:
        self._pty = PtyPair()
        if self._link:
            replace_link(self._pty.path, self._link)
        self._wake_r, self._wake_w = os.pipe()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="dynamixel-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._wake_w >= 0:
            with contextlib.suppress(OSError):
                os.write(self._wake_w, b"x")
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        for fd in (self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                os.close(fd)
        self._wake_r = self._wake_w = -1
        if self._pty is not None:
            self._pty.close()
            self._pty = None
        if self._link:
            remove_link(self._link)

    def __enter__(self) -> DynamixelEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def wait_idle(self, timeout_s: float = 1.0) -> bool:
        """Block until the thread has handled every byte received so far (for tests after a slow reply)."""
        self._idle.clear()
        os.write(self._wake_w, b"i")
        return self._idle.wait(timeout_s)

    def servo(self, dxl_id: int) -> EmulatedServo:
        return self.servos[dxl_id]

    @contextlib.contextmanager
    def locked(self) -> Iterator[DynamixelEmulator]:
        """Hold the bus still while test code edits tables or faults."""
        with self._lock:
            yield self

    # ---- thread ----

    def _run(self) -> None:
        assert self._pty is not None
        master = self._pty.master_fd
        buf = bytearray()
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([master, self._wake_r], [], [], POLL_S)
            except (OSError, ValueError):
                return
            if self._wake_r in ready:
                wake = os.read(self._wake_r, 64)
                if b"i" in wake:
                    self._drain(master, buf)
                    self._idle.set()
                continue
            if master in ready:
                self._drain(master, buf)  # answer first: a real servo replies within microseconds
            with self._lock:
                self._tick()

    def _drain(self, master: int, buf: bytearray) -> None:
        while True:
            try:
                chunk = os.read(master, 4096)
            except BlockingIOError:
                break
            except OSError:
                return
            if not chunk:
                break
            buf += chunk
        with self._lock:
            self._handle_bytes(master, buf)

    def _tick(self) -> None:
        now = self._clock()
        self._check_watchdogs(now)
        self.plant.advance(now, self.servos)

    def _handle_bytes(self, master: int, buf: bytearray) -> None:
        while True:
            found = p2.find_packet(buf)
            if found is None:
                start = bytes(buf).find(p2.HEADER)
                if start > 0:
                    self.counters.garbage_bytes += start
                    del buf[:start]
                elif start < 0 and len(buf) > 3:
                    self.counters.garbage_bytes += len(buf) - 3
                    del buf[: len(buf) - 3]
                return
            start, end = found
            self.counters.garbage_bytes += start
            packet = bytes(buf[start:end])
            try:
                inst = p2.decode_instruction(packet)
            except p2.PacketError:
                self.counters.bad_crc += 1
                target = packet[4]
                del buf[: start + 1]  # resync one byte further: the length may have been corrupt
                addressed = self.servos.get(target)
                if addressed is not None and self._answers(addressed):
                    self._reply(master, addressed, p2.ERR_CRC)
                continue
            del buf[:end]
            self.counters.packets += 1
            if getattr(self.plant, "advance_before_reply", True):
                self._tick()  # watchdog and plant before executing, so present values are current
            else:
                self._check_watchdogs(self._clock())  # a costly plant (physics) advances between packets
            self._last_rx_s = self._clock()
            self._execute(master, inst)

    # ---- semantics ----

    def _answers(self, s: EmulatedServo) -> bool:
        # Reboot time is bus time (real), not plant time: a manual plant clock must not freeze a reboot.
        return not s.missing and time.monotonic() >= s.reboot_until_s

    def _check_watchdogs(self, now: float) -> None:
        gap = now - self._last_rx_s
        for s in self.servos.values():
            limit = self._watchdog_limit_s(s)
            if limit and s.torque_on and gap > limit:
                s.table[ct.BUS_WATCHDOG.address] = ct.WATCHDOG_TRIPPED_RAW
                s.set(ct.GOAL_POSITION, s.get(ct.PRESENT_POSITION))  # stop at once, no profile
                s.position_f = float(s.get(ct.PRESENT_POSITION))
                s.watchdog_trips += 1

    @staticmethod
    def _watchdog_limit_s(s: EmulatedServo) -> float:
        raw = s.table[ct.BUS_WATCHDOG.address]
        if raw == ct.WATCHDOG_TRIPPED_RAW or raw == 0:
            return 0.0
        return raw * ct.WATCHDOG_UNIT_S

    def _line_baud(self) -> int | None:
        """The baud the client set on the pty (termios is shared by every fd of the slave)."""
        if self._pty is None:
            return None
        try:
            speed = termios.tcgetattr(self._pty.slave_fd)[5]
        except termios.error:
            return None
        return _TERMIOS_BAUD.get(speed)

    def _execute(self, master: int, inst: p2.Instruction) -> None:
        self.log.append((inst.dxl_id, inst.instruction))
        line_baud = self._line_baud()
        if line_baud is not None:
            # A servo hears only packets at its own Baud Rate (8); at another rate it sees noise.
            listening = [
                s for s in self.servos.values() if ct.BAUD_CODES.get(line_baud) == s.get(ct.BAUD_RATE)
            ]
            if len(listening) != len(self.servos):
                saved = self.servos
                self.servos = {s.dxl_id: s for s in listening}
                try:
                    self._execute_heard(master, inst)
                finally:
                    self.servos = saved
                return
        self._execute_heard(master, inst)

    def _execute_heard(self, master: int, inst: p2.Instruction) -> None:
        op = inst.instruction
        if inst.dxl_id == p2.BROADCAST_ID:
            if op == p2.PING:
                for s in sorted(self.servos.values(), key=lambda s: s.dxl_id):
                    if self._answers(s):
                        self._reply(
                            master, s, 0, _le(s.model_number, 2) + bytes((s.get(ct.FIRMWARE_VERSION),))
                        )
            elif op in (p2.SYNC_READ, p2.FAST_SYNC_READ):
                self._sync_read(master, inst)
            elif op == p2.SYNC_WRITE:
                self._sync_write(inst)
            elif op == p2.WRITE:
                for s in self.servos.values():
                    if self._answers(s):
                        self._write(s, inst.params)
            return
        target = self.servos.get(inst.dxl_id)
        if target is None or not self._answers(target):
            return
        s = target
        if op == p2.PING:
            self._reply(master, s, 0, _le(s.model_number, 2) + bytes((s.get(ct.FIRMWARE_VERSION),)), level=0)
        elif op == p2.READ:
            if len(inst.params) != 4:
                self._reply(master, s, p2.ERR_DATA_LENGTH, level=1)
                return
            address = int.from_bytes(inst.params[0:2], "little")
            length = int.from_bytes(inst.params[2:4], "little")
            if address + length > ct.TABLE_SIZE or length == 0:
                self._reply(master, s, p2.ERR_DATA_RANGE, level=1)
                return
            self._reply(master, s, 0, bytes(s.table[address : address + length]), level=1)
        elif op == p2.WRITE:
            self._reply(master, s, self._write(s, inst.params))
        elif op == p2.REBOOT:
            self._reply(master, s, 0)
            s.reset_ram()
            s.position_f = float(s.get(ct.PRESENT_POSITION))
            s.reboot_until_s = time.monotonic() + self.reboot_time_s
        else:
            self._reply(master, s, p2.ERR_INSTRUCTION)

    def _write(self, s: EmulatedServo, params: bytes) -> int:
        """Apply one WRITE; return the status error number (0 = done)."""
        if len(params) < 3:
            return p2.ERR_DATA_LENGTH
        address = int.from_bytes(params[0:2], "little")
        data = bytearray(params[2:])
        end = address + len(data)
        if not any(lo <= address and end <= hi for lo, hi in _WRITABLE):
            return p2.ERR_ACCESS
        if address < 64 and s.torque_on:
            return p2.ERR_ACCESS  # EEPROM is locked while torque is on
        if address < _GOALS[1] and end > _GOALS[0] and s.watchdog_tripped:
            return p2.ERR_DATA_RANGE  # goals are read-only after a Bus Watchdog trip
        if address <= ct.BUS_WATCHDOG.address < end:
            value = data[ct.BUS_WATCHDOG.address - address]
            if s.watchdog_tripped and value != 0:
                return p2.ERR_DATA_RANGE
            if value > 127:
                return p2.ERR_DATA_RANGE
        if address <= ct.GOAL_POSITION.address and end >= ct.GOAL_POSITION.address + 4:
            off = ct.GOAL_POSITION.address - address
            goal = ct.signed(int.from_bytes(data[off : off + 4], "little"), 4)
            if not s.get(ct.MIN_POSITION_LIMIT) <= goal <= s.get(ct.MAX_POSITION_LIMIT):
                return p2.ERR_DATA_LIMIT
        if address <= ct.TORQUE_ENABLE.address < end and s.get(ct.HARDWARE_ERROR_STATUS) & s.get(ct.SHUTDOWN):
            data[ct.TORQUE_ENABLE.address - address] = 0  # shut down: only REBOOT brings torque back
        s.table[address:end] = data
        self.writes.append((s.dxl_id, address, bytes(data)))
        if address <= ct.BUS_WATCHDOG.address < end:
            self._last_rx_s = self._clock()
        return 0

    def _sync_read(self, master: int, inst: p2.Instruction) -> None:
        try:
            address, length, ids = p2.sync_read_params(inst.params)
        except p2.PacketError:
            return
        if address + length > ct.TABLE_SIZE:
            return
        if inst.instruction == p2.SYNC_READ:
            self.counters.sync_reads += 1
            for dxl_id in ids:
                s = self.servos.get(dxl_id)
                if s is not None and self._answers(s):
                    self._reply(master, s, 0, bytes(s.table[address : address + length]), level=1)
            return
        self.counters.fast_sync_reads += 1
        if not self.fast_sync_read_supported:
            return
        blocks = []
        broken = False
        delay_s = 0.0
        corrupt = False
        for dxl_id in ids:
            s = self.servos.get(dxl_id)
            if s is None or not self._answers(s) or s.no_reply:
                if s is not None and s.no_reply > 0:
                    s.no_reply -= 1
                broken = True  # the chain stops at a silent servo; the client sees a short packet
                break
            if s.bad_crc:
                s.bad_crc -= 1
                corrupt = True
            delay_s = max(delay_s, s.slow_reply_s)
            blocks.append((dxl_id, self._err_byte(s, 0), bytes(s.table[address : address + length])))
        if not blocks:
            return
        packet = bytearray(p2.encode_fast_sync_status(blocks))
        if broken:
            full = 8 + len(ids) * (length + 4)
            packet[5:7] = (full - 7).to_bytes(2, "little")  # the length promises more than arrives
        if corrupt:
            packet[-1] ^= 0xFF
        self._send(master, bytes(packet), delay_s)

    def _sync_write(self, inst: p2.Instruction) -> None:
        try:
            address, _, data_by_id = p2.sync_write_params(inst.params)
        except p2.PacketError:
            return
        self.counters.sync_writes += 1
        for dxl_id, data in data_by_id.items():
            s = self.servos.get(dxl_id)
            if s is not None and self._answers(s):
                self._write(s, address.to_bytes(2, "little") + data)

    def _err_byte(self, s: EmulatedServo, error: int) -> int:
        return error | (p2.ERR_ALERT if s.get(ct.HARDWARE_ERROR_STATUS) else 0)

    def _reply(
        self, master: int, s: EmulatedServo, error: int, params: bytes = b"", *, level: int = 2
    ) -> None:
        """Send a status packet if Status Return Level (68) allows it (0: ping only, 1: +read, 2: all)."""
        if level > 0 and s.get(ct.STATUS_RETURN_LEVEL) < level:
            return
        if s.no_reply:
            if s.no_reply > 0:
                s.no_reply -= 1
            return
        packet = bytearray(p2.encode_status(s.dxl_id, self._err_byte(s, error), params))
        if s.bad_crc:
            s.bad_crc -= 1
            packet[-1] ^= 0xFF
        self._send(master, bytes(packet), s.slow_reply_s)

    def _send(self, master: int, packet: bytes, delay_s: float) -> None:
        if delay_s > 0.0:
            self._stop.wait(delay_s)  # a slow servo holds the bus (half duplex) while it thinks
        write_all(master, packet)
        self.counters.replies += 1


def joint_positions_rad(emulator: DynamixelEmulator, joints: Mapping[str, JointSettings]) -> dict[str, float]:
    """Ground truth for tests: each joint's present angle as the emulated servo holds it."""
    with emulator.locked():
        return {
            n: ct.tick_to_joint(emulator.servo(j.id).get(ct.PRESENT_POSITION), j) for n, j in joints.items()
        }


def is_close_rad(a: float, b: float, tol_rad: float = 2 * ct.RAD_PER_TICK) -> bool:
    return math.isclose(a, b, abs_tol=tol_rad)
