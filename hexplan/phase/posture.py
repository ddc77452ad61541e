"""Posture optimization: move the body so the stance feet give the best stability margin.

Variables ``x = (dp, ω, m)``: a body shift dp [m], a small rotation ω [rad] (a rotation vector
in the world frame, applied before the current orientation) and the margin m [m]. With the
stance feet fixed in the world, the centre of mass projected along gravity must keep a
distance of at least m from every support-polygon edge (m ≥ the required margin); the stance
legs' joint angles, linearized through their Jacobians, stay within their limits; the change
stays within a trust region; the body clears the terrain. The cost maximizes m and keeps the
body near its nominal height and the feet near their nominal places in the body frame.

``build_posture_qp`` returns that QP as a plain ``qpsolvers.Problem``. ``solve_posture`` solves
it by back-end name (``"osqp"``, ``"daqp"``, any qpsolvers solver) or solves the same problem
with exact kinematics as an NLP (``"ipopt"``, CasADi). :class:`PostureOptimizer` is the hot
path: one QP workspace, built once, updated and warm-started every call — DAQP's (a dual
active-set method, the default) or OSQP's (ADMM). On this small, nearly linear problem (the
margin enters the cost linearly) ADMM needs ~120 iterations for a new stance whatever its
settings, ~150 µs; the active set starts from the previous solve's active constraints and
needs ~4, ~25-40 µs.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from hexplan._jit import fma, helper, kernel
from hexplan._validation import FloatArray, as_float_array, check_numbers, finite
from hexplan.errors import InvalidInputError, SolverNotFoundError
from hexplan.model.geometry import BodyPose, rpy_from_rows
from hexplan.model.hexapod import NOMINAL_BODY_HEIGHT, Hexapod
from hexplan.phase.stability import (
    _REVERSED,
    GRAVITY,
    _pair_edges,
    plane_basis,
    stability_margins,
    support_polygon,
)

__all__ = [
    "PostureConfig",
    "PostureOptimizer",
    "PostureQP",
    "PostureResult",
    "available_posture_solvers",
    "build_posture_qp",
    "solve_posture",
]

N_VARS = 7  # dp (3), ω (3), m
MAX_EDGES = 12  # support-polygon edge rows (collinear feet on the hull add edges)


@dataclass(frozen=True, slots=True)
class PostureConfig:
    """Weights and bounds of the posture problem (lengths [m], angles [rad]).

    Attributes:
        required_margin: Least static stability margin accepted.
        margin_cap: Upper bound of m, so the objective stays bounded.
        max_shift: Trust region of the body shift per axis.
        max_rotation: Trust region of the rotation per axis.
        nominal_height: Body height above the mean stance-foot height aimed at.
        body_clearance: Least gap between the body's underside and the terrain below it.
        weight_margin, weight_height, weight_shift, weight_rotation, weight_feet: Cost weights.
    """

    required_margin: float = 0.01
    margin_cap: float = 0.3
    max_shift: tuple[float, float, float] = (0.05, 0.05, 0.03)
    max_rotation: float = 0.12
    nominal_height: float = NOMINAL_BODY_HEIGHT
    body_clearance: float = 0.02
    weight_margin: float = 1.0
    weight_height: float = 40.0
    weight_shift: float = 2.0
    weight_rotation: float = 1.0
    weight_feet: float = 2.0

    def __post_init__(self) -> None:
        check_numbers(
            self,
            positive=("nominal_height",),
            nonneg=(
                "body_clearance", "weight_margin", "weight_height", "weight_shift",
                "weight_rotation", "weight_feet",
            ),
        )  # fmt: skip
        if not 0.0 <= self.required_margin < self.margin_cap:
            raise InvalidInputError(
                f"PostureConfig.required_margin must be in [0, margin_cap = {self.margin_cap}) m, "
                f"got {self.required_margin}"
            )
        if min(self.max_shift) < 0 or self.max_rotation < 0:
            raise InvalidInputError(
                "PostureConfig trust region (max_shift, max_rotation) must be >= 0"
            )


@dataclass(slots=True)
class PostureResult:
    """Outcome of a posture solve (mutable result).

    Attributes:
        found: Whether a posture meeting the required margin was found.
        pose: The body pose to take (the input pose when nothing better was found).
        margin: Exact static stability margin at ``pose`` [m].
        margin_before: Exact margin at the input pose [m].
        q: (6, 3) joint angles at ``pose`` with the stance feet where they are [rad].
        solver: Back-end name.
        solve_time: Wall time of the solver's calls [s] (a warm workspace: its update and
            solve); ``build_time`` of building the problem.
        reason: Why not found (empty when found).
        extras: Back-end detail (status, iterations, objective).
    """

    found: bool
    pose: BodyPose
    margin: float
    margin_before: float
    q: FloatArray
    solver: str
    solve_time: float = 0.0
    build_time: float = 0.0
    reason: str = ""
    extras: dict[str, Any] = field(default_factory=dict)


@dataclass(slots=True)
class PostureQP:
    """The QP ``min ½xᵀPx + qᵀx  s.t.  Gx ≤ h, lb ≤ x ≤ ub`` and what is needed to read x."""

    problem: Any  # qpsolvers.Problem
    body: BodyPose
    support: NDArray[np.bool_]
    feet: FloatArray
    x_names: tuple[str, ...] = ("dx", "dy", "dz", "wx", "wy", "wz", "margin")


@helper
def _skew_into(v0: float, v1: float, v2: float, K: FloatArray) -> None:
    """The cross-product matrix of v into K (3, 3)."""
    K[0, 0], K[0, 1], K[0, 2] = 0.0, -v2, v1
    K[1, 0], K[1, 1], K[1, 2] = v2, 0.0, -v0
    K[2, 0], K[2, 1], K[2, 2] = -v1, v0, 0.0


@helper
def _product_into(A: FloatArray, B: FloatArray, C: FloatArray) -> None:
    """C = A @ B (3 × 3) as numpy's OpenBLAS rounds it (:func:`~hexplan._jit.fma`'s chain)."""
    for i in range(3):
        for j in range(3):
            C[i, j] = fma(A[i, 2], B[2, j], fma(A[i, 1], B[1, j], fma(A[i, 0], B[0, j], 0.0)))


@kernel
def _apply_steps(
    position: FloatArray, rotation: FloatArray, x: FloatArray, pos: FloatArray, out: FloatArray
) -> None:
    """:func:`apply_step` of M poses (positions (M, 3), rotations (M, 3, 3)) and steps
    x (M, ≥ 6) into pos (M, 3) and the new rotations out (M, 3, 3): the shift, and the
    rotation vector's matrix (Rodrigues) before the body's rotation, in numpy's arithmetic
    (``np.eye(3) + sin θ·K + (1 − cos θ)·K @ K``, then ``@ R``)."""
    K, KK, Rv, R = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    for m in range(x.shape[0]):
        w0, w1, w2 = x[m, 3], x[m, 4], x[m, 5]
        th = math.sqrt((w0 * w0 + w1 * w1) + w2 * w2)
        if th < 1e-12:
            _skew_into(w0, w1, w2, K)
            for i in range(3):
                for j in range(3):
                    Rv[i, j] = (1.0 if i == j else 0.0) + K[i, j]
        else:
            _skew_into(w0 / th, w1 / th, w2 / th, K)
            s, c = math.sin(th), 1 - math.cos(th)
            for i in range(3):
                for j in range(3):
                    KK[i, j] = c * K[i, j]  # ((1 − cos θ)·K) @ K
            _product_into(KK, K, R)
            for i in range(3):
                for j in range(3):
                    Rv[i, j] = ((1.0 if i == j else 0.0) + s * K[i, j]) + R[i, j]
        _product_into(Rv, rotation[m], out[m])
        for j in range(3):
            pos[m, j] = position[m, j] + x[m, j]


def _stepped(bodies: Sequence[BodyPose], x: FloatArray) -> list[BodyPose]:
    """:func:`apply_step` of each body and its row of x (M, ≥ 6): the new rotations in one
    compiled pass, their angles in Python (:func:`rpy_from_rows`: CPython's own hypot, which
    rounds unlike the C library's)."""
    M = len(bodies)
    pos, R = np.empty((M, 3)), np.empty((M, 3, 3))
    _apply_steps(
        np.array([b.position for b in bodies]).reshape(M, 3),
        np.array([b.rotation for b in bodies]).reshape(M, 3, 3),
        np.ascontiguousarray(x, dtype=float).reshape(M, -1),
        pos,
        R,
    )
    if not (finite(pos) and finite(R)):
        raise InvalidInputError("posture step: the solver's step is not finite")
    rpy = [
        rpy_from_rows(r[0][0], r[0][1], r[1][0], r[1][1], r[2][0], r[2][1], r[2][2])
        for r in R.tolist()
    ]
    return list(BodyPose.sequence(pos, np.array(rpy).reshape(M, 3)))


def apply_step(body: BodyPose, x: FloatArray) -> BodyPose:
    """The pose after the shift and rotation of ``x`` (first six entries)."""
    step = np.asarray(x, dtype=float).ravel()
    if len(step) < 6:
        raise InvalidInputError(f"a posture step has six entries or more, got {len(step)}")
    return _stepped([body], step[None, :6])[0]


def _check(feet: Any, support: Any) -> tuple[FloatArray, NDArray[np.bool_]]:
    f = as_float_array("feet", feet, (6, 3))
    s = np.asarray(support, dtype=bool)
    if s.shape != (6,):
        raise InvalidInputError(f"support must be six booleans, got shape {s.shape}")
    if int(s.sum()) < 3:
        raise InvalidInputError(f"posture needs at least three stance feet, got {int(s.sum())}")
    return f, s


def _linearization(
    robot: Hexapod,
    feet: FloatArray,
    support: NDArray[np.bool_],
    body: BodyPose,
    config: PostureConfig,
    gravity: Any,
    com_offset: FloatArray,
    ground_height: float | None,
    nominal: FloatArray | None = None,
) -> dict[str, Any]:
    """Every matrix of the QP, dense, at the current pose, only the rows that constrain
    (:func:`_linearize` for one stance)."""
    lin = _linearize(
        robot,
        feet[None],
        support[None],
        body.position[None],
        body.rotation[None],
        config,
        gravity,
        com_offset,
        None if ground_height is None else np.array([ground_height]),
        nominal,
    )
    rows = lin["active"][0]
    out = {k: v[0] for k, v in lin.items() if k not in ("G", "h", "active")}
    out["G"], out["h"] = lin["G"][0][rows], lin["h"][0][rows]
    return out


def _linearize(
    robot: Hexapod,
    feet: FloatArray,
    support: NDArray[np.bool_],
    p0: FloatArray,
    R0: FloatArray,
    config: PostureConfig,
    gravity: Any,
    com_offset: FloatArray,
    ground_height: FloatArray | None,
    nominal: FloatArray | None = None,
) -> dict[str, Any]:
    """Every matrix of the QP for M stances at once: feet (M, 6, 3), support (M, 6), body
    positions (M, 3) and rotations (M, 3, 3). The constraint rows have a fixed layout
    (:data:`MAX_EDGES` support-polygon edges, then two per joint of every leg); ``active``
    (M, rows) marks the ones that constrain, the others are zero with h = +inf."""
    M = feet.shape[0]
    e1, e2, up = plane_basis(gravity)
    E = np.stack((e1, e2), axis=1)  # (3, 2)
    r = R0 @ com_offset  # (M, 3)
    c0 = p0 + r
    # centre of mass ≈ c0 + dp − [r]× ω
    Jc = np.concatenate((np.broadcast_to(np.eye(3), (M, 3, 3)), -_skews(r)), axis=2)  # (M, 3, 6)
    # support-polygon edges: n·(E^T c(x) − a) ≥ m  ⇔  −n^T E^T Jc x_6 + m ≤ n·(c2 − a)
    a, d, edge = _pair_edges(feet @ E, support)  # (M, 30, 2), (M, 30, 2), (M, 30)
    edge &= ~(edge & edge[:, _REVERSED]).any(axis=1, keepdims=True)  # a line: no polygon
    order = np.argsort(~edge, axis=1, kind="stable")[:, :MAX_EDGES]
    a = np.take_along_axis(a, order[..., None], axis=1)
    d = np.take_along_axis(d, order[..., None], axis=1)
    on = np.take_along_axis(edge, order, axis=1)  # (M, MAX_EDGES)
    n = np.stack((-d[..., 1], d[..., 0]), axis=-1)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)  # inward (CCW)
    c2 = c0 @ E  # (M, 2)
    G_edge = np.concatenate((-(n @ E.T @ Jc), np.ones((M, MAX_EDGES, 1))), axis=2)
    h_edge = np.einsum("mij,mij->mi", n, c2[:, None] - a)
    # stance feet in the body frame and joint angles, linearized
    feet_body = (feet - p0[:, None]) @ R0  # (M, 6, 3)
    q0 = robot.inverse_kinematics_batch(feet_body).q
    Jleg = (
        robot._kin.jacobians(q0)
        if robot.analytic
        else np.stack([robot.foot_jacobians(qi) for qi in q0])
    )  # (M, 6, 3, 3) d f_body / d q
    if nominal is None:
        nominal = robot.neutral_feet_in_body(config.nominal_height)
    Rt = np.swapaxes(R0, 1, 2)[:, None]  # (M, 1, 3, 3)
    Jf = np.concatenate(
        (np.broadcast_to(-Rt, (M, 6, 3, 3)), Rt @ _skews(feet - p0[:, None])), axis=3
    )  # (M, 6, 3, 6) d f_body / d (dp, ω)
    Jq = np.linalg.solve(Jleg + 1e-9 * np.eye(3), Jf)  # (M, 6, 3, 6) d q / d (dp, ω)
    sup = support.astype(float)
    # per leg and joint: Jq x ≤ upper − q0 and −Jq x ≤ q0 − lower (stance legs only)
    G_joint = np.concatenate(
        (np.stack((Jq, -Jq), axis=3).reshape(M, 36, 6), np.zeros((M, 36, 1))), axis=2
    )
    h_joint = np.stack((robot.upper - q0, q0 - robot.lower), axis=3).reshape(M, 36)
    joint_on = np.repeat(support, 6, axis=1)
    err = (feet_body - nominal) * sup[..., None]
    Jfs = Jf * sup[..., None, None]
    Pf = config.weight_feet * np.einsum("mlij,mlik->mjk", Jfs, Jfs)
    qf = config.weight_feet * np.einsum("mlij,mli->mj", Jfs, err)
    # height: the body's height above the mean stance foot, along "up"
    target = (feet @ up * sup).sum(axis=1) / sup.sum(axis=1) + config.nominal_height
    h_err = p0 @ up - target  # (M,)
    P = np.zeros((M, N_VARS, N_VARS))
    P[:, :3, :3] += config.weight_shift * np.eye(3) + config.weight_height * np.outer(up, up)
    P[:, 3:6, 3:6] += config.weight_rotation * np.eye(3)
    P[:, :6, :6] += Pf
    P[:, 6, 6] = 1e-6  # keep P positive definite for every back-end
    P *= 2.0  # qpsolvers' ½ x^T P x
    q = np.zeros((M, N_VARS))
    q[:, :3] += 2.0 * config.weight_height * h_err[:, None] * up
    q[:, :6] += 2.0 * qf
    q[:, 6] = -config.weight_margin
    lb = np.concatenate(
        (-np.array(config.max_shift), -np.full(3, config.max_rotation), [config.required_margin])
    )
    ub = np.concatenate(
        (np.array(config.max_shift), np.full(3, config.max_rotation), [config.margin_cap])
    )
    lb, ub = np.tile(lb, (M, 1)), np.tile(ub, (M, 1))
    if ground_height is not None:  # the body's underside above the terrain
        half = robot.geometry.body_height / 2
        lb[:, 2] = np.maximum(lb[:, 2], ground_height + config.body_clearance + half - p0[:, 2])
    active = np.concatenate((on, joint_on), axis=1)
    G = np.where(active[..., None], np.concatenate((G_edge, G_joint), axis=1), 0.0)
    h = np.where(active, np.concatenate((h_edge, h_joint), axis=1), np.inf)
    return {
        "P": P,
        "q": q,
        "G": G,
        "h": h,
        "lb": lb,
        "ub": ub,
        "edges": on.sum(axis=1),
        "q0": q0,
        "active": active,
    }


