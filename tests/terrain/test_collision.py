"""Leg–terrain collision: FCL capsules, the broad phase, the body box, eq. 18, swept paths."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexplan.errors import InvalidInputError, NonFiniteError
from hexplan.model import BodyPose, Hexapod
from hexplan.terrain import LegTerrainCollision, Terrain, segment_collision
from hexplan.terrain._fcl import quaternion_z_to
from hexplan.terrain.batch import CELLS_MAX_SAMPLES, TerrainBatch, box_max, cells_max
from hexplan.terrain.collision import (
    _capsule_pose,
    _fcl_capsules,
    _leg_capsules,
    _segment_candidates,
    leg_collision_batch,
    segment_collision_batch,
)
from hexplan.terrain.surface import mesh_height

BODY = BodyPose(position=(0.0, 0.0, 0.12))


def test_leg_above_flat_ground_does_not_collide(robot: Hexapod) -> None:
    c = LegTerrainCollision(robot, Terrain.flat())
    rep = c.check(robot.neutral_configuration(), BODY)
    assert not rep.any
    assert np.all(rep.distance > 0.01)
    assert not segment_collision(robot, Terrain.flat(), robot.neutral_configuration(), BODY).any()


def test_tibia_pushed_into_a_step_riser_collides(robot: Hexapod) -> None:
    t = Terrain.step(0.08, start=0.2)  # the front feet stand at x ≈ 0.23: inside the riser
    c = LegTerrainCollision(robot, t)
    q = robot.neutral_configuration()
    rep = c.check(q, BODY)
    assert rep.colliding.tolist() == [True, False, False, False, False, True]
    assert rep.links[0, 2] and rep.distance[0] <= 0.0
    assert segment_collision(robot, t, q, BODY).tolist() == rep.colliding.tolist()
    # raised above the step, the same legs are free
    high = BodyPose(position=(0.0, 0.0, 0.25))
    assert not c.check(q, high).any


def test_body_box_against_the_terrain(robot: Hexapod) -> None:
    c = LegTerrainCollision(robot, Terrain.flat())
    assert c.check_body(BodyPose(position=(0, 0, 0.12))) == (
        False,
        pytest.approx(0.12 - 0.025, abs=1e-6),
    )
    hit, dist = c.check_body(BodyPose(position=(0, 0, 0.01)))
    assert hit and dist == 0.0


def test_swept_path_through_a_riser(robot: Hexapod) -> None:
    t = Terrain.step(0.08, start=0.30)
    c = LegTerrainCollision(robot, t)
    q0 = robot.neutral_configuration()
    # swing the front-right foot forward along the ground, into the riser
    feet = robot.foot_positions_in_body(q0)
    path = []
    for dx in np.linspace(0.0, 0.1, 11):
        f = feet.copy()
        f[0, 0] += dx
        path.append(robot.inverse_kinematics_in_body(f).q)
    hit = c.check_path(np.array(path), BODY)
    assert hit[0] and not hit[1:].any()
    with pytest.raises(InvalidInputError, match="11 samples but 2 body poses"):
        c.check_path(np.array(path), [BODY, BODY])


@pytest.mark.parametrize(
    "terrain",
    [
        Terrain.rough(0.05, seed=2),
        Terrain.step(0.08, start=0.3),
        Terrain.step(-0.08, start=0.3),
        Terrain.trench(0.1, start=0.3),
    ],
    ids=["rough", "step up", "step down", "trench"],
)
def test_broad_phase_never_changes_the_answer(robot: Hexapod, terrain: Terrain) -> None:
    # the broad phase (the samples' bound under each capsule's box) against FCL on every link
    c = LegTerrainCollision(robot, terrain)
    rng = np.random.default_rng(0)
    hits = skipped = 0
    for _ in range(150):
        q = rng.uniform(robot.lower, robot.upper)
        body = BodyPose(
            position=(rng.uniform(-0.2, 0.8), rng.uniform(-0.2, 0.2), rng.uniform(0.03, 0.2)),
            rpy=rng.uniform(-0.3, 0.3, 3),
        )
        fast = c.check(q, body, distance=False)
        full = c.check(q, body, distance=True)
        np.testing.assert_array_equal(fast.links, full.links)
        assert np.all((full.distance <= 0) == full.colliding)
        hits += int(full.links.sum())
        pts, need = np.empty((6, 4, 3)), np.empty((6, 3), dtype=bool)
        _fcl_capsules(
            robot.joint_positions_in_world(q, body), c.foot_exclusion, c._radius, c._links,
            c._heights, True, pts, need, np.empty((6, 3, 7)), np.empty((6, 3), dtype=bool),
        )  # fmt: skip
        skipped += 18 - int(need.sum())
    assert hits > 20 and skipped > 150 * 9  # both sides of the answer, most links skipped


@pytest.mark.parametrize(
    "terrain",
    [Terrain.rough(0.05, seed=5), Terrain.step(0.08, start=0.3), Terrain.trench(0.1, start=0.3)],
    ids=["rough", "step up", "trench"],
)
def test_a_certain_hit_is_fcls_or_a_buried_capsule(robot: Hexapod, terrain: Terrain) -> None:
    # every link the check calls touching without asking FCL (an axis point within the
    # radius above the triangles, or under them) is one FCL finds touching the surface, or
    # one wholly under it; FCL still decides the rest
    c = LegTerrainCollision(robot, terrain)
    rng = np.random.default_rng(1)
    (x0, y0), nx, ny = terrain.origin, *terrain.shape
    grid = (terrain.heights.ravel(), 0, nx, ny, x0, y0, terrain.resolution)
    grid += (terrain.x_range[1], terrain.y_range[1])
    certain = fcl_agrees = buried = fcl_decides = 0
    for _ in range(120):
        q = rng.uniform(robot.lower, robot.upper)
        body = BodyPose(
            position=(rng.uniform(-0.2, 0.8), rng.uniform(-0.2, 0.2), rng.uniform(0.05, 0.2)),
            rpy=rng.uniform(-0.3, 0.3, 3),
        )
        pts, need, hit = np.empty((6, 4, 3)), np.empty((6, 3), dtype=bool), np.empty((6, 3), bool)
        pose = np.empty((6, 3, 7))
        _fcl_capsules(
            robot.joint_positions_in_world(q, body), c.foot_exclusion, c._radius, c._links,
            c._heights, False, pts, need, pose, hit,
        )  # fmt: skip
        assert not (need & hit).any() and (need | hit).all()
        rep = c.check(q, body, distance=False)
        np.testing.assert_array_equal(rep.links[hit], True)
        for i, j in zip(*np.nonzero(hit), strict=True):
            a, b = pts[i, j], pts[i, j + 1]
            shape = c._shapes[i][j]
            p = np.empty(7)
            _capsule_pose(a, b, p)
            shape.set_pose(p[:3], p[3:])
            certain += 1
            if shape.collides(c._terrain):
                fcl_agrees += 1
                continue
            # not touching the surface: then under it, every point of the axis (21 of them,
            # against the triangles' heights: test_surface.py holds mesh_height to them)
            for x, y, z in a + np.linspace(0.0, 1.0, 21)[:, None] * (b - a):
                assert z < mesh_height(*grid, x, y)
            buried += 1
        fcl_decides += int(rep.links[need].sum())
    assert certain > 100 and fcl_agrees > certain / 2 and buried > 0 and fcl_decides > 0


def test_capsule_poses_are_the_python_readings(robot: Hexapod) -> None:
    # each capsule's centre and quaternion from the compiled pass: quaternion_z_to of the
    # axis over numpy's norm, to the bit
    c = LegTerrainCollision(robot, Terrain.flat())
    rng = np.random.default_rng(3)
    for _ in range(200):
        q = rng.uniform(robot.lower, robot.upper)
        # (held at least 0.5 m over the ground: no certain hit leaves a capsule unposed)
        body = BodyPose(
            rng.uniform(-1.0, 1.0, 3) + np.array([0, 0, 1.5]), rng.uniform(-3.2, 3.2, 3)
        )
        pts, need, pose = np.empty((6, 4, 3)), np.empty((6, 3), dtype=bool), np.empty((6, 3, 7))
        jp = robot.joint_positions_in_world(q, body)
        hit = np.empty((6, 3), dtype=bool)
        _fcl_capsules(
            jp, c.foot_exclusion, c._radius, c._links, c._heights, False, pts, need, pose, hit
        )  # fmt: skip
        assert not hit.any() and need.all()
        for i in range(6):
            np.testing.assert_array_equal(pts[i, :3], jp[i, :3])
            d = jp[i, 3] - jp[i, 2]  # the tibia stops the foot's exclusion short of it
            L = float(np.linalg.norm(d))
            shorter = max(L - c.foot_exclusion, 1e-4) / max(L, 1e-12)
            np.testing.assert_array_equal(pts[i, 3], jp[i, 2] + d * shorter)
            for j in range(3):
                a, b = pts[i, j], pts[i, j + 1]
                d = b - a
                want = (
                    *(0.5 * (a + b)),
                    *quaternion_z_to(d / max(float(np.linalg.norm(d)), 1e-12)),
                )
                np.testing.assert_array_equal(pose[i, j], want)
    # an axis straight down takes half a revolution about x
    out = np.empty(7)
    _capsule_pose(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.0]), out)
    np.testing.assert_array_equal(out, [0.0, 0.0, 0.5, 0.0, 1.0, 0.0, 0.0])


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_cells_max_bounds_the_surface_within_box_max(seed: int) -> None:
    terrains = [Terrain.rough(0.05, seed=4), Terrain.step(0.08, start=0.2)]
    batch = TerrainBatch(terrains)
    rng = np.random.default_rng(seed)
    for _ in range(40):
        t = int(rng.integers(2))
        lo = np.array([rng.uniform(-1.1, 3.0), rng.uniform(-0.7, 0.6)])
        hi = lo + rng.uniform(0.0, rng.choice([0.03, 0.3]), 2)
        bound = cells_max(batch.arrays, t, lo[0], lo[1], hi[0], hi[1])
        assert bound <= box_max(batch.arrays, t, lo[0], lo[1], hi[0], hi[1])
        x, y = rng.uniform(lo[0], hi[0], 200), rng.uniform(lo[1], hi[1], 200)
        z = batch.height_at(t, x, y)  # bilinear: within its rounding (an ulp or two) of it
        assert np.all(np.isnan(z) | (z <= bound + 1e-12))
        # a small box reads its cells' corners exactly: the highest of them
        tr = terrains[t]
        i = np.clip(
            [
                np.floor((lo[0] - tr.origin[0]) / tr.resolution),
                np.ceil((hi[0] - tr.origin[0]) / tr.resolution),
            ],
            0,
            tr.shape[0] - 1,
        )
        j = np.clip(
            [
                np.floor((lo[1] - tr.origin[1]) / tr.resolution),
                np.ceil((hi[1] - tr.origin[1]) / tr.resolution),
            ],
            0,
            tr.shape[1] - 1,
        )
        corners = tr.heights[int(i[0]) : int(i[1]) + 1, int(j[0]) : int(j[1]) + 1]
        if corners.size <= CELLS_MAX_SAMPLES:
            assert bound == corners.max()


def test_fcl_and_eq18_mostly_agree(robot: Hexapod) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from collision_agreement import agreement

    stats = agreement(robot, n=150, seed=1)
    assert stats["agreement"] >= 0.9
    # eq. 18 tests a square around the segment, wider than the capsule: the more cautious
    assert stats["eq18_only"] >= stats["fcl_only"]


def test_bad_input(robot: Hexapod) -> None:
    c = LegTerrainCollision(robot, Terrain.flat())
    q = robot.neutral_configuration().copy()
    q[3, 1] = np.nan
    with pytest.raises(NonFiniteError, match="q must be finite"):
        c.check(q, BODY)
    with pytest.raises(InvalidInputError, match="links must be among"):
        LegTerrainCollision(robot, Terrain.flat(), links=["toe"])


def _post_under_front_left_hip(height: float) -> Terrain:
    """Flat ground with one height sample raised under the front-left coxa's middle."""
    h = np.zeros((61, 61))
    h[30 + 14, 30 + 9] = height  # (0.14, 0.09) m at 10 mm spacing around the origin
    return Terrain(h, resolution=0.01, origin=(-0.3, -0.3))


