"""Array checks shared by the dataclasses: shape, finiteness, read-only copies."""

from __future__ import annotations

import dataclasses
import math
import operator
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexplan._jit import kernel
from hexplan.errors import InvalidInputError, NonFiniteError, ShapeError

FloatArray = NDArray[np.float64]
StatusArray = NDArray[np.int8]


@kernel
def all_finite(a: FloatArray) -> bool:
    """Whether every entry of a 1-D float array is finite: ``np.isfinite(a).all()`` in one
    pass, without its temporary and reduction (most of its cost on a few entries)."""
    for v in a:
        if not math.isfinite(v):
            return False
    return True


def finite(a: Any) -> bool:
    """Whether every entry of an array of numbers (any shape) is finite: ``np.isfinite(a)
    .all()``, in one compiled pass over a flat float64 copy or view."""
    return bool(all_finite(np.asarray(a, dtype=np.float64).ravel()))


def _shape_text(shape: tuple[int | None, ...]) -> str:
    parts = ["N" if s is None else str(s) for s in shape]
    return "(" + ", ".join(parts) + ("," if len(parts) == 1 else "") + ")"


def as_float_array(
    name: str, value: Any, shape: tuple[int | None, ...], *, finite: bool = True
) -> FloatArray:
    """Return ``value`` as a new read-only float64 array of ``shape`` (``None`` = any length).

    Raises ShapeError or NonFiniteError naming ``name`` and the expected form.
    """
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ShapeError(
            f"{name} must be an array of numbers with shape {_shape_text(shape)}, got {value!r}"
        ) from e
    if arr.shape != shape and (
        arr.ndim != len(shape)
        or any(s is not None and s != a for s, a in zip(shape, arr.shape, strict=True))
    ):
        raise ShapeError(
            f"{name} must have shape {_shape_text(shape)}, got shape {_shape_text(arr.shape)}"
        )
    if finite and not all_finite(arr.reshape(-1)):
        bad = np.argwhere(~np.isfinite(arr))
        where = tuple(int(i) for i in bad[0]) if arr.ndim else ()
        raise NonFiniteError(
            f"{name} must be finite, got {arr[where] if where else arr} at index {where}"
        )
    arr.setflags(write=False)
    return arr


def as_batch_array(name: str, value: Any, tail: tuple[int, ...]) -> tuple[FloatArray, bool]:
    """Accept ``tail`` or ``(N, *tail)``; return the ``(N, *tail)`` array and whether it was batched."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape == tail:
        return as_float_array(name, arr, tail)[None], False
    return as_float_array(name, arr, (None, *tail)), True


def finite_scalar(name: str, value: Any, *, positive: bool = False, nonneg: bool = False) -> float:
    """Return ``value`` as a finite float, optionally > 0 or >= 0, else raise with ``name``."""
    try:
        x = float(value)
    except (TypeError, ValueError) as e:
        raise InvalidInputError(f"{name} must be a number, got {value!r}") from e
    if not math.isfinite(x):
        raise NonFiniteError(f"{name} must be finite, got {x}")
    if positive and x <= 0.0:
        raise InvalidInputError(f"{name} must be > 0, got {x}")
    if nonneg and x < 0.0:
        raise InvalidInputError(f"{name} must be >= 0, got {x}")
    return x


def _integer(name: str, value: Any, least: int) -> int:
    """``value`` as an int >= ``least`` (any integer type, not a bool), else raise."""
    try:
        k = operator.index(value)
    except TypeError:
        k = least - 1
    if isinstance(value, bool) or k < least:
        raise InvalidInputError(f"{name} must be an integer >= {least}, got {value!r}")
    return k


def positive_int(name: str, value: Any) -> int:
    """Return ``value`` as an int >= 1 (any integer type, not a bool), else raise with
    ``name``."""
    return _integer(name, value, 1)


def nonneg_int(name: str, value: Any) -> int:
    """Return ``value`` as an int >= 0 (any integer type, not a bool), else raise with
    ``name``."""
    return _integer(name, value, 0)


def one_or_more_of(what: str, names: tuple[str, ...], known: tuple[str, ...]) -> None:
    """Raise, naming ``what``, unless ``names`` holds one name or more, each of ``known``."""
    if not names or any(n not in known for n in names):
        raise InvalidInputError(f"{what} must be one or more of {known}, got {tuple(names)!r}")


def check_numbers(
    cfg: Any,
    *,
    positive: tuple[str, ...] = (),
    nonneg: tuple[str, ...] = (),
    counts: tuple[str, ...] = (),
    counts0: tuple[str, ...] = (),
) -> None:
    """A settings dataclass's numbers: none is NaN (nor a number in a tuple field); those
    named in ``positive`` finite and > 0, in ``nonneg`` >= 0 (inf allowed: "off" where a
    field says so), in ``counts`` integers >= 1 and in ``counts0`` integers >= 0. Raises
    naming ``Class.field``: a NaN setting otherwise fails every comparison it meets, so
    passes the checks and gives a silently wrong plan."""
    owner = type(cfg).__name__
    for name in positive:
        finite_scalar(f"{owner}.{name}", getattr(cfg, name), positive=True)
    for name in nonneg:
        v = getattr(cfg, name)
        if not v >= 0:
            raise InvalidInputError(f"{owner}.{name} must be >= 0, got {v!r}")
    for name in counts:
        positive_int(f"{owner}.{name}", getattr(cfg, name))
    for name in counts0:
        nonneg_int(f"{owner}.{name}", getattr(cfg, name))
    # then every other number: NaN passes any comparison written as `if x < 0: raise`
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        for x in v if isinstance(v, tuple) else (v,):
            if isinstance(x, float | np.floating) and math.isnan(x):
                raise NonFiniteError(f"{owner}.{f.name} must be a number, got {v!r}")
