"""Analytic coxa-femur-tibia kinematics: FK, IK and Jacobians, per configuration and batched.

For a leg mounted at m with yaw ψ (DESIGN.md, Conventions):
``foot = m + Rz(ψ+q0)·[c + f·cos q1 + t·cos(q1+q2), 0, −(f·sin q1 + t·sin(q1+q2))]``.

Two code paths compute the same functions. The scalar path serves one configuration: the
feet and the inverse are compiled passes over six legs (:func:`_feet_one`,
:func:`_inverse_one`: on small arrays every numpy call costs about a microsecond), the
arithmetic and order of the plain-``math`` loops they replaced, to the bit (the tests hold
them to those loops; ``math.hypot`` is Python's, :func:`~hexplan._jit.py_hypot`). The
vectorized path serves batches of N configurations. Tests check both against each other and
against Pinocchio.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from hexplan._jit import fma, helper, kernel, py_hypot
from hexplan._validation import FloatArray, StatusArray, as_float_array
from hexplan.errors import ShapeError
from hexplan.model.geometry import HexapodGeometry

__all__ = ["LegKinematics", "ReachStatus"]


class ReachStatus(IntEnum):
    """Why a leg's IK target is (not) reachable. Codes are stable; 0 means reachable."""

    REACHABLE = 0
    TOO_FAR = 1  # beyond femur + tibia from the femur joint
    TOO_CLOSE = 2  # inside |femur - tibia| of the femur joint
    COXA_LIMIT = 3
    FEMUR_LIMIT = 4
    TIBIA_LIMIT = 5
    NOT_CONVERGED = 6  # numerical IK only


_TOL = 1e-9  # [rad] slack on limit checks so a target at a limit counts as reachable


#: :attr:`LegKinematics.ik_arrays`: the eleven leg arrays :func:`_inverse_legs` takes.
IKArrays = tuple[
    FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray,
    FloatArray, FloatArray, FloatArray, FloatArray,
]  # fmt: skip


