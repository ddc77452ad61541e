"""Foothold grids (paper §2.1–2.2.1, eq. 10–11): per leg a 10×10 grid of candidate footholds.

Around each foot's nominal foothold lies a square of side L_sg (the leg's reach), aligned with
the body's heading and split into n×n cells. Per cell one candidate point is chosen from the
points that fall inside it: the lowest elevation spread (distance from the cell's median
height, so edge and outlier points lose), then the closest to the cell centre, ties broken by
the seeded generator. Points on cell borders are dropped; cells without a point are invalid.
When a step or a trench is recognized, points near its edges (and inside a trench) are not
candidates: footholds go on the treads and rims, "within the feature point range and the
movable threshold range" as the paper puts it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexplan import _pcg64
from hexplan._jit import helper, kernel, prefetch
from hexplan._pcg64 import next_double
from hexplan._validation import FloatArray, as_float_array, check_numbers, finite, finite_scalar
from hexplan.errors import InvalidInputError
from hexplan.model.geometry import BodyPose
from hexplan.model.hexapod import NOMINAL_BODY_HEIGHT, Hexapod
from hexplan.terrain.batch import TerrainBatch, TerrainRow, terrain_row
from hexplan.terrain.elevation import ElevationMap
from hexplan.terrain.features import TerrainFeature, TerrainKind, along_heading
from hexplan.terrain.lidar import EmptyPointCloudError, PointCloud
from hexplan.terrain.surface import Terrain

__all__ = [
    "FootholdGridBuilder",
    "FootholdGridConfig",
    "FootholdGrids",
    "leg_reach_square",
]


@helper
def _prefetch_square(
    heights: FloatArray, terrain: TerrainRow, cx: float, cy: float, extent: float
) -> None:
    """:func:`~hexplan._jit.prefetch` the heights within ``extent`` [m] of (cx, cy) along
    x and y, one per cache line (eight heights): the grid pass asks for the next square's
    (its half side times |cos| + |sin| of the heading) while it samples this one. (A batch's
    terrains are some 50 MB for 128 robots; a square's heights, read on demand from the L3
    cache, cost the pass some 9 %.)"""
    offset, nx, ny, ox, oy, res, _, _ = terrain
    i0 = int(min(max((cx - extent - ox) / res, 0.0), nx - 1.0))
    i1 = int(min(max((cx + extent - ox) / res + 1.0, 0.0), nx - 1.0))
    j0 = int(min(max((cy - extent - oy) / res, 0.0), ny - 1.0))
    j1 = int(min(max((cy + extent - oy) / res + 1.0, 0.0), ny - 1.0))
    for i in range(i0, i1 + 1):
        row = offset + i * ny
        for j in range(j0, j1 + 8, 8):
            prefetch(heights, row + min(j, j1))


@helper
def _place(
    terrain: TerrainRow,
    cx: float,
    cy: float,
    cos_yaw: float,
    sin_yaw: float,
    rows: FloatArray,
    cols: FloatArray,
    FA: FloatArray,
    FB: FloatArray,
    cell: float,
    half_side: float,
    X: FloatArray,
    Y: FloatArray,
    U: FloatArray,
    V: FloatArray,
    inside: NDArray[np.bool_],
) -> None:
    """The samples of one square, centred at (cx, cy) [m] and turned by the heading, in
    loops the compiler vectorizes: sample q at (rows[q] + FA[q], cols[q] + FB[q]) cells along and
    across the heading, its x and y into X, Y, whether it lies on the terrain's map into
    ``inside``, and its map coordinates, clamped, into U, V: the arithmetic of
    :func:`~hexplan.terrain.batch.bilinear_at` (and ``bilinear_clamped``) in its order."""
    _, nx, ny, ox, oy, res, x_max, y_max = terrain
    u_hi, v_hi = nx - 1.000001, ny - 1.000001
    for q in range(X.shape[0]):
        a = (rows[q] + FA[q]) * cell - half_side
        b = (cols[q] + FB[q]) * cell - half_side
        px = cx + cos_yaw * a - sin_yaw * b
        py = cy + sin_yaw * a + cos_yaw * b
        X[q], Y[q] = px, py
        inside[q] = px >= ox and px <= x_max and py >= oy and py <= y_max
        U[q] = min(max((px - ox) / res, 0.0), u_hi)
        V[q] = min(max((py - oy) / res, 0.0), v_hi)


@helper
def _heights_at(
    heights: FloatArray,
    terrain: TerrainRow,
    U: FloatArray,
    V: FloatArray,
    inside: NDArray[np.bool_],
    corners: FloatArray,
    Z: FloatArray,
) -> None:
    """Each sample's bilinear height from its map coordinates U, V (:func:`_place`) into Z,
    NaN off the map: the four corners' heights read one by one into ``corners`` (4, S), then
    blended in a loop the compiler vectorizes, as ``bilinear_clamped`` blends them."""
    offset, _, ny, _, _, _, _, _ = terrain
    S = Z.shape[0]
    for q in range(S):
        k = offset + math.floor(U[q]) * ny + math.floor(V[q]) if inside[q] else offset
        corners[0, q], corners[1, q] = heights[k], heights[k + ny]
        corners[2, q], corners[3, q] = heights[k + 1], heights[k + ny + 1]
    for q in range(S):
        fu, fv = U[q] - np.floor(U[q]), V[q] - np.floor(V[q])
        h = (
            corners[0, q] * (1 - fu) * (1 - fv)
            + corners[1, q] * fu * (1 - fv)
            + corners[2, q] * (1 - fu) * fv
            + corners[3, q] * fu * fv
        )
        Z[q] = h if inside[q] else math.nan


@helper
def _choose(
    Z: FloatArray,
    FA: FloatArray,
    FB: FloatArray,
    tie: FloatArray,
    k: int,
    quanta: tuple[float, float, float, float],
    med: FloatArray,
    spread: FloatArray,
    key: FloatArray,
    count: NDArray[np.intp],
    choice: NDArray[np.intp],
) -> None:
    """The paper's rule on the k samples of each of nn cells (sample s of cell c at
    s·nn + c of Z (heights, NaN unknown), FA and FB (its fractions along and across) and
    ``tie``): of the samples on the map, the lowest elevation spread (distance from the cell's
    upper median height, in ``spread_quantum`` steps), then the closest to the cell centre (in
    ``distance_quantum`` steps), then the lowest ``tie``, the first of them where all three are
    equal; its s into ``choice`` (nn,), or -1 where no sample is on the map. ``quanta`` holds
    the cell's side, the two quanta and the distance steps per spread step (``span``); the
    samples' known heights are counted into ``count`` (nn,); ``med`` (nn,), ``spread``
    and ``key`` (S,) are scratch.

    The medians of four samples (the default) come from a five-comparator sorting network,
    any other count's from ranks; the keys are numpy's ``floor(|z − med| / spread_quantum)
    · span + floor(hypot(fa − ½, fb − ½) · cell / distance_quantum) + tie`` to the bit, the
    distance's steps from a square root in a product away from a step's edge (hypot costs
    some 20 ns, a square root 1; the two differ by an ulp or so, which moves a step only
    there) and from hypot within 1e-9 of one."""
    cell, spread_quantum, distance_quantum, span = quanta
    nn = choice.shape[0]
    for c in range(nn):
        count[c] = 0
    for s in range(k):
        for c in range(nn):
            count[c] += not math.isnan(Z[s * nn + c])
    if k == 4:  # unknown heights sort last, as inf
        for c in range(nn):
            z0 = Z[c] if not math.isnan(Z[c]) else math.inf
            z1 = Z[nn + c] if not math.isnan(Z[nn + c]) else math.inf
            z2 = Z[2 * nn + c] if not math.isnan(Z[2 * nn + c]) else math.inf
            z3 = Z[3 * nn + c] if not math.isnan(Z[3 * nn + c]) else math.inf
            lo0, hi0 = min(z0, z1), max(z0, z1)
            lo1, hi1 = min(z2, z3), max(z2, z3)
            a, x = min(lo0, lo1), max(lo0, lo1)
            b = min(hi0, hi1)
            b, x = min(b, x), max(b, x)
            rank = count[c] // 2
            med[c] = a if rank == 0 else b if rank == 1 else x
    else:  # the value the sorted samples hold at index count // 2: the one with at most
        for c in range(nn):  # that many below it and more up to it
            for s in range(k):
                z = Z[s * nn + c]
                key[s] = z if not math.isnan(z) else math.inf  # scratch
            rank, med[c] = count[c] // 2, math.inf
            for s in range(k):
                below = upto = 0
                for t in range(k):
                    below += key[t] < key[s]
                    upto += key[t] <= key[s]
                if below <= rank < upto:
                    med[c] = key[s]
    S = nn * k
    for s in range(k):  # the spreads' steps, and the distances in steps before the floor
        for c in range(nn):
            q = s * nn + c
            spread[q] = np.floor(abs(Z[q] - med[c]) / spread_quantum) * span
            fa, fb = FA[q] - 0.5, FB[q] - 0.5
            key[q] = math.sqrt(fa * fa + fb * fb) * cell * (1.0 / distance_quantum)
    for q in range(S):
        d = key[q]
        steps = np.floor(d)
        if min(d - steps, steps + 1.0 - d) < 1e-9 * (1.0 + d):
            steps = np.floor(math.hypot(FA[q] - 0.5, FB[q] - 0.5) * cell / distance_quantum)
        known = not math.isnan(Z[q])
        key[q] = spread[q] + steps + tie[q] if known else math.inf
    for c in range(nn):
        choice[c] = 0 if count[c] > 0 else -1
        med[c] = key[c]  # the lowest key so far
    for s in range(1, k):
        for c in range(nn):
            better = key[s * nn + c] < med[c]
            choice[c] = s if better else choice[c]
            med[c] = key[s * nn + c] if better else med[c]


@kernel
def _grid_cells(
    heights: FloatArray,
    params: FloatArray,
    env: NDArray[np.intp],
    centers: FloatArray,
    cos_yaw: FloatArray,
    sin_yaw: FloatArray,
    frac: FloatArray,
    tie: FloatArray,
    draws: NDArray[np.uint64],
    border: float,
    k: int,
    cell: float,
    half_side: float,
    spread_quantum: float,
    distance_quantum: float,
    span: float,
    points: FloatArray,
    M: FloatArray,
    valid: NDArray[np.bool_],
) -> int:
    """Every cell of N bodies' squares sampled at ``frac`` (N, 6, n, n, k, 2) on the
    terrains (``params``: :attr:`TerrainBatch.params`; body b on terrain ``env[b]``), its samples
    into ``points`` (N, 6, n, n, k, 3) (x, y [m] and the height, NaN off the map) and its
    candidate (:func:`_choose`, with the tie-breakers ``tie`` (N, 6, n, n, k)) into M
    (N, 6, 3, n, n) and valid (N, 6, n, n), zero where a cell has no point on the map. An
    empty ``points`` or M is not written (nor is ``tie`` read without M). Returns how many
    samples lie on the map.

    Where ``draws`` is not empty, the fractions and tie-breakers are drawn here instead of
    read (``frac`` and ``tie`` are then not read): ``draws`` holds the words of numpy's PCG64
    (:mod:`hexplan._pcg64`) at the fractions' first draw (state high, low, increment high,
    low) and at the tie-breakers' (state high, low), and gets both end states back. The
    numbers are those :meth:`FootholdGridBuilder._fractions` and ``rng.random`` give, in the
    same order: the fractions ``border + u·((1 − border) − border)`` (N, 6, n, n, k, 2),
    then the tie-breakers (N, 6, n, n, k). ``k`` is the samples per cell.

    A square's samples go through in passes over arrays (:func:`_place`,
    :func:`_heights_at`, :func:`_choose`), sample s of cell c at s·n² + c, so that the
    compiler vectorizes the arithmetic: half the time of a pass cell by cell."""
    N, L, n = centers.shape[0], centers.shape[1], M.shape[-1] if M.size else points.shape[2]
    keep, pick, drawn = points.size > 0, M.size > 0, draws.size > 0
    nn = n * n
    S = nn * k
    rows, cols = np.empty(S), np.empty(S)  # each sample's cell, along and across
    for s in range(k):
        for c in range(nn):
            rows[s * nn + c], cols[s * nn + c] = c // n, c % n
    FA, FB, TC = np.empty(S), np.empty(S), np.zeros(S)
    X, Y, Z, U, V = np.empty(S), np.empty(S), np.empty(S), np.empty(S), np.empty(S)
    inside = np.empty(S, dtype=np.bool_)
    corners, med, spread, key = np.empty((4, S)), np.empty(nn), np.empty(S), np.empty(S)
    count, choice = np.empty(nn, dtype=np.intp), np.empty(nn, dtype=np.intp)
    words = draws if drawn else np.zeros(6, dtype=np.uint64)
    a_hi, a_lo, inc_hi, inc_lo = words[0], words[1], words[2], words[3]
    b_hi, b_lo = words[4], words[5]
    width = (1.0 - border) - border
    quanta = (cell, spread_quantum, distance_quantum, span)
    known = 0
    for b in range(N):
        terrain = terrain_row(params, env[b])
        for leg in range(L):
            nb, nl = (b, leg + 1) if leg + 1 < L else (b + 1, 0)  # the next square
            if nb < N:
                extent = half_side * (abs(cos_yaw[nb]) + abs(sin_yaw[nb]))
                _prefetch_square(
                    heights, terrain_row(params, env[nb]), centers[nb, nl, 0],
                    centers[nb, nl, 1], extent,
                )  # fmt: skip
            if drawn and pick:  # the draws in the cells' order, both sequences side by side
                for c in range(nn):
                    for s in range(k):
                        u, a_hi, a_lo = next_double(a_hi, a_lo, inc_hi, inc_lo)
                        FA[s * nn + c] = u * width + border
                        u, a_hi, a_lo = next_double(a_hi, a_lo, inc_hi, inc_lo)
                        FB[s * nn + c] = u * width + border
                        TC[s * nn + c], b_hi, b_lo = next_double(b_hi, b_lo, inc_hi, inc_lo)
            elif drawn:  # (the same without the tie-breakers: one loop with a test costs 3 %)
                for c in range(nn):
                    for s in range(k):
                        u, a_hi, a_lo = next_double(a_hi, a_lo, inc_hi, inc_lo)
                        FA[s * nn + c] = u * width + border
                        u, a_hi, a_lo = next_double(a_hi, a_lo, inc_hi, inc_lo)
                        FB[s * nn + c] = u * width + border
            else:
                for c in range(nn):
                    i, j = c // n, c % n
                    for s in range(k):
                        FA[s * nn + c] = frac[b, leg, i, j, s, 0]
                        FB[s * nn + c] = frac[b, leg, i, j, s, 1]
                        TC[s * nn + c] = tie[b, leg, i, j, s] if pick else 0.0
            _place(
                terrain, centers[b, leg, 0], centers[b, leg, 1], cos_yaw[b], sin_yaw[b],
                rows, cols, FA, FB, cell, half_side, X, Y, U, V, inside,
            )  # fmt: skip
            _heights_at(heights, terrain, U, V, inside, corners, Z)
            for q in range(S):
                known += not math.isnan(Z[q])
            if keep:
                for c in range(nn):
                    i, j = c // n, c % n
                    for s in range(k):
                        q = s * nn + c
                        points[b, leg, i, j, s, 0] = X[q]
                        points[b, leg, i, j, s, 1] = Y[q]
                        points[b, leg, i, j, s, 2] = Z[q]
            if not pick:
                continue
            _choose(Z, FA, FB, TC, k, quanta, med, spread, key, count, choice)
            for c in range(nn):
                i, j = c // n, c % n
                q = choice[c] * nn + c
                ok = choice[c] >= 0
                valid[b, leg, i, j] = ok
                M[b, leg, 0, i, j] = X[q] if ok else 0.0
                M[b, leg, 1, i, j] = Y[q] if ok else 0.0
                M[b, leg, 2, i, j] = Z[q] if ok else 0.0
    if drawn:
        draws[0], draws[1], draws[4], draws[5] = a_hi, a_lo, b_hi, b_lo
    return known


@kernel
def _cloud_candidates(
    P: FloatArray,
    allowed: NDArray[np.bool_],
    centers: FloatArray,
    cy: float,
    sy: float,
    cell: float,
    n: int,
    border: float,
    reach: float,
    out: FloatArray,
) -> int:
    """The points of a cloud P (N, 3) [m] that fall inside a cell of a leg's square, away
    from its border, in numpy's order (leg by leg, the points in order): each as a row of
    ``out`` (6N, 5) (leg, point index, cell id, the cell fractions along and across the
    heading); returns how many. Only the points within ``reach`` of the squares' centres'
    box count, and (where ``allowed`` is not empty) those it allows. The arithmetic is
    :meth:`FootholdGridBuilder._select`'s numpy lines, in their order."""
    lo0, lo1 = centers[0, 0], centers[0, 1]
    hi0, hi1 = lo0, lo1
    for leg in range(1, 6):
        lo0, hi0 = min(lo0, centers[leg, 0]), max(hi0, centers[leg, 0])
        lo1, hi1 = min(lo1, centers[leg, 1]), max(hi1, centers[leg, 1])
    lo0, lo1, hi0, hi1 = lo0 - reach, lo1 - reach, hi0 + reach, hi1 + reach
    half = n / 2
    k = 0
    for leg in range(6):
        for p in range(P.shape[0]):
            x, y = P[p, 0], P[p, 1]
            if not (x >= lo0 and y >= lo1 and x <= hi0 and y <= hi1):
                continue
            if allowed.size and not allowed[p]:
                continue
            d0, d1 = x - centers[leg, 0], y - centers[leg, 1]
            a = (cy * d0 + sy * d1) / cell + half
            b = (-sy * d0 + cy * d1) / cell + half
            ia, ib = math.floor(a), math.floor(b)
            fa, fb = a - ia, b - ib
            if not (ia >= 0 and ia < n and ib >= 0 and ib < n):
                continue
            if not (fa > border and fa < 1 - border and fb > border and fb < 1 - border):
                continue
            out[k, 0], out[k, 1] = leg, p
            out[k, 2] = (leg * n + ia) * n + ib
            out[k, 3], out[k, 4] = fa, fb
            k += 1
    return k


