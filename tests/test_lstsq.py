"""hexplan._lstsq: numpy's least squares and line fit, bit for bit, and numpy's errors."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hexplan import _lstsq
from hexplan._lstsq import EPS, _ufunc, gelsd, gelsd_address, line_fit, lstsq

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None)
@given(
    st.integers(1, 40).flatmap(
        lambda m: st.tuples(
            arrays(np.float64, (m, 2), elements=finite), arrays(np.float64, (m,), elements=finite)
        )
    ),
    st.sampled_from([None, 1e-10, 0.5]),
)
def test_lstsq_is_numpys_to_the_bit(ab: tuple[np.ndarray, np.ndarray], rcond: float | None) -> None:
    a, b = ab
    want = np.linalg.lstsq(a, b, rcond=rcond)[0]
    np.testing.assert_array_equal(lstsq(a, b, rcond), want, strict=True)


@settings(max_examples=200, deadline=None)
@given(
    st.integers(2, 60).flatmap(
        lambda n: st.tuples(
            arrays(np.float64, (n,), elements=finite), arrays(np.float64, (n,), elements=finite)
        )
    )
)
def test_line_fit_is_polyfit_to_the_bit(xy: tuple[np.ndarray, np.ndarray]) -> None:
    x, y = xy
    with warnings.catch_warnings(record=True) as theirs:
        warnings.simplefilter("always")
        try:
            want = np.polyfit(x, y, 1)
        except np.linalg.LinAlgError:  # (all x zero: a column scaled by 0)
            with pytest.raises(np.linalg.LinAlgError):
                line_fit(x, y)
            return
    with warnings.catch_warnings(record=True) as ours:
        warnings.simplefilter("always")
        got = line_fit(x, y)
    assert got == (want[0], want[1])  # (floats: equal values, signs of zero aside)
    assert np.array_equal(np.signbit(got), np.signbit(want))
    assert [w.category for w in ours] == [w.category for w in theirs]  # the same RankWarning


def test_degenerate_and_bad_problems_behave_as_numpys() -> None:
    x = np.full(5, 0.3)  # all x equal: rank 1, polyfit's RankWarning and its least-norm fit
    y = np.arange(5.0)
    with pytest.warns(np.exceptions.RankWarning):
        want = np.polyfit(x, y, 1)
    with pytest.warns(np.exceptions.RankWarning):
        assert line_fit(x, y) == (want[0], want[1])
    assert line_fit(np.array([-0.0, 1.0]), np.array([0.0, 2.0])) == tuple(
        np.polyfit(np.array([-0.0, 1.0]), np.array([0.0, 2.0]), 1)
    )
    with pytest.raises(TypeError, match="non-empty"):
        line_fit(np.array([]), np.array([]))
    with pytest.raises(TypeError, match="same length"):
        line_fit(np.arange(3.0), np.arange(4.0))
    bad = np.array([[1.0, np.nan], [2.0, 1.0], [3.0, 0.0]])
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.lstsq(bad, np.ones(3), rcond=None)
    with pytest.raises(np.linalg.LinAlgError):
        lstsq(bad, np.ones(3))
    np.testing.assert_array_equal(  # an empty problem: numpy's own answer
        lstsq(np.zeros((0, 2)), np.zeros(0)), np.linalg.lstsq(np.zeros((0, 2)), np.zeros(0))[0]
    )


@settings(max_examples=150, deadline=None)
@given(
    st.tuples(st.integers(1, 600), st.integers(1, 3)).flatmap(
        lambda mn: st.tuples(
            arrays(np.float64, mn, elements=finite),
            arrays(np.float64, (mn[0],), elements=finite),
            st.booleans(),
        )
    ),
    st.sampled_from([None, 1e-10, 0.5]),
)
def test_the_compiled_call_is_numpys_ufunc_to_the_bit(
    abr: tuple[np.ndarray, np.ndarray, bool], rcond: float | None
) -> None:
    """numpy's own dgelsd called from a kernel: the ufunc's solution and rank, bit for bit,
    on tall, square and wide problems, rank-deficient ones among them."""
    address = gelsd_address()
    if not address:
        pytest.skip("numpy's bundled LAPACK not found: the ufunc serves")
    a, b, deficient = abr
    if deficient and a.shape[1] > 1:
        a[:, -1] = 3.0 * a[:, 0]
    rc = EPS * max(a.shape) if rcond is None else rcond
    want = _ufunc(a, b, rc)
    x = np.empty(a.shape[1])
    rank = gelsd(address, a, b, rc, x)
    assert want is not None and rank == want[1]
    np.testing.assert_array_equal(x, want[0], strict=True)


def test_the_ufunc_serves_where_the_compiled_call_is_off(monkeypatch: pytest.MonkeyPatch) -> None:
    """With no LAPACK address (another numpy build, or a failed first check) the ufunc gives
    the same bits."""
    rng = np.random.default_rng(4)
    a, b = rng.standard_normal((50, 2)), rng.standard_normal(50)
    x, y = rng.standard_normal(30), rng.standard_normal(30)
    got = lstsq(a, b), line_fit(x, y)
    monkeypatch.setattr("hexplan._lstsq._checked", [0])
    assert gelsd_address() == 0
    off = lstsq(a, b), line_fit(x, y)
    np.testing.assert_array_equal(got[0], off[0], strict=True)
    assert got[1] == off[1]


def _two_column_table() -> int:
    """The LAPACK table with its two-column workspace filled in (as the first use's check
    leaves it where the steps pass), so the steps are tested even where the check turned
    them off; skips where numpy's bundled LAPACK is not found."""
    address = gelsd_address()
    if not address:
        pytest.skip("numpy's bundled LAPACK not found: the ufunc serves")
    if not _lstsq._TABLE[_lstsq._LWORK2]:
        _lstsq._TABLE[_lstsq._LWORK2] = _lstsq._workspace(int(_lstsq._TABLE[0]), 64, 2)
    return address


