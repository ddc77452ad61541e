"""An in-process bus of fake Feetech servos that answers real packets byte for byte, on a pty.

``with ServoBusEmulator(ids=range(1, 19)) as emu: ServoBus(emu.port)`` — any serial client
(the vendor's SDK too) opens ``emu.port`` like a USB adapter. Each servo has a control table;
its present position moves toward the goal at a realistic speed; faults can be injected per
servo: no reply, a corrupted checksum, error bits, a late reply, garbage bytes.

A broadcast and a SYNC_WRITE get no reply, so the host returns before the servos have read
them: a test that then reads the servos (``emu.torque_enabled()``, ``emu.servos``) calls
``emu.settle()`` first, which waits until every byte on the line has been handled.
"""

from __future__ import annotations

import os
import select
import threading
import time
import tty
from collections.abc import Iterable
from dataclasses import dataclass, field
from types import TracebackType

from hexplan.errors import InvalidInputError
from hexplan.hw.control_table import ServoSeries
from hexplan.hw.control_table import series as get_series
from hexplan.hw.protocol import (
    BROADCAST_ID,
    Instruction,
    Packet,
    PacketParser,
    decode_u16,
    encode_u16,
    from_sign_magnitude,
)

__all__ = ["EmulatedServo", "Faults", "ServoBusEmulator"]

DEFAULT_SPEED = 3000.0  # [ticks/s] an STS3215 at 12 V: about 0.13 s per 60°


@dataclass
class Faults:
    """Faults injected into one servo's replies (all off by default).

    Attributes:
        no_reply: Never answer.
        corrupt_checksum: Answer with a wrong checksum.
        error_bits: Set these bits in the status byte.
        delay_s: Answer this late [s].
        garbage: Bytes sent before each reply.
        drop_next: Ignore this many more packets, then recover (transient faults).
    """

    no_reply: bool = False
    corrupt_checksum: bool = False
    error_bits: int = 0
    delay_s: float = 0.0
    garbage: bytes = b""
    drop_next: int = 0


@dataclass
class EmulatedServo:
    """One servo: a 256-byte control table and a motor that moves toward its goal."""

    servo_id: int
    series: ServoSeries
    speed: float = DEFAULT_SPEED  # [ticks/s] when goal_speed is 0
    table: bytearray = field(default_factory=lambda: bytearray(256))
    position: float = 2048.0  # [ticks]
    last_update: float = field(default_factory=time.monotonic)
    faults: Faults = field(default_factory=Faults)
    pending: tuple[int, bytes] | None = None  # a REG_WRITE waiting for ACTION

    def __post_init__(self) -> None:
        s = self.series
        self.position = float(s.max_position + 1) / 2
        self._put("model_number", s.model_number)
        self._put("id", self.servo_id)
        self._put("min_position_limit", 0)
        self._put("max_position_limit", s.max_position)
        self._put("max_temperature_limit", 70)
        self._put("goal_position", int(self.position))
        self._put("present_position", int(self.position))
        self._put("present_voltage", 120)  # [0.1 V]
        self._put("present_temperature", 30)  # [°C]
        self._put("lock", 1)

    def _reg(self, name: str) -> tuple[int, int]:
        r = self.series.register(name)
        return r.address, r.size

    def _put(self, name: str, value: int) -> None:
        a, n = self._reg(name)
        self.table[a : a + n] = (
            encode_u16(value, self.series.order) if n == 2 else bytes((value & 0xFF,))
        )

    def _get(self, name: str) -> int:
        a, n = self._reg(name)
        raw = decode_u16(self.table[a : a + 2], self.series.order) if n == 2 else self.table[a]
        sb = self.series.register(name).sign_bit
        return from_sign_magnitude(raw, sb) if sb is not None else raw

    def update(self, now: float | None = None) -> None:
        """Move toward the goal (when torque is on) and refresh the present registers."""
        now = time.monotonic() if now is None else now
        dt = max(now - self.last_update, 0.0)
        self.last_update = now
        moving = 0
        if self._get("torque_enable"):
            goal = float(self._get("goal_position"))
            speed = float(self._get("goal_speed")) or self.speed
            err = goal - self.position
            step = min(abs(err), speed * dt)
            self.position += step if err > 0 else -step
            moving = int(abs(goal - self.position) > 0.5)
            velocity = (step / dt if dt > 0 else 0.0) * (1 if err > 0 else -1)
        else:
            velocity = 0.0
            # torque off: the goal follows the shaft, so enabling torque holds it there
            self._put("goal_position", round(self.position))
        self._put("present_position", round(self.position) if self.position >= 0 else 0)
        if self.series.register("present_speed").sign_bit is not None:
            v = round(velocity)
            self._put("present_speed", (abs(v) | 0x8000) if v < 0 else v)
        self._put("moving", moving)

    def write(self, address: int, data: bytes) -> bool:
        """Write bytes; EEPROM registers need the lock register at 0. False if refused."""
        for reg in self.series.registers.values():
            lo, hi = reg.address, reg.address + reg.size
            if lo < address + len(data) and address < hi:
                if not reg.writable or (reg.eeprom and self._get("lock")):
                    return False
        self.table[address : address + len(data)] = data
        return True


