"""An elevation map in the world frame built from scans as the body moves (the paper's Fig. 18)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexplan._validation import FloatArray, finite_scalar
from hexplan.errors import InvalidInputError
from hexplan.model.geometry import BodyPose
from hexplan.terrain.lidar import PointCloud

__all__ = ["ElevationMap"]


class ElevationMap:
    """A world-frame grid of mean measured heights; cells never hit stay unknown (NaN).

    Args:
        x_range, y_range: Extent [m].
        resolution: Cell size [m].
    """

    def __init__(
        self,
        x_range: tuple[float, float] = (-1.0, 3.0),
        y_range: tuple[float, float] = (-0.6, 0.6),
        resolution: float = 0.02,
    ) -> None:
        self.resolution = finite_scalar("resolution", resolution, positive=True)
        if not (x_range[0] < x_range[1] and y_range[0] < y_range[1]):
            raise InvalidInputError(f"empty map extent x {x_range}, y {y_range}")
        self.origin = (float(x_range[0]), float(y_range[0]))
        self.shape = (
            int(np.ceil((x_range[1] - x_range[0]) / self.resolution)),
            int(np.ceil((y_range[1] - y_range[0]) / self.resolution)),
        )
        self._sum = np.zeros(self.shape)
        self._count = np.zeros(self.shape, dtype=np.int64)
        self.scans = 0

    def update(self, cloud: PointCloud, body: BodyPose) -> int:
        """Add one scan taken at ``body``; returns how many of its points fell on the map."""
        if not isinstance(cloud, PointCloud):
            raise InvalidInputError(f"update() takes a PointCloud, got {type(cloud).__name__}")
        self.scans += 1
        if len(cloud) == 0:
            return 0
        return self.add_points(cloud.to_world(body))

    def add_points(self, points_world: Any) -> int:
        """Add (N, 3) world points [m]; returns how many fell on the map."""
        p = np.asarray(points_world, dtype=float).reshape(-1, 3)
        if not np.all(np.isfinite(p)):
            raise InvalidInputError("add_points: points must be finite")
        i = np.floor((p[:, 0] - self.origin[0]) / self.resolution).astype(np.intp)
        j = np.floor((p[:, 1] - self.origin[1]) / self.resolution).astype(np.intp)
        ok = (i >= 0) & (i < self.shape[0]) & (j >= 0) & (j < self.shape[1])
        np.add.at(self._sum, (i[ok], j[ok]), p[ok, 2])
        np.add.at(self._count, (i[ok], j[ok]), 1)
        return int(ok.sum())

    @property
    def known(self) -> NDArray[np.bool_]:
        """(nx, ny) cells with at least one measurement."""
        return self._count > 0

    @property
    def heights(self) -> FloatArray:
        """(nx, ny) mean measured height per cell [m]; NaN where unknown."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self._count > 0, self._sum / np.maximum(self._count, 1), np.nan)

    def height_at(self, x: Any, y: Any) -> Any:
        """Height of the cell holding (x, y) [m]; NaN if unknown or off the map."""
        xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        i = np.floor((xa - self.origin[0]) / self.resolution).astype(np.intp)
        j = np.floor((ya - self.origin[1]) / self.resolution).astype(np.intp)
        ok = (i >= 0) & (i < self.shape[0]) & (j >= 0) & (j < self.shape[1])
        h = self.heights
        out = np.where(
            ok, h[np.clip(i, 0, self.shape[0] - 1), np.clip(j, 0, self.shape[1] - 1)], np.nan
        )
        return float(out) if out.ndim == 0 else out

    def cell_centers(self) -> tuple[FloatArray, FloatArray]:
        """(xs (nx,), ys (ny,)) cell centres [m]."""
        xs = self.origin[0] + (np.arange(self.shape[0], dtype=np.float64) + 0.5) * self.resolution
        ys = self.origin[1] + (np.arange(self.shape[1], dtype=np.float64) + 0.5) * self.resolution
        return xs, ys
