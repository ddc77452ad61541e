"""Several terrains queried together: one numpy call answers points on many heightfields.

The batched quasi-static simulator steps N robots, each on its own terrain, in one pass; its
terrain queries (heights along swing paths, under the body, around the lower legs) carry an
index into a :class:`TerrainBatch`, which keeps every terrain's samples in one flat buffer.
The terrains may differ in shape, resolution and origin. A single :class:`Terrain` answers the
same queries through a batch of one (:meth:`Terrain.batch`), so both paths share this code.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexplan._jit import helper, kernel
from hexplan._validation import FloatArray, finite, finite_scalar
from hexplan.errors import InvalidInputError
from hexplan.terrain.surface import Terrain, bilinear_at

__all__ = [
    "KernelArrays",
    "TerrainBatch",
    "bilinear_at",
    "box_max",
    "cells_around",
    "cells_max",
    "height_on",
    "pyramid",
    "samples_inside",
    "terrain_row",
]

IntArray = NDArray[np.intp]

#: What the compiled queries read of a batch (:attr:`TerrainBatch.arrays`): the samples, the
#: per-terrain parameters (:attr:`TerrainBatch.params`), and the max-pooled pyramid with each
#: terrain's level offsets, level widths and top level.
KernelArrays = tuple[FloatArray, FloatArray, FloatArray, IntArray, IntArray, IntArray]

#: One terrain's parameters as scalars (:func:`terrain_row`): its samples' offset, nx, ny,
#: origin x and y, resolution, x_max and y_max.
TerrainRow = tuple[int, int, int, float, float, float, float, float]


@helper
def _maximum(a: float, b: float) -> float:
    """``np.maximum(a, b)`` as numpy's SIMD loops take it (``maxpd``): a NaN from either
    side, else a if a > b, else b (so of two zeros the second: the same signs of zero)."""
    return a if (a != a or a > b) else b


@kernel
def _pool(h: FloatArray, out: FloatArray) -> None:
    """One pyramid level: each 2×2 block of h's maximum into out, a block's cells past h's
    edge as −inf, in numpy's pairing (the maximum of the column pairs' maxima)."""
    n0, n1 = h.shape
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            i0, j0 = 2 * i, 2 * j
            down, right = i0 + 1 < n0, j0 + 1 < n1
            p10 = h[i0 + 1, j0] if down else -math.inf
            p01 = h[i0, j0 + 1] if right else -math.inf
            p11 = h[i0 + 1, j0 + 1] if down and right else -math.inf
            out[i, j] = _maximum(_maximum(h[i0, j0], p10), _maximum(p01, p11))


def pyramid(heights: FloatArray) -> list[FloatArray]:
    """2×2 max-pooled levels of a heightfield, down to one sample (level 0 is the field).

    Each level in one compiled pass (:func:`_pool`): the values numpy's strided maxima of the
    −inf-padded field give, to the sign of a zero, in a fifth of their time (a new episode's
    terrain takes its pyramid at every reset)."""
    levels = [heights]
    while min(levels[-1].shape) > 1:
        h = np.ascontiguousarray(levels[-1], dtype=float)
        out = np.empty(((h.shape[0] + 1) // 2, (h.shape[1] + 1) // 2))
        _pool(h, out)
        out.flags.writeable = False  # as a terrain's heights: one compiled signature
        levels.append(out)
    return levels


@kernel
def _near_bends(h: FloatArray, eps: float, k: int, out: NDArray[np.bool_]) -> None:
    """Into out (nx, ny): whether a sample lies within k samples (along x and y) of one
    whose bend exceeds ``eps`` [m]: a second difference along x or along y, or the mixed
    one of the cell from it, h[i+1, j+1] − h[i+1, j] − h[i, j+1] + h[i, j]. Where none is
    near, the samples around lie on one plane, to within the bends."""
    nx, ny = h.shape
    bent = np.zeros((nx, ny), dtype=np.bool_)
    for i in range(nx):
        for j in range(ny):
            c = 0.0
            if 0 < i < nx - 1:
                c = max(c, abs(h[i + 1, j] - 2.0 * h[i, j] + h[i - 1, j]))
            if 0 < j < ny - 1:
                c = max(c, abs(h[i, j + 1] - 2.0 * h[i, j] + h[i, j - 1]))
            if i < nx - 1 and j < ny - 1:
                c = max(c, abs(h[i + 1, j + 1] - h[i + 1, j] - h[i, j + 1] + h[i, j]))
            bent[i, j] = c > eps
    rows = np.zeros((nx, ny), dtype=np.bool_)
    _within(bent, k, rows)  # within k along x
    _within(rows.T, k, out.T)  # then along y


@helper
def _within(flags: NDArray[np.bool_], k: int, out: NDArray[np.bool_]) -> None:
    """Into out: whether a set flag lies within k entries along the first axis (the
    distance to the last one set, from either side)."""
    n0, n1 = flags.shape
    for j in range(n1):
        last = -(k + 1)
        for i in range(n0):
            if flags[i, j]:
                last = i
            out[i, j] = i - last <= k
        last = n0 + k + 1
        for i in range(n0 - 1, -1, -1):
            if flags[i, j]:
                last = i
            out[i, j] = out[i, j] or last - i <= k


@helper
def terrain_row(params: FloatArray, t: int) -> TerrainRow:
    """Terrain ``t``'s row of :attr:`TerrainBatch.params` as scalars: its samples' offset,
    nx, ny, origin x and y, resolution, x_max and y_max."""
    p = params[t]
    return int(p[0]), int(p[1]), int(p[2]), p[3], p[4], p[5], p[6], p[7]


@helper
def height_on(T: KernelArrays, t: int, x: float, y: float) -> float:
    """:func:`bilinear_at` of one point on terrain ``t`` of a batch's arrays ``T``."""
    offset, nx, ny, ox, oy, res, x_max, y_max = terrain_row(T[1], t)
    return bilinear_at(T[0], offset, nx, ny, ox, oy, res, x_max, y_max, x, y)