def _skews(v: FloatArray) -> FloatArray:
    """(..., 3) → (..., 3, 3) cross-product matrices."""
    out = np.zeros((*v.shape, 3))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    out -= np.swapaxes(out, -1, -2)
    return out


def build_posture_qp(
    robot: Hexapod,
    feet: Any,
    support: Any,
    body: BodyPose,
    *,
    config: PostureConfig | None = None,
    gravity: Any = GRAVITY,
    com_offset: Any = (0.0, 0.0, 0.0),
    ground_height: float | None = None,
) -> PostureQP:
    """The posture QP as a ``qpsolvers.Problem`` (pure: no solver is called).

    Args:
        robot: The robot (limits, Jacobians, nominal stance).
        feet: (6, 3) foot positions in the world [m]; the stance feet stay where they are.
        support: (6,) which feet stand.
        body: The current body pose.
        config: Weights and bounds.
        gravity: [m/s²], any direction (a slope's gravity in the terrain frame).
        com_offset: Centre of mass in the body frame [m].
        ground_height: Highest terrain under the body [m], for the clearance bound.
    """
    import qpsolvers

    f, s = _check(feet, support)
    cfg = config or PostureConfig()
    lin = _linearization(
        robot,
        f,
        s,
        body,
        cfg,
        gravity,
        as_float_array("com_offset", com_offset, (3,)),
        ground_height,
    )
    problem = qpsolvers.Problem(
        lin["P"], lin["q"], lin["G"], lin["h"], None, None, lin["lb"], lin["ub"]
    )
    return PostureQP(problem, body, s, f)


