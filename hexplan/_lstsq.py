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

A problem of two columns (every fit of the recognizer's) takes dgelsd's own steps, called
one by one (:func:`_two_columns`: QR, Qᵀb, the bidiagonal reduction and its solve, each
LAPACK routine with dgelsd's arguments and workspace), without the two tests of every entry
for the largest magnitude and for NaN that dgelsd makes first (DLANGE, a function call per
entry: half of a solve's time at a few hundred rows) and without its workspace query: the
same bits in 40-60 % of the time from a hundred rows up. The largest entries are found in
the kernel instead; where dgelsd would scale the problem (an entry beyond its bounds), or
meets a NaN, dgelsd itself answers. These steps are used only where they pass the first
use's check as well.
"""

from __future__ import annotations

import ctypes
import glob
import math
import os
import warnings

import numpy as np
from numpy.linalg import _umath_linalg

from hexplan._jit import call_c, call_fortran, kernel, load_word
from hexplan._validation import FloatArray, finite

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


#: The LAPACK routines the kernels call (numpy's bundled OpenBLAS's), by their slot in
#: :data:`_TABLE`, and the slot of dgelsd's workspace size for two columns.
_ROUTINES = ("dgelsd", "dgeqrf", "dormqr", "dgebrd", "dormbr", "dlalsd")
_DGELSD, _DGEQRF, _DORMQR, _DGEBRD, _DORMBR, _DLALSD, _LWORK2 = range(7)

#: The table a kernel is handed (by its data's address, :func:`gelsd_address`): the
#: routines' addresses, then dgelsd's workspace for two columns (0: :func:`gelsd` calls
#: dgelsd itself for them too). Module-level, so its memory lives as long as the kernels.
_TABLE = np.zeros(8, dtype=np.int64)

#: dgelsd's bounds on the largest entry of A and of b (SMLNUM = DLAMCH('S') / DLAMCH('P'),
#: BIGNUM = 1 / SMLNUM): within them it scales neither.
_SMLNUM = float(np.finfo(np.float64).tiny) / EPS
_BIGNUM = 1.0 / _SMLNUM

#: dgelsd's bound (its ILAENV(9)) on the problems DLALSD solves directly.
_SMLSIZ = 25

#: What :func:`_two_columns` returns where dgelsd itself must answer.
_FULL = -2


def _find_lapack() -> dict[str, int]:
    """The addresses of numpy's bundled LAPACK routines (64-bit integers), by name: those of
    :data:`_ROUTINES` and ``dlamch`` its library has (none where it is not found)."""
    for path in _openblas_paths():
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        found = {}
        for name in (*_ROUTINES, "dlamch"):
            fn = getattr(lib, f"scipy_{name}_64_", None)
            if fn is not None:
                found[name] = int(ctypes.cast(fn, ctypes.c_void_p).value or 0)
        return found
    return {}


def _dlamch(address: int, which: bytes) -> float:
    """LAPACK's DLAMCH(which) (a machine constant), from the routine at ``address``."""
    proto = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_char_p, ctypes.c_size_t)
    return float(proto(address)(ctypes.c_char_p(which), 1))


@kernel
def _workspace(fn: int, m: int, n: int) -> int:
    """dgelsd's workspace query (LWORK = -1) at ``fn`` for a (m, n) problem with one right
    hand side: the LWORK it asks for, or -1 on an error."""
    ints = np.empty(8, dtype=np.int64)  # M, N, NRHS, LDA, LDB, RANK, LWORK, INFO
    ints[0], ints[1], ints[2], ints[3], ints[4], ints[6] = m, n, 1, max(m, 1), max(m, n, 1), -1
    A, B, S = np.empty(max(m * n, 1)), np.empty(max(m, n, 1)), np.empty(max(min(m, n), 1))
    size, isize, rcond = np.empty(1), np.empty(1, dtype=np.int64), np.array([-1.0])
    M, N, NRHS, LDA, LDB = ints[0:1], ints[1:2], ints[2:3], ints[3:4], ints[4:5]
    RANK, LWORK, INFO = ints[5:6], ints[6:7], ints[7:8]
    call_c(fn, (M, N, NRHS, A, LDA, B, LDB, S, rcond, RANK, size, LWORK, isize, INFO))
    return -1 if INFO[0] != 0 else int(size[0])


@kernel
def _dgelsd(fn: int, a: FloatArray, b: FloatArray, rcond: float, x: FloatArray) -> int:
    """LAPACK's ``dgelsd`` at ``fn`` on a (m, n) and b (m,), as numpy's ufunc calls it: the
    least-squares solution into x (n,); returns the rank, or -1 where LAPACK reports an
    error (numpy raises there)."""
    m, n = a.shape
    A = np.empty((n, m)).T  # column-major, as the ufunc linearizes it (a copy:
    for i in range(m):  # np.asfortranarray hands a column-major ``a`` itself on; a loop
        for j in range(n):  # compiles in a tenth of a slice assignment's time)
            A[i, j] = a[i, j]
    B = np.zeros(max(m, n))
    for i in range(m):
        B[i] = b[i]
    S = np.empty(max(min(m, n), 1))
    ints = np.empty(8, dtype=np.int64)  # M, N, NRHS, LDA, LDB, RANK, LWORK, INFO
    M, N, NRHS, LDA, LDB = ints[0:1], ints[1:2], ints[2:3], ints[3:4], ints[4:5]
    RANK, LWORK, INFO = ints[5:6], ints[6:7], ints[7:8]
    M[0], N[0], NRHS[0], LDA[0], LDB[0], LWORK[0] = m, n, 1, max(m, 1), max(m, n, 1), -1
    RCOND = np.array([rcond])
    size, isize = np.empty(1), np.empty(1, dtype=np.int64)
    call_c(fn, (M, N, NRHS, A, LDA, B, LDB, S, RCOND, RANK, size, LWORK, isize, INFO))
    if INFO[0] != 0:
        return -1
    LWORK[0] = int(size[0])
    work, iwork = np.empty(max(LWORK[0], 1)), np.empty(max(isize[0], 1), dtype=np.int64)
    call_c(fn, (M, N, NRHS, A, LDA, B, LDB, S, RCOND, RANK, work, LWORK, iwork, INFO))
    if INFO[0] != 0:
        return -1
    for j in range(n):
        x[j] = B[j]
    return int(RANK[0])


@kernel
def _two_columns(table: int, a: FloatArray, b: FloatArray, rcond: float, x: FloatArray) -> int:
    """dgelsd's own steps for a (m, 2) with m ≥ 3 (its path 1a: more rows than its
    threshold, ILAENV(6) = int(1.6·2) = 3), routine by routine with its arguments, its
    workspace and its offsets in it, so the same bits; less its two DLANGE calls (the
    largest |entry| of A and of b, which test each entry for NaN in a call of its own: half
    of a call's time at a few hundred rows) and its workspace query. The largest entries
    are found here: where dgelsd would scale A or b (an entry beyond its bounds, all of A
    zero, a NaN) it returns :data:`_FULL` and dgelsd itself answers. Else the rank, or -1
    where DLALSD reports an error (as dgelsd)."""
    m = a.shape[0]
    anrm, bnrm, nan = 0.0, 0.0, False
    for i in range(m):
        for j in range(2):
            t = abs(a[i, j])
            if t > anrm:
                anrm = t
            nan |= t != t
        t = abs(b[i])
        if t > bnrm:
            bnrm = t
        nan |= t != t
    if nan or not _SMLNUM <= anrm <= _BIGNUM:
        return _FULL
    if bnrm != 0.0 and not _SMLNUM <= bnrm <= _BIGNUM:
        return _FULL
    lwork = load_word(table, _LWORK2)
    A = np.empty((2, m)).T  # column-major, a copy
    for i in range(m):
        A[i, 0], A[i, 1] = a[i, 0], a[i, 1]
    B = b.copy()  # (max(m, n) = m rows)
    S = np.empty(2)
    work, iwork = np.empty(lwork), np.empty(22, dtype=np.int64)  # LIWORK = 3·2·0 + 11·2
    ints = np.empty(10, dtype=np.int64)
    M, N, NRHS, LDA, LDB = ints[0:1], ints[1:2], ints[2:3], ints[3:4], ints[4:5]
    MM, SMLSIZ, RANK, LW, INFO = ints[5:6], ints[6:7], ints[7:8], ints[8:9], ints[9:10]
    M[0], N[0], NRHS[0], LDA[0], LDB[0], MM[0], SMLSIZ[0] = m, 2, 1, m, m, 2, _SMLSIZ
    RCOND = np.array([rcond])
    letters = np.array([76, 84, 81, 80, 85, 78], dtype=np.uint8)  # L T Q P U N
    cL, cT, cQ, cP, cU, cN = (
        letters[0:1],
        letters[1:2],
        letters[2:3],
        letters[3:4],
        letters[4:5],
        letters[5:6],
    )
    # A = QR, then Qᵀ b (ITAU = 1, NWORK = ITAU + N)
    tau, rest = work[0:2], work[2:]
    LW[0] = lwork - 2
    call_c(load_word(table, _DGEQRF), (M, N, A, LDA, tau, rest, LW, INFO))
    call_fortran(
        load_word(table, _DORMQR), (cL, cT), (M, NRHS, N, A, LDA, tau, B, LDB, rest, LW, INFO)
    )
    A[1, 0] = 0.0  # zero out below R: DLASET('L', N-1, N-1, 0, 0, A(2, 1)) for N = 2
    # bidiagonalize R (IE = 1, ITAUQ = IE + N, ITAUP = ITAUQ + N, NWORK = ITAUP + N)
    e, tauq, taup, rest = work[0:2], work[2:4], work[4:6], work[6:]
    LW[0] = lwork - 6
    call_c(load_word(table, _DGEBRD), (MM, N, A, LDA, S, e, tauq, taup, rest, LW, INFO))
    call_fortran(
        load_word(table, _DORMBR), (cQ, cL, cT), (MM, NRHS, N, A, LDA, tauq, B, LDB, rest, LW, INFO)
    )
    call_fortran(
        load_word(table, _DLALSD),
        (cU,),
        (SMLSIZ, N, NRHS, S, e, B, LDB, RCOND, RANK, rest, iwork, INFO),
    )
    if INFO[0] != 0:
        return -1
    call_fortran(
        load_word(table, _DORMBR), (cP, cL, cN), (N, NRHS, N, A, LDA, taup, B, LDB, rest, LW, INFO)
    )
    x[0], x[1] = B[0], B[1]
    return int(RANK[0])


@kernel
def gelsd(address: int, a: FloatArray, b: FloatArray, rcond: float, x: FloatArray) -> int:
    """LAPACK's ``dgelsd`` (numpy's own, from the table at ``address``:
    :func:`gelsd_address`) on a (m, n) and b (m,), as numpy's ufunc calls it: the
    least-squares solution into x (n,); returns the rank, or -1 where LAPACK reports an
    error (numpy raises there). Two columns and three rows or more (every fit of the
    recognizer) take dgelsd's own steps without its norm tests (:func:`_two_columns`),
    where the table allows; the rest call dgelsd."""
    m, n = a.shape
    if n == 2 and m >= 3 and load_word(address, _LWORK2) > 0:
        rank = _two_columns(address, a, b, rcond, x)
        if rank != _FULL:
            return rank
    return _dgelsd(load_word(address, _DGELSD), a, b, rcond, x)


_checked: list[int] = []  # the address once checked (0: the ufunc)

#: The first use's check problems (rows, columns): dgelsd's other paths, and its path for
#: two columns from three rows up, a rank-one one (7) among them.
_CHECKS = ((1, 2), (2, 2), (3, 2), (4, 2), (7, 2), (40, 2), (300, 2), (5, 3), (2, 5))


def _agrees(address: int) -> bool:
    """Whether :func:`gelsd` at the table ``address`` gives the ufunc's bits and rank on
    :data:`_CHECKS`' random problems."""
    rng = np.random.default_rng(0)
    for m, n in _CHECKS:
        a, b = rng.standard_normal((m, n)), rng.standard_normal(m)
        if m == 7:
            a[:, 1] = 2.0 * a[:, 0]  # rank one
        x = np.empty(n)
        rank = gelsd(address, a, b, EPS * max(m, n), x)
        want = _ufunc(a, b, EPS * max(m, n))
        if want is None or rank != want[1] or x.tobytes() != want[0].tobytes():
            return False
    return True


def gelsd_address() -> int:
    """The address of the table :func:`gelsd` reads numpy's own LAPACK routines from, or 0
    where they are not found or did not give the ufunc's bits on the first use's check
    problems (then the ufunc serves). dgelsd's own steps for two columns
    (:func:`_two_columns`) are used where this LAPACK's constants and workspace are the
    ones they assume and they pass the same check; else dgelsd answers those too."""
    if not _checked:
        found = _find_lapack()
        address = 0
        steps = all(found.get(name) for name in (*_ROUTINES, "dlamch"))
        if found.get("dgelsd"):  # dgelsd alone serves; its steps need the rest
            _TABLE[: len(_ROUTINES)] = [found.get(name, 0) for name in _ROUTINES]
            _TABLE[_LWORK2] = 0
            address = int(_TABLE.ctypes.data)
            if not _agrees(address):
                address = 0
            elif steps:
                eps, tiny = _dlamch(found["dlamch"], b"P"), _dlamch(found["dlamch"], b"S")
                sizes = {_workspace(found["dgelsd"], m, 2) for m in (3, 64, 4096)}
                if eps == EPS and tiny / eps == _SMLNUM and len(sizes) == 1 and min(sizes) >= 6:
                    _TABLE[_LWORK2] = sizes.pop()
                    if not _agrees(address):
                        _TABLE[_LWORK2] = 0
        _checked.append(address)
    return _checked[0]


def _ufunc(a: FloatArray, b: FloatArray, rcond: float) -> tuple[FloatArray, int] | None:
    """numpy's ufunc's solution and rank (None where it reports an error)."""
    with np.errstate(all="ignore"):  # numpy's wrapper turns "invalid" into LinAlgError
        x, _, rank, _ = _umath_linalg.lstsq(a, b[:, None], rcond, signature="ddd->ddid")
    if not finite(x):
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
    if rank < 0 or not finite(x):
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