def test_the_two_column_steps_pass_their_check_here() -> None:
    """With numpy's bundled LAPACK found, the first use's check keeps the two-column steps
    (their constants, workspace and bits are dgelsd's): the recognizer's fits take them."""
    if not gelsd_address():
        pytest.skip("numpy's bundled LAPACK not found: the ufunc serves")
    assert _lstsq._TABLE[_lstsq._LWORK2] == _lstsq._workspace(int(_lstsq._TABLE[0]), 300, 2)
    assert _lstsq._agrees(gelsd_address())


@settings(max_examples=200, deadline=None)
@given(
    st.integers(3, 700).flatmap(
        lambda m: st.tuples(
            arrays(np.float64, (m, 2), elements=finite),
            arrays(np.float64, (m,), elements=finite),
            st.sampled_from(["plain", "rank one", "a column of ones", "tiny", "huge", "zero"]),
            st.sampled_from([-12, 0, 150, 300]),
            st.booleans(),
        )
    ),
    st.sampled_from([None, 1e-10, 0.5]),
)
def test_two_columns_take_dgelsds_own_steps_to_the_bit(
    case: tuple[np.ndarray, np.ndarray, str, int, bool], rcond: float | None
) -> None:
    """dgelsd's steps for two columns without its norm tests (``_two_columns``) give
    dgelsd's own solution and rank, bit for bit, from three rows up, and leave the problem
    as it was: row- and column-major ``a``, rank one, a constant column, entries dgelsd
    would scale (tiny or huge: dgelsd itself answers those), an all-zero ``a`` or ``b``."""
    address = _two_column_table()
    a, b, kind, b_exp, column_major = case
    if kind == "rank one":
        a[:, 1] = 3.0 * a[:, 0]
    elif kind == "a column of ones":
        a[:, 1] = 1.0
    elif kind == "tiny":
        a *= 1e-300
    elif kind == "huge":
        a *= 1e305
    elif kind == "zero":
        a[:] = 0.0
    b = b * 10.0**b_exp
    if column_major:
        a = np.asfortranarray(a)
    before = a.copy(), b.copy()
    m = a.shape[0]
    rc = EPS * m if rcond is None else rcond
    want, got = np.empty(2), np.empty(2)
    rank = _lstsq._dgelsd(int(_lstsq._TABLE[_lstsq._DGELSD]), a, b, rc, want)
    steps = _lstsq._two_columns(address, a, b, rc, got)
    if steps == _lstsq._FULL:  # (where dgelsd would scale: it answers itself)
        anrm, bnrm = np.abs(a).max(), np.abs(b).max()
        lo, hi = _lstsq._SMLNUM, _lstsq._BIGNUM
        assert not lo <= anrm <= hi or (bnrm != 0 and not lo <= bnrm <= hi)
        assert gelsd(address, a, b, rc, got) == rank
    else:
        assert steps == rank
    np.testing.assert_array_equal(got, want, strict=True)
    np.testing.assert_array_equal(a, before[0], strict=True)
    np.testing.assert_array_equal(b, before[1], strict=True)


def test_two_columns_hand_dgelsd_what_it_would_scale() -> None:
    """Where dgelsd would scale (an entry beyond its bounds) or meets a NaN, the two-column
    steps hand the problem to dgelsd: the ufunc's answer, or its error."""
    address = _two_column_table()
    rng = np.random.default_rng(7)
    a, b = rng.standard_normal((30, 2)), rng.standard_normal(30)
    x = np.empty(2)
    for aa, bb in ((a * 1e-300, b), (a, b * 1e300), (a * 1e300, b * 1e-300)):
        assert _lstsq._two_columns(address, aa, bb, EPS * 30, x) == _lstsq._FULL
        want = _ufunc(aa, bb, EPS * 30)
        assert want is not None
        assert gelsd(address, aa, bb, EPS * 30, x) == want[1]
        np.testing.assert_array_equal(x, want[0], strict=True)
    bad = a.copy()
    bad[3, 1] = np.nan
    assert _lstsq._two_columns(address, bad, b, EPS * 30, x) == _lstsq._FULL
    with pytest.raises(np.linalg.LinAlgError):
        lstsq(bad, b)


def test_dgelsd_alone_serves_where_the_steps_routines_are_missing(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A LAPACK with dgelsd but not the routines of its two-column steps keeps the compiled
    dgelsd call (the steps off): the same bits."""
    found = _lstsq._find_lapack()
    if not found.get("dgelsd"):
        pytest.skip("numpy's bundled LAPACK not found: the ufunc serves")
    saved = _lstsq._TABLE.copy()
    monkeypatch.setattr(_lstsq, "_find_lapack", lambda: {"dgelsd": found["dgelsd"]})
    monkeypatch.setattr(_lstsq, "_checked", [])
    try:
        address = gelsd_address()
        assert address and _lstsq._TABLE[_lstsq._LWORK2] == 0
        rng = np.random.default_rng(5)
        a, b, x = rng.standard_normal((60, 2)), rng.standard_normal(60), np.empty(2)
        want = _ufunc(a, b, EPS * 60)
        assert want is not None and gelsd(address, a, b, EPS * 60, x) == want[1]
        np.testing.assert_array_equal(x, want[0], strict=True)
    finally:
        _lstsq._TABLE[:] = saved