@kernel
def _heights(T: KernelArrays, env: IntArray, x: FloatArray, y: FloatArray, out: FloatArray) -> None:
    """:func:`height_on` of points x, y (P,) on terrains env (P,) into out (P,)."""
    for k in range(env.shape[0]):
        out[k] = height_on(T, env[k], x[k], y[k])


@helper
def box_max(T: KernelArrays, t: int, lo0: float, lo1: float, hi0: float, hi1: float) -> float:
    """:meth:`TerrainBatch.max_height_in` of one box [lo, hi] on terrain ``t``: the four
    blocks that cover it at the level where it spans at most two."""
    i0, i1, j0, j1 = cells_around(T, t, lo0, lo1, hi0, hi1)
    return _pyramid_max(T, t, i0, i1, j0, j1)


@helper
def cells_around(
    T: KernelArrays, t: int, lo0: float, lo1: float, hi0: float, hi1: float
) -> tuple[int, int, int, int]:
    """The samples (i0, i1, j0, j1), inclusive, at the corners of the cells the box [lo, hi]
    touches on terrain ``t``, clamped to its map."""
    _, nx, ny, ox, oy, res, _, _ = terrain_row(T[1], t)
    i0 = min(max(math.floor((lo0 - ox) / res), 0), nx - 1)
    j0 = min(max(math.floor((lo1 - oy) / res), 0), ny - 1)
    i1 = min(max(math.ceil((hi0 - ox) / res), 0), nx - 1)
    j1 = min(max(math.ceil((hi1 - oy) / res), 0), ny - 1)
    return i0, i1, j0, j1


@helper
def samples_inside(
    T: KernelArrays, t: int, lo0: float, lo1: float, hi0: float, hi1: float
) -> tuple[int, int, int, int]:
    """The samples (i0, i1, j0, j1), inclusive, that lie inside the box [lo, hi] on terrain
    ``t`` (:meth:`TerrainBatch.samples_in_boxes`'; empty where i1 < i0 or j1 < j0)."""
    _, nx, ny, ox, oy, res, _, _ = terrain_row(T[1], t)
    i0 = max(math.ceil((lo0 - ox) / res), 0)
    i1 = min(math.floor((hi0 - ox) / res), nx - 1)
    j0 = max(math.ceil((lo1 - oy) / res), 0)
    j1 = min(math.floor((hi1 - oy) / res), ny - 1)
    return i0, i1, j0, j1


@helper
def _highest(T: KernelArrays, t: int, i0: int, i1: int, j0: int, j1: int) -> float:
    """The highest of terrain ``t``'s samples i0..i1 × j0..j1 (−inf where none)."""
    offset, _, ny, _, _, _, _, _ = terrain_row(T[1], t)
    heights = T[0]
    h = -math.inf
    for i in range(i0, i1 + 1):
        row = offset + i * ny
        for j in range(j0, j1 + 1):
            h = max(h, heights[row + j])
    return h


@helper
def _pyramid_max(T: KernelArrays, t: int, i0: int, i1: int, j0: int, j1: int) -> float:
    """:func:`box_max` of the samples i0..i1 × j0..j1 on terrain ``t``."""
    pyr, pyr_offset, pyr_ny, top = T[2], T[3], T[4], T[5]
    span, k = max(i1 - i0, j1 - j0), 0
    while span > 0:  # its bit length: floor(log2(span)) + 1
        span >>= 1
        k += 1
    k = min(k, top[t])
    base, stride = pyr_offset[t, k], pyr_ny[t, k]
    a0, a1, b0, b1 = (i0 >> k) * stride, (i1 >> k) * stride, j0 >> k, j1 >> k
    h: float = max(
        max(max(pyr[base + a0 + b0], pyr[base + a1 + b0]), pyr[base + a0 + b1]),
        pyr[base + a1 + b1],
    )
    return h


