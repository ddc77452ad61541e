"""Terrain recognition from consecutive lidar scans (paper §2.1, eq. 1–5): slope, step, trench.

The scans' points near the body's centre line are put in the world frame and read as a
profile z(u) along the heading, u measured from the body. The ground right ahead gives the
reference line; the first lasting departure from it is the feature:

* a hole in the data (the lidar's shadow behind an edge) that ends back at the reference
  level (or level with the near rim, at a slope's top) is a **trench**: A is the near rim
  (last ground point before the shadow, eq. 3), B the far rim (first point after it),
  width B − A;
* a shadow that ends lower is a **step down**, height from the level beyond A to the
  reference line at A;
* a rise within ``riser_length`` is a **step up**: its height is the mean height of the points
  on the upper level above the ground (eq. 1 ``H = Z + h_lidar``, averaged over scans, eq. 2;
  a level top past a slope is measured from the reference line at the riser);
* a gradual rise or fall is a **slope**: adjacent sample triples j, k, l that pass the
  planarity test ``|ΔZ1 − ΔZ2| < planarity`` (eq. 4) give the angle as the mean of the two
  segment slopes (eq. 5, with the printed denominators read as ``x_k − x_l`` and ``x_j − x_k``).

Whether the robot can traverse it is judged from the robot model: the highest step its legs
reach, the widest gap one swing can cross, and the configured maximum slope.

Each stage runs as a compiled pass (:mod:`hexplan._jit`) that computes what its numpy
reading computes, to the bit, and keeps that reading beside it (``_..._numpy``) for the
cases the pass hands back: a scan taken in (:func:`_ingest_pass`), the scans pooled and
ordered (:func:`_pool_pass`), the profile (:func:`_profile_pass`), the shadow vote, the
drop, the rise and the slope angle (:func:`_shadow_pass`, :func:`_drop_pass`,
:func:`_rise_pass`, :func:`_slope_angle_pass`). The tests hold every pass to its reading, so
a change to the method goes into both.
"""

from __future__ import annotations

import functools
import math
from collections import deque
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexplan._jit import fma, helper, kernel
from hexplan._lstsq import EPS, gelsd, gelsd_address, line_fit, line_fit_into, lstsq
from hexplan._validation import FloatArray, check_numbers
from hexplan.errors import InvalidInputError
from hexplan.model.geometry import BodyPose
from hexplan.model.hexapod import NOMINAL_BODY_HEIGHT, Hexapod
from hexplan.terrain.lidar import Lidar, PointCloud
from hexplan.terrain.surface import Terrain

__all__ = [
    "FeatureConfig",
    "RobotTerrainLimits",
    "TerrainFeature",
    "TerrainFeatureExtractor",
    "TerrainKind",
    "walk_and_recognize",
]


def _median(values: Any) -> float:
    """``float(np.median(values))`` of a small 1-D array, bit for bit (the two middle values'
    mean for an even count, as numpy computes it), without numpy's overhead: the recognizer
    takes several medians a scan, of a few points and of a few thousand (the refinement's
    starting plane), and ``np.median`` costs ~30 µs each. NaN where any value is NaN, or none
    is given (numpy's answers)."""
    return _sorted_median(np.asarray(values, dtype=float).ravel())


@helper
def _stable_kth(v: FloatArray, part: FloatArray, k: int) -> float:
    """The k-th value of v (no NaN) in a stable sort, as Python's ``sorted`` orders it: the
    k-th smallest (``part``, v partitioned at k), and where that is a zero, the zero of the
    sign that stands k-th when the zeros keep their order (0.0 == -0.0 in a sort)."""
    x: float = part[k]
    if x != 0.0:
        return x  # (equal non-zero floats are the same bits)
    rank = k
    for y in v:
        rank -= y < 0.0
    for i in range(v.shape[0]):
        if v[i] == 0.0:
            if rank == 0:
                zero: float = v[i]
                return zero
            rank -= 1
    return x


@kernel
def _sorted_median(v: FloatArray) -> float:
    """:func:`_median` of a 1-D float array, from selections rather than a sort (O(n))."""
    n = v.shape[0]
    if n == 0:
        return math.nan
    for x in v:
        if math.isnan(x):
            return math.nan
    m = n // 2
    part = np.partition(v, m)
    if n % 2:
        return _stable_kth(v, part, m)
    low = np.partition(v, m - 1) if n > 1 else part
    return (_stable_kth(v, low, m - 1) + _stable_kth(v, part, m)) / 2


@kernel
def _gauss_newton_system(
    Uo: FloatArray,
    Zo: FloatArray,
    r: FloatArray,
    du: FloatArray,
    dz: FloatArray,
    a: float,
    m: float,
    J: FloatArray,
    minus_e: FloatArray,
) -> None:
    """One Gauss–Newton step's system for the plane z = a + m·u along the rays (origins Uo,
    Zo, directions du, dz, measured ranges r (n,)): the Jacobian of r − t into J (n, 2) and
    −(r − t) into ``minus_e`` (n,), t being each ray's range to the plane. In numpy's order,
    element by element: ``den = dz − m·du``, ``t = (a + m·Uo − Zo) / den``, ``J = (−1 / den,
    −(Uo·den + (a + m·Uo − Zo)·du) / den²)`` (``den**2`` is numpy's square, den·den)."""
    for i in range(r.shape[0]):
        den = dz[i] - m * du[i]
        h = a + m * Uo[i] - Zo[i]
        minus_e[i] = -(r[i] - h / den)
        J[i, 0] = -1.0 / den  # d(r - t)/da
        J[i, 1] = -(Uo[i] * den + h * du[i]) / (den * den)


@kernel
def _gauss_newton(
    address: int,
    Uo: FloatArray,
    Zo: FloatArray,
    r: FloatArray,
    du: FloatArray,
    dz: FloatArray,
    a: float,
    m: float,
    out: FloatArray,
) -> bool:
    """:meth:`TerrainFeatureExtractor._refine_along_rays`' Gauss–Newton loop in one pass:
    each step's system (:func:`_gauss_newton_system`) solved by numpy's own LAPACK
    (:func:`~hexplan._lstsq.gelsd` at ``address``, as ``lstsq(J, minus_e)`` solves it), the
    plane (a, m) into ``out``. False where a solve reports an error or is not finite: the
    loop in Python then takes numpy's path there."""
    n = r.shape[0]
    J, minus_e, step = np.empty((n, 2)), np.empty(n), np.empty(2)
    rcond = EPS * max(n, 2)  # lstsq's default, eps · max(m, n)
    for _ in range(10):
        _gauss_newton_system(Uo, Zo, r, du, dz, a, m, J, minus_e)
        if gelsd(address, J, minus_e, rcond, step) < 0:
            return False
        if not (math.isfinite(step[0]) and math.isfinite(step[1])):
            return False
        a += step[0]
        m += step[1]
        if abs(step[1]) < 1e-9:
            break
    out[0], out[1] = a, m
    return True


@helper
def _pairwise_block(a: FloatArray, lo: int, n: int) -> float:
    """numpy's pairwise sum of ``a[lo:lo + n]`` for n ≤ 128 (one block of its
    ``pairwise_sum``): a plain sum from zero below eight values, else eight running sums,
    added pairwise, then the rest in order."""
    res: float = 0.0
    if n < 8:
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - n % 8:
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@helper
def _pairwise_half(n: int) -> int:
    """Where numpy's pairwise sum splits n > 128 values: half, down to a multiple of 8."""
    n2 = n // 2
    return n2 - n2 % 8


@helper
def _pairwise_sum(a: FloatArray) -> float:
    """numpy's pairwise sum of a 1-D float64 array (``pairwise_sum`` in its loops, which
    ``np.add.reduce`` of a contiguous float64 array calls): blocks of at most 128
    (:func:`_pairwise_block`), and above that the sum of the two halves' sums. The halves'
    tree is walked depth first on a stack of its own: numba's cached kernels cannot
    recurse."""
    n = a.shape[0]
    if n <= 128:
        return _pairwise_block(a, 0, n)
    los, ns = np.empty(64, dtype=np.intp), np.empty(64, dtype=np.intp)
    lefts, right = np.empty(64), np.zeros(64, dtype=np.bool_)
    los[0], ns[0], right[0] = 0, n, False
    top = 1
    while True:
        t = top - 1
        if ns[t] > 128:  # its left half first
            los[top], ns[top], right[top] = los[t], _pairwise_half(ns[t]), False
            top += 1
            continue
        value = _pairwise_block(a, los[t], ns[t])
        top -= 1
        while top > 0:
            p = top - 1
            if not right[p]:  # the left half's sum is in: now its right half
                lefts[p], right[p] = value, True
                n2 = _pairwise_half(ns[p])
                los[top], ns[top], right[top] = los[p] + n2, ns[p] - n2, False
                top += 1
                break
            value = lefts[p] + value  # both halves in
            top -= 1
        if top == 0:
            return value


@kernel
def _np_mean(a: FloatArray) -> float:
    """``np.mean`` of a 1-D float64 array of at least one value, bit for bit: the reduction
    from 0.0 (so a sum of negative zeros is +0.0), then the division by the count."""
    n: int = a.shape[0]
    return (0.0 + _pairwise_sum(a)) / n


@kernel
def _np_arange(start: float, stop: float, step: float) -> FloatArray:
    """``np.arange(start, stop, step)`` for finite floats and step > 0, bit for bit: numpy's
    length ``ceil((stop − start) / step)``, its first two values ``start`` and ``start +
    step``, and its fill, ``start + i·delta`` with ``delta`` their difference."""
    n = max(math.ceil((stop - start) / step), 0)
    out = np.empty(n)
    if n > 0:
        out[0] = start
    if n > 1:
        second = start + step
        out[1] = second
        delta = second - start
        for i in range(2, n):
            out[i] = start + i * delta
    return out


@kernel
def _within(
    u: FloatArray, counts: NDArray[np.intp], lo: float, hi: float, open_hi: bool
) -> NDArray[np.intp]:
    """The indices of the pooled u (scan by scan, ``counts[s]`` values each, each scan's in
    ascending order) with lo ≤ u ≤ hi (u < hi where ``open_hi``), in pooled order: the
    points the mask ``(u >= lo) & (u <= hi)`` selects, each scan's run of them found by
    bisection instead of a test of every point."""
    idx = np.empty(u.shape[0], dtype=np.intp)
    n, start = 0, 0
    for s in range(counts.shape[0]):
        end = start + counts[s]
        a, b = start, end
        while a < b:  # the first at or above lo
            m = (a + b) // 2
            if u[m] >= lo:
                b = m
            else:
                a = m + 1
        first, b = a, end
        while a < b:  # the first beyond hi
            m = (a + b) // 2
            if (u[m] >= hi) if open_hi else (u[m] > hi):
                b = m
            else:
                a = m + 1
        for i in range(first, a):
            idx[n] = i
            n += 1
        start = end
    return idx[:n]


