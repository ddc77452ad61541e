"""An elevation map in the world frame built from scans as the body moves (the paper's Fig. 18),
and the terrain a planner plans on where it has no map of the site but its scans."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexplan._validation import FloatArray, as_float_array, finite_scalar
from hexplan.errors import InvalidInputError
from hexplan.model.geometry import BodyPose
from hexplan.terrain.lidar import LidarConfig, PointCloud
from hexplan.terrain.surface import Terrain

__all__ = ["MAPPING_LIDAR", "ElevationMap"]

#: A lidar whose scans reach the ground under every foot (:meth:`ElevationMap.to_terrain`):
#: a 90° fan, its rays as far apart as the default's. The default 30° fan sees the body's
#: path, not where the side legs stand, and the map takes the sides from the path's cells in
#: each row: right only where the ground does not vary across the path (the validation's
#: slopes, trenches and steps, where a 30° fan's map did as well).
#: :mod:`hexplan.validate`'s ``--mapped`` runs scan with it.
MAPPING_LIDAR = LidarConfig(horizontal_fov=math.radians(90.0), azimuths=27)


class ElevationMap:
    """A world-frame grid of mean measured heights; cells never hit stay unknown (NaN).

    Each scan also records, for every cell its rays passed over in the last
    :attr:`CARVE_REACH` before a return, the lowest height a ray passed there
    (:attr:`ceiling`): the ground there lies below it. That tells a cell out of the lidar's
    sight behind an edge (a trench's floor, the foot of a step down) from one merely outside
    its field, which :meth:`to_terrain` needs. A ray can pass out of sight of the ground
    above the edge's height too (coming up a slope, the trench at its crest): each scan also
    follows its rays from one channel's return to the next and marks the cells a ray passed
    under the ground seen before them (:attr:`hidden`).

    Args:
        x_range, y_range: Extent [m].
        resolution: Cell size [m].
    """

    #: How far back from each return (horizontally) its ray lowers the ceiling [m]
    CARVE_REACH = 0.6
    #: The least gap between two returns of neighbouring channels that may hide ground [m]
    HIDE_GAP = 0.04
    #: The least run of returns a ground's slope is taken over [m]
    HIDE_BASE = 0.04
    #: The steepest ground slope extrapolated (its tangent)
    HIDE_SLOPE = math.tan(math.radians(40.0))
    #: How far under (over) the extrapolated ground a ray must pass to hide (clear) a cell [m]
    HIDE_TOLERANCE = 0.005
    #: How far below a hidden ray the nearest measured ground must lie to be taken for the
    #: hidden cell's, and how far below the nearer of two returns the farther one for a drop
    #: between them (past which the ray, once down to that near the farther, hides nothing) [m]
    HIDE_CLEARANCE = 0.01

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
        #: Where :meth:`to_terrain` puts its sample (0, 0): the first cell's centre [m]
        self.sample_origin = (
            self.origin[0] + self.resolution / 2,
            self.origin[1] + self.resolution / 2,
        )
        self.shape = (
            int(np.ceil((x_range[1] - x_range[0]) / self.resolution)),
            int(np.ceil((y_range[1] - y_range[0]) / self.resolution)),
        )
        self._sum = np.zeros(self.shape)
        self._count = np.zeros(self.shape, dtype=np.int64)
        self._top = np.full(self.shape, -np.inf)  # each cell's highest and lowest return
        self._bottom = np.full(self.shape, np.inf)
        self._foot = np.full(self.shape, np.nan)  # the ground a standing foot found there
        self._ceiling = np.full(self.shape, np.inf)
        self._hidden = np.full(self.shape, np.inf)  # the lowest ray over a hidden cell
        self.scans = 0

    @classmethod
    def over(cls, terrain: Terrain) -> ElevationMap:
        """An empty map whose cells are centred on ``terrain``'s samples: its
        :meth:`to_terrain` has ``terrain``'s grid (shape, resolution, origin), so a planner
        built on ``terrain`` can plan on it (:meth:`GaitPlanner.replace_terrain
        <hexplan.planner.GaitPlanner.replace_terrain>`)."""
        if not isinstance(terrain, Terrain):
            raise InvalidInputError(f"over() takes a Terrain, got {type(terrain).__name__}")
        r, (nx, ny), (x0, y0) = terrain.resolution, terrain.shape, terrain.origin
        # a quarter cell short of n cells: ceil() gives n, where n cells exactly might round
        # up to n + 1
        emap = cls((x0 - r / 2, x0 + (nx - 0.75) * r), (y0 - r / 2, y0 + (ny - 0.75) * r), r)
        emap.sample_origin = (x0, y0)  # to the bit, not x0 - r/2 + r/2
        return emap

    def update(self, cloud: PointCloud, body: BodyPose) -> int:
        """Add one scan taken at ``body``; returns how many of its points fell on the map."""
        if not isinstance(cloud, PointCloud):
            raise InvalidInputError(f"update() takes a PointCloud, got {type(cloud).__name__}")
        if not isinstance(body, BodyPose):
            raise InvalidInputError(f"update() takes a BodyPose, got {type(body).__name__}")
        if len(cloud) == 0:
            self.scans += 1
            return 0
        origin = body.points_to_world(cloud.origin[None])[0]
        world = cloud.to_world(body)
        n = self.add_points(world, origin=origin)
        d = cloud.points - cloud.origin
        rank = _by_elevation(cloud.channels, np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1])))
        self._hide(origin, world, rank, np.arctan2(d[:, 1], d[:, 0]))
        self.scans += 1
        return n

    def add_points(self, points_world: Any, origin: Any = None) -> int:
        """Add (N, 3) world points [m]; returns how many fell on the map. ``origin``: the
        sensor's world position (3,) [m] the points were seen from, which also records the
        rays' paths (:attr:`ceiling`)."""
        p = np.asarray(points_world, dtype=float).reshape(-1, 3)
        if not np.all(np.isfinite(p)):
            raise InvalidInputError("add_points: points must be finite")
        o = None if origin is None else as_float_array("add_points: origin", origin, (3,))
        i, j, ok = self._cells(p[:, 0], p[:, 1])
        if o is not None and len(p):
            self._carve(o, p)
        np.add.at(self._sum, (i[ok], j[ok]), p[ok, 2])
        np.add.at(self._count, (i[ok], j[ok]), 1)
        np.maximum.at(self._top, (i[ok], j[ok]), p[ok, 2])
        np.minimum.at(self._bottom, (i[ok], j[ok]), p[ok, 2])
        return int(ok.sum())

    def add_feet(self, feet: Any, radius: float) -> int:
        """Feet standing on the ground: (N, 3) sphere centres [m] of the given ``radius``
        [m]. The ground under each foot's centre counts where no return measured its cell
        and no ray passed below it there (a foot that hangs over a trench's floor is not on
        it): the lidar never sees the ground under and behind the body it started on.
        Returns how many fell on the map."""
        p = as_float_array("add_feet: feet", feet, (None, 3))
        r = finite_scalar("add_feet: radius", radius, nonneg=True)
        i, j, ok = self._cells(p[:, 0], p[:, 1])
        self._foot[i[ok], j[ok]] = p[ok, 2] - r
        return int(ok.sum())

    def _cells(self, x: FloatArray, y: FloatArray) -> tuple[Any, Any, NDArray[np.bool_]]:
        i = np.floor((x - self.origin[0]) / self.resolution).astype(np.intp)
        j = np.floor((y - self.origin[1]) / self.resolution).astype(np.intp)
        return i, j, (i >= 0) & (i < self.shape[0]) & (j >= 0) & (j < self.shape[1])

    def _carve(self, o: FloatArray, p: FloatArray) -> None:
        """Lower :attr:`ceiling` along each ray from ``o`` to its return in ``p``, over the
        last :attr:`CARVE_REACH` before the return (horizontally; farther back a ray runs
        high over the ground and tells nothing): a sample every cell, from two cells short
        of the return (its own cell and its range noise)."""
        d = p - o
        run = np.hypot(d[:, 0], d[:, 1])  # horizontal length [m]
        r = self.resolution
        n = np.floor(np.minimum(run, self.CARVE_REACH) / r).astype(np.intp) - 2
        keep = n > 0
        if not keep.any():
            return
        d, n, run, p = d[keep], n[keep], run[keep], p[keep]
        ray, k = _samples(n)
        back = (k + 2.0) * r / run[ray]  # the share of the ray back from the return
        q = p[ray] - back[:, None] * d[ray]
        i, j, ok = self._cells(q[:, 0], q[:, 1])
        np.minimum.at(self._ceiling, (i[ok], j[ok]), q[ok, 2])

    def _hide(
        self, o: FloatArray, p: FloatArray, channel: NDArray[np.intp], bearing: FloatArray
    ) -> None:
        """Mark :attr:`hidden` the cells one scan's rays passed under the ground seen just
        before them. ``o`` (3,) the sensor, ``p`` (N, 3) its returns in the world [m],
        ``channel`` (N,) their channels (numbered from the lowest up: :func:`_by_elevation`),
        ``bearing`` (N,) their azimuths in the sensor's frame [rad].

        Each return is paired with the return of the channel below at the nearest bearing
        (within 0.4 of the scan's azimuth step), which lies nearer along the same line over
        the ground. Where the two lie :attr:`HIDE_GAP` or more apart, the upper ray is
        followed over the gap between them, a sample every cell, against the ground
        extrapolated from the nearer return (on the slope of the returns over the
        :attr:`HIDE_BASE` behind it, at most :attr:`HIDE_SLOPE`). A cell the ray passed
        more than :attr:`HIDE_TOLERANCE` under it is hidden: the ground dropped out of sight
        there. Past a drop (the farther return more than :attr:`HIDE_CLEARANCE` the lower),
        the ray hides nothing once it has come down to within that of the farther return:
        the ground resumes there. A hidden cell is clear again where a later scan's ray
        passed more than :attr:`HIDE_TOLERANCE` over the ground so extrapolated, or where
        the scan measured the cells either side of it along x, unless the scan hid it too."""
        hid = np.zeros(self.shape, dtype=bool)
        clear = np.zeros(self.shape, dtype=bool)
        i, j, ok = self._cells(p[:, 0], p[:, 1])
        hit = np.zeros(self.shape, dtype=bool)
        hit[i[ok], j[ok]] = True
        clear[1:-1] = hit[:-2] & hit[2:]
        below = _below(channel, bearing)
        r = np.hypot(p[:, 0] - o[0], p[:, 1] - o[1])
        z = p[:, 2]
        # each return's ground slope along its line, from a return HIDE_BASE or more nearer
        base = below.copy()
        for _ in range(8):
            b = np.maximum(base, 0)
            short = (base >= 0) & (below[b] >= 0) & (r - r[b] < self.HIDE_BASE)
            if not short.any():
                break
            base = np.where(short, below[b], base)
        b = np.maximum(base, 0)
        run = np.where(base >= 0, r - r[b], 0.0)
        slope = np.where(run > 1e-3, (z - z[b]) / np.maximum(run, 1e-3), 0.0)
        slope = np.clip(slope, -self.HIDE_SLOPE, self.HIDE_SLOPE)
        # each gap's samples: from a cell past the nearer return to half a cell short of the
        # farther one
        far = np.flatnonzero(below >= 0)
        near = below[far]
        res = self.resolution
        n = np.maximum(np.floor((r[far] - r[near]) / res - 0.5).astype(np.intp), 0)
        ray, k = _samples(n)
        f, a = far[ray], near[ray]
        rr = r[a] + (k + 1.0) * res  # each sample's horizontal range [m]
        pt = o + (rr / r[f])[:, None] * (p[f] - o)
        ground = z[a] + slope[a] * (rr - r[a])
        i, j, on = self._cells(pt[:, 0], pt[:, 1])
        under = on & (pt[:, 2] < ground - self.HIDE_TOLERANCE) & (r[f] - r[a] >= self.HIDE_GAP)
        # past a drop (the farther return clearly the lower), the ground seems to resume at
        # the farther return's height where the ray has come down near it
        drop = z[f] < z[a] - self.HIDE_CLEARANCE
        under &= ~drop | (pt[:, 2] > z[f] + self.HIDE_CLEARANCE)
        over = on & (pt[:, 2] > ground + self.HIDE_TOLERANCE)
        hid[i[under], j[under]] = True
        clear[i[over], j[over]] = True
        self._hidden[clear & ~hid] = np.inf
        np.minimum.at(self._hidden, (i[under], j[under]), pt[under, 2])

    @property
    def hidden(self) -> NDArray[np.bool_]:
        """(nx, ny) cells out of the lidar's sight past an edge: a ray passed under the
        ground seen just before them, and no later scan saw them clear (:meth:`update`);
        :meth:`to_terrain` keeps them pits until measured."""
        out: NDArray[np.bool_] = np.isfinite(self._hidden)
        return out

    @property
    def known(self) -> NDArray[np.bool_]:
        """(nx, ny) cells with at least one measurement."""
        return self._count > 0

    @property
    def ceiling(self) -> FloatArray:
        """(nx, ny) the lowest height a ray passed over each cell at on its way to a
        return [m] (the ground there lies below it); inf where no ray passed."""
        return self._ceiling.copy()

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

    def to_terrain(
        self,
        *,
        unknown: float = 0.0,
        shadow_depth: float = 0.3,
        shadow_tolerance: float = 0.002,
        wall_spread: float = math.inf,
        name: str = "elevation map",
    ) -> Terrain:
        """The map as a :class:`Terrain` (samples at the cell centres), what a planner plans
        on from the scans alone. A measured cell is its mean height (a cell no return
        measured but a standing foot did, :meth:`add_feet`, the foot's), or, where its returns
        span more than ``wall_spread`` in height (a riser's or a trench's wall), its highest.
        A wall's mean is a ledge partway down it, on which a foot may plan to stand; its top
        moves the edge a cell toward the pit instead. Off by default: in pybullet, with
        ``wall_spread=0.03`` the tripod gait crossed 19 of 20 trenches on the map, against
        11 with the mean, but the learned planner 18 and the classical planner 19, against 20
        and 20. A cell a ray passed over without a return is:

        - *in the lidar's shadow* where the ray passed more than ``shadow_tolerance`` below
          the nearest measured cell's height (the ground there lies below what the lidar
          could see past an edge: a trench's floor, the foot of a step down): the ray's
          height less ``shadow_depth``, deeper than a foot reaches, so the planner keeps its
          feet off it until a scan sees the ground there;
        - *hidden* (:attr:`hidden`: a ray passed under the ground extrapolated from the return
          before it, where the ground dropped out of sight: a trench at a slope's crest,
          which the rays coming up the slope pass at its rim's height, none dipping in) and
          the nearest measured cell not more than :attr:`HIDE_CLEARANCE` below that ray: the
          same pit. A hidden cell alone among its eight neighbours is a return's noise, and
          one over which a hidden ray passed well above the nearest measured ground (the
          lower ground past a drop) is not a pit;
        - otherwise the nearest measured cell's height (or the ray's, where that is lower).

        Every other cell (between the rays, outside the lidar's field: beside, under or
        behind the body, beyond its range) takes the value of the nearest of those cells in
        its row (along y, across the walking direction: the lidar's swath runs along x and
        leaves the sides unseen; on a slope the nearest cell up or down it is another
        height), or in the plane where its row has none; so a shadow reaches across the gaps
        between its rays; ``unknown`` [m] while nothing is measured. Where a measured cell's
        height is passed on, it is the mean of the measured cells in the 3 × 5 cells around
        it (5 along its row), not one return's noise.

        The mean is over every scan, so a pose estimate that drifts (leg odometry) blurs
        what it maps twice; build a fresh map where that matters. The shadow test compares a
        ray with the nearest measured cell, and where that is a wall's (its mean partway
        down), a cell in the shadow can read as the ray's height: one cell of a trench seen
        once from 0.6 m did, until the next scans.
        """
        unknown = finite_scalar("unknown", unknown)
        shadow_depth = finite_scalar("shadow_depth", shadow_depth, nonneg=True)
        shadow_tolerance = finite_scalar("shadow_tolerance", shadow_tolerance, nonneg=True)
        if not float(wall_spread) >= 0.0:  # inf: no cell is a wall
            raise InvalidInputError(f"wall_spread must be >= 0 m (or inf), got {wall_spread}")
        if self.shape[0] < 2 or self.shape[1] < 2:
            raise InvalidInputError(f"a terrain needs at least 2×2 cells, the map has {self.shape}")
        known = self.known
        h = np.where(known & (self._top - self._bottom > wall_spread), self._top, self.heights)
        stood = ~known & (self._foot - shadow_tolerance <= self._ceiling)  # (NaN: False)
        known = known | stood
        h = np.where(stood, self._foot, h)
        if not known.any():
            z = np.full(self.shape, unknown)
        else:
            from scipy import ndimage

            # what a measured cell passes on: the mean of the measured cells around it (3 × 5,
            # the longer along its row), not one return's noise
            w = ndimage.uniform_filter(known.astype(float), (3, 5), mode="constant")
            local = ndimage.uniform_filter(np.where(known, h, 0.0), (3, 5), mode="constant")
            local = np.where(known, local / np.maximum(w, 1e-12), np.nan)
            c = np.minimum(self._ceiling, self._hidden)
            ground = _nearest(local, known)
            # a hidden cell is a pit, unless the nearest measured ground lies clearly below
            # the ray (the lower ground at the foot of a drop)
            hidden = self.hidden & (ground >= self._hidden - self.HIDE_CLEARANCE)
            # a hidden cell alone among its eight neighbours is a return's noise, not an edge
            hidden &= ndimage.convolve(hidden.astype(np.int64), np.ones((3, 3), np.int64)) >= 2
            shadow = (c < ground - shadow_tolerance) | hidden
            crossed = np.where(shadow, c - shadow_depth, np.minimum(ground, c))
            seen = known | np.isfinite(c)  # measured, or passed over by a ray
            z = np.where(known, h, _nearest(np.where(known, local, crossed), seen))
        return Terrain(z, self.resolution, self.sample_origin, name=name)


def _samples(n: NDArray[np.intp]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """``n`` (R,) samples a ray: each sample's ray and its number on that ray (0 .. n-1)."""
    ray = np.repeat(np.arange(len(n)), n)
    k: NDArray[np.intp] = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
    return ray, k


def _by_elevation(channel: NDArray[np.intp], elevation: FloatArray) -> NDArray[np.intp]:
    """Each return's channel (N,) renumbered 0, 1, … by the median ``elevation`` (N,) [rad]
    of its channel's returns, the lowest first: whatever a lidar numbers its channels by (some
    interleave them), neighbours in elevation become neighbours in number."""
    labels, index = np.unique(channel, return_inverse=True)
    if len(labels) < 2:
        return np.zeros(len(channel), dtype=np.intp)
    order = np.lexsort((elevation, index))  # by channel, then elevation
    count = np.bincount(index, minlength=len(labels))
    first = np.cumsum(count) - count
    e = elevation[order]
    median = 0.5 * (e[first + (count - 1) // 2] + e[first + count // 2])
    rank = np.empty(len(labels), dtype=np.intp)
    rank[np.argsort(median, kind="stable")] = np.arange(len(labels))
    out: NDArray[np.intp] = rank[index]
    return out


def _below(channel: NDArray[np.intp], bearing: FloatArray) -> NDArray[np.intp]:
    """For each return (``channel`` (N,), ``bearing`` (N,) [rad]), the index of the return
    of the channel below it at the nearest bearing, or -1 where that channel has none within
    0.4 of the scan's azimuth step (0.003 rad where no channel has two returns)."""
    n = len(channel)
    key = channel + (bearing + np.pi) / (2 * np.pi + 1e-9)  # by channel, then bearing
    order = np.argsort(key, kind="stable")
    ks = key[order]
    steps = np.diff(ks)[np.diff(channel[order]) == 0]
    steps = steps[steps > 1e-12]
    tol = 0.4 * float(np.median(steps)) if len(steps) else 0.003 / (2 * np.pi)
    want = ks - 1.0
    at = np.searchsorted(ks, want)
    lo, hi = np.clip(at - 1, 0, max(n - 1, 0)), np.clip(at, 0, max(n - 1, 0))
    pick = np.where(np.abs(ks[lo] - want) <= np.abs(ks[hi] - want), lo, hi)
    found = np.abs(ks[pick] - want) <= tol
    below = np.full(n, -1, dtype=np.intp)
    below[order[found]] = order[pick[found]]
    return below


def _nearest(values: FloatArray, where: NDArray[np.bool_]) -> FloatArray:
    """Each cell's value from the nearest cell ``where`` is true: in its own row (along y)
    where the row has one, else in the plane (ties: the lower index)."""
    from scipy import ndimage

    nx, ny = where.shape
    j = np.broadcast_to(np.arange(ny), (nx, ny))
    below = np.maximum.accumulate(np.where(where, j, -1), axis=1)  # nearest at or before j
    above = np.minimum.accumulate(np.where(where, j, ny)[:, ::-1], axis=1)[:, ::-1]
    d_below = np.where(below >= 0, j - below, ny)
    d_above = np.where(above < ny, above - j, ny)
    pick = np.where(d_below <= d_above, below, above)
    in_row = np.minimum(d_below, d_above) < ny
    rows = np.broadcast_to(np.arange(nx)[:, None], (nx, ny))
    if in_row.all():  # no row without one: the plane's distance transform is not needed
        picked: FloatArray = values[rows, pick]
        return picked
    i0, j0 = ndimage.distance_transform_edt(~where, return_distances=False, return_indices=True)
    out: FloatArray = values[i0, j0]
    out[in_row] = values[rows[in_row], pick[in_row]]
    return out
