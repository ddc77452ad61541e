"""The batched quasi-static simulator: N robots, each on its own terrain, one gait step each per
call, in vectorized numpy.

It is the quasi-static step of :mod:`hexplan.sim.quasistatic` — the one implementation:
:class:`~hexplan.sim.quasistatic.QuasiStaticSimulator` runs it with N = 1 — so a single robot
and a batch get the same outcomes, margins and poses. The checks, in the order the reasons
report them: the action (footholds finite and on the map), the support margin at both ends of
the body's motion (after the posture optimizer where the margin is thin), the stance legs'
reach along the motion, every leg's reach at every swing sample, the lower legs against the
terrain at every sample (eq. 18, or FCL) and the hips and thighs (capsules), the body's
underside. Only the posture optimizer runs
per robot (one warm OSQP workspace, for the robots whose margin is thin).

A step whose checks all pass without the posture optimizer, the common case, runs in one
compiled pass (:func:`_clear_steps`: the same kernels on the same numbers, in the same
order); the numpy step takes every other robot and says why its step fails. A planner's dry
run of one robot costs some 80 µs that way instead of 600.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexplan._jit import fma, helper, kernel
from hexplan._validation import FloatArray, finite
from hexplan.errors import InvalidInputError
from hexplan.model.geometry import BodyPose, rotation_into, rotations_from_rpy
from hexplan.model.hexapod import Hexapod
from hexplan.model.kinematics import ReachStatus, _inverse_legs, _joints_world
from hexplan.phase.posture import PostureConfig, PostureOptimizer
from hexplan.phase.stability import GRAVITY, _margins, stability_margins
from hexplan.phase.swing import _path_ground, _profile, _shape, swing_paths
from hexplan.sim.quasistatic import Outcome, QuasiStaticConfig, RobotState, StepResult
from hexplan.terrain.batch import KernelArrays, TerrainBatch, height_on
from hexplan.terrain.collision import (
    LegTerrainCollision,
    _legs_hit,
    default_foot_exclusion,
    leg_collision_batch,
    leg_penetration_batch,
)
from hexplan.terrain.surface import Terrain

__all__ = ["OUTCOMES", "BatchQuasiStaticSimulator", "BatchState", "BatchStepResult"]

#: Outcome codes of a batch: ``OUTCOMES[code]``.
OUTCOMES: tuple[Outcome, ...] = tuple(Outcome)
_CODE = {o: np.int8(i) for i, o in enumerate(OUTCOMES)}
_Profile = tuple[FloatArray, FloatArray, FloatArray]
_ClearArgs = tuple[FloatArray, tuple[FloatArray, ...], _Profile, FloatArray]
_FAILED = np.array([o.failed for o in OUTCOMES])


@kernel
def _sample_poses(
    A_pos: FloatArray,
    B_pos: FloatArray,
    A_rpy: FloatArray,
    B_rpy: FloatArray,
    ts: FloatArray,
    feet: FloatArray,
    paths: FloatArray,
    swing: NDArray[np.bool_],
    P: FloatArray,
    rp: FloatArray,
    R: FloatArray,
    in_body: FloatArray,
) -> None:
    """M bodies moving from A to B (positions and rpy (M, 3)) at the times ts (n,): their
    positions P and rpy rp (M, n, 3) and rotations R (M, n, 3, 3) there, and every foot in
    the body frame into in_body (M, n, 6, 3): the stance feet where they stand (feet
    (M, 6, 3)), the swing feet along their paths (M, 6, n, 3). numpy's ``(f − P) @ R``
    product as :func:`~hexplan._jit.fma`'s chain."""
    for m in range(P.shape[0]):
        for k in range(ts.shape[0]):
            t = ts[k]
            for j in range(3):
                P[m, k, j] = A_pos[m, j] + t * (B_pos[m, j] - A_pos[m, j])
                rp[m, k, j] = A_rpy[m, j] + t * (B_rpy[m, j] - A_rpy[m, j])
            rotation_into(rp[m, k, 0], rp[m, k, 1], rp[m, k, 2], R[m, k])
            for leg in range(6):
                f = paths[m, leg, k] if swing[m, leg] else feet[m, leg]
                v0, v1, v2 = f[0] - P[m, k, 0], f[1] - P[m, k, 1], f[2] - P[m, k, 2]
                for j in range(3):
                    acc = fma(v1, R[m, k, 1, j], fma(v0, R[m, k, 0, j], 0.0))
                    in_body[m, k, leg, j] = fma(v2, R[m, k, 2, j], acc)


@kernel
def _into_body(feet: FloatArray, pos: FloatArray, rpy: FloatArray, out: FloatArray) -> None:
    """Feet (N, 6, 3) in the world into the frames of bodies at pos, rpy (N, 3), into out."""
    R = np.empty((3, 3))
    for m in range(pos.shape[0]):
        rotation_into(rpy[m, 0], rpy[m, 1], rpy[m, 2], R)
        for leg in range(feet.shape[1]):
            v0, v1, v2 = (
                feet[m, leg, 0] - pos[m, 0],
                feet[m, leg, 1] - pos[m, 1],
                feet[m, leg, 2] - pos[m, 2],
            )
            for j in range(3):
                out[m, leg, j] = fma(v2, R[2, j], fma(v1, R[1, j], fma(v0, R[0, j], 0.0)))


@kernel
def _underside_gaps(
    T: KernelArrays,
    env: NDArray[np.intp],
    pos: FloatArray,
    rpy: FloatArray,
    points: FloatArray,
    gap: FloatArray,
) -> None:
    """Per body (on terrain env (M,), at pos, rpy (M, 3)), the least height of the points
    (K, 3) of its underside (body frame) over the terrain under them [m] (inf where none is
    over the map) into gap (M,): numpy's ``points @ R.T + pos`` and bilinear heights."""
    R, w = np.empty((3, 3)), np.empty(3)
    for m in range(pos.shape[0]):
        rotation_into(rpy[m, 0], rpy[m, 1], rpy[m, 2], R)
        low = math.inf
        for k in range(points.shape[0]):
            for j in range(3):
                acc = fma(points[k, 1], R[j, 1], fma(points[k, 0], R[j, 0], 0.0))
                w[j] = fma(points[k, 2], R[j, 2], acc) + pos[m, j]
            g = height_on(T, env[m], w[0], w[1])
            if not math.isnan(g):
                low = min(low, w[2] - g)
        gap[m] = low


@kernel
def _plane_fit(feet: FloatArray, c: FloatArray, g: FloatArray, ok: NDArray[np.bool_]) -> None:
    """Per robot, the feet's (N, 6, 3) centroid into c (N, 3) and the gradient of their
    least-squares plane z = a + gx·x + gy·y into g (N, 2); ok (N,) False where the feet lie
    on a line (g is then 0: the caller solves those). numpy's sums, in its order."""
    for m in range(feet.shape[0]):
        f = feet[m]
        for j in range(3):
            acc = f[0, j]
            for k in range(1, 6):
                acc += f[k, j]
            c[m, j] = acc / 6
        sxx = sxy = syy = sxz = syz = 0.0
        for k in range(6):
            dx, dy, z = f[k, 0] - c[m, 0], f[k, 1] - c[m, 1], f[k, 2]
            if k == 0:
                sxx, sxy, syy, sxz, syz = dx * dx, dx * dy, dy * dy, dx * z, dy * z
            else:
                sxx += dx * dx
                sxy += dx * dy
                syy += dy * dy
                sxz += dx * z
                syz += dy * z
        det = sxx * syy - sxy * sxy
        ok[m] = det > 1e-12 * max(sxx * syy, 1e-30)
        g[m, 0] = (syy * sxz - sxy * syz) / det if ok[m] else 0.0
        g[m, 1] = (sxx * syz - sxy * sxz) / det if ok[m] else 0.0