@dataclass(frozen=True, slots=True, eq=False)
class LegKinematics:
    """Per-leg constants of the analytic model, as arrays (the scalar passes read them as tables)."""

    mounts: FloatArray  # (6, 3) [m]
    yaws: FloatArray  # (6,) [rad]
    lengths: FloatArray  # (6, 3) [m]
    lower: FloatArray  # (6, 3) [rad]
    upper: FloatArray  # (6, 3) [rad]
    # each leg's constants for the compiled scalar passes: (ψ, cos ψ, sin ψ, lengths, mount,
    # lower, upper) (6, 15), and (ψ, lengths, mount) (6, 7)
    _leg_table: FloatArray
    _fk_table: FloatArray
    # the batched inverse's constants, computed once (the same values it computed per call)
    _cos_yaw: FloatArray
    _sin_yaw: FloatArray
    _ff: FloatArray  # femur²
    _tt: FloatArray  # tibia²
    _ft2: FloatArray  # 2 · femur · tibia
    _lower_tol: FloatArray  # limits widened by _TOL, per joint column
    _upper_tol: FloatArray

    @classmethod
    def from_geometry(cls, geometry: HexapodGeometry) -> LegKinematics:
        mounts, yaws = geometry.mount_positions, geometry.mount_yaws
        lengths, lower, upper = geometry.lengths, geometry.lower, geometry.upper
        legs = tuple(
            (
                float(yaws[i]),
                math.cos(float(yaws[i])),
                math.sin(float(yaws[i])),
                *(float(v) for v in lengths[i]),
                *(float(v) for v in mounts[i]),
                *(float(v) for v in lower[i]),
                *(float(v) for v in upper[i]),
            )
            for i in range(6)
        )
        fk = tuple((leg[0], leg[3], leg[4], leg[5], leg[6], leg[7], leg[8]) for leg in legs)
        f, t = lengths[:, 1], lengths[:, 2]
        return cls(
            mounts,
            yaws,
            lengths,
            lower,
            upper,
            np.array(legs, dtype=float),
            np.array(fk, dtype=float),
            np.cos(yaws),
            np.sin(yaws),
            f * f,
            t * t,
            2.0 * f * t,
            lower - _TOL,
            upper + _TOL,
        )

    @property
    def ik_arrays(self) -> IKArrays:
        """The leg arrays :func:`_inverse_legs` takes after the feet, in its order (mounts,
        cos ψ, sin ψ, lengths, femur², tibia², 2·femur·tibia, lower, upper and the limits
        widened by the slack), for kernels that solve the closed-form IK themselves."""
        return (
            self.mounts, self._cos_yaw, self._sin_yaw, self.lengths, self._ff, self._tt,
            self._ft2, self.lower, self.upper, self._lower_tol, self._upper_tol,
        )  # fmt: skip

    # ---------------------------------------------------------------- one configuration
    def foot_positions(self, q: FloatArray, *, name: str = "q") -> FloatArray:
        """(6, 3) joint angles [rad] → (6, 3) feet in the body frame [m], in one compiled pass
        (:func:`_feet_one`); raises NonFiniteError naming ``name`` where an angle is not
        finite."""
        out = np.empty((6, 3))
        if not _feet_one(q, self._fk_table, out):
            as_float_array(name, q, (6, 3))  # raises: an angle is not finite
        return out

    def joint_positions(self, q: FloatArray, *, name: str = "q") -> FloatArray:
        """(6, 3) joint angles → (6, 4, 3): coxa, femur, tibia joints and foot, body frame [m],
        in one compiled pass (:func:`_joints_one`); raises NonFiniteError naming ``name``
        where an angle is not finite."""
        out = np.empty((6, 4, 3))
        if not _joints_one(q, self._fk_table, out):
            as_float_array(name, q, (6, 3))  # raises: an angle is not finite
        return out

    def joint_positions_in_world(
        self, q: FloatArray, R: FloatArray, p: FloatArray, *, name: str = "q"
    ) -> FloatArray:
        """(6, 3) joint angles with the body at p (3,) turned by R (3, 3) → (6, 4, 3) joints
        and feet in the world [m]: :meth:`joint_positions`, then numpy's ``@ R.T + p``, in
        one compiled pass (:func:`_joints_one_world`); raises NonFiniteError naming ``name``
        where an angle is not finite."""
        out = np.empty((6, 4, 3))
        if not _joints_one_world(q, self._fk_table, R, p, out):
            as_float_array(name, q, (6, 3))  # raises: an angle is not finite
        return out

    def inverse(self, feet: FloatArray, *, name: str = "feet") -> tuple[FloatArray, StatusArray]:
        """(6, 3) feet in the body frame [m] → (q (6, 3) within limits [rad], status (6,) int).

        Up to four closed-form solutions are tried in order: coxa toward the foot or turned
        by π (foot behind the coxa axis), each with the tibia bent down (knee up) or up. The
        first within the joint limits wins; if none is, the first is returned clamped, with the
        reason it failed. One compiled pass (:func:`_inverse_one`); raises NonFiniteError
        naming ``name`` where a coordinate is not finite.
        """
        q, status = np.empty((6, 3)), np.empty(6, dtype=np.int8)
        if isinstance(feet, np.ndarray) and feet.flags.writeable:
            feet = feet.view()  # read-only, as most callers' feet: one compiled signature
            feet.flags.writeable = False
        if not _inverse_one(feet, self._leg_table, q, status):
            as_float_array(name, feet, (6, 3))  # raises: a coordinate is not finite
        return q, status

    # ---------------------------------------------------------------- batches
    def foot_positions_batch(self, q: FloatArray) -> FloatArray:
        """(N, 6, 3) joint angles [rad] → (N, 6, 3) feet in the body frame [m]."""
        c, f, t = self.lengths[:, 0], self.lengths[:, 1], self.lengths[:, 2]
        q1 = q[..., 1]
        q12 = q1 + q[..., 2]
        a = self.yaws + q[..., 0]
        r = c + f * np.cos(q1) + t * np.cos(q12)
        out = np.empty(q.shape)
        out[..., 0] = self.mounts[:, 0] + np.cos(a) * r
        out[..., 1] = self.mounts[:, 1] + np.sin(a) * r
        out[..., 2] = self.mounts[:, 2] - f * np.sin(q1) - t * np.sin(q12)
        return out

    def joint_positions_batch(self, q: FloatArray) -> FloatArray:
        """(N, 6, 3) joint angles → (N, 6, 4, 3): as :meth:`joint_positions`, vectorized."""
        c, f, t = self.lengths[:, 0], self.lengths[:, 1], self.lengths[:, 2]
        q1 = q[..., 1]
        q12 = q1 + q[..., 2]
        a = self.yaws + q[..., 0]
        ca, sa = np.cos(a), np.sin(a)
        r1 = c + f * np.cos(q1)
        z1 = self.mounts[:, 2] - f * np.sin(q1)
        r2 = r1 + t * np.cos(q12)
        out = np.empty((*q.shape[:-1], 4, 3))
        out[..., 0, :] = self.mounts
        for k, r in ((1, c), (2, r1), (3, r2)):
            out[..., k, 0] = self.mounts[:, 0] + ca * r
            out[..., k, 1] = self.mounts[:, 1] + sa * r
        out[..., 1, 2] = self.mounts[:, 2]
        out[..., 2, 2] = z1
        out[..., 3, 2] = z1 - t * np.sin(q12)
        return out

    def joint_positions_world(self, q: FloatArray, R: FloatArray, p: FloatArray) -> FloatArray:
        """(B, 6, 3) joint angles with the body at p (B, 3) turned by R (B, 3, 3) → (B, 6, 4, 3)
        :meth:`joint_positions_batch` moved to the world, in one compiled pass
        (:func:`_joints_world`: the same numbers as ``joints @ R.T + p`` in numpy)."""
        B = len(q)
        if np.shape(q) != (B, 6, 3) or np.shape(R) != (B, 3, 3) or np.shape(p) != (B, 3):
            raise ShapeError(
                f"joint_positions_world needs q (B, 6, 3), R (B, 3, 3), p (B, 3); got "
                f"{np.shape(q)}, {np.shape(R)}, {np.shape(p)}"
            )
        out = np.empty((B, 6, 4, 3))
        _joints_world(
            np.ascontiguousarray(q, dtype=float), self.mounts, self.yaws, self.lengths,
            np.ascontiguousarray(R, dtype=float), np.ascontiguousarray(p, dtype=float), out,
        )  # fmt: skip
        return out

    def inverse_batch(self, feet: FloatArray) -> tuple[FloatArray, StatusArray]:
        """(..., 6, 3) feet in the body frame [m] → (q (..., 6, 3) within limits, status
        (..., 6)).

        The same four candidates as :meth:`inverse`, in the same order, in one compiled pass
        (:func:`_inverse_legs`).
        """
        f = np.ascontiguousarray(feet, dtype=float)
        flat = f.reshape(-1, 6, 3)
        q = np.empty(flat.shape)
        status = np.empty(flat.shape[:2], dtype=np.int8)
        _inverse_legs(flat, *self.ik_arrays, q, status)
        return q.reshape(f.shape), status.reshape(f.shape[:-1])

    def inverse_clamped(self, feet: FloatArray, lower: FloatArray, upper: FloatArray) -> FloatArray:
        """``np.clip(inverse_batch(feet)[0], lower, upper)`` for feet (M, 6, 3) in the body
        frame [m], in one compiled pass (:func:`_inverse_clamped`): a trajectory's joint
        targets, never outside the limits."""
        f = np.ascontiguousarray(feet, dtype=float).reshape(-1, 6, 3)
        q = np.empty(f.shape)
        _inverse_clamped(f, self.ik_arrays, lower, upper, q, np.empty(f.shape[:2], dtype=np.int8))
        return q.reshape(np.shape(feet))

    def jacobians(self, q: FloatArray) -> FloatArray:
        """(..., 6, 3) joint angles → (..., 6, 3, 3) d foot (body frame) / d q, per leg."""
        c, f, t = self.lengths[:, 0], self.lengths[:, 1], self.lengths[:, 2]
        q1 = q[..., 1]
        q12 = q1 + q[..., 2]
        a = self.yaws + q[..., 0]
        ca, sa = np.cos(a), np.sin(a)
        c1, s1, c12, s12 = np.cos(q1), np.sin(q1), np.cos(q12), np.sin(q12)
        r = c + f * c1 + t * c12
        dr1 = -f * s1 - t * s12
        dr2 = -t * s12
        J = np.zeros((*q.shape, 3))
        J[..., 0, 0] = -sa * r
        J[..., 1, 0] = ca * r
        J[..., 0, 1] = ca * dr1
        J[..., 1, 1] = sa * dr1
        J[..., 2, 1] = -(f * c1 + t * c12)
        J[..., 0, 2] = ca * dr2
        J[..., 1, 2] = sa * dr2
        J[..., 2, 2] = -t * c12
        return J


