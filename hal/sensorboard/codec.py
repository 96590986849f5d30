"""The sensor-board wire protocol (Arduino Nano -> Pi) as pure functions plus a streaming decoder.

Frame v1, 26 bytes, all multi-byte fields little-endian (the Nano's AVR is little-endian too):

    offset size field
    0      2    sync      0xA5 0x5A
    2      1    len       payload length = 21 (bytes 3..23)
    3      1    version   1
    4      2    seq       uint16, +1 per frame, wraps 65535 -> 0
    6      14   ir_mm     7 x uint16: IR0..IR6 in mm, 0 = nothing within range
    20     1    steel     bit0 IND0 (front foot), bit1 IND1 (hind foot): 1 = steel under the foot
    21     2    roll      int16 IMU roll in milliradians (+ = right side down), +-32767
    23     1    status    bit0 IMU fault, bit1 IR fault, bit2 loop overrun, bit3 first frame after reset
    24     2    crc       CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final XOR)
                          over bytes 2..23 (len + payload), sent low byte first

Rules:
- No I/O. `encode_frame` and `decode_payload` are exact inverses on valid input; `hal/sensorboard/
  firmware/frame.c` produces the same bytes (a test compiles it with the host gcc and compares).
- `FrameDecoder.feed` never raises: garbage, bad lengths, bad CRCs and unknown versions are skipped and
  counted; it resynchronises on the next sync pattern (the CRC covers `len`, so a false sync inside
  garbage is rejected and scanning resumes one byte later).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

SYNC = b"\xa5\x5a"
VERSION = 1
N_IR = 7
PAYLOAD_LEN = 21
FRAME_LEN = 2 + 1 + PAYLOAD_LEN + 2
_PAYLOAD = struct.Struct("<BH7HBhB")
assert _PAYLOAD.size == PAYLOAD_LEN

STATUS_IMU_FAULT = 0x01
STATUS_IR_FAULT = 0x02
STATUS_OVERRUN = 0x04
STATUS_RESET = 0x08
STATUS_NAMES: dict[int, str] = {
    STATUS_IMU_FAULT: "imu fault",
    STATUS_IR_FAULT: "ir fault",
    STATUS_OVERRUN: "loop overrun",
    STATUS_RESET: "reset",
}

MAX_BUFFER = 4096  # bytes kept while hunting for a sync pattern


def crc16_ccitt(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE; crc16_ccitt(b"123456789") == 0x29B1."""
    for byte in bytes(data):
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


@dataclass(frozen=True)
class RawFrame:
    """One decoded frame in wire units."""

    seq: int
    ir_mm: tuple[int, ...]
    steel: tuple[bool, bool]
    roll_mrad: int
    status: int = 0

    @property
    def roll_rad(self) -> float:
        return self.roll_mrad / 1000.0


def roll_to_mrad(roll_rad: float) -> int:
    return max(-32767, min(32767, round(roll_rad * 1000.0)))


def encode_frame(frame: RawFrame) -> bytes:
    if len(frame.ir_mm) != N_IR:
        raise ValueError(f"ir_mm: need {N_IR} distances, got {len(frame.ir_mm)}")
    if not all(0 <= d <= 0xFFFF for d in frame.ir_mm):
        raise ValueError(f"ir_mm: distances must fit uint16 mm, got {frame.ir_mm}")
    steel = int(frame.steel[0]) | (int(frame.steel[1]) << 1)
    payload = _PAYLOAD.pack(
        VERSION, frame.seq & 0xFFFF, *frame.ir_mm, steel, frame.roll_mrad, frame.status & 0xFF
    )
    body = bytes((PAYLOAD_LEN,)) + payload
    return SYNC + body + crc16_ccitt(body).to_bytes(2, "little")


def decode_payload(payload: bytes) -> RawFrame:
    version, seq, *rest = _PAYLOAD.unpack(payload)
    if version != VERSION:
        raise ValueError(f"version {version}")
    ir, (steel, roll, status) = tuple(rest[:N_IR]), rest[N_IR:]
    return RawFrame(seq, ir, (bool(steel & 1), bool(steel & 2)), roll, status)


def seq_gap(previous: int, current: int) -> int:
    """Frames missing between two sequence numbers (0 when consecutive), modulo 2**16."""
    return (current - previous - 1) & 0xFFFF


@dataclass
class DecoderStats:
    frames: int = 0
    bad_crc: int = 0
    bad_length: int = 0
    bad_version: int = 0
    garbage_bytes: int = 0


@dataclass
class FrameDecoder:
    """Streaming decoder: feed arbitrary chunks, get the complete valid frames out."""

    stats: DecoderStats = field(default_factory=DecoderStats)
    _buf: bytearray = field(default_factory=bytearray)

    def feed(self, chunk: bytes) -> list[RawFrame]:
        buf = self._buf
        buf += chunk
        out: list[RawFrame] = []
        while True:
            start = buf.find(SYNC)
            if start < 0:
                keep = 1 if buf[-1:] == SYNC[:1] else 0  # a sync may straddle two chunks
                self.stats.garbage_bytes += len(buf) - keep
                del buf[: len(buf) - keep]
                break
            if start:
                self.stats.garbage_bytes += start
                del buf[:start]
            if len(buf) < 3:
                break
            if buf[2] != PAYLOAD_LEN:
                self.stats.bad_length += 1
                self.stats.garbage_bytes += 1
                del buf[:1]
                continue
            if len(buf) < FRAME_LEN:
                break
            body = bytes(buf[2 : FRAME_LEN - 2])
            crc = int.from_bytes(buf[FRAME_LEN - 2 : FRAME_LEN], "little")
            if crc16_ccitt(body) != crc:
                self.stats.bad_crc += 1
                self.stats.garbage_bytes += 1
                del buf[:1]
                continue
            try:
                frame = decode_payload(body[1:])
            except ValueError:
                self.stats.bad_version += 1
                del buf[:FRAME_LEN]
                continue
            del buf[:FRAME_LEN]
            self.stats.frames += 1
            out.append(frame)
        if len(buf) > MAX_BUFFER:  # cannot happen with a fixed-size frame; bound it anyway
            self.stats.garbage_bytes += len(buf)
            buf.clear()
        return out


def golden_frames() -> list[tuple[RawFrame, str]]:
    """Golden vectors shared by the Python tests and the C encoder test: (frame, hex bytes)."""
    frames = [
        RawFrame(0, (0, 0, 0, 0, 0, 0, 0), (False, False), 0, STATUS_RESET),
        RawFrame(1, (120, 85, 300, 0, 42, 1000, 65535), (True, False), -1571, 0),
        RawFrame(65535, (1, 2, 3, 4, 5, 6, 7), (True, True), 32767, STATUS_IMU_FAULT | STATUS_OVERRUN),
        RawFrame(0xA55A, (0xA55A, 0x5AA5, 0xFFFF, 0, 0x00A5, 0x5A00, 250), (False, True), -32767, 0xFF),
    ]
    return [(f, encode_frame(f).hex()) for f in frames]


def status_names(status: int) -> list[str]:
    return [name for bit, name in STATUS_NAMES.items() if status & bit] + [
        f"bit {i}" for i in range(4, 8) if status & (1 << i)
    ]