@kernel
def _cloud_pick(
    P: FloatArray,
    cand: FloatArray,
    tie: FloatArray,
    cell: float,
    spread_quantum: float,
    distance_quantum: float,
    M: FloatArray,
    valid: NDArray[np.bool_],
) -> None:
    """Each cell's candidate among ``cand`` (K, 5) (:func:`_cloud_candidates`' rows) into M
    (6, 3, n, n) and valid (6, n, n): the paper's rule as :meth:`FootholdGridBuilder._select`
    sorts it, the lowest (elevation spread from the cell's upper median height in
    ``spread_quantum`` steps, distance from the cell centre in ``distance_quantum`` steps,
    ``tie``), the first in order where all three are equal."""
    n = M.shape[-1]
    cells = 6 * n * n
    K = cand.shape[0]
    count = np.zeros(cells + 1, dtype=np.intp)
    for k in range(K):
        count[int(cand[k, 2]) + 1] += 1
    for c in range(cells):
        count[c + 1] += count[c]
    order = np.empty(K, dtype=np.intp)  # the candidates by cell, each cell's in order
    fill = count[:-1].copy()
    for k in range(K):
        c = int(cand[k, 2])
        order[fill[c]] = k
        fill[c] += 1
    for c in range(cells):
        s0, s1 = count[c], count[c + 1]
        if s1 == s0:
            continue
        rank, med = (s1 - s0) // 2, 0.0  # the value the sorted heights hold at that rank
        for s in range(s0, s1):
            zs = P[int(cand[order[s], 1]), 2]
            below = upto = 0
            for r in range(s0, s1):
                zr = P[int(cand[order[r], 1]), 2]
                below += zr < zs
                upto += zr <= zs
            if below <= rank and rank < upto:
                med = zs
        best, bs, bd, bt = -1, 0.0, 0.0, 0.0
        for s in range(s0, s1):
            k = order[s]
            spread = math.floor(abs(P[int(cand[k, 1]), 2] - med) / spread_quantum)
            dist = math.floor(
                math.hypot(cand[k, 3] - 0.5, cand[k, 4] - 0.5) * cell / distance_quantum
            )
            if (
                best < 0
                or spread < bs
                or (spread == bs and (dist < bd or (dist == bd and tie[k] < bt)))
            ):
                best, bs, bd, bt = k, spread, dist, tie[k]
        leg, rest = divmod(c, n * n)
        i, j = divmod(rest, n)
        p = int(cand[best, 1])
        M[leg, 0, i, j], M[leg, 1, i, j], M[leg, 2, i, j] = P[p, 0], P[p, 1], P[p, 2]
        valid[leg, i, j] = True


