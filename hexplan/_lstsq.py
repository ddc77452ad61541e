"""numpy's least squares and straight-line fit, bit for bit, without their wrappers' overhead.

The terrain recognizer fits some twenty small least-squares problems a planning cycle (its
Gauss–Newton refinement along the lidar's rays, and its line fits). ``np.linalg.lstsq``
spends some 20 µs of its ~35 µs on one such problem in its Python checks and conversions,
``np.polyfit`` some 60 µs of ~80 µs; the LAPACK call beneath both is numpy's own
``_umath_linalg.lstsq``. :func:`lstsq` and :func:`line_fit` call it with the same arrays and
the same ``rcond``, so they return the same bits (the tests hold them to numpy's, on random
and on degenerate problems); anything they do not cover goes to numpy's own functions.

Where numpy's own LAPACK is found (the OpenBLAS its wheels bundle, ``numpy.libs``), the call
goes to its ``dgelsd`` from a compiled kernel (:func:`gelsd`) instead of through the ufunc:
the same routine with what the ufunc gives it (a column-major copy of ``a``, ``b`` in a
buffer of max(m, n) rows, the workspace LAPACK's own query asks for), so the same bits, in
half the time, and callable from other kernels (the recognizer's Gauss–Newton loop runs in
one). The first use checks it against the ufunc on a few problems and keeps the ufunc if any
bit differs; elsewhere (another numpy build) the ufunc is used.
"""

from __future__ import annotations

import ctypes
import glob
import math
import os
import warnings

import numpy as np
from numpy.linalg import _umath_linalg

from hexplan._jit import call_c, kernel
from hexplan._validation import FloatArray

__all__ = ["EPS", "gelsd", "gelsd_address", "line_fit", "line_fit_into", "lstsq", "openblas_core"]

#: float64's machine epsilon (numpy's lstsq and polyfit scale their ``rcond`` by it).
EPS = float(np.finfo(np.float64).eps)


def _openblas_paths() -> list[str]:
    """Where numpy's wheels keep their bundled OpenBLAS (Linux, then macOS)."""
    base = os.path.dirname(np.__file__)
    paths = glob.glob(os.path.join(base, "..", "numpy.libs", "libscipy_openblas64_*"))
    return paths + glob.glob(os.path.join(base, ".dylibs", "libscipy_openblas64_*"))


def openblas_core() -> str:
    """The CPU kernels numpy's bundled OpenBLAS runs here ("Haswell", "SkylakeX", ...), or ""
    where it is not found: the kernels decide how its matrix products round."""
    for path in _openblas_paths():
        try:
            fn = ctypes.CDLL(path).scipy_openblas_get_corename64_
        except (OSError, AttributeError):
            continue
        fn.restype = ctypes.c_char_p
        return bytes(fn() or b"").decode()
    return ""


def _find_gelsd() -> int:
    """The address of numpy's bundled LAPACK ``dgelsd`` (64-bit integers), or 0."""
    for path in _openblas_paths():
        try:
            fn = ctypes.CDLL(path).scipy_dgelsd_64_
        except (OSError, AttributeError):
            continue
        return int(ctypes.cast(fn, ctypes.c_void_p).value or 0)
    return 0


@kernel
def gelsd(address: int, a: FloatArray, b: FloatArray, rcond: float, x: FloatArray) -> int:
    """LAPACK's ``dgelsd`` at ``address`` (:func:`gelsd_address`) on a (m, n) and b (m,), as
    numpy's ufunc calls it: the least-squares solution into x (n,); returns the rank, or
    -1 where LAPACK reports an error (numpy raises there)."""
    m, n = a.shape
    A = np.asfortranarray(a)  # a copy, column-major, as the ufunc linearizes it
    B = np.zeros(max(m, n))
    B[:m] = b
    S = np.empty(max(min(m, n), 1))
    ints = np.empty(8, dtype=np.int64)  # M, N, NRHS, LDA, LDB, RANK, LWORK, INFO
    M, N, NRHS, LDA, LDB = ints[0:1], ints[1:2], ints[2:3], ints[3:4], ints[4:5]
    RANK, LWORK, INFO = ints[5:6], ints[6:7], ints[7:8]
    M[0], N[0], NRHS[0], LDA[0], LDB[0], LWORK[0] = m, n, 1, max(m, 1), max(m, n, 1), -1
    RCOND = np.array([rcond])
    size, isize = np.empty(1), np.empty(1, dtype=np.int64)
    call_c(address, (M, N, NRHS, A, LDA, B, LDB, S, RCOND, RANK, size, LWORK, isize, INFO))
    if INFO[0] != 0:
        return -1
    LWORK[0] = int(size[0])
    work, iwork = np.empty(max(LWORK[0], 1)), np.empty(max(isize[0], 1), dtype=np.int64)
    call_c(address, (M, N, NRHS, A, LDA, B, LDB, S, RCOND, RANK, work, LWORK, iwork, INFO))
    if INFO[0] != 0:
        return -1
    x[:] = B[:n]
    return int(RANK[0])


_checked: list[int] = []  # the address once checked (0: the ufunc)


