"""Robot geometry and body pose: frozen, validated dataclasses in SI units."""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike

from hexplan._jit import helper, kernel
from hexplan._validation import FloatArray, as_float_array, finite_scalar
from hexplan.errors import GeometryError, InvalidInputError, ShapeError

__all__ = [
    "JOINT_NAMES",
    "LEG_NAMES",
    "BodyPose",
    "BodyPoses",
    "HexapodGeometry",
    "LegGeometry",
    "rotation_from_rpy",
    "rotations_from_rpy",
    "rpy_from_rotation",
    "rpy_from_rows",
]

#: Leg order used everywhere (axis 0 of per-leg arrays); legs 0, 2, 4 and 1, 3, 5 are the tripods.
LEG_NAMES: tuple[str, ...] = (
    "front_right",
    "middle_right",
    "rear_right",
    "rear_left",
    "middle_left",
    "front_left",
)

JOINT_NAMES: tuple[str, ...] = ("coxa", "femur", "tibia")


def _vec3(name: str, value: Any) -> tuple[float, float, float]:
    a = as_float_array(name, value, (3,))
    return (float(a[0]), float(a[1]), float(a[2]))


@dataclass(frozen=True, slots=True)
class LegGeometry:
    """One coxa-femur-tibia leg, mounted on the body.

    Attributes:
        mount_position: Coxa joint position in the body frame [m].
        mount_yaw: Direction the leg points at q = 0, about body z [rad].
        coxa: Coxa joint to femur joint [m].
        femur: Femur joint to tibia joint [m].
        tibia: Tibia joint to foot centre [m].
        lower: Lower joint limits (coxa, femur, tibia) [rad].
        upper: Upper joint limits (coxa, femur, tibia) [rad].
        coxa_radius, femur_radius, tibia_radius: Collision capsule radii [m].
        foot_radius: Foot sphere radius [m]; the foot position is the sphere centre.
        coxa_mass, femur_mass, tibia_mass: Link masses, servo included [kg].
        effort: Servo torque limit per joint [N·m].
        velocity: Servo speed limit per joint [rad/s].
    """

    mount_position: tuple[float, float, float]
    mount_yaw: float
    coxa: float
    femur: float
    tibia: float
    lower: tuple[float, float, float] = (-1.0, -1.5, -0.5)
    upper: tuple[float, float, float] = (1.0, 1.5, 2.6)
    coxa_radius: float = 0.02
    femur_radius: float = 0.016
    tibia_radius: float = 0.012
    foot_radius: float = 0.012
    coxa_mass: float = 0.07
    femur_mass: float = 0.07
    tibia_mass: float = 0.04
    effort: float = 2.9
    velocity: float = 4.7

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "mount_position", _vec3("LegGeometry.mount_position", self.mount_position))
        s(self, "mount_yaw", finite_scalar("LegGeometry.mount_yaw", self.mount_yaw))
        for name in (
            "coxa",
            "femur",
            "tibia",
            "coxa_radius",
            "femur_radius",
            "tibia_radius",
            "foot_radius",
            "coxa_mass",
            "femur_mass",
            "tibia_mass",
            "effort",
            "velocity",
        ):
            value = getattr(self, name)
            try:
                s(self, name, finite_scalar(f"LegGeometry.{name}", value, positive=True))
            except InvalidInputError as e:
                raise GeometryError(f"{e} (a length [m], mass [kg] or servo limit)") from None
        lower = _vec3("LegGeometry.lower", self.lower)
        upper = _vec3("LegGeometry.upper", self.upper)
        for j, (lo, hi) in enumerate(zip(lower, upper, strict=True)):
            if lo >= hi:
                raise GeometryError(
                    f"LegGeometry.lower[{j}] ({JOINT_NAMES[j]}) = {lo} rad must be below "
                    f"LegGeometry.upper[{j}] = {hi} rad"
                )
        s(self, "lower", lower)
        s(self, "upper", upper)

    @property
    def lengths(self) -> tuple[float, float, float]:
        """(coxa, femur, tibia) [m]."""
        return (self.coxa, self.femur, self.tibia)

    @property
    def reach(self) -> float:
        """Horizontal distance from the coxa axis to the foot, leg stretched [m]."""
        return self.coxa + self.femur + self.tibia


