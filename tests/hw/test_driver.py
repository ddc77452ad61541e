"""HexapodDriver safety: limits and rate limit on every packet, start ramp, watchdog, faults, e-stop."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hexplan.errors import InvalidInputError, ServoError, ServoTimeoutError, ShapeError
from hexplan.hw import (
    Calibration,
    DriverConfig,
    HexapodDriver,
    Instruction,
    ServoBus,
    ServoBusEmulator,
)
from hexplan.hw.protocol import decode_u16, from_sign_magnitude
from hexplan.model import Hexapod
from hexplan.model.backend import JointBackend


@pytest.fixture
def rig(robot: Hexapod) -> Iterator[tuple[ServoBusEmulator, ServoBus, Calibration]]:
    # no retries (every packet counts), and time for the emulator's thread on a loaded machine
    with ServoBusEmulator() as emu, ServoBus(emu.port, retries=0, timeout=0.2) as bus:
        yield emu, bus, Calibration.default(robot.lower, robot.upper)


def goals_sent(emu: ServoBusEmulator) -> list[dict[int, int]]:
    """Every SYNC_WRITE goal packet the servos received, decoded."""
    out = []
    for p in emu.packets(Instruction.SYNC_WRITE):
        n = p.params[1]
        goals = {}
        for k in range(2, len(p.params), n + 1):
            goals[p.params[k]] = from_sign_magnitude(
                decode_u16(p.params[k + 1 : k + 3], emu.series.order), 15
            )
        out.append(goals)
    return out


def test_driver_is_a_joint_backend(rig, robot: Hexapod) -> None:  # type: ignore[no-untyped-def]
    emu, bus, cal = rig
    driver = HexapodDriver(bus, cal)
    assert isinstance(driver, JointBackend)
    driver.start()
    q = robot.neutral_configuration()
    for _ in range(80):
        driver.send(q)
        time.sleep(0.005)
    time.sleep(0.1)
    np.testing.assert_allclose(driver.read().q, q, atol=2 / cal.joints[0].ticks_per_radian)
    driver.close()
    emu.wait_for(1, Instruction.WRITE)
    assert emu.settle()
    assert not any(emu.torque_enabled().values())


commands = st.lists(
    arrays(
        np.float64, (6, 3), elements=st.one_of(st.floats(-50, 50), st.just(np.nan), st.just(np.inf))
    ),
    min_size=1,
    max_size=12,
)


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(commands)
def test_no_packet_leaves_the_limits_or_steps_past_the_rate_limit(
    robot: Hexapod, seq: list[np.ndarray]
) -> None:
    cal = Calibration.default(robot.lower, robot.upper)
    cfg = DriverConfig(max_step=0.05, watchdog_timeout=10.0)
    with ServoBusEmulator() as emu, ServoBus(emu.port, retries=0, timeout=0.2) as bus:
        driver = HexapodDriver(bus, cal, cfg)
        driver.start()
        for q in seq:
            driver.send(q)
        driver.close(release=False)
        emu.wait_for(len(seq) + 1, Instruction.SYNC_WRITE, timeout=5.0)
        sent = goals_sent(emu)
    lo = cal.ticks_from_radians(cal.lower)
    hi = cal.ticks_from_radians(cal.upper)
    max_ticks = cfg.max_step * cal.joints[0].ticks_per_radian + 1  # + rounding
    assert len(sent) == len(seq) + 1  # the start's hold-in-place goals, then one per command
    prev = sent[0]
    for goals in sent:
        for sid, t in goals.items():
            assert min(lo[sid], hi[sid]) <= t <= max(lo[sid], hi[sid])
            assert abs(t - prev[sid]) <= max_ticks
        prev = goals


def test_start_ramps_from_where_the_joints_are(rig, robot: Hexapod) -> None:  # type: ignore[no-untyped-def]
    emu, bus, cal = rig
    for servo in emu.servos.values():
        servo.position = 2300.0  # someone left the robot crouched
    driver = HexapodDriver(bus, cal)
    state = driver.start()
    np.testing.assert_allclose(state.q, (2300 - 2048) / cal.joints[0].ticks_per_radian)
    driver.send(np.zeros((6, 3)))
    emu.wait_for(2, Instruction.SYNC_WRITE)
    first = goals_sent(emu)[-1]
    assert all(abs(t - 2300) <= 0.05 * cal.joints[0].ticks_per_radian + 1 for t in first.values())
    driver.close()


@pytest.mark.parametrize("action", ["hold", "sit"])
def test_watchdog_fires_within_its_deadline_and_releases_torque(
    rig, robot: Hexapod, action: str
) -> None:  # type: ignore[no-untyped-def]
    emu, bus, cal = rig
    cfg = DriverConfig(watchdog_timeout=0.1, watchdog_action=action, hold_time=0.05)  # type: ignore[arg-type]
    driver = HexapodDriver(
        bus, cal, cfg, sit_pose=np.clip(np.zeros((6, 3)) + 0.02, cal.lower, cal.upper)
    )
    driver.start()
    driver.send(np.zeros((6, 3)))
    last = time.monotonic()
    deadline = last + 2.0
    while driver.status.started and time.monotonic() < deadline:
        time.sleep(0.005)
    fired = driver.status.watchdog_fired_at
    assert fired is not None
    assert 0.1 <= fired - last <= 0.1 + 0.03  # timeout plus one check period and scheduling
    assert emu.settle()
    assert not any(emu.torque_enabled().values())
    with pytest.raises(ServoError, match="watchdog stopped the robot"):
        driver.send(np.zeros((6, 3)))
    driver.start()  # and it can be started again
    driver.close()


def test_transient_errors_are_tolerated_repeated_ones_fault(rig) -> None:  # type: ignore[no-untyped-def]
    emu, bus, cal = rig
    driver = HexapodDriver(
        bus, cal, DriverConfig(max_consecutive_failures=3, watchdog_timeout=10.0)
    )
    driver.start()
    emu.inject(4, drop_next=1)
    with pytest.raises(ServoTimeoutError):
        driver.read()
    driver.read()  # recovered: the counter resets
    assert driver.status.consecutive_failures == 0 and not driver.status.estopped
    emu.inject(4, no_reply=True)
    for _ in range(3):
        with pytest.raises(ServoTimeoutError):
            driver.read()
    assert driver.status.estopped and "3 bus failures in a row" in driver.status.fault
    with pytest.raises(ServoError, match="e-stop latched"):
        driver.send(np.zeros((6, 3)))
    driver.close()


def test_a_run_of_failures_past_the_time_budget_faults(rig) -> None:  # type: ignore[no-untyped-def]
    emu, bus, cal = rig
    cfg = DriverConfig(
        max_consecutive_failures=100, failure_time_budget=0.05, watchdog_timeout=10.0
    )
    driver = HexapodDriver(bus, cal, cfg)
    driver.start()
    emu.inject(4, no_reply=True)
    for _ in range(20):
        with pytest.raises(ServoTimeoutError):
            driver.read()
        if driver.status.estopped:
            break
    assert driver.status.estopped and "budget 50 ms" in driver.status.fault
    assert driver.status.consecutive_failures < 100
    driver.close()


def test_estop_latches_and_broadcasts_torque_off(rig) -> None:  # type: ignore[no-untyped-def]
    emu, bus, cal = rig
    driver = HexapodDriver(bus, cal, DriverConfig(watchdog_timeout=10.0))
    driver.start()
    driver.estop("operator")
    assert emu.settle()
    assert not any(emu.torque_enabled().values())
    off = [p for p in emu.packets(Instruction.WRITE) if p.servo_id == 0xFE]
    assert off and off[-1].params == bytes((40, 0))
    with pytest.raises(ServoError, match=r"e-stop latched \(operator\)"):
        driver.start()
    driver.reset_estop()
    driver.start()
    driver.close()


def test_monitor_faults_on_low_voltage_and_heat(rig) -> None:  # type: ignore[no-untyped-def]
    emu, bus, cal = rig
    driver = HexapodDriver(bus, cal, DriverConfig(watchdog_timeout=10.0))
    driver.start()
    readings = driver.monitor()
    assert readings[1] == (12.0, 30.0)
    emu.servos[7]._put("present_voltage", 55)  # 5.5 V
    driver.monitor()
    assert driver.status.estopped and "servo 7 supply 5.5 V" in driver.status.fault
    driver.reset_estop()
    driver.start()
    emu.servos[7]._put("present_voltage", 120)
    emu.servos[9]._put("present_temperature", 80)
    driver.monitor()
    assert "servo 9 at 80 °C" in driver.status.fault
    driver.close()


def test_bad_commands(rig) -> None:  # type: ignore[no-untyped-def]
    _, bus, cal = rig
    driver = HexapodDriver(bus, cal)
    with pytest.raises(ServoError, match="not started"):
        driver.send(np.zeros((6, 3)))
    driver.start()
    with pytest.raises(ShapeError, match=r"q must have shape \(6, 3\)"):
        driver.send(np.zeros(18))
    with pytest.raises(ShapeError, match="q must be an array of numbers"):
        driver.send([["a"] * 3] * 6)  # was numpy's bare "could not convert string to float"
    assert driver.status.nan_commands == 0
    driver.close()


@pytest.mark.parametrize(
    ("setting", "match"),
    [
        ({"max_step": float("nan")}, "max_step must be finite"),
        ({"max_step": 0.0}, "max_step must be > 0"),  # the sit ramp would never end
        ({"watchdog_timeout": -1.0}, "watchdog_timeout must be > 0"),
        ({"ramp_period": 0.0}, "ramp_period must be > 0"),
        ({"failure_time_budget": float("inf")}, "failure_time_budget must be finite"),
        ({"hold_time": -0.1}, "hold_time must be >= 0"),
        ({"max_consecutive_failures": 0}, "max_consecutive_failures must be an integer >= 1"),
        ({"min_voltage": float("nan")}, "min_voltage must be finite"),
        ({"watchdog_action": "run"}, "watchdog_action must be 'sit' or 'hold'"),
    ],
)
def test_unsafe_settings_are_refused(setting: dict[str, object], match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        DriverConfig(**setting)  # type: ignore[arg-type]


def test_sit_ramps_down_within_the_rate_limit_then_releases(rig, robot: Hexapod) -> None:  # type: ignore[no-untyped-def]
    emu, bus, cal = rig
    sit = robot.neutral_configuration(0.06)
    driver = HexapodDriver(
        bus,
        cal,
        DriverConfig(max_step=0.05, watchdog_timeout=10.0, ramp_period=0.001),
        sit_pose=sit,
    )
    driver.start()
    before = len(emu.wait_for(1, Instruction.SYNC_WRITE))
    driver.sit()
    sent = goals_sent(emu)
    assert len(sent) > before + 1  # several rate-limited commands, not one jump
    final = cal.ticks_from_radians(sit)
    emu.wait_for(len(sent), Instruction.SYNC_WRITE)
    assert goals_sent(emu)[-1] == final
    assert emu.settle()
    assert not any(emu.torque_enabled().values())
    with pytest.raises(ServoError, match="not started"):
        driver.send(sit)
