"""Dynamixel Protocol 2.0 as pure functions: CRC, byte stuffing, instruction and status packets, bus time.

Rules:
- No I/O, no state: bytes in, values out. The driver talks through dynamixel_sdk; this codec is what the
  emulator speaks and what the tests check byte for byte against the ROBOTIS eManual examples
  (hardware.md section 2.1), so the emulator's correctness does not rest on our driver or the SDK.
- CRC-16 poly 0x8005, init 0, not reflected, no final XOR (CRC-16/UMTS), sent low byte first, computed
  over the stuffed packet from the header to the last parameter.
- Stuffing: inside INST+PARAMS (never the header, never the CRC) each FF FF FD gets an FD appended;
  LEN counts the stuffed bytes.
- Fast Sync Read reply (0x8A): one status packet from the broadcast id whose body is, per device,
  ERR ID DATA[n] CRC(2); the first device's ERR sits in the normal ERR slot. Each per-device CRC is
  the running CRC of the packet up to that device's data, so the last device's CRC is the packet CRC
  (the SDK only checks that outer CRC). It is sent unstuffed: the SDK does not unstuff fast replies.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
MAX_ID = 0xFC

# Instructions (robotis_def.py).
PING = 0x01
READ = 0x02
WRITE = 0x03
REG_WRITE = 0x04
ACTION = 0x05
FACTORY_RESET = 0x06
REBOOT = 0x08
CLEAR = 0x10
STATUS = 0x55
SYNC_READ = 0x82
SYNC_WRITE = 0x83
FAST_SYNC_READ = 0x8A
BULK_READ = 0x92
BULK_WRITE = 0x93
FAST_BULK_READ = 0x9A

# Status ERR byte: bit 7 = Alert (read Hardware Error Status 70), bits 0..6 = error number.
ERR_ALERT = 0x80
ERR_RESULT_FAIL = 1
ERR_INSTRUCTION = 2
ERR_CRC = 3
ERR_DATA_RANGE = 4
ERR_DATA_LENGTH = 5
ERR_DATA_LIMIT = 6
ERR_ACCESS = 7
ERROR_NAMES: dict[int, str] = {
    ERR_RESULT_FAIL: "result fail",
    ERR_INSTRUCTION: "instruction error",
    ERR_CRC: "CRC error",
    ERR_DATA_RANGE: "data range error",
    ERR_DATA_LENGTH: "data length error",
    ERR_DATA_LIMIT: "data limit error",
    ERR_ACCESS: "access error",
}

_MIN_PACKET = 10  # header(4) id len(2) inst crc(2)


def _make_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _make_table()


def crc16(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-16/UMTS (poly 0x8005, init 0), the Protocol 2.0 packet CRC; `crc` continues a running CRC."""
    for byte in bytes(data):
        crc = ((crc << 8) ^ _CRC_TABLE[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert FD after every FF FF FD in INST+PARAMS (the region after LEN, before the CRC)."""
    out = bytearray()
    for byte in body:
        out.append(byte)
        if len(out) >= 3 and out[-3:] == b"\xff\xff\xfd":
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Remove the FD inserted after every FF FF FD (inverse of `stuff`)."""
    out = bytearray()
    i = 0
    while i < len(body):
        out.append(body[i])
        if len(out) >= 3 and out[-3:] == b"\xff\xff\xfd" and i + 1 < len(body) and body[i + 1] == 0xFD:
            i += 1  # skip the stuffing byte
        i += 1
    return bytes(out)


def _packet(dxl_id: int, body: bytes, *, stuffed: bool = True) -> bytes:
    payload = stuff(body) if stuffed else body
    head = HEADER + bytes((dxl_id,)) + (len(payload) + 2).to_bytes(2, "little")
    crc = crc16(head + payload)
    return head + payload + crc.to_bytes(2, "little")


def encode_instruction(dxl_id: int, instruction: int, params: bytes = b"") -> bytes:
    """A complete instruction packet (stuffed, with CRC)."""
    if not 0 <= dxl_id <= 0xFE or dxl_id in (0xFD,):
        raise ValueError(f"dxl_id: must be 0..252 or 254, got {dxl_id}")
    return _packet(dxl_id, bytes((instruction,)) + bytes(params))


def encode_status(dxl_id: int, error: int, params: bytes = b"") -> bytes:
    """A complete status packet (instruction 0x55) as a servo sends it."""
    return _packet(dxl_id, bytes((STATUS, error & 0xFF)) + bytes(params))


def u16(value: int) -> bytes:
    return (value & 0xFFFF).to_bytes(2, "little")


def u32(value: int) -> bytes:
    return (value & 0xFFFFFFFF).to_bytes(4, "little")


def ping(dxl_id: int) -> bytes:
    return encode_instruction(dxl_id, PING)


def read(dxl_id: int, address: int, length: int) -> bytes:
    return encode_instruction(dxl_id, READ, u16(address) + u16(length))


def write(dxl_id: int, address: int, data: bytes) -> bytes:
    return encode_instruction(dxl_id, WRITE, u16(address) + bytes(data))


def reboot(dxl_id: int) -> bytes:
    return encode_instruction(dxl_id, REBOOT)


def sync_read(address: int, length: int, ids: Sequence[int], *, fast: bool = False) -> bytes:
    inst = FAST_SYNC_READ if fast else SYNC_READ
    return encode_instruction(BROADCAST_ID, inst, u16(address) + u16(length) + bytes(ids))


def sync_write(address: int, length: int, data_by_id: Iterable[tuple[int, bytes]]) -> bytes:
    params = bytearray(u16(address) + u16(length))
    for dxl_id, data in data_by_id:
        if len(data) != length:
            raise ValueError(f"sync_write: id {dxl_id} has {len(data)} bytes, expected {length}")
        params.append(dxl_id)
        params += data
    return encode_instruction(BROADCAST_ID, SYNC_WRITE, bytes(params))


@dataclass(frozen=True)
class Instruction:
    dxl_id: int
    instruction: int
    params: bytes  # unstuffed


@dataclass(frozen=True)
class Status:
    dxl_id: int
    error: int
    params: bytes  # unstuffed

    @property
    def alert(self) -> bool:
        return bool(self.error & ERR_ALERT)

    @property
    def error_number(self) -> int:
        return self.error & 0x7F


class PacketError(ValueError):
    """A malformed packet (bad CRC, bad length, bad header) handed to a strict decoder."""


def _split(packet: bytes) -> tuple[int, bytes]:
    """Check header, length and CRC of one complete packet; return (id, unstuffed INST+PARAMS...)."""
    if len(packet) < _MIN_PACKET or packet[:4] != HEADER:
        raise PacketError("not a Protocol 2.0 packet")
    length = int.from_bytes(packet[5:7], "little")
    if len(packet) != 7 + length:
        raise PacketError(f"length field says {7 + length} bytes, got {len(packet)}")
    crc = int.from_bytes(packet[-2:], "little")
    if crc16(packet[:-2]) != crc:
        raise PacketError(f"bad CRC {crc:04x}, expected {crc16(packet[:-2]):04x}")
    return packet[4], unstuff(packet[7:-2])


def decode_instruction(packet: bytes) -> Instruction:
    dxl_id, body = _split(packet)
    if not body:
        raise PacketError("no instruction byte")
    return Instruction(dxl_id, body[0], body[1:])


def decode_status(packet: bytes) -> Status:
    dxl_id, body = _split(packet)
    if len(body) < 2 or body[0] != STATUS:
        raise PacketError("not a status packet")
    return Status(dxl_id, body[1], body[2:])


def find_packet(buf: bytes | bytearray) -> tuple[int, int] | None:
    """Locate the first complete packet frame in `buf`: (start, end), CRC unchecked; None if incomplete.

    Garbage before a header is skipped by returning a start > 0; the caller drops buf[:start] when the
    frame turns out bad (bad CRC) and searches again from start + 1.
    """
    start = bytes(buf).find(HEADER)
    while start >= 0:
        if len(buf) < start + 7:
            return None
        length = int.from_bytes(buf[start + 5 : start + 7], "little")
        if length < 3 or length > 1024:  # nonsense length: not a real header, keep searching
            start = bytes(buf).find(HEADER, start + 1)
            continue
        end = start + 7 + length
        if len(buf) < end:
            return None
        return start, end
    return None


def sync_read_params(params: bytes) -> tuple[int, int, tuple[int, ...]]:
    """(address, length, ids) of a Sync Read / Fast Sync Read instruction."""
    if len(params) < 5:
        raise PacketError("sync read needs address, length and at least one id")
    return int.from_bytes(params[0:2], "little"), int.from_bytes(params[2:4], "little"), tuple(params[4:])


def sync_write_params(params: bytes) -> tuple[int, int, dict[int, bytes]]:
    """(address, length, {id: data}) of a Sync Write instruction."""
    if len(params) < 4:
        raise PacketError("sync write needs address and length")
    address = int.from_bytes(params[0:2], "little")
    length = int.from_bytes(params[2:4], "little")
    rest = params[4:]
    if length == 0 or len(rest) % (length + 1):
        raise PacketError(f"sync write body of {len(rest)} bytes is not a multiple of {length + 1}")
    out = {rest[i]: bytes(rest[i + 1 : i + 1 + length]) for i in range(0, len(rest), length + 1)}
    return address, length, out


def encode_fast_sync_status(blocks: Sequence[tuple[int, int, bytes]]) -> bytes:
    """The single Fast Sync Read reply for [(id, err, data), ...] (see the module rules)."""
    if not blocks:
        raise ValueError("fast sync status needs at least one device")
    n = len(blocks[0][2])
    length = 1 + sum(len(data) + 4 for _, _, data in blocks)  # INST + blocks (the last CRC is the packet's)
    out = bytearray(HEADER + bytes((BROADCAST_ID,)) + u16(length) + bytes((STATUS,)))
    for dxl_id, err, data in blocks:
        if len(data) != n:
            raise ValueError("every device sends the same number of bytes")
        out += bytes((err & 0xFF, dxl_id)) + data
        out += crc16(out).to_bytes(2, "little")
    return bytes(out)


def decode_fast_sync_status(packet: bytes, length: int) -> list[Status]:
    """Split a Fast Sync Read reply into one Status per device (checks every per-device CRC)."""
    if len(packet) < 8 or packet[:4] != HEADER or packet[4] != BROADCAST_ID or packet[7] != STATUS:
        raise PacketError("not a fast sync read reply")
    if len(packet) != 7 + int.from_bytes(packet[5:7], "little"):
        raise PacketError("length field does not match")
    body = packet[8:]
    step = length + 4
    if len(body) % step:
        raise PacketError(f"body of {len(body)} bytes is not a multiple of {step}")
    out = []
    for i in range(0, len(body), step):
        end = 8 + i + 2 + length
        crc = int.from_bytes(packet[end : end + 2], "little")
        if crc16(packet[:end]) != crc:
            raise PacketError(f"bad CRC in the block of id {body[i + 1]}")
        out.append(Status(body[i + 1], body[i], bytes(body[i + 2 : i + 2 + length])))
    return out


def bus_time_ms(
    baud: int,
    n_servos: int,
    read_block_len: int,
    fast: bool,
    *,
    return_delay_us: float = 0.0,
    write_len: int = 4,
) -> float:
    """Wire time of one tick: one (fast) sync read of `read_block_len` bytes + one sync write of goals.

    10 bit times per byte (8N1). Sync read instruction: 14 + n bytes; replies: n * (11 + len) for Sync
    Read, 8 + n * (len + 4) for Fast Sync Read. Sync write: 14 + n * (1 + write_len). Each replying servo
    adds its Return Delay Time. Excludes USB latency (the FTDI latency timer dominates on a U2D2).
    """
    if n_servos <= 0 or read_block_len <= 0:
        raise ValueError("n_servos and read_block_len must be positive")
    request = 14 + n_servos
    replies = 8 + n_servos * (read_block_len + 4) if fast else n_servos * (11 + read_block_len)
    writes = 14 + n_servos * (1 + write_len)
    byte_ms = 10_000.0 / baud
    return (request + replies + writes) * byte_ms + n_servos * return_delay_us / 1000.0