@helper
def _finite(a: FloatArray) -> bool:
    """Whether every entry of a (6, 3) array is finite."""
    for leg in range(6):
        for j in range(3):
            if not math.isfinite(a[leg, j]):
                return False
    return True


@kernel
def _feet_one(q: FloatArray, fk: FloatArray, out: FloatArray) -> bool:
    """:meth:`LegKinematics.foot_positions` of one configuration q (6, 3) into out (6, 3),
    each leg ``m + Rz(ψ+q0)·[c + f·cos q1 + t·cos(q1+q2), 0, −(f·sin q1 + t·sin(q1+q2))]``
    with ``fk`` (6, 7) its (ψ, c, f, t, mx, my, mz); False, with out unwritten, where an
    angle is not finite."""
    if not _finite(q):
        return False
    for leg in range(6):
        psi, c, f, t = fk[leg, 0], fk[leg, 1], fk[leg, 2], fk[leg, 3]
        q1 = q[leg, 1]
        q12 = q1 + q[leg, 2]
        a = psi + q[leg, 0]
        r = c + f * math.cos(q1) + t * math.cos(q12)
        out[leg, 0] = fk[leg, 4] + math.cos(a) * r
        out[leg, 1] = fk[leg, 5] + math.sin(a) * r
        out[leg, 2] = fk[leg, 6] - f * math.sin(q1) - t * math.sin(q12)
    return True


