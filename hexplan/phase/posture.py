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
path: one OSQP workspace, built once, updated and warm-started every call.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from hexplan._validation import FloatArray, as_float_array
from hexplan.errors import InvalidInputError, SolverNotFoundError
from hexplan.model.geometry import BodyPose, rpy_from_rotation
from hexplan.model.hexapod import NOMINAL_BODY_HEIGHT, Hexapod
from hexplan.phase.stability import GRAVITY, plane_basis, static_stability_margin, support_polygon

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
MAX_EDGES = 6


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
        solve_time: Wall time of the solver call [s]; ``build_time`` of building the problem.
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


def _skew(v: FloatArray) -> FloatArray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _rotvec_matrix(w: FloatArray) -> FloatArray:
    th = float(np.linalg.norm(w))
    if th < 1e-12:
        return np.eye(3) + _skew(w)
    K = _skew(w / th)
    return np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K


def apply_step(body: BodyPose, x: FloatArray) -> BodyPose:
    """The pose after the shift and rotation of ``x`` (first six entries)."""
    R = _rotvec_matrix(np.asarray(x[3:6])) @ body.rotation
    return BodyPose(position=body.position + np.asarray(x[:3]), rpy=rpy_from_rotation(R))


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
    """Every matrix of the QP, dense, at the current pose (``nominal``: the nominal stance in
    the body frame, computed here when not given)."""
    e1, e2, up = plane_basis(gravity)
    E = np.stack((e1, e2), axis=1)  # (3, 2)
    R0, p0 = body.rotation, body.position
    r = R0 @ com_offset
    c0 = p0 + r
    # centre of mass ≈ c0 + dp − [r]× ω
    Jc = np.hstack((np.eye(3), -_skew(r)))  # (3, 6)
    poly, _ = support_polygon(feet, support, gravity)
    k = len(poly)
    c2 = E.T @ c0
    G_rows, h_rows = [], []
    if k >= 3:
        for i in range(k):
            a, b = poly[i], poly[(i + 1) % k]
            edge = b - a
            n = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)  # inward (CCW polygon)
            # n·(E^T c(x) − a) ≥ m   ⇔   −n^T E^T Jc x_6 + m ≤ n·(c2 − a)
            G_rows.append(np.concatenate((-(n @ E.T @ Jc), [1.0])))
            h_rows.append(float(n @ (c2 - a)))
    # stance feet in the body frame and joint angles, linearized
    q0 = robot.inverse_kinematics(feet, body).q
    Jleg = robot.foot_jacobians(q0)  # (6, 3, 3) d f_body / d q
    feet_body = body.points_to_body(feet)
    if nominal is None:
        nominal = robot.neutral_feet_in_body(config.nominal_height)
    Pf = np.zeros((6, 6))
    qf = np.zeros(6)
    for leg_i in np.flatnonzero(support):
        i = int(leg_i)
        d = feet[i] - p0
        Jf = np.hstack((-R0.T, R0.T @ _skew(d)))  # d f_body / d (dp, ω)
        Jq = np.linalg.solve(Jleg[i] + 1e-9 * np.eye(3), Jf)  # d q / d (dp, ω)
        for j in range(3):
            G_rows.append(np.concatenate((Jq[j], [0.0])))
            h_rows.append(float(robot.upper[i, j] - q0[i, j]))
            G_rows.append(np.concatenate((-Jq[j], [0.0])))
            h_rows.append(float(q0[i, j] - robot.lower[i, j]))
        err = feet_body[i] - nominal[i]
        Pf += config.weight_feet * Jf.T @ Jf
        qf += config.weight_feet * Jf.T @ err
    # height: the body's height above the mean stance foot, along "up"
    target = float(np.mean(feet[support] @ up)) + config.nominal_height
    h_err = float(p0 @ up) - target
    P = np.zeros((N_VARS, N_VARS))
    P[:3, :3] += config.weight_shift * np.eye(3) + config.weight_height * np.outer(up, up)
    P[3:6, 3:6] += config.weight_rotation * np.eye(3)
    P[:6, :6] += Pf
    P[6, 6] = 1e-6  # keep P positive definite for every back-end
    P *= 2.0  # qpsolvers' ½ x^T P x
    q = np.zeros(N_VARS)
    q[:3] += 2.0 * config.weight_height * h_err * up
    q[:6] += 2.0 * qf
    q[6] = -config.weight_margin
    lb = np.concatenate(
        (-np.array(config.max_shift), -np.full(3, config.max_rotation), [config.required_margin])
    )
    ub = np.concatenate(
        (np.array(config.max_shift), np.full(3, config.max_rotation), [config.margin_cap])
    )
    if ground_height is not None:  # the body's underside above the terrain
        half = robot.geometry.body_height / 2
        lb[2] = max(lb[2], ground_height + config.body_clearance + half - float(p0[2]))
    G = np.array(G_rows) if G_rows else np.zeros((0, N_VARS))
    h = np.array(h_rows)
    return {
        "P": P,
        "q": q,
        "G": G,
        "h": h,
        "lb": lb,
        "ub": ub,
        "edges": k if k >= 3 else 0,
        "q0": q0,
    }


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
    before = static_stability_margin(
        body.position + body.rotation @ com_offset, feet, support, gravity
    )
    q_before = robot.inverse_kinematics(feet, body).q
    if pose is not None:
        sol = robot.inverse_kinematics(feet, pose)
        margin = static_stability_margin(
            pose.position + pose.rotation @ com_offset, feet, support, gravity
        )
        reach = bool(np.all(sol.reachable[support]))
        if reach and margin >= before - 1e-12:
            found = margin >= required - 1e-6
            return PostureResult(
                found,
                pose,
                margin,
                before,
                sol.q,
                solver,
                solve_time,
                0.0,
                "" if found else f"best margin {margin:.4f} m is below the required {required} m",
                extras,
            )
        reason = "the linearized optimum lost reach or margin when evaluated exactly; kept the input pose"
    return PostureResult(
        False,
        body,
        before,
        before,
        q_before,
        solver,
        solve_time,
        0.0,
        reason or "no solution",
        extras,
    )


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


