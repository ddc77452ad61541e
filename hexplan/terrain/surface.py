"""Terrain surfaces: a heightfield (grid, resolution, origin) with factories for the paper's terrains."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from hexplan._jit import helper, kernel
from hexplan._validation import FloatArray, as_float_array, finite, finite_scalar
from hexplan.errors import InvalidInputError

__all__ = ["Footing", "OutsideMapError", "Segment", "Terrain"]

DEFAULT_RESOLUTION = 0.01  # [m] grid spacing
DEFAULT_X_RANGE = (-1.0, 3.0)  # [m] extent along x (the walking direction)
DEFAULT_Y_RANGE = (-0.6, 0.6)  # [m] extent along y


def _snap(value: float, resolution: float, origin: float = 0.0) -> float:
    """``value`` rounded to the nearest grid line [m]."""
    return origin + round((value - origin) / resolution) * resolution


def cell_corners(
    heights: FloatArray,
    offset: Any,
    nx: Any,
    ny: Any,
    ox: Any,
    oy: Any,
    resolution: Any,
    x: FloatArray,
    y: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """The four samples around each (x, y) in row-major heightfields stored flat from
    ``offset`` — (h00, h10, h01, h11), the second index along y — and the point's fractions
    (fu, fv) within its cell, clamped to each map; every grid parameter is a scalar or an array
    broadcasting with x and y."""
    u = np.clip((x - ox) / resolution, 0.0, nx - 1.000001)
    v = np.clip((y - oy) / resolution, 0.0, ny - 1.000001)
    # the cells' indices as floats first: u, v >= 0, so floor(u) is float(int(u)) exactly, and
    # u - floor(u) the fraction without a float-minus-int ufunc (which casts through buffers)
    fi, fj = np.floor(u), np.floor(v)
    i, j = fi.astype(np.intp), fj.astype(np.intp)
    k = offset + i * ny + j
    take = np.take  # the same values as heights[k], gathered ~2.5x faster than fancy indexing
    return (
        take(heights, k),
        take(heights, k + ny),
        take(heights, k + 1),
        take(heights, k + ny + 1),
        u - fi,
        v - fj,
    )


@functools.lru_cache(maxsize=16)
def _square_offsets(radius: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The 5 × 5 square of :meth:`Terrain.unevenness`: x and y offsets (25,) [m], and its
    best-plane fit, linear in the heights (heights @ fit @ A_T is the plane's value at each
    sample); once per radius, read-only."""
    o = np.linspace(-radius, radius, 5)
    ox, oy = (g.ravel() for g in np.meshgrid(o, o, indexing="ij"))
    A = np.column_stack((np.ones(25), ox, oy))
    fit = np.asarray(np.linalg.pinv(A).T, dtype=float)
    out = (ox, oy, fit, A.T)
    for a in out:
        a.flags.writeable = False
    return out


def _blend(
    h00: FloatArray,
    h10: FloatArray,
    h01: FloatArray,
    h11: FloatArray,
    fu: FloatArray,
    fv: FloatArray,
) -> FloatArray:
    out: FloatArray = (
        h00 * (1 - fu) * (1 - fv) + h10 * fu * (1 - fv) + h01 * (1 - fu) * fv + h11 * fu * fv
    )
    return out


@helper
def _cell(
    offset: int, nx: int, ny: int, ox: float, oy: float, res: float, x: float, y: float
) -> tuple[int, float, float]:
    """:func:`cell_corners` for one point (finite x and y): the flat index of its cell's
    first sample (h00; h10 is ``ny`` on, h01 the next) and its fractions (fu, fv) in the
    cell, clamped to its map."""
    u = min(max((x - ox) / res, 0.0), nx - 1.000001)
    v = min(max((y - oy) / res, 0.0), ny - 1.000001)
    fi, fj = math.floor(u), math.floor(v)
    return offset + int(fi) * ny + int(fj), u - fi, v - fj


@helper
def bilinear_clamped(
    heights: FloatArray,
    offset: int,
    nx: int,
    ny: int,
    ox: float,
    oy: float,
    res: float,
    x: float,
    y: float,
) -> float:
    """One point's bilinear height, clamped to its map (finite x and y): numpy's
    ``_blend(*cell_corners(...))`` for that point, to the bit."""
    k, fu, fv = _cell(offset, nx, ny, ox, oy, res, x, y)
    h: float = (
        heights[k] * (1 - fu) * (1 - fv)
        + heights[k + ny] * fu * (1 - fv)
        + heights[k + 1] * (1 - fu) * fv
        + heights[k + ny + 1] * fu * fv
    )
    return h


@helper
def mesh_height(
    heights: FloatArray,
    offset: int,
    nx: int,
    ny: int,
    ox: float,
    oy: float,
    res: float,
    x_max: float,
    y_max: float,
    x: float,
    y: float,
) -> float:
    """One point's height on the surface as :meth:`Terrain.triangles` cuts it (each cell in
    two along its diagonal from sample (i, j) to (i+1, j+1): FCL's, trimesh's and pybullet's
    surface), NaN off the map. Within a cell the bilinear height differs from it by up to a
    quarter of the cell's twist (h00 − h10 − h01 + h11)."""
    if not (x >= ox and x <= x_max and y >= oy and y <= y_max):
        return math.nan
    k, fu, fv = _cell(offset, nx, ny, ox, oy, res, x, y)
    h00, h10, h01, h11 = heights[k], heights[k + ny], heights[k + 1], heights[k + ny + 1]
    h: float
    if fu >= fv:  # the triangle (i, j), (i+1, j), (i+1, j+1)
        h = h00 + fu * (h10 - h00) + fv * (h11 - h10)
    else:  # (i, j), (i+1, j+1), (i, j+1)
        h = h00 + fv * (h01 - h00) + fu * (h11 - h01)
    return h


