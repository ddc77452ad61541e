"""The compiled kernels' own intrinsics (hexplan._jit): fused multiply-add, prefetch,
Python's hypot, a table's words, and calls of C and Fortran routines by address; and their
cache (stale kernels dropped, the index written one process at a time)."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexplan._jit import (
    STAMP,
    call_fortran,
    drop_stale_kernels,
    fma,
    is_cached,
    kernel,
    load_word,
    prefetch,
    py_hypot,
)


@kernel
def _prefetched_sum(a: np.ndarray, ahead: int) -> float:
    total = 0.0
    for i in range(a.size):
        prefetch(a, min(i + ahead, a.size - 1))
        total += a[i]
    return total


@kernel
def _words(address: int, n: int) -> np.ndarray:
    out = np.empty(n, dtype=np.int64)
    for k in range(n):
        out[k] = load_word(address, k)
    return out


@kernel
def _dlaset(
    address: int, uplo: int, m: int, n: int, alpha: float, beta: float, a: np.ndarray
) -> None:
    ints = np.array([m, n, a.shape[0]], dtype=np.int64)
    values = np.array([alpha, beta])
    letter = np.array([uplo], dtype=np.uint8)
    call_fortran(address, (letter,), (ints[0:1], ints[1:2], values[0:1], values[1:2], a, ints[2:3]))


@kernel
def _fma_of(a: float, b: float, c: float) -> float:
    return fma(a, b, c)


@kernel
def _py_hypot_of(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    for i in range(a.size):
        out[i] = py_hypot(a[i], b[i])


def _hypot_pairs(a: np.ndarray, b: np.ndarray) -> None:
    out = np.empty_like(a)
    _py_hypot_of(a, b, out)
    want = np.array([math.hypot(x, y) for x, y in zip(a.tolist(), b.tolist(), strict=True)])
    np.testing.assert_array_equal(out, want)  # NaN where NaN
    np.testing.assert_array_equal(np.signbit(out), np.signbit(want))


@settings(deadline=None)  # the first example compiles the kernel
@given(a=st.floats(allow_nan=True, allow_infinity=True), b=st.floats())
def test_py_hypot_is_pythons_hypot(a: float, b: float) -> None:
    _hypot_pairs(np.array([a, b]), np.array([b, a]))


def test_py_hypot_is_pythons_hypot_where_the_c_library_is_not() -> None:
    """Many pairs at every scale, subnormals and ratios to 1e-17 included: the C library's
    hypot differs from Python's on some tens of them, this one on none."""
    rng = np.random.default_rng(5)
    a = rng.normal(size=60_000) * 10.0 ** rng.integers(-310, 300, size=60_000)
    b = a * rng.normal(size=60_000) * 10.0 ** rng.integers(-17, 1, size=60_000)
    libm = np.hypot(a, b)
    assert (
        libm != [math.hypot(x, y) for x, y in zip(a.tolist(), b.tolist(), strict=True)]
    ).sum() > 10
    _hypot_pairs(a, b)
    specials = np.array([0.0, -0.0, 5e-324, 2.2250738585072014e-308, 3.0, 4.0, math.inf,
                         -math.inf, math.nan, 1.7976931348623157e308])  # fmt: skip
    x, y = np.meshgrid(specials, specials)
    _hypot_pairs(x.ravel(), y.ravel())


def test_prefetch_reads_nothing_into_the_kernel() -> None:
    """A prefetch is a hint: the kernel's result is the plain loop's, wherever it points."""
    a = np.random.default_rng(0).normal(size=1_000)
    want = 0.0
    for v in a:
        want += v
    for ahead in (0, 1, 8, 64, 5_000):
        assert _prefetched_sum(a, ahead) == want


def test_prefetch_takes_one_dimensional_contiguous_arrays_only() -> None:
    with pytest.raises(numba.TypingError):
        _prefetched_sum(np.zeros((4, 4)), 1)
    with pytest.raises(numba.TypingError):
        _prefetched_sum(np.zeros(8)[::2], 1)


def test_fma_rounds_once() -> None:
    """a·b + c rounded once: (1 + 2⁻³⁰)² − 1 keeps the 2⁻⁶⁰ a product then a sum loses."""
    x = 1.0 + 2.0**-30
    assert _fma_of(x, x, -1.0) == 2.0**-29 + 2.0**-60
    assert x * x - 1.0 == 2.0**-29
    assert math.isnan(_fma_of(math.inf, 0.0, 1.0))


def test_cached_kernels_go_when_a_source_they_use_changes(tmp_path: Path) -> None:
    """numba checks only a kernel's own file; the stamp of every source that uses the
    kernels' module catches a helper edited in another (and ignores other sources)."""
    (tmp_path / "sub").mkdir()
    helper, other = tmp_path / "helpers.py", tmp_path / "sub" / "plain.py"
    helper.write_text("from hexplan._jit import helper\n")
    other.write_text("x = 1\n")
    cache = tmp_path / "sub" / "__pycache__"
    cache.mkdir()

    def cached() -> list[Path]:
        for name in ("k-1.py311.nbi", "k-1.py311.1.nbc"):
            (cache / name).write_bytes(b"")
        return sorted(cache.iterdir())

    files = cached()
    assert drop_stale_kernels(tmp_path)  # no stamp yet: dropped, stamped
    assert not any(f.exists() for f in files) and (tmp_path / STAMP).is_file()
    files = cached()
    assert not drop_stale_kernels(tmp_path)  # the same sources: kept
    other.write_text("x = 2\n")
    assert not drop_stale_kernels(tmp_path)  # a source that does not use them: kept
    assert all(f.exists() for f in files)
    helper.write_text("from hexplan._jit import helper\n# edited\n")
    assert drop_stale_kernels(tmp_path)  # a helper's source changed: dropped
    assert not any(f.exists() for f in files)


