"""Kinematics against Pinocchio and by property: FK, IK, Jacobians, batches, limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hexplan.errors import InvalidInputError, NonFiniteError, ShapeError
from hexplan.model import BodyPose, Hexapod, ReachStatus
from hexplan.model.kinematics import LegKinematics

unit = arrays(np.float64, (6, 3), elements=st.floats(0.0, 1.0))


def q_in_limits(robot: Hexapod, u: np.ndarray) -> np.ndarray:
    return robot.lower + u * (robot.upper - robot.lower)


def test_analytic_fk_equals_pinocchio(robot: Hexapod) -> None:
    rng = np.random.default_rng(0)
    for q in rng.uniform(robot.lower, robot.upper, size=(1000, 6, 3)):
        err = np.abs(robot.foot_positions_in_body(q) - robot.reference_foot_positions_in_body(q))
        assert err.max() <= 1e-9


def test_world_fk_applies_body_pose(robot: Hexapod) -> None:
    q = robot.neutral_configuration()
    body = BodyPose(position=(0.3, -0.1, 0.15), rpy=(0.05, -0.1, 0.7))
    expected = robot.foot_positions_in_body(q) @ body.rotation.T + body.position
    np.testing.assert_allclose(robot.foot_positions(q, body), expected, atol=1e-12)
    np.testing.assert_allclose(robot.foot_positions(q), robot.foot_positions_in_body(q))


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(unit)
def test_fk_of_ik_returns_reachable_targets(robot: Hexapod, u: np.ndarray) -> None:
    q = q_in_limits(robot, u)
    target = robot.foot_positions_in_body(q)
    sol = robot.inverse_kinematics_in_body(target)
    assert sol.solver == "analytic"
    assert sol.all_reachable, sol.reasons
    assert robot.within_limits(sol.q).all()
    np.testing.assert_allclose(robot.foot_positions_in_body(sol.q), target, atol=1e-9)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(arrays(np.float64, (6, 3), elements=st.floats(-1.0, 1.0)))
def test_any_target_gives_angles_within_limits(robot: Hexapod, feet: np.ndarray) -> None:
    sol = robot.inverse_kinematics_in_body(feet)
    assert robot.within_limits(sol.q).all()
    # a leg flagged reachable really reaches; one flagged unreachable does not
    err = np.linalg.norm(robot.foot_positions_in_body(sol.q) - feet, axis=1)
    assert np.all(err[sol.reachable] < 1e-9)
    batch = robot.inverse_kinematics_batch(feet[None])
    np.testing.assert_array_equal(batch.status[0], sol.status)
    np.testing.assert_allclose(batch.q[0], sol.q, atol=1e-9)


def test_unreachable_targets_say_why(robot: Hexapod) -> None:
    feet = np.array(robot.neutral_feet_in_body())
    m = robot.geometry.mount_positions
    feet[0] = m[0] + [1.0, -1.0, -0.5]  # far away
    feet[1] = m[1] + [0.0, -0.05, -0.01]  # inside the femur-tibia annulus
    feet[2] = m[2] + [0.25, 0.0, -0.1]  # toward the body: beyond the coxa's ±1 rad
    sol = robot.inverse_kinematics_in_body(feet)
    assert sol.reasons[:3] == ("too_far", "too_close", "coxa_limit")
    assert sol.reachable.tolist() == [False, False, False, True, True, True]
    assert robot.within_limits(sol.q).all()
    assert not robot.is_reachable(feet).all()
    assert ReachStatus(sol.status[0]) is ReachStatus.TOO_FAR


def test_femur_and_tibia_limits_are_reported() -> None:
    from hexplan.model import HexapodGeometry, LegGeometry

    g = HexapodGeometry.default()
    tight = tuple(
        LegGeometry(
            mount_position=leg.mount_position,
            mount_yaw=leg.mount_yaw,
            coxa=leg.coxa,
            femur=leg.femur,
            tibia=leg.tibia,
            lower=(-1.0, -0.1, 0.5),
            upper=(1.0, 0.1, 1.0),
        )
        for leg in g.legs
    )
    robot = Hexapod(HexapodGeometry(legs=tight))
    q = np.tile([0.0, 0.0, 0.75], (6, 1))  # within the tight limits
    q[0] = (0.0, 1.0, 0.75)  # femur 1.0 rad > 0.1 rad
    q[1] = (0.0, 0.0, 0.2)  # tibia 0.2 rad < 0.5 rad
    feet = robot.foot_positions_in_body(q)  # FK does not check limits
    sol = robot.inverse_kinematics_in_body(feet)
    assert sol.reasons[0] == "femur_limit"
    assert sol.reasons[1] == "tibia_limit"
    assert sol.reasons[2:] == ("reachable",) * 4


def test_jacobians_match_pinocchio_and_finite_differences(robot: Hexapod) -> None:
    rng = np.random.default_rng(1)
    eps = 1e-7
    for q in rng.uniform(robot.lower, robot.upper, size=(50, 6, 3)):
        J = robot.foot_jacobians(q)
        np.testing.assert_allclose(J, robot.reference_foot_jacobians(q), atol=1e-9)
        for j in range(3):
            dq = np.zeros((6, 3))
            dq[:, j] = eps
            fd = (robot.foot_positions_in_body(q + dq) - robot.foot_positions_in_body(q - dq)) / (
                2 * eps
            )
            np.testing.assert_allclose(J[:, :, j], fd, atol=1e-7)


def test_batched_fk_and_ik_match_the_single_path(robot: Hexapod) -> None:
    rng = np.random.default_rng(2)
    q = rng.uniform(robot.lower, robot.upper, size=(200, 6, 3))
    feet = robot.foot_positions_batch(q)
    for i in range(0, 200, 17):
        np.testing.assert_allclose(feet[i], robot.foot_positions_in_body(q[i]), atol=1e-14)
    sol = robot.inverse_kinematics_batch(feet)
    assert sol.reachable.shape == (200, 6) and sol.all_reachable
    np.testing.assert_allclose(robot.foot_positions_batch(sol.q), feet, atol=1e-9)
    with pytest.raises(InvalidInputError, match=r"one configuration"):
        _ = sol.reasons


def test_ik_with_body_pose(robot: Hexapod) -> None:
    body = BodyPose(position=(0.5, 0.2, 0.12), rpy=(0.1, -0.15, 0.4))
    q = robot.neutral_configuration()
    feet_world = robot.foot_positions(q, body)
    sol = robot.inverse_kinematics(feet_world, body)
    np.testing.assert_allclose(robot.foot_positions(sol.q, body), feet_world, atol=1e-9)


def test_neutral_stance(robot: Hexapod) -> None:
    feet = robot.neutral_feet_in_body(0.1)
    np.testing.assert_allclose(feet[:, 2], -0.1)
    q = robot.neutral_configuration(0.1)
    np.testing.assert_allclose(robot.foot_positions_in_body(q), feet, atol=1e-12)
    with pytest.raises(InvalidInputError, match=r"no neutral stance at height 0\.4 m"):
        robot.neutral_configuration(0.4)
    with pytest.raises(InvalidInputError, match=r"height must be > 0"):
        robot.neutral_feet_in_body(-0.1)


def test_workspace_samples_are_reachable(robot: Hexapod) -> None:
    pts = robot.sample_workspace(3, 500, rng=np.random.default_rng(3))
    assert pts.shape == (500, 3)
    feet = np.broadcast_to(robot.neutral_feet_in_body(), (500, 6, 3)).copy()
    feet[:, 3] = pts
    assert robot.inverse_kinematics_batch(feet).all_reachable
    with pytest.raises(InvalidInputError, match=r"leg must be an index 0\.\.5, got 6"):
        robot.sample_workspace(6, 10)


def test_limits_helpers(robot: Hexapod) -> None:
    q = np.full((6, 3), 5.0)
    assert not robot.within_limits(q).any()
    np.testing.assert_array_equal(robot.clamp_to_limits(q), robot.upper)
    assert robot.within_limits(np.zeros((4, 6, 3))).shape == (4, 6, 3)
    with pytest.raises(ValueError, match="read-only"):
        robot.lower[0, 0] = 0.0


def test_bad_input_messages(robot: Hexapod) -> None:
    with pytest.raises(ShapeError, match=r"q must have shape \(6, 3\), got shape \(5, 3\)"):
        robot.foot_positions_in_body(np.zeros((5, 3)))
    nan = np.zeros((6, 3))
    nan[2, 1] = np.nan
    with pytest.raises(NonFiniteError, match=r"feet must be finite, got nan at index \(2, 1\)"):
        robot.inverse_kinematics_in_body(nan)
    with pytest.raises(NonFiniteError, match=r"q must be finite"):
        robot.foot_positions_in_body(nan)
    with pytest.raises(ShapeError, match=r"feet must have shape \(N, 6, 3\)"):
        robot.inverse_kinematics_batch(np.zeros((6, 3)))
    with pytest.raises(ShapeError, match=r"q must be an array of numbers"):
        robot.foot_positions_in_body("not an array")
    # python lists and int arrays are accepted on the fast path too
    np.testing.assert_allclose(
        robot.foot_positions_in_body(np.zeros((6, 3), dtype=int).tolist()),
        robot.foot_positions_in_body(np.zeros((6, 3))),
    )


def _ik_by_numpy(robot: Hexapod, feet: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The batched IK's rule read in numpy, candidate by candidate over all legs at once (the
    compiled pass must give it to the bit): coxa toward the foot or turned by π, the tibia
    bent down or up; the first candidate within the limits (1e-9 rad slack), clamped, else
    the first, clamped, with its reason."""
    k = LegKinematics.from_geometry(robot.geometry)
    c, f, t = k.lengths[:, 0], k.lengths[:, 1], k.lengths[:, 2]
    d = feet - k.mounts
    cy, sy = np.cos(k.yaws), np.sin(k.yaws)
    lx, ly = cy * d[..., 0] + sy * d[..., 1], cy * d[..., 1] - sy * d[..., 0]
    y = -d[..., 2]
    q0, rho = np.arctan2(ly, lx), np.hypot(lx, ly)
    cands = []
    for flip in (False, True):
        qc = np.where(q0 > 0.0, q0 - np.pi, q0 + np.pi) if flip else q0
        x = -rho - c if flip else rho - c
        D = (x * x + y * y - f * f - t * t) / (2.0 * f * t)
        reach = np.where(D > 1.0, 1, np.where(D < -1.0, 2, 0))
        q2 = np.arccos(np.clip(D, -1.0, 1.0))
        base, off = np.arctan2(y, x), np.arctan2(t * np.sin(q2), f + t * np.cos(q2))
        for sign in (1.0, -1.0):
            q = np.stack((qc, np.mod(base - sign * off + np.pi, 2 * np.pi) - np.pi, sign * q2), -1)
            v = np.zeros(q.shape[:-1], dtype=int)
            for j in (2, 1, 0):
                v[(q[..., j] < k.lower[:, j] - 1e-9) | (q[..., j] > k.upper[:, j] + 1e-9)] = 3 + j
            cands.append((q, np.where(reach > 0, reach, v)))
    q_best, status = cands[0][0].copy(), cands[0][1].copy()
    pending = np.ones(status.shape, dtype=bool)
    for q, v in cands:
        take = pending & (v == 0)
        q_best[take], status[take] = q[take], 0
        pending &= ~take
    return np.clip(q_best, k.lower, k.upper), status


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    noise=arrays(float, (40, 6, 3), elements=st.floats(-1.0, 1.0)),
    scale=st.sampled_from([0.005, 0.05, 0.15, 0.4]),
)
def test_batched_ik_is_the_rule_read_in_numpy(
    robot: Hexapod, noise: np.ndarray, scale: float
) -> None:
    """The compiled IK gives the numpy reading's angles and reasons to the bit, near the
    nominal stance and far from it (too far, too close, at each joint's limit)."""
    feet = robot.neutral_feet_in_body(0.12) + scale * noise
    sol = robot.inverse_kinematics_batch(feet)
    q, status = _ik_by_numpy(robot, feet)
    np.testing.assert_array_equal(sol.q, q)
    np.testing.assert_array_equal(sol.status, status)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    q=arrays(float, (30, 6, 3), elements=st.floats(-2.0, 2.0)),
    rpy=arrays(float, (30, 3), elements=st.floats(-3.2, 3.2)),
    p=arrays(float, (30, 3), elements=st.floats(-5.0, 5.0)),
)
def test_compiled_joints_in_the_world_are_numpys_product(
    robot: Hexapod, q: np.ndarray, rpy: np.ndarray, p: np.ndarray
) -> None:
    """The compiled joints-to-world pass gives numpy's ``joints @ R.T + p`` to the bit (its
    matrix product as numpy's OpenBLAS rounds it, hexplan._jit.fma's chain)."""
    from hexplan.model.geometry import rotations_from_rpy

    R = rotations_from_rpy(rpy)
    joints = robot.joint_positions_batch(q).reshape(30, 24, 3)
    want = (joints @ np.swapaxes(R, -1, -2) + p[:, None]).reshape(30, 6, 4, 3)
    got = LegKinematics.from_geometry(robot.geometry).joint_positions_world(q, R, p)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(np.signbit(got), np.signbit(want))  # zeros' signs too


