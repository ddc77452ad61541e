"""The one typed layer over python-fcl: a terrain BVH, capsules and boxes that move."""

from __future__ import annotations

import math
from typing import Any

import fcl
import numpy as np

from hexplan._validation import FloatArray

__all__ = ["FclShape", "FclTerrain", "quaternion_z_to"]


def quaternion_z_to(d: FloatArray) -> tuple[float, float, float, float]:
    """(w, x, y, z) of the shortest rotation taking +z onto the unit vector ``d``."""
    dx, dy, dz = float(d[0]), float(d[1]), float(d[2])
    w = 1.0 + dz
    if w < 1e-9:  # d = -z: turn half a revolution about x
        return (0.0, 1.0, 0.0, 0.0)
    n = math.sqrt(w * w + dx * dx + dy * dy)
    return (w / n, -dy / n, dx / n, 0.0)


class FclTerrain:
    """A terrain's triangles as an FCL BVH, built once."""

    def __init__(self, vertices: FloatArray, faces: Any) -> None:
        model = fcl.BVHModel()
        model.beginModel(len(vertices), len(faces))
        model.addSubModel(np.asarray(vertices, dtype=float), np.asarray(faces, dtype=np.int64))
        model.endModel()
        self._model = model
        self.object = fcl.CollisionObject(model, fcl.Transform())


class FclShape:
    """A capsule (axis along local z, centred) or a box, with a pose that can be updated."""

    def __init__(self, geometry: Any) -> None:
        self.object = fcl.CollisionObject(geometry, fcl.Transform())
        self._creq = fcl.CollisionRequest()
        self._dreq = fcl.DistanceRequest()

    @classmethod
    def capsule(cls, radius: float, length: float) -> FclShape:
        return cls(fcl.Capsule(radius, length))

    @classmethod
    def box(cls, x: float, y: float, z: float) -> FclShape:
        return cls(fcl.Box(x, y, z))

    def set_pose(
        self,
        position: FloatArray,
        quaternion_wxyz: FloatArray | tuple[float, float, float, float],
    ) -> None:
        self.object.setTranslation(position)
        self.object.setQuatRotation(np.asarray(quaternion_wxyz, dtype=float))

    def collides(self, terrain: FclTerrain) -> bool:
        return bool(fcl.collide(self.object, terrain.object, self._creq, fcl.CollisionResult()))

    def distance(self, terrain: FclTerrain) -> float:
        """Clearance to the terrain [m]; FCL answers a negative value when they overlap."""
        return float(fcl.distance(self.object, terrain.object, self._dreq, fcl.DistanceResult()))