@kernel
def _joints_one(q: FloatArray, fk: FloatArray, out: FloatArray) -> bool:
    """:meth:`LegKinematics.joint_positions` of one configuration q (6, 3) into out
    (6, 4, 3): each leg's mount, femur and tibia joints and foot (``fk`` as
    :func:`_feet_one`'s); False, with out unwritten, where an angle is not finite."""
    if not _finite(q):
        return False
    for leg in range(6):
        psi, c, f, t = fk[leg, 0], fk[leg, 1], fk[leg, 2], fk[leg, 3]
        mx, my, mz = fk[leg, 4], fk[leg, 5], fk[leg, 6]
        q1 = q[leg, 1]
        q12 = q1 + q[leg, 2]
        a = psi + q[leg, 0]
        ca, sa = math.cos(a), math.sin(a)
        r1 = c + f * math.cos(q1)
        z1 = mz - f * math.sin(q1)
        r2 = r1 + t * math.cos(q12)
        out[leg, 0, 0], out[leg, 0, 1], out[leg, 0, 2] = mx, my, mz
        out[leg, 1, 0], out[leg, 1, 1], out[leg, 1, 2] = mx + ca * c, my + sa * c, mz
        out[leg, 2, 0], out[leg, 2, 1], out[leg, 2, 2] = mx + ca * r1, my + sa * r1, z1
        out[leg, 3, 0], out[leg, 3, 1] = mx + ca * r2, my + sa * r2
        out[leg, 3, 2] = z1 - t * math.sin(q12)
    return True