@kernel
def _level_pose(
    c: FloatArray,
    g: FloatArray,
    yaw: FloatArray,
    limit: float,
    rise: float,
    pos: FloatArray,
    rpy: FloatArray,
) -> None:
    """Bodies ``rise`` [m] above the centroids c (N, 3), pitched and rolled to the planes'
    gradients g (N, 2) along and across each heading yaw (N,) (within ±limit), into pos and
    rpy (N, 3)."""
    for m in range(c.shape[0]):
        cy, sy = math.cos(yaw[m]), math.sin(yaw[m])
        along = cy * g[m, 0] + sy * g[m, 1]
        across = -sy * g[m, 0] + cy * g[m, 1]
        pos[m, 0], pos[m, 1], pos[m, 2] = c[m, 0], c[m, 1], c[m, 2] + rise
        rpy[m, 0] = min(max(math.atan(across), -limit), limit)
        rpy[m, 1] = min(max(-math.atan(along), -limit), limit)
        rpy[m, 2] = yaw[m]


@helper
def _projected_margins(
    feet: FloatArray,
    com: FloatArray,
    S: NDArray[np.bool_],
    p: FloatArray,
    q: FloatArray,
    out: FloatArray,
) -> None:
    """:func:`~hexplan.phase.stability.stability_margins` under the default gravity of K
    stances (feet (K, 6, 3), centres of mass (K, 3), supports (K, 6)) into out (K,): the
    projection onto the ground plane is ``@ _DEFAULT_BASIS`` ((1, 0, 0) and (−0, 1, 0) as
    columns), whose products round as x + 0 and y + 0 in OpenBLAS's sums (from zero, a
    fused chain or a plain one), then :func:`~hexplan.phase.stability._margins`; p (K, 6, 2)
    and q (K, 2) are scratch."""
    for k in range(feet.shape[0]):
        for leg in range(6):
            p[k, leg, 0], p[k, leg, 1] = feet[k, leg, 0] + 0.0, feet[k, leg, 1] + 0.0
        q[k, 0], q[k, 1] = com[k, 0] + 0.0, com[k, 1] + 0.0
    _margins(p, q, S, out)