@helper
def surface_and_top(
    heights: FloatArray,
    offset: int,
    nx: int,
    ny: int,
    ox: float,
    oy: float,
    res: float,
    x: float,
    y: float,
) -> tuple[float, float]:
    """:meth:`Terrain.ground_tests`' two heights for one point (finite x and y): the
    surface (:func:`bilinear_clamped`) and its cell's highest corner, to the bit."""
    k, _, _ = _cell(offset, nx, ny, ox, oy, res, x, y)
    h00, h10, h01, h11 = heights[k], heights[k + ny], heights[k + 1], heights[k + ny + 1]
    top = max(max(h00, h10), max(h01, h11))  # (finite samples: np.maximum's value)
    return bilinear_clamped(heights, offset, nx, ny, ox, oy, res, x, y), top


@helper
def bilinear_at(
    heights: FloatArray,
    offset: int,
    nx: int,
    ny: int,
    ox: float,
    oy: float,
    res: float,
    x_max: float,
    y_max: float,
    x: float,
    y: float,
) -> float:
    """One point's bilinear height on its map, NaN off it: :meth:`Terrain.height_at` with
    ``outside="nan"`` (and :meth:`~hexplan.terrain.batch.TerrainBatch.height_at`) for one
    point (:func:`bilinear_clamped` on the map)."""
    if not (x >= ox and x <= x_max and y >= oy and y <= y_max):
        return math.nan
    return bilinear_clamped(heights, offset, nx, ny, ox, oy, res, x, y)


@kernel
def _bilinear_points(
    heights: FloatArray,
    nx: int,
    ny: int,
    ox: float,
    oy: float,
    res: float,
    x_max: float,
    y_max: float,
    x: FloatArray,
    y: FloatArray,
    nan_outside: bool,
    out: FloatArray,
) -> None:
    """:func:`bilinear_clamped` of points x, y (P,) on one map (its samples ``heights``
    (nx·ny,) row-major) into out (P,): NaN where a coordinate is NaN, and with
    ``nan_outside`` where the point lies off the map."""
    for p in range(x.shape[0]):
        xp, yp = x[p], y[p]
        if math.isnan(xp) or math.isnan(yp):
            out[p] = math.nan
        elif nan_outside and not (xp >= ox and xp <= x_max and yp >= oy and yp <= y_max):
            out[p] = math.nan
        else:
            out[p] = bilinear_clamped(heights, 0, nx, ny, ox, oy, res, xp, yp)


@kernel
def _heights_around(
    heights: FloatArray,
    nx: int,
    ny: int,
    ox: float,
    oy: float,
    res: float,
    x_max: float,
    y_max: float,
    x: FloatArray,
    y: FloatArray,
    dx: FloatArray,
    dy: FloatArray,
    out: FloatArray,
) -> None:
    """:func:`bilinear_at` of (x[i] + dx[s], y[i] + dy[s]) for finite points x, y (N,) and
    offsets dx, dy (S,) into out (N, S): the heights at numpy's sums ``x[:, None] + dx`` and
    ``y[:, None] + dy`` (the ground queries' samples around points, without their arrays)."""
    for i in range(x.shape[0]):
        for s in range(dx.shape[0]):
            xp, yp = x[i] + dx[s], y[i] + dy[s]
            out[i, s] = bilinear_at(heights, 0, nx, ny, ox, oy, res, x_max, y_max, xp, yp)


@kernel
def _footing_pass(
    heights: FloatArray,
    nx: int,
    ny: int,
    ox: float,
    oy: float,
    res: float,
    x_max: float,
    y_max: float,
    x: FloatArray,
    y: FloatArray,
    sq_x: FloatArray,
    sq_y: FloatArray,
    s: FloatArray,
    d0: float,
    d1: float,
    Z: FloatArray,
    rise: FloatArray,
    ahead: FloatArray,
    pit: FloatArray,
) -> None:
    """:meth:`Terrain.footing`'s queries for finite points x, y (N,) in one call: the
    squares' heights (offsets sq_x, sq_y (25,)) into Z (N, 25), their rise over every sample
    and over those ahead along the unit heading (d0, d1) into rise and ahead (N,), and the
    pit depth from the samples at distances s along the heading into pit (N,); the same
    kernels, offsets and products as :meth:`Terrain.rise` and :meth:`Terrain.pit_depth`
    (the samples ahead: :func:`_ahead_of`'s test, here without numpy's passes)."""
    _heights_around(heights, nx, ny, ox, oy, res, x_max, y_max, x, y, sq_x, sq_y, Z)
    every = np.ones(25, dtype=np.bool_)
    front = np.empty(25, dtype=np.bool_)
    for k in range(25):
        front[k] = sq_x[k] * d0 + sq_y[k] * d1 > 0.0
    front[12] = True
    _rises(Z, every, rise)
    _rises(Z, front, ahead)
    line = np.empty((x.shape[0], s.shape[0]))
    _heights_around(heights, nx, ny, ox, oy, res, x_max, y_max, x, y, s * d0, s * d1, line)
    _pit_depths(line, pit)


@kernel
def _rises(Z: FloatArray, front: NDArray[np.bool_], out: FloatArray) -> None:
    """:meth:`Terrain.rise` from its squares' heights Z (N, 25) (NaN off the map) and the
    samples counted (25,) (sample 12, the point, among them) into out (N,): +inf where a
    sample is unknown, else how far the highest counted sample lies above the point (numpy's
    ``maximum`` of it and 0: a maximum and a difference round as numpy's)."""
    for i in range(Z.shape[0]):
        top, known = -math.inf, True
        for s in range(25):
            z = Z[i, s]
            if math.isnan(z):
                known = False
            elif front[s] and z > top:
                top = z
        d = top - Z[i, 12]
        out[i] = (d if d >= 0.0 else 0.0) if known else math.inf


