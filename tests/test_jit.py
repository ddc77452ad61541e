"""The compiled kernels' own intrinsics (hexplan._jit): fused multiply-add and prefetch."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from hexplan._jit import fma, kernel, prefetch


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