@kernel
def _centers(
    position: FloatArray, cy: FloatArray, sy: FloatArray, nb: FloatArray, out: FloatArray
) -> None:
    """:meth:`FootholdGridBuilder.centers_batch` of positions (N, 3) and headings' cosines
    and sines (N,), the nominal feet in the body ``nb`` (6, 3), into out (N, 6, 3)
    (:func:`_centers_numpy`'s sums in its order)."""
    for b in range(position.shape[0]):
        for leg in range(6):
            out[b, leg, 0] = position[b, 0] + cy[b] * nb[leg, 0] - sy[b] * nb[leg, 1]
            out[b, leg, 1] = position[b, 1] + sy[b] * nb[leg, 0] + cy[b] * nb[leg, 1]
            out[b, leg, 2] = position[b, 2] + nb[leg, 2]


def _centers_numpy(position: FloatArray, yaw: FloatArray, nb: FloatArray) -> FloatArray:
    """:func:`_centers` in numpy (the tests hold the kernel to it)."""
    cy, sy = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    out = np.empty((len(yaw), 6, 3))
    out[..., 0] = position[:, None, 0] + cy * nb[:, 0] - sy * nb[:, 1]
    out[..., 1] = position[:, None, 1] + sy * nb[:, 0] + cy * nb[:, 1]
    out[..., 2] = position[:, None, 2] + nb[:, 2]
    return out