class ServoBusEmulator:
    """Fake servos on a pseudo-terminal; a context manager whose ``port`` is the pty path.

    Args:
        ids: Servo ids on the bus.
        series: ``"sts"`` (default: STS3215, model 777) or ``"scs"``.
        speed: No-load speed [ticks/s].

    Attributes:
        received: Every well-formed packet that reached the bus, in order.
        servos: id → :class:`EmulatedServo`.
    """

    def __init__(
        self,
        ids: Iterable[int] = range(1, 19),
        series: str = "sts",
        *,
        speed: float = DEFAULT_SPEED,
    ):
        self.series = get_series(series)
        self.servos = {int(i): EmulatedServo(int(i), self.series, speed) for i in ids}
        if not self.servos:
            raise InvalidInputError("ServoBusEmulator needs at least one servo id")
        self.received: list[Packet] = []
        self.parser = PacketParser()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._busy = False  # the bus thread holds bytes it has read and not yet handled
        self._master = -1
        self._slave = -1
        self.port = ""

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> ServoBusEmulator:
        self.start()
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()

    def start(self) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        tty.setraw(self._master)
        self.port = os.ttyname(self._slave)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="servo-emulator", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        for fd in (self._master, self._slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:  # pragma: no cover
                    pass
        self._master = self._slave = -1

    def faults(self, servo_id: int) -> Faults:
        """The fault settings of one servo (mutable)."""
        return self.servos[servo_id].faults

    def inject(self, servo_id: int, **faults: object) -> None:
        """Set faults of one servo, e.g. ``inject(3, no_reply=True)``."""
        f = self.faults(servo_id)
        for k, v in faults.items():
            if not hasattr(f, k):
                raise InvalidInputError(f"unknown fault {k!r}; known: {sorted(vars(Faults()))}")
            setattr(f, k, v)

    def clear_faults(self) -> None:
        for s in self.servos.values():
            s.faults = Faults()

    def send_raw(self, data: bytes) -> None:
        """Write bytes onto the line as if a servo had sent them (tests: noise, stale data)."""
        os.write(self._master, data)

    def wait_for(
        self, count: int, instruction: int | None = None, timeout: float = 1.0
    ) -> list[Packet]:
        """Wait until ``count`` packets (of ``instruction``) have arrived and been handled; an
        instruction without a reply (SYNC_WRITE, broadcasts) returns before the bus sees it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:  # (a packet is recorded before it is handled, in a busy spell)
                got = self._recorded(instruction)
                busy = self._busy
            if len(got) >= count and not busy:
                return got
            time.sleep(0.001)
        return self.packets(instruction)

    def settle(self, timeout: float = 1.0) -> bool:
        """Wait until every byte written to the line has been read and handled (a broadcast
        or SYNC_WRITE gets no reply, so the host returns before the servos see it); False if
        the line was still busy after ``timeout`` [s]."""
        deadline = time.monotonic() + timeout
        while True:
            with self._lock:
                busy = self._busy
            if not busy and self._master >= 0:
                pending, _, _ = select.select([self._master], [], [], 0)
                if not pending:
                    return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.001)

    def torque_enabled(self) -> dict[int, bool]:
        """id → whether the servo's torque is on, as last written."""
        return {sid: bool(s._get("torque_enable")) for sid, s in self.servos.items()}

    def packets(self, instruction: int | None = None) -> list[Packet]:
        """Received packets, optionally only those of one instruction."""
        with self._lock:
            return self._recorded(instruction)

    def _recorded(self, instruction: int | None) -> list[Packet]:
        """:meth:`packets`, the lock held."""
        return [p for p in self.received if instruction is None or p.code == instruction]

    # ------------------------------------------------------------------ the bus
    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._master], [], [], 0.01)
            except (OSError, ValueError):
                return
            if not ready:
                continue
            with self._lock:
                self._busy = True
            try:
                data = os.read(self._master, 4096)
            except OSError:
                return
            for pkt in self.parser.feed(data):
                with self._lock:  # recorded before its reply goes out: a host that has the
                    self.received.append(pkt)  # reply finds the packet among packets()
                self._handle(pkt)
            with self._lock:
                self._busy = False

    def _reply(self, servo: EmulatedServo, params: bytes = b"") -> None:
        f = servo.faults
        if f.no_reply:
            return
        frame = bytearray(Packet(servo.servo_id, f.error_bits & 0xFF, bytes(params)).encode())
        if f.corrupt_checksum:
            frame[-1] ^= 0x5A
        if f.delay_s:
            time.sleep(f.delay_s)
        os.write(self._master, bytes(f.garbage) + bytes(frame))

    def _handle(self, pkt: Packet) -> None:
        now = time.monotonic()
        targets = (
            list(self.servos.values())
            if pkt.servo_id == BROADCAST_ID
            else ([self.servos[pkt.servo_id]] if pkt.servo_id in self.servos else [])
        )
        for s in self.servos.values():
            s.update(now)
        code, p = pkt.code, pkt.params
        if code == Instruction.SYNC_WRITE and len(p) >= 2:
            address, n = p[0], p[1]
            for k in range(2, len(p) - n + 1, n + 1):
                sid = p[k]
                if sid in self.servos and not self._dropping(self.servos[sid]):
                    self.servos[sid].write(address, bytes(p[k + 1 : k + 1 + n]))
            return
        if code == Instruction.SYNC_READ and len(p) >= 2:
            address, n = p[0], p[1]
            for sid in p[2:]:
                servo = self.servos.get(sid)
                if servo is not None and not self._dropping(servo):
                    self._reply(servo, bytes(servo.table[address : address + n]))
            return
        for s in targets:
            if self._dropping(s):
                continue
            answer = pkt.servo_id != BROADCAST_ID
            if code == Instruction.PING:
                reply: bytes | None = b""
            elif code == Instruction.READ and len(p) == 2:
                reply = bytes(s.table[p[0] : p[0] + p[1]])
            elif code == Instruction.WRITE and len(p) >= 1:
                s.write(p[0], bytes(p[1:]))
                reply = b""
            elif code == Instruction.REG_WRITE and len(p) >= 1:
                s.pending = (p[0], bytes(p[1:]))
                reply = b""
            elif code == Instruction.ACTION:
                if s.pending:
                    s.write(*s.pending)
                    s.pending = None
                reply = None
            elif code == Instruction.RESET:
                sid = s.servo_id
                self.servos[sid] = EmulatedServo(sid, self.series, s.speed, faults=s.faults)
                reply = b""
            else:
                reply = None
            if answer and reply is not None:
                self._reply(s, reply)

    @staticmethod
    def _dropping(servo: EmulatedServo) -> bool:
        if servo.faults.drop_next > 0:
            servo.faults.drop_next -= 1
            return True
        return False


def main(argv: list[str] | None = None) -> int:
    """``python -m hexplan.hw.emulator [--ids 1-18] [--series sts]``: serve fake servos on a pty
    in this process, print the port path, and run until standard input closes or Ctrl-C — for
    clients in other processes (the vendor's SDK, another program)."""
    import argparse
    import sys

    ap = argparse.ArgumentParser(prog="python -m hexplan.hw.emulator", description=main.__doc__)
    ap.add_argument("--first", type=int, default=1, help="first servo id")
    ap.add_argument("--last", type=int, default=18, help="last servo id")
    ap.add_argument("--series", choices=["sts", "scs"], default="sts")
    args = ap.parse_args(argv)
    with ServoBusEmulator(ids=range(args.first, args.last + 1), series=args.series) as emu:
        print(emu.port, flush=True)
        try:
            sys.stdin.read()  # until the parent closes our stdin
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