@kernel
def _pit_depths(Z: FloatArray, out: FloatArray) -> None:
    """:meth:`Terrain.pit_depth` from the heights Z (N, 2n + 1) along each point's line
    (behind it, the point, ahead; NaN off the map) into out (N,): the lower of the highest
    known height on either side, less the point's, at least 0, and 0 where a side has none
    or the point is off the map."""
    n = (Z.shape[1] - 1) // 2
    for i in range(Z.shape[0]):
        behind, ahead = -math.inf, -math.inf
        for s in range(n):
            if Z[i, s] > behind:
                behind = Z[i, s]
            if Z[i, n + 1 + s] > ahead:
                ahead = Z[i, n + 1 + s]
        depth = (behind if behind <= ahead else ahead) - Z[i, n]
        out[i] = (depth if depth >= 0.0 else 0.0) if math.isfinite(depth) else 0.0


@kernel
def _departures(Z: FloatArray, resid: FloatArray, out: FloatArray) -> None:
    """:meth:`Terrain.unevenness` from its squares' heights Z (N, 25) (NaN off the map)
    and their residuals from the best plane (N, 25) into out (N,): the largest residual's
    size, +inf where a sample is unknown."""
    for i in range(Z.shape[0]):
        top = 0.0
        for s in range(Z.shape[1]):
            if math.isnan(Z[i, s]):
                top = math.inf
                break
            top = max(top, abs(resid[i, s]))
        out[i] = top


def _departure_numpy(Z: FloatArray, resid: FloatArray) -> FloatArray:
    """:func:`_departures` in numpy (the tests hold the kernel to it)."""
    out: FloatArray = np.where(
        np.isfinite(Z).all(axis=1), np.abs(np.nan_to_num(resid)).max(axis=1), np.inf
    )
    return out


@functools.lru_cache(maxsize=16)
def _pit_offsets(reach: float, n: int) -> FloatArray:
    """:meth:`Terrain.pit_depth`'s 2n + 1 distances along the heading [m]: n out to
    ``reach`` behind the point, the point, n ahead (once per reach and n, read-only)."""
    s = np.concatenate((-np.linspace(reach, reach / n, n), [0.0], np.linspace(reach / n, reach, n)))
    s.flags.writeable = False
    return s


def _departure(Z: FloatArray, radius: float) -> FloatArray:
    """:meth:`Terrain.unevenness` from its squares' heights Z (N, 25): the residuals from
    the best plane (numpy's products), then :func:`_departures`."""
    _, _, fit, A_T = _square_offsets(radius)
    resid = Z - (Z @ fit) @ A_T
    out = np.empty(len(Z))
    _departures(Z, resid, out)  # (in numpy: _departure_numpy)
    return out


def _ahead_of(radius: float, d: FloatArray) -> NDArray[np.bool_]:
    """(25,) the samples of the square (:func:`_square_offsets`) ahead of its centre along
    the unit heading d (2,), and the centre (:meth:`Terrain.rise`'s ``ahead``)."""
    ox, oy, _, _ = _square_offsets(radius)
    front: NDArray[np.bool_] = ox * d[0] + oy * d[1] > 0.0
    front[12] = True  # the point itself: nothing ahead rises, 0
    return front


def _rise_numpy(Z: FloatArray, front: NDArray[np.bool_]) -> FloatArray:
    """:func:`_rises` in numpy (the tests hold the kernel to it)."""
    known = np.isfinite(Z).all(axis=1)
    Zc = np.where(front, np.nan_to_num(Z), -np.inf)
    out: FloatArray = np.where(known, np.maximum(Zc.max(axis=1) - Z[:, 12], 0.0), np.inf)
    return out


def _pit_depth_numpy(Z: FloatArray) -> FloatArray:
    """:func:`_pit_depths` in numpy (the tests hold the kernel to it)."""
    n = (Z.shape[1] - 1) // 2
    here = Z[:, n]
    Z = np.where(np.isnan(Z), -np.inf, Z)  # off the map: never the higher ground
    depth = np.minimum(Z[:, :n].max(axis=1), Z[:, n + 1 :].max(axis=1)) - here
    out: FloatArray = np.where(np.isfinite(depth), np.maximum(depth, 0.0), 0.0)
    return out


class OutsideMapError(InvalidInputError):
    """A terrain query fell outside the heightfield."""


_FLOATS = (float, np.float64)  # the scalar types Terrain.contains tests without arrays
_ALL_25 = np.ones(25, dtype=bool)  # every sample of the square counts (Terrain.rise)
_ALL_25.flags.writeable = False


@dataclass(frozen=True, slots=True)
class Footing:
    """The ground checks at N foot positions (:meth:`Terrain.footing`), each (N,) [m].

    Attributes:
        unevenness: :meth:`Terrain.unevenness` (+inf where the square leaves the map).
        rise: :meth:`Terrain.rise`, every sample of the square.
        rise_ahead: :meth:`Terrain.rise` of the samples ahead along the heading.
        pit_depth: :meth:`Terrain.pit_depth` along the heading.
    """

    unevenness: FloatArray
    rise: FloatArray
    rise_ahead: FloatArray
    pit_depth: FloatArray


@dataclass(frozen=True, slots=True)
class Segment:
    """One feature of a :meth:`Terrain.course`: ``kind`` and its parameters [m, rad].

    kinds: ``"flat"`` (length), ``"slope"`` (angle, length), ``"step"`` (height),
    ``"trench"`` (width, depth); ``length`` is the flat run that follows the feature.
    """

    kind: Literal["flat", "slope", "step", "trench"]
    length: float = 0.6
    angle: float = 0.0
    height: float = 0.0
    width: float = 0.0
    depth: float = 0.15