def test_joints_in_the_world_refuse_mismatched_shapes(robot: Hexapod) -> None:
    kin = LegKinematics.from_geometry(robot.geometry)
    with pytest.raises(ShapeError, match="joint_positions_world needs"):
        kin.joint_positions_world(np.zeros((2, 6, 3)), np.zeros((1, 3, 3)), np.zeros((2, 3)))


def _feet_by_python(kin: LegKinematics, q: np.ndarray) -> np.ndarray:
    """The scalar FK in plain ``math`` over six legs (the loop the compiled pass replaced; it
    must give it to the bit): the joints' loop's last point, the same arithmetic."""
    return _joints_by_python(kin, q)[:, 3].copy()


def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


def _violation(q: tuple[float, float, float], leg: list[float]) -> int:
    for j in range(3):  # coxa first
        if q[j] < leg[9 + j] - 1e-9 or q[j] > leg[12 + j] + 1e-9:
            return 3 + j
    return 0


def _all_candidates(
    q0: float, rho: float, y: float, leg: list[float]
) -> tuple[int, tuple[float, float, float]]:
    """Every closed-form candidate of one leg in order: (status, clamped angles)."""
    _, _, _, c, f, t, _, _, _, l0, l1, l2, u0, u1, u2 = leg
    first = None
    pi = math.pi
    for qc, x in ((q0, rho - c), (q0 - pi if q0 > 0.0 else q0 + pi, -rho - c)):
        D = (x * x + y * y - f * f - t * t) / (2.0 * f * t)
        st = 0
        if D > 1.0:
            st, D = 1, 1.0
        elif D < -1.0:
            st, D = 2, -1.0
        q2 = math.acos(D)
        base = math.atan2(y, x)
        off = math.atan2(t * math.sqrt(1.0 - D * D), f + t * D)
        wrap = lambda a: (a + math.pi) % (2.0 * math.pi) - math.pi  # noqa: E731
        for q1, q2s in ((wrap(base - off), q2), (wrap(base + off), -q2)):
            v = st or _violation((qc, q1, q2s), leg)
            if v == 0:
                return 0, (_clip(qc, l0, u0), _clip(q1, l1, u1), _clip(q2s, l2, u2))
            if first is None:
                first = (v, qc, q1, q2s)
    assert first is not None
    v, qc, q1, q2s = first
    return v, (_clip(qc, l0, u0), _clip(q1, l1, u1), _clip(q2s, l2, u2))


