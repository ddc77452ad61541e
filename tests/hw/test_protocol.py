"""The Feetech codec: golden bytes from the documentation, round trips, a parser fed garbage."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexplan.errors import InvalidInputError, ServoProtocolError
from hexplan.hw.protocol import (
    BoardAngleCodec,
    ByteOrder,
    Instruction,
    Packet,
    PacketParser,
    StatusError,
    checksum,
    decode_u16,
    encode_packet,
    encode_u16,
    from_sign_magnitude,
    ping_packet,
    read_packet,
    sync_read_packet,
    sync_write_packet,
    to_sign_magnitude,
    write_packet,
)


def test_golden_vectors_from_feetech_documentation() -> None:
    assert ping_packet(1) == bytes.fromhex("FF FF 01 02 01 FB")
    assert Packet(1, 0, b"").encode() == bytes.fromhex("FF FF 01 02 00 FC")  # its reply
    assert write_packet(1, 0x28, [1]) == bytes.fromhex("FF FF 01 04 03 28 01 CE")  # torque on
    assert read_packet(1, 0x38, 2) == bytes.fromhex("FF FF 01 04 02 38 02 BE")  # present position
    assert checksum(bytes.fromhex("01 02 01")) == 0xFB


def test_sync_write_and_sync_read_layout() -> None:
    pkt = sync_write_packet(42, 2, {1: b"\x00\x08", 2: b"\xff\x07"})
    assert pkt[:5] == bytes.fromhex("FF FF FE 0A 83")
    assert pkt[5:13] == bytes.fromhex("2A 02 01 00 08 02 FF 07")
    assert pkt[-1] == checksum(pkt[2:-1])
    assert sync_read_packet(56, 2, [1, 2, 3]) == encode_packet(0xFE, 0x82, [56, 2, 1, 2, 3])
    with pytest.raises(InvalidInputError, match="servo 2: 1 bytes given, 2 expected"):
        sync_write_packet(42, 2, {1: b"\x00\x08", 2: b"\x07"})


def test_factory_reset_is_never_sent_by_mistake() -> None:
    assert Instruction.RESET == 0x06
    with pytest.raises(InvalidInputError, match="refusing to encode RESET"):
        encode_packet(1, Instruction.RESET)
    assert encode_packet(1, Instruction.RESET, allow_reset=True)[4] == 0x06


def test_bad_ids_and_values() -> None:
    with pytest.raises(InvalidInputError, match=r"servo id must be 0\.\.253"):
        ping_packet(254 + 2)
    with pytest.raises(InvalidInputError, match=r"servo id must be 0\.\.253, got 254"):
        read_packet(0xFE, 56, 2)  # a broadcast read would make every servo answer at once
    with pytest.raises(InvalidInputError, match="16-bit"):
        encode_u16(70000, ByteOrder.LITTLE)


def test_status_bits_decode() -> None:
    assert StatusError.names(0x01) == ("voltage",)
    assert StatusError.names(0x24) == ("overheat", "overload")
    assert StatusError.names(0x2F) == ("voltage", "sensor", "overheat", "overcurrent", "overload")
    assert StatusError.names(0x10) == ("bit4",)
    assert Packet(3, 0x08, b"").faults == ("overcurrent",)


def test_byte_order_per_series() -> None:
    assert encode_u16(0x0800, ByteOrder.LITTLE) == b"\x00\x08"  # STS
    assert encode_u16(0x0800, ByteOrder.BIG) == b"\x08\x00"  # SCS
    with pytest.raises(ServoProtocolError, match="needs 2 bytes"):
        decode_u16(b"\x01", ByteOrder.BIG)


@given(st.integers(-(2**15) + 1, 2**15 - 1))
def test_sign_magnitude_bit_15_round_trip(v: int) -> None:
    raw = to_sign_magnitude(v, 15)
    assert 0 <= raw <= 0xFFFF
    assert from_sign_magnitude(raw, 15) == v
    assert (raw >> 15) == (1 if v < 0 else 0)


@given(st.integers(-2047, 2047))
def test_sign_magnitude_bit_11_round_trip(v: int) -> None:  # the STS position offset
    assert from_sign_magnitude(to_sign_magnitude(v, 11), 11) == v


@given(st.integers(0, 253), st.integers(0, 255).filter(lambda c: c != 6), st.binary(max_size=60))
def test_packets_round_trip_through_the_parser(sid: int, instr: int, params: bytes) -> None:
    wire = encode_packet(sid, instr, params)
    assert wire[3] == len(params) + 2
    out = PacketParser().feed(wire)
    assert out == [Packet(sid, instr, params)]


@given(st.integers(0, (1 << 16) - 1), st.sampled_from(list(ByteOrder)))
def test_u16_round_trip(v: int, order: ByteOrder) -> None:
    assert decode_u16(encode_u16(v, order), order) == v


@settings(max_examples=300)
@given(
    st.lists(
        st.one_of(
            st.binary(min_size=0, max_size=12),
            st.tuples(st.integers(0, 253), st.binary(max_size=8)),
        ),
        max_size=12,
    ),
    st.integers(1, 7),
)
def test_parser_fed_garbage_never_crashes_nor_invents_packets(parts: list, chunk: int) -> None:  # type: ignore[type-arg]
    stream = bytearray()
    sent = []
    for p in parts:
        if isinstance(p, tuple):
            pkt = Packet(p[0], 0, p[1])
            sent.append(pkt)
            stream += pkt.encode()
        else:
            stream += p
    parser = PacketParser()
    got = []
    for k in range(0, len(stream), chunk):  # arbitrary chunking
        got += parser.feed(bytes(stream[k : k + chunk]))
    for pkt in got:
        # every packet returned is a frame with a valid checksum present in the stream
        assert pkt.encode() in bytes(stream)


def test_parser_resynchronizes_after_corruption() -> None:
    good = Packet(5, 0, b"\x10\x20").encode()
    bad = bytearray(good)
    bad[-1] ^= 0xFF
    parser = PacketParser()
    out = parser.feed(b"\x00\xff\x13" + bytes(bad) + b"\xff" + good + b"\xff\xff")
    assert out == [Packet(5, 0, b"\x10\x20")]
    assert parser.bad_checksums == 1 and parser.dropped > 0
    assert parser.feed(good[:3]) == [] and parser.feed(good[3:]) == [Packet(5, 0, b"\x10\x20")]


def test_board_angle_codec_of_the_paper() -> None:
    codec = BoardAngleCodec()  # 0..2047 one way, 2048..4095 the other, big-endian bytes
    assert codec.encode(0.0) == b"\x00\x00"
    assert codec.encode(math.pi) == (2047).to_bytes(2, "big")
    assert codec.encode(-math.pi) == (4095).to_bytes(2, "big")
    assert codec.encode(-math.pi / 2) == (2048 + 1024).to_bytes(2, "big")
    little = BoardAngleCodec(order=ByteOrder.LITTLE)
    assert little.encode(math.pi) == (2047).to_bytes(2, "little")
    with pytest.raises(InvalidInputError, match="within ±"):
        codec.encode(4.0)
    with pytest.raises(InvalidInputError, match="finite"):
        codec.encode(float("nan"))


@given(st.floats(-math.pi, math.pi))
def test_board_angle_round_trip(a: float) -> None:
    codec = BoardAngleCodec()
    assert abs(codec.decode(codec.encode(a)) - a) <= math.pi / 2047 / 2 + 1e-12
