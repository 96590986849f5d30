"""The sensor-board wire codec: golden bytes, CRC check value, a decoder that resyncs and never raises."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from hal.sensorboard import codec

# Frozen on purpose: a change here is a wire-protocol change (bump codec.VERSION, update the firmware).
GOLDEN_HEX = [
    "a55a1501000000000000000000000000000000000000000895bc",
    "a55a15010100780055002c0100002a00e803ffff01ddf900dda1",
    "a55a1501ffff010002000300040005000600070003ff7f058d6d",
    "a55a15015aa55aa5a55affff0000a500005afa00020180ffdbc1",
]


def test_crc_matches_the_ccitt_false_check_value():
    assert codec.crc16_ccitt(b"123456789") == 0x29B1


def test_golden_frames_encode_to_the_frozen_bytes():
    assert [hexed for _, hexed in codec.golden_frames()] == GOLDEN_HEX


def test_frame_is_26_bytes_with_sync_and_length_first():
    data = bytes.fromhex(GOLDEN_HEX[1])
    assert len(data) == codec.FRAME_LEN == 26
    assert data[:3] == b"\xa5\x5a\x15"


def test_golden_frames_decode_back():
    decoder = codec.FrameDecoder()
    frames = decoder.feed(b"".join(bytes.fromhex(x) for x in GOLDEN_HEX))
    assert frames == [f for f, _ in codec.golden_frames()]


def test_roll_is_milliradians():
    frame = codec.FrameDecoder().feed(bytes.fromhex(GOLDEN_HEX[1]))[0]
    assert frame.roll_rad == -1.571


def test_decoder_resyncs_after_garbage():
    decoder = codec.FrameDecoder()
    frames = decoder.feed(b"\x00\xa5\x13\xa5\x5a\x99" + bytes.fromhex(GOLDEN_HEX[2]))
    assert [f.seq for f in frames] == [65535]
    assert decoder.stats.garbage_bytes > 0


def test_decoder_counts_a_bad_crc_and_keeps_the_next_frame():
    bad = bytearray(bytes.fromhex(GOLDEN_HEX[1]))
    bad[10] ^= 0x01
    decoder = codec.FrameDecoder()
    frames = decoder.feed(bytes(bad) + bytes.fromhex(GOLDEN_HEX[2]))
    assert [f.seq for f in frames] == [65535]
    assert decoder.stats.bad_crc == 1


def test_decoder_counts_a_wrong_length_byte():
    decoder = codec.FrameDecoder()
    decoder.feed(b"\xa5\x5a\x30" + bytes.fromhex(GOLDEN_HEX[0]))
    assert decoder.stats.bad_length == 1 and decoder.stats.frames == 1


def test_decoder_counts_an_unknown_version():
    frame = bytearray(bytes.fromhex(GOLDEN_HEX[0]))
    frame[3] = 2
    body = bytes(frame[2:-2])
    frame[-2:] = codec.crc16_ccitt(body).to_bytes(2, "little")
    decoder = codec.FrameDecoder()
    assert decoder.feed(bytes(frame)) == []
    assert decoder.stats.bad_version == 1


def test_decoder_assembles_frames_fed_one_byte_at_a_time():
    decoder = codec.FrameDecoder()
    data = b"".join(bytes.fromhex(x) for x in GOLDEN_HEX)
    frames = [f for i in range(len(data)) for f in decoder.feed(data[i : i + 1])]
    assert len(frames) == 4 and decoder.stats.garbage_bytes == 0


def test_sync_bytes_inside_a_payload_do_not_split_frames():
    decoder = codec.FrameDecoder()
    frames = decoder.feed(bytes.fromhex(GOLDEN_HEX[3]) * 3)
    assert [f.seq for f in frames] == [0xA55A] * 3


@given(st.binary(max_size=300))
def test_decoder_never_raises_on_random_bytes(data):
    codec.FrameDecoder().feed(data)


@given(st.binary(max_size=60), st.integers(0, 3))
def test_a_valid_frame_after_any_garbage_is_found(garbage, k):
    decoder = codec.FrameDecoder()
    frames = decoder.feed(garbage + bytes.fromhex(GOLDEN_HEX[k]))
    assert frames[-1] == codec.golden_frames()[k][0]


def test_seq_gap_counts_missing_frames_across_the_wrap():
    assert codec.seq_gap(10, 11) == 0
    assert codec.seq_gap(10, 14) == 3
    assert codec.seq_gap(65535, 0) == 0
    assert codec.seq_gap(65534, 1) == 2