@dataclass(frozen=True, slots=True)
class HexapodGeometry:
    """Six legs on a box body.

    Attributes:
        legs: Six legs in hexplan's order (:data:`LEG_NAMES`).
        body_length, body_width, body_height: Body box along x, y, z [m].
        body_mass: Body mass, electronics and battery included [kg].
    """

    legs: tuple[LegGeometry, ...]
    body_length: float = 0.30
    body_width: float = 0.16
    body_height: float = 0.05
    body_mass: float = 1.5

    def __post_init__(self) -> None:
        legs = tuple(self.legs)
        if len(legs) != 6 or not all(isinstance(leg, LegGeometry) for leg in legs):
            raise GeometryError(
                f"HexapodGeometry.legs must be six LegGeometry, got {len(legs)} item(s) of types "
                f"{sorted({type(leg).__name__ for leg in legs})}"
            )
        object.__setattr__(self, "legs", legs)
        for name in ("body_length", "body_width", "body_height", "body_mass"):
            try:
                v = finite_scalar(f"HexapodGeometry.{name}", getattr(self, name), positive=True)
            except InvalidInputError as e:
                raise GeometryError(str(e)) from None
            object.__setattr__(self, name, v)

    @classmethod
    def default(cls) -> HexapodGeometry:
        """A servo hexapod (18 STS3215-class servos) sized for the paper's terrains.

        Why these numbers: with coxa 50 mm, femur 100 mm and tibia 150 mm the foot reaches
        from about 0.25 m below to 0.1 m above the coxa joint, so at the nominal 0.12 m body
        height one foot can stand on an 80 mm step while the others stay on the ground, and a
        33° slope (0.13 m rise over the 0.2 m between front and rear feet) stays inside every
        leg's vertical range. The front and rear mounts are 0.24 m apart and each foot can move
        about ±0.08 m along x, so front and middle feet can straddle a 100 mm trench. The
        masses (2.1 kg in all) and ±1 rad coxa, ±1.5 rad femur limits are those of a typical
        300 mm servo hexapod; STS3215 servos give 2.9 N·m and 4.7 rad/s.
        """
        half_pi = math.pi / 2.0
        mounts = (
            ((0.12, -0.07, 0.0), -half_pi / 2.0),  # front right
            ((0.0, -0.09, 0.0), -half_pi),  # middle right
            ((-0.12, -0.07, 0.0), -3.0 * half_pi / 2.0),  # rear right
            ((-0.12, 0.07, 0.0), 3.0 * half_pi / 2.0),  # rear left
            ((0.0, 0.09, 0.0), half_pi),  # middle left
            ((0.12, 0.07, 0.0), half_pi / 2.0),  # front left
        )
        legs = tuple(
            LegGeometry(mount_position=m, mount_yaw=yaw, coxa=0.05, femur=0.10, tibia=0.15)
            for m, yaw in mounts
        )
        return cls(legs=legs)

    # Per-leg arrays (leg on axis 0), fresh read-only copies.
    @property
    def mount_positions(self) -> FloatArray:
        """(6, 3) coxa joint positions in the body frame [m]."""
        return _ro(np.array([leg.mount_position for leg in self.legs]))

    @property
    def mount_yaws(self) -> FloatArray:
        """(6,) mount yaws [rad]."""
        return _ro(np.array([leg.mount_yaw for leg in self.legs]))

    @property
    def lengths(self) -> FloatArray:
        """(6, 3) coxa, femur, tibia lengths [m]."""
        return _ro(np.array([leg.lengths for leg in self.legs]))

    @property
    def lower(self) -> FloatArray:
        """(6, 3) lower joint limits [rad]."""
        return _ro(np.array([leg.lower for leg in self.legs]))

    @property
    def upper(self) -> FloatArray:
        """(6, 3) upper joint limits [rad]."""
        return _ro(np.array([leg.upper for leg in self.legs]))

    @property
    def total_mass(self) -> float:
        """Body plus all links [kg]."""
        return self.body_mass + sum(
            leg.coxa_mass + leg.femur_mass + leg.tibia_mass for leg in self.legs
        )


def _ro(a: FloatArray) -> FloatArray:
    a.setflags(write=False)
    return a


def rotation_from_rpy(rpy: Any) -> FloatArray:
    """R = Rz(yaw)·Ry(pitch)·Rx(roll), as ``pinocchio.rpy.rpyToMatrix`` [rad]."""
    r, p, y = rpy.tolist() if isinstance(rpy, np.ndarray) else (float(v) for v in rpy)
    cr, sr = math.cos(r), math.sin(r)
    cp, sp = math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


@helper
def rotation_into(roll: float, pitch: float, yaw: float, R: FloatArray) -> None:
    """:func:`rotations_from_rpy` of one angle triple into R (3, 3), inside kernels (the same
    products in the same order; the C library's sin and cos, as numpy's)."""
    cr, cp, cy = math.cos(roll), math.cos(pitch), math.cos(yaw)
    sr, sp, sy = math.sin(roll), math.sin(pitch), math.sin(yaw)
    R[0, 0] = cy * cp
    R[0, 1] = cy * sp * sr - sy * cr
    R[0, 2] = cy * sp * cr + sy * sr
    R[1, 0] = sy * cp
    R[1, 1] = sy * sp * sr + cy * cr
    R[1, 2] = sy * sp * cr - cy * sr
    R[2, 0] = -sp
    R[2, 1] = cp * sr
    R[2, 2] = cp * cr


