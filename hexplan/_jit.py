"""Compiled loops (numba) for the hot paths that numpy runs as many small passes.

A kernel here is the same arithmetic as the numpy code it stands for, in the same order: no
fast-math, so every result is IEEE's (numba keeps floating-point expressions as written),
and the tests hold each kernel to a numpy reading of its rule, to the bit. Where numpy would:

- elementary functions (``sin``, ``cos``, ``atan``, ``atan2``, ``hypot``) are the C
  library's, as numpy's float64 loops call them without AVX-512 (``hexplan.pinned`` turns
  numpy's AVX-512 loops off; numba's SVML, which rounds them otherwise, too);
- a matrix product of two or more rows by a 3 × 3 matrix is :func:`fma`'s chain from zero,
  ``fma(a2, b2, fma(a1, b1, fma(a0, b0, 0)))`` per entry, as numpy's OpenBLAS computes it
  with its Haswell kernels (``hexplan.pinned`` holds it to them); a single row (a vector
  times a matrix, OpenBLAS's gemv) is the plain sum from zero, ``((0 + a0·b0) + a1·b1) +
  a2·b2``. Starting from zero matters only for the sign of a zero result.

Two kinds of kernel stand apart. :func:`reassociating_kernel` may reorder sums (the gait
network's compiled pass, :mod:`hexplan.rl.inference`, whose results are torch's only to
rounding and are used only where rounding cannot matter). :func:`call_c` calls a C function
by its address from a kernel: numpy's own LAPACK (:mod:`hexplan._lstsq`), so that a kernel
solves a least-squares problem as ``np.linalg.lstsq`` does, to the bit.

Kernels are compiled at their first call and cached beside their module (``__pycache__``,
or numba's user-wide cache where that is read-only), once per install: compiled one after
another in one process, the slope demo's first run on a fresh install takes some 90 s on this
2-core machine against 19 s once its kernels are cached; with :mod:`hexplan.warm` compiling
those it needs later on the other core, some 60 s. A process that finds the cache loads them
in milliseconds.

numba drops a kernel's cache when the kernel's own file changes, not when a helper it
inlined from another module does (a known limit of its cache), so an edited
``bilinear_at`` would leave the grid pass running the old one. Importing this module
therefore compares one stamp of every source that uses it with the stamp beside the caches
and, where they differ, removes hexplan's cached kernels (:func:`drop_stale_kernels`).
"""

from __future__ import annotations

import hashlib
import math
import os
import pickle
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

try:
    import fcntl
except ImportError:  # not POSIX: numba's cache as it is
    fcntl = None  # type: ignore[assignment]

import numba
from numba import types
from numba.extending import intrinsic

__all__ = [
    "call_c",
    "call_fortran",
    "fma",
    "helper",
    "is_cached",
    "kernel",
    "load_word",
    "prefetch",
    "py_hypot",
    "reassociating_kernel",
]

_F = TypeVar("_F", bound=Callable[..., Any])

_OPTIONS: dict[str, Any] = {"cache": True, "nogil": True, "error_model": "numpy"}

#: The stamp's file, in the package's own cache folder.
STAMP = Path("__pycache__") / "numba-sources.sha256"


def _sources_stamp(*roots: Path) -> str:
    """SHA-256 of the names and bytes of every source under ``roots`` that uses this module
    (the kernels and the helpers they inline)."""
    h = hashlib.sha256()
    for k, root in enumerate(roots):
        for path in sorted(root.rglob("*.py")):
            text = path.read_bytes()
            if b"_jit" in text:
                h.update(f"{k}:{path.relative_to(root).as_posix()}".encode() + b"\0" + text)
    return h.hexdigest()


