"""Compiled loops (numba) for the hot paths that numpy runs as many small passes.

A kernel here is the same arithmetic as the numpy code it stands for, in the same order: no
fast-math, so every result is IEEE's (numba keeps floating-point expressions as written),
and the tests hold each kernel to a numpy reading of its rule, to the bit. Elementary
functions (``cos``, ``sin``) are evaluated in numpy by the callers and passed in, so a kernel
never rounds one differently from numpy.

Kernels are compiled at their first call and cached beside their module (``__pycache__``,
or numba's user-wide cache where that is read-only): some 4 s for the three in all on this
2-core machine, once per install; a process that finds the cache loads them in
milliseconds.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

__all__ = ["helper", "kernel"]

_F = TypeVar("_F", bound=Callable[..., Any])

_OPTIONS: dict[str, Any] = {"cache": True, "nogil": True, "error_model": "numpy"}


def kernel(fn: _F) -> _F:
    """``numba.njit`` with the project's settings: cached, exact floating point, numpy's
    division semantics (a float divided by zero is ±inf or NaN, not an exception)."""
    return cast(_F, numba.njit(**_OPTIONS)(fn))


def helper(fn: _F) -> _F:
    """A :func:`kernel` that kernels call in their inner loops: inlined into each caller
    (numba's ``inline="always"``), so a call passes no arrays by reference count."""
    return cast(_F, numba.njit(inline="always", **_OPTIONS)(fn))