def _finish(
    robot: Hexapod,
    feet: FloatArray,
    support: NDArray[np.bool_],
    body: BodyPose,
    pose: BodyPose | None,
    gravity: Any,
    com_offset: FloatArray,
    solver: str,
    solve_time: float,
    required: float,
    extras: dict[str, Any],
    reason: str = "",
) -> PostureResult:
    """Evaluate exactly; never hand back a pose worse than the input or out of reach."""
    return _finish_batch(
        robot,
        feet[None],
        support[None],
        [body],
        [pose],
        gravity,
        com_offset,
        solver,
        [solve_time],
        required,
        [extras],
        [reason],
    )[0]


def _finish_batch(
    robot: Hexapod,
    feet: FloatArray,
    support: NDArray[np.bool_],
    bodies: list[BodyPose],
    poses: list[BodyPose | None],
    gravity: Any,
    com_offset: FloatArray,
    solver: str,
    solve_times: list[float],
    required: float,
    extras: list[dict[str, Any]],
    reasons: list[str],
) -> list[PostureResult]:
    """:func:`_finish` for M stances: the margins and joint angles of the input and the
    solved poses in one batched margin and one batched IK call."""
    M = len(bodies)
    cand = [b if p is None else p for b, p in zip(bodies, poses, strict=True)]
    both = bodies + cand
    pos = np.array([b.position for b in both])
    rot = np.array([b.rotation for b in both])
    coms = pos + rot @ com_offset
    feet2 = np.concatenate((feet, feet))
    margins = stability_margins(coms, feet2, np.concatenate((support, support)), gravity)
    sol = robot.inverse_kinematics_batch((feet2 - pos[:, None]) @ rot)
    reach = np.asarray((sol.reachable[M:] | ~support).all(axis=1))  # every stance foot reaches
    out = []
    for i in range(M):
        before = float(margins[i])
        reason = reasons[i]
        if poses[i] is not None:
            margin = float(margins[M + i])
            if reach[i] and margin >= before - 1e-12:
                found = margin >= required - 1e-6
                out.append(
                    PostureResult(
                        found,
                        cand[i],
                        margin,
                        before,
                        sol.q[M + i],
                        solver,
                        solve_times[i],
                        0.0,
                        ""
                        if found
                        else f"best margin {margin:.4f} m is below the required {required} m",
                        extras[i],
                    )
                )
                continue
            reason = (
                "the linearized optimum lost reach or margin when evaluated exactly; kept the "
                "input pose"
            )
        out.append(
            PostureResult(
                False,
                bodies[i],
                before,
                before,
                sol.q[i],
                solver,
                solve_times[i],
                0.0,
                reason or "no solution",
                extras[i],
            )
        )
    return out