@kernel
def _clear_steps(
    T: KernelArrays,
    box: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    kin: tuple[FloatArray, ...],
    feet: FloatArray,
    pos: FloatArray,
    rpy: FloatArray,
    S: NDArray[np.bool_],
    F: FloatArray,
    settings: FloatArray,
    ts: FloatArray,
    profile: tuple[FloatArray, FloatArray, FloatArray],
    radius: FloatArray,
    tol_mode: int,
    tolerate: NDArray[np.bool_],
    underside: FloatArray,
    done: NDArray[np.bool_],
    B_pos: FloatArray,
    B_rpy: FloatArray,
    margin: FloatArray,
    touching: NDArray[np.bool_],
    paths: FloatArray,
    new_feet: FloatArray,
    q_new: FloatArray,
    half: int,
    unreached: NDArray[np.int8],
    unreached_at: NDArray[np.intp],
    statuses: NDArray[np.int8],
) -> None:
    """:meth:`BatchQuasiStaticSimulator.step` for the robots whose step passes every check
    without the posture optimizer (``done`` (N,) True for them, their results written): the
    same checks on the same numbers, in one pass. A robot it leaves (False) fails a check,
    needs the posture optimizer, or has its feet on a line or a held leg touching the
    terrain; the numpy step takes it, and writes its reason, except where its step fails
    for reach alone (``unreached`` (N,) 1: a stance leg at the start, halfway or the end, the
    first of these poses where one fails; 2: any leg at a swing sample, the first): then the
    sample (``unreached_at``), every leg's IK status there (``statuses`` (N, 6)), the margin,
    the planned body and the swing paths (NaN for 1) are written, for the numpy step's
    reason. The samples ``ts`` hold t = ½ at index ``half`` (the stance legs' reach halfway
    is read from it).

    ``box``: each terrain's x and y bounds (ox, oy, x_max, y_max (N,)); ``kin``:
    :func:`~hexplan.model.kinematics._inverse_legs`' and ``_joints_world``'s leg arrays;
    ``settings``: max pitch, rise, posture (0 never, 1 when needed, 2 always), posture margin,
    required margin, collision (0 none, 1 segment), the foot exclusion, swing clearance,
    set-down, the last sample before it; ``tol_mode``: the legs tolerated (0 none, 1 those the
    check finds at the start, 2 the given legs ``tolerate`` (N, 6)); ``profile``: the swing's s, h and fine (:func:`_profile`); the
    outputs as :class:`BatchStepResult` holds them (``paths`` (N, 6, n, 3) NaN where no path).
    """
    mounts, cos_yaw, sin_yaw, lengths, ff, tt, ft2, lower, upper, lo_tol, up_tol, yaws = kin
    ox, oy, x_max, y_max = box
    s, h, fine = profile
    max_pitch, rise, posture, posture_margin, required = (
        settings[0], settings[1], int(settings[2]), settings[3], settings[4]
    )  # fmt: skip
    collide, exclusion, clearance, set_down = (
        settings[5] > 0, settings[6], settings[7], settings[8]
    )  # fmt: skip
    last = int(settings[9])
    n = ts.shape[0]
    N = pos.shape[0]
    nf = np.empty((1, 6, 3))
    c, g, ok = np.empty((1, 3)), np.empty((1, 2)), np.empty(1, dtype=np.bool_)
    yaw, bp, br = np.empty(1), np.empty((1, 3)), np.empty((1, 3))
    two_feet, two_com = np.empty((2, 6, 3)), np.empty((2, 3))
    two_S = np.empty((2, 6), dtype=np.bool_)
    p2, q2, m2 = np.empty((2, 6, 2)), np.empty((2, 2)), np.empty(2)
    a, b = np.empty((1, 3)), np.empty((1, 3))
    ground, path = np.empty((1, fine.shape[0])), np.empty((1, n, 3))
    env1 = np.empty(1, dtype=np.intp)
    P, rp = np.empty((1, n, 3)), np.empty((1, n, 3))
    R, in_body = np.empty((1, n, 3, 3)), np.empty((1, n, 6, 3))
    qs, status = np.empty((n, 6, 3)), np.empty((n, 6), dtype=np.int8)
    world, hits = np.empty((n, 6, 4, 3)), np.empty((n, 6), dtype=np.bool_)
    envn = np.empty(n, dtype=np.intp)
    gap = np.empty(1)
    fb, q1, st1 = np.empty((1, 6, 3)), np.empty((1, 6, 3)), np.empty((1, 6), dtype=np.int8)
    all_S = np.ones((1, 6), dtype=np.bool_)
    p1, qq1, m1 = np.empty((1, 6, 2)), np.empty((1, 2)), np.empty(1)
    for m in range(N):
        done[m] = False
        unreached[m] = 0
        finite = True  # (the numpy step says what is not)
        for j in range(3):
            finite = finite and math.isfinite(pos[m, j]) and math.isfinite(rpy[m, j])
            for leg in range(6):
                finite = finite and math.isfinite(feet[m, leg, j])
        if not finite:
            continue
        # the action: every swing leg on a finite foothold on its map
        clear = True
        for leg in range(6):
            if S[m, leg]:
                for j in range(3):
                    nf[0, leg, j] = feet[m, leg, j]
                continue
            x, y, z = F[m, leg, 0], F[m, leg, 1], F[m, leg, 2]
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
                clear = False
            elif not (x >= ox[m] and x <= x_max[m] and y >= oy[m] and y <= y_max[m]):
                clear = False
            nf[0, leg, 0], nf[0, leg, 1], nf[0, leg, 2] = x, y, z
        if not clear:
            continue
        # the body over the new feet
        _plane_fit(nf, c, g, ok)
        if not ok[0]:
            continue
        yaw[0] = rpy[m, 2]
        _level_pose(c, g, yaw, max_pitch, rise, bp, br)
        # the margins at both ends, the old feet and supports
        for j in range(3):
            two_com[0, j], two_com[1, j] = pos[m, j], bp[0, j]
        for leg in range(6):
            two_S[0, leg] = two_S[1, leg] = S[m, leg]
            for j in range(3):
                two_feet[0, leg, j] = two_feet[1, leg, j] = feet[m, leg, j]
        _projected_margins(two_feet, two_com, two_S, p2, q2, m2)
        least = min(m2[0], m2[1])
        if posture == 2 or (posture == 1 and least < posture_margin):
            continue
        if least < required:
            continue
        # the swing paths
        for leg in range(6):
            for k in range(n):
                for j in range(3):
                    paths[m, leg, k, j] = math.nan
        env1[0] = m
        for leg in range(6):
            if S[m, leg]:
                continue
            for j in range(3):
                a[0, j], b[0, j] = feet[m, leg, j], nf[0, leg, j]
            _path_ground(T, env1, a, b, fine, ground)
            _shape(a, b, s, h, ground, clearance, set_down, last, path)
            for k in range(n):
                for j in range(3):
                    paths[m, leg, k, j] = path[0, k, j]
        # every foot in the body along the motion; their inverse kinematics
        _sample_poses(
            pos[m : m + 1], bp, rpy[m : m + 1], br, ts, feet[m : m + 1], paths[m : m + 1],
            ~S[m : m + 1], P, rp, R, in_body,
        )  # fmt: skip
        _inverse_legs(
            in_body[0], mounts, cos_yaw, sin_yaw, lengths, ff, tt, ft2, lower, upper, lo_tol,
            up_tol, qs, status,
        )  # fmt: skip
        reach = True
        for k in range(n):
            for leg in range(6):
                reach = reach and status[k, leg] == 0
        if not reach:
            # the numpy step's reason: the first of the three poses where a stance leg
            # fails, else the first sample where any leg does
            at, why = -1, 1
            for k in (0, half, n - 1):
                for leg in range(6):
                    if at < 0 and S[m, leg] and status[k, leg] != 0:
                        at = k
            if at < 0:
                why = 2
                for k in range(n):
                    for leg in range(6):
                        if at < 0 and status[k, leg] != 0:
                            at = k
            else:  # (the paths are not reported)
                for leg in range(6):
                    for k in range(n):
                        for j in range(3):
                            paths[m, leg, k, j] = math.nan
            unreached[m], unreached_at[m] = why, at
            for leg in range(6):
                statuses[m, leg] = status[at, leg]
                touching[m, leg] = False
            margin[m] = least
            for j in range(3):
                B_pos[m, j], B_rpy[m, j] = bp[0, j], br[0, j]
            continue
        # the links against the terrain at every sample
        if collide:
            _joints_world(qs, mounts, yaws, lengths, R[0], P[0], world)
            for k in range(n):
                envn[k] = m
            # every link, the foot excluded: np.int64 and np.bool_, not literals, so this call
            # shares leg_collision_batch's compiled signature (a literal 3 and True compiled
            # another, some 4 s of a first run)
            _legs_hit(T, envn, world, radius, np.int64(3), np.bool_(True), exclusion, hits)
            for leg in range(6):
                touching[m, leg] = hits[0, leg]
            held = False
            for leg in range(6):
                tol = hits[0, leg] if tol_mode == 1 else tol_mode == 2 and tolerate[m, leg]
                if tol:
                    hits[0, leg] = False
                    held = held or S[m, leg]
            if held:
                continue
            hit = False
            for k in range(n):
                for leg in range(6):
                    hit = hit or hits[k, leg]
            if hit:
                continue
        else:
            for leg in range(6):
                touching[m, leg] = False
        # the underside
        _underside_gaps(T, env1, bp, br, underside, gap)
        if gap[0] < 0.0:
            continue
        # the new state
        _into_body(nf, bp, br, fb)
        _inverse_legs(
            fb, mounts, cos_yaw, sin_yaw, lengths, ff, tt, ft2, lower, upper, lo_tol, up_tol,
            q1, st1,
        )  # fmt: skip
        _projected_margins(nf, bp, all_S, p1, qq1, m1)
        margin[m] = min(least, m1[0])
        for j in range(3):
            B_pos[m, j], B_rpy[m, j] = bp[0, j], br[0, j]
        for leg in range(6):
            for j in range(3):
                new_feet[m, leg, j], q_new[m, leg, j] = nf[0, leg, j], q1[0, leg, j]
        done[m] = True


def _body_path(A: BodyPose, B: BodyPose) -> tuple[BodyPose, BodyPose, BodyPose]:
    """A step's body poses: its start, halfway (the mean of the two), its end."""
    return A, BodyPose._of(0.5 * (A.position + B.position), 0.5 * (A.rpy + B.rpy)), B


@kernel
def _path_poses(
    a_pos: FloatArray, a_rpy: FloatArray, b_pos: FloatArray, b_rpy: FloatArray, out: FloatArray
) -> None:
    """:func:`_body_path`'s numbers from the start (a) and the end (b): out (2, 15) holds
    the halfway pose's position, rpy and rotation (row-major), then the end's."""
    for j in range(3):
        out[0, j] = 0.5 * (a_pos[j] + b_pos[j])
        out[0, 3 + j] = 0.5 * (a_rpy[j] + b_rpy[j])
        out[1, j], out[1, 3 + j] = b_pos[j], b_rpy[j]
    for k in range(2):
        rotation_into(out[k, 3], out[k, 4], out[k, 5], out[k, 6:].reshape(3, 3))


def _body_path_to(
    A: BodyPose, position: FloatArray, rpy: FloatArray
) -> tuple[BodyPose, BodyPose, BodyPose]:
    """:func:`_body_path` from ``A`` to the pose of (position, rpy), its end's and halfway
    pose's rotations in one compiled call (:func:`_path_poses`)."""
    out = np.empty((2, 15))
    _path_poses(A.position, A.rpy, position, rpy, out)
    half, end = (BodyPose._with(o[:3], o[3:6], o[6:].reshape(3, 3)) for o in out)
    return A, half, end


@dataclass(frozen=True, slots=True, eq=False)
class _Cleared:
    """What :func:`_clear_steps` writes for N robots: which it carried out (``done``) and,
    for those, the planned body's position and rpy (also for those it found out of reach),
    the margin, the touching legs, the swing paths, the new feet and joint angles; which it
    found out of reach (``unreached``: 0 no, 1 a stance leg, 2 a swing sample), at which
    sample (``at``), and every leg's IK status there (``statuses``)."""

    done: NDArray[np.bool_]
    position: FloatArray
    rpy: FloatArray
    margin: FloatArray
    touching: NDArray[np.bool_]
    paths: FloatArray
    feet: FloatArray
    q: FloatArray
    unreached: NDArray[np.int8]
    at: NDArray[np.intp]
    statuses: NDArray[np.int8]


