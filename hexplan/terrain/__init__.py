"""Terrain: surfaces, lidar, elevation map, feature recognition (paper §2.1), foothold grids, collision."""

from hexplan.terrain.collision import CollisionReport, LegTerrainCollision, segment_collision
from hexplan.terrain.elevation import MAPPING_LIDAR, ElevationMap
from hexplan.terrain.features import (
    FeatureConfig,
    RobotTerrainLimits,
    TerrainFeature,
    TerrainFeatureExtractor,
    TerrainKind,
    walk_and_recognize,
)
from hexplan.terrain.foothold import (
    FootholdGridBuilder,
    FootholdGridConfig,
    FootholdGrids,
    leg_reach_square,
)
from hexplan.terrain.lidar import EmptyPointCloudError, Lidar, LidarConfig, PointCloud
from hexplan.terrain.surface import Footing, OutsideMapError, Segment, Terrain

__all__ = [
    "MAPPING_LIDAR",
    "CollisionReport",
    "ElevationMap",
    "EmptyPointCloudError",
    "FeatureConfig",
    "FootholdGridBuilder",
    "FootholdGridConfig",
    "FootholdGrids",
    "Footing",
    "LegTerrainCollision",
    "Lidar",
    "LidarConfig",
    "OutsideMapError",
    "PointCloud",
    "RobotTerrainLimits",
    "Segment",
    "Terrain",
    "TerrainFeature",
    "TerrainFeatureExtractor",
    "TerrainKind",
    "leg_reach_square",
    "segment_collision",
    "walk_and_recognize",
]
