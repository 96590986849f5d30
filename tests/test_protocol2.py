"""Protocol 2.0 codec against the ROBOTIS eManual example packets (hardware.md 2.1), not our driver."""

from __future__ import annotations

import dynamixel_sdk
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hal.dynamixel import bus_time_ms
from hal.dynamixel import protocol2 as p2


def h(text: str) -> bytes:
    return bytes.fromhex(text)


# eManual (ROBOTIS-GIT/emanual docs/en/dxl/protocol2.md) example packets.
EMANUAL_PING_1 = h("FF FF FD 00 01 03 00 01 19 4E")
EMANUAL_PING_BROADCAST = h("FF FF FD 00 FE 03 00 01 31 42")
EMANUAL_PING_STATUS = h("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D")  # model 1030, firmware 0x26
EMANUAL_READ_132_4 = h("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15")
EMANUAL_READ_STATUS = h("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0")  # present position 166
EMANUAL_WRITE_116_512 = h("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89")
EMANUAL_SYNC_READ = h("FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA")
EMANUAL_SYNC_WRITE = h("FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87")
EMANUAL_REBOOT_1 = h("FF FF FD 00 01 03 00 08 2F 4E")
EMANUAL_REBOOT_STATUS = h("FF FF FD 00 01 04 00 55 00 A1 0C")


def test_crc_matches_the_umts_check_value():
    assert p2.crc16(b"123456789") == 0xFEE8


def test_crc_matches_the_sdk_table():
    ph = dynamixel_sdk.PacketHandler(2.0)
    data = list(EMANUAL_SYNC_WRITE[:-2])
    assert p2.crc16(bytes(data)) == ph.updateCRC(0, data, len(data))


def test_ping_encodes_the_emanual_packet():
    assert p2.ping(1) == EMANUAL_PING_1


def test_broadcast_ping_encodes_the_emanual_packet():
    assert p2.ping(p2.BROADCAST_ID) == EMANUAL_PING_BROADCAST


def test_read_encodes_the_emanual_packet():
    assert p2.read(1, 132, 4) == EMANUAL_READ_132_4


def test_write_encodes_the_emanual_packet():
    assert p2.write(1, 116, p2.u32(512)) == EMANUAL_WRITE_116_512


def test_sync_read_encodes_the_emanual_packet():
    assert p2.sync_read(132, 4, [1, 2]) == EMANUAL_SYNC_READ


def test_sync_write_encodes_the_emanual_packet():
    assert p2.sync_write(116, 4, [(1, p2.u32(150)), (2, p2.u32(170))]) == EMANUAL_SYNC_WRITE


def test_reboot_encodes_the_emanual_packet():
    assert p2.reboot(1) == EMANUAL_REBOOT_1


def test_status_packets_encode_the_emanual_examples():
    assert p2.encode_status(1, 0, bytes((0x06, 0x04, 0x26))) == EMANUAL_PING_STATUS
    assert p2.encode_status(1, 0, p2.u32(0xA6)) == EMANUAL_READ_STATUS
    assert p2.encode_status(1, 0) == EMANUAL_REBOOT_STATUS


def test_decode_status_reads_the_emanual_read_reply():
    status = p2.decode_status(EMANUAL_READ_STATUS)
    assert (status.dxl_id, status.error, int.from_bytes(status.params, "little")) == (1, 0, 166)


def test_decode_instruction_reads_the_emanual_sync_write():
    inst = p2.decode_instruction(EMANUAL_SYNC_WRITE)
    address, length, data = p2.sync_write_params(inst.params)
    assert (inst.instruction, address, length) == (p2.SYNC_WRITE, 116, 4)
    assert {k: int.from_bytes(v, "little") for k, v in data.items()} == {1: 150, 2: 170}


def test_decode_rejects_a_bad_crc():
    bad = bytearray(EMANUAL_PING_1)
    bad[-1] ^= 1
    with pytest.raises(p2.PacketError, match="CRC"):
        p2.decode_instruction(bytes(bad))


def test_stuffing_inserts_fd_after_ff_ff_fd_and_len_counts_it():
    packet = p2.encode_instruction(1, p2.WRITE, h("74 00 FF FF FD 00"))
    assert packet == h("FF FF FD 00 01 0A 00 03 74 00 FF FF FD FD 00 21 E7")
    assert p2.decode_instruction(packet).params == h("74 00 FF FF FD 00")


def test_stuffing_agrees_with_the_sdk_unstuffing():
    ph = dynamixel_sdk.PacketHandler(2.0)
    packet = p2.encode_status(3, 0, h("FF FF FD 01 02 FF FF FD"))
    out = bytes(ph.removeStuffing(list(packet)))
    length = int.from_bytes(out[5:7], "little")  # the SDK rewrites LEN; bytes past it are leftovers
    assert out[8 : 7 + length - 2] == h("00 FF FF FD 01 02 FF FF FD")


@given(st.binary(max_size=64))
def test_stuffing_round_trips(body):
    assert p2.unstuff(p2.stuff(body)) == body
    assert b"\xff\xff\xfd" not in p2.stuff(body).replace(b"\xff\xff\xfd\xfd", b"")


def test_find_packet_skips_garbage_before_a_header():
    buf = h("00 13 FF") + EMANUAL_PING_1 + h("FF FF")
    assert p2.find_packet(buf) == (3, 3 + len(EMANUAL_PING_1))


def test_find_packet_waits_for_the_rest_of_a_packet():
    assert p2.find_packet(EMANUAL_SYNC_WRITE[:-3]) is None


def test_fast_sync_status_round_trips_and_ends_with_the_packet_crc():
    blocks = [(1, 0, h("01 02 03 04")), (2, 0x80, h("05 06 07 08")), (3, 0, h("09 0A 0B 0C"))]
    packet = p2.encode_fast_sync_status(blocks)
    assert int.from_bytes(packet[-2:], "little") == p2.crc16(packet[:-2])
    assert len(packet) == 8 + 3 * (4 + 4)
    out = p2.decode_fast_sync_status(packet, 4)
    assert [(s.dxl_id, s.error, s.params) for s in out] == blocks


def test_fast_sync_status_rejects_a_bad_inner_crc():
    packet = bytearray(p2.encode_fast_sync_status([(1, 0, h("01 02")), (2, 0, h("03 04"))]))
    packet[8 + 4] ^= 0xFF  # first block's CRC
    with pytest.raises(p2.PacketError, match="id 1"):
        p2.decode_fast_sync_status(bytes(packet), 2)


def test_bus_time_at_1_mbps_matches_the_hand_count():
    # 6 servos, 21-byte block: sync read 20 + 6*32 = 212 bytes, sync write 14 + 30 = 44 bytes.
    assert bus_time_ms(1_000_000, 6, 21, fast=False) == pytest.approx((20 + 6 * 32 + 44) * 0.01)


def test_fast_sync_read_saves_bus_time():
    assert bus_time_ms(1_000_000, 6, 21, fast=True) < bus_time_ms(1_000_000, 6, 21, fast=False)


def test_bus_time_counts_return_delay_per_servo():
    slow = bus_time_ms(1_000_000, 6, 21, fast=False, return_delay_us=500)
    assert slow - bus_time_ms(1_000_000, 6, 21, fast=False) == pytest.approx(3.0)
