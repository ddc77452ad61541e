"""Posture optimization: the QP as a plain problem, back-ends by name, the warm path, failures."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import qpsolvers

from hexplan.errors import InvalidInputError, SolverNotFoundError
from hexplan.model import BodyPose, Hexapod
from hexplan.phase import (
    GAITS,
    PostureConfig,
    PostureOptimizer,
    available_posture_solvers,
    build_posture_qp,
    solve_posture,
)
from hexplan.phase.posture import _OsqpWorkspace

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from posture import random_stances

BODY = BodyPose(position=(0.03, 0.02, 0.12), rpy=(0.02, -0.03, 0.05))


@pytest.fixture(scope="module")
def stance(robot: Hexapod) -> tuple[np.ndarray, tuple[bool, ...]]:
    feet = BodyPose(position=(0, 0, 0.12)).points_to_world(robot.neutral_feet_in_body())
    return feet, GAITS["tripod"][0].support


def test_build_is_a_plain_qpsolvers_problem(robot: Hexapod, stance) -> None:  # type: ignore[no-untyped-def]
    feet, sup = stance
    qp = build_posture_qp(robot, feet, sup, BODY)
    assert isinstance(qp.problem, qpsolvers.Problem)
    assert qp.problem.P.shape == (7, 7) and qp.problem.G.shape[1] == 7
    sol = qpsolvers.solve_problem(qp.problem, solver="daqp")
    assert sol.found and sol.x[6] >= PostureConfig().required_margin - 1e-9


@pytest.mark.parametrize("solver", ["osqp", "daqp", "ipopt"])
def test_every_backend_raises_the_margin_within_reach(robot: Hexapod, stance, solver: str) -> None:  # type: ignore[no-untyped-def]
    feet, sup = stance
    res = solve_posture(robot, feet, sup, BODY, solver=solver)
    assert res.found, res.reason
    assert res.margin > res.margin_before + 0.02
    ik = robot.inverse_kinematics(feet, res.pose)
    assert ik.reachable[np.array(sup)].all()
    assert robot.within_limits(res.q).all()
    assert res.solve_time > 0


def test_qp_and_ipopt_agree_and_the_margin_never_drops(robot: Hexapod) -> None:
    gaps, raised = [], 0
    for feet, sup, body in random_stances(robot, 40, seed=3):
        q = solve_posture(robot, feet, sup, body, solver="osqp")
        assert q.margin >= q.margin_before - 1e-12
        raised += q.margin > q.margin_before + 1e-6
        if q.found:
            i = solve_posture(robot, feet, sup, body, solver="ipopt")
            if i.found:
                gaps.append(abs(i.margin - q.margin))
    assert raised >= 30
    assert len(gaps) >= 20 and max(gaps) < 0.005


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_warm_optimizer_matches_the_qp(robot: Hexapod, solver: str) -> None:
    opt = PostureOptimizer(robot, solver=solver)
    for feet, sup, body in random_stances(robot, 10, seed=4):
        warm = opt.solve(feet, sup, body)
        cold = solve_posture(robot, feet, sup, body, solver="osqp")
        assert warm.found == cold.found
        assert warm.margin == pytest.approx(cold.margin, abs=2e-3)
    assert opt.solves == 10


def test_the_extension_path_takes_the_same_iterates_as_the_wrapper(robot: Hexapod) -> None:
    """The hot path calls osqp 1.x's extension solver directly; the public update/solve
    wrapper, given the same data, gives the same solutions bit for bit."""
    fast, plain = PostureOptimizer(robot, solver="osqp"), PostureOptimizer(robot, solver="osqp")
    assert isinstance(fast._workspace, _OsqpWorkspace) and fast._workspace._ext is not None
    assert isinstance(plain._workspace, _OsqpWorkspace)
    plain._workspace._ext = None
    for feet, sup, body in random_stances(robot, 12, seed=8):
        a, b = fast.solve(feet, sup, body), plain.solve(feet, sup, body)
        assert a.extras["iterations"] == b.extras["iterations"]
        np.testing.assert_array_equal(a.extras["x"], b.extras["x"])
        assert a.pose.position.tolist() == b.pose.position.tolist()


def test_the_two_workspaces_solve_the_same_qp(robot: Hexapod) -> None:
    """DAQP (active set, the default) and OSQP (ADMM), each warm from stance to stance, find
    the same postures: the same stances feasible, margins and poses within their tolerances."""
    daqp, osqp = PostureOptimizer(robot), PostureOptimizer(robot, solver="osqp")
    assert daqp.solver == "daqp"
    found, after_miss, missed = 0, 0, False
    for feet, sup, body in random_stances(robot, 60, seed=11):
        a, b = daqp.solve(feet, sup, body), osqp.solve(feet, sup, body)
        assert a.found == b.found and a.extras["status"] == b.extras["status"]
        assert a.solver == "daqp-warm" and b.solver == "osqp-warm"
        assert a.margin == pytest.approx(b.margin, abs=1e-5)
        np.testing.assert_allclose(a.pose.position, b.pose.position, atol=5e-5)
        np.testing.assert_allclose(a.pose.rotation, b.pose.rotation, atol=5e-5)
        found += a.found
        after_miss += a.found and missed
        missed = not a.found
    # some stances are infeasible, and the one after is still solved: the working set an
    # infeasible solve leaves behind is only a start
    assert 45 <= found < 60 and after_miss >= 1
    with pytest.raises(SolverNotFoundError, match="'daqp', 'osqp'"):
        PostureOptimizer(robot, solver="quadprog")


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_solve_batch_is_each_stance_alone(robot: Hexapod, solver: str) -> None:
    stances = random_stances(robot, 12, seed=6)
    feet = np.array([f for f, _, _ in stances])
    sup = np.array([s for _, s, _ in stances])
    bodies = [b for _, _, b in stances]
    cfg = PostureConfig(required_margin=0.0)  # every stance feasible
    many = PostureOptimizer(robot, cfg, solver=solver).solve_batch(feet, sup, bodies)
    for k, (f, s, b) in enumerate(stances):
        # a fresh workspace per stance: the batch's warm starts change the iterates, not the optimum
        one = PostureOptimizer(robot, cfg, solver=solver).solve(f, s, b)
        assert many[k].found == one.found
        assert many[k].margin == pytest.approx(one.margin, abs=1e-5)
        assert many[k].margin >= many[k].margin_before - 1e-12
        # one after another in one workspace (OSQP 1.1 misread row views of the batch's arrays:
        # the KKT matrix did not factor and the solves ran to thousands of iterations)
        assert many[k].extras["status"] == one.extras["status"]
    assert max(r.extras["iterations"] for r in many) < 4000
    assert (
        PostureOptimizer(robot).solve_batch(np.zeros((0, 6, 3)), np.zeros((0, 6), bool), []) == []
    )
    with pytest.raises(InvalidInputError, match="bodies"):
        PostureOptimizer(robot).solve_batch(feet, sup, bodies[:3])


def test_infeasible_and_bad_requests(robot: Hexapod, stance) -> None:  # type: ignore[no-untyped-def]
    feet, sup = stance
    res = solve_posture(robot, feet, sup, BODY, config=PostureConfig(required_margin=0.25))
    assert not res.found and "cannot be reached" in res.reason
    assert res.pose == BODY and res.margin == res.margin_before
    with pytest.raises(
        SolverNotFoundError,
        match="posture solver 'gurobi' is not available; available posture solvers: 'daqp', 'ipopt', 'osqp'",
    ):
        solve_posture(robot, feet, sup, BODY, solver="gurobi")
    with pytest.raises(InvalidInputError, match="at least three stance feet, got 2"):
        solve_posture(robot, feet, [True, True, False, False, False, False], BODY)
    assert {"osqp", "ipopt"} <= set(available_posture_solvers())
    with pytest.raises(
        InvalidInputError, match=r"required_margin must be in \[0, margin_cap = 0\.3\) m, got 0\.5"
    ):
        PostureConfig(required_margin=0.5)


def test_ground_clearance_lifts_the_body(robot: Hexapod, stance) -> None:  # type: ignore[no-untyped-def]
    feet, sup = stance
    low = BodyPose(position=(0.0, 0.0, 0.12))
    res = solve_posture(robot, feet, sup, low, ground_height=0.09)
    assert res.pose.position[2] >= 0.09 + 0.02 + robot.geometry.body_height / 2 - 1e-4


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_the_hot_path_reports_what_it_cannot_do(robot: Hexapod, stance, solver: str) -> None:  # type: ignore[no-untyped-def]
    feet, sup = stance
    opt = PostureOptimizer(robot, PostureConfig(required_margin=0.25), solver=solver)
    res = opt.solve(feet, sup, BODY)
    assert not res.found and res.reason == f"{solver.upper()}: primal infeasible"
    assert res.pose == BODY and res.margin == res.margin_before
    # three supports in a line: no polygon, no margin to raise; the input pose comes back
    line = feet.copy()
    line[[0, 1, 2], 0] = 0.05
    line[[0, 1, 2], 1] = [-0.2, 0.0, 0.2]
    three = np.array([True, True, True, False, False, False])
    res = PostureOptimizer(robot, solver=solver).solve(line, three, BODY)
    assert not res.found and res.pose == BODY and "no support polygon" in res.reason
    assert res.margin < 0
    with pytest.raises(InvalidInputError, match="finite"):
        opt.solve(np.full((6, 3), np.nan), sup, BODY)


def _apply_step_by_numpy(body: BodyPose, x: np.ndarray) -> BodyPose:
    """A posture step read in numpy: the shift, and Rodrigues' matrix of the rotation
    vector before the body's rotation."""
    import math

    from hexplan.model.geometry import rpy_from_rotation

    def skew(v: np.ndarray) -> np.ndarray:
        return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])

    w = np.asarray(x[3:6])
    th = float(np.linalg.norm(w))
    if th < 1e-12:
        Rv = np.eye(3) + skew(w)
    else:
        K = skew(w / th)
        Rv = np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K
    R = Rv @ body.rotation
    return BodyPose(position=body.position + np.asarray(x[:3]), rpy=rpy_from_rotation(R))