#: The most samples :func:`cells_max` reads one by one (a box of some 16 × 16 samples).
CELLS_MAX_SAMPLES = 256


@helper
def cells_max(T: KernelArrays, t: int, lo0: float, lo1: float, hi0: float, hi1: float) -> float:
    """An upper bound of terrain ``t``'s surface over the box [lo, hi], tighter than
    :func:`box_max`'s for a small box: the highest sample at the corners of the cells the
    box touches (the surface, bilinear or the mesh's triangles, interpolates them), read one
    by one up to :data:`CELLS_MAX_SAMPLES` of them, :func:`box_max` beyond."""
    i0, i1, j0, j1 = cells_around(T, t, lo0, lo1, hi0, hi1)
    if (i1 - i0 + 1) * (j1 - j0 + 1) > CELLS_MAX_SAMPLES:
        return _pyramid_max(T, t, i0, i1, j0, j1)
    return _highest(T, t, i0, i1, j0, j1)


@kernel
def _max_heights(
    T: KernelArrays, env: IntArray, lo: FloatArray, hi: FloatArray, out: FloatArray
) -> None:
    """:func:`box_max` of boxes lo, hi (B, 2) on terrains env (B,) into out (B,)."""
    for b in range(env.shape[0]):
        out[b] = box_max(T, env[b], lo[b, 0], lo[b, 1], hi[b, 0], hi[b, 1])


@kernel
def _top_samples(
    T: KernelArrays, env: IntArray, lo: FloatArray, hi: FloatArray, out: FloatArray
) -> None:
    """The highest heightfield sample inside each box lo, hi (B, 2) on terrains env (B,) into
    out (B,): :meth:`TerrainBatch.samples_in_boxes`' samples and their maximum, NaN where a
    box holds none (or a corner is NaN)."""
    for b in range(env.shape[0]):
        out[b] = math.nan
        lo0, lo1, hi0, hi1 = lo[b, 0], lo[b, 1], hi[b, 0], hi[b, 1]
        if math.isnan(lo0) or math.isnan(lo1) or math.isnan(hi0) or math.isnan(hi1):
            continue
        i0, i1, j0, j1 = samples_inside(T, env[b], lo0, lo1, hi0, hi1)
        if i1 >= i0 and j1 >= j0:
            out[b] = _highest(T, env[b], i0, i1, j0, j1)


@kernel
def _clearances(
    T: KernelArrays, env: IntArray, centres: FloatArray, radius: float, out: FloatArray
) -> None:
    """:meth:`TerrainBatch.clearances` of spheres centred at ``centres`` (B, 3) (x and y
    finite) on terrains env (B,) into out (B,)."""
    for b in range(env.shape[0]):
        t = env[b]
        x, y = centres[b, 0], centres[b, 1]
        top = math.nan
        i0, i1, j0, j1 = samples_inside(T, t, x - radius, y - radius, x + radius, y + radius)
        if i1 >= i0 and j1 >= j0:
            top = _highest(T, t, i0, i1, j0, j1)
        under = height_on(T, t, x, y)
        if math.isnan(top):  # numpy's fmax: the known one of the two, NaN where neither is
            ground = under
        elif math.isnan(under):
            ground = top
        else:
            ground = max(top, under)
        out[b] = centres[b, 2] - radius - ground


@helper
def _square_on_map(
    x0: float, y0: float, x_max: float, y_max: float, xc: float, yc: float, radius: float
) -> bool:
    """Whether the square of half-size ``radius`` [m] around (xc, yc) lies on the map."""
    return xc - radius >= x0 and xc + radius <= x_max and yc - radius >= y0 and yc + radius <= y_max


@helper
def _near_bend(
    near: NDArray[np.bool_],
    offset: int,
    nx: int,
    ny: int,
    x0: float,
    y0: float,
    res: float,
    x_max: float,
    y_max: float,
    xc: float,
    yc: float,
    radius: float,
) -> bool:
    """Whether (xc, yc) [m] may stand at a riser's base: its square of half-size
    ``radius`` lies on the map and the point near a bend (``near``:
    :meth:`TerrainBatch.near_bends`); elsewhere the ground is unknown or a plane (a slope)
    all over the square. Scalars only: the quick test of every point."""
    if not _square_on_map(x0, y0, x_max, y_max, xc, yc, radius):
        return False
    i = min(int((xc - x0) / res), nx - 1)
    j = min(int((yc - y0) / res), ny - 1)
    return bool(near[offset + i * ny + j])


