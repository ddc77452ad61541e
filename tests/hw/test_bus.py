"""ServoBus against the emulator over a real pty: instructions, registers, and every fault."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest

from hexplan.errors import (
    InvalidInputError,
    ServoFaultError,
    ServoPortError,
    ServoProtocolError,
    ServoTimeoutError,
)
from hexplan.hw import BROADCAST_ID, Instruction, ServoBus, ServoBusEmulator


@pytest.fixture
def emu() -> Iterator[ServoBusEmulator]:
    with ServoBusEmulator(ids=range(1, 19)) as e:
        yield e


@pytest.fixture
def bus(emu: ServoBusEmulator) -> Iterator[ServoBus]:
    with ServoBus(emu.port, timeout=0.02, retries=1) as b:
        yield b


def test_the_port_is_a_pty_any_serial_client_opens(emu: ServoBusEmulator) -> None:
    import serial

    with serial.Serial(emu.port, 1_000_000, timeout=0.2) as s:
        s.write(bytes.fromhex("FF FF 01 02 01 FB"))  # ping id 1, as the vendor SDK sends it
        assert s.read(6) == bytes.fromhex("FF FF 01 02 00 FC")


def test_ping_scan_and_the_sts3215_identity(emu: ServoBusEmulator, bus: ServoBus) -> None:
    assert bus.ping(1) and not bus.ping(40)
    # a timeout with room for a loaded machine (the emulator answers from a thread)
    assert bus.scan(range(0, 25), timeout=0.05) == list(range(1, 19))
    assert bus.read_register(7, "model_number") == 777  # STS3215 at address 3
    assert emu.packets(Instruction.PING)[0].encode() == bytes.fromhex("FF FF 01 02 01 FB")


def test_goal_moves_the_present_position_at_a_realistic_speed(
    emu: ServoBusEmulator, bus: ServoBus
) -> None:
    assert bus.read_position(2) == 2048
    bus.torque(2, True)
    bus.write_position(2, 2348)  # 300 ticks ≈ 26°
    time.sleep(0.02)
    mid = bus.read_position(2)
    assert 2048 < mid < 2348  # on its way, not there at once
    time.sleep(0.15)
    assert bus.read_position(2) == 2348
    assert bus.read_register(2, "moving") == 0


def test_sync_write_is_one_packet_and_sync_read_reads_all(
    emu: ServoBusEmulator, bus: ServoBus
) -> None:
    ids = list(range(1, 19))
    for sid in ids:
        bus.torque(sid, True)
    before = len(emu.packets())
    bus.sync_write_positions({sid: 2000 + sid for sid in ids})
    emu.wait_for(before + 1)
    time.sleep(0.05)
    assert len(emu.packets()) == before + 1
    assert emu.packets()[-1].code == Instruction.SYNC_WRITE
    assert bus.sync_read_positions(ids) == {sid: 2000 + sid for sid in ids}


def test_settle_waits_until_a_broadcast_without_reply_is_handled(
    emu: ServoBusEmulator, bus: ServoBus
) -> None:
    """A broadcast gets no reply, so the host returns before the servos act on it; settle()
    waits for the emulator to have read and handled every byte on the line."""
    for sid in emu.servos:
        bus.torque(sid, True)
    assert all(emu.torque_enabled().values())
    for _ in range(20):  # each round: on (with replies), then a broadcast off
        bus.torque(BROADCAST_ID, False)
        assert emu.settle(timeout=2.0)
        assert not any(emu.torque_enabled().values())
        bus.torque(1, True)
    emu.stop()
    t0 = time.monotonic()
    assert not emu.settle(timeout=0.05)  # a stopped emulator never settles
    assert time.monotonic() - t0 < 1.0


def test_no_reply_is_a_timeout_error(emu: ServoBusEmulator, bus: ServoBus) -> None:
    emu.inject(3, no_reply=True)
    with pytest.raises(ServoTimeoutError, match=r"servo 3 did not answer within 20\.0 ms") as e:
        bus.read_position(3)
    assert isinstance(e.value, TimeoutError) and e.value.servo_id == 3
    assert not bus.ping(3)
    assert bus.read_position(4) == 2048  # the others are fine


def test_corrupted_checksum_is_a_protocol_error(emu: ServoBusEmulator, bus: ServoBus) -> None:
    emu.inject(5, corrupt_checksum=True)
    with pytest.raises(ServoProtocolError, match="bad checksum"):
        bus.read_position(5)
    assert bus.stats["bad_replies"] >= 1


def test_error_bits_are_a_fault_with_names(emu: ServoBusEmulator, bus: ServoBus) -> None:
    emu.inject(6, error_bits=0x24)
    with pytest.raises(
        ServoFaultError, match=r"servo 6 reports fault 0x24: overheat, overload"
    ) as e:
        bus.read_position(6)
    assert e.value.faults == ("overheat", "overload")


def test_late_replies_and_retries(emu: ServoBusEmulator) -> None:
    emu.inject(8, delay_s=0.05)
    with ServoBus(emu.port, timeout=0.02, retries=0) as fast, pytest.raises(ServoTimeoutError):
        fast.read_position(8)
    with ServoBus(emu.port, timeout=0.1) as patient:
        assert patient.read_position(8) == 2048
    emu.clear_faults()
    time.sleep(0.15)  # let the late replies drain off the line
    emu.inject(9, drop_next=1)  # one lost packet: the retry gets through
    with ServoBus(emu.port, timeout=0.02, retries=1) as b:
        assert b.read_position(9) == 2048
        assert b.stats["retries"] == 1


def test_garbage_and_stale_bytes_are_skipped(emu: ServoBusEmulator, bus: ServoBus) -> None:
    emu.inject(10, garbage=b"\x00\x13\xff\x42\xff")
    assert bus.read_position(10) == 2048
    emu.send_raw(bytes.fromhex("FF FF 0B 04 00 00 08 E8"))  # a stale reply left on the line
    time.sleep(0.01)
    assert bus.read_position(11) == 2048  # cleared before the transaction, not mistaken


def test_eeprom_writes_need_the_lock_open(emu: ServoBusEmulator, bus: ServoBus) -> None:
    bus.write_register(12, "max_temperature_limit", 60)
    assert bus.read_register(12, "max_temperature_limit") == 70  # locked: refused
    bus.write_register(12, "lock", 0)
    bus.write_register(12, "max_temperature_limit", 60)
    assert bus.read_register(12, "max_temperature_limit") == 60


def test_bad_requests(bus: ServoBus) -> None:
    with pytest.raises(InvalidInputError, match=r"0\.\.4095"):
        bus.write_position(1, 5000)
    with pytest.raises(InvalidInputError, match="read-only"):
        bus.write_register(1, "present_position", 10)
    with pytest.raises(InvalidInputError, match="no register 'bogus'"):
        bus.read_register(1, "bogus")
    with pytest.raises(ServoPortError, match="cannot open servo port '/dev/does-not-exist'"):
        ServoBus("/dev/does-not-exist")
    with pytest.raises(InvalidInputError, match="unknown servo series 'xyz'"):
        ServoBus("loop://", series="xyz")
    for timeout in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(InvalidInputError, match="timeout must be > 0 s and finite"):
            ServoBus("loop://", timeout=timeout)
    for retries in (-1, 1.5, True):
        with pytest.raises(InvalidInputError, match="retries must be an integer >= 0"):
            ServoBus("loop://", retries=retries)  # type: ignore[arg-type]


def test_scs_series_is_big_endian_and_reads_one_by_one() -> None:
    with ServoBusEmulator(ids=[1, 2], series="scs") as emu, ServoBus(emu.port, series="scs") as bus:
        bus.torque(1, True)
        bus.write_position(1, 0x0203)
        time.sleep(0.05)
        assert emu.packets(Instruction.WRITE)[-1].params == bytes((42, 0x02, 0x03))  # big-endian
        assert bus.sync_read_positions([1, 2]) == {1: 0x0203, 2: 512}
        with pytest.raises(InvalidInputError, match="SYNC_READ is an STS instruction"):
            bus.sync_read(56, 2, [1])


def test_the_vendors_own_sdk_talks_to_the_emulator() -> None:
    """The vendor's SDK busy-polls the port in Python, so it runs against an emulator in its own
    process (as a real client would), not one sharing its interpreter lock."""
    import subprocess
    import sys

    sdk = pytest.importorskip("scservo_sdk")
    server = subprocess.Popen(
        [sys.executable, "-m", "hexplan.hw.emulator", "--last", "4"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert server.stdout is not None
        path = server.stdout.readline().strip()
        port = sdk.PortHandler(path)
        assert port.openPort() and port.setBaudRate(1_000_000)
        try:
            packets = sdk.PacketHandler(0)  # STS: little-endian
            assert packets.ping(port, 1) == (777, sdk.COMM_SUCCESS, 0)
            assert packets.read2ByteTxRx(port, 2, 56) == (2048, sdk.COMM_SUCCESS, 0)
            assert packets.write1ByteTxRx(port, 2, 40, 1) == (sdk.COMM_SUCCESS, 0)
            assert packets.write2ByteTxRx(port, 2, 42, 2200) == (sdk.COMM_SUCCESS, 0)
            time.sleep(0.1)
            assert packets.read2ByteTxRx(port, 2, 56) == (2200, sdk.COMM_SUCCESS, 0)
        finally:
            port.closePort()
    finally:
        assert server.stdin is not None
        server.stdin.close()
        server.wait(timeout=5)


def test_reg_write_waits_for_action(emu: ServoBusEmulator, bus: ServoBus) -> None:
    goal = bus.series.register("goal_position")
    bus.torque(13, True)
    bus.reg_write(13, goal.address, (2300).to_bytes(2, "little"))
    time.sleep(0.05)
    assert bus.read_position(13) == 2048  # staged, not moving yet
    bus.action()
    time.sleep(0.15)
    assert bus.read_position(13) == 2300
