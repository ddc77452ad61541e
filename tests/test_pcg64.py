"""numpy's PCG64 inside kernels (hexplan._pcg64): the same doubles, jumps and states."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexplan import _pcg64
from hexplan._jit import kernel


@kernel
def _fill(words: np.ndarray, out: np.ndarray) -> None:
    hi, lo, inc_hi, inc_lo = words[0], words[1], words[2], words[3]
    for i in range(out.size):
        out[i], hi, lo = _pcg64.next_double(hi, lo, inc_hi, inc_lo)
    words[0], words[1] = hi, lo


def _drawn(rng: np.random.Generator, n: int) -> np.ndarray:
    """n doubles drawn in a kernel from rng's state, rng's state then moved past them."""
    w = _pcg64.words(rng)
    assert w is not None
    out = np.empty(n)
    _fill(w, out)
    _pcg64.restore(rng, w[0], w[1])
    return out


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**128 - 1), n=st.integers(0, 3_000))
def test_kernel_draws_are_generator_random(seed: int, n: int) -> None:
    """Bit for bit ``Generator.random``'s doubles, and the generator's state after them."""
    ours, ref = np.random.default_rng(seed), np.random.default_rng(seed)
    np.testing.assert_array_equal(_drawn(ours, n), ref.random(n))
    assert ours.bit_generator.state == ref.bit_generator.state
    np.testing.assert_array_equal(ours.random(5), ref.random(5))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**64), delta=st.integers(0, 2**70))
def test_advanced_is_pcg64_advance(seed: int, delta: int) -> None:
    rng = np.random.default_rng(seed)
    w = _pcg64.words(rng)
    assert w is not None
    ref = np.random.PCG64(seed).advance(delta).state["state"]["state"]
    hi, lo = _pcg64.advanced(w, delta)
    assert (hi << 64) | lo == ref


def test_advanced_lands_where_the_draws_do() -> None:
    rng = np.random.default_rng(7)
    w = _pcg64.words(rng)
    assert w is not None
    rng.random(12_345)
    assert _pcg64.advanced(w, 12_345) == tuple(
        divmod(rng.bit_generator.state["state"]["state"], 1 << 64)
    )
    with pytest.raises(ValueError, match="forward"):
        _pcg64.advanced(w, -1)


def test_restore_keeps_the_buffered_32_bit_half() -> None:
    """A 32-bit draw leaves half a 64-bit output buffered (``has_uint32``); ``random`` does not
    touch it, and a restored state keeps it for the next 32-bit draw."""
    ours, ref = np.random.default_rng(3), np.random.default_rng(3)
    for g in (ours, ref):
        g.integers(0, 2**32, dtype=np.uint32)  # draws 64 bits, keeps the other 32
    assert ours.bit_generator.state["has_uint32"] == 1
    np.testing.assert_array_equal(_drawn(ours, 100), ref.random(100))
    assert ours.bit_generator.state == ref.bit_generator.state
    assert ours.integers(0, 2**32, dtype=np.uint32) == ref.integers(0, 2**32, dtype=np.uint32)


@pytest.mark.parametrize("bits", [np.random.MT19937, np.random.Philox, np.random.PCG64DXSM])
def test_other_bit_generators_have_no_words(bits: type) -> None:
    assert _pcg64.words(np.random.Generator(bits(0))) is None


def _state_words(rng: np.random.Generator) -> list[int]:
    s = rng.bit_generator.state["state"]
    return [s["state"] >> 64, s["state"] & (2**64 - 1), s["inc"] >> 64, s["inc"] & (2**64 - 1)]


def test_the_state_is_read_and_written_in_the_generators_memory(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """words() and restore() read and write the generator's own memory (found once, checked
    against its state dictionary), follow a state set through the dictionary, and agree with
    the dictionary's path where the memory is not used."""
    rng = np.random.default_rng(11)
    assert isinstance(rng.bit_generator, np.random.PCG64)
    assert _pcg64._memory(rng.bit_generator) is not None  # this machine's layout is read
    assert _pcg64.words(rng).tolist() == _state_words(rng)  # type: ignore[union-attr]
    rng.bit_generator.state = np.random.default_rng(12).bit_generator.state  # type: ignore[assignment]
    assert _pcg64.words(rng).tolist() == _state_words(rng)  # type: ignore[union-attr]
    ref = np.random.default_rng(12)
    ref.random(7)
    _pcg64.restore(rng, *_state_words(ref)[:2])
    assert rng.bit_generator.state == ref.bit_generator.state
    np.testing.assert_array_equal(rng.random(3), ref.random(3))
    monkeypatch.setattr(_pcg64, "_memory", lambda bits: None)  # the dictionary's path
    assert _pcg64.words(rng).tolist() == _state_words(ref)  # type: ignore[union-attr]
    ref.random(5)
    _pcg64.restore(rng, *_state_words(ref)[:2])
    assert rng.bit_generator.state == ref.bit_generator.state