@kernel
def _gather(a: FloatArray, idx: NDArray[np.intp]) -> FloatArray:
    """``a[idx]``, as a loop (numba compiles a loop in a fraction of an array expression's
    time, and the passes hold dozens)."""
    out = np.empty(idx.shape[0])
    for q in range(idx.shape[0]):
        out[q] = a[idx[q]]
    return out


@kernel
def _largest(a: FloatArray, absolute: bool) -> float:
    """``np.max(a)`` (or ``np.max(np.abs(a))``) of a non-empty array without NaN, as a
    loop: the first of the largest."""
    best: float = abs(a[0]) if absolute else a[0]
    for x in a:
        v = abs(x) if absolute else x
        if v > best:
            best = v
    return best


@kernel
def _slope_angle_pass(
    address: int,
    bu: FloatArray,
    bz: FloatArray,
    spacing: float,
    planarity: float,
    counts: NDArray[np.intp],
    U: FloatArray,
    Uo: FloatArray,
    Zo: FloatArray,
    r: FloatArray,
    du: FloatArray,
    dz: FloatArray,
    out: FloatArray,
) -> int:
    """:meth:`TerrainFeatureExtractor._slope_angle_numpy` on a profile of at least three
    bins, and its refinement along the rays (``U`` … ``dz``: :attr:`_Scans.rays`), in one
    pass, each numpy line in numpy's arithmetic and order: the resampling (``np.arange``,
    ``np.digitize``, the bins' sums in point order), eq. 4–5's triples, their mean
    (:func:`_np_mean`), the selections, the first-guess median and the Gauss–Newton loop
    (:func:`_gauss_newton`); where no triple passes eq. 4, the angle of the line fit
    (:func:`~hexplan._lstsq.line_fit_into`). Returns 0 with the angle in ``out[0]``; 1 where that
    fit is rank-deficient (numpy's polyfit warns); 2 where a Gauss–Newton solve needs numpy's own
    path (``out[:3]``: the eq. 5 angle and the span to refine it over); 3 where numpy would
    raise or the input is not what the pass covers (a spacing not positive, a bin behind the
    first)."""
    n = bu.shape[0]
    if not (spacing > 0.0) or n < 3:
        return 3
    for i in range(n):
        if not (math.isfinite(bu[i]) and math.isfinite(bz[i])):
            return 3
    edges = _np_arange(bu[0], bu[n - 1] + spacing, spacing)
    ne = edges.shape[0]
    # np.digitize(bu, edges) - 1 (increasing edges: searchsorted's right side), then the
    # bins' counts and sums in point order, as np.bincount adds them
    idx = np.empty(n, dtype=np.intp)
    nb = 0
    for i in range(n):
        lo, hi = 0, ne
        while lo < hi:
            mid = (lo + hi) // 2
            if bu[i] < edges[mid]:
                hi = mid
            else:
                lo = mid + 1
        if lo < 1:
            return 3  # a bin before the first edge: np.bincount raises on -1
        idx[i] = lo - 1
        nb = max(nb, lo)
    cnt = np.zeros(nb, dtype=np.intp)
    su, sz = np.zeros(nb), np.zeros(nb)
    for i in range(n):
        cnt[idx[i]] += 1
        su[idx[i]] += bu[i]
        sz[idx[i]] += bz[i]
    xs, zs = np.empty(nb), np.empty(nb)
    m = 0
    for b in range(nb):
        if cnt[b] > 0:
            xs[m] = su[b] / cnt[b]
            zs[m] = sz[b] / cnt[b]
            m += 1
    angles = np.empty(max(m - 2, 1))
    na = 0
    span0, span1 = math.inf, -math.inf
    for j in range(m - 2):
        xj, xk, xl = xs[j], xs[j + 1], xs[j + 2]
        dz1, dz2 = zs[j + 1] - zs[j], zs[j + 2] - zs[j + 1]
        if abs(dz1 - dz2) < planarity:  # eq. 4
            angles[na] = 0.5 * (math.atan(dz1 / (xk - xj)) + math.atan(dz2 / (xl - xk)))
            na += 1
            span0 = xj if xj < span0 else span0  # (Python's min and max: the first of ties)
            span1 = xl if xl > span1 else span1
    if na == 0:  # the angle of the line fit (numpy's polyfit), where it has full rank
        fit = np.empty(2)
        if line_fit_into(address, bu, bz, fit) != 2:
            return 1
        out[0] = math.atan(fit[0])
        return 0
    eq5 = _np_mean(angles[:na])
    out[0], out[1], out[2] = eq5, span0, span1
    return _refine_pass(address, eq5, span0, span1, counts, U, Uo, Zo, r, du, dz, out)


@kernel
def _refine_pass(
    address: int,
    angle: float,
    u_lo: float,
    u_hi: float,
    counts: NDArray[np.intp],
    U: FloatArray,
    Uo: FloatArray,
    Zo: FloatArray,
    r: FloatArray,
    du: FloatArray,
    dz: FloatArray,
    out: FloatArray,
) -> int:
    """:meth:`TerrainFeatureExtractor._refine_along_rays` in one pass (the rays ``U`` …
    ``dz``: :attr:`_Scans.rays`): the selections, the first-guess median and the
    Gauss–Newton loop (:func:`_gauss_newton`), in numpy's arithmetic and order. Returns 0
    with the angle in ``out[0]``, or 2 where a solve needs numpy's own path (``out[0]``
    then ``angle``)."""
    out[0] = angle
    keep = _within(U, counts, u_lo - 0.03, u_hi + 0.03, False)
    k = keep.shape[0]
    if k < 6:
        return 0
    slope = math.tan(angle)
    w = np.empty(k)
    for q in range(k):
        i = keep[q]
        pu, pz = Uo[i] + r[i] * du[i], Zo[i] + r[i] * dz[i]
        w[q] = pz - slope * pu
    a = _sorted_median(w)
    lo_t, hi_t = u_lo + 0.01, u_hi - 0.01
    inner = np.empty(k, dtype=np.intp)
    ni = 0
    for q in range(k):
        i = keep[q]
        t0 = (a + slope * Uo[i] - Zo[i]) / (dz[i] - slope * du[i])
        hit = Uo[i] + t0 * du[i]
        if hit >= lo_t and hit <= hi_t:
            inner[ni] = i
            ni += 1
    if ni < 6:
        return 0
    sel = inner[:ni]
    plane = np.empty(2)
    if not _gauss_newton(address, Uo[sel], Zo[sel], r[sel], du[sel], dz[sel], a, slope, plane):
        return 2
    out[0] = math.atan(plane[1])
    return 0


@kernel
def _fit_slope(address: int, x: FloatArray, y: FloatArray) -> float:
    """The slope of :func:`~hexplan._lstsq.line_fit` (numpy's polyfit) of x and y; NaN where
    numpy's own polyfit must answer (a fit short of full rank warns there)."""
    fit = np.empty(2)
    if x.shape[0] == 0 or line_fit_into(address, x, y, fit) != 2:
        return math.nan
    slope: float = fit[0]
    return slope


@kernel
def _rr(
    u: FloatArray, z: FloatArray, idx: NDArray[np.intp], a: float, g: float, u0: float, top: bool
) -> FloatArray:
    """The rise's ``rr`` at the points ``idx``: their heights above the reference line,
    ``z − (a + g·u)``, and where ``top`` (a level top past a slope) that ``+ g·(u − u0)``,
    as the numpy lines compute it for every point."""
    out = np.empty(idx.shape[0])
    for q in range(idx.shape[0]):
        i = idx[q]
        out[q] = z[i] - (a + g * u[i])
        if top:
            out[q] = out[q] + g * (u[i] - u0)
    return out


#: The rise pass's answers (:func:`_rise_pass`).
_NONE, _STEP_UP, _SLOPE, _IN_NUMPY = 0, 1, 2, -1