@dataclass(frozen=True, slots=True, eq=False)
class FootholdGrids:
    """The candidate footholds of all six legs.

    Attributes:
        M: (6, 3, n, n) X, Y, Z of each cell's candidate in the world frame [m] (eq. 11);
            zero where the cell is invalid.
        valid: (6, n, n) whether the cell has a candidate.
        centers: (6, 3) grid centres (nominal footholds) in the world frame [m].
        yaw: Heading the grids are aligned with [rad].
        side: L_sg, the side of each square [m].
    """

    M: FloatArray
    valid: NDArray[np.bool_]
    centers: FloatArray
    yaw: float
    side: float

    @property
    def cells(self) -> int:
        return int(self.M.shape[-1])

    def E(self, leg: int) -> FloatArray:
        """(3, n, n) the X, Y, Z matrices of one leg (eq. 10)."""
        E: FloatArray = self.M[leg]
        return E

    def cell_center(self, leg: int, i: int, j: int) -> FloatArray:
        """(2,) world x, y of a cell's centre [m]; i runs along the heading, j to the left."""
        n = self.cells
        c = self.side / n
        a, b = (i + 0.5) * c - self.side / 2, (j + 0.5) * c - self.side / 2
        cy, sy = math.cos(self.yaw), math.sin(self.yaw)
        xy: FloatArray = self.centers[leg, :2] + np.array([cy * a - sy * b, sy * a + cy * b])
        return xy

    def candidate(self, leg: int, i: int, j: int) -> FloatArray:
        """(3,) the candidate foothold of a cell [m]; raises if the cell is invalid."""
        if not self.valid[leg, i, j]:
            raise InvalidInputError(f"foothold cell ({leg}, {i}, {j}) has no candidate point")
        return self.M[leg, :, i, j].copy()

    def relative_to(self, body: BodyPose) -> FloatArray:
        """(6, 3, n, n) candidates in the body frame, zero where invalid: the network input."""
        p = np.moveaxis(self.M, 1, -1)  # (6, n, n, 3)
        rel = body.points_to_body(p)
        rel[~self.valid] = 0.0
        out: FloatArray = np.moveaxis(rel, -1, 1)
        return out