def test_cached_kernels_go_when_a_folder_they_inline_changes(tmp_path: Path) -> None:
    """A test suite's kernels inline the package's helpers: with the package named, an edit
    there drops the suite's caches too (and the suite's stamp ignores nothing of its own)."""
    suite, package = tmp_path / "tests", tmp_path / "pkg"
    for d in (suite / "__pycache__", package):
        d.mkdir(parents=True)
    (suite / "test_k.py").write_text("from hexplan._jit import kernel\n")
    helper = package / "helpers.py"
    helper.write_text("from hexplan._jit import helper\n")
    cached = suite / "__pycache__" / "test_k.k-3.py311.nbi"
    cached.write_bytes(b"")
    assert drop_stale_kernels(suite, package)  # no stamp yet
    cached.write_bytes(b"")
    assert not drop_stale_kernels(suite, package) and cached.exists()
    helper.write_text("from hexplan._jit import helper\n# edited\n")
    assert drop_stale_kernels(suite, package) and not cached.exists()
    cached.write_bytes(b"")
    assert not drop_stale_kernels(suite, package) and cached.exists()


def test_load_word_reads_a_tables_words() -> None:
    table = np.array([7, -1, 2**62, 0, 123456789], dtype=np.int64)
    np.testing.assert_array_equal(_words(table.ctypes.data, 5), table)


def test_call_fortran_passes_a_letter_and_its_length() -> None:
    """LAPACK's DLASET from numpy's bundled OpenBLAS, through :func:`call_fortran`: its
    UPLO letter is read (upper, lower or all), with the other arguments by reference."""
    from hexplan._lstsq import _find_lapack, _openblas_paths

    if not _find_lapack():
        pytest.skip("numpy's bundled LAPACK not found")
    import ctypes

    fn = ctypes.CDLL(_openblas_paths()[0]).scipy_dlaset_64_
    address = int(ctypes.cast(fn, ctypes.c_void_p).value or 0)
    for uplo, want in (("U", np.triu), ("L", np.tril)):
        a = np.asfortranarray(np.full((3, 3), 9.0))
        _dlaset(address, ord(uplo), 3, 3, 1.0, 2.0, a)
        off = want(np.ones((3, 3)), 1 if uplo == "U" else -1)
        np.testing.assert_array_equal(a, np.where(off > 0, 1.0, np.where(np.eye(3) > 0, 2.0, 9.0)))
    a = np.asfortranarray(np.zeros((2, 3)))
    _dlaset(address, ord("A"), 2, 3, 5.0, 6.0, a)
    np.testing.assert_array_equal(a, np.where(np.eye(2, 3) > 0, 6.0, 5.0))


def _racing_saves(save: Callable[..., None], folder: Path) -> dict[str, Any]:
    """Two writers of one kernel's cache index saving two signatures at once (each reads the
    index, then waits 0.2 s before naming its data file, as a long compile's end can meet
    another's); what a later reader finds for each signature."""
    from numba.core.caching import IndexDataCacheFile

    writers = [IndexDataCacheFile(str(folder), "k-1.py311", "stamp") for _ in range(2)]
    for w in writers:

        def slow(raw: Callable[[], dict[Any, str]] = w._load_index) -> dict[Any, str]:
            index = raw()
            time.sleep(0.2)
            return index

        w._load_index = slow  # type: ignore[method-assign]
    threads = [
        threading.Thread(target=save, args=(w, key, ("code of", key)))
        for w, key in zip(writers, ("a", "b"), strict=True)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    reader = IndexDataCacheFile(str(folder), "k-1.py311", "stamp")
    return {key: reader.load(key) for key in ("a", "b")}


def test_the_cache_index_takes_one_writer_at_a_time(tmp_path: Path) -> None:
    """numba's own save (kept as ``__wrapped__``) loses one of two signatures saved at once,
    both named ``.1.nbc``, and one's code can stand under the other's name (numba issue
    10128); hexplan's lock keeps each signature with its own code."""
    from numba.core.caching import IndexDataCacheFile

    save = IndexDataCacheFile.save
    raw = save.__wrapped__  # type: ignore[attr-defined]
    (tmp_path / "raw").mkdir()
    lost = _racing_saves(raw, tmp_path / "raw")
    assert None in lost.values()  # numba's alone: one signature lost
    (tmp_path / "locked").mkdir()
    found = _racing_saves(save, tmp_path / "locked")
    assert found == {"a": ("code of", "a"), "b": ("code of", "b")}
    assert (tmp_path / "locked" / "numba-index.lock").exists()


def test_a_cache_folder_without_locks_saves_as_numba_does(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Where the file system refuses the lock (ENOLCK), the kernel is saved all the same."""
    import errno

    from numba.core.caching import IndexDataCacheFile

    import hexplan._jit as jit

    def refuse(*_: object) -> None:
        raise OSError(errno.ENOLCK, "no locks available")

    monkeypatch.setattr(jit.fcntl, "flock", refuse)
    writer = IndexDataCacheFile(str(tmp_path), "k-1.py311", "stamp")
    writer.save("a", ("code of", "a"))
    assert IndexDataCacheFile(str(tmp_path), "k-1.py311", "stamp").load("a") == ("code of", "a")


def test_is_cached_sees_a_compiled_kernel() -> None:
    _prefetched_sum(np.ones(4), 1)
    assert is_cached(_prefetched_sum)
    assert not is_cached(math.sqrt)  # not a kernel