@kernel
def _joints_one_world(
    q: FloatArray, fk: FloatArray, R: FloatArray, p: FloatArray, out: FloatArray
) -> bool:
    """:func:`_joints_one` of q (6, 3) moved to the world by R (3, 3) and p (3,) into out
    (6, 4, 3), as numpy's ``joints @ R.T + p`` rounds it (:func:`~hexplan._jit.fma`'s chain,
    as :func:`_joints_world`); False, with out unwritten, where an angle is not finite."""
    body = np.empty((6, 4, 3))
    if not _joints_one(q, fk, body):
        return False
    for leg in range(6):
        for k in range(4):
            for j in range(3):
                acc = fma(body[leg, k, 0], R[j, 0], 0.0)
                acc = fma(body[leg, k, 1], R[j, 1], acc)
                out[leg, k, j] = fma(body[leg, k, 2], R[j, 2], acc) + p[j]
    return True


@helper
def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


@helper
def _limit_violation(q0: float, q1: float, q2: float, legs: FloatArray, leg: int) -> int:
    """The ReachStatus of angles against a leg's limits (``legs`` columns 9-14, with _TOL's
    slack): the first joint out of them, coxa first, or 0."""
    if q0 < legs[leg, 9] - _TOL or q0 > legs[leg, 12] + _TOL:
        return 3  # ReachStatus.COXA_LIMIT
    if q1 < legs[leg, 10] - _TOL or q1 > legs[leg, 13] + _TOL:
        return 4  # ReachStatus.FEMUR_LIMIT
    if q2 < legs[leg, 11] - _TOL or q2 > legs[leg, 14] + _TOL:
        return 5  # ReachStatus.TIBIA_LIMIT
    return 0


@kernel
def _inverse_one(
    feet: FloatArray, legs: FloatArray, q_out: FloatArray, status: StatusArray
) -> bool:
    """:meth:`LegKinematics.inverse` of one set of feet (6, 3) into q_out (6, 3) and status
    (6,), ``legs`` (6, 15) each leg's (ψ, cos ψ, sin ψ, c, f, t, mount, lower, upper).

    First the fast path: the first candidate (coxa toward the foot, knee up), taken where it
    is within the limits up to _TOL and clamped. Else every candidate in order, the coxa
    toward the foot or turned by π, each with the tibia bent down or up (its femur angle
    wrapped into [-π, π)): the first within the limits, clamped, else the first, clamped,
    with its reason. False, with nothing written, where a coordinate is not finite."""
    if not _finite(feet):
        return False
    pi = math.pi
    two_pi = 2.0 * pi
    for leg in range(6):
        cpsi, spsi, c, f, t = legs[leg, 1], legs[leg, 2], legs[leg, 3], legs[leg, 4], legs[leg, 5]
        l0, l1, l2, u0, u1, u2 = (
            legs[leg, 9], legs[leg, 10], legs[leg, 11], legs[leg, 12], legs[leg, 13], legs[leg, 14]
        )  # fmt: skip
        dx = feet[leg, 0] - legs[leg, 6]
        dy = feet[leg, 1] - legs[leg, 7]
        y = legs[leg, 8] - feet[leg, 2]  # depth below the mount [m], downward positive
        lx = cpsi * dx + spsi * dy
        ly = cpsi * dy - spsi * dx
        q0 = math.atan2(ly, lx)
        rho = py_hypot(lx, ly)
        x = rho - c
        D = (x * x + y * y - f * f - t * t) / (2.0 * f * t)
        if -1.0 <= D and D <= 1.0:
            q2 = math.acos(D)
            q1 = math.atan2(y, x) - math.atan2(t * math.sqrt(1.0 - D * D), f + t * D)
            if q1 < -pi:
                q1 += two_pi
            if (
                l0 - _TOL <= q0 and q0 <= u0 + _TOL
                and l1 - _TOL <= q1 and q1 <= u1 + _TOL
                and l2 - _TOL <= q2 and q2 <= u2 + _TOL
            ):  # fmt: skip
                q_out[leg, 0], q_out[leg, 1], q_out[leg, 2] = (
                    _clip(q0, l0, u0), _clip(q1, l1, u1), _clip(q2, l2, u2)
                )  # fmt: skip
                status[leg] = 0
                continue
        found, first = False, -1
        fq0 = fq1 = fq2 = 0.0
        for flip in range(2):
            if flip == 0:
                qc, x = q0, rho - c
            else:
                qc, x = (q0 - pi if q0 > 0.0 else q0 + pi), -rho - c
            D = (x * x + y * y - f * f - t * t) / (2.0 * f * t)
            st = 0
            if D > 1.0:
                st, D = 1, 1.0  # ReachStatus.TOO_FAR
            elif D < -1.0:
                st, D = 2, -1.0  # ReachStatus.TOO_CLOSE
            q2 = math.acos(D)
            base = math.atan2(y, x)
            off = math.atan2(t * math.sqrt(1.0 - D * D), f + t * D)
            for bend in range(2):
                q1 = (base - off if bend == 0 else base + off) + pi
                q1 = q1 % two_pi - pi  # Python's float modulo: the sign of 2π
                q2s = q2 if bend == 0 else -q2
                v = st if st != 0 else _limit_violation(qc, q1, q2s, legs, leg)
                if v == 0:
                    q_out[leg, 0], q_out[leg, 1], q_out[leg, 2] = (
                        _clip(qc, l0, u0), _clip(q1, l1, u1), _clip(q2s, l2, u2)
                    )  # fmt: skip
                    status[leg] = 0
                    found = True
                    break
                if first < 0:
                    first, fq0, fq1, fq2 = v, qc, q1, q2s
            if found:
                break
        if not found:
            q_out[leg, 0], q_out[leg, 1], q_out[leg, 2] = (
                _clip(fq0, l0, u0), _clip(fq1, l1, u1), _clip(fq2, l2, u2)
            )  # fmt: skip
            status[leg] = first
    return True