def _inverse_by_python(kin: LegKinematics, feet: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The scalar IK in plain ``math`` over six legs (the loop the compiled pass replaced,
    with Python's ``math.hypot`` and float modulo): the fast path (the first candidate, taken
    within the limits), else the four candidates in order, each femur angle wrapped."""
    fl, q_out, status, k = feet.ravel().tolist(), [], [], 0
    pi = math.pi
    for leg in kin._leg_table.tolist():
        _, cpsi, spsi, c, f, t, mx, my, mz, l0, l1, l2, u0, u1, u2 = leg
        dx, dy, y = fl[k] - mx, fl[k + 1] - my, mz - fl[k + 2]
        k += 3
        lx, ly = cpsi * dx + spsi * dy, cpsi * dy - spsi * dx
        q0, rho = math.atan2(ly, lx), math.hypot(lx, ly)
        x = rho - c
        D = (x * x + y * y - f * f - t * t) / (2.0 * f * t)
        if -1.0 <= D <= 1.0:
            q2 = math.acos(D)
            q1 = math.atan2(y, x) - math.atan2(t * math.sqrt(1.0 - D * D), f + t * D)
            if q1 < -pi:
                q1 += 2.0 * pi
            if _violation((q0, q1, q2), leg) == 0:
                q_out += (_clip(q0, l0, u0), _clip(q1, l1, u1), _clip(q2, l2, u2))
                status.append(0)
                continue
        v, qs = _all_candidates(q0, rho, y, leg)
        q_out += qs
        status.append(v)
    return np.array(q_out).reshape(6, 3), np.array(status, dtype=np.int8)


@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(q=arrays(float, (6, 3), elements=st.floats(-4.0, 4.0)))
def test_compiled_scalar_fk_is_the_python_loop(robot: Hexapod, q: np.ndarray) -> None:
    """The one-configuration FK gives the plain-``math`` loop's feet to the bit."""
    kin = LegKinematics.from_geometry(robot.geometry)
    got = robot.foot_positions_in_body(q)
    np.testing.assert_array_equal(got, _feet_by_python(kin, q))
    np.testing.assert_array_equal(np.signbit(got), np.signbit(_feet_by_python(kin, q)))


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    noise=arrays(float, (6, 3), elements=st.floats(-1.0, 1.0)),
    scale=st.sampled_from([0.0, 1e-6, 0.005, 0.05, 0.15, 0.4, 3.0]),
    height=st.sampled_from([0.06, 0.12, 0.2]),
)
def test_compiled_scalar_ik_is_the_python_loop(
    robot: Hexapod, noise: np.ndarray, scale: float, height: float
) -> None:
    """The one-configuration IK gives the plain-``math`` loop's angles and reasons to the bit:
    near the nominal stance (the fast path), at and past each joint's limit, too far, too
    close, and behind the coxa axis (the other candidates)."""
    kin = LegKinematics.from_geometry(robot.geometry)
    feet = robot.neutral_feet_in_body(height) + scale * noise
    sol = robot.inverse_kinematics_in_body(feet)
    q, status = _inverse_by_python(kin, feet)
    np.testing.assert_array_equal(sol.q, q)
    np.testing.assert_array_equal(np.signbit(sol.q), np.signbit(q))
    np.testing.assert_array_equal(sol.status, status)


