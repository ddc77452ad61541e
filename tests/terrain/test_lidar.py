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
