"""Simulated lidar and point clouds: hits lie on the terrain, noise is seeded, bad clouds fail."""

from __future__ import annotations

import numpy as np
import pytest

from hexplan.errors import InvalidInputError, NonFiniteError, ShapeError
from hexplan.model import BodyPose
from hexplan.terrain import (
    ElevationMap,
    EmptyPointCloudError,
    Lidar,
    LidarConfig,
    PointCloud,
    Terrain,
)

BODY = BodyPose(position=(0.0, 0.0, 0.12), rpy=(0.0, 0.05, 0.1))


@pytest.mark.parametrize(
    "terrain",
    [
        Terrain.flat(),
        Terrain.step(0.08, start=0.5),
        Terrain.trench(0.1, start=0.5),
        Terrain.rough(0.04, seed=1),
    ],
)
def test_noiseless_hits_lie_on_the_terrain(terrain: Terrain) -> None:
    cloud = Lidar(LidarConfig(noise_std=0.0)).scan(terrain, BODY)
    assert len(cloud) > 0.9 * Lidar().ray_count
    w = cloud.to_world(BODY)
    np.testing.assert_allclose(w[:, 2], terrain.height_at(w[:, 0], w[:, 1]), atol=1e-4)
    # points are in the body frame: in front of the sensor, below it
    assert np.all(cloud.points[:, 0] > 0.1) and np.all(cloud.points[:, 2] < 0.0)


def test_noise_is_seeded_and_of_the_configured_size() -> None:
    t = Terrain.flat()
    a = Lidar(seed=3).scan(t, BODY)
    b = Lidar(seed=3).scan(t, BODY)
    np.testing.assert_array_equal(a.points, b.points)
    exact = Lidar(LidarConfig(noise_std=0.0)).scan(t, BODY)
    err = np.linalg.norm(a.points - exact.points, axis=1)
    assert 0.003 < float(np.sqrt(np.mean(err**2))) < 0.007  # σ = 5 mm along the rays


def test_rays_leaving_the_map_return_nothing() -> None:
    body = BodyPose(position=(2.9, 0.0, 0.12))
    cloud = Lidar(LidarConfig(noise_std=0.0)).scan(Terrain.flat(), body)
    assert len(cloud) < Lidar().ray_count
    assert np.all(cloud.to_world(body)[:, 0] <= 3.0)


def test_point_cloud_validation() -> None:
    with pytest.raises(ShapeError, match=r"PointCloud\.points must have shape \(N, 3\)"):
        PointCloud(np.zeros((4, 2)))
    with pytest.raises(NonFiniteError, match=r"PointCloud\.points must be finite, got .* at row 1"):
        PointCloud(np.array([[0.0, 0, 0], [np.nan, 0, 0]]))
    empty = PointCloud(np.zeros((0, 3)))
    with pytest.raises(EmptyPointCloudError, match="needs a point cloud with at least one point"):
        empty.require_points("test")
    with pytest.raises(InvalidInputError, match=r"min_range 3\.0 must be below max_range 2\.0"):
        LidarConfig(min_range=3.0, max_range=2.0)


def test_elevation_map_accumulates_and_keeps_unknown() -> None:
    t = Terrain.step(0.08, start=0.6)
    emap = ElevationMap(resolution=0.02)
    lidar = Lidar(seed=0)
    for x in np.arange(0.0, 0.3, 0.05):
        body = BodyPose(position=(x, 0.0, 0.12))
        emap.update(lidar.scan(t, body), body)
    known = emap.known
    assert known.any() and not known.all()
    assert np.isnan(emap.height_at(-0.9, 0.5))  # behind the robot: never seen
    assert emap.height_at(0.8, 0.0) == pytest.approx(0.08, abs=0.01)
    assert emap.height_at(0.5, 0.0) == pytest.approx(0.0, abs=0.01)
    assert emap.scans == 6


@pytest.mark.parametrize(
    "terrain",
    [
        Terrain.slope(0.576, start=0.3),
        Terrain.trench(0.1, depth=0.2, start=0.4),
        Terrain.step(0.08, start=0.4),
        Terrain.step(-0.08, start=0.4),
        Terrain.rough(0.04, seed=2),
    ],
)
def test_skipping_samples_high_above_the_ground_finds_the_same_hits(terrain: Terrain) -> None:
    """The march starts where a ray may first reach the ground (Lidar._march_start); marching
    every ray from its first sample finds the same hits, to the bisection's micrometre."""
    rng = np.random.default_rng(1)
    skipped = 0
    for _ in range(6):
        x = float(rng.uniform(-1.1, 1.5))  # some off the map's back edge (x ≥ -1)
        body = BodyPose(
            position=(x, rng.uniform(-0.3, 0.3), 0.12 + float(terrain.height_at(max(x, -1), 0))),
            rpy=rng.uniform(-0.2, 0.2, 3) * [1, 1, 8],  # any heading
        )
        fast = Lidar(LidarConfig(noise_std=0.0))
        full = Lidar(LidarConfig(noise_std=0.0))
        full._march_start = lambda t, o, d: np.zeros(len(d), dtype=np.intp)  # type: ignore[method-assign]
        a, b = fast.scan(terrain, body), full.scan(terrain, body)
        origin = body.points_to_world(fast._origin_body)
        skipped += int(fast._march_start(terrain, origin, fast._dirs_body @ body.rotation.T).sum())
        np.testing.assert_array_equal(a.channels, b.channels)
        np.testing.assert_allclose(a.points, b.points, atol=2e-6)
    assert skipped > 6 * fast.ray_count  # more than a sample per ray on average


