"""Several terrains queried together: one numpy call answers points on many heightfields.

The batched quasi-static simulator steps N robots, each on its own terrain, in one pass; its
terrain queries (heights along swing paths, under the body, around the lower legs) carry an
index into a :class:`TerrainBatch`, which keeps every terrain's samples in one flat buffer.
The terrains may differ in shape, resolution and origin. A single :class:`Terrain` answers the
same queries through a batch of one (:meth:`Terrain.batch`), so both paths share this code.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexplan._validation import FloatArray
from hexplan.errors import InvalidInputError
from hexplan.terrain.surface import Terrain, bilinear_flat

__all__ = ["TerrainBatch", "pyramid"]

IntArray = NDArray[np.intp]


def pyramid(heights: FloatArray) -> list[FloatArray]:
    """2×2 max-pooled levels of a heightfield, down to one sample (level 0 is the field)."""
    levels = [heights]
    while min(levels[-1].shape) > 1:
        h = levels[-1]
        nx, ny = (h.shape[0] + 1) // 2, (h.shape[1] + 1) // 2
        pad = np.full((2 * nx, 2 * ny), -np.inf)
        pad[: h.shape[0], : h.shape[1]] = h
        # each block's maximum from its four strided corners (exact, so the same values as
        # a max over the blocks' axes, whose reduction runs one 2-element loop per block)
        levels.append(
            np.maximum(
                np.maximum(pad[0::2, 0::2], pad[1::2, 0::2]),
                np.maximum(pad[0::2, 1::2], pad[1::2, 1::2]),
            )
        )
    return levels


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
        # level k of every terrain (its top level where it has fewer), flat, with offsets
        self._levels: list[tuple[FloatArray, IntArray, IntArray]] = []
        for k in range(int(self.top.max()) + 1):
            grids = [p[min(k, len(p) - 1)] for p in pyramids]
            flat, off = self._flatten(grids)
            self._levels.append((flat, off, np.array([g.shape[1] for g in grids], dtype=np.intp)))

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
        levels = pyramid(terrain.heights)
        for k, (flat, off, _) in enumerate(self._levels):
            g = levels[min(k, len(levels) - 1)]
            flat[off[i] : off[i] + g.size] = g.ravel()
        self.heights[self.offset[i] : self.offset[i] + terrain.heights.size] = (
            terrain.heights.ravel()
        )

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
        e = np.asarray(env, dtype=np.intp)
        xa, ya = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(ya))):
            raise InvalidInputError("height_at: x and y must be finite")
        z = self.bilinear(e, xa, ya)  # env broadcasts: per-terrain parameters stay small
        out: FloatArray = np.where(self.contains(e, xa, ya), z, np.nan)
        return out

    def bilinear(self, env: IntArray, x: FloatArray, y: FloatArray) -> FloatArray:
        """Bilinear interpolation, clamped to each map (callers handle points off it)."""
        return bilinear_flat(
            self.heights,
            self.offset[env],
            self.nx[env],
            self.ny[env],
            self.ox[env],
            self.oy[env],
            self.res[env],
            x,
            y,
        )

    def max_height_in(self, env: Any, lo: FloatArray, hi: FloatArray) -> FloatArray:
        """Upper bound of the height over axis-aligned boxes [lo, hi] (..., 2) [m].

        Read from each terrain's pyramid of 2×2 max-pooled grids: a box is answered at the
        level where it spans at most 2×2 blocks, so the bound is tight to within a block.
        Boxes reaching off the map are clamped to it.
        """
        # one terrain for every box (a scalar env): its parameters as scalars, not gathered
        # per box
        one = np.ndim(env) == 0
        e: Any = int(env) if one else np.broadcast_to(np.asarray(env, dtype=np.intp), lo.shape[:-1])
        res, ox, oy = self.res[e], self.ox[e], self.oy[e]
        nx1, ny1 = self.nx[e] - 1, self.ny[e] - 1
        i0 = np.clip(np.floor((lo[..., 0] - ox) / res).astype(np.intp), 0, nx1)
        j0 = np.clip(np.floor((lo[..., 1] - oy) / res).astype(np.intp), 0, ny1)
        i1 = np.clip(np.ceil((hi[..., 0] - ox) / res).astype(np.intp), 0, nx1)
        j1 = np.clip(np.ceil((hi[..., 1] - oy) / res).astype(np.intp), 0, ny1)
        span = np.maximum(i1 - i0, j1 - j0)
        # the level where the span covers at most two blocks: bit_length(span)
        k = np.zeros(span.shape, dtype=np.intp)
        pos = span > 0
        k[pos] = np.floor(np.log2(span[pos])).astype(np.intp) + 1
        k = np.minimum(k, self.top[e])
        out = np.full(i0.shape, -np.inf)
        for lv in np.unique(k):
            m = k == lv
            flat, off, nyk = self._levels[int(lv)]
            em = e if one else e[m]
            base, stride = off[em], nyk[em]
            a0, a1 = (i0[m] >> lv) * stride, (i1[m] >> lv) * stride
            b0, b1 = j0[m] >> lv, j1[m] >> lv
            out[m] = np.maximum.reduce(
                [
                    flat[base + a0 + b0],
                    flat[base + a1 + b0],
                    flat[base + a0 + b1],
                    flat[base + a1 + b1],
                ]
            )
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
