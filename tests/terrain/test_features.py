"""Terrain recognition (paper §2.1): kinds, parameters within the issue's tolerances, limits."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from hexplan.errors import InvalidInputError
from hexplan.model import BodyPose, Hexapod
from hexplan.terrain import (
    EmptyPointCloudError,
    Lidar,
    PointCloud,
    RobotTerrainLimits,
    Terrain,
    TerrainFeatureExtractor,
    TerrainKind,
    walk_and_recognize,
)


@pytest.fixture(scope="module")
def limits(robot: Hexapod) -> RobotTerrainLimits:
    return RobotTerrainLimits.from_robot(robot)


def recognize(
    robot: Hexapod, limits: RobotTerrainLimits, terrain: Terrain, stop: float = 0.4, seed: int = 0
):  # type: ignore[no-untyped-def]
    ex = TerrainFeatureExtractor(robot, limits=limits)
    f = walk_and_recognize(ex, Lidar(seed=seed), terrain, stop)
    assert f is not None
    return f, ex


def test_limits_come_from_the_robot(limits: RobotTerrainLimits) -> None:
    # the paper's 80 mm step and 100 mm trench must be within reach, a 120 mm step not
    assert 0.08 <= limits.max_step_height < 0.12
    assert limits.max_trench_width > 0.10
    assert limits.max_slope == pytest.approx(math.radians(35))


@pytest.mark.parametrize("deg", [5.0, 15.0, 25.0, 33.0])
def test_slope_angle_within_one_degree(
    robot: Hexapod, limits: RobotTerrainLimits, deg: float
) -> None:
    f, ex = recognize(robot, limits, Terrain.slope(math.radians(deg), start=0.7))
    assert f.kind is TerrainKind.SLOPE and f.traversable
    assert abs(math.degrees(f.angle) - deg) <= 1.0
    body_x = ex._poses[-1].position[0]
    assert f.distance == pytest.approx(0.7 - body_x, abs=0.03)


@pytest.mark.parametrize("h", [0.03, 0.05, 0.08, 0.10, -0.03, -0.05, -0.08, -0.10])
def test_step_height_within_5_mm(robot: Hexapod, limits: RobotTerrainLimits, h: float) -> None:
    f, ex = recognize(robot, limits, Terrain.step(h, start=0.6))
    assert f.kind is (TerrainKind.STEP_UP if h > 0 else TerrainKind.STEP_DOWN)
    assert abs(f.height - h) <= 0.005
    assert f.traversable == (abs(h) <= limits.max_step_height)
    assert f.distance == pytest.approx(0.6 - ex._poses[-1].position[0], abs=0.02)


@pytest.mark.parametrize("w", [0.05, 0.08, 0.10, 0.15])
def test_trench_width_within_10_mm(robot: Hexapod, limits: RobotTerrainLimits, w: float) -> None:
    f, ex = recognize(robot, limits, Terrain.trench(w, depth=0.2, start=0.6))
    assert f.kind is TerrainKind.TRENCH
    assert abs(f.width - w) <= 0.010
    assert f.traversable
    assert f.distance == pytest.approx(0.6 - ex._poses[-1].position[0], abs=0.015)


def test_flat_ground_and_untraversable_features(robot: Hexapod, limits: RobotTerrainLimits) -> None:
    assert recognize(robot, limits, Terrain.flat())[0].kind is TerrainKind.FLAT
    steep = recognize(robot, limits, Terrain.slope(math.radians(42), start=0.7))[0]
    assert steep.kind is TerrainKind.SLOPE and not steep.traversable
    wide = recognize(robot, limits, Terrain.trench(0.30, start=0.6))[0]
    assert wide.kind is TerrainKind.TRENCH and not wide.traversable
    tall = recognize(robot, limits, Terrain.step(0.14, start=0.6))[0]
    assert tall.kind is TerrainKind.STEP_UP and not tall.traversable


def test_randomized_terrains_kind_correct() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from recognition import run

    trials = run(30, seed=7)
    assert sum(t.correct for t in trials) >= 28


def test_needs_scans_and_rejects_bad_clouds(robot: Hexapod, limits: RobotTerrainLimits) -> None:
    ex = TerrainFeatureExtractor(robot, limits=limits)
    t = Terrain.flat()
    body = BodyPose(position=(0.0, 0.0, 0.12))
    lidar = Lidar(seed=0)
    assert ex.update(lidar.scan(t, body), body) is None  # fewer than min_scans
    assert ex.update(lidar.scan(t, body), body) is None
    before = len(ex._points)
    with pytest.raises(
        EmptyPointCloudError, match=r"TerrainFeatureExtractor\.update needs a point cloud"
    ):
        ex.update(PointCloud(np.zeros((0, 3))), body)
    with pytest.raises(InvalidInputError, match="update\\(\\) takes a PointCloud, got ndarray"):
        ex.update(np.zeros((10, 3)), body)  # type: ignore[arg-type]
    assert len(ex._points) == before  # nothing lost, nothing added
    assert ex.update(lidar.scan(t, body), body) is not None