@dataclass(frozen=True, slots=True, eq=False)
class BatchState:
    """N robots: body positions (N, 3) [m] and roll-pitch-yaw (N, 3) [rad], feet (N, 6, 3)
    in the world [m], joint angles (N, 6, 3) [rad], gait steps taken (N,)."""

    position: FloatArray
    rpy: FloatArray
    feet: FloatArray
    q: FloatArray
    steps: NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.position.shape[0])

    @classmethod
    def from_states(cls, states: Sequence[RobotState]) -> BatchState:
        return cls(
            np.array([s.body.position for s in states], dtype=float).reshape(-1, 3),
            np.array([s.body.rpy for s in states], dtype=float).reshape(-1, 3),
            np.array([s.feet for s in states], dtype=float).reshape(-1, 6, 3),
            np.array([s.q for s in states], dtype=float).reshape(-1, 6, 3),
            np.array([s.steps for s in states], dtype=np.int64),
        )

    def robot_state(self, i: int) -> RobotState:
        """Robot ``i`` as a :class:`RobotState` (copies)."""
        return RobotState(
            BodyPose(position=self.position[i], rpy=self.rpy[i]),
            self.feet[i].copy(),
            self.q[i].copy(),
            int(self.steps[i]),
        )

    def body(self, i: int) -> BodyPose:
        return BodyPose(position=self.position[i], rpy=self.rpy[i])

    def put_rows(self, idx: NDArray[np.intp], other: BatchState) -> BatchState:
        """A new state: ``other``'s robots (one per index) at rows ``idx``, this one's
        elsewhere (:meth:`replace_rows` for a state of only the rows that change)."""
        if len(other) != len(idx):
            raise InvalidInputError(f"put_rows: {len(idx)} rows but {len(other)} robots")
        out = BatchState(
            self.position.copy(),
            self.rpy.copy(),
            self.feet.copy(),
            self.q.copy(),
            self.steps.copy(),
        )
        out.position[idx], out.rpy[idx], out.feet[idx] = other.position, other.rpy, other.feet
        out.q[idx], out.steps[idx] = other.q, other.steps
        return out

    def replace_rows(self, rows: NDArray[np.bool_], other: BatchState) -> BatchState:
        """A new state: ``other``'s robots where ``rows`` (N,) is True, this one's elsewhere."""
        r1, r2 = rows[:, None], rows[:, None, None]
        return BatchState(
            np.where(r1, other.position, self.position),
            np.where(r1, other.rpy, self.rpy),
            np.where(r2, other.feet, self.feet),
            np.where(r2, other.q, self.q),
            np.where(rows, other.steps, self.steps),
        )


@dataclass(slots=True)
class BatchStepResult:
    """One gait step of N robots (mutable result).

    Attributes:
        state: The new states (a failed robot keeps its old one).
        outcome: (N,) codes into :data:`OUTCOMES`.
        margin: (N,) least static stability margin during the step [m] (−inf: invalid action).
        progress: (N,) body travel along +x [m] (0 where the step failed).
        planned_position, planned_rpy: (N, 3) where each body was to end, also when it failed.
        reasons: Per robot, why its step failed ("" when it did not).
        touching: (N, 6) the legs the collision check found on the terrain at the step's
            start (before any tolerance; all False where the step failed before that check).
        swing_paths: (N, 6, S, 3) the swing feet's paths in the world [m] (the config's
            swing shape; NaN for the stance legs and where the step failed before them).
    """

    state: BatchState
    outcome: NDArray[np.int8]
    margin: FloatArray
    progress: FloatArray
    planned_position: FloatArray
    planned_rpy: FloatArray
    reasons: list[str]
    touching: NDArray[np.bool_] = field(default_factory=lambda: np.zeros((0, 6), dtype=bool))
    swing_paths: FloatArray = field(default_factory=lambda: np.zeros((0, 6, 0, 3)))

    @property
    def failed(self) -> NDArray[np.bool_]:
        out: NDArray[np.bool_] = _FAILED[self.outcome]
        return out

    def outcomes(self) -> list[Outcome]:
        return [OUTCOMES[int(c)] for c in self.outcome]


