"""ServoBus: Feetech servos over a serial port (pyserial), one locked transaction at a time."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterable, Mapping
from types import TracebackType
from typing import Any

from hexplan._validation import nonneg_int
from hexplan.errors import (
    InvalidInputError,
    ServoFaultError,
    ServoPortError,
    ServoProtocolError,
    ServoTimeoutError,
)
from hexplan.hw.control_table import ServoSeries
from hexplan.hw.control_table import series as get_series
from hexplan.hw.protocol import (
    BROADCAST_ID,
    Instruction,
    Packet,
    PacketParser,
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

__all__ = ["BAUD_RATE", "ServoBus"]

BAUD_RATE = 1_000_000  # [bit/s] the STS factory default
REPLY_SPACING = 0.002  # [s] allowance per further reply of a SYNC_READ


class ServoBus:
    """A bus of Feetech servos.

    Args:
        port: A device path (``/dev/ttyUSB0``) or any pyserial URL (``loop://``, ``socket://``).
        baudrate: [bit/s].
        series: ``"sts"`` (little-endian, e.g. STS3215) or ``"scs"`` (big-endian, e.g. SCS15).
        timeout: How long a servo may take to answer [s].
        retries: Extra attempts after a timeout or a corrupted reply.
        echo: Set for one-wire adapters that echo what they send: the echo is read and dropped.
        serial: An already open serial-like object (tests); ``port`` is then only a label.

    Every transaction clears stale input, sends, and reads replies against a monotonic
    deadline, under a lock so two threads cannot interleave packets.
    """

    def __init__(
        self,
        port: str,
        baudrate: int = BAUD_RATE,
        series: str = "sts",
        timeout: float = 0.02,
        *,
        retries: int = 2,
        echo: bool = False,
        serial: Any = None,
    ) -> None:
        self.series: ServoSeries = get_series(series)
        if not 0 < timeout < math.inf:
            raise InvalidInputError(f"timeout must be > 0 s and finite, got {timeout}")
        self.port = port
        self.timeout = float(timeout)
        self.retries = nonneg_int("retries", retries)
        self.echo = echo
        self._lock = threading.RLock()
        self._parser = PacketParser()
        self.stats = {"transactions": 0, "timeouts": 0, "retries": 0, "bad_replies": 0}
        if serial is not None:
            self._ser = serial
        else:
            try:
                import serial as pyserial
            except ImportError as e:  # pragma: no cover - pyserial is a dependency
                raise ServoPortError("hexplan.hw needs pyserial: pip install pyserial") from e
            try:
                self._ser = pyserial.serial_for_url(
                    port, baudrate=baudrate, timeout=0, write_timeout=1.0
                )
            except (pyserial.SerialException, ValueError, OSError) as e:
                raise ServoPortError(f"cannot open servo port {port!r}: {e}") from e

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        with self._lock:
            try:
                self._ser.close()
            except OSError:  # pragma: no cover - closing a dead port
                pass

    def __enter__(self) -> ServoBus:
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # ------------------------------------------------------------------ transactions
    def _send(self, packet: bytes) -> None:
        try:
            self._ser.reset_input_buffer()
            self._parser.clear()
            self._ser.write(packet)
            self._ser.flush()
            if self.echo:
                self._read_exactly(len(packet), time.monotonic() + self.timeout)
        except OSError as e:
            raise ServoPortError(f"servo port {self.port!r} failed: {e}") from e

    def _read_exactly(self, n: int, deadline: float) -> bytes:
        out = bytearray()
        while len(out) < n and time.monotonic() < deadline:
            self._ser.timeout = max(deadline - time.monotonic(), 0.0)
            out += self._ser.read(n - len(out))
        return bytes(out)

    def _receive(self, ids: list[int], deadline: float) -> dict[int, Packet]:
        """Status packets from ``ids`` (in any order) until all are in or the deadline passes."""
        got: dict[int, Packet] = {}
        stray: list[Packet] = []
        bad_before = self._parser.bad_checksums
        while len(got) < len(ids):
            left = deadline - time.monotonic()
            if left <= 0:
                break
            try:
                self._ser.timeout = left
                chunk = self._ser.read(max(1, getattr(self._ser, "in_waiting", 0) or 1))
            except OSError as e:
                raise ServoPortError(f"servo port {self.port!r} failed: {e}") from e
            for pkt in self._parser.feed(chunk):
                if pkt.servo_id in ids and pkt.servo_id not in got:
                    got[pkt.servo_id] = pkt
                else:
                    stray.append(pkt)
        if len(got) < len(ids) and self._parser.bad_checksums > bad_before:
            self.stats["bad_replies"] += 1
            raise ServoProtocolError(
                f"corrupted reply (bad checksum) while waiting for servos {sorted(set(ids) - set(got))}"
            )
        if len(got) < len(ids) and stray:
            self.stats["bad_replies"] += 1
            raise ServoProtocolError(
                f"expected replies from {sorted(set(ids) - set(got))}, got packets from "
                f"{sorted({p.servo_id for p in stray})}"
            )
        return got

    def transaction(
        self, packet: bytes, reply_ids: list[int], *, timeout: float | None = None
    ) -> dict[int, Packet]:
        """Send ``packet`` and return the status packets of ``reply_ids``.

        Retries up to ``retries`` times; raises ServoTimeoutError naming the first silent servo,
        or ServoProtocolError after repeated garbage. Error bits are not checked here.
        """
        wait = self.timeout if timeout is None else timeout
        last: Exception | None = None
        with self._lock:
            for attempt in range(self.retries + 1):
                self.stats["transactions"] += 1
                if attempt:
                    self.stats["retries"] += 1
                self._send(packet)
                if not reply_ids:
                    return {}
                # replies to a SYNC_READ come back to back (≈ 0.1 ms each at 1 Mbps)
                deadline = time.monotonic() + wait + REPLY_SPACING * (len(reply_ids) - 1)
                try:
                    got = self._receive(reply_ids, deadline)
                except ServoProtocolError as e:
                    last = e
                    continue
                if len(got) == len(reply_ids):
                    return got
                self.stats["timeouts"] += 1
                missing = [i for i in reply_ids if i not in got]
                last = ServoTimeoutError(missing[0], wait)
        assert last is not None
        raise last

    @staticmethod
    def _check(pkt: Packet) -> Packet:
        if pkt.error:
            raise ServoFaultError(pkt.servo_id, pkt.error, pkt.faults)
        return pkt

    # ------------------------------------------------------------------ instructions
    def ping(self, servo_id: int) -> bool:
        """Whether ``servo_id`` answers (error bits in its answer raise ServoFaultError)."""
        try:
            self._check(self.transaction(ping_packet(servo_id), [servo_id])[servo_id])
        except ServoTimeoutError:
            return False
        return True

    def scan(self, ids: Iterable[int] = range(0, 254), timeout: float = 0.005) -> list[int]:
        """The ids that answer a ping (faulty servos included), with a short timeout each."""
        found = []
        for sid in ids:
            try:
                self.transaction(ping_packet(sid), [sid], timeout=timeout)
                found.append(sid)
            except (ServoTimeoutError, ServoProtocolError):
                continue
        return found

    def read(self, servo_id: int, address: int, length: int) -> bytes:
        """``length`` bytes of the control table from ``address``."""
        pkt = self._check(
            self.transaction(read_packet(servo_id, address, length), [servo_id])[servo_id]
        )
        if len(pkt.params) != length:
            raise ServoProtocolError(
                f"servo {servo_id} sent {len(pkt.params)} bytes, {length} asked"
            )
        return pkt.params

    def write(self, servo_id: int, address: int, data: bytes) -> None:
        """Write bytes at ``address``; a broadcast (0xFE) write gets no reply."""
        packet = write_packet(servo_id, address, data)
        if servo_id == BROADCAST_ID:
            self.transaction(packet, [])
        else:
            self._check(self.transaction(packet, [servo_id])[servo_id])

    def sync_write(self, address: int, data_length: int, data: Mapping[int, bytes]) -> None:
        """One SYNC_WRITE packet; servos do not answer it."""
        self.transaction(sync_write_packet(address, data_length, data), [])

    def sync_read(self, address: int, data_length: int, ids: Iterable[int]) -> dict[int, bytes]:
        """One SYNC_READ packet (STS only): each servo answers in turn."""
        if self.series.name != "sts":
            raise InvalidInputError(
                f"SYNC_READ is an STS instruction; this bus drives {self.series.name} servos"
            )
        id_list = list(ids)
        got = self.transaction(sync_read_packet(address, data_length, id_list), id_list)
        out = {}
        for sid in id_list:
            pkt = self._check(got[sid])
            if len(pkt.params) != data_length:
                raise ServoProtocolError(
                    f"servo {sid} sent {len(pkt.params)} bytes, {data_length} asked"
                )
            out[sid] = pkt.params
        return out

    # ------------------------------------------------------------------ registers
    def _encode(self, name: str, value: int) -> tuple[int, bytes]:
        reg = self.series.register(name)
        raw = to_sign_magnitude(value, reg.sign_bit) if reg.sign_bit is not None else value
        data = encode_u16(raw, self.series.order) if reg.size == 2 else bytes((raw & 0xFF,))
        if reg.size == 1 and not 0 <= raw <= 0xFF:
            raise InvalidInputError(f"register {name!r} takes one byte (0..255), got {value}")
        return reg.address, data

    def _decode(self, name: str, data: bytes) -> int:
        reg = self.series.register(name)
        raw = decode_u16(data, self.series.order) if reg.size == 2 else data[0]
        return from_sign_magnitude(raw, reg.sign_bit) if reg.sign_bit is not None else raw

    def read_register(self, servo_id: int, name: str) -> int:
        reg = self.series.register(name)
        return self._decode(name, self.read(servo_id, reg.address, reg.size))

    def write_register(self, servo_id: int, name: str, value: int) -> None:
        reg = self.series.register(name)
        if not reg.writable:
            raise InvalidInputError(f"register {name!r} is read-only")
        address, data = self._encode(name, value)
        self.write(servo_id, address, data)

    def read_position(self, servo_id: int) -> int:
        """Present position [ticks]."""
        return self.read_register(servo_id, "present_position")

    def write_position(self, servo_id: int, ticks: int) -> None:
        """Goal position [ticks], one servo."""
        self._check_ticks(servo_id, ticks)
        self.write_register(servo_id, "goal_position", ticks)

    def _check_ticks(self, servo_id: int, ticks: int) -> None:
        if not 0 <= int(ticks) <= self.series.max_position:
            raise InvalidInputError(
                f"goal for servo {servo_id} is {ticks} ticks; {self.series.name} servos take "
                f"0..{self.series.max_position}"
            )

    def sync_write_positions(self, goals: Mapping[int, int]) -> None:
        """Goal positions [ticks] for many servos in one SYNC_WRITE packet."""
        reg = self.series.register("goal_position")
        data = {}
        for sid, ticks in goals.items():
            self._check_ticks(sid, ticks)
            data[sid] = self._encode("goal_position", int(ticks))[1]
        self.sync_write(reg.address, reg.size, data)

    def sync_read_positions(self, ids: Iterable[int]) -> dict[int, int]:
        """Present positions [ticks]: one SYNC_READ on STS, one READ per servo on SCS."""
        reg = self.series.register("present_position")
        id_list = list(ids)
        if self.series.name == "sts":
            raw = self.sync_read(reg.address, reg.size, id_list)
            return {sid: self._decode("present_position", raw[sid]) for sid in id_list}
        return {sid: self.read_position(sid) for sid in id_list}

    def torque(self, servo_id: int, on: bool) -> None:
        """Torque on or off; ``servo_id`` may be 0xFE (broadcast, no reply)."""
        address, data = self._encode("torque_enable", 1 if on else 0)
        self.write(servo_id, address, data)

    def reg_write(self, servo_id: int, address: int, data: bytes) -> None:
        """REG_WRITE: stage ``data`` at ``address``; it takes effect on :meth:`action`."""
        packet = encode_packet(
            servo_id, Instruction.REG_WRITE, bytes((address & 0xFF,)) + bytes(data)
        )
        if servo_id == BROADCAST_ID:
            self.transaction(packet, [])
        else:
            self._check(self.transaction(packet, [servo_id])[servo_id])

    def action(self) -> None:
        """Broadcast ACTION: run every servo's REG_WRITE."""
        self.transaction(encode_packet(BROADCAST_ID, Instruction.ACTION), [])