@kernel
def _rotations(rpy: FloatArray, out: FloatArray) -> None:
    for m in range(rpy.shape[0]):
        rotation_into(rpy[m, 0], rpy[m, 1], rpy[m, 2], out[m])


def rotations_from_rpy(rpy: Any) -> FloatArray:
    """(..., 3) roll, pitch, yaw [rad] → (..., 3, 3): :func:`rotation_from_rpy`, vectorized
    (one compiled pass, :func:`rotation_into`)."""
    a = np.ascontiguousarray(rpy, dtype=float)
    if a.shape[-1:] != (3,):
        raise ShapeError(f"rotations_from_rpy needs (..., 3) angles, got shape {a.shape}")
    R = np.empty((*a.shape[:-1], 3, 3))
    _rotations(a.reshape(-1, 3), R.reshape(-1, 3, 3))
    return R


def rpy_from_rotation(R: FloatArray) -> FloatArray:
    """Inverse of :func:`rotation_from_rpy` (pitch in [-π/2, π/2]) [rad]."""
    return np.array(rpy_from_rows(R[0, 0], R[0, 1], R[1, 0], R[1, 1], R[2, 0], R[2, 1], R[2, 2]))


def rpy_from_rows(
    r00: float, r01: float, r10: float, r11: float, r20: float, r21: float, r22: float
) -> tuple[float, float, float]:
    """:func:`rpy_from_rotation` from the seven entries of R it reads (R[i, j] as rij), for
    callers that hold the matrix as numbers (a simulator's row-major list) [rad]."""
    pitch = math.atan2(-r20, math.hypot(r00, r10))
    if abs(math.cos(pitch)) < 1e-12:  # gimbal lock: put everything in yaw
        return 0.0, pitch, math.atan2(-r01, r11)
    return math.atan2(r21, r22), pitch, math.atan2(r10, r00)


@dataclass(frozen=True, slots=True, eq=False, init=False)
class BodyPose:
    """Body position [m] in the world and roll-pitch-yaw [rad]; R = Rz(yaw)·Ry(pitch)·Rx(roll).

    Attributes:
        position: (3,) read-only [m].
        rpy: (3,) read-only roll, pitch, yaw [rad].
        rotation: (3, 3) read-only body → world rotation.
    """

    position: FloatArray
    rpy: FloatArray
    rotation: FloatArray

    def __init__(
        self, position: ArrayLike = (0.0, 0.0, 0.0), rpy: ArrayLike = (0.0, 0.0, 0.0)
    ) -> None:
        s = object.__setattr__
        s(self, "position", as_float_array("BodyPose.position", position, (3,)))
        s(self, "rpy", as_float_array("BodyPose.rpy", rpy, (3,)))
        s(self, "rotation", _ro(rotation_from_rpy(self.rpy)))

    @classmethod
    def from_numbers(cls, position: Sequence[float], rpy: Sequence[float]) -> BodyPose:
        """The pose of three position and three angle numbers (a simulator's or an
        estimator's reading): the constructor's pose, checked more cheaply (finite numbers;
        anything else gets the constructor's checks and errors)."""
        if (
            len(position) != 3
            or len(rpy) != 3
            or not all(isinstance(v, float) and math.isfinite(v) for v in (*position, *rpy))
        ):
            return cls(position, rpy)
        return cls._of(np.array(position, dtype=np.float64), np.array(rpy, dtype=np.float64))

    @classmethod
    def _of(cls, position: FloatArray, rpy: FloatArray) -> BodyPose:
        """The pose of checked (3,) float arrays of its own (made read-only here)."""
        pose = object.__new__(cls)
        s = object.__setattr__
        s(pose, "position", _ro(position))
        s(pose, "rpy", _ro(rpy))
        s(pose, "rotation", _ro(rotation_from_rpy(rpy)))
        return pose

    @classmethod
    def _with(cls, position: FloatArray, rpy: FloatArray, rotation: FloatArray) -> BodyPose:
        """:meth:`_of` with its rotation given (``rotation_from_rpy(rpy)``'s numbers, made
        by a kernel's :func:`rotation_into`)."""
        pose = object.__new__(cls)
        s = object.__setattr__
        s(pose, "position", _ro(position))
        s(pose, "rpy", _ro(rpy))
        s(pose, "rotation", _ro(rotation))
        return pose

    @classmethod
    def sequence(cls, positions: ArrayLike, rpy: ArrayLike) -> tuple[BodyPose, ...]:
        """K poses from (K, 3) positions [m] and (K, 3) roll, pitch, yaw [rad]: the same poses
        as K constructor calls, with the arrays checked once (a trajectory's samples)."""
        P = as_float_array("BodyPose.sequence positions", positions, (None, 3))
        A = as_float_array("BodyPose.sequence rpy", rpy, (None, 3))
        if len(P) != len(A):
            raise ShapeError(f"BodyPose.sequence: {len(P)} positions but {len(A)} rpy rows")
        # one vectorized pass for the rotations: rotation_from_rpy's products, and the same
        # sin and cos (the C library's), so the same matrices; each pose holds rows of three
        # read-only arrays of the sequence's own (their rows are read-only too)
        R = rotations_from_rpy(A)
        P, A = P.copy(), A.copy()
        for arr in (P, A, R):
            arr.setflags(write=False)
        new, put = object.__new__, object.__setattr__
        poses = []
        for k in range(len(P)):
            pose = new(cls)
            put(pose, "position", P[k])
            put(pose, "rpy", A[k])
            put(pose, "rotation", R[k])
            poses.append(pose)
        return tuple(poses)

    @classmethod
    def identity(cls) -> BodyPose:
        """The body at the world origin, level."""
        return cls(np.zeros(3), np.zeros(3))

    @classmethod
    def from_transform(cls, T: Any) -> BodyPose:
        """From a 4×4 homogeneous transform body → world."""
        m = as_float_array("transform", T, (4, 4))
        return cls(m[:3, 3], rpy_from_rotation(m[:3, :3]))

    @property
    def transform(self) -> FloatArray:
        """4×4 homogeneous transform body → world."""
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.position
        return _ro(T)

    def se3(self) -> Any:
        """The pose as a ``pinocchio.SE3``."""
        import pinocchio as pin

        return pin.SE3(np.array(self.rotation), np.array(self.position))

    def points_to_world(self, points_in_body: Any) -> FloatArray:
        """(..., 3) points in the body frame → world frame [m]."""
        p = np.asarray(points_in_body, dtype=np.float64)
        return p @ self.rotation.T + self.position

    def points_to_body(self, points_in_world: Any) -> FloatArray:
        """(..., 3) points in the world frame → body frame [m]."""
        p = np.asarray(points_in_world, dtype=np.float64)
        return (p - self.position) @ self.rotation

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, BodyPose):
            return NotImplemented
        return bool(
            np.array_equal(self.position, other.position) and np.array_equal(self.rpy, other.rpy)
        )

    __hash__ = None  # type: ignore[assignment]