def leg_reach_square(
    robot: Hexapod, height: float = NOMINAL_BODY_HEIGHT, lattice: int = 11
) -> float:
    """L_sg: the side of the largest square, centred on every leg's nominal foothold on flat
    ground ``height`` below the body, whose lattice points all lie within reach [m]."""
    feet = robot.neutral_feet_in_body(height)
    lo, hi = 0.0, 0.6
    g = np.linspace(-0.5, 0.5, lattice)
    A, B = np.meshgrid(g, g, indexing="ij")
    for _ in range(30):
        side = 0.5 * (lo + hi)
        pts = np.broadcast_to(feet, (lattice * lattice, 6, 3)).copy()
        # square axes: the body's x and y (the grids are aligned with the heading)
        pts[:, :, 0] += (A.ravel() * side)[:, None]
        pts[:, :, 1] += (B.ravel() * side)[:, None]
        ok = robot.inverse_kinematics_batch(pts).all_reachable
        lo, hi = (side, hi) if ok else (lo, side)
    return lo


@dataclass(frozen=True, slots=True)
class FootholdGridConfig:
    """Grid parameters (lengths [m]).

    Attributes:
        cells: n, cells per side (the paper: 10).
        side: L_sg; None means :func:`leg_reach_square` of the robot.
        border: Points closer than this fraction of a cell to a cell border are dropped.
        spread_quantum: Elevation spreads closer than this count as equal [m].
        distance_quantum: Distances to the centre closer than this count as equal [m].
        edge_margin: With a step or trench recognized, no candidate this close to an edge [m].
        samples_per_cell: Points drawn per cell by :meth:`FootholdGridBuilder.from_terrain`.
    """

    cells: int = 10
    side: float | None = None
    border: float = 0.05
    spread_quantum: float = 0.002
    distance_quantum: float = 0.001
    edge_margin: float = 0.03
    samples_per_cell: int = 4

    def __post_init__(self) -> None:
        check_numbers(
            self,
            counts=("cells", "samples_per_cell"),
            positive=("spread_quantum", "distance_quantum"),
            nonneg=("border", "edge_margin"),
        )
        if self.side is not None:
            finite_scalar("FootholdGridConfig.side", self.side, positive=True)


