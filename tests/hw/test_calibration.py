"""Calibration: defaults, JSON round trip, every validation message, the guided zeroing."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hexplan.errors import CalibrationError
from hexplan.hw import (
    JOINT_KEYS,
    Calibration,
    JointCalibration,
    ServoBus,
    ServoBusEmulator,
    calibrate,
)
from hexplan.model import Hexapod


@pytest.fixture(scope="module")
def cal(robot: Hexapod) -> Calibration:
    return Calibration.default(robot.lower, robot.upper)


def test_default_and_round_trip(cal: Calibration, tmp_path: Path, robot: Hexapod) -> None:
    assert cal.ids == tuple(range(1, 19))
    np.testing.assert_allclose(cal.lower, robot.lower)
    cal.save(tmp_path / "cal.json")
    assert Calibration.load(tmp_path / "cal.json") == cal
    q = robot.neutral_configuration()
    np.testing.assert_allclose(
        cal.radians_from_ticks(cal.ticks_from_radians(q)),
        q,
        atol=1 / cal.joints[0].ticks_per_radian,
    )


def test_direction_and_clamping() -> None:
    lo, hi = np.full((6, 3), -1.0), np.full((6, 3), 1.0)
    c = Calibration.default(lo, hi)
    j = c.joints[0]
    flipped = Calibration(
        (JointCalibration(j.servo_id, 2048, -1, j.ticks_per_radian, -1.0, 1.0), *c.joints[1:])
    )
    q = np.zeros((6, 3))
    q[0, 0] = 0.5
    assert flipped.ticks_from_radians(q)[1] == 2048 - round(0.5 * j.ticks_per_radian)
    q[0, 0] = 5.0  # beyond the limit: clamped to it
    assert c.ticks_from_radians(q)[1] == 2048 + round(1.0 * j.ticks_per_radian)


def edit(cal: Calibration, fn) -> str:  # type: ignore[no-untyped-def]
    data = json.loads(cal.to_json())
    fn(data)
    return json.dumps(data)


def test_validation_messages(cal: Calibration) -> None:
    with pytest.raises(CalibrationError, match=r"calibration lacks joint 'rear_left\.tibia'"):
        Calibration.from_json(edit(cal, lambda d: d["joints"].pop("rear_left.tibia")))
    with pytest.raises(
        CalibrationError,
        match=r"servo id 1 is used by both front_right\.coxa and front_right\.femur",
    ):
        Calibration.from_json(
            edit(cal, lambda d: d["joints"]["front_right.femur"].update(servo_id=1))
        )
    with pytest.raises(
        CalibrationError,
        match=r"middle_left\.coxa: limits \[-1\.000, 5\.000\] rad map to ticks .* outside the sts servo's 0\.\.4095",
    ):
        Calibration.from_json(
            edit(cal, lambda d: d["joints"]["middle_left.coxa"].update(upper=5.0))
        )
    with pytest.raises(CalibrationError, match="direction must be \\+1 or -1"):
        Calibration.from_json(
            edit(cal, lambda d: d["joints"]["front_left.tibia"].update(direction=2))
        )
    with pytest.raises(CalibrationError, match=r"unknown joints \['tail.wag'\]"):
        Calibration.from_json(edit(cal, lambda d: d["joints"].update({"tail.wag": {}})))
    with pytest.raises(CalibrationError, match="not valid JSON"):
        Calibration.from_json("{")
    with pytest.raises(CalibrationError, match="missing \\['zero'\\]"):
        Calibration.from_json(edit(cal, lambda d: d["joints"]["rear_right.femur"].pop("zero")))
    with pytest.raises(CalibrationError, match="does not exist"):
        Calibration.load("/nonexistent/cal.json")
    assert len(JOINT_KEYS) == 18


def test_guided_zeroing_records_present_positions(cal: Calibration) -> None:
    with ServoBusEmulator() as emu, ServoBus(emu.port) as bus:
        for sid, servo in emu.servos.items():
            servo.position = 2000.0 + 5 * sid  # legs placed by hand
        said: list[str] = []
        new = calibrate(bus, cal, prompt=lambda _: "", say=said.append)
        assert [j.zero for j in new.joints] == [2000 + 5 * sid for sid in range(1, 19)]
        assert emu.settle()
        assert not any(emu.torque_enabled().values())
        assert "Zeros recorded for 18 servos." in said
