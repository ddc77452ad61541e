"""The Feetech SCS/STS serial protocol as a pure codec: packets, status bytes, a streaming parser.

Instruction packet: ``FF FF ID LEN INSTR PARAMS… CHK`` with ``LEN = len(PARAMS) + 2`` and
``CHK = ~(ID + LEN + INSTR + ΣPARAMS) & 0xFF``. A status packet has the same frame with the
servo's error byte in place of the instruction. No I/O here: the bus and the emulator share it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from enum import IntEnum, IntFlag

from hexplan.errors import InvalidInputError, ServoProtocolError

__all__ = [
    "BROADCAST_ID",
    "BoardAngleCodec",
    "ByteOrder",
    "Instruction",
    "Packet",
    "PacketParser",
    "StatusError",
    "checksum",
    "decode_u16",
    "encode_packet",
    "encode_u16",
    "from_sign_magnitude",
    "ping_packet",
    "read_packet",
    "sync_read_packet",
    "sync_write_packet",
    "to_sign_magnitude",
    "write_packet",
]

HEADER = b"\xff\xff"
BROADCAST_ID = 0xFE  # every servo obeys, none answers
MAX_ID = 0xFD  # 253


class Instruction(IntEnum):
    """Instruction bytes. RESET (factory restore) is named so it is never sent by mistake: no
    helper here builds it, and :func:`encode_packet` refuses it unless asked explicitly."""

    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    RESET = 0x06  # factory restore: erases ID, calibration and limits
    RECOVERY = 0x08
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83


class StatusError(IntFlag):
    """Bits of a status packet's error byte."""

    VOLTAGE = 0x01  # input voltage out of range
    SENSOR = 0x02  # angle (magnetic encoder) sensor
    OVERHEAT = 0x04
    OVERCURRENT = 0x08
    OVERLOAD = 0x20

    @classmethod
    def names(cls, value: int) -> tuple[str, ...]:
        """The names of the set bits, lower case, with unknown bits as ``bit<N>``."""
        out = [flag.name.lower() for flag in cls if value & flag and flag.name]
        known = sum(int(f) for f in cls)
        out += [f"bit{b}" for b in range(8) if value & (1 << b) and not known & (1 << b)]
        return tuple(out)


class ByteOrder(IntEnum):
    """How a servo series stores 2-byte values: STS little-endian, SCS big-endian."""

    LITTLE = 0
    BIG = 1


def checksum(body: bytes | bytearray | Sequence[int]) -> int:
    """``~(ID + LEN + INSTR/ERR + ΣPARAMS) & 0xFF`` of the bytes after the header."""
    return ~sum(body) & 0xFF


def _check_id(servo_id: int, *, broadcast: bool = True) -> None:
    if not (0 <= servo_id <= MAX_ID or (broadcast and servo_id == BROADCAST_ID)):
        raise InvalidInputError(
            f"servo id must be 0..{MAX_ID}"
            + (" or 0xFE (broadcast)" if broadcast else "")
            + f", got {servo_id}"
        )


def encode_packet(
    servo_id: int,
    instruction: int,
    params: bytes | Sequence[int] = b"",
    *,
    allow_reset: bool = False,
) -> bytes:
    """One instruction (or, for the emulator, status) packet."""
    _check_id(servo_id)
    if instruction == Instruction.RESET and not allow_reset:
        raise InvalidInputError("refusing to encode RESET (factory restore); pass allow_reset=True")
    p = bytes(params)
    if len(p) > 250:
        raise InvalidInputError(f"packet parameters must be at most 250 bytes, got {len(p)}")
    body = bytes((servo_id, len(p) + 2, instruction & 0xFF)) + p
    return HEADER + body + bytes((checksum(body),))


def encode_u16(value: int, order: ByteOrder) -> bytes:
    """A 16-bit register value as two bytes in the series' byte order."""
    if not 0 <= value <= 0xFFFF:
        raise InvalidInputError(f"a 16-bit register value must be 0..65535, got {value}")
    return value.to_bytes(2, "little" if order == ByteOrder.LITTLE else "big")


def decode_u16(data: bytes | Sequence[int], order: ByteOrder) -> int:
    """Two bytes in the series' byte order as a 16-bit value."""
    if len(data) != 2:
        raise ServoProtocolError(f"a 16-bit value needs 2 bytes, got {len(data)}")
    return int.from_bytes(bytes(data), "little" if order == ByteOrder.LITTLE else "big")


def to_sign_magnitude(value: int, sign_bit: int) -> int:
    """A signed integer as magnitude with a direction bit (bit 15 for STS position and speed,
    bit 11 for the position offset)."""
    limit = 1 << sign_bit
    if not -limit < value < limit:
        raise InvalidInputError(
            f"|{value}| must be below 2**{sign_bit} for a sign bit at {sign_bit}"
        )
    return (abs(value) | limit) if value < 0 else value


def from_sign_magnitude(raw: int, sign_bit: int) -> int:
    """Inverse of :func:`to_sign_magnitude`."""
    limit = 1 << sign_bit
    mag = raw & (limit - 1)
    return -mag if raw & limit else mag


def ping_packet(servo_id: int) -> bytes:
    return encode_packet(servo_id, Instruction.PING)