class PostureBackend(Protocol):
    """A posture back-end: solve the problem at ``body`` and return a result."""

    def __call__(
        self,
        robot: Hexapod,
        feet: FloatArray,
        support: NDArray[np.bool_],
        body: BodyPose,
        config: PostureConfig,
        gravity: Any,
        com_offset: FloatArray,
        ground_height: float | None,
        solver: str,
    ) -> PostureResult: ...


def _solve_qp(
    robot: Hexapod,
    feet: FloatArray,
    support: NDArray[np.bool_],
    body: BodyPose,
    config: PostureConfig,
    gravity: Any,
    com_offset: FloatArray,
    ground_height: float | None,
    solver: str,
) -> PostureResult:
    import qpsolvers

    t0 = time.perf_counter()
    qp = build_posture_qp(
        robot,
        feet,
        support,
        body,
        config=config,
        gravity=gravity,
        com_offset=com_offset,
        ground_height=ground_height,
    )
    t1 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            # dense → sparse conversion for OSQP: a performance note; the hot path is
            # PostureOptimizer, which never converts
            # the back-end's own warnings (e.g. "primal infeasible") become the result's reason
            warnings.simplefilter("ignore")
            sol = qpsolvers.solve_problem(qp.problem, solver=solver)
    except Exception as e:  # a back-end's own error type must not leak
        return _finish(
            robot,
            feet,
            support,
            body,
            None,
            gravity,
            com_offset,
            solver,
            0.0,
            config.required_margin,
            {},
            f"{solver} failed: {e}",
        )
    t2 = time.perf_counter()
    pose = apply_step(body, sol.x) if sol.found and sol.x is not None else None
    res = _finish(
        robot,
        feet,
        support,
        body,
        pose,
        gravity,
        com_offset,
        solver,
        t2 - t1,
        config.required_margin,
        {"x": sol.x, "qpsolvers": sol.extras},
        ""
        if sol.found
        else f"the QP is infeasible: the required margin "
        f"{config.required_margin} m cannot be reached within the trust region",
    )
    res.build_time = t1 - t0
    return res