@pytest.mark.parametrize(("height", "hit"), [(0.106, True), (0.094, False)])
def test_the_hips_and_thighs_are_checked_as_capsules(
    robot: Hexapod, height: float, hit: bool
) -> None:
    from hexplan.terrain.collision import leg_collision_batch

    t = _post_under_front_left_hip(height)
    assert t.height_at(0.14, 0.09) == pytest.approx(height)
    jp = BODY.points_to_world(robot.joint_positions_in_body(robot.neutral_configuration()))
    # the front-left coxa runs at z = 0.12 m with radius 0.02 m over the post
    assert np.linalg.norm(jp[5, 0, :2] - (0.12, 0.07)) < 0.01
    env = np.zeros(1, dtype=np.intp)
    hits = leg_collision_batch(robot, t.batch(), env, jp[None])[0]
    assert hits.tolist() == [False] * 5 + [hit]
    # the paper's eq. 18 alone (the lower legs) never sees it
    assert not leg_collision_batch(robot, t.batch(), env, jp[None], links=(2,)).any()
    assert not segment_collision(robot, t, robot.neutral_configuration(), BODY).any()
    # a clearance reserve makes the low post count too
    assert leg_collision_batch(robot, t.batch(), env, jp[None], clearance=0.015)[0, 5]


def _wall(x0: float) -> Terrain:
    """Flat ground with a 0.2 m wall from x = ``x0`` on."""
    h = np.zeros((81, 81))
    h[round((x0 + 0.4) / 0.01) :, :] = 0.2
    return Terrain(h, resolution=0.01, origin=(-0.4, -0.4))