def test_compiled_scalar_ik_takes_every_candidate(robot: Hexapod) -> None:
    """Targets that need each path (fast, a later candidate, none): the same as the loop."""
    kin = LegKinematics.from_geometry(robot.geometry)
    rng = np.random.default_rng(3)
    seen = set()
    for _ in range(3000):
        feet = rng.uniform(-0.5, 0.5, size=(6, 3))
        sol = robot.inverse_kinematics_in_body(feet)
        q, status = _inverse_by_python(kin, feet)
        np.testing.assert_array_equal(sol.q, q)
        np.testing.assert_array_equal(sol.status, status)
        seen.update(status.tolist())
    assert {0, 1, 3, 4, 5} <= seen  # reachable, too far and each joint's limit


def _joints_by_python(kin: LegKinematics, q: np.ndarray) -> np.ndarray:
    """The scalar joint positions in plain ``math`` over six legs (the loop the compiled pass
    replaced)."""
    ql, out, k = q.ravel().tolist(), [], 0
    for psi, c, f, t, mx, my, mz in kin._fk_table.tolist():
        q1 = ql[k + 1]
        q12 = q1 + ql[k + 2]
        a = psi + ql[k]
        k += 3
        ca, sa = math.cos(a), math.sin(a)
        r1 = c + f * math.cos(q1)
        z1 = mz - f * math.sin(q1)
        r2 = r1 + t * math.cos(q12)
        out += (mx, my, mz, mx + ca * c, my + sa * c, mz, mx + ca * r1, my + sa * r1, z1)
        out += (mx + ca * r2, my + sa * r2, z1 - t * math.sin(q12))
    return np.array(out).reshape(6, 4, 3)