def drop_stale_kernels(root: Path, *inlined: Path) -> bool:
    """Remove the cached kernels under ``root`` (numba's ``.nbi`` and ``.nbc`` files) unless
    the stamp of its sources, and of those under ``inlined`` (folders whose helpers its kernels
    inline: a test suite's kernels inline the package's), is the one they were compiled from;
    True where it removed them. The next call of each kernel compiles it again. Nothing fails
    where the folder is read-only (an installed package's sources do not change; numba caches
    it elsewhere)."""
    stamp = _sources_stamp(root, *inlined)
    try:
        if (root / STAMP).read_text() == stamp:
            return False
    except OSError:
        pass
    for cached in [*root.rglob("__pycache__/*.nbi"), *root.rglob("__pycache__/*.nbc")]:
        try:
            cached.unlink()
        except OSError:
            pass
    try:
        (root / STAMP).parent.mkdir(exist_ok=True)
        (root / STAMP).write_text(stamp)
    except OSError:
        pass
    return True


drop_stale_kernels(Path(__file__).parent)


def is_cached(fn: Any) -> bool:
    """Whether numba's cache holds ``fn`` (a kernel) compiled from its current source, for
    at least one signature (False where its cache cannot be read)."""
    try:
        return bool(fn._cache._cache_file._load_index())
    except (AttributeError, OSError, EOFError, pickle.UnpicklingError):
        return False


def _one_writer(save: Callable[..., None]) -> Callable[..., None]:
    """numba's ``IndexDataCacheFile.save`` holding an exclusive lock on its cache folder
    (``numba-index.lock`` there) while it reads the index, names the new data file and
    writes both. Without it, two processes that compile two signatures of one kernel at once
    (the warm run beside a first run, ``validate --jobs 2`` on a fresh install) each read the
    index without the other's entry and both name their code ``.1.nbc``: the index kept
    names one's code for the other's signature (numba issue 10128)."""

    def locked(self: Any, key: Any, data: Any) -> None:
        try:
            lock = open(os.path.join(self._cache_path, "numba-index.lock"), "ab")
        except OSError:  # a folder numba cannot write either: its save fails as it would
            return save(self, key, data)
        with lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
            except OSError:  # a file system without locks (some network ones): as numba's
                pass
            return save(self, key, data)

    locked.__wrapped__ = save  # type: ignore[attr-defined]
    return locked


def _lock_cache_index() -> None:
    from numba.core import caching

    cls: Any = caching.IndexDataCacheFile
    if fcntl is not None and not hasattr(cls.save, "__wrapped__"):
        cls.save = _one_writer(cls.save)


_lock_cache_index()


def kernel(fn: _F) -> _F:
    """``numba.njit`` with the project's settings: cached, exact floating point, numpy's
    division semantics (a float divided by zero is ±inf or NaN, not an exception)."""
    return cast(_F, numba.njit(**_OPTIONS)(fn))


def reassociating_kernel(fn: _F) -> _F:
    """A :func:`kernel` that may reorder its sums and fuse its products (LLVM's ``reassoc``
    and ``contract``: vectorized reductions and FMA), for a kernel whose results are *not*
    held to numpy's or torch's bits: :mod:`hexplan.rl.inference`'s network pass, whose
    rankings stand only where no round-off could change them. inf and NaN keep IEEE's
    meaning (no ``nnan`` / ``ninf``)."""
    return cast(_F, numba.njit(**_OPTIONS, fastmath={"reassoc", "contract"})(fn))


def helper(fn: _F) -> _F:
    """A :func:`kernel` that kernels call in their inner loops: inlined into each caller
    (numba's ``inline="always"``), so a call passes no arrays by reference count."""
    return cast(_F, numba.njit(inline="always", **_OPTIONS)(fn))


@intrinsic
def _fma(typingctx: Any, a: Any, b: Any, c: Any) -> Any:
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        import llvmlite.ir as ir

        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen


_fma_call = cast(Any, _fma)  # typed by numba from (a, b, c); mypy sees the typing context


@helper
def fma(a: float, b: float, c: float) -> float:
    """a·b + c rounded once (IEEE's fused multiply-add; the FMA instruction where the CPU
    has it, the C library's fma elsewhere), inside kernels."""
    r: float = _fma_call(a, b, c)
    return r


#: Veltkamp's splitting constant for doubles, 2**27 + 1.
_T27 = 134217729.0