@kernel
def _rise_pass(
    address: int,
    u: FloatArray,
    z: FloatArray,
    bu: FloatArray,
    bz: FloatArray,
    res_last: float,
    k: int,
    a: float,
    g: float,
    cfg: FloatArray,
    counts: NDArray[np.intp],
    U: FloatArray,
    Uo: FloatArray,
    Zo: FloatArray,
    R: FloatArray,
    DU: FloatArray,
    DZ: FloatArray,
    out: FloatArray,
) -> int:
    """:meth:`TerrainFeatureExtractor._rise_numpy` in one pass, each numpy line in numpy's
    arithmetic and order (the arrays' expressions element by element, the line fits by
    :func:`_fit_slope`, the medians by :func:`_sorted_median`, the mean by :func:`_np_mean`,
    the slope by :func:`_slope_angle_pass`). ``cfg``: :meth:`TerrainFeatureExtractor._pass_cfg`'s first;
    ``res_last``: the last bin's residual. Returns :data:`_NONE`; :data:`_STEP_UP` (height,
    distance in ``out[:2]``); :data:`_SLOPE` (angle, distance); or :data:`_IN_NUMPY` where
    numpy must answer (a line fit short of full rank, which warns; a slope the slope pass
    hands back)."""
    riser, slope_thr, jump, spacing, planarity = cfg[0], cfg[1], cfg[2], cfg[3], cfg[4]
    tan2, steep = cfg[5], cfg[6]
    u0 = bu[k]
    # the points the numpy lines' masks select, scan by scan (:func:`_within`), and their
    # heights above the reference line (``rr``), where they are needed
    near_top = _within(u, counts, u0 + riser, u0 + 0.25, False)
    n_top = near_top.shape[0]
    if n_top < 5:
        bins = 0
        for b in range(bu.shape[0]):
            if bu[b] >= u0 and bu[b] <= u0 + 0.12:
                bins += 1
        if bins < 5:
            return _NONE
    before = _within(u, counts, u0 - 0.05, u0, True)
    level_top = False
    if g != 0.0 and n_top >= 5 and before.shape[0] >= 3:
        z_top = _gather(z, near_top)
        fit = _fit_slope(address, _gather(u, near_top), z_top)
        if math.isnan(fit):
            return _IN_NUMPY
        if abs(fit) < tan2:
            level_top = _sorted_median(z_top) - _sorted_median(_gather(z, before)) > jump
    far = _rr(u, z, _within(u, counts, u0 + riser, u0 + 0.12, False), a, g, u0, level_top)
    r_far = _sorted_median(far) if far.shape[0] else res_last
    r_riser = _rr(u, z, _within(u, counts, u0, u0 + riser, False), a, g, u0, level_top)
    abrupt = r_riser.shape[0] > 0 and _largest(r_riser, True) >= 0.75 * abs(r_far)
    flat_top = False
    rr_top = _rr(u, z, near_top, a, g, u0, level_top)
    if n_top >= 5:
        fit = _fit_slope(address, _gather(u, near_top), rr_top)
        if math.isnan(fit):
            return _IN_NUMPY
        flat_top = abs(fit) < tan2
    if abrupt and flat_top and r_far > 0:
        H = _np_mean(rr_top)
        low = _within(u, counts, -math.inf, u0 + riser + 0.02, True)
        rr_low = _rr(u, z, low, a, g, u0, level_top)
        riser_u = np.empty(low.shape[0])
        n_riser = 0
        for q in range(low.shape[0]):
            if rr_low[q] > 0.25 * H and rr_low[q] < 0.75 * H:
                riser_u[n_riser] = u[low[q]]
                n_riser += 1
        edge = _sorted_median(riser_u[:n_riser]) if n_riser >= 3 else u0
        if level_top:
            H -= g * (edge - u0)
        if H < jump:
            return _NONE
        out[0], out[1] = H, edge
        return _STEP_UP
    su, sz = np.empty(bu.shape[0]), np.empty(bu.shape[0])
    ns = 0
    for b in range(bu.shape[0]):
        if bu[b] >= u0:
            su[ns], sz[ns] = bu[b], bz[b]
            ns += 1
    su, sz = su[:ns], sz[:ns]
    if ns >= 3:
        got = np.empty(3)
        rays = (counts, U, Uo, Zo, R, DU, DZ)
        if _slope_angle_pass(address, su, sz, spacing, planarity, *rays, got):
            return _IN_NUMPY
        angle = got[0]
    elif ns == 2:
        fit = _fit_slope(address, su, sz)
        if math.isnan(fit):
            return _IN_NUMPY
        angle = math.atan(fit)
    else:
        angle = 0.0
    if abrupt and r_far > 0 and angle > steep:
        wall = _rr(u, z, _within(u, counts, u0, math.inf, False), a, g, u0, level_top)
        if wall.shape[0] == 0:
            return _IN_NUMPY  # (np.max raises)
        out[0], out[1] = _largest(wall, False), u0
        return _STEP_UP
    half = max(8, ns // 2)
    fit2 = np.empty(2)
    if line_fit_into(address, su[:half], sz[:half], fit2) != 2:
        return _IN_NUMPY
    gs, as_ = fit2[0], fit2[1]
    start = (as_ - a) / (g - gs) if abs(g - gs) > 1e-6 else u0
    if abs(angle - math.atan(g)) < slope_thr or abs(angle) < slope_thr:
        return _NONE
    out[0], out[1] = angle, start
    return _SLOPE


@helper
def _sift_down(keys: FloatArray, idx: NDArray[np.intp], root: int, end: int) -> None:
    """Restore the max-heap over ``keys[:end]`` below ``root`` (``idx`` moved along)."""
    while True:
        child = 2 * root + 1
        if child >= end:
            return
        if child + 1 < end and keys[child] < keys[child + 1]:
            child += 1
        if not keys[root] < keys[child]:
            return
        keys[root], keys[child] = keys[child], keys[root]
        idx[root], idx[child] = idx[child], idx[root]
        root = child


@kernel
def _heap_sort_by_key(keys: FloatArray, idx: NDArray[np.intp]) -> None:
    """Sort ``keys`` ascending in place, ``idx`` along with them, in O(n log n): a heap sort
    (numba's own sorts take seconds to compile; this takes a fraction of one). Ties keep no
    particular order."""
    n = keys.shape[0]
    for root in range(n // 2 - 1, -1, -1):
        _sift_down(keys, idx, root, n)
    for end in range(n - 1, 0, -1):
        keys[0], keys[end] = keys[end], keys[0]
        idx[0], idx[end] = idx[end], idx[0]
        _sift_down(keys, idx, 0, end)


@kernel
def _sort_by_key(keys: FloatArray, idx: NDArray[np.intp]) -> None:
    """Sort ``keys`` ascending in place and ``idx`` along with them: an insertion sort, for
    keys nearly in order already (a scan's points ordered by how far ahead of the body that
    took it they lay, read from a pose a step on), which it puts right in a move or two a
    point; past 16 moves a point the rest is sorted outright. Ties keep no particular order
    (the caller finds them)."""
    n = keys.shape[0]
    budget = 16 * n + 64
    for i in range(1, n):
        key, j = keys[i], i
        at = idx[i]
        while j > 0 and keys[j - 1] > key:
            keys[j], idx[j] = keys[j - 1], idx[j - 1]
            j -= 1
        keys[j], idx[j] = key, at
        budget -= i - j
        if budget < 0:
            _heap_sort_by_key(keys, idx)
            return


@kernel
def _ingest_pass(
    points: FloatArray,
    channels: NDArray[np.intp],
    band: float,
    R: FloatArray,
    p: FloatArray,
    origin: FloatArray,
    head: FloatArray,
) -> tuple[FloatArray, NDArray[np.intp], FloatArray, FloatArray, FloatArray, NDArray[np.intp]]:
    """:meth:`TerrainFeatureExtractor._ingest_numpy` in one pass, for a cloud of at least two
    points: the points within ``band`` of the centre line into the world (numpy's matrix
    product of two or more rows by R.T, :func:`~hexplan._jit.fma`'s chain from zero, plus
    the position), the sensor into the world (one row by R.T, as OpenBLAS's Haswell gemv
    sums it: the second product, the first fused onto it, then the third), each ray's
    range (``np.linalg.norm``'s sum of squares in order, then the root) and unit direction.
    Returns the points, their channels, the sensor, the ranges, the directions, and the
    points' order by how far ahead along ``head`` (the body's heading) they lie: the order
    :func:`_pool_pass` starts its sort from."""
    n = 0
    for i in range(points.shape[0]):
        if abs(points[i, 1]) <= band:
            n += 1
    pts, chans = np.empty((n, 3)), np.empty(n, dtype=np.intp)
    org = np.empty(3)
    for j in range(3):
        acc = fma(origin[0], R[j, 0], origin[1] * R[j, 1])
        org[j] = fma(origin[2], R[j, 2], acc) + p[j]
    rng, dirs = np.empty(n), np.empty((n, 3))
    k = 0
    for i in range(points.shape[0]):
        if not abs(points[i, 1]) <= band:
            continue
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        for j in range(3):
            pts[k, j] = fma(z, R[j, 2], fma(y, R[j, 1], fma(x, R[j, 0], 0.0))) + p[j]
        chans[k] = channels[i]
        d0, d1, d2 = pts[k, 0] - org[0], pts[k, 1] - org[1], pts[k, 2] - org[2]
        r = math.sqrt((d0 * d0 + d1 * d1) + d2 * d2)
        rng[k] = r
        m = 1e-12 if r < 1e-12 else r  # (np.maximum: NaN stays NaN)
        dirs[k, 0], dirs[k, 1], dirs[k, 2] = d0 / m, d1 / m, d2 / m
        k += 1
    order = np.arange(n)
    ahead = np.empty(n)
    for i in range(n):
        ahead[i] = (pts[i, 0] - p[0]) * head[0] + (pts[i, 1] - p[1]) * head[1]
    _sort_by_key(ahead, order)
    return pts, chans, org, rng, dirs, order


@kernel
def _heading_pass(
    pts: FloatArray,
    dirs: FloatArray,
    origins: FloatArray,
    ref: FloatArray,
    head: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The estimate's products with the heading in one pass: each point's u (``(pts[:, :2] −
    ref[:2]) @ head``, :func:`along_heading`), each ray's u (``dirs[:, :2] @ head``), both
    as numpy's matrix-vector product of two or more rows computes each row (``0 + fma(x0,
    h0, x1·h1)``), and each sensor's u (``(origin[:2] − ref[:2]) @ head``: numpy's dot of
    two, ``(0 + x0·h0) + x1·h1``)."""
    n = pts.shape[0]
    u, ray_u = np.empty(n), np.empty(n)
    h0, h1 = head[0], head[1]
    for i in range(n):
        u[i] = 0.0 + fma(pts[i, 0] - ref[0], h0, (pts[i, 1] - ref[1]) * h1)
        ray_u[i] = 0.0 + fma(dirs[i, 0], h0, dirs[i, 1] * h1)
    ou = np.empty(origins.shape[0])
    for s in range(origins.shape[0]):
        ou[s] = (0.0 + (origins[s, 0] - ref[0]) * h0) + (origins[s, 1] - ref[1]) * h1
    return u, ray_u, ou


_AGREE: list[bool] = []  # the one check's answer (_products_agree)


def _products_agree() -> bool:
    """Whether numpy's matrix products here round as :func:`_ingest_pass` and
    :func:`_heading_pass` compute them (OpenBLAS picks its kernels by the CPU; hexplan.pinned
    holds them to Haswell's, whose products those passes follow): checked once, against
    :meth:`TerrainFeatureExtractor._ingest_numpy` and the estimate's numpy products on random
    poses and clouds, signed zeros among them. Where any bit differs, the numpy lines serve."""
    if not _AGREE:
        rng = np.random.default_rng(0)
        ok = True
        for k in range(60):
            n = (2, 3, 9, 40, 333)[k % 5]
            points = rng.standard_normal((n, 3)) * rng.uniform(0.01, 2.0)
            points[rng.random((n, 3)) < 0.1] = -0.0
            origin, position = rng.standard_normal(3), rng.standard_normal(3)
            origin[rng.random(3) < 0.2], position[rng.random(3) < 0.2] = -0.0, 0.0
            cloud = PointCloud(points, np.arange(n), origin)
            body = BodyPose(position, rng.uniform(-0.6, 0.6, 3) * (rng.random(3) < 0.8))
            want = TerrainFeatureExtractor._ingest_numpy(cloud, body, math.inf)
            head = np.array([math.cos(body.rpy[2]), math.sin(body.rpy[2])])
            got = _ingest_pass(  # the cloud's read-only points, as update() passes them
                cloud.points,
                cloud.channels,
                math.inf,
                body.rotation,
                body.position,
                cloud.origin,
                head,
            )[:5]
            ok = ok and all(a.tobytes() == b.tobytes() for a, b in zip(got, want, strict=True))
            pts, dirs, origins = want[0], want[4], points[: min(n, 8)]
            u, ray_u, ou = _heading_pass(pts, dirs, origins, body.position, head)
            ok = ok and u.tobytes() == along_heading(pts, body.position, head).tobytes()
            ok = ok and ray_u.tobytes() == (dirs[:, :2] @ head).tobytes()
            dots = [(o[:2] - body.position[:2]) @ head for o in origins]
            ok = ok and ou.tobytes() == np.array(dots).tobytes()
        _AGREE.append(bool(ok))
    return _AGREE[0]


@kernel
def _pool_pass(
    u_all: FloatArray,
    lens: NDArray[np.intp],
    lo: float,
    hi: float,
    pts: FloatArray,
    dirs: FloatArray,
    ray_u: FloatArray,
    ranges: FloatArray,
    channels: NDArray[np.intp],
    hint: NDArray[np.intp],
    counts: NDArray[np.intp],
    out: FloatArray,
    out_channels: NDArray[np.intp],
) -> int:
    """:meth:`TerrainFeatureExtractor._pool_numpy`'s selection and gathers in one pass: each
    scan's points (``lens`` of them each, in ``u_all``'s order) with u in [lo, hi], ordered
    by u, their count per scan into ``counts``, and, in that order, their u, z, ray u, ray z
    and range into the rows of ``out`` (5, N) and their channels into ``out_channels``.
    ``hint``: each scan's points in an order near the one by u (each scan's own, from 0: as
    they lay ahead of the body that took it), which the sort starts from; any order gives
    the same result. Returns how many points it took, or -1 where two of a scan's u are
    equal (or NaN): ``np.argsort``'s order among ties is its own algorithm's, and numpy must
    order them."""
    n = 0
    start = 0
    for s in range(lens.shape[0]):
        end = start + lens[s]
        first = n
        for q in range(start, end):
            i = start + hint[q]
            if u_all[i] >= lo and u_all[i] <= hi:
                out_channels[n] = i  # (the point's index, for now)
                n += 1
        picked = out_channels[first:n].copy()
        keys = u_all[picked]
        _sort_by_key(keys, picked)
        for q in range(keys.shape[0] - 1):
            if not keys[q] < keys[q + 1]:
                return -1  # a tie, or NaN: numpy's argsort must say the order
        for q in range(picked.shape[0]):
            i = picked[q]
            j = first + q
            out[0, j], out[1, j], out[2, j] = u_all[i], pts[i, 2], ray_u[i]
            out[3, j], out[4, j], out_channels[j] = dirs[i, 2], ranges[i], channels[i]
        counts[s] = n - first
        start = end
    return n


#: The profile pass's flags per bin (:func:`_profile_pass`).
_GAP, _RUN = 1, 2


@kernel
def _profile_pass(
    address: int,
    u: FloatArray,
    z: FloatArray,
    cfg: FloatArray,
    persistence: int,
    bu: FloatArray,
    bz: FloatArray,
    res: FloatArray,
    flags: NDArray[np.int8],
    out: FloatArray,
) -> int:
    """:meth:`TerrainFeatureExtractor._profile_numpy`'s lines in one pass, in numpy's
    arithmetic and order: the points binned (``np.floor``, ``np.bincount``'s sums in point
    order), the reference line (:func:`~hexplan._lstsq.line_fit_into`, or level at the near
    bins' median), the residuals, and per bin whether a gap follows it (:data:`_GAP`) or a
    lasting departure starts there (:data:`_RUN`). ``cfg``: bin size, near length, slope
    threshold, jump threshold, gap threshold. The bins' u, z and residuals go into ``bu``,
    ``bz``, ``res`` (len(u) each, the first nb used), the flags into ``flags`` (nb − 1), the
    line's gradient and intercept into ``out``. Returns nb; 0 where too few bins lie near
    (no estimate); -1 where numpy must answer (a bin size not positive, a line fit short of
    full rank, which warns)."""
    bin_size, near_length, slope_thr, jump, gap_thr = cfg[0], cfg[1], cfg[2], cfg[3], cfg[4]
    n = u.shape[0]
    if not bin_size > 0.0 or n == 0:
        return -1
    lo = u[0]
    for i in range(n):
        lo = u[i] if u[i] < lo else lo
    idx = np.empty(n, dtype=np.intp)
    nb = 0
    for i in range(n):
        idx[i] = math.floor((u[i] - lo) / bin_size)
        nb = max(nb, idx[i] + 1)
    cnt = np.zeros(nb, dtype=np.intp)
    su, sz = np.zeros(nb), np.zeros(nb)
    for i in range(n):
        cnt[idx[i]] += 1
        su[idx[i]] += u[i]
        sz[idx[i]] += z[i]
    m = 0
    for b in range(nb):
        if cnt[b] > 0:
            bu[m], bz[m] = su[b] / cnt[b], sz[b] / cnt[b]
            m += 1
    near = 0
    limit = bu[0] + near_length
    for b in range(m):
        if bu[b] <= limit:
            near += 1
    if near < 4:
        return 0
    nu, nz = np.empty(near), np.empty(near)
    q = 0
    for b in range(m):
        if bu[b] <= limit:
            nu[q], nz[q] = bu[b], bz[b]
            q += 1
    fit = np.empty(2)
    if line_fit_into(address, nu, nz, fit) != 2:
        return -1
    g, a = fit[0], fit[1]
    if abs(math.atan(g)) < 2.0 * slope_thr:  # level
        g, a = 0.0, _sorted_median(nz)
    for b in range(m):
        res[b] = bz[b] - (a + g * bu[b])
    p = persistence
    for b in range(m - 1):
        gap = bu[b + 1] - bu[b] > gap_thr and abs(res[b]) <= jump
        run = False
        if b + p <= m:  # p bins from b on, all beyond the threshold on one side
            up = down = True
            for q in range(b, b + p):
                big = abs(res[q]) > jump
                up = up and big and res[q] > 0
                down = down and big and res[q] < 0
            run = up or down
        flags[b] = _GAP if gap else (_RUN if run else 0)
    out[0], out[1] = g, a
    return m


@kernel
def _shadow_pass(
    u: FloatArray, counts: NDArray[np.intp], u_a: float, u_b: float, gap: float
) -> bool:
    """:meth:`TerrainFeatureExtractor._is_shadow_numpy` in one pass over the pooled u (each
    scan's ``counts[s]`` points, ordered by u), in its arithmetic: per scan the points at or
    before ``u_a`` and at or after ``u_b``, the median of the last four spacings before the
    hole (:func:`_sorted_median`), the scan's vote, then the majority."""
    votes, yes, start = 0, 0, 0
    for s in range(counts.shape[0]):
        end = start + counts[s]
        # the scan's points at or before u_a and at or after u_b, as loops (numba compiles
        # them in a fraction of the masks' time): the last five before, the first after
        last = np.empty(5)
        nb, first, n_after = 0, 0.0, 0
        for i in range(start, end):
            if u[i] <= u_a + 1e-9:
                last[nb % 5] = u[i]
                nb += 1
            if u[i] >= u_b - 1e-9:
                if n_after == 0:
                    first = u[i]
                n_after += 1
        start = end
        if nb < 4 or n_after == 0:
            continue
        tail = np.empty(min(nb, 5))  # before[-5:], in order
        for q in range(tail.shape[0]):
            tail[q] = last[(nb - tail.shape[0] + q) % 5]
        steps = np.empty(tail.shape[0] - 1)
        for q in range(steps.shape[0]):
            steps[q] = tail[q + 1] - tail[q]
        spacing = _sorted_median(steps)
        wide = 2.0 * spacing
        votes += 1
        if first - tail[tail.shape[0] - 1] > (wide if wide > gap else gap):  # (Python's max)
            yes += 1
    return votes > 0 and 2 * yes > votes


#: The drop pass's answers (:func:`_drop_pass`), besides :data:`_NONE`, :data:`_SLOPE` and
#: :data:`_IN_NUMPY`.
_TRENCH, _STEP_DOWN = 3, 4


@kernel
def _drop_pass(
    address: int,
    scans_u: FloatArray,
    scans_z: FloatArray,
    counts: NDArray[np.intp],
    origin_u: FloatArray,
    origin_z: FloatArray,
    bu: FloatArray,
    res: FloatArray,
    k: int,
    a: float,
    g: float,
    cfg: FloatArray,
    U: FloatArray,
    Uo: FloatArray,
    Zo: FloatArray,
    R: FloatArray,
    DU: FloatArray,
    DZ: FloatArray,
    out: FloatArray,
) -> int:
    """:meth:`TerrainFeatureExtractor._drop_numpy` in one pass, each numpy line in numpy's
    arithmetic and order (the rays ``U`` … ``DZ``: :attr:`_Scans.rays`, whose ray u and z
    per point are ``DU`` and ``DZ``). ``cfg``: the jump threshold, the bin size,
    max(2 · slope threshold, 5°). Returns :data:`_TRENCH` (width, depth, distance
    in ``out[:3]``), :data:`_STEP_DOWN` (height, distance), :data:`_SLOPE` (angle,
    distance), :data:`_NONE`, or :data:`_IN_NUMPY` where numpy must answer (a line fit short
    of full rank, which warns; a solve the refinement hands back; a bound of exactly zero,
    whose sign np.min leaves to its own loop)."""
    jump, bin_size, bend = cfg[0], cfg[1], cfg[2]
    gap_start, gap_end = bu[k], bu[k + 1]
    # the bins past the gap: their residuals and u, and which are level (as loops: numba
    # compiles them in a fraction of the array expressions' time)
    ra, ua = np.empty(bu.shape[0]), np.empty(bu.shape[0])
    n_after = 0
    for b in range(bu.shape[0]):
        if bu[b] > gap_start:
            ra[n_after], ua[n_after] = res[b], bu[b]
            n_after += 1
    ra, ua = ra[:n_after], ua[:n_after]
    level = np.empty(n_after, dtype=np.bool_)
    for i in range(n_after):
        rl = ra[i] + g * (ua[i] - gap_start)
        level[i] = abs(ra[i]) <= jump or abs(rl) <= jump
    back = -1
    for i in range(n_after - 2):
        if level[i] and level[i + 1] and level[i + 2]:
            back = i
            break
    lowest = 0.0  # (np.min with initial 0.0, then Python's min(0.0, ·): -0.0 where none < 0)
    for x in ra[: back if back >= 0 else n_after]:
        lowest = x if x < lowest else lowest
    depth = -lowest
    A, n_a = math.inf, 0
    B_k = np.empty(counts.shape[0])
    n_b = 0
    start = 0
    edge = gap_end - bin_size
    for s in range(counts.shape[0]):
        end = start + counts[s]
        lift = a + g * origin_u[s] - origin_z[s]
        bound, n_down, n_far = math.inf, 0, 0
        far = np.empty(end - start)
        seen = False
        for i in range(start, end):
            if not scans_u[i] >= edge:
                continue
            seen = True
            if DZ[i] < -1e-6:  # a ray past the shadow, down: where it crosses the line
                t = lift / (DZ[i] - g * DU[i])
                x = origin_u[s] + t * DU[i]
                if math.isnan(x):
                    return _IN_NUMPY
                bound = x if x < bound else bound
                n_down += 1
            if back >= 0:
                r = scans_z[i] - (a + g * scans_u[i])
                if abs(r) <= jump or abs(r + g * (scans_u[i] - gap_start)) <= jump:
                    far[n_far] = scans_u[i]
                    n_far += 1
        start = end
        if not seen:
            continue
        if n_down:
            if bound == 0.0:
                return _IN_NUMPY  # (np.min's zero's sign is its own loop's)
            A = bound if bound < A else A
            n_a += 1
        if n_far:
            ordered = far[:n_far].copy()  # np.sort's values, then its five smallest
            _heap_sort_by_key(ordered, np.empty(n_far, dtype=np.intp))
            B_k[n_b] = _sorted_median(ordered[:5])
            n_b += 1
    if n_a == 0:
        return _NONE
    if back >= 0 and n_b:
        B = _sorted_median(B_k[:n_b])
        out[0], out[1], out[2] = B - A, depth, A
        return _TRENCH
    low_r, low_u = np.empty(n_after), np.empty(n_after)
    n_low = 0
    for i in range(n_after):
        if ua[i] > gap_end and ua[i] < gap_end + 0.25:
            low_r[n_low], low_u[n_low] = ra[i], ua[i]
            n_low += 1
    low_r, low_u = low_r[:n_low], low_u[:n_low]
    if n_low < 3:
        return _NONE
    if n_low >= 6:
        fit = np.empty(2)
        if line_fit_into(address, low_u, low_r, fit) != 2:
            return _IN_NUMPY
        grad = fit[0]
        if abs(math.atan(grad + g)) > bend:
            # ground keeps falling past the shadow: a downhill slope seen over its top edge
            got = np.empty(3)
            angle = math.atan(grad + g)
            span = (angle, gap_end, gap_end + 0.25)
            if _refine_pass(address, *span, counts, U, Uo, Zo, R, DU, DZ, got):
                return _IN_NUMPY
            out[0], out[1] = got[0], A
            return _SLOPE
    drop = np.empty(n_low)
    for i in range(n_low):
        drop[i] = low_r[i] + g * (low_u[i] - A)
    H = _sorted_median(drop)
    if H > -jump:
        return _NONE
    out[0], out[1] = H, A
    return _STEP_DOWN


class TerrainKind(Enum):
    """What lies ahead."""

    FLAT = "flat"
    SLOPE = "slope"
    STEP_UP = "step_up"
    STEP_DOWN = "step_down"
    TRENCH = "trench"


@dataclass(frozen=True, slots=True)
class TerrainFeature:
    """A recognized terrain feature; parameters that do not apply to its kind are 0.

    Attributes:
        kind: The kind recognized.
        traversable: Whether the robot's limits allow crossing it.
        angle: Slope angle [rad], positive uphill.
        height: Step height [m], negative for a step down.
        width: Trench width at ground level, B − A [m].
        depth: Deepest point seen below the rim [m] (a lower bound where the floor is hidden).
        distance: Where the feature starts, ahead of the body along its heading [m].
        scans: How many scans the estimate rests on.
    """

    kind: TerrainKind
    traversable: bool
    angle: float = 0.0
    height: float = 0.0
    width: float = 0.0
    depth: float = 0.0
    distance: float = 0.0
    scans: int = 0


@dataclass(frozen=True, slots=True)
class FeatureConfig:
    """Thresholds of the recognizer (lengths [m], angles [rad]).

    Attributes:
        scans: K, the consecutive scans pooled for one estimate (paper: K scans, eq. 2–3).
        min_scans: Scans needed before any estimate is returned.
        band: Half-width of the strip around the body's centre line that is read [m].
        window: (near, far) part of the strip ahead of the body that is read [m].
        bin_size: Profile bin length [m].
        near_length: Length of ground right ahead that gives the reference level [m].
        jump_threshold: Departure from the reference that starts a feature [m].
        persistence: Consecutive bins the departure must last [bins].
        gap_threshold: A data hole at least this long is a lidar shadow [m].
        riser_length: A rise completed within this length is a step, not a slope [m].
        slope_threshold: Gradients steeper than this are a slope [rad].
        slope_spacing: Spacing of the j, k, l samples of eq. 4–5 [m].
        planarity: The eq. 4 bound on |ΔZ1 − ΔZ2| [m].
        max_slope: Steepest slope the robot may walk [rad] (friction: atan 0.7 ≈ 35°).
    """

    scans: int = 8
    min_scans: int = 3
    band: float = 0.05
    window: tuple[float, float] = (0.12, 0.9)
    bin_size: float = 0.005
    near_length: float = 0.15
    jump_threshold: float = 0.015
    persistence: int = 4
    gap_threshold: float = 0.025
    riser_length: float = 0.03
    slope_threshold: float = math.radians(2.5)
    slope_spacing: float = 0.03
    planarity: float = 0.006
    max_slope: float = math.radians(35.0)

    def __post_init__(self) -> None:
        check_numbers(
            self,
            counts=("scans", "min_scans"),
            positive=("bin_size", "near_length", "slope_spacing", "max_slope"),
            nonneg=(
                "band", "jump_threshold", "gap_threshold", "riser_length", "slope_threshold",
                "planarity",
            ),
        )  # fmt: skip
        if self.persistence < 1:
            raise InvalidInputError(
                f"FeatureConfig.persistence must be at least one bin, got {self.persistence}"
            )


@dataclass(frozen=True, slots=True)
class RobotTerrainLimits:
    """What the robot can cross, derived from its kinematics (lengths [m], angles [rad])."""

    max_step_height: float
    max_trench_width: float
    max_slope: float

    @classmethod
    def from_robot(
        cls, robot: Hexapod, max_slope: float = math.radians(35.0)
    ) -> RobotTerrainLimits:
        """Highest step: front feet raised by H and rear feet at 0 with the body at the nominal
        height plus H/2, every foot reachable, and H below the body's underside at the nominal
        height (the paper: "below the body's z range"). Widest trench: the shortest
        ground-level stride of any leg (the x range its foot reaches at nominal height), less
        a foot diameter."""
        h0 = NOMINAL_BODY_HEIGHT
        base = robot.neutral_feet_in_body(h0)
        best = 0.0
        for H in np.arange(0.0, 0.25, 0.002):
            feet = np.array(base)
            front = feet[:, 0] > 0.05
            feet[:, 2] = np.where(front, -(h0 - H / 2), -(h0 + H / 2))
            if not robot.inverse_kinematics_in_body(feet).all_reachable:
                break
            best = float(H)
        strides = []
        offsets = np.arange(-0.3, 0.3001, 0.002)
        for leg in range(6):
            feet = np.broadcast_to(base, (len(offsets), 6, 3)).copy()
            feet[:, leg, 0] += offsets
            ok = robot.inverse_kinematics_batch(feet).reachable[:, leg]
            mid = len(offsets) // 2
            lo, hi = mid, mid
            while lo > 0 and ok[lo - 1]:
                lo -= 1
            while hi < len(offsets) - 1 and ok[hi + 1]:
                hi += 1
            strides.append(offsets[hi] - offsets[lo])
        foot = 2 * max(leg.foot_radius for leg in robot.geometry.legs)
        best = min(best, h0 - robot.geometry.body_height / 2 - 0.005)  # 5 mm under the body
        return cls(
            max_step_height=best, max_trench_width=float(min(strides)) - foot, max_slope=max_slope
        )


def _all_in_windows(flags: NDArray[np.bool_], p: int) -> NDArray[np.bool_]:
    """(len − p + 1,) whether the p flags from each index on are all set (p ≤ len): the
    windows' counts from one running sum, ``sliding_window_view(flags, p).all(axis=1)``
    without its view's setup (some 20 µs)."""
    counts = np.concatenate(([0], np.cumsum(flags)))
    out: NDArray[np.bool_] = counts[p:] - counts[:-p] == p
    return out


def along_heading(points: FloatArray, origin: FloatArray, head: FloatArray) -> FloatArray:
    """(N,) how far ahead of ``origin`` each of ``points`` (N, ≥2) [m] lies along the unit
    heading ``head`` (2,): ``(points[:, :2] − origin[:2]) @ head`` to the bit, without
    numpy's broadcast loop over rows of two (some 15 ns a row: 80 µs for the 5,000 points of
    eight pooled scans): the differences column by column into one array, then the same
    product."""
    d = np.empty((len(points), 2))
    np.subtract(points[:, 0], origin[0], out=d[:, 0])
    np.subtract(points[:, 1], origin[1], out=d[:, 1])
    u: FloatArray = d @ head
    return u


@dataclass
class _Scan:
    u: FloatArray  # along-heading distance from the body [m]
    z: FloatArray  # world height [m]
    origin_u: float  # the sensor, in the same coordinates [m]
    origin_z: float
    ranges: FloatArray  # (N,) measured range of each point [m]
    ray_u: FloatArray  # (N,) along-heading component of each ray's unit direction
    ray_z: FloatArray  # (N,) vertical component
    channels: NDArray[np.intp]  # (N,) lidar channel of each point


class _Scans:
    """The scans pooled for one estimate: every point's data in one array each, scan by scan
    (``counts[s]`` points each, each scan's ordered by u), and each scan's sensor (u, z). The
    compiled passes read the pooled arrays; the numpy lines iterate over :attr:`each`."""

    def __init__(
        self,
        u: FloatArray,
        z: FloatArray,
        ranges: FloatArray,
        ray_u: FloatArray,
        ray_z: FloatArray,
        channels: NDArray[np.intp],
        counts: NDArray[np.intp],
        origins: tuple[FloatArray, FloatArray],
    ) -> None:
        self.u, self.z = u, z
        self._pooled = (ranges, ray_u, ray_z, channels)
        self.counts = counts  # points per scan
        self.origins = origins

    def __len__(self) -> int:
        return len(self.counts)

    @functools.cached_property
    def each(self) -> list[_Scan]:
        """Scan by scan (views of the pooled arrays)."""
        ranges, ray_u, ray_z, channels = self._pooled
        scans, start = [], 0
        ou, oz = self.origins
        for count, origin_u, origin_z in zip(
            self.counts.tolist(), ou.tolist(), oz.tolist(), strict=True
        ):
            part = slice(start, start + count)
            start += count
            scans.append(
                _Scan(
                    u=self.u[part],
                    z=self.z[part],
                    origin_u=origin_u,
                    origin_z=origin_z,
                    ranges=ranges[part],
                    ray_u=ray_u[part],
                    ray_z=ray_z[part],
                    channels=channels[part],
                )
            )
        return scans

    @functools.cached_property
    def rays(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Per point of all the scans, in order: u, the sensor's u and z, range, ray_u, ray_z."""
        ou, oz = self.origins
        ranges, ray_u, ray_z, _ = self._pooled
        return (
            self.u,
            np.repeat(ou, self.counts),
            np.repeat(oz, self.counts),
            ranges,
            ray_u,
            ray_z,
        )


class TerrainFeatureExtractor:
    """Recognizes the terrain ahead from the last K scans; call :meth:`update` once per scan."""

    def __init__(
        self,
        robot: Hexapod,
        config: FeatureConfig | None = None,
        limits: RobotTerrainLimits | None = None,
    ) -> None:
        self.config = config or FeatureConfig()
        self.limits = limits or RobotTerrainLimits.from_robot(robot, self.config.max_slope)
        self._points: deque[FloatArray] = deque(maxlen=self.config.scans)
        self._channels: deque[NDArray[np.intp]] = deque(maxlen=self.config.scans)
        self._origins: deque[FloatArray] = deque(maxlen=self.config.scans)
        # per point of each scan: its range and its ray's unit direction (world), which do
        # not depend on the pose the estimate is taken relative to
        self._rays: deque[tuple[FloatArray, FloatArray]] = deque(maxlen=self.config.scans)
        self._poses: deque[BodyPose] = deque(maxlen=self.config.scans)
        # each scan's points ordered by how far ahead of its body they lay (a sorting hint)
        self._orders: deque[NDArray[np.intp]] = deque(maxlen=self.config.scans)
        # the thresholds the compiled passes read, per config object (see _pass_cfg)
        none = np.empty(0)
        self._cfg: tuple[FeatureConfig | None, FloatArray, FloatArray, FloatArray] = (
            None,
            none,
            none,
            none,
        )

    @property
    def last_pose(self) -> BodyPose | None:
        """The body pose of the latest scan (estimates are relative to it), or None."""
        return self._poses[-1] if self._poses else None

    def reset(self) -> None:
        """Forget every scan (after a jump in odometry, or on new terrain)."""
        self._points.clear()
        self._channels.clear()
        self._origins.clear()
        self._rays.clear()
        self._poses.clear()
        self._orders.clear()

    def update(self, cloud: PointCloud, body: BodyPose) -> TerrainFeature | None:
        """Add one scan taken at ``body`` (world pose) and return the current estimate.

        Returns None until ``min_scans`` scans are in, or when the ground ahead is not seen
        well enough to say. An empty or malformed cloud raises and leaves the history as it was.
        """
        if not isinstance(cloud, PointCloud):
            raise InvalidInputError(f"update() takes a PointCloud, got {type(cloud).__name__}")
        if not isinstance(body, BodyPose):
            raise InvalidInputError(f"update() takes a BodyPose, got {type(body).__name__}")
        cloud.require_points("TerrainFeatureExtractor.update")
        if len(cloud.points) >= 2 and _products_agree():
            band = float(self.config.band)
            R, p = body.rotation, body.position
            head = np.array([math.cos(body.rpy[2]), math.sin(body.rpy[2])])
            pts, chans, org, rng, dirs, order = _ingest_pass(
                cloud.points, cloud.channels, band, R, p, cloud.origin, head
            )
        else:
            pts, chans, org, rng, dirs = self._ingest_numpy(cloud, body, self.config.band)
            order = np.arange(len(pts))
        self._points.append(pts)
        self._orders.append(order)
        self._channels.append(chans)
        self._origins.append(org)
        self._rays.append((rng, dirs))
        self._poses.append(body)
        if len(self._points) < self.config.min_scans:
            return None
        return self.estimate()

    def estimate(self, body: BodyPose | None = None) -> TerrainFeature | None:
        """The estimate from the stored scans, relative to ``body`` (default: the latest pose)."""
        if not self._poses:
            return None
        ref = body or self._poses[-1]
        yaw = float(ref.rpy[2])
        head = np.array([math.cos(yaw), math.sin(yaw)])
        # every scan's points and rays in one array each: one product each for all of them
        # (numpy's matrix-vector product gives each row the same value however many rows)
        pts = np.concatenate(self._points)
        dirs = np.concatenate([d for _, d in self._rays])
        origins = np.array(self._origins)
        if len(pts) >= 2 and _products_agree():
            u_all, ray_u, origin_u = _heading_pass(pts, dirs, origins, ref.position, head)
        else:
            u_all, ray_u = along_heading(pts, ref.position, head), dirs[:, :2] @ head
            origin_u = np.array([(org[:2] - ref.position[:2]) @ head for org in origins])
        ranges = np.concatenate([r for r, _ in self._rays])
        channels = np.concatenate(self._channels)
        lens = np.array([len(p) for p in self._points], dtype=np.intp)
        lo, hi = self.config.window
        # per scan, its points in the window by distance ahead: u, z, ray u, ray z, range
        pooled, chans, counts = np.empty((5, len(u_all))), np.empty(len(u_all), np.intp), lens * 0
        hint = np.concatenate(self._orders)
        n = _pool_pass(
            u_all, lens, lo, hi, pts, dirs, ray_u, ranges, channels, hint, counts, pooled, chans
        )
        if n < 0:  # two points of a scan equally far ahead: numpy's argsort orders them
            n = self._pool_numpy(
                u_all, lens, pts, dirs, ray_u, ranges, channels, counts, pooled, chans
            )
        u_sel, z_sel, ray_u, ray_z, ranges = pooled[:, :n]
        scans = _Scans(
            u_sel, z_sel, ranges, ray_u, ray_z, chans[:n], counts, (origin_u, origins[:, 2].copy())
        )
        return self._classify(scans)

    @staticmethod
    def _ingest_numpy(
        cloud: PointCloud, body: BodyPose, band_width: float
    ) -> tuple[FloatArray, NDArray[np.intp], FloatArray, FloatArray, FloatArray]:
        """:func:`_ingest_pass` in numpy: the reading the pass is held to, and the path for a
        cloud of one point (a product of one row, which numpy computes otherwise) or where
        :func:`_products_agree` says no."""
        band = np.abs(cloud.points[:, 1]) <= band_width
        pts = cloud.to_world(body)[band]
        org = body.points_to_world(cloud.origin)
        ray = pts - org
        rng = np.linalg.norm(ray, axis=1)
        return pts, cloud.channels[band], org, rng, ray / np.maximum(rng, 1e-12)[:, None]

    def _pool_numpy(
        self,
        u_all: FloatArray,
        lens: NDArray[np.intp],
        pts: FloatArray,
        dirs: FloatArray,
        ray_u: FloatArray,
        ranges: FloatArray,
        channels: NDArray[np.intp],
        counts: NDArray[np.intp],
        pooled: FloatArray,
        chans: NDArray[np.intp],
    ) -> int:
        """:func:`_pool_pass` in numpy (each scan's points in the window ordered by
        ``np.argsort``): the reading the pass is held to, and the path where a scan has two
        points equally far ahead, which numpy's sort orders by its own algorithm."""
        lo, hi = self.config.window
        picks, start = [], 0
        keep = np.flatnonzero((u_all >= lo) & (u_all <= hi))  # the points in the window
        ends = np.searchsorted(keep, np.cumsum(lens))
        for end in ends.tolist():
            k = keep[start:end]
            picks.append(k[np.argsort(u_all[k])])
            start = end
        counts[:] = [len(p) for p in picks]
        sel = np.concatenate(picks)
        n = len(sel)
        pooled[:, :n] = u_all[sel], pts[sel, 2], ray_u[sel], dirs[sel, 2], ranges[sel]
        chans[:n] = channels[sel]
        return n

    # ------------------------------------------------------------------ the recognizer
    def _classify(self, scans: _Scans) -> TerrainFeature | None:
        c = self.config
        n_scans = len(scans)
        u, z = scans.u, scans.z
        if len(u) < 10:
            return None
        address = gelsd_address()
        nb = -1
        if address:
            bu, bz, res = np.empty(len(u)), np.empty(len(u)), np.empty(len(u))
            flags, out = np.empty(len(u), dtype=np.int8), np.empty(2)
            cfg = self._pass_cfg()[1]
            nb = _profile_pass(address, u, z, cfg, c.persistence, bu, bz, res, flags, out)
        if nb < 0:  # (where the pass cannot answer)
            got = self._profile_numpy(u, z)
            if got is None:
                return None
            bu, bz, res, flags, g, a = got
        elif nb == 0:
            return None
        else:
            bu, bz, res, flags = bu[:nb], bz[:nb], res[:nb], flags[: nb - 1]
            g, a = float(out[0]), float(out[1])
        p = c.persistence
        # the bins in order, from one with a gap or a run to the next (a run that is not a
        # feature skips its p bins)
        k = 0
        for e in np.flatnonzero(flags).tolist():
            if e < k:
                continue
            k = e
            if flags[k] == _GAP:
                if self._is_shadow(scans, bu[k], bu[k + 1]):
                    # a shadow means a drop: what lies past it, or unknown — never flat
                    return self._drop(scans, bu, res, k, a, g, n_scans)
                k += 1
            else:
                found = self._rise(scans, u, z, bu, bz, res, k, a, g, n_scans)
                if found is not None:
                    return found
                k += p
        if bu[-1] < c.window[1] - 0.15 and np.all(np.abs(res[-3:]) <= c.jump_threshold):
            return None  # level ground ends well inside the window: a drop too deep to see
        if g != 0.0:
            ang = self._slope_angle(bu, bz, scans)
            if abs(ang) > c.slope_threshold:
                return self._feature(TerrainKind.SLOPE, angle=ang, distance=0.0, scans=n_scans)
        return self._feature(TerrainKind.FLAT, scans=n_scans)

    def _profile_numpy(
        self, u: FloatArray, z: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.int8], float, float] | None:
        """:func:`_profile_pass` in numpy, line by line (the reading the pass is held to,
        and the path for what it hands back): the bins' u, z and residuals, each bin's flag
        (:data:`_GAP`, :data:`_RUN` or 0; one fewer than the bins), the reference line's
        gradient and intercept; None where too few bins lie near."""
        c = self.config
        lo = float(u.min())
        idx = np.floor((u - lo) / c.bin_size).astype(np.intp)
        cnt = np.bincount(idx)
        okb = cnt > 0
        bu = (np.bincount(idx, u) / np.maximum(cnt, 1))[okb]
        bz = (np.bincount(idx, z) / np.maximum(cnt, 1))[okb]
        near = bu <= bu[0] + c.near_length
        if near.sum() < 4:
            return None
        g, a = line_fit(bu[near], bz[near])
        if abs(math.atan(g)) < 2.0 * c.slope_threshold:  # level: no extrapolated gradient error
            g, a = 0.0, _median(bz[near])
        res = bz - (a + g * bu)
        # departures in order: a shadow (gap) or a deviation lasting `persistence` bins; the
        # first that reads as a feature wins
        p = c.persistence
        big = np.abs(res) > c.jump_threshold
        # per bin, both tests at once: a gap after it (the ground level before it), and a
        # deviation from it lasting p bins, all on one side
        gap = (np.diff(bu) > c.gap_threshold) & (np.abs(res[:-1]) <= c.jump_threshold)
        run = np.zeros(len(bu) - 1, dtype=bool)
        if p <= len(bu):
            # every window of p bins all big and of one sign: all big and above the line, or
            # all big and below it (a big residual is never zero)
            lasting = _all_in_windows(big & (res > 0), p) | _all_in_windows(big & (res < 0), p)
            run[: len(lasting)] = lasting[: len(run)]
        flags = np.where(gap, _GAP, np.where(run, _RUN, 0)).astype(np.int8)
        return bu, bz, res, flags, g, a

    def _is_shadow(self, scans: _Scans, u_a: float, u_b: float) -> bool:
        """Whether the hole (u_a, u_b) in the pooled data is a shadow, not sparse rays.

        In each scan that sees past it, the hole must be wider than twice that scan's own ray
        spacing just before it; a majority of such scans must agree. One compiled pass
        (:func:`_shadow_pass`) computes what :meth:`_is_shadow_numpy`'s lines do.
        """
        return bool(_shadow_pass(scans.u, scans.counts, u_a, u_b, float(self.config.gap_threshold)))

    def _is_shadow_numpy(self, scans: _Scans, u_a: float, u_b: float) -> bool:
        """:meth:`_is_shadow` in numpy, line by line: the reading the pass is held to."""
        votes = []
        for s in scans.each:
            before = s.u[s.u <= u_a + 1e-9]
            after = s.u[s.u >= u_b - 1e-9]
            if len(before) < 4 or len(after) == 0:
                continue
            spacing = _median(np.diff(before[-5:]))
            votes.append(after[0] - before[-1] > max(self.config.gap_threshold, 2.0 * spacing))
        return len(votes) > 0 and 2 * sum(votes) > len(votes)

    def _drop(
        self,
        scans: _Scans,
        bu: FloatArray,
        res: FloatArray,
        k: int,
        a: float,
        g: float,
        n_scans: int,
    ) -> TerrainFeature | None:
        """A shadow after bin k: trench if the ground comes back to the reference level.

        One compiled pass (:func:`_drop_pass`) computes what :meth:`_drop_numpy`'s lines do,
        to the bit; what it hands back is answered in numpy."""
        address = gelsd_address()
        if address:
            out = np.zeros(3)
            cfg = self._pass_cfg()[2]
            ou, oz = scans.origins
            found = _drop_pass(
                address, scans.u, scans.z, scans.counts, ou, oz, bu, res, k, a, g, cfg,
                *scans.rays, out,
            )  # fmt: skip
            if found == _NONE:
                return None
            w, d, x = float(out[0]), float(out[1]), float(out[2])
            if found == _TRENCH:
                return self._feature(
                    TerrainKind.TRENCH, width=w, depth=d, distance=x, scans=n_scans
                )
            if found == _STEP_DOWN:
                return self._feature(TerrainKind.STEP_DOWN, height=w, distance=d, scans=n_scans)
            if found == _SLOPE:
                return self._feature(TerrainKind.SLOPE, angle=w, distance=d, scans=n_scans)
        return self._drop_numpy(scans, bu, res, k, a, g, n_scans)

    def _drop_numpy(
        self,
        scans: _Scans,
        bu: FloatArray,
        res: FloatArray,
        k: int,
        a: float,
        g: float,
        n_scans: int,
    ) -> TerrainFeature | None:
        """:meth:`_drop` in numpy, line by line: the reading the compiled pass is held to, and
        the path for what it hands back."""
        c = self.config
        gap_start, gap_end = bu[k], bu[k + 1]
        after = bu > gap_start
        ra, ua = res[after], bu[after]
        # back at the reference level: on the reference line, or (on a slope's top, where the
        # line keeps rising past the near rim) level with the near rim; one test where the
        # line is level (g = 0)
        rl = ra + g * (ua - gap_start)
        level = (np.abs(ra) <= c.jump_threshold) | (np.abs(rl) <= c.jump_threshold)
        # the far rim: first bin back at level that is followed by more level ground
        back = None
        for i in range(len(ra) - 2):
            if level[i] and level[i + 1] and level[i + 2]:
                back = i
                break
        A_k, B_k = [], []
        depth = float(
            -min(0.0, float(ra[: back if back is not None else len(ra)].min(initial=0.0)))
        )
        for s in scans.each:
            r = s.z - (a + g * s.u)
            beyond = s.u >= gap_end - c.bin_size
            if not beyond.any():
                continue
            # every ray that lands past the shadow passed over the rim: where it crosses the
            # ground level is an upper bound on A, exact whatever the range noise (the ray's
            # direction is known exactly)
            du, dz = s.ray_u[beyond], s.ray_z[beyond]
            down = dz < -1e-6
            if down.any():
                # crossing of the reference line z = a + g·u
                t = (a + g * s.origin_u - s.origin_z) / (dz[down] - g * du[down])
                A_k.append(float(np.min(s.origin_u + t * du[down])))
            if back is not None:
                rim = np.abs(r + g * (s.u - gap_start)) <= c.jump_threshold
                far = s.u[beyond & ((np.abs(r) <= c.jump_threshold) | rim)]
                if len(far):
                    # the far rim: the nearest level returns past the shadow; their median
                    # resists the range noise that drags a plain minimum toward the sensor
                    B_k.append(_median(np.sort(far)[:5]))
        if not A_k:
            return None
        A = float(np.min(A_k))  # the tightest bound over the K scans
        if back is not None and B_k:
            B = _median(B_k)
            return self._feature(
                TerrainKind.TRENCH, width=B - A, depth=depth, distance=A, scans=n_scans
            )
        sel = (ua > gap_end) & (ua < gap_end + 0.25)
        low = ra[sel]
        if len(low) < 3:
            return None
        if len(low) >= 6:
            grad = line_fit(ua[sel], ra[sel])[0]
            if abs(math.atan(grad + g)) > max(2.0 * c.slope_threshold, math.radians(5.0)):
                # ground keeps falling past the shadow: a downhill slope seen over its top edge
                angle = self._refine_along_rays(math.atan(grad + g), gap_end, gap_end + 0.25, scans)
                return self._feature(TerrainKind.SLOPE, angle=angle, distance=A, scans=n_scans)
        # the drop at the rim A: the level beyond against the reference line there (on a
        # slope's top the line keeps rising, and the residuals past the shadow would add
        # that rise to the drop)
        H = _median(low + g * (ua[sel] - A))
        if H > -c.jump_threshold:
            return None
        return self._feature(TerrainKind.STEP_DOWN, height=H, distance=A, scans=n_scans)

    def _rise(
        self,
        scans: _Scans,
        u: FloatArray,
        z: FloatArray,
        bu: FloatArray,
        bz: FloatArray,
        res: FloatArray,
        k: int,
        a: float,
        g: float,
        n_scans: int,
    ) -> TerrainFeature | None:
        """A lasting departure at bin k without a shadow: a step up (abrupt) or a slope.

        One compiled pass (:func:`_rise_pass`) computes what :meth:`_rise_numpy`'s lines do,
        to the bit; what it hands back (a line fit short of full rank, a slope solve numpy
        must make) is answered in numpy."""
        address = gelsd_address()
        if address:
            out = np.empty(2)
            found = _rise_pass(
                address,
                u,
                z,
                bu,
                bz,
                float(res[-1]),
                k,
                a,
                g,
                self._pass_cfg()[0],
                scans.counts,
                *scans.rays,
                out,
            )
            if found == _NONE:
                return None
            if found == _STEP_UP:
                return self._feature(
                    TerrainKind.STEP_UP, height=float(out[0]), distance=float(out[1]), scans=n_scans
                )
            if found == _SLOPE:
                return self._feature(
                    TerrainKind.SLOPE, angle=float(out[0]), distance=float(out[1]), scans=n_scans
                )
        return self._rise_numpy(scans, u, z, bu, bz, res, k, a, g, n_scans)

    def _pass_cfg(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The thresholds the passes read, made once per config object.

        :func:`_rise_pass`'s: the riser length, the slope threshold, the jump threshold, the
        slope spacing, the planarity bound, tan(2 · slope threshold), 60° (the steepest
        slope before a wall). :func:`_profile_pass`'s: the bin size, the near length, the
        slope, jump and gap thresholds. :func:`_drop_pass`'s: the jump threshold, the bin
        size, max(2 · slope threshold, 5°)."""
        c = self.config
        if self._cfg[0] is not c:
            t = c.slope_threshold
            rise = (c.riser_length, t, c.jump_threshold, c.slope_spacing, c.planarity)
            profile = (c.bin_size, c.near_length, t, c.jump_threshold, c.gap_threshold)
            drop = (c.jump_threshold, c.bin_size, max(2.0 * t, math.radians(5.0)))
            self._cfg = (
                c,
                np.array([*rise, math.tan(2.0 * t), math.radians(60.0)]),
                np.array(profile),
                np.array(drop),
            )
        return self._cfg[1], self._cfg[2], self._cfg[3]

    def _rise_numpy(
        self,
        scans: _Scans,
        u: FloatArray,
        z: FloatArray,
        bu: FloatArray,
        bz: FloatArray,
        res: FloatArray,
        k: int,
        a: float,
        g: float,
        n_scans: int,
    ) -> TerrainFeature | None:
        """:meth:`_rise` in numpy, line by line: the reading the compiled pass is held to, and
        the path for what it hands back."""
        c = self.config
        u0 = bu[k]
        rr = z - (a + g * u)  # raw points' height above the reference line
        near_top = (u >= u0 + c.riser_length) & (u <= u0 + 0.25)
        if near_top.sum() < 5 and ((bu >= u0) & (bu <= u0 + 0.12)).sum() < 5:
            return None
        # a level top past a slope (a step up at the slope's top): heights above the reference
        # line where the riser stands (u0, then the edge), not above that line extended; only
        # where the ground rises there in the world too (a line fitted across an edge slopes
        # without a slope)
        before = (u >= u0 - 0.05) & (u < u0)
        level_top = (
            g != 0.0
            and near_top.sum() >= 5
            and before.sum() >= 3
            and abs(line_fit(u[near_top], z[near_top])[0]) < math.tan(2.0 * c.slope_threshold)
            and _median(z[near_top]) - _median(z[before]) > c.jump_threshold
        )
        if level_top:
            rr = rr + g * (u - u0)
        far = rr[(u >= u0 + c.riser_length) & (u <= u0 + 0.12)]
        r_far = _median(far) if len(far) else float(res[-1])
        r_riser = rr[(u >= u0) & (u <= u0 + c.riser_length)]
        abrupt = len(r_riser) > 0 and np.max(np.abs(r_riser)) >= 0.75 * abs(r_far)
        # a level top: the points past the riser are flat relative to the reference
        flat_top = near_top.sum() >= 5 and abs(line_fit(u[near_top], rr[near_top])[0]) < math.tan(
            2.0 * c.slope_threshold
        )
        if abrupt and flat_top and r_far > 0:
            top_pts = rr[near_top]
            H = float(np.mean(top_pts))  # eq. 1–2: heights above the ground, averaged
            riser = (rr > 0.25 * H) & (rr < 0.75 * H) & (u < u0 + c.riser_length + 0.02)
            edge = _median(u[riser]) if riser.sum() >= 3 else float(u0)
            if level_top:
                H -= g * (edge - u0)
            if H < c.jump_threshold:
                return None
            return self._feature(TerrainKind.STEP_UP, height=float(H), distance=edge, scans=n_scans)
        # slope: the run from u0 to the next break
        seg = bu >= u0
        angle = self._slope_angle(bu[seg], bz[seg], scans)
        if abrupt and r_far > 0 and angle > math.radians(60.0):
            # a wall whose top the lidar cannot see: a step at least as high as seen
            H = float(np.max(rr[u >= u0]))
            return self._feature(TerrainKind.STEP_UP, height=H, distance=float(u0), scans=n_scans)
        gs, as_ = line_fit(bu[seg][: max(8, seg.sum() // 2)], bz[seg][: max(8, seg.sum() // 2)])
        start = (as_ - a) / (g - gs) if abs(g - gs) > 1e-6 else float(u0)
        if abs(angle - math.atan(g)) < c.slope_threshold or abs(angle) < c.slope_threshold:
            return None
        return self._feature(TerrainKind.SLOPE, angle=angle, distance=float(start), scans=n_scans)

    def _slope_angle(self, bu: FloatArray, bz: FloatArray, scans: _Scans) -> float:
        """Eq. 4–5 on the profile resampled every ``slope_spacing`` metres, then refined.

        Eq. 4 keeps the triples j, k, l that lie on one plane and eq. 5 averages their
        segment slopes. Range noise moves lidar points along their rays, which biases any fit
        of z against the (noisy) u low by up to a degree at 30°; so the plane through the
        triples' span is refitted to the measured ranges along the rays (Gauss–Newton, the
        maximum-likelihood fit for Gaussian range noise), starting from the eq. 5 angle.

        One compiled pass (:func:`_slope_angle_pass`) computes what
        :meth:`_slope_angle_numpy`'s lines do, to the bit; the cases it hands back (no
        triple on one plane, a solve numpy must make, input numpy rejects) finish in numpy.
        """
        c = self.config
        address = gelsd_address()
        if address and len(bu) >= 3:
            out = np.empty(3)
            code = _slope_angle_pass(
                address, bu, bz, c.slope_spacing, c.planarity, scans.counts, *scans.rays, out
            )
            if code == 0:
                return float(out[0])
            if code == 1:
                return math.atan(line_fit(bu, bz)[0])
            if code == 2:
                return self._refine_along_rays(float(out[0]), out[1], out[2], scans)
        return self._slope_angle_numpy(bu, bz, scans)

    def _slope_angle_numpy(self, bu: FloatArray, bz: FloatArray, scans: _Scans) -> float:
        """:meth:`_slope_angle` in numpy, line by line: the reading the compiled pass is held
        to, and the path for what it hands back."""
        c = self.config
        if len(bu) < 3:
            return math.atan(line_fit(bu, bz)[0]) if len(bu) >= 2 else 0.0
        step = c.slope_spacing
        edges = np.arange(bu[0], bu[-1] + step, step)
        idx = np.digitize(bu, edges) - 1
        cnt = np.bincount(idx)
        ok = cnt > 0
        xs = (np.bincount(idx, bu) / np.maximum(cnt, 1))[ok]
        zs = (np.bincount(idx, bz) / np.maximum(cnt, 1))[ok]
        angles = []
        span = [math.inf, -math.inf]
        for j in range(len(xs) - 2):
            xj, xk, xl = xs[j], xs[j + 1], xs[j + 2]
            dz1, dz2 = zs[j + 1] - zs[j], zs[j + 2] - zs[j + 1]
            if abs(dz1 - dz2) < c.planarity:  # eq. 4: j, k, l lie on one plane
                # eq. 5: mean of the two segment slopes
                angles.append(0.5 * (math.atan(dz1 / (xk - xj)) + math.atan(dz2 / (xl - xk))))
                span = [min(span[0], xj), max(span[1], xl)]
        if not angles:
            return math.atan(line_fit(bu, bz)[0])
        eq5 = float(np.mean(angles))
        return self._refine_along_rays(eq5, span[0], span[1], scans)

    @staticmethod
    def _refine_along_rays(angle: float, u_lo: float, u_hi: float, scans: _Scans) -> float:
        """Fit z = a + m·u to ranges along rays over [u_lo, u_hi]; return atan(m)."""
        u, *rays = scans.rays
        sel = (u >= u_lo - 0.03) & (u <= u_hi + 0.03)
        Uo, Zo, r, du, dz = (v[sel] for v in rays)
        if len(r) < 6:
            return angle
        m = math.tan(angle)
        pu, pz = Uo + r * du, Zo + r * dz
        a = _median(pz - m * pu)
        # keep the rays whose predicted hit on the first-guess plane lies in the span: choosing
        # by the measured (noisy) u would keep the points pushed toward a steeper line
        t0 = (a + m * Uo - Zo) / (dz - m * du)
        inner = (Uo + t0 * du >= u_lo + 0.01) & (Uo + t0 * du <= u_hi - 0.01)
        if inner.sum() < 6:
            return angle
        Uo, Zo, r, du, dz = Uo[inner], Zo[inner], r[inner], du[inner], dz[inner]
        address = gelsd_address()
        plane = np.empty(2)
        if address and _gauss_newton(address, Uo, Zo, r, du, dz, a, m, plane):
            return math.atan(plane[1])
        J, minus_e = np.empty((len(r), 2)), np.empty(len(r))
        for _ in range(10):
            _gauss_newton_system(Uo, Zo, r, du, dz, a, m, J, minus_e)
            step = lstsq(J, minus_e)
            a += float(step[0])
            m += float(step[1])
            if abs(step[1]) < 1e-9:
                break
        return math.atan(m)

    def _feature(self, kind: TerrainKind, **kw: float) -> TerrainFeature:
        lim = self.limits
        if kind is TerrainKind.SLOPE:
            ok = abs(kw.get("angle", 0.0)) <= lim.max_slope
        elif kind in (TerrainKind.STEP_UP, TerrainKind.STEP_DOWN):
            ok = abs(kw.get("height", 0.0)) <= lim.max_step_height
        elif kind is TerrainKind.TRENCH:
            ok = kw.get("width", 0.0) <= lim.max_trench_width
        else:
            ok = True
        scans = int(kw.pop("scans", 0))
        return TerrainFeature(kind=kind, traversable=bool(ok), scans=scans, **kw)


def walk_and_recognize(
    extractor: TerrainFeatureExtractor,
    lidar: Lidar,
    terrain: Terrain,
    stop_distance: float,
    *,
    start_x: float = 0.0,
    step: float = 0.02,
    height: float = NOMINAL_BODY_HEIGHT,
) -> TerrainFeature | None:
    """Walk the body along +x from ``start_x`` until the terrain's first feature is
    ``stop_distance`` [m] ahead, scanning every ``step`` [m]; return the last estimate.

    The body keeps ``height`` [m] above the ground under it, level. Used by the tests and
    the recognition benchmark.
    """
    feats = terrain.features
    walk = max(extractor.config.scans, extractor.config.min_scans) * step
    first = feats[0].get("start") if feats else None
    target = float(first) if first is not None else start_x + stop_distance + walk
    # start far enough back for K scans before stopping
    x = min(start_x, target - stop_distance - (extractor.config.scans - 1) * step)
    last = None
    while x <= target - stop_distance + 1e-9:
        body = BodyPose(position=(x, 0.0, terrain.height_at(x, 0.0) + height))
        last = extractor.update(lidar.scan(terrain, body), body)
        x += step
    return last