def gelsd_address() -> int:
    """The address :func:`gelsd` calls (numpy's own ``dgelsd``), or 0 where it is not found or
    did not give the ufunc's bits on the first use's check problems (then the ufunc serves)."""
    if not _checked:
        address = _find_gelsd()
        if address:
            rng = np.random.default_rng(0)
            for m, n in ((1, 2), (2, 2), (7, 2), (40, 2), (300, 2), (5, 3)):
                a, b = rng.standard_normal((m, n)), rng.standard_normal(m)
                if m == 7:
                    a[:, 1] = 2.0 * a[:, 0]  # rank one
                x = np.empty(n)
                rank = gelsd(address, a, b, EPS * max(m, n), x)
                want = _ufunc(a, b, EPS * max(m, n))
                if want is None or rank != want[1] or x.tobytes() != want[0].tobytes():
                    address = 0
                    break
        _checked.append(address)
    return _checked[0]


def _ufunc(a: FloatArray, b: FloatArray, rcond: float) -> tuple[FloatArray, int] | None:
    """numpy's ufunc's solution and rank (None where it reports an error)."""
    with np.errstate(all="ignore"):  # numpy's wrapper turns "invalid" into LinAlgError
        x, _, rank, _ = _umath_linalg.lstsq(a, b[:, None], rcond, signature="ddd->ddid")
    if not np.isfinite(x).all():
        return None
    out: FloatArray = x[:, 0]
    return out, int(rank)


def _solve(a: FloatArray, b: FloatArray, rcond: float) -> tuple[FloatArray, int] | None:
    """LAPACK's least-squares solution (n,) of a (m, n) float64 ``a`` and b (m,), and the
    rank; None where numpy's wrapper would do more than call it (raise, or pad)."""
    if a.ndim != 2 or b.ndim != 1 or a.dtype != np.float64 or b.dtype != np.float64:
        return None
    m, n = a.shape
    if m == 0 or n == 0 or b.shape[0] != m:
        return None
    address = gelsd_address()
    if not address:
        return _ufunc(a, b, rcond)
    x = np.empty(n)
    rank = gelsd(address, a, b, rcond, x)
    if rank < 0 or not np.isfinite(x).all():
        return None  # (numpy's own call then raises, or returns what it returns)
    return x, rank


def lstsq(a: FloatArray, b: FloatArray, rcond: float | None = None) -> FloatArray:
    """``np.linalg.lstsq(a, b, rcond)[0]``, bit for bit, for a (m, n) and b (m,)."""
    rc = EPS * max(a.shape[-2:], default=0) if rcond is None else float(rcond)
    got = _solve(a, b, rc)
    if got is None:
        return np.asarray(np.linalg.lstsq(a, b, rcond=rcond)[0], dtype=np.float64)
    return got[0]


@kernel
def line_fit_into(address: int, x: FloatArray, y: FloatArray, out: FloatArray) -> int:
    """:func:`line_fit`'s numpy lines in one pass for float64 x and y (n,): polyfit's
    Vandermonde matrix, its columns scaled by their norms (``(lhs * lhs).sum(axis=0)``: a
    reduction across rows, which numpy adds in row order), LAPACK's solve (:func:`gelsd`) and
    the unscaling, (slope, intercept) into ``out``. Returns the rank, or -1 where numpy's own
    polyfit must answer (a column's norm not positive, LAPACK's error, a result not finite)."""
    n = x.shape[0]
    lhs = np.empty((n, 2))
    b = np.empty(n)
    s0, s1 = 0.0, 0.0
    for i in range(n):
        xi = x[i] + 0.0  # (polyfit's own conversion: -0.0 becomes +0.0)
        lhs[i, 0], lhs[i, 1], b[i] = xi, 1.0, y[i] + 0.0
        s0 += xi * xi
        s1 += 1.0
    scale0, scale1 = math.sqrt(s0), math.sqrt(s1)
    if not (scale0 > 0.0 and scale1 > 0.0):
        return -1
    for i in range(n):
        lhs[i, 0] /= scale0
        lhs[i, 1] /= scale1
    c = np.empty(2)
    rank = gelsd(address, lhs, b, n * EPS, c)
    if rank < 0 or not (math.isfinite(c[0]) and math.isfinite(c[1])):
        return -1
    out[0], out[1] = c[0] / scale0, c[1] / scale1
    return rank


def line_fit(x: FloatArray, y: FloatArray) -> tuple[float, float]:
    """``np.polyfit(x, y, 1)`` as (slope, intercept), bit for bit, for 1-D x and y of one
    length: the same Vandermonde matrix, column scaling and LAPACK call, and the same
    ``RankWarning`` when the fit is poorly conditioned (all x equal)."""
    xa, ya = np.asarray(x), np.asarray(y)
    address = gelsd_address()
    if (
        address
        and xa.ndim == 1
        and ya.ndim == 1
        and xa.dtype == np.float64
        and ya.dtype == np.float64
        and 0 < len(xa) == len(ya)
    ):
        out = np.empty(2)
        rank = line_fit_into(address, xa, ya, out)
        if rank >= 0:
            if rank != 2:
                warnings.warn(
                    "Polyfit may be poorly conditioned", np.exceptions.RankWarning, stacklevel=2
                )
            return float(out[0]), float(out[1])
    xa = xa + 0.0  # (polyfit's own conversion: -0.0 becomes +0.0)
    ya = ya + 0.0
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
    got = _solve(lhs, ya, len(xa) * EPS)
    if got is None:
        c0, c1 = np.polyfit(xa, ya, 1)
        return float(c0), float(c1)
    c, rank = got
    c = c / scale
    if rank != 2:
        warnings.warn("Polyfit may be poorly conditioned", np.exceptions.RankWarning, stacklevel=2)
    return float(c[0]), float(c[1])