def test_a_posture_step_is_the_rule_read_in_numpy() -> None:
    from hexplan.phase.posture import _stepped, apply_step

    rng = np.random.default_rng(8)
    bodies = [
        BodyPose(position=rng.normal(0.0, 1.0, 3), rpy=rng.uniform(-1.5, 1.5, 3))
        for _ in range(300)
    ]
    x = rng.normal(0.0, 0.05, (300, 7))
    x[:20, 3:6] = 0.0  # no rotation
    x[20:40, 3:6] *= 1e-12  # below Rodrigues' threshold
    x[40:60, 3:5] = 0.0  # about one axis
    got = _stepped(bodies, x[:, :6])
    for k, (b, pose) in enumerate(zip(bodies, got, strict=True)):
        want = _apply_step_by_numpy(b, x[k])
        for a, w in ((pose.position, want.position), (pose.rpy, want.rpy)):
            np.testing.assert_array_equal(a, w)
            np.testing.assert_array_equal(np.signbit(a), np.signbit(w))
        np.testing.assert_array_equal(pose.rotation, want.rotation)
    assert apply_step(bodies[0], x[0]) == got[0]


def test_a_posture_step_needs_six_entries() -> None:
    from hexplan.phase.posture import apply_step

    with pytest.raises(InvalidInputError, match="six entries or more, got 5"):
        apply_step(BodyPose.identity(), np.zeros(5))
