"""Geometry and BodyPose dataclasses: defaults, validation messages, frames."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexplan.errors import GeometryError, NonFiniteError, ShapeError
from hexplan.model import LEG_NAMES, BodyPose, BodyPoses, HexapodGeometry, LegGeometry
from hexplan.model.geometry import rotation_from_rpy, rpy_from_rotation, rpy_from_rows

angles = st.floats(-3.0, 3.0, allow_nan=False)


def leg(**kw: object) -> LegGeometry:
    base: dict[str, object] = dict(
        mount_position=(0.1, -0.05, 0.0), mount_yaw=-0.7, coxa=0.05, femur=0.1, tibia=0.15
    )
    base.update(kw)
    return LegGeometry(**base)  # type: ignore[arg-type]


def test_default_geometry_is_six_legs_in_design_order() -> None:
    g = HexapodGeometry.default()
    assert len(g.legs) == 6 == len(LEG_NAMES)
    m = g.mount_positions
    assert m[0, 0] > 0 > m[0, 1]  # front right
    assert m[1, 1] < 0 and abs(m[1, 0]) < 1e-12  # middle right
    assert m[2, 0] < 0 > m[2, 1]  # rear right
    assert m[3, 0] < 0 < m[3, 1]  # rear left
    assert m[4, 1] > 0  # middle left
    assert m[5, 0] > 0 < m[5, 1]  # front left
    assert 1.5 < g.total_mass < 3.0
    with pytest.raises(ValueError, match="read-only"):
        g.mount_positions[0, 0] = 1.0


def test_dataclasses_are_frozen() -> None:
    g = HexapodGeometry.default()
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.body_mass = 3.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.legs[0].femur = 0.2  # type: ignore[misc]


@pytest.mark.parametrize("name", ["coxa", "femur", "tibia", "tibia_radius", "femur_mass"])
def test_nonpositive_lengths_and_masses_are_rejected_by_name(name: str) -> None:
    with pytest.raises(GeometryError, match=rf"LegGeometry\.{name} must be > 0, got -0\.1"):
        leg(**{name: -0.1})


def test_lower_above_upper_is_rejected() -> None:
    with pytest.raises(
        GeometryError, match=r"LegGeometry\.lower\[1\] \(femur\) = 1\.0 rad must be below"
    ):
        leg(lower=(-1.0, 1.0, 0.0), upper=(1.0, 0.5, 2.0))


def test_wrong_shape_and_nan_are_rejected() -> None:
    with pytest.raises(
        ShapeError, match=r"LegGeometry\.mount_position must have shape \(3,\), got shape \(2,\)"
    ):
        leg(mount_position=(0.1, 0.2))
    with pytest.raises(NonFiniteError, match=r"LegGeometry\.mount_yaw must be finite"):
        leg(mount_yaw=float("nan"))
    with pytest.raises(NonFiniteError, match=r"LegGeometry\.upper must be finite"):
        leg(upper=(1.0, float("inf"), 2.0))


def test_hexapod_geometry_needs_six_legs() -> None:
    legs = HexapodGeometry.default().legs
    with pytest.raises(GeometryError, match=r"six LegGeometry, got 5 item"):
        HexapodGeometry(legs=legs[:5])
    with pytest.raises(GeometryError, match=r"body_mass must be > 0"):
        HexapodGeometry(legs=legs, body_mass=0.0)


@settings(max_examples=200, deadline=None)
@given(angles, st.floats(-1.5, 1.5), angles)
def test_rotation_matches_pinocchio_rpy(r: float, p: float, y: float) -> None:
    pose = BodyPose(position=(0.1, 0.2, 0.3), rpy=(r, p, y))
    np.testing.assert_allclose(pose.rotation, pin.rpy.rpyToMatrix(r, p, y), atol=1e-12)
    back = BodyPose.from_transform(pose.transform)
    np.testing.assert_allclose(back.rotation, pose.rotation, atol=1e-9)
    np.testing.assert_allclose(np.asarray(pose.se3().homogeneous), pose.transform, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(angles, st.floats(-1.5, 1.5), angles)
def test_rpy_from_a_row_major_matrix_inverts_the_rotation(r: float, p: float, y: float) -> None:
    R = rotation_from_rpy((r, p, y))
    m = R.ravel().tolist()  # as a simulator hands it over (pybullet's getMatrixFromQuaternion)
    rows = rpy_from_rows(m[0], m[1], m[3], m[4], m[6], m[7], m[8])
    assert np.array_equal(np.array(rows), rpy_from_rotation(R))
    np.testing.assert_allclose(rows, (r, p, y), atol=1e-9)


def test_body_pose_point_transforms_invert() -> None:
    pose = BodyPose(position=(1.0, -2.0, 0.5), rpy=(0.1, -0.2, 0.3))
    pts = np.random.default_rng(0).normal(size=(10, 3))
    np.testing.assert_allclose(pose.points_to_body(pose.points_to_world(pts)), pts, atol=1e-12)
    assert pose == BodyPose(position=(1.0, -2.0, 0.5), rpy=(0.1, -0.2, 0.3))
    assert BodyPose.identity() == BodyPose()
    with pytest.raises(ValueError, match="read-only"):
        pose.position[0] = 0.0


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-5.0, 5.0), min_size=3, max_size=3), angles, st.floats(-1.5, 1.5), angles)
def test_a_pose_from_numbers_is_the_constructors(
    p: list[float], r: float, pi: float, y: float
) -> None:
    a, b = BodyPose(p, (r, pi, y)), BodyPose.from_numbers(tuple(p), (r, pi, y))
    for name in ("position", "rpy", "rotation"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
        assert not getattr(b, name).flags.writeable


def test_a_pose_from_bad_numbers_gets_the_constructors_errors() -> None:
    with pytest.raises(NonFiniteError, match=r"BodyPose\.position must be finite"):
        BodyPose.from_numbers((0.0, float("nan"), 0.0), (0.0, 0.0, 0.0))
    with pytest.raises(ShapeError, match=r"BodyPose\.rpy must have shape \(3,\)"):
        BodyPose.from_numbers((0.0, 0.0, 0.0), (0.0, 0.0))
    assert BodyPose.from_numbers((1, 2, 3), (0, 0, 0)) == BodyPose((1.0, 2.0, 3.0))  # ints too


def test_body_pose_rejects_bad_input() -> None:
    with pytest.raises(
        ShapeError, match=r"BodyPose\.position must have shape \(3,\), got shape \(4,\)"
    ):
        BodyPose(position=np.zeros(4))
    with pytest.raises(NonFiniteError, match=r"BodyPose\.rpy must be finite"):
        BodyPose(rpy=(0.0, float("nan"), 0.0))


def test_a_pose_sequence_is_the_poses_one_by_one() -> None:
    rng = np.random.default_rng(5)
    P, A = rng.normal(size=(7, 3)), rng.uniform(-1.0, 1.0, (7, 3))
    poses = BodyPose.sequence(P, A)
    assert len(poses) == 7
    for p, a, pose in zip(P, A, poses, strict=True):
        one = BodyPose(position=p, rpy=a)
        assert pose == one
        np.testing.assert_array_equal(pose.rotation, one.rotation)
        assert not pose.position.flags.writeable and not pose.rotation.flags.writeable
    P[0, 0] = 9.0  # the poses own their arrays
    assert poses[0].position[0] != 9.0
    with pytest.raises(ShapeError, match="3 positions but 2 rpy rows"):
        BodyPose.sequence(P[:3], A[:2])
    with pytest.raises(NonFiniteError, match=r"BodyPose\.sequence rpy"):
        BodyPose.sequence(P[:1], [[0.0, np.nan, 0.0]])
    assert BodyPose.sequence(np.zeros((0, 3)), np.zeros((0, 3))) == ()


def test_a_pose_array_is_the_sequence_read_when_needed() -> None:
    rng = np.random.default_rng(6)
    P, A = rng.normal(size=(5, 3)), rng.uniform(-1.0, 1.0, (5, 3))
    poses, want = BodyPoses(P, A), BodyPose.sequence(P, A)
    assert len(poses) == 5 and poses._poses == [None] * 5  # nothing built yet
    for k in (-1, 0, 3, -5):
        for name in ("position", "rpy", "rotation"):
            got, ref = getattr(poses[k], name), getattr(want[k], name)
            assert got.tobytes() == ref.tobytes() and not got.flags.writeable
    assert poses[-1] is poses[4]  # built once
    assert poses[1:4] == want[1:4] and isinstance(poses[1:4], tuple)
    assert poses == want and poses == BodyPoses(P, A) and list(poses) == list(want)
    assert poses != BodyPoses(P + 1.0, A) and poses != want[:4]
    P[0, 0] = 9.0  # the poses own their arrays
    assert poses[0].position[0] != 9.0 and not poses.positions.flags.writeable
    with pytest.raises(IndexError, match="pose 5 of 5"):
        poses[5]
    with pytest.raises(ShapeError, match="3 positions but 2 rpy rows"):
        BodyPoses(P[:3], A[:2])
    with pytest.raises(NonFiniteError, match="BodyPoses rpy"):
        BodyPoses(P[:1], [[0.0, np.nan, 0.0]])


def _rotations_by_numpy(a: np.ndarray) -> np.ndarray:
    """R = Rz(yaw)·Ry(pitch)·Rx(roll) read in numpy, element by element."""
    cr, cp, cy = np.cos(a[..., 0]), np.cos(a[..., 1]), np.cos(a[..., 2])
    sr, sp, sy = np.sin(a[..., 0]), np.sin(a[..., 1]), np.sin(a[..., 2])
    R = np.empty((*a.shape[:-1], 3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 0, 2] = (
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
    )
    R[..., 1, 0], R[..., 1, 1], R[..., 1, 2] = (
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
    )
    R[..., 2, 0], R[..., 2, 1], R[..., 2, 2] = -sp, cp * sr, cp * cr
    return R


def test_batched_rotations_are_the_rule_read_in_numpy() -> None:
    from hexplan.model.geometry import rotations_from_rpy

    rng = np.random.default_rng(11)
    a = rng.uniform(-7.0, 7.0, (40, 25, 3))
    a[0, :5] = 0.0  # zeros: the signs of zero products
    got = rotations_from_rpy(a)
    want = _rotations_by_numpy(a)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(np.signbit(got), np.signbit(want))
    np.testing.assert_array_equal(got[3, 4], rotation_from_rpy(a[3, 4]))
    assert rotations_from_rpy(np.zeros(3)).shape == (3, 3)
    with pytest.raises(ShapeError, match=r"\(\.\.\., 3\) angles"):
        rotations_from_rpy(np.zeros((4, 2)))
