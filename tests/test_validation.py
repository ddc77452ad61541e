"""The shared array checks (hexplan._validation): the compiled finiteness test, the copies."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hexplan._validation import all_finite, as_float_array, finite, finite_scalar
from hexplan.errors import NonFiniteError, ShapeError

_ENTRIES = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=300, deadline=None)
@given(
    hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0), elements=_ENTRIES),
    st.integers(1, 3),
)
def test_finite_answers_as_numpy(a: np.ndarray, stride: int) -> None:
    """Any shape, empty, 0-d, and strided views (not contiguous) read as numpy's test."""
    assert finite(a) == bool(np.isfinite(a).all())
    if a.ndim:
        view = a[::stride]
        assert finite(view) == bool(np.isfinite(view).all())
        flat = a.reshape(-1)[::stride]
        assert all_finite(np.ascontiguousarray(flat)) == bool(np.isfinite(flat).all())


def test_finite_reads_lists_ints_and_scalars() -> None:
    assert finite([1, 2, 3]) and finite(2.0) and finite(np.int64(5)) and finite([])
    assert not finite([1.0, float("nan")]) and not finite(float("-inf"))
    assert not finite(np.array([[0.0, 1.0], [np.inf, 2.0]])[:, 0])


def test_as_float_array_names_the_bad_entry_and_copies() -> None:
    src = np.zeros((2, 3))
    out = as_float_array("feet", src, (None, 3))
    src[0, 0] = 1.0
    assert out[0, 0] == 0.0 and not out.flags.writeable
    bad = np.zeros((2, 3))
    bad[1, 2] = np.nan
    with pytest.raises(NonFiniteError, match=r"feet must be finite, got nan at index \(1, 2\)"):
        as_float_array("feet", bad, (None, 3))
    with pytest.raises(ShapeError, match=r"feet must have shape \(N, 3\), got shape \(2, 2\)"):
        as_float_array("feet", np.zeros((2, 2)), (None, 3))
    assert as_float_array("x", [np.inf], (1,), finite=False)[0] == np.inf


def test_finite_scalar_checks() -> None:
    assert finite_scalar("r", "0.5") == 0.5
    with pytest.raises(NonFiniteError, match="r must be finite"):
        finite_scalar("r", float("nan"))
    with pytest.raises(ValueError, match="r must be > 0"):
        finite_scalar("r", 0.0, positive=True)
    with pytest.raises(ValueError, match="r must be >= 0"):
        finite_scalar("r", -1e-9, nonneg=True)
    with pytest.raises(ValueError, match="r must be a number"):
        finite_scalar("r", "a")