@kernel
def _joints_world(
    q: FloatArray,
    mounts: FloatArray,
    yaws: FloatArray,
    lengths: FloatArray,
    R: FloatArray,
    p: FloatArray,
    out: FloatArray,
) -> None:
    """:meth:`LegKinematics.joint_positions_world`: per body, every leg's joints in its frame
    (:meth:`LegKinematics.joint_positions_batch`'s arithmetic), then R · x + p (numpy's
    (24, 3) @ R.T product: :func:`~hexplan._jit.fma`'s chain)."""
    body = np.empty((4, 3))
    for b in range(q.shape[0]):
        for leg in range(6):
            c, f, t = lengths[leg, 0], lengths[leg, 1], lengths[leg, 2]
            mx, my, mz = mounts[leg, 0], mounts[leg, 1], mounts[leg, 2]
            q1 = q[b, leg, 1]
            q12 = q1 + q[b, leg, 2]
            a = yaws[leg] + q[b, leg, 0]
            ca, sa = math.cos(a), math.sin(a)
            r1 = c + f * math.cos(q1)
            z1 = mz - f * math.sin(q1)
            r2 = r1 + t * math.cos(q12)
            body[0, 0], body[0, 1], body[0, 2] = mx, my, mz
            body[1, 0], body[1, 1], body[1, 2] = mx + ca * c, my + sa * c, mz
            body[2, 0], body[2, 1], body[2, 2] = mx + ca * r1, my + sa * r1, z1
            body[3, 0], body[3, 1], body[3, 2] = mx + ca * r2, my + sa * r2, z1 - t * math.sin(q12)
            for k in range(4):
                for j in range(3):
                    acc = fma(body[k, 0], R[b, j, 0], 0.0)
                    acc = fma(body[k, 1], R[b, j, 1], acc)
                    out[b, leg, k, j] = fma(body[k, 2], R[b, j, 2], acc) + p[b, j]