def _solve_ipopt(
    robot: Hexapod,
    feet: FloatArray,
    support: NDArray[np.bool_],
    body: BodyPose,
    config: PostureConfig,
    gravity: Any,
    com_offset: FloatArray,
    ground_height: float | None,
    solver: str,
) -> PostureResult:
    """The same problem with exact kinematics (rotation, body-frame feet, analytic IK)."""
    import casadi as ca

    t0 = time.perf_counter()
    e1, e2, up = plane_basis(gravity)
    poly, _ = support_polygon(feet, support, gravity)
    x = ca.SX.sym("x", N_VARS)
    w = x[3:6]
    th = ca.sqrt(ca.sumsqr(w) + 1e-16)
    K = ca.skew(w / th)
    R = (ca.DM.eye(3) + ca.sin(th) * K + (1 - ca.cos(th)) * (K @ K)) @ ca.DM(body.rotation)
    p = ca.DM(body.position) + x[:3]
    c = p + R @ ca.DM(com_offset)
    c2 = ca.vertcat(ca.dot(ca.DM(e1), c), ca.dot(ca.DM(e2), c))
    g, lbg, ubg = [], [], []
    k = len(poly)
    for i in range(k if k >= 3 else 0):
        a, b = poly[i], poly[(i + 1) % k]
        edge = b - a
        n = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)
        g.append(ca.dot(ca.DM(n), c2 - ca.DM(a)) - x[6])
        lbg.append(0.0)
        ubg.append(ca.inf)
    geo = robot.geometry
    nominal = robot.neutral_feet_in_body(config.nominal_height)
    cost_feet: Any = 0
    for leg_i in np.flatnonzero(support):
        i = int(leg_i)
        leg = geo.legs[i]
        fb = R.T @ (ca.DM(feet[i]) - p)
        cost_feet += ca.sumsqr(fb - ca.DM(nominal[i]))
        m = leg.mount_position
        dx, dy = fb[0] - m[0], fb[1] - m[1]
        cps, sps = math.cos(leg.mount_yaw), math.sin(leg.mount_yaw)
        lx, ly = cps * dx + sps * dy, cps * dy - sps * dx
        q0 = ca.atan2(ly, lx)
        xx = ca.sqrt(lx**2 + ly**2) - leg.coxa
        yy = m[2] - fb[2]
        D = (xx**2 + yy**2 - leg.femur**2 - leg.tibia**2) / (2 * leg.femur * leg.tibia)
        g.append(D)
        lbg.append(-0.999)
        ubg.append(0.999)
        q2 = ca.acos(D)
        q1 = ca.atan2(yy, xx) - ca.atan2(leg.tibia * ca.sin(q2), leg.femur + leg.tibia * ca.cos(q2))
        for j, qj in enumerate((q0, q1, q2)):
            g.append(qj)
            lbg.append(float(robot.lower[i, j]))
            ubg.append(float(robot.upper[i, j]))
    target = float(np.mean(feet[support] @ up)) + config.nominal_height
    cost = (
        -config.weight_margin * x[6]
        + config.weight_height * (ca.dot(ca.DM(up), p) - target) ** 2
        + config.weight_shift * ca.sumsqr(x[:3])
        + config.weight_rotation * ca.sumsqr(w)
        + config.weight_feet * cost_feet
    )
    lbx = [-v for v in config.max_shift] + [-config.max_rotation] * 3 + [config.required_margin]
    ubx = list(config.max_shift) + [config.max_rotation] * 3 + [config.margin_cap]
    if ground_height is not None:
        half = robot.geometry.body_height / 2
        lbx[2] = max(lbx[2], ground_height + config.body_clearance + half - float(body.position[2]))
    nlp = {"x": x, "f": cost, "g": ca.vertcat(*g)}
    opts: dict[str, Any] = {
        "ipopt.print_level": 0,
        "print_time": False,
        "ipopt.sb": "yes",
        "ipopt.max_iter": 200,
    }
    S = ca.nlpsol("posture", "ipopt", nlp, opts)
    start = np.zeros(N_VARS)
    start[6] = config.required_margin
    t1 = time.perf_counter()
    out = S(x0=start, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    t2 = time.perf_counter()
    stats = S.stats()
    ok = bool(stats.get("success", False))
    xs = np.array(out["x"]).ravel()
    pose = apply_step(body, xs) if ok else None
    res = _finish(
        robot,
        feet,
        support,
        body,
        pose,
        gravity,
        com_offset,
        "ipopt",
        t2 - t1,
        config.required_margin,
        {"x": xs, "status": stats.get("return_status"), "iterations": stats.get("iter_count")},
        "" if ok else f"IPOPT: {stats.get('return_status')}",
    )
    res.build_time = t1 - t0
    return res


def _backends() -> dict[str, Callable[..., PostureResult]]:
    out: dict[str, Callable[..., PostureResult]] = {}
    try:
        import qpsolvers

        for name in qpsolvers.available_solvers:
            out[name] = _solve_qp
    except ImportError:  # pragma: no cover - a dependency
        pass
    try:
        import casadi  # noqa: F401

        out["ipopt"] = _solve_ipopt
    except ImportError:  # pragma: no cover - a dependency
        pass
    return out


def available_posture_solvers() -> list[str]:
    """Back-end names :func:`solve_posture` accepts here."""
    return sorted(_backends())


def solve_posture(
    robot: Hexapod,
    feet: Any,
    support: Any,
    body: BodyPose,
    *,
    solver: str = "osqp",
    config: PostureConfig | None = None,
    gravity: Any = GRAVITY,
    com_offset: Any = (0.0, 0.0, 0.0),
    ground_height: float | None = None,
) -> PostureResult:
    """Solve the posture problem with the back-end named ``solver``.

    QP back-ends (``"osqp"``, ``"daqp"``, …) solve :func:`build_posture_qp`; ``"ipopt"`` solves
    the same problem with exact kinematics through CasADi. The result is evaluated exactly and
    never worse than the input pose. Raises SolverNotFoundError for an unknown name.
    """
    backends = _backends()
    if solver not in backends:
        raise SolverNotFoundError("posture solver", solver, list(backends))
    f, s = _check(feet, support)
    return backends[solver](
        robot,
        f,
        s,
        body,
        config or PostureConfig(),
        gravity,
        as_float_array("com_offset", com_offset, (3,)),
        ground_height,
        solver,
    )


_INF = 1e30  # OSQP_INFTY and DAQP_INF

#: The hot-path workspaces :class:`PostureOptimizer` keeps, by name.
HOT_PATH_SOLVERS = ("daqp", "osqp")

# DAQP's exit flags (its documentation's table), as the status a result reports
_DAQP_STATUS = {
    1: "solved",
    2: "solved (soft constraints)",
    -1: "primal infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit",
    -5: "nonconvex",
    -6: "initial working set overdetermined",
}


class _Stacked(NamedTuple):
    """M stances' QPs in the hot path's fixed layout: P (M, 7, 7), q (M, 7), A (M, rows, 7)
    (the edges, one two-sided row per joint, the variable bounds) and its bounds (M, rows)."""

    P: FloatArray
    q: FloatArray
    A: FloatArray
    lo: FloatArray
    hi: FloatArray


class _OsqpWorkspace:
    """One OSQP workspace with a fixed sparsity, updated and warm-started every solve."""

    def __init__(self, rows: int) -> None:
        import osqp
        import scipy.sparse as sp

        # rows: the support-polygon edges, one two-sided row per joint (lower − q0 ≤ Jq x ≤
        # upper − q0; the margin m does not enter it) and the variable bounds (identity).
        # Only these entries are structural: a sparse KKT matrix factors in half the time.
        pattern = np.zeros((rows, N_VARS), dtype=bool)
        pattern[:MAX_EDGES] = True
        pattern[MAX_EDGES : MAX_EDGES + 18, :6] = True
        pattern[MAX_EDGES + 18 :] = np.eye(N_VARS, dtype=bool)
        self._A_mask = pattern.T  # CSC stores column by column
        self._iu = np.tril_indices(N_VARS)
        self._solver = osqp.OSQP()
        self._solver.setup(
            sp.csc_matrix(np.triu(np.ones((N_VARS, N_VARS)))),
            np.zeros(N_VARS),
            sp.csc_matrix(pattern.astype(float)),
            np.full(rows, -np.inf),
            np.full(rows, np.inf),
            verbose=False,
            warm_starting=True,
            polishing=False,
            eps_abs=1e-6,
            eps_rel=1e-6,
            max_iter=4000,
            # test convergence every 5 iterations, not OSQP's 25: a warm re-solve stops
            # after 5 instead of 25 (the same tolerances; the residual test costs ~1 µs)
            check_termination=5,
        )
        # osqp 1.x keeps its extension solver here; update + solve through it skips the
        # wrapper's per-call checks (same data, same iterates)
        self._ext = getattr(self._solver, "_solver", None)

    def prepare(self, qp: _Stacked) -> list[tuple[FloatArray, ...]]:
        """Per stance, the arrays one solve takes."""
        P, q, A, lo, hi = qp
        Ax = np.swapaxes(A, 1, 2)[:, self._A_mask]  # the structural entries, column-major
        Px = np.swapaxes(np.triu(P), 1, 2)[:, self._iu[0], self._iu[1]]  # upper triangle, CSC
        # fresh arrays: OSQP 1.1's update misreads row views of a larger array (the KKT
        # matrix then fails to factor, "not quasidefinite")
        return [tuple(a[i].copy() for a in (q, lo, hi, Px, Ax)) for i in range(len(q))]

    def solve(self, data: tuple[FloatArray, ...]) -> tuple[str, int, FloatArray]:
        q, l, u, Px, Ax = data  # noqa: E741
        if self._ext is not None:  # the extension object: no per-call Python wrapper
            self._ext.update_data_vec(q=q, l=l, u=u)
            self._ext.update_data_mat(P_x=Px, P_i=None, A_x=Ax, A_i=None)
            self._ext.solve()
            info, x = self._ext.info, self._ext.solution.x.copy()
        else:
            self._solver.update(q=q, l=l, u=u, Px=Px, Ax=Ax)
            r = self._solver.solve(raise_error=False)
            info, x = r.info, r.x
        return str(info.status), int(info.iter), np.asarray(x, dtype=float)


class _DaqpWorkspace:
    """One DAQP workspace (its ``Model``): dense data updated in place, and every solve starts
    from the previous solve's working set (the active constraints)."""

    def __init__(self) -> None:
        import daqp

        self._model = daqp.Model()
        self._ready = False

    def prepare(self, qp: _Stacked) -> list[tuple[FloatArray, ...]]:
        """Per stance, the arrays one solve takes: DAQP takes the variable bounds as its
        first bounds, without rows of A."""
        P, q, A, lo, hi = qp
        k = MAX_EDGES + 18
        lo = np.concatenate((lo[:, k:], lo[:, :k]), axis=1)
        hi = np.concatenate((hi[:, k:], hi[:, :k]), axis=1)
        return [
            (np.ascontiguousarray(P[i]), q[i].copy(), np.ascontiguousarray(A[i, :k]), hi[i], lo[i])
            for i in range(len(q))
        ]

    def solve(self, data: tuple[FloatArray, ...]) -> tuple[str, int, FloatArray]:
        H, f, A, hi, lo = data
        if self._ready:
            self._model.update(H=H, f=f, A=A, bupper=hi, blower=lo)
        else:
            self._model.setup(H, f, A, hi, lo)
            self._ready = True
        x, _, flag, info = self._model.solve()
        status = _DAQP_STATUS.get(int(flag), f"exit flag {int(flag)}")
        return status, int(info["iterations"]), np.asarray(x, dtype=float)


class PostureOptimizer:
    """The hot path: one QP workspace, built once with a fixed layout, updated and
    warm-started on every :meth:`solve` (never a dense ``solve_qp`` per tick).

    ``solver`` names the workspace: ``"daqp"`` (the default; a dual active-set method that
    starts from the previous solve's active constraints, ~25 µs on a new stance) or ``"osqp"``
    (ADMM, warm-started from the previous solution; ~40 µs when the stance repeats, ~150 µs
    on a new one). Both solve the same QP to 1e-6 and agree to about 1e-5.
    """

    def __init__(
        self,
        robot: Hexapod,
        config: PostureConfig | None = None,
        *,
        gravity: Any = GRAVITY,
        com_offset: Any = (0.0, 0.0, 0.0),
        solver: str = "daqp",
    ) -> None:
        if solver not in HOT_PATH_SOLVERS:
            raise SolverNotFoundError("hot-path posture solver", solver, list(HOT_PATH_SOLVERS))
        self.robot = robot
        self.config = config or PostureConfig()
        self.gravity = as_float_array("gravity", gravity, (3,))
        self.com_offset = as_float_array("com_offset", com_offset, (3,))
        self.solver = solver
        self._nominal = robot.neutral_feet_in_body(self.config.nominal_height)
        self._rows = MAX_EDGES + 18 + N_VARS
        self._workspace: _OsqpWorkspace | _DaqpWorkspace = (
            _OsqpWorkspace(self._rows) if solver == "osqp" else _DaqpWorkspace()
        )
        self.solves = 0

    def solve(
        self, feet: Any, support: Any, body: BodyPose, *, ground_height: float | None = None
    ) -> PostureResult:
        """The best posture for one stance (:meth:`solve_batch` of one)."""
        f, s = _check(feet, support)
        return self.solve_batch(
            f[None], s[None], [body], None if ground_height is None else [ground_height]
        )[0]

    def solve_batch(
        self,
        feet: Any,
        support: Any,
        bodies: Sequence[BodyPose],
        ground_height: Sequence[float] | None = None,
    ) -> list[PostureResult]:
        """The best posture for each of M stances: feet (M, 6, 3) [m], support (M, 6), one
        body pose each (and the highest terrain under each body [m]). The problems are built
        in one batched linearization; the workspace solves them in turn, warm-started."""
        f = np.asarray(feet, dtype=float).reshape(-1, 6, 3)
        s = np.asarray(support, dtype=bool).reshape(-1, 6)
        if len(bodies) != len(f) or len(s) != len(f):
            raise InvalidInputError(
                f"solve_batch: {len(f)} feet sets, {len(s)} supports, {len(bodies)} bodies"
            )
        if (s.sum(axis=1) < 3).any():
            raise InvalidInputError("posture needs at least three stance feet")
        if not finite(f):
            raise InvalidInputError("posture: feet must be finite")
        M = len(f)
        if M == 0:
            return []
        t0 = time.perf_counter()
        lin = _linearize(
            self.robot,
            f,
            s,
            np.array([b.position for b in bodies]).reshape(M, 3),
            np.array([b.rotation for b in bodies]).reshape(M, 3, 3),
            self.config,
            self.gravity,
            self.com_offset,
            None if ground_height is None else np.asarray(ground_height, dtype=float),
            self._nominal,
        )
        t_build = (time.perf_counter() - t0) / M
        # the joint rows come in pairs (Jq x ≤ upper − q0, −Jq x ≤ q0 − lower): one row each
        G, h = lin["G"], lin["h"]
        Gj = G[:, MAX_EDGES:].reshape(M, 18, 2, N_VARS)
        hj = h[:, MAX_EDGES:].reshape(M, 18, 2)
        A = np.zeros((M, self._rows, N_VARS))
        A[:, :MAX_EDGES] = G[:, :MAX_EDGES]
        A[:, MAX_EDGES : MAX_EDGES + 18] = Gj[:, :, 0]
        A[:, MAX_EDGES + 18 :] = np.eye(N_VARS)
        lower = np.concatenate((np.full((M, MAX_EDGES), -np.inf), -hj[..., 1], lin["lb"]), axis=1)
        upper = np.concatenate((h[:, :MAX_EDGES], hj[..., 0], lin["ub"]), axis=1)
        # the solvers' own infinity, as their updates would clip
        l = np.maximum(lower, -_INF)  # noqa: E741
        u = np.minimum(upper, _INF)
        data = self._workspace.prepare(_Stacked(lin["P"], lin["q"], A, l, u))
        poses: list[BodyPose | None] = []
        times, extras, reasons = [], [], []
        solved: list[int] = []
        steps: list[FloatArray] = []
        polygon = lin["edges"] > 0
        for i in range(M):
            if not polygon[i]:  # no polygon to keep the centre of mass in: nothing to solve
                poses.append(None)
                times.append(0.0)
                extras.append({"status": "no support polygon", "iterations": 0})
                reasons.append(
                    "the stance feet lie on one line (seen along gravity): no support polygon"
                )
                continue
            t2 = time.perf_counter()
            status, iterations, x = self._workspace.solve(data[i])
            t3 = time.perf_counter()
            self.solves += 1
            ok = status == "solved"
            poses.append(None)
            if ok:
                solved.append(i)
                steps.append(x[:6])
            times.append(t3 - t2)
            extras.append({"status": status, "iterations": iterations, "x": x})
            reasons.append("" if ok else f"{self.solver.upper()}: {status}")
        if solved:  # the solved stances' poses, in one pass
            stepped = _stepped([bodies[i] for i in solved], np.array(steps))
            for i, pose in zip(solved, stepped, strict=True):
                poses[i] = pose
        results = _finish_batch(
            self.robot,
            f,
            s,
            list(bodies),
            poses,
            self.gravity,
            self.com_offset,
            f"{self.solver}-warm",
            times,
            self.config.required_margin,
            extras,
            reasons,
        )
        for res in results:
            res.build_time = t_build
        return results
