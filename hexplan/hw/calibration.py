"""Servo calibration: per joint the servo id, zero, direction, scale and limits, as JSON."""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hexplan._validation import FloatArray, as_float_array
from hexplan.errors import CalibrationError
from hexplan.hw.control_table import series as get_series
from hexplan.model.geometry import JOINT_NAMES, LEG_NAMES

__all__ = ["JOINT_KEYS", "Calibration", "JointCalibration", "calibrate"]

JOINT_KEYS: tuple[str, ...] = tuple(f"{leg}.{j}" for leg in LEG_NAMES for j in JOINT_NAMES)


@dataclass(frozen=True, slots=True)
class JointCalibration:
    """One joint: ``ticks = zero + direction · ticks_per_radian · q``.

    Attributes:
        servo_id: Bus id of the joint's servo.
        zero: Servo position at q = 0 [ticks].
        direction: +1 or −1 (the servo turns with or against the joint's positive sense).
        ticks_per_radian: Servo scale [ticks/rad].
        lower, upper: Joint limits [rad]; commands are clamped into them.
    """

    servo_id: int
    zero: int
    direction: int
    ticks_per_radian: float
    lower: float
    upper: float


@dataclass(frozen=True, slots=True)
class Calibration:
    """The 18 joints in leg-major order (:data:`JOINT_KEYS`) of one servo series."""

    joints: tuple[JointCalibration, ...]
    series: str = "sts"

    def __post_init__(self) -> None:
        s = get_series(self.series)
        if len(self.joints) != 18:
            raise CalibrationError(f"a calibration has 18 joints, got {len(self.joints)}")
        seen: dict[int, str] = {}
        for key, j in zip(JOINT_KEYS, self.joints, strict=True):
            if not 0 <= j.servo_id <= 253:
                raise CalibrationError(f"{key}: servo id {j.servo_id} is outside 0..253")
            if j.servo_id in seen:
                raise CalibrationError(
                    f"servo id {j.servo_id} is used by both {seen[j.servo_id]} and {key}"
                )
            seen[j.servo_id] = key
            if j.direction not in (1, -1):
                raise CalibrationError(f"{key}: direction must be +1 or -1, got {j.direction}")
            if not (np.isfinite(j.ticks_per_radian) and j.ticks_per_radian > 0):
                raise CalibrationError(
                    f"{key}: ticks_per_radian must be > 0, got {j.ticks_per_radian}"
                )
            if not (np.isfinite(j.lower) and np.isfinite(j.upper) and j.lower < j.upper):
                raise CalibrationError(
                    f"{key}: limits must be finite with lower < upper, got [{j.lower}, {j.upper}]"
                )
            ends = sorted(j.zero + j.direction * j.ticks_per_radian * v for v in (j.lower, j.upper))
            if ends[0] < 0 or ends[1] > s.max_position:
                raise CalibrationError(
                    f"{key}: limits [{j.lower:.3f}, {j.upper:.3f}] rad map to ticks "
                    f"[{ends[0]:.0f}, {ends[1]:.0f}], outside the {s.name} servo's 0..{s.max_position}"
                )

    # ------------------------------------------------------------------ construction
    @classmethod
    def default(cls, lower: Any, upper: Any, series: str = "sts", first_id: int = 1) -> Calibration:
        """Ids ``first_id``… in leg-major order, zero at mid-range, direction +1, the series' scale,
        and the given (6, 3) joint limits [rad] (e.g. ``robot.lower, robot.upper``)."""
        s = get_series(series)
        lo = as_float_array("lower", lower, (6, 3)).ravel()
        hi = as_float_array("upper", upper, (6, 3)).ravel()
        mid = (s.max_position + 1) // 2
        joints = tuple(
            JointCalibration(first_id + k, mid, 1, s.ticks_per_radian, float(lo[k]), float(hi[k]))
            for k in range(18)
        )
        return cls(joints, s.name)

    def with_zeros(self, zeros: Mapping[int, int]) -> Calibration:
        """The same calibration with new zeros [ticks] for the given servo ids."""
        joints = tuple(
            JointCalibration(
                j.servo_id,
                int(zeros.get(j.servo_id, j.zero)),
                j.direction,
                j.ticks_per_radian,
                j.lower,
                j.upper,
            )
            for j in self.joints
        )
        return Calibration(joints, self.series)

    # ------------------------------------------------------------------ files
    def to_json(self) -> str:
        return json.dumps(
            {
                "series": self.series,
                "joints": {k: {**asdict(j)} for k, j in zip(JOINT_KEYS, self.joints, strict=True)},
            },
            indent=2,
        )

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_json() + "\n")

    @classmethod
    def from_json(cls, text: str) -> Calibration:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise CalibrationError(f"calibration is not valid JSON: {e}") from e
        if not isinstance(data, dict) or not isinstance(data.get("joints"), dict):
            raise CalibrationError(
                'calibration JSON must be {"series": ..., "joints": {"front_right.coxa": {...}, ...}}'
            )
        joints_in = data["joints"]
        unknown = sorted(set(joints_in) - set(JOINT_KEYS))
        if unknown:
            raise CalibrationError(
                f"calibration has unknown joints {unknown}; expected {list(JOINT_KEYS)}"
            )
        joints = []
        fields = ("servo_id", "zero", "direction", "ticks_per_radian", "lower", "upper")
        for key in JOINT_KEYS:
            if key not in joints_in:
                raise CalibrationError(f"calibration lacks joint {key!r}")
            entry = joints_in[key]
            missing = [f for f in fields if f not in entry]
            if missing:
                raise CalibrationError(f"{key}: missing {missing}")
            try:
                joints.append(
                    JointCalibration(
                        int(entry["servo_id"]),
                        int(entry["zero"]),
                        int(entry["direction"]),
                        float(entry["ticks_per_radian"]),
                        float(entry["lower"]),
                        float(entry["upper"]),
                    )
                )
            except (TypeError, ValueError) as e:
                raise CalibrationError(f"{key}: {e}") from e
        return cls(tuple(joints), str(data.get("series", "sts")))

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        p = Path(path)
        if not p.is_file():
            raise CalibrationError(f"calibration file {str(p)!r} does not exist")
        return cls.from_json(p.read_text())

    # ------------------------------------------------------------------ conversions
    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(j.servo_id for j in self.joints)

    @property
    def lower(self) -> FloatArray:
        return np.array([j.lower for j in self.joints]).reshape(6, 3)

    @property
    def upper(self) -> FloatArray:
        return np.array([j.upper for j in self.joints]).reshape(6, 3)

    def ticks_from_radians(self, q: Any) -> dict[int, int]:
        """(6, 3) joint angles [rad] → {servo id: ticks}, clamped into the joint limits first."""
        qa = as_float_array("q", q, (6, 3)).ravel()
        out = {}
        for j, raw in zip(self.joints, qa.tolist(), strict=True):
            v = min(max(raw, j.lower), j.upper)
            out[j.servo_id] = round(j.zero + j.direction * j.ticks_per_radian * v)
        return out

    def radians_from_ticks(self, ticks: Mapping[int, int]) -> FloatArray:
        """{servo id: ticks} → (6, 3) joint angles [rad] (not clamped: what the servo reports)."""
        missing = [j.servo_id for j in self.joints if j.servo_id not in ticks]
        if missing:
            raise CalibrationError(f"no position for servos {missing}")
        return np.array(
            [(ticks[j.servo_id] - j.zero) / (j.direction * j.ticks_per_radian) for j in self.joints]
        ).reshape(6, 3)


def calibrate(
    bus: Any,
    calibration: Calibration,
    *,
    prompt: Callable[[str], str] = input,
    say: Callable[[str], None] = print,
) -> Calibration:
    """Guided zeroing: torque off, the user sets every leg straight out and horizontal (q = 0),
    and the present positions become the zeros. Returns the new calibration (validated)."""
    ids: Sequence[int] = calibration.ids
    for sid in ids:
        bus.torque(sid, False)
    say("Torque is off. Set every leg straight out, horizontal, along its mount (q = 0).")
    prompt("Press Enter when the legs are in place... ")
    zeros = bus.sync_read_positions(ids)
    new = calibration.with_zeros(zeros)
    say(f"Zeros recorded for {len(zeros)} servos.")
    return new