@kernel
def _riser_square(
    T: KernelArrays,
    t: int,
    xc: float,
    yc: float,
    h0: float,
    square: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    radius: float,
    height: float,
    Z: FloatArray,
    rising: bool,
) -> bool:
    """Whether (xc, yc) [m], on ground ``h0`` [m] there, stands at a riser's base on
    terrain ``t`` (:meth:`TerrainBatch.riser_bases`), from its square's 25 heights;
    ``rising`` False: at any edge (the square departs from its best plane by more than
    ``height``, :meth:`TerrainBatch.edge_cells`), whether the ground rises or drops there.
    ``square``: the offsets and best-plane fit of
    :func:`~hexplan.terrain.surface._square_offsets`, ``Z`` (25,) scratch. Called (not
    inlined) only for the points :func:`_near_bend` lets through."""
    offset, nx, ny, x0, y0, res, x_max, y_max = terrain_row(T[1], t)
    if rising:
        # every sample of the square is a mean of heightfield samples within a resolution
        # of it: where none of those rises more than `height` above the point, nothing does
        top = box_max(
            T, t, xc - radius - res, yc - radius - res, xc + radius + res, yc + radius + res
        )
        if not top - h0 > height:
            return False
    ox, oy, fit, A_T = square
    for s in range(25):
        Z[s] = bilinear_at(T[0], offset, nx, ny, x0, y0, res, x_max, y_max,
                           xc + ox[s], yc + oy[s])  # fmt: skip
    c0, c1, c2 = 0.0, 0.0, 0.0
    for s in range(25):
        c0 += Z[s] * fit[s, 0]
        c1 += Z[s] * fit[s, 1]
        c2 += Z[s] * fit[s, 2]
    uneven, rise = 0.0, 0.0
    for s in range(25):
        uneven = max(uneven, abs(Z[s] - (c0 * A_T[0, s] + c1 * A_T[1, s] + c2 * A_T[2, s])))
        rise = max(rise, Z[s] - Z[12])
    return uneven > height and (rise > height or not rising)


@kernel
def _riser_bases(
    T: KernelArrays,
    near: NDArray[np.bool_],
    env: IntArray,
    x: FloatArray,
    y: FloatArray,
    square: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    radius: float,
    height: float,
    out: NDArray[np.bool_],
) -> None:
    """:meth:`TerrainBatch.riser_bases` of points x, y (P,) on terrains env (P,)."""
    Z = np.empty(25)
    heights, params = T[0], T[1]
    for k in range(env.shape[0]):
        t = env[k]
        offset, nx, ny, x0, y0, res, x_max, y_max = terrain_row(params, t)
        xc, yc = x[k], y[k]
        out[k] = False
        if _near_bend(near, offset, nx, ny, x0, y0, res, x_max, y_max, xc, yc, radius):
            h0 = bilinear_at(heights, offset, nx, ny, x0, y0, res, x_max, y_max, xc, yc)
            out[k] = _riser_square(T, t, xc, yc, h0, square, radius, height, Z, True)


@kernel
def _bend_cells(
    T: KernelArrays,
    near: NDArray[np.bool_],
    env: IntArray,
    M: FloatArray,
    valid: NDArray[np.bool_],
    square: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    radius: float,
    height: float,
    rising: bool,
    out: NDArray[np.bool_],
) -> None:
    """:meth:`TerrainBatch.riser_bases` (``rising``) or the edge test
    (:meth:`TerrainBatch.edge_cells`) of every valid cell's candidate of N bodies' grids
    M (N, L, 3, n, n), valid (N, L, n, n), on terrains env (N,), into out (N, L, n, n),
    each candidate's own height taken as the ground there. A square off the map is no
    riser's base, but unknown ground for the edge test (True, as
    :meth:`Terrain.unevenness <hexplan.terrain.surface.Terrain.unevenness>`'s +inf)."""
    Z = np.empty(25)
    params = T[1]
    N, L, n = valid.shape[0], valid.shape[1], valid.shape[2]
    for b in range(N):
        t = env[b]
        offset, nx, ny, x0, y0, res, x_max, y_max = terrain_row(params, t)
        for leg in range(L):
            for i in range(n):
                for j in range(n):
                    out[b, leg, i, j] = False
                    if not valid[b, leg, i, j]:
                        continue
                    xc, yc = M[b, leg, 0, i, j], M[b, leg, 1, i, j]
                    if not rising and not _square_on_map(x0, y0, x_max, y_max, xc, yc, radius):
                        out[b, leg, i, j] = True  # unknown ground: an edge
                    elif _near_bend(
                        near, offset, nx, ny, x0, y0, res, x_max, y_max, xc, yc, radius
                    ):
                        out[b, leg, i, j] = _riser_square(
                            T, t, xc, yc, M[b, leg, 2, i, j], square, radius, height, Z, rising
                        )


