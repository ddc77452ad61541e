"""Leg–terrain collision: FCL capsules, the broad phase, the body box, eq. 18, swept paths."""

from __future__ import annotations

import math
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
    _clearance,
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


def _point_triangle_distances(P: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(S, F) distances of points P (S, 3) to triangles tri (F, 3, 3), in numpy: the plane's
    distance where the point projects inside, else the nearest edge's."""
    U, V, W = tri[:, 0], tri[:, 1], tri[:, 2]
    n = np.cross(V - U, W - U)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    h = np.einsum("sfk,fk->sf", P[:, None, :] - U[None], n)
    proj = P[:, None, :] - h[..., None] * n[None]
    inside = np.ones(h.shape, dtype=bool)
    for A, B, C in ((U, V, W), (V, W, U), (W, U, V)):  # on C's side of each edge
        side = np.cross(B - A, C - A)
        inside &= np.einsum("sfk,fk->sf", np.cross((B - A)[None], proj - A[None]), side) >= 0

    def to_edge(A: np.ndarray, B: np.ndarray) -> np.ndarray:
        AB = B - A
        t = np.einsum("sfk,fk->sf", P[:, None, :] - A[None], AB) / np.einsum("fk,fk->f", AB, AB)
        Q = A[None] + np.clip(t, 0.0, 1.0)[..., None] * AB[None]
        return np.asarray(np.linalg.norm(P[:, None, :] - Q, axis=-1))

    edges = np.minimum(np.minimum(to_edge(U, V), to_edge(V, W)), to_edge(W, U))
    return np.where(inside, np.abs(h), edges)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["rough", "step", "trench"]))
def test_clearance_is_the_triangles_distance(seed: int, kind: str) -> None:
    # _clearance against the distances of points along the axis to the triangles near it
    # (numpy): 201 points, then 41 more around each that could lie within a spacing of the
    # least (the distance is 1-Lipschitz along the axis); the sampled least distance lies at
    # most half the fine spacing above the true one
    t = {
        "rough": Terrain.rough(0.05, seed=seed % 100, x_range=(-0.15, 0.15), y_range=(-0.15, 0.15)),
        "step": Terrain.step(0.08, start=0.0, x_range=(-0.15, 0.15), y_range=(-0.15, 0.15)),
        "trench": Terrain.trench(0.1, start=-0.05, x_range=(-0.15, 0.15), y_range=(-0.15, 0.15)),
    }[kind]
    T = t.batch().arrays
    verts, faces = t.triangles()
    tri = verts[faces]
    grid = (t.heights.ravel(), 0, *t.shape, *t.origin, t.resolution, 0.15, 0.15)
    rng = np.random.default_rng(seed)
    tested = 0
    for _ in range(4):
        a = np.array([*rng.uniform(-0.08, 0.08, 2), 0.0])
        a[2] = mesh_height(*grid, a[0], a[1]) + rng.uniform(0.002, 0.08)
        b = a + rng.normal(0.0, 0.05, 3)
        b[:2] = np.clip(b[:2], -0.14, 0.14)
        b[2] = max(b[2], mesh_height(*grid, b[0], b[1]) + 0.002)
        r = float(rng.uniform(0.005, 0.02))
        got = _clearance(T, a, b, r, math.inf)
        s = np.linspace(0.0, 1.0, 201)
        S = a + s[:, None] * (b - a)
        depth = S[:, 2] - np.array([mesh_height(*grid, x, y) for x, y in S[:, :2]])
        if np.nanmin(depth) <= 0.0 or not np.all(np.abs(S[:, :2]) < 0.15):
            continue  # through the ground, or off the map: not what _clearance is asked
        # the triangles within reach across the ground (a nearer one would lie within it)
        reach = max(got, 0.0) + r + 0.02
        lo, hi = np.minimum(a, b)[:2] - reach, np.maximum(a, b)[:2] + reach
        near = np.all((tri[:, :, :2].max(axis=1) > lo) & (tri[:, :, :2].min(axis=1) < hi), axis=1)
        coarse = _point_triangle_distances(S, tri[near]).min(axis=1)
        step = float(np.linalg.norm(b - a)) / 200
        fine = s[coarse <= coarse.min() + step][:, None] + np.linspace(-0.005, 0.005, 41)
        F = a + np.clip(fine.ravel(), 0.0, 1.0)[:, None] * (b - a)
        want = min(coarse.min(), _point_triangle_distances(F, tri[near]).min()) - r
        assert want - step / 40 - 1e-9 <= got <= want + 1e-9
        tested += 1
        if got > 0:  # with a cap below it, the cap comes back
            assert _clearance(T, a, b, r, got / 2) == pytest.approx(got / 2, abs=1e-12)
    assert tested > 0


def test_clearances_are_fcls_or_nearer(robot: Hexapod) -> None:
    # check()'s distances against FCL's distance queries on every link: never farther, and
    # within 0.3 mm (FCL's GJK stops short: test_clearance_is_the_triangles_distance holds
    # this side to the triangles); off the map FCL measures
    rng = np.random.default_rng(4)
    nearer = 0
    for terrain in (Terrain.rough(0.05, seed=2), Terrain.step(-0.08, start=0.3)):
        c = LegTerrainCollision(robot, terrain)
        for _ in range(40):
            q = rng.uniform(robot.lower, robot.upper)
            body = BodyPose(
                position=(rng.uniform(-0.2, 0.8), rng.uniform(-0.2, 0.2), rng.uniform(0.05, 0.25)),
                rpy=rng.uniform(-0.3, 0.3, 3),
            )
            rep = c.check(q, body)
            pts, need, hit = np.empty((6, 4, 3)), np.empty((6, 3), bool), np.empty((6, 3), bool)
            pose = np.empty((6, 3, 7))
            _fcl_capsules(
                robot.joint_positions_in_world(q, body), c.foot_exclusion, c._radius,
                c._links, c._heights, False, pts, need, pose, hit,
            )  # fmt: skip
            for i in np.flatnonzero(~rep.colliding):
                fcl = np.inf
                for j in range(3):
                    shape = c._shapes[i][j]
                    shape.set_pose(pose[i, j, :3], pose[i, j, 3:])
                    fcl = min(fcl, shape.distance(c._terrain))
                assert fcl - 3e-4 <= rep.distance[i] <= fcl + 1e-9
                nearer += int(rep.distance[i] < fcl - 1e-6)
    assert nearer > 0
    far = BodyPose(position=(5.0, 0.0, 0.3))  # off the map (x to 3 m): FCL's own distance
    c = LegTerrainCollision(robot, Terrain.flat())
    rep = c.check(robot.neutral_configuration(), far)
    assert not rep.any and np.all(np.isfinite(rep.distance)) and np.all(rep.distance > 0)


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
