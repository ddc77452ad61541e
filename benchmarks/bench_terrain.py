"""Terrain benchmarks: collision of all six legs, foothold grids from one cloud, a scan, a feature
update, the elevation map a walk without a map plans on."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _harness import per_call_us, report

from hexplan.model import BodyPose, Hexapod
from hexplan.terrain import (
    MAPPING_LIDAR,
    ElevationMap,
    FootholdGridBuilder,
    LegTerrainCollision,
    Lidar,
    LidarConfig,
    Terrain,
    TerrainFeatureExtractor,
    segment_collision,
)
from hexplan.terrain.collision import _capsule_pose, _fcl_capsules


def main() -> None:
    robot = Hexapod()
    q = robot.neutral_configuration()
    body = BodyPose(position=(0.0, 0.0, 0.12))
    flat = LegTerrainCollision(robot, Terrain.flat())
    near = LegTerrainCollision(robot, Terrain.step(0.08, start=0.26))  # front tibiae at the riser
    into = LegTerrainCollision(robot, Terrain.step(0.08, start=0.2))  # front tibiae in it
    report(
        "leg–terrain collision, six legs, flat ground",
        per_call_us(lambda: flat.check(q, body, distance=False)),
        25,
        "µs",
    )
    report(
        "leg–terrain collision, six legs, at a step riser",
        per_call_us(lambda: near.check(q, body, distance=False)),
        25,
        "µs",
    )
    assert not _fcl_tibiae(near, q, body) and _fcl_tibiae(into, q, body)
    report(
        "  … two front tibiae in a riser (certain: no FCL)",
        per_call_us(lambda: into.check(q, body, distance=False)),
        25,
        "µs",
    )
    print(
        f"{'  … those two asked of FCL instead':<52} "
        f"{per_call_us(lambda: _fcl_tibiae(into, q, body)):>12,.2f} µs",
        flush=True,
    )
    rough = Terrain.rough(0.04, seed=1)
    bumps = LegTerrainCollision(robot, rough)
    # check(q, body), DESIGN.md's call, measures each leg's clearance too (the triangles'
    # distance, in the pass); FCL's distance queries, which it took before, beside it
    for name, c in (("flat ground", flat), ("40 mm rough ground", bumps)):
        report(
            f"  … with the clearances, {name}",
            per_call_us(lambda c=c: c.check(q, body)),
            25,
            "µs",
        )
    print(
        f"{'  … the clearances as FCL distance queries':<52} "
        f"{per_call_us(lambda: _fcl_distances(bumps, q, body), repeat=3):>12,.2f} µs",
        flush=True,
    )
    report(
        "eq. 18 segment test, six legs",
        per_call_us(lambda: segment_collision(robot, rough, q, body)),
        25,
        "µs",
        reference="the collision check's budget",
    )

    builder = FootholdGridBuilder(robot)
    rng = np.random.default_rng(0)
    wide = Lidar(LidarConfig(horizontal_fov=np.radians(110), azimuths=23), seed=0)
    terrain = Terrain.step(0.08, start=0.6)
    scan_body = BodyPose(position=(-0.3, 0.0, 0.12))
    cloud_world = wide.scan(terrain, scan_body).to_world(scan_body)
    report(
        f"foothold grids, six legs, one cloud ({len(cloud_world)} points)",
        per_call_us(lambda: builder.build(cloud_world, body, rng)),
        500,
        "µs",
    )
    report(
        "foothold grids from the terrain (simulator path)",
        per_call_us(lambda: builder.from_terrain(terrain, body, rng)),
        500,
        "µs",
    )

    lidar = Lidar(seed=0)
    report(
        f"one lidar scan ({lidar.ray_count} rays)",
        per_call_us(lambda: lidar.scan(terrain, body), repeat=3) / 1e3,
        100,
        "ms",
        reference="a 10 Hz lidar",
    )
    ex = TerrainFeatureExtractor(robot)
    clouds = []
    for x in np.arange(-0.2, 0.0, 0.02):
        b = BodyPose(position=(x, 0.0, 0.12))
        clouds.append((lidar.scan(terrain, b), b))
    for c, b in clouds:
        ex.update(c, b)
    last, lb = clouds[-1]
    report(
        "one feature update (8 scans pooled)",
        per_call_us(lambda: ex.update(last, lb), repeat=3) / 1e3,
        100,
        "ms",
        reference="a 10 Hz lidar",
    )

    # walking without a map: each step's scan into the elevation map, the map as a terrain,
    # and the planner's swap to it (GaitPlanner.run(..., elevation=...))
    from hexplan.planner import GaitPlanner

    emap = ElevationMap.over(terrain)
    mapper = Lidar(MAPPING_LIDAR, seed=0)
    for x in np.arange(-0.3, 0.01, 0.06):
        b = BodyPose(position=(x, 0.0, 0.12))
        emap.update(mapper.scan(terrain, b), b)
    mapped, mb = mapper.scan(terrain, body), body
    report(
        f"one 90° scan into the elevation map ({len(mapped)} points)",
        per_call_us(lambda: emap.update(mapped, mb), repeat=3) / 1e3,
        100,
        "ms",
        reference="a 10 Hz lidar",
    )
    report(
        "  … the map as the planner's terrain (to_terrain)",
        per_call_us(emap.to_terrain, repeat=3) / 1e3,
        100,
        "ms",
        reference="a 10 Hz lidar",
    )
    gp = GaitPlanner(robot, terrain)
    m = emap.to_terrain()
    report(
        "  … the planner moved onto it (replace_terrain)",
        per_call_us(lambda: gp.replace_terrain(m), repeat=3) / 1e3,
        100,
        "ms",
        reference="a 10 Hz lidar",
    )


def _capsules(
    check: LegTerrainCollision, q: np.ndarray, body: BodyPose
) -> tuple[np.ndarray, np.ndarray]:
    """Every link's capsule of the check at q and body: ends (6, 4, 3), poses (6, 3, 7)."""
    jp = check.robot.joint_positions_in_world(q, body)
    pts, need, hit = np.empty((6, 4, 3)), np.empty((6, 3), dtype=bool), np.empty((6, 3), bool)
    pose = np.empty((6, 3, 7))
    _fcl_capsules(
        jp, check.foot_exclusion, check._radius, check._links, check._heights, False, pts, need,
        pose, hit,
    )  # fmt: skip
    for i in range(6):  # (a certain hit is not posed by the pass: every link here)
        for j in range(3):
            _capsule_pose(pts[i, j], pts[i, j + 1], pose[i, j])
    return pts, pose


def _fcl_tibiae(check: LegTerrainCollision, q: np.ndarray, body: BodyPose) -> bool:
    """The two front tibiae's capsules posed and asked of FCL, as the check did before it
    took the certain hits (hexplan.terrain.collision)."""
    _, pose = _capsules(check, q, body)
    touched = False
    for i in (0, 5):
        shape = check._shapes[i][2]
        shape.set_pose(pose[i, 2, :3], pose[i, 2, 3:])
        touched |= shape.collides(check._terrain)
    return touched


def _fcl_distances(check: LegTerrainCollision, q: np.ndarray, body: BodyPose) -> float:
    """Every link's clearance as an FCL distance query (the check's before it measured the
    triangles' distance itself); the least."""
    _, pose = _capsules(check, q, body)
    least = np.inf
    for i in range(6):
        for j in range(3):
            shape = check._shapes[i][j]
            shape.set_pose(pose[i, j, :3], pose[i, j, 3:])
            least = min(least, shape.distance(check._terrain))
    return least


if __name__ == "__main__":
    main()