_TERRAINS = [
    Terrain.flat(),
    Terrain.slope(0.576, start=0.3),
    Terrain.trench(0.1, depth=0.2, start=0.4),
    Terrain.step(0.08, start=0.4),
    Terrain.step(-0.08, start=0.4),
    Terrain.rough(0.04, seed=2),
    Terrain.demo_course(),
]


def _poses(terrain: Terrain, n: int, seed: int) -> list[BodyPose]:
    """Bodies over the map and off its edges, at any heading, pitched and rolled."""
    rng = np.random.default_rng(seed)
    (x0, x1), (y0, y1) = terrain.x_range, terrain.y_range
    out = []
    for _ in range(n):
        x, y = float(rng.uniform(x0 - 0.3, x1 + 0.1)), float(rng.uniform(y0 - 0.1, y1 + 0.1))
        ground = float(terrain.height_at(min(max(x, x0), x1), min(max(y, y0), y1)))
        z = ground + float(rng.uniform(0.02, 0.3))
        rpy = rng.uniform(-0.35, 0.35, 3) * [1, 1, 9]
        out.append(BodyPose(position=(x, y, z), rpy=rpy))
    return out


@pytest.mark.parametrize("k", range(len(_TERRAINS)))
def test_the_compiled_passes_are_the_numpy_readings_to_the_bit(k: int) -> None:
    """The march's start, the march and the bisection, ray by ray (compiled), against their
    vectorized numpy readings: every ray's start, bracket and range, to the bit, from bodies
    over the map and off it at any heading; and whole scans, with the same noise."""
    terrain = _TERRAINS[k]
    lidar = Lidar()
    reading = Lidar()  # the same seed: the same noise
    for body in _poses(terrain, 12, seed=k):
        origin = body.points_to_world(lidar._origin_body)
        dirs = lidar._dirs_body @ body.rotation.T
        start = lidar._march_start(terrain, origin, dirs)
        np.testing.assert_array_equal(start, lidar._march_start_numpy(terrain, origin, dirs))
        lo, hi = lidar._brackets(terrain, origin, dirs, start)
        want_lo, want_hi = lidar._brackets_numpy(terrain, origin, dirs, start)
        np.testing.assert_array_equal(lo, want_lo, strict=True)
        np.testing.assert_array_equal(hi, want_hi, strict=True)
        rays = np.flatnonzero(np.isfinite(hi))
        got = lidar._ranges(terrain, origin, dirs, rays, lo[rays], hi[rays])
        want = Lidar._ranges_numpy(terrain, origin, dirs, rays, lo[rays], hi[rays])
        np.testing.assert_array_equal(got, want, strict=True)
        a, b = lidar.scan(terrain, body), _numpy_scan(reading, terrain, body)
        np.testing.assert_array_equal(a.points, b.points, strict=True)
        np.testing.assert_array_equal(a.channels, b.channels, strict=True)


def _numpy_scan(lidar: Lidar, terrain: Terrain, body: BodyPose) -> PointCloud:
    """A scan through the numpy readings alone."""
    lidar._march_start = lambda t, o, d: lidar._march_start_numpy(t, o, d)  # type: ignore[method-assign]
    lidar._brackets = lidar._brackets_numpy  # type: ignore[method-assign]
    lidar._ranges = Lidar._ranges_numpy  # type: ignore[method-assign]
    return lidar.scan(terrain, body)


def test_numpy_marches_where_the_compiled_march_cannot_say(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Where the march pass reports two equally near crossings (it returns False), the scan
    takes numpy's march: the same cloud."""
    from hexplan.terrain import lidar as lidar_module

    terrain = Terrain.step(0.08, start=0.4)
    want = Lidar().scan(terrain, BODY)
    monkeypatch.setattr(lidar_module, "_march_pass", lambda *a: False)
    got = Lidar().scan(terrain, BODY)
    np.testing.assert_array_equal(got.points, want.points, strict=True)
    np.testing.assert_array_equal(got.channels, want.channels, strict=True)