@dataclass(frozen=True, slots=True, eq=False)
class Terrain:
    """A heightfield: ``heights[i, j]`` is the ground height at ``origin + (i, j)·resolution``.

    Heights are interpolated bilinearly between samples, so a vertical wall is a ramp one cell
    wide. The factories round feature positions and widths to the grid (``features`` records
    the rounded values) so every edge lies exactly on a sample, and a trench is a hole whose
    opening at ground level has exactly its recorded width (its floor is one cell narrower on
    each side). Nothing is smoothed.

    Attributes:
        heights: (nx, ny) ground heights [m].
        resolution: Grid spacing [m].
        origin: (x, y) of sample (0, 0) [m].
        name: What the terrain is, for logs and file names.
        features: The factory's description (kind and parameters), for tests and demos.
    """

    heights: FloatArray
    resolution: float = DEFAULT_RESOLUTION
    origin: tuple[float, float] = (DEFAULT_X_RANGE[0], DEFAULT_Y_RANGE[0])
    name: str = "terrain"
    features: tuple[dict[str, Any], ...] = ()
    # what is derived from the heights, made once (not an argument: ``dataclasses.replace``
    # with new heights starts a new cache, not the old terrain's)
    _cache: dict[str, Any] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        h = as_float_array("Terrain.heights", self.heights, (None, None))
        if h.shape[0] < 2 or h.shape[1] < 2:
            raise InvalidInputError(f"Terrain.heights needs at least 2×2 samples, got {h.shape}")
        object.__setattr__(self, "heights", h)
        object.__setattr__(
            self, "resolution", finite_scalar("Terrain.resolution", self.resolution, positive=True)
        )
        o = as_float_array("Terrain.origin", self.origin, (2,))
        object.__setattr__(self, "origin", (float(o[0]), float(o[1])))
        nx, ny = (int(n) for n in h.shape)
        self._cache["shape"] = (nx, ny)
        self._cache["x_range"] = (self.origin[0], self.origin[0] + (nx - 1) * self.resolution)
        self._cache["y_range"] = (self.origin[1], self.origin[1] + (ny - 1) * self.resolution)
        self._cache["map"] = (  # (_map)
            h.reshape(-1), nx, ny, self.origin[0], self.origin[1], self.resolution,
            self._cache["x_range"][1], self._cache["y_range"][1],
        )  # fmt: skip

    # ------------------------------------------------------------------ extents
    @property
    def shape(self) -> tuple[int, int]:
        """(nx, ny) samples."""
        shape: tuple[int, int] = self._cache["shape"]
        return shape

    @property
    def _map(self) -> tuple[FloatArray, int, int, float, float, float, float, float]:
        """What the compiled queries take of the map: flat heights, nx, ny, origin x and y,
        resolution, x max and y max (:func:`bilinear_at`'s arguments before the point)."""
        args: tuple[FloatArray, int, int, float, float, float, float, float] = self._cache["map"]
        return args

    @property
    def x_range(self) -> tuple[float, float]:
        """(min, max) x covered [m]."""
        extent: tuple[float, float] = self._cache["x_range"]
        return extent

    @property
    def y_range(self) -> tuple[float, float]:
        """(min, max) y covered [m]."""
        extent: tuple[float, float] = self._cache["y_range"]
        return extent

    def contains(self, x: Any, y: Any) -> Any:
        """Whether (x, y) [m] lies on the map; vectorized (a numpy bool for two floats)."""
        (x0, x1), (y0, y1) = self.x_range, self.y_range
        if type(x) in _FLOATS and type(y) in _FLOATS:  # one point: the same test, unboxed
            return np.bool_(x0 <= x <= x1 and y0 <= y <= y1)
        xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        return (xa >= x0) & (xa <= x1) & (ya >= y0) & (ya <= y1)

    # ------------------------------------------------------------------ queries
    def height_at(self, x: Any, y: Any, *, outside: Literal["raise", "nan"] = "raise") -> Any:
        """Ground height [m] at (x, y) [m], bilinear; float for scalars, array otherwise.

        Outside the map: OutsideMapError (``outside="raise"``) or NaN, an explicit unknown
        (``outside="nan"``); never a made-up zero.
        """
        if outside not in ("raise", "nan"):
            raise InvalidInputError(f"height_at: outside is 'raise' or 'nan', got {outside!r}")
        xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if not (finite(xa) and finite(ya)):
            raise InvalidInputError("height_at: x and y must be finite")
        if outside == "raise":
            inside = self.contains(xa, ya)
            if not np.all(inside):
                bx, by = np.broadcast_arrays(xa, ya)
                k = np.flatnonzero(~np.broadcast_to(inside, bx.shape))[0]
                raise OutsideMapError(
                    f"point ({bx.ravel()[k]:.3f}, {by.ravel()[k]:.3f}) m is outside the "
                    f"terrain x {self.x_range}, y {self.y_range} m; pass outside='nan' for an "
                    "unknown"
                )
        z = self._bilinear(xa, ya, nan_outside=outside == "nan")
        return float(z) if z.ndim == 0 else z

    def unevenness(self, x: Any, y: Any, radius: float = 0.03) -> FloatArray:
        """How far the ground within ``radius`` [m] of each (x, y) [m] departs from its best
        plane [m] (5 × 5 samples over the square; a plane, a slope included, gives 0, an
        edge its drop's share): (N,) for N points, +inf where the square leaves the map."""
        return _departure(self._square(x, y, radius, "unevenness"), float(radius))

    def rise(self, x: Any, y: Any, radius: float = 0.03, *, ahead: Any | None = None) -> FloatArray:
        """How far the ground within ``radius`` [m] of each (x, y) [m] rises above the ground
        there [m] (the 5 × 5 samples of :meth:`unevenness`; 0 where nothing is higher): (N,)
        for N points, +inf where the square leaves the map. With the unevenness it tells a
        foot at a riser's base (the ground rises beside it) from one at a rim (it drops).

        ``ahead`` (a horizontal heading, e.g. the body's) counts only the samples ahead of
        the point along it: a riser in front of a foot, not the one behind a foot set down
        a step."""
        Z = self._square(x, y, radius, "rise")
        front = _ALL_25
        if ahead is not None:
            front = _ahead_of(float(radius), self._heading(ahead, "rise: ahead"))
        out = np.empty(len(Z))
        _rises(Z, front, out)  # (the rule in numpy: _rise_numpy)
        return out

    def riser_bases(
        self, x: Any, y: Any, radius: float = 0.05, height: float = 0.01
    ) -> NDArray[np.bool_]:
        """Whether each (x, y) [m] stands at a riser's base: the ground within ``radius``
        departs from a plane and rises above the point, each by more than ``height`` [m]
        (:meth:`unevenness` and :meth:`rise`, in one compiled pass; a square reaching off
        the map reads False): a wall beside the foot, in front of it or behind it, not a
        rim. :meth:`TerrainBatch.riser_bases
        <hexplan.terrain.batch.TerrainBatch.riser_bases>` on this terrain."""
        out: NDArray[np.bool_] = self.batch().riser_bases(0, x, y, radius, height)
        return out

    def pit_depth(
        self, x: Any, y: Any, direction: Any = (1.0, 0.0), reach: float = 0.12
    ) -> FloatArray:
        """How deep each (x, y) [m] lies below the ground on both sides of it along
        ``direction`` (a horizontal heading) within ``reach`` [m]: the lower of the highest
        ground ahead and the highest ground behind, less the ground there [m], 0 where one
        side is not higher (a rim, a step's upper or lower level, a slope). A trench narrower
        than ``reach`` reads its depth everywhere inside it. (N,) for N points; samples off the
        map are not counted (a side entirely off the map reads as not higher)."""
        xa, ya = self._points(x, y, "pit_depth")
        reach = self._reach(reach, "pit_depth")
        return self._pit(xa, ya, self._heading(direction, "pit_depth: direction"), reach)

    def footing(
        self,
        x: Any,
        y: Any,
        radius: float = 0.03,
        heading: Any = (1.0, 0.0),
        reach: float = 0.12,
    ) -> Footing:
        """The ground checks of a foot at each (x, y) [m] in one pass, the same numbers as
        the queries one by one: :meth:`unevenness` and :meth:`rise` within ``radius`` [m]
        (every sample, and ahead along ``heading``), and :meth:`pit_depth` along
        ``heading`` within ``reach`` [m] (a planner's checks of where its feet landed)."""
        xa, ya = self._points(x, y, "footing")
        if not (math.isfinite(radius) and radius > 0):
            raise InvalidInputError(f"footing: radius must be > 0 m, got {radius}")
        reach = self._reach(reach, "footing")
        d = self._heading(heading, "footing: heading")
        r = float(radius)
        ox, oy, _, _ = _square_offsets(r)
        N = len(xa)
        Z, rise, ahead, pit = np.empty((N, 25)), np.empty(N), np.empty(N), np.empty(N)
        _footing_pass(
            *self._map, np.ascontiguousarray(xa), np.ascontiguousarray(ya), ox, oy,
            self._pit_offsets(reach), float(d[0]), float(d[1]), Z, rise, ahead, pit,
        )  # fmt: skip
        return Footing(_departure(Z, r), rise, ahead, pit)

    @staticmethod
    def _reach(reach: float, name: str) -> float:
        if not (math.isfinite(reach) and reach > 0):
            raise InvalidInputError(f"{name}: reach must be > 0 m, got {reach}")
        return float(reach)

    def _pit_offsets(self, reach: float) -> FloatArray:
        """:meth:`pit_depth`'s distances along the heading: samples at most half the map
        resolution apart (or 10 mm), out to ``reach`` both ways (:func:`_pit_offsets`)."""
        return _pit_offsets(reach, max(2, math.ceil(reach / min(0.01, self.resolution / 2))))

    def _pit(self, x: FloatArray, y: FloatArray, d: FloatArray, reach: float) -> FloatArray:
        """:meth:`pit_depth` of finite points along the unit heading d (2,)."""
        s = self._pit_offsets(reach)
        Z = self._around(x, y, s * d[0], s * d[1])
        out = np.empty(len(x))
        _pit_depths(Z, out)  # (the rule in numpy: _pit_depth_numpy)
        return out

    @staticmethod
    def _heading(direction: Any, what: str) -> FloatArray:
        """(2,) the unit vector of a horizontal heading (its first two entries); raises,
        naming ``what``, unless they are finite and not both zero."""
        d = np.asarray(direction, dtype=float).reshape(-1)[:2]
        norm = 0.0
        if d.shape == (2,):
            a, b = float(d[0]), float(d[1])
            if math.isfinite(a) and math.isfinite(b):
                norm = float(np.hypot(a, b))
        if norm == 0.0:
            raise InvalidInputError(f"{what} must be a nonzero 2-D heading, got {direction}")
        unit: FloatArray = d / norm
        return unit

    @staticmethod
    def _points(x: Any, y: Any, name: str) -> tuple[FloatArray, FloatArray]:
        """x and y as flat arrays of one length, finite (the ground queries' points)."""
        xa = np.asarray(x, dtype=float).reshape(-1)
        ya = np.asarray(y, dtype=float).reshape(-1)
        if xa.shape != ya.shape or not (finite(xa) and finite(ya)):
            raise InvalidInputError(f"{name}: x and y must be finite and of one length")
        return xa, ya

    def _square(self, x: Any, y: Any, radius: float, name: str) -> FloatArray:
        """(N, 25) heights over the 5 × 5 square of half-size ``radius`` around each point
        (:func:`_square_offsets`; sample 12 is the point itself; NaN off the map)."""
        xa, ya = self._points(x, y, name)
        if not (math.isfinite(radius) and radius > 0):
            raise InvalidInputError(f"{name}: radius must be > 0 m, got {radius}")
        ox, oy, _, _ = _square_offsets(float(radius))
        return self._around(xa, ya, ox, oy)

    def _around(self, x: FloatArray, y: FloatArray, dx: FloatArray, dy: FloatArray) -> FloatArray:
        """(N, S) the heights at (x + dx, y + dy) of finite points x, y (N,) and offsets
        dx, dy (S,), NaN off the map: ``height_at(x[:, None] + dx, y[:, None] + dy,
        outside="nan")``, in one compiled pass (:func:`_heights_around`)."""
        out = np.empty((len(x), len(dx)))
        _heights_around(
            *self._map, np.ascontiguousarray(x, dtype=float),
            np.ascontiguousarray(y, dtype=float), np.ascontiguousarray(dx, dtype=float),
            np.ascontiguousarray(dy, dtype=float), out,
        )  # fmt: skip
        return out

    def _bilinear(self, x: Any, y: Any, *, nan_outside: bool = False) -> FloatArray:
        """Bilinear interpolation, clamped to the map (callers handle outside points), or NaN
        off it with ``nan_outside``; x and y broadcast. :func:`cell_corners` and
        :func:`_blend`'s numbers (:meth:`ground_tests`'), in one compiled pass
        (:func:`_bilinear_points`: some 5 µs for a few points, against numpy's 35)."""
        xa, ya = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        out = np.empty(xa.shape)
        _bilinear_points(
            *self._map, xa.ravel(), ya.ravel(), nan_outside,
            out.reshape(-1),
        )  # fmt: skip
        return out

    def normal_at(self, x: Any, y: Any) -> FloatArray:
        """Unit surface normal(s) (..., 3) at (x, y) [m], from central differences."""
        xa, ya = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        self.height_at(xa, ya)  # raises outside the map
        d = self.resolution
        dzdx = (self._bilinear(xa + d, ya) - self._bilinear(xa - d, ya)) / (2 * d)
        dzdy = (self._bilinear(xa, ya + d) - self._bilinear(xa, ya - d)) / (2 * d)
        n = np.stack((-dzdx, -dzdy, np.ones_like(dzdx)), axis=-1)
        out: FloatArray = n / np.linalg.norm(n, axis=-1, keepdims=True)
        return out

    def max_height_in(self, lo: FloatArray, hi: FloatArray) -> FloatArray:
        """Upper bound of the height over axis-aligned boxes [lo, hi] (..., 2) [m], vectorized.

        Read from a pyramid of 2×2 max-pooled grids (built once): each box is answered at the
        level where it spans at most 2×2 blocks, so the bound is tight to within a block.
        Boxes reaching off the map are clamped to it. (:meth:`TerrainBatch.max_height_in`.)
        """
        bound: FloatArray = self.batch().max_height_in(
            0, np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        )
        return bound

    def batch(self) -> Any:
        """This terrain as a read-only :class:`~hexplan.terrain.batch.TerrainBatch` of one
        (built once, shared by every caller)."""
        if "batch" not in self._cache:
            from hexplan.terrain.batch import TerrainBatch

            self._cache["batch"] = TerrainBatch([self], shared=True)
        return self._cache["batch"]

    def max_height_in_box(self, x0: float, y0: float, x1: float, y1: float) -> float:
        """Scalar :meth:`max_height_in` for one box [m], without numpy overhead."""
        return self.box_max_function()(x0, y0, x1, y1)

    def box_max_function(self) -> Callable[[float, float, float, float], float]:
        """A fast ``(x0, y0, x1, y1) -> upper bound of the height`` for hot loops (built once)."""
        if "box_max" not in self._cache:
            from hexplan.terrain.batch import pyramid

            levels = [lv.tolist() for lv in pyramid(self.heights)]
            inv, (ox, oy) = 1.0 / self.resolution, self.origin
            nx1, ny1 = self.shape[0] - 1, self.shape[1] - 1
            top = len(levels) - 1
            floor, ceil = math.floor, math.ceil

            def box_max(x0: float, y0: float, x1: float, y1: float) -> float:
                i0 = min(max(floor((x0 - ox) * inv), 0), nx1)
                i1 = min(max(ceil((x1 - ox) * inv), 0), nx1)
                j0 = min(max(floor((y0 - oy) * inv), 0), ny1)
                j1 = min(max(ceil((y1 - oy) * inv), 0), ny1)
                di, dj = i1 - i0, j1 - j0
                k = min((di if di > dj else dj).bit_length(), top)
                L = levels[k]
                r0, r1 = L[i0 >> k], L[i1 >> k]
                b0, b1 = j0 >> k, j1 >> k
                top_height: float = max(r0[b0], r0[b1], r1[b0], r1[b1])
                return top_height

            self._cache["box_max"] = box_max
        fn: Callable[[float, float, float, float], float] = self._cache["box_max"]
        return fn

    def max_height(self) -> float:
        """The highest sample of the heightfield [m] (an upper bound of the whole surface)."""
        if "max" not in self._cache:
            self._cache["max"] = float(self.heights.max())
        return float(self._cache["max"])

    def ground_tests(
        self, x: FloatArray, y: FloatArray, z: FloatArray
    ) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_]]:
        """For points (x, y, z) [m]: whether each lies on the map, is at or under the surface
        (:meth:`_bilinear`), and, above it, is at or under its cell's highest corner
        (:meth:`cell_max_at`: beside an edge a ray may clip). One pass over the four corner
        samples instead of three (the lidar's ray march)."""
        nx, ny = self.shape
        inside = self.contains(x, y)
        h00, h10, h01, h11, fu, fv = cell_corners(
            self.heights.reshape(-1), 0, nx, ny, *self.origin, self.resolution, x, y
        )
        surface = _blend(h00, h10, h01, h11, fu, fv)
        below = inside & (z <= surface)
        top = np.maximum(np.maximum(h00, h10), np.maximum(h01, h11))
        return inside, below, inside & ~below & (z <= top)

    def cell_max_at(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Highest of the four samples around each (x, y): an upper bound of the surface in that
        cell [m]. Points off the map get +inf (callers mask them)."""
        if "cellmax" not in self._cache:
            h = self.heights
            self._cache["cellmax"] = np.maximum.reduce(
                [h[:-1, :-1], h[1:, :-1], h[:-1, 1:], h[1:, 1:]]
            )
        cm = self._cache["cellmax"]
        i = np.floor((x - self.origin[0]) / self.resolution).astype(np.intp)
        j = np.floor((y - self.origin[1]) / self.resolution).astype(np.intp)
        ok = (i >= 0) & (i < cm.shape[0]) & (j >= 0) & (j < cm.shape[1])
        out: FloatArray = np.where(
            ok, cm[np.clip(i, 0, cm.shape[0] - 1), np.clip(j, 0, cm.shape[1] - 1)], np.inf
        )
        return out

    def grid_points(self) -> FloatArray:
        """(nx·ny, 3) every sample as a world point [m]."""
        nx, ny = self.shape
        xs = self.origin[0] + np.arange(nx) * self.resolution
        ys = self.origin[1] + np.arange(ny) * self.resolution
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        return np.stack((X.ravel(), Y.ravel(), self.heights.ravel()), axis=1)

    @property
    def mesh(self) -> Any:
        """The surface as a ``trimesh.Trimesh`` (two triangles per cell), built once."""
        if "mesh" not in self._cache:
            import trimesh

            v, f = self.triangles()
            self._cache["mesh"] = trimesh.Trimesh(vertices=v, faces=f, process=False)
        return self._cache["mesh"]

    def triangles(self) -> tuple[FloatArray, Any]:
        """(vertices (nx·ny, 3), faces (2·(nx−1)·(ny−1), 3)), counter-clockwise seen from above."""
        nx, ny = self.shape
        idx = np.arange(nx * ny).reshape(nx, ny)
        a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
        c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
        faces = np.concatenate((np.stack((a, b, c), 1), np.stack((a, c, d), 1)))
        return self.grid_points(), faces

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> None:
        """Write the terrain to a ``.npz`` file."""
        import json

        np.savez_compressed(
            Path(path),
            heights=self.heights,
            resolution=self.resolution,
            origin=np.array(self.origin),
            name=self.name,
            features=json.dumps(list(self.features)),
        )

    @classmethod
    def load(cls, path: str | Path) -> Terrain:
        """Read a terrain written by :meth:`save`."""
        import json

        p = Path(path)
        if not p.is_file():
            raise InvalidInputError(f"terrain file {str(p)!r} does not exist")
        try:
            with np.load(p, allow_pickle=False) as z:
                return cls(
                    heights=z["heights"],
                    resolution=float(z["resolution"]),
                    origin=tuple(z["origin"]),
                    name=str(z["name"]),
                    features=tuple(json.loads(str(z["features"]))),
                )
        except (KeyError, ValueError, OSError) as e:
            raise InvalidInputError(f"{str(p)!r} is not a hexplan terrain file: {e}") from e

    # ------------------------------------------------------------------ factories
    @classmethod
    def from_profile(
        cls,
        profile: Any,
        *,
        name: str,
        features: Sequence[dict[str, Any]] = (),
        resolution: float = DEFAULT_RESOLUTION,
        x_range: tuple[float, float] = DEFAULT_X_RANGE,
        y_range: tuple[float, float] = DEFAULT_Y_RANGE,
    ) -> Terrain:
        """A terrain whose height depends on x only: ``profile(xs) -> heights`` [m]."""
        res = finite_scalar("resolution", resolution, positive=True)
        nx = round((x_range[1] - x_range[0]) / res) + 1
        ny = round((y_range[1] - y_range[0]) / res) + 1
        xs = x_range[0] + np.arange(nx) * res
        z = np.asarray(profile(xs), dtype=float)
        return cls(
            heights=np.repeat(z[:, None], ny, axis=1),
            resolution=res,
            origin=(x_range[0], y_range[0]),
            name=name,
            features=tuple(features),
        )

    @classmethod
    def flat(cls, **kw: Any) -> Terrain:
        """Level ground at z = 0."""
        return cls.from_profile(np.zeros_like, name="flat", features=({"kind": "flat"},), **kw)

    @classmethod
    def slope(cls, angle: float, start: float = 0.6, length: float = 1.2, **kw: Any) -> Terrain:
        """Flat, then a ramp of ``angle`` [rad] (negative: downhill) from ``start`` for
        ``length`` [m] of ground distance along x, then flat again."""
        a = finite_scalar("angle", angle)
        if not abs(a) < math.radians(80):
            raise InvalidInputError(f"slope angle must be within ±80°, got {math.degrees(a):.1f}°")
        res = kw.get("resolution", DEFAULT_RESOLUTION)
        x0 = kw.get("x_range", DEFAULT_X_RANGE)[0]
        s = _snap(finite_scalar("start", start), res, x0)
        run = _snap(finite_scalar("length", length, positive=True), res)
        rise = math.tan(a)
        feat = {"kind": "slope", "angle": a, "start": s, "length": run}
        return cls.from_profile(
            lambda x: np.clip(x - s, 0.0, run) * rise, name="slope", features=(feat,), **kw
        )

    @classmethod
    def step(cls, height: float, start: float = 0.6, **kw: Any) -> Terrain:
        """A step of ``height`` [m] (negative: a step down) whose edge is at x = ``start``."""
        h = finite_scalar("height", height)
        res = kw.get("resolution", DEFAULT_RESOLUTION)
        s = _snap(finite_scalar("start", start), res, kw.get("x_range", DEFAULT_X_RANGE)[0])
        feat = {"kind": "step_up" if h > 0 else "step_down", "height": h, "start": s}
        if h > 0:  # riser between the last low sample and the edge, top exactly from `start`
            prof = lambda x: np.where(x >= s - 1e-9, h, 0.0)  # noqa: E731
        else:  # the upper level ends exactly at `start`, then drops within one cell
            prof = lambda x: np.where(x > s + 1e-9, h, 0.0)  # noqa: E731
        return cls.from_profile(
            prof, name="step_up" if h > 0 else "step_down", features=(feat,), **kw
        )

    @classmethod
    def trench(cls, width: float, depth: float = 0.15, start: float = 0.6, **kw: Any) -> Terrain:
        """A trench (ravine) ``width`` [m] wide at ground level, ``depth`` [m] deep, from x = ``start``."""
        res = kw.get("resolution", DEFAULT_RESOLUTION)
        w = _snap(finite_scalar("width", width, positive=True), res)
        if w < 2 * res:
            raise InvalidInputError(
                f"trench width must be at least two cells ({2 * res} m), got {width}"
            )
        d = finite_scalar("depth", depth, positive=True)
        s = _snap(finite_scalar("start", start), res, kw.get("x_range", DEFAULT_X_RANGE)[0])
        feat = {"kind": "trench", "width": w, "depth": d, "start": s}
        return cls.from_profile(
            lambda x: np.where((x > s + 1e-9) & (x < s + w - 1e-9), -d, 0.0),
            name="trench",
            features=(feat,),
            **kw,
        )

    @classmethod
    def rough(
        cls,
        amplitude: float,
        seed: int | np.random.Generator = 0,
        wavelength: float = 0.15,
        **kw: Any,
    ) -> Terrain:
        """Smooth random bumps of peak ``amplitude`` [m] and typical ``wavelength`` [m]."""
        amp = finite_scalar("amplitude", amplitude, nonneg=True)
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        flat = cls.flat(**kw)
        nx, ny = flat.shape
        res = flat.resolution
        noise = rng.normal(size=(nx, ny))
        # low-pass in Fourier space: a Gaussian kernel of the wavelength
        kx = np.fft.fftfreq(nx, d=res)[:, None]
        ky = np.fft.fftfreq(ny, d=res)[None, :]
        sigma = wavelength / (2 * math.pi)
        z = np.real(
            np.fft.ifft2(np.fft.fft2(noise) * np.exp(-2 * (math.pi * sigma) ** 2 * (kx**2 + ky**2)))
        )
        z *= amp / max(float(np.max(np.abs(z))), 1e-12)
        feat = {"kind": "rough", "amplitude": amp, "wavelength": wavelength}
        return cls(z, res, flat.origin, name="rough", features=(feat,))

    @classmethod
    def demo_course(cls) -> Terrain:
        """The course demo's terrain (``examples/course_demo.py``): from x = 0.6 m a 15° slope
        0.5 m long, 0.4 m of flat, a trench 80 mm wide and 200 mm deep, a 60 mm step up and a
        60 mm step down, each followed by 0.5 m of level ground; mapped over x in
        [-0.6, 3.4] m, its goal at x = 3.2 m. The benchmarks and tests walk it too."""
        return cls.course(
            [
                Segment("slope", length=0.5, angle=math.radians(15)),
                Segment("flat", length=0.4),
                Segment("trench", length=0.5, width=0.08, depth=0.2),
                Segment("step", length=0.5, height=0.06),
                Segment("step", length=0.5, height=-0.06),
            ],
            start=0.6,
            x_range=(-0.6, 3.4),
        )

    @classmethod
    def course(cls, segments: Sequence[Segment], start: float = 0.6, **kw: Any) -> Terrain:
        """Features one after another along x, each followed by its flat ``length``.

        The ground level carries over: after a step up the course continues at the new level.
        """
        pieces: list[tuple[float, float, Segment, float]] = []  # (x0, x1, seg, base height)
        x, base = start, 0.0
        feats = []
        for seg in segments:
            if seg.kind == "slope":
                run = seg.length
                pieces.append((x, x + run, seg, base))
                feats.append({"kind": "slope", "angle": seg.angle, "start": x, "length": run})
                base += math.tan(seg.angle) * run
                x += run
            elif seg.kind == "step":
                pieces.append((x, x, seg, base))
                feats.append(
                    {
                        "kind": "step_up" if seg.height > 0 else "step_down",
                        "height": seg.height,
                        "start": x,
                    }
                )
                base += seg.height
                x += seg.length
            elif seg.kind == "trench":
                pieces.append((x, x + seg.width, seg, base))
                feats.append({"kind": "trench", "width": seg.width, "depth": seg.depth, "start": x})
                x += seg.width + seg.length
            elif seg.kind == "flat":
                x += seg.length
            else:
                raise InvalidInputError(f"unknown course segment kind {seg.kind!r}")

        def profile(xs: FloatArray) -> FloatArray:
            z = np.zeros_like(xs)
            for x0, x1, seg, b in pieces:
                if seg.kind == "slope":
                    z = np.where(
                        xs >= x0, b + np.clip(xs - x0, 0, x1 - x0) * math.tan(seg.angle), z
                    )
                elif seg.kind == "step":
                    edge = (xs >= x0 - 1e-9) if seg.height > 0 else (xs > x0 + 1e-9)
                    z = np.where(edge, b + seg.height, z)
                elif seg.kind == "trench":
                    z = np.where((xs > x0 + 1e-9) & (xs < x1 - 1e-9), b - seg.depth, z)
            return z

        return cls.from_profile(profile, name="course", features=feats, **kw)