def test_a_leg_nearing_a_wall_goes_deeper_into_it(robot: Hexapod) -> None:
    """leg_penetration_batch measures sideways: the body moved millimetre by millimetre
    towards a wall ahead of the front legs, their depth is negative (the gap to the ground
    below them) until leg_collision_batch finds them touching, and from then on grows by
    about the distance moved."""
    from hexplan.terrain.collision import leg_collision_batch, leg_penetration_batch

    t = _wall(0.30)
    jp = robot.joint_positions_in_body(robot.neutral_configuration())  # (6, 4, 3)
    shifts = np.linspace(0.05, 0.08, 31)
    world = np.stack([BodyPose(position=(dx, 0.0, 0.12)).points_to_world(jp) for dx in shifts])
    env = np.zeros(len(shifts), dtype=np.intp)
    depth = leg_penetration_batch(robot, t.batch(), env, world)
    hits = leg_collision_batch(robot, t.batch(), env, world)
    assert not ((depth > 0) & ~hits).any()
    for leg in (0, 5):
        touch = hits[:, leg]
        assert 0 < touch.argmax() < 20 and touch[touch.argmax() :].all()
        assert (depth[~touch, leg] < 0).all()
        grow = np.diff(depth[touch, leg])
        assert (grow > 0.0005).all() and (grow < 0.0011).all()
    # the legs behind are far from it: nothing of theirs is near the wall
    assert not hits[:, 1:5].any()