@helper
def _two_sum_into(csum: float, frac: float, x: float) -> tuple[float, float]:
    """``csum += x`` with its rounding error added to ``frac`` (``vector_norm``'s steps)."""
    s = csum + x
    return s, frac + ((csum - s) + x)


@helper
def py_hypot(a: float, b: float) -> float:
    """Python's ``math.hypot(a, b)`` to the bit, inside kernels: CPython 3.11's
    ``vector_norm`` for two coordinates (Modules/mathmodule.c), in its operations and order.
    The larger is scaled into [0.5, 1) by a power of two, each square is split by
    Veltkamp-Dekker and summed with its rounding errors, and the square root gets one
    differential correction; where the larger is subnormal, both are divided by it instead.
    The C library's ``hypot`` (numba's ``math.hypot``) rounds otherwise in about one call of
    170. An infinity wins over a NaN, as in Python. (CPython 3.12 changed the algorithm: the
    tests hold this to the running interpreter's ``math.hypot``.)"""
    x0, x1 = abs(a), abs(b)
    big = 0.0
    if x0 > big:
        big = x0
    if x1 > big:
        big = x1
    if math.isinf(big):
        return big
    if math.isnan(x0) or math.isnan(x1):
        return math.nan
    if big == 0.0:
        return big
    e = math.frexp(big)[1]
    csum, frac1, frac2, frac3 = 1.0, 0.0, 0.0, 0.0
    if e >= -1023:
        scale = math.ldexp(1.0, -e)
        for v in (x0, x1):
            x = v * scale
            t = x * _T27
            hi = t - (t - x)
            lo = x - hi
            csum, frac1 = _two_sum_into(csum, frac1, hi * hi)
            csum, frac2 = _two_sum_into(csum, frac2, 2.0 * hi * lo)
            frac3 += lo * lo
        h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
        t = h * _T27
        hi = t - (t - h)
        lo = h - hi
        csum, frac1 = _two_sum_into(csum, frac1, -hi * hi)
        csum, frac2 = _two_sum_into(csum, frac2, -2.0 * hi * lo)
        csum, frac3 = _two_sum_into(csum, frac3, -lo * lo)
        x = csum - 1.0 + (frac1 + frac2 + frac3)
        return (h + x / (2.0 * h)) / scale
    for v in (x0, x1):  # ldexp(1.0, -e) would overflow: divide by the larger instead
        x = v / big
        csum, frac1 = _two_sum_into(csum, frac1, x * x)
    return big * math.sqrt(csum - 1.0 + frac1)


@intrinsic
def _prefetch(typingctx: Any, array: Any, index: Any) -> Any:
    if not (isinstance(array, types.Array) and array.ndim == 1 and array.layout == "C"):
        return None
    if not isinstance(index, types.Integer):
        return None
    sig = types.void(array, index)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        import llvmlite.ir as ir
        from numba.core import cgutils as _cgutils

        cgutils: Any = _cgutils  # untyped

        ary = context.make_array(signature.args[0])(context, builder, args[0])
        ptr = cgutils.get_item_pointer(
            context, builder, signature.args[0], ary, [args[1]], wraparound=False
        )
        i8p, i32 = ir.IntType(8).as_pointer(), ir.IntType(32)
        fn = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]), "llvm.prefetch.p0"
        )
        # a read, kept in every cache level, of data
        builder.call(fn, [builder.bitcast(ptr, i8p), i32(0), i32(3), i32(1)])
        return context.get_dummy_value()

    return sig, codegen


_prefetch_call = cast(Any, _prefetch)


@helper
def prefetch(array: Any, index: int) -> None:
    """Ask the CPU to bring ``array[index]``'s cache line in (a 1-D contiguous array; the
    caller keeps the index on it) while the kernel goes on: a hint, which reads nothing into
    the kernel and changes nothing. A kernel that samples many terrains (the grid pass) asks
    for the next square's heights while it works on this one: they come from the L3 cache
    instead of on demand."""
    _prefetch_call(array, index)