def _check_riser(radius: float, height: float) -> tuple[float, float]:
    """The riser test's radius (> 0) and height (>= 0) [m] as floats, or a clear error."""
    return (
        finite_scalar("riser radius", radius, positive=True),
        finite_scalar("riser height", height, nonneg=True),
    )


@functools.lru_cache(maxsize=16)
def _square(radius: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The 5 × 5 square's offsets and plane fit as the kernels take them (C-ordered; once
    per radius)."""
    from hexplan.terrain.surface import _square_offsets

    ox, oy, fit, A_T = _square_offsets(float(radius))
    return ox, oy, np.ascontiguousarray(fit), np.ascontiguousarray(A_T)


class TerrainBatch:
    """N terrains in one flat buffer; every query takes an ``env`` index array per point.

    Args:
        terrains: The terrains, in env order (at least one).
    """

    def __init__(self, terrains: Sequence[Terrain], *, shared: bool = False) -> None:
        #: A batch shared by reference (a terrain's own, :meth:`Terrain.batch`) is read-only.
        self.shared = shared
        ts = tuple(terrains)
        if not ts:
            raise InvalidInputError("TerrainBatch needs at least one terrain")
        for t in ts:
            if not isinstance(t, Terrain):
                raise InvalidInputError(f"TerrainBatch takes Terrains, got {type(t).__name__}")
        self.terrains = ts
        self.nx = np.array([t.shape[0] for t in ts], dtype=np.intp)
        self.ny = np.array([t.shape[1] for t in ts], dtype=np.intp)
        self.res = np.array([t.resolution for t in ts])
        self.ox = np.array([t.origin[0] for t in ts])
        self.oy = np.array([t.origin[1] for t in ts])
        self.x_max = self.ox + (self.nx - 1) * self.res
        self.y_max = self.oy + (self.ny - 1) * self.res
        self.heights, self.offset = self._flatten([t.heights for t in ts])
        pyramids = [pyramid(t.heights) for t in ts]
        self.top = np.array([len(p) - 1 for p in pyramids], dtype=np.intp)
        # level k of every terrain (its top level where it has fewer), all in one flat
        # buffer: terrain i's level k starts at pyramid_offset[i, k], pyramid_ny[i, k] wide
        levels = [
            self._flatten([p[min(k, len(p) - 1)] for p in pyramids])
            for k in range(int(self.top.max()) + 1)
        ]
        base = np.cumsum([0] + [flat.size for flat, _ in levels[:-1]])
        self.pyramid = np.concatenate([flat for flat, _ in levels])
        self.pyramid_offset = np.stack(
            [b + off for b, (_, off) in zip(base, levels, strict=True)], axis=1
        )
        self.pyramid_ny = np.array(
            [[p[min(k, len(p) - 1)].shape[1] for k in range(len(levels))] for p in pyramids],
            dtype=np.intp,
        )
        self._params: FloatArray | None = None
        #: per (radius, height): which samples lie near a bend (:meth:`near_bends`)
        self._near: dict[tuple[float, float], NDArray[np.bool_]] = {}

    def __len__(self) -> int:
        return len(self.terrains)

    def replace(self, i: int, terrain: Terrain) -> None:
        """Put ``terrain`` in slot ``i`` in place (a new episode's terrain); it must have the
        slot's grid shape (its resolution and origin may differ)."""
        if self.shared:
            raise InvalidInputError(
                "this TerrainBatch is shared (a terrain's own): build a new one"
            )
        if not isinstance(terrain, Terrain):
            raise InvalidInputError(f"TerrainBatch takes Terrains, got {type(terrain).__name__}")
        if terrain.shape != (int(self.nx[i]), int(self.ny[i])):
            raise InvalidInputError(
                f"slot {i} holds a {int(self.nx[i])}×{int(self.ny[i])} grid; the new terrain "
                f"is {terrain.shape[0]}×{terrain.shape[1]} (build a new TerrainBatch)"
            )
        ts = list(self.terrains)
        ts[i] = terrain
        self.terrains = tuple(ts)
        self.res[i] = terrain.resolution
        self.ox[i], self.oy[i] = terrain.origin
        self.x_max[i] = self.ox[i] + (self.nx[i] - 1) * self.res[i]
        self.y_max[i] = self.oy[i] + (self.ny[i] - 1) * self.res[i]
        self._put_levels(self.pyramid, i, pyramid(terrain.heights))
        for (radius, height), near in self._near.items():
            self._put_near(near, i, radius, height)
        self._params = None
        self.heights[self.offset[i] : self.offset[i] + terrain.heights.size] = (
            terrain.heights.ravel()
        )

    def _put_levels(self, buffer: FloatArray, i: int, levels: list[FloatArray]) -> None:
        """Terrain ``i``'s pyramid ``levels`` into a buffer laid out as :attr:`pyramid`."""
        for k, off in enumerate(self.pyramid_offset[i]):
            g = levels[min(k, len(levels) - 1)]
            buffer[off : off + g.size] = g.ravel()

    def near_bends(self, radius: float, height: float) -> NDArray[np.bool_]:
        """Every terrain's samples (laid out as :attr:`heights`) that lie near a bend in the
        ground: within ``radius`` and two samples of one whose second difference could make
        a 5 × 5 square of half-size ``radius`` [m] depart from its best plane by ``height``
        [m] (more than height / (4 (2 m + 3)²), m = radius / resolution: a bound on how
        far the samples of a span of 2 m + 3 stray from a plane, the least-squares plane's
        residual twice that). Away from them the ground is a plane (a slope) to within
        ``height``. Built once per radius and height (about 1 ms for a 4 × 1.2 m map at 10 mm)
        and kept up to date by :meth:`replace`."""
        key = (float(radius), float(height))
        if key not in self._near:
            near = np.empty(self.heights.shape, dtype=bool)
            for i in range(len(self.terrains)):
                self._put_near(near, i, *key)
            self._near[key] = near
        return self._near[key]

    def _put_near(self, near: NDArray[np.bool_], i: int, radius: float, height: float) -> None:
        t = self.terrains[i]
        cells = radius / t.resolution
        eps = height / (4.0 * (2.0 * cells + 3.0) ** 2)
        out = np.empty(t.shape, dtype=bool)
        _near_bends(np.ascontiguousarray(t.heights, dtype=float), eps, math.ceil(cells) + 2, out)
        near[self.offset[i] : self.offset[i] + out.size] = out.ravel()

    @staticmethod
    def _flatten(grids: Sequence[FloatArray]) -> tuple[FloatArray, IntArray]:
        sizes = np.array([g.size for g in grids], dtype=np.intp)
        offset = np.concatenate(([0], np.cumsum(sizes)[:-1])).astype(np.intp)
        return np.concatenate([g.ravel() for g in grids]), offset

    # ------------------------------------------------------------------ queries
    def contains(self, env: Any, x: Any, y: Any) -> NDArray[np.bool_]:
        """Whether each (x, y) [m] lies on its terrain's map; ``env``, x, y broadcast."""
        e = np.asarray(env, dtype=np.intp)
        xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        return np.asarray(
            (xa >= self.ox[e]) & (xa <= self.x_max[e]) & (ya >= self.oy[e]) & (ya <= self.y_max[e])
        )

    def height_at(self, env: Any, x: Any, y: Any) -> FloatArray:
        """Bilinear ground height [m] of each point on its terrain, NaN off the map (as
        :meth:`Terrain.height_at` with ``outside="nan"``); ``env``, x, y broadcast."""
        e, xa, ya = np.broadcast_arrays(
            self.check_env(env), np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        )
        if not (finite(xa) and finite(ya)):
            raise InvalidInputError("height_at: x and y must be finite")
        out = np.empty(xa.shape)
        _heights(self.arrays, e.ravel(), xa.ravel(), ya.ravel(), out.reshape(-1))
        return out

    def max_height_in(self, env: Any, lo: FloatArray, hi: FloatArray) -> FloatArray:
        """Upper bound of the height over axis-aligned boxes [lo, hi] (..., 2) [m].

        Read from each terrain's pyramid of 2×2 max-pooled grids: a box is answered at the
        level where it spans at most 2×2 blocks, so the bound is tight to within a block.
        Boxes reaching off the map are clamped to it. ``env`` broadcasts against the boxes.
        """
        lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        if lo.shape[-1:] != (2,) or hi.shape[-1:] != (2,):
            raise InvalidInputError(f"boxes need lo, hi (..., 2), got {lo.shape}, {hi.shape}")
        shape = np.broadcast_shapes(lo.shape[:-1], hi.shape[:-1], np.shape(env))
        e = np.broadcast_to(self.check_env(env), shape).ravel()
        out = np.empty(e.size)
        _max_heights(
            self.arrays,
            e,
            np.ascontiguousarray(np.broadcast_to(lo, (*shape, 2))).reshape(-1, 2),
            np.ascontiguousarray(np.broadcast_to(hi, (*shape, 2))).reshape(-1, 2),
            out,
        )
        return out.reshape(shape)

    def riser_bases(
        self, env: Any, x: Any, y: Any, radius: float = 0.05, height: float = 0.01
    ) -> NDArray[np.bool_]:
        """Whether each (x, y) [m] stands at a riser's base: over the 5 × 5 square of
        half-size ``radius`` [m] around it, the ground departs from its best plane by more
        than ``height`` [m] (an edge: :meth:`Terrain.unevenness`) and rises above the
        point by more than ``height`` (:meth:`Terrain.rise`). A foot there stands against a
        wall (a step's riser in front of it or behind it, a trench's side), which its lower
        leg meets as the leg turns over the foot; a foot at a rim (the ground drops) or on
        a plane, a slope included, does not. A square reaching off the map reads False (no
        riser seen). ``env``, x and y broadcast. Compiled; the square's heights are read
        only near a bend in the ground (:meth:`near_bends`) where the pyramid's bound over
        the square rises more than ``height`` above the point."""
        radius, height = _check_riser(radius, height)
        e, xa, ya = np.broadcast_arrays(
            self.check_env(env), np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        )
        if not (finite(xa) and finite(ya)):
            raise InvalidInputError("riser_bases: x and y must be finite")
        out = np.empty(xa.shape, dtype=bool)
        _riser_bases(
            self.arrays,
            self.near_bends(radius, height),
            np.ascontiguousarray(e).reshape(-1),
            np.ascontiguousarray(xa).reshape(-1),
            np.ascontiguousarray(ya).reshape(-1),
            _square(radius),
            radius,
            height,
            out.reshape(-1),
        )
        return out

    def riser_cells(
        self,
        env: Any,
        M: FloatArray,
        valid: NDArray[np.bool_],
        radius: float = 0.05,
        height: float = 0.01,
    ) -> NDArray[np.bool_]:
        """(N, L, n, n) which valid cells of N bodies' foothold grids (M (N, L, 3, n, n),
        valid (N, L, n, n), on terrains ``env`` (N,)) have their candidate at a riser's
        base: :meth:`riser_bases` of the candidates, each candidate's height (the ground
        there, as the grid builder samples it) taken for the ground under it. Invalid
        cells read False."""
        return self._bend_cells("riser_cells", env, M, valid, radius, height, rising=True)

    def edge_cells(
        self,
        env: Any,
        M: FloatArray,
        valid: NDArray[np.bool_],
        radius: float = 0.03,
        tolerance: float = 0.01,
    ) -> NDArray[np.bool_]:
        """(N, L, n, n) which valid cells of N bodies' foothold grids (as
        :meth:`riser_cells`) have their candidate at an edge: the ground within ``radius``
        [m] departs from its best plane by more than ``tolerance`` [m]
        (:meth:`Terrain.unevenness <hexplan.terrain.surface.Terrain.unevenness>`; a rim
        too, where the ground drops, and a square reaching off the map, unknown ground).
        The learned planner's edge rule (``GaitPlannerConfig.edge_tolerance``) as a mask.
        Invalid cells read False. Compiled; the squares' heights are read only near a bend
        (:meth:`near_bends`)."""
        return self._bend_cells("edge_cells", env, M, valid, radius, tolerance, rising=False)

    def _bend_cells(
        self,
        name: str,
        env: Any,
        M: FloatArray,
        valid: NDArray[np.bool_],
        radius: float,
        height: float,
        *,
        rising: bool,
    ) -> NDArray[np.bool_]:
        radius, height = _check_riser(radius, height)
        Ma, va = np.asarray(M, dtype=float), np.asarray(valid, dtype=bool)
        if Ma.ndim != 5 or Ma.shape[2] != 3 or va.shape != Ma.shape[:2] + Ma.shape[3:]:
            raise InvalidInputError(
                f"{name}: M (N, L, 3, n, n) and valid (N, L, n, n), got {Ma.shape}, {va.shape}"
            )
        e = self.env_for(env, len(va))
        if not finite(Ma):
            raise InvalidInputError(f"{name}: the candidates must be finite")
        out = np.empty(va.shape, dtype=bool)
        _bend_cells(
            self.arrays,
            self.near_bends(radius, height),
            np.ascontiguousarray(e),
            np.ascontiguousarray(Ma),
            np.ascontiguousarray(va),
            _square(radius),
            radius,
            height,
            rising,
            out,
        )
        return out

    def check_env(self, env: Any) -> IntArray:
        """``env`` as terrain indices (an intp array), every one in 0..N−1 (the compiled
        queries do not check their indices)."""
        e = np.asarray(env, dtype=np.intp)
        if type(env) is int and 0 <= env < len(self.terrains):
            return e  # one index: without the reductions
        if e.size and (e.min() < 0 or e.max() >= len(self.terrains)):
            raise InvalidInputError(
                f"terrain indices must lie in 0..{len(self.terrains) - 1}, got "
                f"{int(e.min())}..{int(e.max())}"
            )
        return e

    def env_for(self, env: Any, n: int) -> IntArray:
        """:meth:`check_env`'s indices broadcast to (n,), a new writable array (what a
        compiled query takes per point: always writable, so each query compiles one
        signature for it, as the dry run's own index buffer); one terrain's index (an int)
        without numpy's reductions."""
        if type(env) is int:
            return np.full(n, self.check_env(env), dtype=np.intp)
        return np.array(np.broadcast_to(self.check_env(env), (n,)))

    @property
    def arrays(self) -> KernelArrays:
        """What the compiled queries take (:data:`KernelArrays`)."""
        return (
            self.heights,
            self.params,
            self.pyramid,
            self.pyramid_offset,
            self.pyramid_ny,
            self.top,
        )

    @property
    def params(self) -> FloatArray:
        """(N, 8) each terrain's sample offset, nx, ny, origin x and y, resolution, x_max and
        y_max, as the compiled queries take them (the integers are exact as floats)."""
        if self._params is None:
            self._params = np.column_stack(
                (self.offset, self.nx, self.ny, self.ox, self.oy, self.res, self.x_max, self.y_max)
            ).astype(float)
        return self._params

    def top_samples_in_boxes(self, env: Any, lo: Any, hi: Any) -> FloatArray:
        """(B,) the highest heightfield sample inside each box [lo, hi] (B, 2) [m] on its
        terrain, NaN where a box holds none: :meth:`samples_in_boxes`' samples' maximum, in
        one compiled pass."""
        lo2, hi2 = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        if lo2.ndim != 2 or lo2.shape[1:] != (2,) or hi2.shape != lo2.shape:
            raise InvalidInputError(f"boxes need lo, hi (B, 2), got {lo2.shape}, {hi2.shape}")
        lo2, hi2 = np.ascontiguousarray(lo2), np.ascontiguousarray(hi2)
        e = self.env_for(env, len(lo2))
        out = np.empty(len(lo2))
        _top_samples(self.arrays, e, lo2, hi2, out)
        return out

    def clearances(self, env: Any, centres: Any, radius: float) -> FloatArray:
        """(B,) how far each sphere of ``radius`` [m] centred at ``centres`` (B, 3) [m] lies
        above its terrain: its bottom above the highest of the heightfield's own samples in
        the square of half-side ``radius`` around its centre and the ground under the centre
        [m] (a sphere resting on a corner, or hanging over a trench narrower than itself, is
        told by the samples beside it); NaN where neither is known (off the map) or the
        centre's height is NaN. One compiled
        pass (:meth:`top_samples_in_boxes` and :meth:`height_at`'s numbers)."""
        c = np.ascontiguousarray(centres, dtype=float)
        if c.ndim != 2 or c.shape[1] != 3:
            raise InvalidInputError(f"clearances need centres (B, 3), got {c.shape}")
        if not finite(c[:, :2]):
            raise InvalidInputError("clearances: the centres' x and y must be finite")
        r = finite_scalar("radius", radius, nonneg=True)
        e = self.env_for(env, len(c))
        out = np.empty(len(c))
        _clearances(self.arrays, e, c, r, out)
        return out

    def samples_in_boxes(
        self, env: IntArray, lo: FloatArray, hi: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
        """Every heightfield sample inside each box [lo, hi] (B, 2), padded to one window.

        Returns (X, Y, H, inside), each (B, W, W): the samples' coordinates [m] and heights
        [m], and which window entries are real samples of that box (on the map).
        """
        res, ox, oy = self.res[env], self.ox[env], self.oy[env]
        i0 = np.maximum(np.ceil((lo[:, 0] - ox) / res), 0).astype(np.intp)
        i1 = np.minimum(np.floor((hi[:, 0] - ox) / res), self.nx[env] - 1).astype(np.intp)
        j0 = np.maximum(np.ceil((lo[:, 1] - oy) / res), 0).astype(np.intp)
        j1 = np.minimum(np.floor((hi[:, 1] - oy) / res), self.ny[env] - 1).astype(np.intp)
        w = int(max(np.max(i1 - i0, initial=0), np.max(j1 - j0, initial=0))) + 1
        r = np.arange(w)
        ii = i0[:, None, None] + r[None, :, None]  # (B, W, 1)
        jj = j0[:, None, None] + r[None, None, :]  # (B, 1, W)
        inside = (ii <= i1[:, None, None]) & (jj <= j1[:, None, None])
        ny = self.ny[env][:, None, None]
        k = self.offset[env][:, None, None] + np.minimum(ii, self.nx[env][:, None, None] - 1) * ny
        k = k + np.minimum(jj, ny - 1)
        H = self.heights[k]
        X = np.broadcast_to(ox[:, None, None] + ii * res[:, None, None], H.shape)
        Y = np.broadcast_to(oy[:, None, None] + jj * res[:, None, None], H.shape)
        return X, Y, H, inside