def _generator(rng: np.random.Generator | int) -> np.random.Generator:
    """``rng`` itself, or a generator seeded with it (a non-negative int); anything else
    raises (a legacy ``RandomState`` or None too: the draws must be reproducible)."""
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, int | np.integer) and not isinstance(rng, bool) and rng >= 0:
        return np.random.default_rng(int(rng))
    raise InvalidInputError(
        "rng must be a numpy.random.Generator or a seed (a non-negative int), "
        f"got {type(rng).__name__}"
    )


class FootholdGridBuilder:
    """Builds :class:`FootholdGrids` for a robot from points, clouds or a terrain.

    Each way takes ``rng``, the numpy ``Generator`` its random draws come from (the samples
    per cell and the tie-breakers), or an int seed for a fresh one.
    """

    def __init__(
        self,
        robot: Hexapod,
        config: FootholdGridConfig | None = None,
        *,
        height: float = NOMINAL_BODY_HEIGHT,
    ) -> None:
        self.config = config or FootholdGridConfig()  # (its own checks: cells >= 1, ...)
        self.side = float(self.config.side) if self.config.side else leg_reach_square(robot, height)
        self.nominal_in_body = robot.neutral_feet_in_body(height)

    def centers(self, body: BodyPose) -> FloatArray:
        """(6, 3) nominal footholds in the world for a body pose (heading-aligned, level)."""
        c: FloatArray = self.centers_batch(body.position[None], np.array([body.rpy[2]]))[0]
        return c

    def build(
        self,
        points: PointCloud | Any,
        body: BodyPose,
        rng: np.random.Generator | int,
        *,
        feature: TerrainFeature | None = None,
        feature_body: BodyPose | None = None,
    ) -> FootholdGrids:
        """Grids around ``body`` from a PointCloud (body frame) or (N, 3) world points [m].

        ``feature`` (recognized at ``feature_body``, default ``body``) turns on the
        terrain-aware priority for steps and trenches.
        """
        if isinstance(points, PointCloud):
            points.require_points("FootholdGridBuilder.build")
            world = points.to_world(body)
        else:
            world = as_float_array("points", points, (None, 3))
            if len(world) == 0:
                raise EmptyPointCloudError("FootholdGridBuilder.build needs at least one point")
        return self._select(world, body, _generator(rng), feature, feature_body or body)

    def from_terrain(
        self,
        terrain: Terrain,
        body: BodyPose,
        rng: np.random.Generator | int,
        *,
        feature: TerrainFeature | None = None,
        feature_body: BodyPose | None = None,
    ) -> FootholdGrids:
        """Grids from the true terrain: ``samples_per_cell`` random points per cell (the
        quasi-static simulator's perfect perception); points off the map are unknown."""
        rng = _generator(rng)
        if feature is None:
            yaw = float(body.rpy[2])
            M, valid, centers = self.from_terrains(
                terrain.batch(), body.position[None], np.array([yaw]), rng
            )
            return FootholdGrids(M[0], valid[0], centers[0], yaw, self.side)
        pts = self._points(
            terrain.batch(),
            body.position[None],
            np.array([body.rpy[2]]),
            self._fractions(1, rng),
            np.zeros(1, dtype=np.intp),
        ).reshape(-1, 3)
        pts = pts[np.isfinite(pts[:, 2])]
        if len(pts) == 0:
            raise EmptyPointCloudError("the foothold squares lie entirely off the terrain map")
        return self._select(pts, body, rng, feature, feature_body or body)

    def from_terrains(
        self,
        terrains: TerrainBatch,
        position: FloatArray,
        yaw: FloatArray,
        rng: np.random.Generator | int,
        env: NDArray[np.intp] | None = None,
    ) -> tuple[FloatArray, NDArray[np.bool_], FloatArray]:
        """:meth:`from_terrain` for N bodies at once: positions (N, 3) [m] and headings (N,)
        [rad], body i on terrain ``env[i]`` (default i) → (M (N, 6, 3, n, n), valid
        (N, 6, n, n), centres (N, 6, 3)). A body whose squares lie entirely off its map gets no
        valid cell.

        The random numbers are those of drawing every body's sample fractions first, then
        every tie-breaker, from ``rng``; one compiled pass samples each cell and picks its
        candidate (:func:`_grid_cells`). With numpy's default bit generator (PCG64) the pass
        draws them itself, holding the generator's lock, and leaves the generator where
        those draws would (:mod:`hexplan._pcg64`); any other is drawn with numpy first.
        """
        rng = _generator(rng)
        N = len(yaw)
        if not (finite(position) and finite(yaw)):
            raise InvalidInputError("foothold grids need finite body positions and headings")
        e = np.arange(N) if env is None else terrains.check_env(env)
        if e.shape != (N,):
            raise InvalidInputError(f"{N} bodies but env has shape {e.shape}")
        cfg = self.config
        n, k = cfg.cells, cfg.samples_per_cell
        c = self.side / n
        M, valid = np.empty((N, 6, 3, n, n)), np.empty((N, 6, n, n), dtype=bool)
        centers = self.centers_batch(position, yaw)
        span = float(np.floor(0.71 * c / cfg.distance_quantum) + 1)  # distance steps per spread
        # numpy's PCG64 is drawn inside the pass (the same numbers, without the 7 MB of
        # arrays 128 bodies' draws fill); any other bit generator fills them here. The
        # generator's lock is held throughout, as numpy holds it while it draws (reentrant)
        with rng.bit_generator.lock:
            start = _pcg64.words(rng)
            if start is None:
                frac = self._fractions(N, rng)
                tie = rng.random(frac.shape[:-1])
                draws = np.empty(0, dtype=np.uint64)
            else:
                frac, tie = np.empty((0, 0, 0, 0, 0, 2)), np.empty((0, 0, 0, 0, 0))
                b_hi, b_lo = _pcg64.advanced(start, N * 6 * n * n * k * 2)  # past the fractions
                draws = np.array([*start.tolist(), b_hi, b_lo], dtype=np.uint64)
            known = _grid_cells(
                terrains.heights, terrains.params, e, centers, np.cos(yaw), np.sin(yaw),
                frac, tie, draws, cfg.border, k, c, self.side / 2, cfg.spread_quantum,
                cfg.distance_quantum, span, np.empty((0, 0, 0, 0, 0, 3)), M, valid,
            )  # fmt: skip
            if start is not None:  # where the tie-breakers' draws ended
                _pcg64.restore(rng, draws[4], draws[5])
        if N == 1 and known == 0:
            raise EmptyPointCloudError("the foothold squares lie entirely off the terrain map")
        return M, valid, centers

    def centers_batch(self, position: FloatArray, yaw: FloatArray) -> FloatArray:
        """(N, 6, 3) nominal footholds for N bodies (heading-aligned, level)."""
        out = np.empty((len(yaw), 6, 3))
        _centers(
            np.ascontiguousarray(position, dtype=float), np.cos(yaw), np.sin(yaw),
            self.nominal_in_body, out,
        )  # fmt: skip
        return out

    def _fractions(self, N: int, rng: np.random.Generator) -> FloatArray:
        """Where ``samples_per_cell`` random points fall within every cell of N bodies'
        squares: (N, 6, n, n, k, 2) fractions along and across the heading, off the borders."""
        n, k, b = self.config.cells, self.config.samples_per_cell, self.config.border
        # rng.uniform(b, 1 - b, size)'s draws and arithmetic (b + (1 − b − b)·u), in place:
        # the same numbers, in half its time
        frac: FloatArray = rng.random((N, 6, n, n, k, 2))
        frac *= (1 - b) - b
        frac += b
        return frac

    def _points(
        self,
        terrains: TerrainBatch,
        position: FloatArray,
        yaw: FloatArray,
        frac: FloatArray,
        env: NDArray[np.intp],
    ) -> FloatArray:
        """The points at ``frac`` (:meth:`_fractions`) in every cell of the squares
        (N, 6, n, n, k, 3): x, y [m] and the height, NaN off the map."""
        points = np.empty((*frac.shape[:-1], 3))
        _grid_cells(
            terrains.heights, terrains.params, env, self.centers_batch(position, yaw),
            np.cos(yaw), np.sin(yaw), frac, np.empty((0, 0, 0, 0, 0)), np.empty(0, dtype=np.uint64),
            0.0, frac.shape[-2], self.side / self.config.cells, self.side / 2, 0.0, 0.0, 0.0, points,
            np.empty((0, 0, 0, 0, 0)), np.empty((0, 0, 0, 0), dtype=bool),
        )  # fmt: skip
        return points

    def from_elevation_map(
        self,
        emap: ElevationMap,
        body: BodyPose,
        rng: np.random.Generator | int,
        *,
        feature: TerrainFeature | None = None,
        feature_body: BodyPose | None = None,
    ) -> FootholdGrids:
        """Grids from accumulated scans: every known map cell is one point (its centre and
        mean height). A single scan looks ahead, not under the feet; the map remembers. Use a
        map resolution of at most half a grid cell, and a lidar whose horizontal field of view
        reaches the outer legs' squares (about ±0.26 m to the sides for the default robot)."""
        rng = _generator(rng)
        xs, ys = emap.cell_centers()
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        known = emap.known
        if not known.any():
            raise EmptyPointCloudError("the elevation map has no measured cell yet")
        pts = np.stack((X[known], Y[known], emap.heights[known]), axis=1)
        return self._select(pts, body, rng, feature, feature_body or body)

    # ------------------------------------------------------------------ selection
    def _select(
        self,
        P: FloatArray,
        body: BodyPose,
        rng: np.random.Generator,
        feature: TerrainFeature | None,
        feature_body: BodyPose,
    ) -> FootholdGrids:
        cfg = self.config
        n = cfg.cells
        cell = self.side / n
        centers = self.centers(body)
        yaw = float(body.rpy[2])
        cy, sy = math.cos(yaw), math.sin(yaw)
        # only points near some square matter (its circumscribed circle), and, with a step
        # or trench recognized, those the terrain-aware priority allows
        reach = self.side * 0.7072
        P = np.ascontiguousarray(P, dtype=float)
        allowed = np.zeros(0, dtype=bool)
        if feature is not None:  # the priority reads the near points, as they always were
            box_lo = centers[:, :2].min(axis=0) - reach
            box_hi = centers[:, :2].max(axis=0) + reach
            near = np.all((P[:, :2] >= box_lo) & (P[:, :2] <= box_hi), axis=1)
            allowed = np.zeros(len(P), dtype=bool)
            allowed[near] = self._allowed(P[near], feature, feature_body)
        cand = np.empty((6 * len(P), 5))
        K = _cloud_candidates(P, allowed, centers, cy, sy, cell, n, cfg.border, reach, cand)
        M = np.zeros((6, 3, n, n))
        valid = np.zeros((6, n, n), dtype=bool)
        if K == 0:
            return FootholdGrids(M, valid, centers, yaw, self.side)
        tie = rng.random(K)
        _cloud_pick(P, cand[:K], tie, cell, cfg.spread_quantum, cfg.distance_quantum, M, valid)
        return FootholdGrids(M, valid, centers, yaw, self.side)

    def _allowed(self, P: FloatArray, feature: TerrainFeature, at: BodyPose) -> NDArray[np.bool_]:
        """Points allowed as candidates under the terrain-aware priority."""
        yaw = float(at.rpy[2])
        head = np.array([math.cos(yaw), math.sin(yaw)])
        u = along_heading(P, at.position, head)
        m = self.config.edge_margin
        if feature.kind in (TerrainKind.STEP_UP, TerrainKind.STEP_DOWN):
            e = feature.distance
            return np.asarray(np.abs(u - e) > m)
        if feature.kind is TerrainKind.TRENCH:
            A, B = feature.distance, feature.distance + feature.width
            return np.asarray((u < A - m) | (u > B + m))
        return np.ones(len(P), dtype=bool)