def read_packet(servo_id: int, address: int, length: int) -> bytes:
    _check_id(servo_id, broadcast=False)
    return encode_packet(servo_id, Instruction.READ, (address & 0xFF, length & 0xFF))


def write_packet(servo_id: int, address: int, data: bytes | Sequence[int]) -> bytes:
    return encode_packet(servo_id, Instruction.WRITE, bytes((address & 0xFF,)) + bytes(data))


def sync_write_packet(address: int, data_length: int, data: Mapping[int, bytes]) -> bytes:
    """One SYNC_WRITE packet: ``data_length`` bytes at ``address`` for each servo id."""
    params = bytearray((address & 0xFF, data_length & 0xFF))
    for sid, payload in data.items():
        _check_id(sid, broadcast=False)
        if len(payload) != data_length:
            raise InvalidInputError(
                f"servo {sid}: {len(payload)} bytes given, {data_length} expected"
            )
        params.append(sid)
        params += payload
    return encode_packet(BROADCAST_ID, Instruction.SYNC_WRITE, params)


def sync_read_packet(address: int, data_length: int, ids: Iterable[int]) -> bytes:
    """One SYNC_READ packet (STS): each listed servo answers in turn with its own status packet."""
    id_list = list(ids)
    for sid in id_list:
        _check_id(sid, broadcast=False)
    return encode_packet(
        BROADCAST_ID, Instruction.SYNC_READ, bytes((address, data_length, *id_list))
    )


@dataclass(frozen=True, slots=True)
class Packet:
    """A parsed packet: for a status packet ``code`` is the error byte, else the instruction."""

    servo_id: int
    code: int
    params: bytes

    @property
    def error(self) -> int:
        return self.code

    @property
    def faults(self) -> tuple[str, ...]:
        return StatusError.names(self.code)

    def encode(self) -> bytes:
        body = bytes((self.servo_id, len(self.params) + 2, self.code)) + self.params
        return HEADER + body + bytes((checksum(body),))


class PacketParser:
    """A streaming parser: feed any chunks of bytes, get whole packets back.

    Garbage before a header is skipped; a frame with a bad checksum or an impossible length is
    dropped and the parser resynchronizes one byte further on. It never returns a packet whose
    checksum does not match. ``dropped`` counts bytes thrown away, ``bad_checksums`` frames.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.dropped = 0
        self.bad_checksums = 0

    def feed(self, data: bytes | bytearray) -> list[Packet]:
        self._buf += data
        return list(self._drain())

    def _drain(self) -> Iterator[Packet]:
        buf = self._buf
        while True:
            start = buf.find(HEADER)
            if start < 0:
                # keep a trailing 0xFF: it may begin the next header
                keep = 1 if buf[-1:] == b"\xff" else 0
                self.dropped += len(buf) - keep
                del buf[: len(buf) - keep]
                return
            if start:
                self.dropped += start
                del buf[:start]
            # FF FF FF … : the header is the last two of the run
            while len(buf) >= 3 and buf[2] == 0xFF:
                self.dropped += 1
                del buf[0]
            if len(buf) < 4:
                return
            sid, length = buf[2], buf[3]
            if length < 2 or sid == 0xFF:
                self.dropped += 1
                del buf[0]
                continue
            end = 4 + length
            if len(buf) < end:
                return
            body = bytes(buf[2 : end - 1])
            if checksum(body) != buf[end - 1]:
                self.bad_checksums += 1
                self.dropped += 1
                del buf[0]
                continue
            del buf[:end]
            yield Packet(body[0], body[2], body[3:])

    def clear(self) -> None:
        self.dropped += len(self._buf)
        self._buf.clear()

    @property
    def pending(self) -> int:
        return len(self._buf)


@dataclass(frozen=True, slots=True)
class BoardAngleCodec:
    """The paper's control-board angle format (§3.2): 0–2047 is 0°…180° one way, 2048–4095 is
    0°…180° the other way (bit 11 is the direction), sent as a 16-bit value in two bytes.

    Attributes:
        order: Byte order of the two bytes.
        span: The angle that ``full_scale`` counts reach [rad] (the paper: 180°).
        full_scale: Counts for ``span`` (the paper: 2047).
    """

    order: ByteOrder = ByteOrder.BIG
    span: float = math.pi
    full_scale: int = 2047

    def encode(self, angle: float) -> bytes:
        """A signed angle [rad] within ±span as two bytes."""
        if not math.isfinite(angle) or abs(angle) > self.span + 1e-12:
            raise InvalidInputError(
                f"board angle must be finite and within ±{self.span} rad, got {angle}"
            )
        counts = min(round(abs(angle) / self.span * self.full_scale), self.full_scale)
        value = counts + (2048 if angle < 0 and counts else 0)
        return encode_u16(value, self.order)

    def decode(self, data: bytes | Sequence[int]) -> float:
        """Two bytes → signed angle [rad]."""
        value = decode_u16(data, self.order)
        if value > 4095:
            raise ServoProtocolError(f"board angle value {value} is above 4095")
        sign = -1.0 if value >= 2048 else 1.0
        return sign * (value & 0x7FF) / self.full_scale * self.span