@intrinsic
def _call_c(typingctx: Any, address: Any, arrays: Any) -> Any:
    if not isinstance(address, types.Integer) or not isinstance(arrays, types.BaseTuple):
        return None
    if not all(isinstance(a, types.Array) and a.layout in "CF" for a in arrays):  # type: ignore[attr-defined]
        return None
    sig = types.void(address, arrays)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        import llvmlite.ir as ir

        byte_ptr = ir.IntType(8).as_pointer()
        pointers = []
        for k, ty in enumerate(signature.args[1]):
            array = context.make_array(ty)(context, builder, builder.extract_value(args[1], k))
            pointers.append(builder.bitcast(array.data, byte_ptr))
        fnty = ir.FunctionType(ir.VoidType(), [byte_ptr] * len(pointers))
        builder.call(builder.inttoptr(args[0], fnty.as_pointer()), pointers)
        return context.get_dummy_value()

    return sig, codegen


_call_c_call = cast(Any, _call_c)


@intrinsic
def _call_fortran(typingctx: Any, address: Any, chars: Any, arrays: Any) -> Any:
    if not isinstance(address, types.Integer):
        return None
    if not (isinstance(chars, types.BaseTuple) and isinstance(arrays, types.BaseTuple)):
        return None
    both: list[Any] = [*cast(Any, chars), *cast(Any, arrays)]
    if not all(isinstance(a, types.Array) and a.layout in "CF" for a in both):
        return None
    sig = types.void(address, chars, arrays)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        import llvmlite.ir as ir

        byte_ptr, size = ir.IntType(8).as_pointer(), ir.IntType(64)
        pointers = []
        for group, tys in ((args[1], signature.args[1]), (args[2], signature.args[2])):
            for k, ty in enumerate(tys):
                array = context.make_array(ty)(context, builder, builder.extract_value(group, k))
                pointers.append(builder.bitcast(array.data, byte_ptr))
        lengths = [ir.Constant(size, 1)] * len(signature.args[1])
        fnty = ir.FunctionType(ir.VoidType(), [byte_ptr] * len(pointers) + [size] * len(lengths))
        builder.call(builder.inttoptr(args[0], fnty.as_pointer()), pointers + lengths)
        return context.get_dummy_value()

    return sig, codegen


_call_fortran_call = cast(Any, _call_fortran)


@intrinsic
def _load_word(typingctx: Any, address: Any, index: Any) -> Any:
    if not (isinstance(address, types.Integer) and isinstance(index, types.Integer)):
        return None
    sig = types.int64(address, index)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        import llvmlite.ir as ir

        word = ir.IntType(64)
        base = builder.inttoptr(args[0], word.as_pointer())
        return builder.load(builder.gep(base, [builder.sext(args[1], word)]))

    return sig, codegen


_load_word_call = cast(Any, _load_word)


@helper
def load_word(address: int, index: int) -> int:
    """The ``index``-th 64-bit integer of the table at ``address`` (a numpy int64 array's
    data, kept alive by its owner), inside kernels: how a kernel is handed several C
    functions' addresses in one argument (:mod:`hexplan._lstsq`'s LAPACK routines)."""
    word: int = _load_word_call(address, index)
    return word


@helper
def call_fortran(address: int, chars: tuple[Any, ...], arrays: tuple[Any, ...]) -> None:
    """Call the Fortran routine at ``address`` as :func:`call_c` does, for a routine whose
    first arguments are one-letter strings (LAPACK's SIDE, TRANS, UPLO, ...): ``chars`` are
    those (one-byte uint8 arrays, before ``arrays``), and each gets its hidden length, 1,
    passed by value after every pointer, as gfortran's calling convention has it."""
    _call_fortran_call(address, chars, arrays)


@helper
def call_c(address: int, arrays: tuple[Any, ...]) -> None:
    """Call the C function at ``address`` (e.g. ``ctypes.cast(fn, c_void_p).value``, passed
    in as an argument: a kernel that held a ctypes function as a global could not be
    cached) with a pointer to each array's data (contiguous arrays), as Fortran's calling
    convention passes every argument: LAPACK's routines, with their integers and scalars in
    one-element arrays. The arrays stay alive through the call (they are its arguments)."""
    _call_c_call(address, arrays)
