"""Leg odometry: the body's pose from the measured joint angles, on a robot with no other
pose sensor (the servo robot through :mod:`hexplan.hw`).

A foot that stands does not move in the world. Each update puts the measured feet in the body
(forward kinematics of the joints read back) and finds the rigid motion that carries the
standing feet's body-frame positions onto where they stood in the world (Kabsch's
least-squares fit, three feet or more): that is the body's pose. Every foot's world position
is then read through it, so a foot that has just landed stands where it landed at the next
update. An IMU's roll and pitch, where there is one, replace the fit's (they do not drift);
the yaw and the position are the fit's. Like any odometry it drifts where the standing feet
move: it holds each foot sphere's centre, and a sphere rolls and slips under the push. In
pybullet the standing feet's centres go back 2.2 mm a step on level ground (median; the
sphere's forward roll is the smaller part), so the estimate runs ahead of the body: 5-8 % of
the distance walked on level ground and an 80 mm step, and far more where the feet slide on
the paper's 33° slope (``benchmarks/odometry.py``).

``GaitPlanner.run`` takes :meth:`LegOdometry.observer` as its ``observe`` (``imu``, where
the robot has one, returns its roll and pitch)::

    odometry = LegOdometry(robot, start_body, driver.read().q)
    planner.run(driver, odometry.observer(driver, planner, imu=imu), target_x=1.0)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from hexplan._validation import FloatArray, as_float_array
from hexplan.errors import InvalidInputError
from hexplan.model.backend import JointBackend
from hexplan.model.geometry import BodyPose, rotation_from_rpy, rpy_from_rotation
from hexplan.model.hexapod import Hexapod

__all__ = ["LegOdometry"]

#: The least spread of the standing feet across their line, relative to along it, for the
#: fit to fix the rotation about that line (three feet in a row fix none).
_COLLINEAR = 1e-6


class _Planned(Protocol):
    """What :meth:`LegOdometry.observer` reads of a planner: its last plan (or None)."""

    @property
    def last_plan(self) -> Any: ...


class LegOdometry:
    """The body's pose from the measured joints, the standing feet held where they stand.

    Args:
        robot: The kinematic model.
        body: The body's pose in the world at the start.
        q: The measured joint angles (6, 3) at the start [rad]: the feet are where they put
            them from ``body``.
    """

    def __init__(self, robot: Hexapod, body: BodyPose, q: Any) -> None:
        if not isinstance(body, BodyPose):
            raise InvalidInputError(f"LegOdometry needs a BodyPose, got {type(body).__name__}")
        self.robot = robot
        self._body = body
        self._feet: FloatArray = robot.foot_positions(q, body)

    @property
    def body(self) -> BodyPose:
        """The latest estimate of the body's pose."""
        return self._body

    @property
    def feet(self) -> FloatArray:
        """(6, 3) where the latest estimate puts the feet in the world [m] (a copy)."""
        return self._feet.copy()

    def update(
        self, q: Any, support: Any, *, roll_pitch: Any = None
    ) -> tuple[BodyPose, FloatArray]:
        """The body's pose and the feet in the world (6, 3) after the joints moved to ``q``
        (6, 3) [rad] with the legs ``support`` (6,) bool standing since the last update (at
        least three, not in a row). ``roll_pitch``: an IMU's roll and pitch [rad], used in
        place of the fit's. Raises, and keeps the last estimate, on a bad input."""
        stand = np.asarray(support, dtype=bool).reshape(-1)
        if stand.shape != (6,):
            raise InvalidInputError(f"support must be (6,) bool, got shape {stand.shape}")
        if stand.sum() < 3:
            raise InvalidInputError(
                f"leg odometry needs three standing feet or more, got legs {np.flatnonzero(stand).tolist()}"
            )
        in_body = self.robot.foot_positions_in_body(q)  # (its checks: finite, (6, 3))
        R, p = _fit(in_body[stand], self._feet[stand])
        if roll_pitch is not None:
            rp = as_float_array("roll_pitch", roll_pitch, (2,))
            yaw = float(rpy_from_rotation(R)[2])
            R = rotation_from_rpy((float(rp[0]), float(rp[1]), yaw))
            # the translation that fits best with that rotation: the centroids' offset
            p = self._feet[stand].mean(axis=0) - R @ in_body[stand].mean(axis=0)
        body = BodyPose(p, rpy_from_rotation(R))
        self._body = body
        self._feet = body.points_to_world(in_body)
        return body, self._feet.copy()

    def observer(
        self,
        backend: JointBackend,
        planner: _Planned,
        *,
        imu: Callable[[], Any] | None = None,
    ) -> Callable[[], tuple[BodyPose, FloatArray]]:
        """``GaitPlanner.run``'s ``observe``: reads the joints from ``backend`` and updates
        with the legs the planner's last step stood on (all six before its first).

        Args:
            backend: Where the joints are read back (``read().q``).
            planner: The planner that walks (its ``last_plan`` says which legs stood).
            imu: Returns the body's roll and pitch [rad] now, as an IMU measures them; they
                replace the fit's at every update (:meth:`update`'s ``roll_pitch``).
        """

        def observe() -> tuple[BodyPose, FloatArray]:
            plan = planner.last_plan
            support = np.ones(6, dtype=bool) if plan is None else plan.action.phase.support
            q = backend.read().q
            return self.update(q, support, roll_pitch=None if imu is None else imu())

        return observe


def _fit(P: FloatArray, W: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The rotation R (3, 3) and translation p (3,) that carry the points P (n, 3) onto W
    (n, 3) best in least squares (Kabsch: the SVD of their cross-covariance, no reflection);
    raises where the points lie in a row (the rotation about that line is not fixed)."""
    pc, wc = P.mean(axis=0), W.mean(axis=0)
    A, B = P - pc, W - wc
    spread: NDArray[np.float64] = np.linalg.svd(A, compute_uv=False)
    if not (spread[0] > 0 and spread[1] > _COLLINEAR * spread[0]):
        raise InvalidInputError("the standing feet lie in a row: their fit fixes no rotation")
    U, _, Vt = np.linalg.svd(A.T @ B)
    d = 1.0 if np.linalg.det(Vt.T @ U.T) > 0 else -1.0
    R: FloatArray = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    if not math.isfinite(float(R.sum())):
        raise InvalidInputError("the standing feet's fit is not finite")
    return R, wc - R @ pc
