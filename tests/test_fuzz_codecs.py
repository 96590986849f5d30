"""Fuzzing the wire codecs: random and mutated bytes give frames, counted rejects or resync, never raise.

Rules:
- Sensor board (hal/sensorboard/codec.py): `FrameDecoder.feed` is the streaming decoder; it must never
  raise, on any bytes in any chunking, and every valid frame embedded in garbage must come out, in order.
- Protocol 2.0 (hal/dynamixel/protocol2.py): the strict decoders raise only `PacketError`; the streaming
  use (`find_packet` + decode, what the servo-bus emulator does with its receive buffer) recovers every
  valid packet between garbage, after resynchronising past false headers.
- Short and seeded in CI (profile "avisd-fuzz-ci": derandomized, ~100 examples each); longer with
  AVISD_FUZZ=long (random seeds, AVISD_FUZZ_EXAMPLES examples, default 5000).
"""

from __future__ import annotations

import contextlib

from hypothesis import given
from hypothesis import strategies as st

from hal.dynamixel import protocol2 as p2
from hal.sensorboard import codec
from tests.fuzzing import fuzz_profile

FUZZ = fuzz_profile("avisd-fuzz", ci_examples=100, long_examples=5000)

# ------------------------------------------------------------------------------------ sensor board

raw_frames = st.builds(
    codec.RawFrame,
    seq=st.integers(0, 0xFFFF),
    ir_mm=st.tuples(*[st.integers(0, 0xFFFF)] * codec.N_IR),
    steel=st.tuples(st.booleans(), st.booleans()),
    roll_mrad=st.integers(-32767, 32767),
    status=st.integers(0, 0xFF),
)
# Garbage with no sync pattern in it, so the only frames in the stream are the ones we put there.
no_sync_garbage = st.binary(max_size=60).map(lambda b: b.replace(codec.SYNC, b"\xa5\x00"))