@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(q=arrays(float, (6, 3), elements=st.floats(-4.0, 4.0)))
def test_compiled_scalar_joints_are_the_python_loop(robot: Hexapod, q: np.ndarray) -> None:
    """The one-configuration joint positions give the plain-``math`` loop's to the bit."""
    got = robot.joint_positions_in_body(q)
    want = _joints_by_python(LegKinematics.from_geometry(robot.geometry), q)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(np.signbit(got), np.signbit(want))
    with pytest.raises(NonFiniteError, match="q must be finite"):
        robot.joint_positions_in_body(np.where(q == q[0, 0], np.inf, q))


@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    q=arrays(float, (6, 3), elements=st.floats(-4.0, 4.0)),
    p=arrays(float, (3,), elements=st.floats(-5.0, 5.0)),
    rpy=arrays(float, (3,), elements=st.floats(-3.2, 3.2)),
)
def test_one_configurations_joints_in_the_world_are_numpys_product(
    robot: Hexapod, q: np.ndarray, p: np.ndarray, rpy: np.ndarray
) -> None:
    """``joint_positions_in_world`` gives ``body.points_to_world(joint_positions_in_body(q))``
    to the bit, zeros' signs included, and names a non-finite angle."""
    body = BodyPose(p, rpy)
    got = robot.joint_positions_in_world(q, body)
    want = body.points_to_world(robot.joint_positions_in_body(q))
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(np.signbit(got), np.signbit(want))
    with pytest.raises(NonFiniteError, match="q must be finite"):
        robot.joint_positions_in_world(np.where(q == q[0, 0], np.nan, q), body)


