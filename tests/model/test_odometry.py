"""Leg odometry: the body's pose from the measured joints, the standing feet held."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from hexplan.errors import InvalidInputError, NonFiniteError
from hexplan.model import BodyPose, Hexapod, LegOdometry
from hexplan.model.backend import MockBackend
from hexplan.planner import GaitPlanner, GaitPlannerConfig
from hexplan.terrain import Terrain

ROBOT = Hexapod()
Q0 = ROBOT.neutral_configuration()
START = BodyPose((0.0, 0.0, 0.12), (0.0, 0.0, 0.0))
TRIPOD = np.array([True, False, True, False, True, False])

small = st.floats(-1.0, 1.0)


@settings(max_examples=60, deadline=None)
@given(
    move=st.tuples(*[small] * 6),
    support=st.sampled_from(
        [np.ones(6, bool), TRIPOD, ~TRIPOD, np.array([1, 1, 0, 1, 1, 0], bool)]
    ),
)
def test_it_finds_the_body_that_kept_the_standing_feet_in_place(move, support) -> None:  # type: ignore[no-untyped-def]
    """The body moves (up to 15 mm, 0.08 rad) with the feet fixed in the world; the joints
    that IK gives there put the odometry's body on it, and its feet where they stood."""
    d = np.array(move)
    body = BodyPose(START.position + 0.015 * d[:3], 0.08 * d[3:])
    odo = LegOdometry(ROBOT, START, Q0)
    feet = odo.feet
    sol = ROBOT.inverse_kinematics(feet, body)
    assert sol.all_reachable
    est, got = odo.update(sol.q, support)
    np.testing.assert_allclose(est.position, body.position, atol=1e-9)
    np.testing.assert_allclose(est.rotation, body.rotation, atol=1e-9)
    np.testing.assert_allclose(got, feet, atol=1e-9)
    assert odo.body is est


def test_a_swing_foot_stands_where_it_landed() -> None:
    """Legs that swung are read through the new pose; at the next update they hold."""
    odo = LegOdometry(ROBOT, START, Q0)
    feet = odo.feet
    moved = feet.copy()
    moved[~TRIPOD] += (0.03, 0.0, 0.0)  # the other tripod swings 30 mm forward
    body = BodyPose(START.position + np.array([0.01, 0.0, 0.0]))
    sol = ROBOT.inverse_kinematics(moved, body)
    est, got = odo.update(sol.q, TRIPOD)  # the tripod stood
    np.testing.assert_allclose(est.position, body.position, atol=1e-9)
    np.testing.assert_allclose(got, moved, atol=1e-9)
    body2 = BodyPose(START.position + np.array([0.025, 0.0, 0.0]))
    sol2 = ROBOT.inverse_kinematics(moved, body2)
    est2, _ = odo.update(sol2.q, ~TRIPOD)  # now the landed legs stand
    np.testing.assert_allclose(est2.position, body2.position, atol=1e-9)


def test_an_imus_roll_and_pitch_replace_the_fits() -> None:
    body = BodyPose(START.position + np.array([0.01, 0.005, 0.0]), (0.03, -0.04, 0.1))
    odo = LegOdometry(ROBOT, START, Q0)
    sol = ROBOT.inverse_kinematics(odo.feet, body)
    est, _ = odo.update(sol.q, np.ones(6, bool), roll_pitch=(0.05, -0.02))
    np.testing.assert_allclose(est.rpy, (0.05, -0.02, 0.1), atol=1e-9)  # the fit's yaw
    exact = LegOdometry(ROBOT, START, Q0).update(sol.q, np.ones(6, bool), roll_pitch=(0.03, -0.04))
    np.testing.assert_allclose(exact[0].position, body.position, atol=1e-9)


def test_bad_input_is_a_clear_error_and_keeps_the_estimate() -> None:
    odo = LegOdometry(ROBOT, START, Q0)
    before, feet = odo.body, odo.feet
    with pytest.raises(InvalidInputError, match="three standing feet"):
        odo.update(Q0, [True, True, False, False, False, False])
    with pytest.raises(InvalidInputError, match=r"\(6,\)"):
        odo.update(Q0, [True] * 5)
    bad = Q0.copy()
    bad[2, 1] = np.nan
    with pytest.raises(NonFiniteError):
        odo.update(bad, np.ones(6, bool))
    with pytest.raises(InvalidInputError, match=r"roll_pitch|shape"):
        odo.update(Q0, np.ones(6, bool), roll_pitch=(0.1,))
    with pytest.raises(InvalidInputError, match="BodyPose"):
        LegOdometry(ROBOT, (0.0, 0.0, 0.1), Q0)  # type: ignore[arg-type]
    assert odo.body is before and np.array_equal(odo.feet, feet)


def test_feet_in_a_row_fix_no_rotation() -> None:
    """Three standing feet on one line leave the roll about it open: refused."""
    odo = LegOdometry(ROBOT, START, Q0)
    odo._feet[[0, 1, 2]] = [[0.2, -0.15, 0.0], [0.0, -0.15, 0.0], [-0.2, -0.15, 0.0]]
    q = ROBOT.inverse_kinematics(odo.feet, START).q
    with pytest.raises(InvalidInputError, match="in a row"):
        odo.update(q, [True, True, True, False, False, False])


def test_a_walk_observed_by_odometry_is_the_walk_planned() -> None:
    """On a back-end that reaches every target (the mock), the odometry's body after each
    step is the plan's, and the walk reaches its line as with the planned poses."""
    gp = GaitPlanner(ROBOT, Terrain.flat(), GaitPlannerConfig(planner="tripod"))
    start = gp.sim.reset(0.0)
    mock = MockBackend(ROBOT.lower, ROBOT.upper, start.q)
    odo = LegOdometry(ROBOT, start.body, start.q)
    errors: list[float] = []

    def on_step(n: int, plan, ep) -> None:  # type: ignore[no-untyped-def]
        errors.append(float(np.abs(odo.body.position - plan.body[-1].position).max()))

    ep = gp.run(mock, odo.observer(mock, gp), 0.15, max_steps=12, on_step=on_step)
    assert ep.success, ep.reason
    assert len(errors) >= 3 and max(errors) < 1e-6


def test_the_observer_takes_an_imus_roll_and_pitch_at_every_update() -> None:
    """An IMU that reads 1° of roll and -2° of pitch throughout: every observed body has them,
    and the walk planned from it still reaches its line."""
    gp = GaitPlanner(ROBOT, Terrain.flat(), GaitPlannerConfig(planner="tripod"))
    start = gp.sim.reset(0.0)
    mock = MockBackend(ROBOT.lower, ROBOT.upper, start.q)
    odo = LegOdometry(ROBOT, start.body, start.q)
    tilt = np.radians([1.0, -2.0])
    reads: list[int] = []

    def imu() -> NDArray[np.float64]:
        reads.append(1)
        return tilt

    observe = odo.observer(mock, gp, imu=imu)
    body, _ = observe()
    np.testing.assert_allclose(body.rpy[:2], tilt, atol=1e-12)
    ep = gp.run(mock, observe, 0.1, max_steps=8)
    assert ep.success, ep.reason
    assert len(reads) >= 1 + len(ep.phases)  # read at every update
    np.testing.assert_allclose(odo.body.rpy[:2], tilt, atol=1e-12)
    with pytest.raises(InvalidInputError, match="roll_pitch"):
        odo.observer(mock, gp, imu=lambda: (0.0,))()
