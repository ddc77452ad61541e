"""numpy's least squares and straight-line fit, bit for bit, without their wrappers' overhead.

The terrain recognizer fits some twenty small least-squares problems a planning cycle (its
Gauss–Newton refinement along the lidar's rays, and its line fits). ``np.linalg.lstsq``
spends some 20 µs of its ~35 µs on one such problem in its Python checks and conversions,
``np.polyfit`` some 60 µs of ~80 µs; the LAPACK call beneath both is numpy's own
``_umath_linalg.lstsq``. :func:`lstsq` and :func:`line_fit` call it with the same arrays and
the same ``rcond``, so they return the same bits (the tests hold them to numpy's, on random
and on degenerate problems); anything they do not cover goes to numpy's own functions.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.linalg import _umath_linalg

from hexplan._validation import FloatArray

__all__ = ["line_fit", "lstsq"]

_EPS = float(np.finfo(np.float64).eps)


def _solve(a: FloatArray, b: FloatArray, rcond: float) -> tuple[FloatArray, int] | None:
    """LAPACK's least-squares solution (n,) of a (m, n) float64 ``a`` and b (m,), and the
    rank; None where numpy's wrapper would do more than call it (raise, or pad)."""
    if a.ndim != 2 or b.ndim != 1 or a.dtype != np.float64 or b.dtype != np.float64:
        return None
    m, n = a.shape
    if m == 0 or n == 0 or b.shape[0] != m:
        return None
    with np.errstate(all="ignore"):  # numpy's wrapper turns "invalid" into LinAlgError
        x, _, rank, _ = _umath_linalg.lstsq(a, b[:, None], rcond, signature="ddd->ddid")
    if not np.isfinite(x).all():
        return None  # (numpy's own call then raises, or returns what it returns)
    out: FloatArray = x[:, 0]
    return out, int(rank)


def lstsq(a: FloatArray, b: FloatArray, rcond: float | None = None) -> FloatArray:
    """``np.linalg.lstsq(a, b, rcond)[0]``, bit for bit, for a (m, n) and b (m,)."""
    rc = _EPS * max(a.shape[-2:], default=0) if rcond is None else float(rcond)
    got = _solve(a, b, rc)
    if got is None:
        return np.asarray(np.linalg.lstsq(a, b, rcond=rcond)[0], dtype=np.float64)
    return got[0]


def line_fit(x: FloatArray, y: FloatArray) -> tuple[float, float]:
    """``np.polyfit(x, y, 1)`` as (slope, intercept), bit for bit, for 1-D x and y of one
    length: the same Vandermonde matrix, column scaling and LAPACK call, and the same
    ``RankWarning`` when the fit is poorly conditioned (all x equal)."""
    xa = np.asarray(x) + 0.0  # (polyfit's own conversion: -0.0 becomes +0.0)
    ya = np.asarray(y) + 0.0
    if xa.ndim != 1 or ya.ndim != 1 or len(xa) == 0 or len(xa) != len(ya):
        c0, c1 = np.polyfit(xa, ya, 1)  # numpy's checks and errors
        return float(c0), float(c1)
    lhs = np.empty((len(xa), 2))
    lhs[:, 0] = xa
    lhs[:, 1] = 1.0
    scale = np.sqrt((lhs * lhs).sum(axis=0))
    if not (scale > 0).all():  # all x zero (polyfit raises), or not finite
        c0, c1 = np.polyfit(xa, ya, 1)
        return float(c0), float(c1)
    lhs /= scale
    got = _solve(lhs, ya, len(xa) * _EPS)
    if got is None:
        c0, c1 = np.polyfit(xa, ya, 1)
        return float(c0), float(c1)
    c, rank = got
    c = c / scale
    if rank != 2:
        warnings.warn("Polyfit may be poorly conditioned", np.exceptions.RankWarning, stacklevel=2)
    return float(c[0]), float(c[1])