class PostureOptimizer:
    """The hot path: one OSQP workspace, built once with a fixed sparsity, updated and
    warm-started on every :meth:`solve` (never a dense ``solve_qp`` per tick)."""

    def __init__(
        self,
        robot: Hexapod,
        config: PostureConfig | None = None,
        *,
        gravity: Any = GRAVITY,
        com_offset: Any = (0.0, 0.0, 0.0),
    ) -> None:
        import osqp
        import scipy.sparse as sp

        self.robot = robot
        self.config = config or PostureConfig()
        self.gravity = as_float_array("gravity", gravity, (3,))
        self.com_offset = as_float_array("com_offset", com_offset, (3,))
        self._nominal = robot.neutral_feet_in_body(self.config.nominal_height)
        self._rows = MAX_EDGES + 36 + N_VARS  # edges, joint limits (2 per joint), bounds
        dense_A = np.ones((self._rows, N_VARS))
        self._A_pattern = sp.csc_matrix(dense_A)
        self._P_pattern = sp.csc_matrix(np.triu(np.ones((N_VARS, N_VARS))))
        self._solver = osqp.OSQP()
        self._solver.setup(
            self._P_pattern,
            np.zeros(N_VARS),
            self._A_pattern,
            -np.inf * np.ones(self._rows),
            np.inf * np.ones(self._rows),
            verbose=False,
            warm_starting=True,
            polishing=False,
            eps_abs=1e-6,
            eps_rel=1e-6,
            max_iter=4000,
        )
        self.solves = 0

    def solve(
        self, feet: Any, support: Any, body: BodyPose, *, ground_height: float | None = None
    ) -> PostureResult:
        f, s = _check(feet, support)
        t0 = time.perf_counter()
        lin = _linearization(
            self.robot,
            f,
            s,
            body,
            self.config,
            self.gravity,
            self.com_offset,
            ground_height,
            self._nominal,
        )
        A = np.zeros((self._rows, N_VARS))
        l = np.full(self._rows, -np.inf)  # noqa: E741
        u = np.full(self._rows, np.inf)
        G, h = lin["G"], lin["h"]
        ne = lin["edges"]
        A[:ne] = G[:ne]
        u[:ne] = h[:ne]
        nj = len(G) - ne
        A[MAX_EDGES : MAX_EDGES + nj] = G[ne:]
        u[MAX_EDGES : MAX_EDGES + nj] = h[ne:]
        A[-N_VARS:] = np.eye(N_VARS)
        l[-N_VARS:] = lin["lb"]
        u[-N_VARS:] = lin["ub"]
        Px = np.triu(lin["P"]).T[np.tril_indices(N_VARS)]  # the upper triangle, column-major (CSC)
        self._solver.update(q=lin["q"], l=l, u=u, Px=Px, Ax=A.T.ravel())
        t1 = time.perf_counter()
        r = self._solver.solve(raise_error=False)
        t2 = time.perf_counter()
        self.solves += 1
        ok = r.info.status == "solved"
        pose = apply_step(body, r.x) if ok else None
        res = _finish(
            self.robot,
            f,
            s,
            body,
            pose,
            self.gravity,
            self.com_offset,
            "osqp-warm",
            t2 - t1,
            self.config.required_margin,
            {"status": r.info.status, "iterations": r.info.iter, "x": r.x},
            "" if ok else f"OSQP: {r.info.status}",
        )
        res.build_time = t1 - t0
        return res