def test_clamped_inverse_is_the_clipped_inverse(robot: Hexapod) -> None:
    """``clamped_inverse_batch`` (the trajectory's joint targets, one compiled pass) is
    ``clamp_to_limits(inverse_kinematics_batch(...).q)`` to the bit: reachable and
    unreachable feet, and feet that drive a joint past its limit."""
    rng = np.random.default_rng(3)
    nominal = robot.neutral_feet_in_body()
    feet = nominal + rng.normal(0.0, 0.06, (400, 6, 3))
    feet[::7] *= 3.0  # far out of reach
    got = robot.clamped_inverse_batch(feet)
    want = robot.clamp_to_limits(robot.inverse_kinematics_batch(feet).q)
    assert got.tobytes() == want.tobytes()
    assert (~robot.inverse_kinematics_batch(feet).reachable).any()


@settings(max_examples=300, deadline=None)
@given(
    v=st.floats(allow_nan=True) | st.sampled_from([0.0, -0.0, 1.0, -1.0]),
    lo=st.sampled_from([-1.0, 0.0, -0.0, -np.inf, np.nan]),
    hi=st.sampled_from([1.0, 0.0, -0.0, np.inf, np.nan]),
)
def test_one_floats_clip_is_numpys(v: float, lo: float, hi: float) -> None:
    """The kernels' ``np_clip`` is ``np.clip`` of one float, signed zeros and NaNs included."""
    from hexplan.model.kinematics import np_clip

    want = np.clip(np.array([v]), np.array([lo]), np.array([hi]))[0]
    assert np.array([np_clip(v, lo, hi)]).tobytes() == np.array([want]).tobytes()