@settings(max_examples=60, deadline=None)
@given(
    dx=st.floats(-0.1, 0.1),
    dz=st.floats(-0.1, 0.05),
    q=st.lists(st.floats(-0.6, 0.6), min_size=18, max_size=18),
)
def test_depth_above_zero_only_where_the_check_touches(
    robot: Hexapod, dx: float, dz: float, q: list[float]
) -> None:
    """The depth is finer than the touch check (a sample's column against the link, not
    every sample in the link's box): wherever it finds the terrain inside a leg, so does the
    check."""
    from hexplan.terrain.collision import leg_collision_batch, leg_penetration_batch

    t = Terrain.step(0.08, start=0.2)
    cfg = robot.neutral_configuration() + np.reshape(q, (6, 3))
    world = BodyPose(position=(dx, 0.0, 0.12 + dz)).points_to_world(
        robot.joint_positions_in_body(cfg)
    )[None]
    env = np.zeros(1, dtype=np.intp)
    for links in ((0, 1, 2), (2,)):
        depth = leg_penetration_batch(robot, t.batch(), env, world, links=links)
        hits = leg_collision_batch(robot, t.batch(), env, world, links=links)
        assert not ((depth > 0) & ~hits).any()
        assert (hits | ~np.isfinite(depth) | (depth <= 0)).all()


def _leg_hits_by_numpy(
    robot: Hexapod, batch: TerrainBatch, env: Any, joints: Any, links: Any, clearance: float
) -> Any:
    """:func:`leg_collision_batch`'s rule read in numpy: its capsule groups, the pyramid's
    broad phase, and every height sample in a remaining capsule's box against the segment's
    height over it, less the radius."""
    out = np.zeros((len(joints), 6), dtype=bool)
    for n, rows, a, b, r in _leg_capsules(robot, batch, env, joints, links, clearance):
        hit, near = _segment_candidates(batch, env[rows], a, b, r)
        if near is not None:
            floor = near.z - near.radius[:, None, None]
            hit[near.rows, near.cols] = np.any(near.inside & (near.H > floor), axis=(1, 2))
        out[rows] |= hit.reshape(len(rows), n, 6).any(axis=1)
    return out


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_compiled_leg_check_is_the_rule_read_in_numpy(robot: Hexapod, seed: int) -> None:
    terrains = [Terrain.step(0.08, start=0.1), Terrain.trench(0.1, start=0.05)]
    terrains += [Terrain.rough(0.05, seed=1), Terrain.slope(np.radians(33.0), start=0.0)]
    batch = TerrainBatch(terrains)
    rng = np.random.default_rng(seed)
    B = 120
    env = rng.integers(len(terrains), size=B)
    q = rng.uniform(robot.lower, robot.upper, (B, 6, 3))
    x, y = rng.uniform(-0.5, 1.5, B), rng.uniform(-0.3, 0.3, B)
    z = np.nan_to_num(batch.height_at(env, x, y)) + rng.uniform(0.0, 0.2, B)
    joints = robot.joint_positions_batch(q) + np.stack((x, y, z), axis=1)[:, None, None]
    for links in ((0, 1, 2), (0, 1), (2,), (1,)):
        for clearance in (0.0, 0.01):
            np.testing.assert_array_equal(
                leg_collision_batch(robot, batch, env, joints, links=links, clearance=clearance),
                _leg_hits_by_numpy(robot, batch, env, joints, links, clearance),
            )
    knees, feet = joints[:, :, 2], joints[:, :, 3]
    np.testing.assert_array_equal(  # eq. 18 alone: the lower legs, as the paper has it
        segment_collision_batch(robot, batch, env, knees, feet),
        _leg_hits_by_numpy(robot, batch, env, joints, (2,), 0.0),
    )