class BodyPoses(Sequence[BodyPose]):
    """K body poses held as two arrays (a planned trajectory's samples): the poses of
    :meth:`BodyPose.sequence`, each made when it is first read (a control loop that sends
    the joint targets alone builds none). Equal to another sequence of the same poses.

    Attributes:
        positions: (K, 3) read-only [m].
        rpy: (K, 3) read-only roll, pitch, yaw [rad].
    """

    __slots__ = ("_poses", "positions", "rpy")

    positions: FloatArray
    rpy: FloatArray

    def __init__(self, positions: ArrayLike, rpy: ArrayLike) -> None:
        P = as_float_array("BodyPoses positions", positions, (None, 3))
        A = as_float_array("BodyPoses rpy", rpy, (None, 3))
        if len(P) != len(A):
            raise ShapeError(f"BodyPoses: {len(P)} positions but {len(A)} rpy rows")
        self.positions, self.rpy = P, A
        self._poses: list[BodyPose | None] = [None] * len(P)

    def __len__(self) -> int:
        return len(self._poses)

    @overload
    def __getitem__(self, k: int) -> BodyPose: ...

    @overload
    def __getitem__(self, k: slice) -> tuple[BodyPose, ...]: ...

    def __getitem__(self, k: int | slice) -> BodyPose | tuple[BodyPose, ...]:
        if isinstance(k, slice):
            return tuple(self[i] for i in range(*k.indices(len(self))))
        n = len(self._poses)
        i = operator.index(k)
        if not -n <= i < n:
            raise IndexError(f"pose {k} of {n}")
        i %= n
        pose = self._poses[i]
        if pose is None:  # the constructor's numbers, on rows of the arrays
            pose = self._poses[i] = BodyPose._of(self.positions[i], self.rpy[i])
        return pose

    def __eq__(self, other: object) -> bool:
        if isinstance(other, BodyPoses):
            return bool(
                np.array_equal(self.positions, other.positions)
                and np.array_equal(self.rpy, other.rpy)
            )
        if isinstance(other, Sequence) and not isinstance(other, str):
            return len(other) == len(self) and all(a == b for a, b in zip(self, other, strict=True))
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"BodyPoses({len(self)} poses)"