@kernel
def _inverse_legs(
    feet: FloatArray,
    mounts: FloatArray,
    cos_yaw: FloatArray,
    sin_yaw: FloatArray,
    lengths: FloatArray,
    ff: FloatArray,
    tt: FloatArray,
    ft2: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    lower_tol: FloatArray,
    upper_tol: FloatArray,
    q_out: FloatArray,
    status: StatusArray,
) -> None:
    """:meth:`LegKinematics.inverse_batch` on feet (M, 6, 3) into q_out (M, 6, 3) and status
    (M, 6): per leg, the four candidates in order, the first within the limits (widened by
    _TOL) clamped to them, else the first candidate clamped, with its reason."""
    pi, two_pi = math.pi, 2.0 * math.pi
    q = np.empty(3)
    for m in range(feet.shape[0]):
        for leg in range(6):
            c, f, t = lengths[leg, 0], lengths[leg, 1], lengths[leg, 2]
            d0 = feet[m, leg, 0] - mounts[leg, 0]
            d1 = feet[m, leg, 1] - mounts[leg, 1]
            d2 = feet[m, leg, 2] - mounts[leg, 2]
            lx = cos_yaw[leg] * d0 + sin_yaw[leg] * d1
            ly = cos_yaw[leg] * d1 - sin_yaw[leg] * d0
            y = -d2
            q0 = math.atan2(ly, lx)
            rho = math.hypot(lx, ly)
            found = False
            for flip in range(2):
                if flip:
                    qc = q0 - pi if q0 > 0.0 else q0 + pi
                    x = -rho - c
                else:
                    qc, x = q0, rho - c
                D = (x * x + y * y - ff[leg] - tt[leg]) / ft2[leg]
                reach = 1 if D > 1.0 else 2 if D < -1.0 else 0  # ReachStatus TOO_FAR, TOO_CLOSE
                q2 = math.acos(min(max(D, -1.0), 1.0))
                base = math.atan2(y, x)
                off = math.atan2(t * math.sin(q2), f + t * math.cos(q2))
                for sign in (1.0, -1.0):
                    q[0], q[1], q[2] = qc, (base - sign * off + pi) % two_pi - pi, sign * q2
                    v = reach
                    if v == 0:
                        for j in (2, 1, 0):  # the lowest joint index names the violation
                            if q[j] < lower_tol[leg, j] or q[j] > upper_tol[leg, j]:
                                v = 3 + j  # ReachStatus COXA_LIMIT, FEMUR_LIMIT, TIBIA_LIMIT
                    if (flip == 0 and sign == 1.0) or v == 0:
                        for j in range(3):
                            q_out[m, leg, j] = min(max(q[j], lower[leg, j]), upper[leg, j])
                        status[m, leg] = v
                    if v == 0:
                        found = True
                        break
                if found:
                    break


@helper
def np_clip(v: float, lo: float, hi: float) -> float:
    """``np.clip`` of one float: numpy's maximum with ``lo``, then minimum with ``hi``, a NaN
    kept (``_NPY_CLIP``'s order and ties)."""
    if math.isnan(v):
        return v
    t = v if v > lo else lo
    if math.isnan(t):
        return t
    return t if t < hi else hi


@kernel
def _inverse_clamped(
    feet: FloatArray,
    arrays: tuple[FloatArray, ...],
    lower: FloatArray,
    upper: FloatArray,
    q: FloatArray,
    status: StatusArray,
) -> None:
    """:func:`_inverse_legs` of feet (M, 6, 3) (its arrays in ``arrays``, as
    :meth:`LegKinematics.clamped_batch` gives them) into q (M, 6, 3), then ``np.clip(q,
    lower, upper)`` (6, 3) in place; the status into ``status`` (M, 6)."""
    mounts, cos_yaw, sin_yaw, lengths, ff, tt, ft2, lo, up, lo_tol, up_tol = arrays
    _inverse_legs(
        feet, mounts, cos_yaw, sin_yaw, lengths, ff, tt, ft2, lo, up, lo_tol, up_tol, q, status
    )
    for m in range(q.shape[0]):
        for leg in range(6):
            for j in range(3):
                q[m, leg, j] = np_clip(q[m, leg, j], lower[leg, j], upper[leg, j])
