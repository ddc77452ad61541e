"""The compiled kernels' own intrinsics (hexplan._jit): fused multiply-add and prefetch."""

from __future__ import annotations

import math
from pathlib import Path

import numba
import numpy as np
import pytest

from hexplan._jit import STAMP, drop_stale_kernels, fma, kernel, prefetch


@kernel
def _prefetched_sum(a: np.ndarray, ahead: int) -> float:
    total = 0.0
    for i in range(a.size):
        prefetch(a, min(i + ahead, a.size - 1))
        total += a[i]
    return total


@kernel
def _fma_of(a: float, b: float, c: float) -> float:
    return fma(a, b, c)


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