class BatchQuasiStaticSimulator:
    """Quasi-static gait steps of N robots on N terrains (build once; step many times).

    Args:
        robot: The robot (the same for every env).
        terrains: One terrain per robot (a :class:`TerrainBatch` or a sequence of terrains).
        config: Simulator settings, shared.
    """

    def __init__(
        self,
        robot: Hexapod,
        terrains: Sequence[Terrain] | TerrainBatch,
        config: QuasiStaticConfig | None = None,
    ) -> None:
        self.robot = robot
        self.terrains = terrains if isinstance(terrains, TerrainBatch) else TerrainBatch(terrains)
        self.config = config or QuasiStaticConfig()
        self.foot_radius = max(leg.foot_radius for leg in robot.geometry.legs)
        self._nominal = robot.neutral_feet_in_body(self.config.body_height)
        g = robot.geometry
        gx, gy = np.meshgrid([-0.5, 0.0, 0.5], [-0.5, 0.0, 0.5], indexing="ij")
        self._underside = np.column_stack(
            (gx.ravel() * g.body_length, gy.ravel() * g.body_width, np.full(9, -g.body_height / 2))
        )  # a 3×3 grid of points on the body's bottom face, body frame
        self._posture: PostureOptimizer | None = None
        self._fcl: dict[int, LegTerrainCollision] = {}
        n = max(int(self.config.swing.samples), 5)
        self._ts = np.linspace(0.0, 1.0, n)
        # the sample at t = 1/2 when there is one exactly: the stance legs' halfway check
        # reads its IK from the swing samples' (else it has its own)
        mid = int(np.argmin(np.abs(self._ts - 0.5)))
        self._halfway: int | None = mid if self._ts[mid] == 0.5 else None
        self._clear_config: QuasiStaticConfig | None = None
        self._clear_args: _ClearArgs | None = None

    def __len__(self) -> int:
        return len(self.terrains)

    @property
    def _clear(self) -> _ClearArgs | None:
        """What :func:`_clear_steps` takes beside the robots (settings, the legs' kinematic
        arrays, the swing's profile, the links' radii), made once per config; None where the
        numpy step must take every robot: FCL's leg checks, Pinocchio's kinematics, swing
        samples without t = ½, or a swing clearance that is not a finite, non-negative
        number (its error is the numpy step's)."""
        if self._clear_config is not self.config:
            self._clear_config, self._clear_args = self.config, self._clear_setup()
        return self._clear_args

    def _clear_setup(self) -> _ClearArgs | None:
        cfg, robot = self.config, self.robot
        clearance = cfg.swing.clearance
        if not robot.analytic or cfg.collision == "fcl" or self._halfway is None:
            return None
        if not (isinstance(clearance, int | float) and math.isfinite(clearance) and clearance >= 0):
            return None
        k = robot._kin
        kin = (*k.ik_arrays, k.yaws)
        s, h, fine, last = _profile(int(cfg.swing.samples), float(cfg.swing.set_down))
        legs, extra = robot.geometry.legs, cfg.leg_clearance
        radius = np.array(
            [
                [leg.coxa_radius + extra for leg in legs],
                [leg.femur_radius + extra for leg in legs],
                [leg.tibia_radius + extra for leg in legs],
            ]
        )
        posture = {"never": 0, "when_needed": 1, "always": 2}[cfg.posture]
        settings = np.array(
            [
                cfg.max_pitch, cfg.body_height - self.foot_radius, posture, cfg.posture_margin,
                cfg.required_margin, cfg.collision == "segment", default_foot_exclusion(robot),
                clearance, cfg.swing.set_down, last,
            ],
            dtype=float,
        )  # fmt: skip
        return settings, kin, (s, h, fine), radius

    def replace_terrain(self, i: int, terrain: Terrain) -> None:
        """Robot ``i`` walks on ``terrain`` from now on (same grid shape as before)."""
        if self.terrains.shared:  # never change a terrain's own batch: copy it first
            self.terrains = TerrainBatch(self.terrains.terrains)
        self.terrains.replace(i, terrain)
        self._fcl.pop(i, None)

    # ------------------------------------------------------------------ states
    def reset(self, x: Any = 0.0, y: Any = 0.0, yaw: Any = 0.0, *, env: Any = None) -> BatchState:
        """Every robot standing on its terrain at (x, y) (scalars or (N,) arrays [m]): feet
        at their nominal places, on the ground, the body over them. ``env``: only these
        robots (indices; x, y and yaw then scalars or one per index), the state of just them,
        in that order (each robot's the same as in the whole batch's)."""
        idx = np.arange(len(self)) if env is None else self.terrains.check_env(env).reshape(-1)
        N = len(idx)
        xs, ys, yaws = (np.broadcast_to(np.asarray(v, dtype=float), (N,)) for v in (x, y, yaw))
        R = rotations_from_rpy(np.stack((np.zeros(N), np.zeros(N), yaws), axis=1))
        base = np.stack((xs, ys, np.zeros(N)), axis=1)
        feet = np.einsum("nij,lj->nli", R, self._nominal) + base[:, None]
        ground = self.terrains.height_at(idx[:, None], feet[..., 0], feet[..., 1])
        if not finite(ground):
            i = int(np.flatnonzero(~np.isfinite(ground).all(axis=1))[0])
            raise InvalidInputError(
                f"robot {int(idx[i])}: cannot stand at x = {xs[i]} m, y = {ys[i]} m: feet off "
                "the terrain"
            )
        feet[..., 2] = ground + self.foot_radius
        pos, rpy = self.body_over(feet, yaws)
        sol = self.robot.inverse_kinematics_batch(self._to_body(feet, pos, rpy))
        if not sol.all_reachable:
            i = int(np.flatnonzero(~sol.reachable.all(axis=1))[0])
            raise InvalidInputError(
                f"cannot stand at x = {xs[i]} m: legs {np.flatnonzero(~sol.reachable[i])} "
                "out of reach"
            )
        return BatchState(pos, rpy, feet, sol.q, np.zeros(N, dtype=np.int64))

    def body_over(self, feet: FloatArray, yaw: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Body poses (positions (N, 3), rpy (N, 3)) centred over ``feet`` (N, 6, 3):
        ``body_height`` straight above their centroid, pitched and rolled to the least-squares
        plane through them (clipped to ``max_pitch``)."""
        f = np.ascontiguousarray(feet, dtype=float)
        if f.ndim != 3 or f.shape[1:] != (6, 3):
            raise InvalidInputError(f"body_over needs feet (N, 6, 3), got {f.shape}")
        N = len(f)
        c, g, ok = np.empty((N, 3)), np.empty((N, 2)), np.empty(N, dtype=bool)
        _plane_fit(f, c, g, ok)
        for i in np.flatnonzero(~ok):  # feet on a line: the least-norm plane, as lstsq
            X = np.column_stack((np.ones(6), f[i, :, 0] - c[i, 0], f[i, :, 1] - c[i, 1]))
            coef, *_ = np.linalg.lstsq(X, f[i, :, 2], rcond=None)
            g[i] = coef[1], coef[2]
        pos, rpy = np.empty((N, 3)), np.empty((N, 3))
        rise = self.config.body_height - self.foot_radius
        y = np.broadcast_to(np.asarray(yaw, dtype=float), (N,))
        _level_pose(c, g, y, float(self.config.max_pitch), rise, pos, rpy)
        return pos, rpy

    # ------------------------------------------------------------------ a step
    def step(
        self,
        state: BatchState,
        support: Any,
        footholds: Any,
        *,
        target_x: Any = None,
        tolerate: Any = None,
    ) -> BatchStepResult:
        """One gait step for every robot.

        Args:
            state: The N robots.
            support: (N, 6) which legs stand (at least three).
            footholds: (N, 6, 3) the swing legs' footholds in the world [m] (other rows are
                ignored; NaN where a swing leg has none: an invalid action).
            target_x: (N,) or scalar; a body reaching it is REACHED (default: the config's).
            tolerate: (N, 6) legs whose touching the terrain in ``state`` already
                (:meth:`contacts`) is not held against the step: their start is not
                checked, and while they stand they may stay on the terrain but not press
                more than the config's ``touch_deepening`` deeper into it (a swing leg is
                checked from its lift on). ``"start"``: the legs the step's own check finds
                on the terrain at its first sample, where the robots stand in ``state`` (the
                same legs as :meth:`contacts`, without a check of its own). A planner
                stepping from a measured state gives it; nothing is tolerated by default.
        """
        cfg = self.config
        N = len(state)
        S = np.asarray(support, dtype=bool).reshape(N, 6)
        if (S.sum(axis=1) < 3).any():
            raise InvalidInputError("every robot needs at least three support legs in a step")
        F = np.asarray(footholds, dtype=float).reshape(N, 6, 3)
        tx = np.broadcast_to(
            np.asarray(cfg.target_x if target_x is None else target_x, dtype=float), (N,)
        )
        if isinstance(tolerate, str) and tolerate != "start":
            raise InvalidInputError(f"tolerate takes legs (N, 6) or 'start', got {tolerate!r}")
        given = None
        if tolerate is not None and not isinstance(tolerate, str):
            given = np.asarray(tolerate, dtype=bool).reshape(N, 6)
        if self._clear is None:  # FCL, Pinocchio's kinematics or no halfway sample
            return self._step(state, S, F, tx, given if given is not None else tolerate)
        # the robots whose step passes every check without the posture optimizer, in one
        # pass; the numpy step takes the others, and says why theirs fails
        cl = self._clear_pass(state.feet, state.position, state.rpy, S, F, tolerate, given)
        done, B_pos, B_rpy, margin = cl.done, cl.position, cl.rpy, cl.margin
        touching, paths, new_feet, q = cl.touching, cl.paths, cl.feet, cl.q
        unreached = cl.unreached != 0
        rest = np.flatnonzero(~done & ~unreached)
        if len(rest) == N:
            return self._step(state, S, F, tx, given if given is not None else tolerate)
        steps = state.steps + done
        code = np.where(B_pos[:, 0] >= tx, _CODE[Outcome.REACHED], _CODE[Outcome.OK])
        progress = np.where(done, B_pos[:, 0] - state.position[:, 0], 0.0)
        reasons = [""] * N
        new = BatchState(B_pos.copy(), B_rpy.copy(), new_feet, q, steps)
        if unreached.any():  # failed for reach: the robots stay where they were
            for i in np.flatnonzero(unreached).tolist():
                reasons[i] = self._unreached_reason(
                    int(cl.unreached[i]), int(cl.at[i]), cl.statuses[i], S[i]
                )
            code[unreached] = _CODE[Outcome.OUT_OF_REACH]
            for name in ("position", "rpy", "feet", "q"):
                getattr(new, name)[unreached] = getattr(state, name)[unreached]
        if len(rest):
            part = BatchState(
                state.position[rest], state.rpy[rest], state.feet[rest], state.q[rest],
                state.steps[rest],
            )  # fmt: skip
            held = given[rest] if given is not None else tolerate
            sub = self._step(part, S[rest], F[rest], tx[rest], held, env=rest)
            for name in ("position", "rpy", "feet", "q", "steps"):
                getattr(new, name)[rest] = getattr(sub.state, name)
            code[rest], margin[rest], progress[rest] = sub.outcome, sub.margin, sub.progress
            B_pos[rest], B_rpy[rest] = sub.planned_position, sub.planned_rpy
            touching[rest], paths[rest] = sub.touching, sub.swing_paths
            for i, why in zip(rest.tolist(), sub.reasons, strict=True):
                reasons[i] = why
        return BatchStepResult(
            new, code.astype(np.int8), margin, progress, B_pos, B_rpy, reasons, touching, paths
        )

    def step_one(
        self, state: RobotState, support: Any, feet: Any, *, tolerate: Any = None
    ) -> StepResult:
        """One robot's :meth:`step` on the first terrain, as a :class:`StepResult` (the
        single-robot simulator's step): ``support`` (6,) which legs stand, ``feet`` (6, 3)
        where every foot is after the step [m] (the stance feet where they stand),
        ``tolerate`` (6,) legs or ``"start"``. The compiled pass is called for the one robot
        without the batched step's arrays and result around it; its numpy step takes a step
        the pass leaves."""
        S = np.array(support, dtype=bool)
        F = np.asarray(feet, dtype=float)
        if S.shape != (6,) or F.shape != (6, 3):
            raise InvalidInputError(
                f"step_one needs support (6,) and feet (6, 3), got {S.shape} and {F.shape}"
            )
        S, F = S[None], F[None]
        held = tolerate
        if tolerate is not None and not isinstance(tolerate, str):
            held = np.asarray(tolerate, dtype=bool).reshape(1, 6)
        A = state.body
        if (
            self._clear is None
            or np.count_nonzero(S) < 3
            or (isinstance(held, str) and held != "start")
        ):
            first = BatchState.from_states([state])
            r = self.step(first, S, F, tolerate=held)  # (its errors: too few supports, ...)
        else:
            given = held if isinstance(held, np.ndarray) else None
            # the one robot's arrays as BatchState.from_states makes them (copies of its own)
            cl = self._clear_pass(
                np.array(state.feet, dtype=float).reshape(1, 6, 3),
                A.position.reshape(1, 3).copy(),
                A.rpy.reshape(1, 3).copy(),
                S, F, held, given,
            )  # fmt: skip
            if cl.done[0] or cl.unreached[0]:
                path = _body_path_to(A, cl.position[0], cl.rpy[0])  # (the pass's own, finite)
                B = path[2]
                if cl.unreached[0]:  # failed for reach: the robot stays where it was
                    why = self._unreached_reason(
                        int(cl.unreached[0]), int(cl.at[0]), cl.statuses[0], S[0]
                    )
                    return StepResult(
                        state, Outcome.OUT_OF_REACH, float(cl.margin[0]), 0.0, reason=why,
                        body_path=path, touching=cl.touching[0], swing_paths=cl.paths[0],
                    )  # fmt: skip
                x = float(cl.position[0, 0])
                return StepResult(
                    RobotState(B, cl.feet[0], cl.q[0], state.steps + 1),
                    Outcome.REACHED if x >= self.config.target_x else Outcome.OK,
                    float(cl.margin[0]), x - float(A.position[0]), body_path=path,
                    touching=cl.touching[0], swing_paths=cl.paths[0],
                )  # fmt: skip
            first = BatchState.from_states([state])
            r = self._step(first, S, F, np.full(1, float(self.config.target_x)), held)
        path = _body_path(A, BodyPose(position=r.planned_position[0], rpy=r.planned_rpy[0]))
        outcome = r.outcomes()[0]
        if outcome is Outcome.MOTION_ERROR:
            return StepResult(state, outcome, -math.inf, reason=r.reasons[0])
        return StepResult(
            r.state.robot_state(0) if not outcome.failed else state,
            outcome,
            float(r.margin[0]),
            float(r.progress[0]),
            reason=r.reasons[0],
            body_path=path,
            touching=r.touching[0],
            swing_paths=r.swing_paths[0],
        )

    def _clear_pass(
        self,
        feet: FloatArray,
        position: FloatArray,
        rpy: FloatArray,
        S: NDArray[np.bool_],
        F: FloatArray,
        tolerate: Any,
        given: NDArray[np.bool_] | None,
    ) -> _Cleared:
        """The compiled pass of :meth:`step` (:func:`_clear_steps`) over N robots (feet
        (N, 6, 3), bodies (N, 3) and (N, 3), supports (N, 6), footholds (N, 6, 3); ``tolerate``
        None or ``"start"``, or ``given`` (N, 6) legs). Needs the pass (``self._clear`` not
        None)."""
        assert self._clear is not None
        N = len(position)
        n = len(self._ts)
        done = np.empty(N, dtype=bool)
        B_pos, B_rpy, margin = np.empty((N, 3)), np.empty((N, 3)), np.empty(N)
        touching = np.zeros((N, 6), dtype=bool)
        paths, new_feet, q = np.empty((N, 6, n, 3)), np.empty((N, 6, 3)), np.empty((N, 6, 3))
        settings, kin, profile, radius = self._clear
        t, c = self.terrains, np.ascontiguousarray
        unreached, at = np.empty(N, dtype=np.int8), np.empty(N, dtype=np.intp)
        statuses = np.empty((N, 6), dtype=np.int8)
        assert self._halfway is not None  # (the pass needs it)
        _clear_steps(
            t.arrays, (t.ox, t.oy, t.x_max, t.y_max), kin, c(feet, dtype=float),
            c(position, dtype=float), c(rpy, dtype=float), c(S), c(F), settings,
            self._ts, profile, radius, 0 if tolerate is None else 2 if given is not None else 1,
            np.zeros((N, 6), dtype=bool) if given is None else c(given), self._underside,
            done, B_pos, B_rpy, margin, touching, paths, new_feet, q, self._halfway, unreached,
            at, statuses,
        )  # fmt: skip
        return _Cleared(done, B_pos, B_rpy, margin, touching, paths, new_feet, q, unreached, at,
                        statuses)  # fmt: skip

    @staticmethod
    def _unreached_reason(kind: int, at: int, statuses: NDArray[np.int8], S: Any) -> str:
        """The numpy step's reason for a step the compiled pass found out of reach
        (:func:`_clear_steps`' ``unreached`` kind, its sample, the legs' IK statuses there and
        the supports (6,))."""
        if kind == 1:
            legs = [k for k in range(6) if S[k] and statuses[k] != 0]
            names = [ReachStatus(int(statuses[k])).name.lower() for k in legs]
            return f"stance legs {legs}: {names}"
        bad = [k for k in range(6) if statuses[k] != 0]
        return f"legs {bad} at swing sample {at}: unreachable"

    def _step(
        self,
        state: BatchState,
        S: NDArray[Any],
        F: NDArray[Any],
        tx: NDArray[Any],
        tolerate: Any,
        env: NDArray[np.intp] | None = None,
    ) -> BatchStepResult:
        """:meth:`step` in numpy, every check on every robot and each failure's reason;
        robot i on terrain ``env[i]`` (default i)."""
        cfg = self.config
        N = len(state)
        swing = ~S
        from_start = isinstance(tolerate, str)
        touching = np.zeros((N, 6), dtype=bool)
        swing_out = np.full((N, 6, len(self._ts), 3), np.nan)
        env = np.arange(N) if env is None else env
        code = np.full(N, _CODE[Outcome.OK])
        reasons = [""] * N
        margin = np.full(N, -math.inf)

        def fail(rows: NDArray[np.bool_], outcome: Outcome, why: Any) -> NDArray[np.bool_]:
            """Mark the still-live ``rows`` as failed; returns the robots still live."""
            hit = rows & live
            if hit.any():  # (most steps fail no robot: no index list to make)
                for i in np.flatnonzero(hit):
                    code[i] = _CODE[outcome]
                    reasons[i] = why(int(i))
            return live & ~rows

        live = np.ones(N, dtype=bool)
        # the action: every swing leg lands on a finite foothold on its terrain's map
        finite = np.isfinite(F).all(axis=2)
        Fz = np.where(finite[..., None], F, 0.0)
        on_map = self.terrains.contains(env[:, None], Fz[..., 0], Fz[..., 1]) & finite
        bad = swing & ~on_map
        live = fail(
            bad.any(axis=1),
            Outcome.MOTION_ERROR,
            lambda i: "; ".join(
                f"leg {leg}: foothold {F[i, leg]} is "
                + ("not finite" if not finite[i, leg] else "off the terrain")
                for leg in np.flatnonzero(bad[i])
            ),
        )
        new_feet = np.where((swing & on_map)[..., None], Fz, state.feet)
        A_pos, A_rpy = state.position, state.rpy
        B_pos, B_rpy = self.body_over(new_feet, A_rpy[:, 2])
        m = stability_margins(  # the same feet and supports at both ends (no broadcasting)
            np.stack((A_pos, B_pos), axis=1),
            np.repeat(state.feet[:, None], 2, axis=1),
            np.repeat(S[:, None], 2, axis=1),
            GRAVITY,
        )
        m_a, m_b = m[:, 0], m[:, 1]
        if cfg.posture != "never":
            need = live & (
                np.ones(N, dtype=bool)
                if cfg.posture == "always"
                else np.minimum(m_a, m_b) < cfg.posture_margin
            )
            rows = np.flatnonzero(need)
            if len(rows):
                results = self._posture_optimizer().solve_batch(
                    state.feet[rows],
                    S[rows],
                    list(BodyPose.sequence(B_pos[rows], B_rpy[rows])),
                )
                for i, res in zip(rows, results, strict=True):
                    if res.margin > m_b[i]:
                        B_pos[i], B_rpy[i], m_b[i] = res.pose.position, res.pose.rpy, res.margin
        margin = np.where(live, np.minimum(m_a, m_b), margin)
        live = fail(
            margin < cfg.required_margin,
            Outcome.FELL,
            lambda i: (
                f"support margin {margin[i]:.4f} m while the legs "
                f"{tuple(int(k) for k in np.flatnonzero(swing[i]))} swing"
            ),
        )
        # the swing paths: every leg's reach and its links against the terrain, per sample;
        # the stance legs' reach at both ends and halfway is checked first, from the same
        # samples where the sample times hold 0, 1/2 and 1 (the same poses, so the same IK)
        idx = np.flatnonzero(live)
        q_samples: FloatArray | None = None
        if len(idx):
            ts = self._ts
            n = len(ts)
            si, sl = np.nonzero(swing[idx])
            if len(si):
                e_sw = idx[si]
                _, paths = swing_paths(
                    state.feet[e_sw, sl], new_feet[e_sw, sl], (self.terrains, env[e_sw]), cfg.swing
                )
                swing_out[e_sw, sl] = paths
            # the body's poses along its motion (M, n, 3), (M, n, 3, 3) and every foot in it
            P, rp = np.empty((len(idx), n, 3)), np.empty((len(idx), n, 3))
            R, in_body = np.empty((len(idx), n, 3, 3)), np.empty((len(idx), n, 6, 3))
            _sample_poses(
                A_pos[idx], B_pos[idx], A_rpy[idx], B_rpy[idx], ts, state.feet[idx],
                swing_out[idx], swing[idx], P, rp, R, in_body,
            )  # fmt: skip
            sol = self.robot.inverse_kinematics_batch(in_body.reshape(-1, 6, 3))
            if self._halfway is not None:
                st3 = sol.status.reshape(len(idx), n, 6)[:, [0, self._halfway, n - 1]]
            else:
                t3 = np.array([0.0, 0.5, 1.0])
                P3 = A_pos[idx, None] + t3[:, None] * (B_pos - A_pos)[idx, None]
                R3 = rotations_from_rpy(A_rpy[idx, None] + t3[:, None] * (B_rpy - A_rpy)[idx, None])
                feet3 = (state.feet[idx, None] - P3[:, :, None]) @ R3
                st3 = self.robot.inverse_kinematics_batch(feet3.reshape(-1, 6, 3)).status
                st3 = st3.reshape(len(idx), 3, 6)
            bad3 = np.zeros((N, 6), dtype=bool)
            first = np.zeros((N, 6), dtype=np.int8)
            for k in (2, 1, 0):  # the first pose where a stance leg fails names the reason
                hit = (st3[:, k] != 0) & S[idx]
                rows = hit.any(axis=1)
                bad3[idx[rows]] = hit[rows]
                first[idx[rows]] = st3[rows, k]
            live = fail(
                np.asarray(bad3.any(axis=1)),
                Outcome.OUT_OF_REACH,
                lambda i: (
                    f"stance legs {[int(k) for k in np.flatnonzero(bad3[i])]}: "
                    f"{[ReachStatus(int(first[i, k])).name.lower() for k in np.flatnonzero(bad3[i])]}"
                ),
            )
            # on with the robots whose stance legs reach (the others' paths are not reported)
            out = ~live[idx]
            swing_out[idx[out]] = np.nan
            kept = ~out
            idx, P, rp, R = idx[kept], P[kept], rp[kept], R[kept]
            reach = sol.reachable.reshape(-1, n, 6)[kept]
            q_samples = sol.q.reshape(-1, n, 6, 3)[kept]
            unreach = np.zeros(N, dtype=bool)
            unreach[idx] = ~reach.all(axis=(1, 2))
            where_k = {
                int(idx[j]): int(np.flatnonzero(~reach[j].all(axis=1))[0])
                for j in np.flatnonzero(unreach[idx])
            }
            live = fail(
                unreach,
                Outcome.OUT_OF_REACH,
                lambda i: (
                    f"legs {[int(k) for k in np.flatnonzero(~reach[np.searchsorted(idx, i), where_k[i]])]} "
                    f"at swing sample {where_k[i]}: unreachable"
                ),
            )
            if cfg.collision != "none":
                keep = live[idx]
                hits = self._leg_hits(
                    env[idx[keep]], q_samples[keep], P[keep], R[keep], rp[keep]
                )  # (K, n, 6)
                touching[idx[keep]] = hits[:, 0]
                if tolerate is not None:
                    tol = (
                        hits[:, 0].copy()
                        if from_start
                        else np.asarray(tolerate, dtype=bool).reshape(N, 6)[idx[keep]]
                    )
                    hits[:, 0] &= ~tol
                    held = tol & S[idx[keep]]  # tolerated and standing: may not go deeper
                    if held.any():
                        hits = self._deepening(
                            env[idx[keep]], q_samples[keep], P[keep], R[keep], hits, held
                        )
                checked = idx[keep]  # ascending, as idx
                hit_any = np.zeros(N, dtype=bool)
                hit_any[checked] = hits.any(axis=(1, 2))

                def touched(i: int) -> str:
                    h = hits[np.searchsorted(checked, i)]
                    k = int(np.flatnonzero(h.any(axis=1))[0])  # the first sample with a hit
                    legs = [int(j) for j in np.flatnonzero(h[k])]
                    return f"legs {legs} touch the terrain at swing sample {k}"

                live = fail(hit_any, Outcome.COLLIDED, touched)
        # the body's underside against the terrain below it
        idx = np.flatnonzero(live)
        if len(idx):
            t = self.terrains
            gap = np.empty(len(idx))
            _underside_gaps(t.arrays, env[idx], B_pos[idx], B_rpy[idx], self._underside, gap)
            low = np.zeros(N, dtype=bool)
            low[idx] = gap < 0.0
            under = idx
            live = fail(
                low,
                Outcome.COLLIDED,
                lambda i: (
                    f"the body's underside is {-gap[np.searchsorted(under, i)]:.3f} m "
                    "into the terrain"
                ),
            )
        # the new states
        new = state
        progress = np.zeros(N)
        idx = np.flatnonzero(live)
        if len(idx):
            q_new = self.robot.inverse_kinematics_batch(
                self._to_body(new_feet[idx], B_pos[idx], B_rpy[idx])
            ).q
            m_all = stability_margins(
                B_pos[idx], new_feet[idx], np.ones((len(idx), 6), dtype=bool), GRAVITY
            )
            margin[idx] = np.minimum(margin[idx], m_all)
            progress[idx] = B_pos[idx, 0] - A_pos[idx, 0]
            q = state.q.copy()
            q[idx] = q_new
            new = state.replace_rows(
                live,
                BatchState(B_pos, B_rpy, new_feet, q, state.steps + 1),
            )
            code[idx] = np.where(
                B_pos[idx, 0] >= tx[idx], _CODE[Outcome.REACHED], _CODE[Outcome.OK]
            )
        return BatchStepResult(
            new, code, margin, progress, B_pos, B_rpy, reasons, touching, swing_out
        )

    def contacts(self, state: BatchState) -> NDArray[np.bool_]:
        """(N, 6) which legs touch the terrain (any link but the foot, by the configured
        check) with the feet and body where ``state`` has them (``"none"``: no leg)."""
        N = len(state)
        if self.config.collision == "none" or N == 0:
            return np.zeros((N, 6), dtype=bool)
        q = self.robot.inverse_kinematics_batch(
            self._to_body(state.feet, state.position, state.rpy)
        ).q
        R = rotations_from_rpy(state.rpy)
        return self._leg_hits(
            np.arange(N), q[:, None], state.position[:, None], R[:, None], state.rpy[:, None]
        )[:, 0]

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _to_body(feet: FloatArray, pos: FloatArray, rpy: FloatArray) -> FloatArray:
        """(N, 6, 3) world points into each robot's body frame (numpy's
        ``(feet − pos) @ R``, compiled: :func:`_into_body`)."""
        out = np.empty((len(pos), 6, 3))
        c = np.ascontiguousarray
        _into_body(c(feet, dtype=float), c(pos, dtype=float), c(rpy, dtype=float), out)
        return out

    def _leg_hits(
        self, env: NDArray[np.intp], q: FloatArray, P: FloatArray, R: FloatArray, rpy: FloatArray
    ) -> NDArray[np.bool_]:
        """(K, n, 6) which legs touch the terrain at each swing sample (any link but the
        foot)."""
        K, n = q.shape[:2]
        if K == 0:
            return np.zeros((0, n, 6), dtype=bool)
        world = self._joints_in_world(q, P, R)
        e = np.repeat(env, n)
        fcl = self.config.collision == "fcl"
        # the coxa and the thigh as capsules; the lower leg by eq. 18 or by FCL
        hits = leg_collision_batch(
            self.robot,
            self.terrains,
            e,
            world,
            links=(0, 1) if fcl else (0, 1, 2),
            clearance=self.config.leg_clearance,
        ).reshape(K, n, 6)
        if fcl:
            for j, t in enumerate(env):
                check = self._fcl.get(int(t))
                if check is None:
                    check = LegTerrainCollision(self.robot, self.terrains.terrains[int(t)])
                    self._fcl[int(t)] = check
                for k in range(n):
                    pose = BodyPose(position=P[j, k], rpy=rpy[j, k])
                    hits[j, k] |= check.check(q[j, k], pose, distance=False).colliding
        return hits

    def _joints_in_world(self, q: FloatArray, P: FloatArray, R: FloatArray) -> FloatArray:
        """(K·n, 6, 4, 3) every leg's joints in the world [m] at joint angles q (K, n, 6, 3)
        with the body at P (K, n, 3) turned by R (K, n, 3, 3)."""
        K, n = q.shape[:2]
        if self.robot.analytic:  # compiled: the same numbers as the product below
            return self.robot._kin.joint_positions_world(
                q.reshape(-1, 6, 3), R.reshape(-1, 3, 3), P.reshape(-1, 3)
            )
        jp = self.robot.joint_positions_batch(q.reshape(-1, 6, 3)).reshape(K * n, 24, 3)
        # one (24, 3) @ (3, 3) product per sample (faster than broadcasting over the legs)
        world = jp @ np.swapaxes(R, -1, -2).reshape(K * n, 3, 3) + P.reshape(K * n, 1, 3)
        return world.reshape(-1, 6, 4, 3)

    def _deepening(
        self,
        env: NDArray[np.intp],
        q: FloatArray,
        P: FloatArray,
        R: FloatArray,
        hits: NDArray[np.bool_],
        held: NDArray[np.bool_],
    ) -> NDArray[np.bool_]:
        """``hits`` (K, n, 6) with the ``held`` (K, 6) legs' touches kept only at the samples
        where the leg is deeper in the terrain than at the step's start by more than the
        configured ``touch_deepening``."""
        limit = self.config.touch_deepening
        out = hits & ~held[:, None]
        pressed = hits & held[:, None]
        rows = np.flatnonzero(pressed.any(axis=(1, 2)))
        if not len(rows) or math.isinf(limit):
            return out
        depth = leg_penetration_batch(
            self.robot,
            self.terrains,
            np.repeat(env[rows], q.shape[1]),
            self._joints_in_world(q[rows], P[rows], R[rows]),
            clearance=self.config.leg_clearance,
        ).reshape(len(rows), q.shape[1], 6)
        out[rows] |= pressed[rows] & (depth > depth[:, :1] + limit)
        return out

    def _posture_optimizer(self) -> PostureOptimizer:
        if self._posture is None:
            self._posture = PostureOptimizer(
                self.robot, PostureConfig(required_margin=0.0), solver=self.config.posture_solver
            )
        return self._posture