def _chunks(data: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({c % (len(data) + 1) for c in cuts})
    out, last = [], 0
    for p in [*points, len(data)]:
        out.append(data[last:p])
        last = p
    return out


def _feed_all(decoder: codec.FrameDecoder, data: bytes, cuts: list[int]) -> list[codec.RawFrame]:
    frames: list[codec.RawFrame] = []
    for chunk in _chunks(data, cuts):
        frames += decoder.feed(chunk)
    return frames


def _is_subsequence(needles: list[codec.RawFrame], haystack: list[codec.RawFrame]) -> bool:
    it = iter(haystack)
    return all(any(n == h for h in it) for n in needles)


@FUZZ
@given(data=st.binary(max_size=2048), cuts=st.lists(st.integers(0, 4096), max_size=20))
def test_sensor_decoder_never_raises_on_random_bytes(data, cuts):
    decoder = codec.FrameDecoder()
    frames = _feed_all(decoder, data, cuts)
    s = decoder.stats
    assert s.frames == len(frames)
    assert s.garbage_bytes <= len(data)


@FUZZ
@given(
    frames=st.lists(raw_frames, min_size=1, max_size=8),
    gaps=st.lists(no_sync_garbage, min_size=9, max_size=9),
    cuts=st.lists(st.integers(0, 4096), max_size=12),
)
def test_sensor_frames_between_sync_free_garbage_are_all_recovered_in_order(frames, gaps, cuts):
    stream = gaps[0] + b"".join(codec.encode_frame(f) + gaps[i + 1] for i, f in enumerate(frames))
    decoder = codec.FrameDecoder()
    assert _feed_all(decoder, stream, cuts) == frames


@FUZZ
@given(
    frames=st.lists(raw_frames, min_size=1, max_size=6),
    gaps=st.lists(st.binary(max_size=60), min_size=7, max_size=7),
    cuts=st.lists(st.integers(0, 4096), max_size=12),
)
def test_sensor_frames_between_arbitrary_garbage_are_recovered(frames, gaps, cuts):
    # Garbage may hold false syncs (even "A5 5A 15"): the CRC rejects them and scanning resumes.
    stream = gaps[0] + b"".join(codec.encode_frame(f) + gaps[i + 1] for i, f in enumerate(frames))
    out = _feed_all(codec.FrameDecoder(), stream, cuts)
    assert _is_subsequence(frames, out)


@FUZZ
@given(
    frames=st.lists(raw_frames, min_size=2, max_size=8),
    flips=st.lists(st.tuples(st.integers(0, 10_000), st.integers(1, 255)), min_size=1, max_size=6),
)
def test_sensor_flipped_bytes_are_counted_rejects_and_untouched_frames_survive(frames, flips):
    encoded = [bytearray(codec.encode_frame(f)) for f in frames]
    hit: set[int] = set()
    for pos, mask in flips:
        i = pos % len(encoded)
        encoded[i][pos % codec.FRAME_LEN] ^= mask
        hit.add(i)
    decoder = codec.FrameDecoder()
    out = decoder.feed(b"".join(bytes(e) for e in encoded))
    intact = [f for i, f in enumerate(frames) if i not in hit]
    assert _is_subsequence(intact, out)
    s = decoder.stats
    assert s.frames == len(out)
    rejects = s.bad_crc + s.bad_length + s.bad_version + s.garbage_bytes
    assert rejects > 0 or len(out) == len(frames)  # a corrupt frame is counted, not silently lost


@FUZZ
@given(frames=st.lists(raw_frames, min_size=1, max_size=6), cut=st.integers(1, codec.FRAME_LEN - 1))
def test_sensor_truncated_frame_costs_at_most_itself(frames, cut):
    # The board resets mid-frame: the torn frame is lost, the next whole frame is not.
    torn = codec.encode_frame(frames[0])[:cut]
    out = codec.FrameDecoder().feed(torn + b"".join(codec.encode_frame(f) for f in frames[1:]))
    assert _is_subsequence(frames[1:], out)


# ----------------------------------------------------------------------------------- Protocol 2.0

status_packets = st.builds(
    p2.encode_status, dxl_id=st.integers(0, p2.MAX_ID), error=st.integers(0, 0xFF),
    params=st.binary(max_size=40),
)  # fmt: skip
instruction_packets = st.builds(
    p2.encode_instruction,
    dxl_id=st.sampled_from([*range(0, 8), p2.BROADCAST_ID]),
    instruction=st.sampled_from([p2.PING, p2.READ, p2.WRITE, p2.REBOOT, p2.SYNC_READ, p2.SYNC_WRITE]),
    params=st.binary(max_size=40),
)
no_header_garbage = st.binary(max_size=60).map(lambda b: b.replace(b"\xff\xff\xfd", b"\xff\x00\xfd"))


def stream_decode(buf: bytearray) -> tuple[list[p2.Status], int]:
    """The streaming use of the codec (as the emulator's receive loop): -> (status packets, rejects)."""
    out: list[p2.Status] = []
    rejects = 0
    while True:
        found = p2.find_packet(buf)
        if found is None:
            return out, rejects
        start, end = found
        try:
            out.append(p2.decode_status(bytes(buf[start:end])))
        except p2.PacketError:
            rejects += 1
            del buf[: start + 1]  # resync one byte further: the length may have been corrupt
            continue
        del buf[:end]


@FUZZ
@given(data=st.binary(max_size=2048))
def test_p2_strict_decoders_raise_only_packet_error(data):
    for decode in (p2.decode_status, p2.decode_instruction):
        with contextlib.suppress(p2.PacketError):
            decode(data)


@FUZZ
@given(data=st.binary(max_size=512), length=st.integers(1, 64))
def test_p2_fast_sync_decoder_raises_only_packet_error(data, length):
    with contextlib.suppress(p2.PacketError):
        p2.decode_fast_sync_status(data, length)


@FUZZ
@given(data=st.binary(max_size=2048), chunk=st.integers(1, 300))
def test_p2_stream_decoder_never_raises_on_random_bytes(data, chunk):
    buf = bytearray()
    for i in range(0, len(data), chunk):
        buf += data[i : i + chunk]
        stream_decode(buf)


@FUZZ
@given(packets=st.lists(status_packets, min_size=1, max_size=8), gaps=st.lists(no_header_garbage, min_size=9,
       max_size=9), chunk=st.integers(1, 300))  # fmt: skip
def test_p2_status_packets_between_header_free_garbage_are_all_recovered(packets, gaps, chunk):
    stream = gaps[0] + b"".join(p + gaps[i + 1] for i, p in enumerate(packets))
    buf = bytearray()
    got: list[p2.Status] = []
    for i in range(0, len(stream), chunk):
        buf += stream[i : i + chunk]
        got += stream_decode(buf)[0]
    assert got == [p2.decode_status(p) for p in packets]


@FUZZ
@given(packets=st.lists(status_packets, min_size=1, max_size=6), gaps=st.lists(st.binary(max_size=60),
       min_size=7, max_size=7))  # fmt: skip
def test_p2_status_packets_between_arbitrary_garbage_are_recovered_after_resync(packets, gaps):
    # A false header in the noise may promise up to 1 KiB: the decoder waits for it, rejects its CRC and
    # resyncs; 1 KiB of idle line (zeros) after the stream lets every false header complete.
    stream = gaps[0] + b"".join(p + gaps[i + 1] for i, p in enumerate(packets)) + bytes(1100)
    got, _ = stream_decode(bytearray(stream))
    want = [p2.decode_status(p) for p in packets]
    it = iter(got)
    assert all(any(w == g for g in it) for w in want)


@FUZZ
@given(packet=instruction_packets, flips=st.lists(st.tuples(st.integers(0, 10_000), st.integers(1, 255)),
       min_size=1, max_size=3))  # fmt: skip
def test_p2_flipped_instruction_is_rejected_or_decodes_to_a_valid_packet(packet, flips):
    bad = bytearray(packet)
    for pos, mask in flips:
        bad[pos % len(bad)] ^= mask
    try:
        inst = p2.decode_instruction(bytes(bad))
    except p2.PacketError:
        return
    # Only a CRC collision gets here: then it is a whole, well-formed packet, never a half-decoded one.
    assert 0 <= inst.dxl_id <= 0xFF and 0 <= inst.instruction <= 0xFF
