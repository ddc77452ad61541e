"""numpy's PCG64 generator inside kernels: the same doubles as ``Generator.random``.

A kernel that needs many random numbers (the grid pass: some 7,200 per body and step) can draw
them itself instead of reading an array numpy filled first: no pass to fill it, none to scale
it, and no megabytes through the caches between the two. The draws are numpy's to the bit:

- the generator is numpy's ``PCG64`` (O'Neill's PCG XSL RR 128/64): a 128-bit linear
  congruential state, ``state ← state · MULTIPLIER + increment`` (mod 2¹²⁸), and each 64-bit
  output the rotated fold of the new state, ``rotr(hi ⊕ lo, hi >> 58)``;
- a double is ``(output >> 11) · 2⁻⁵³``, as ``Generator.random`` makes each;
- :func:`advanced` jumps the state as numpy's ``PCG64.advance`` does (Brown's
  O(log n) jump), so a kernel can run two parts of one sequence side by side.

:func:`words` reads a ``Generator``'s state into four 64-bit words (state high and low,
increment high and low), :func:`restore` writes a state back, and :func:`next_double` is the
kernels' step. A generator of another kind (``MT19937``, ``Philox``, …) has no words
(:func:`words` gives None): its caller draws with numpy.
"""

from __future__ import annotations

import ctypes
from collections import OrderedDict
from functools import lru_cache
from typing import Any, cast

import numpy as np
from numba import types
from numba.extending import intrinsic
from numpy.typing import NDArray

from hexplan._jit import helper

__all__ = ["MULTIPLIER", "advanced", "next_double", "restore", "words"]

#: PCG64's 128-bit multiplier (numpy's ``PCG_DEFAULT_MULTIPLIER_128``).
MULTIPLIER = 0x2360ED051FC65DA44385DF649FCCF645
_MASK64 = (1 << 64) - 1
_MASK128 = (1 << 128) - 1


@intrinsic
def _lcg_step(typingctx: Any, hi: Any, lo: Any, inc_hi: Any, inc_lo: Any) -> Any:
    """(hi, lo) · MULTIPLIER + (inc_hi, inc_lo) mod 2¹²⁸, as one 128-bit LLVM product (three
    64-bit multiplies on x86-64): the new state's words."""
    u64 = types.uint64
    pair: Any = types.UniTuple
    sig = pair(u64, 2)(u64, u64, u64, u64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        import llvmlite.ir as ir

        i64, i128 = ir.IntType(64), ir.IntType(128)
        sixty_four = ir.Constant(i128, 64)

        def wide(h: Any, lo: Any) -> Any:
            return builder.or_(
                builder.shl(builder.zext(h, i128), sixty_four), builder.zext(lo, i128)
            )

        state = builder.add(
            builder.mul(wide(args[0], args[1]), ir.Constant(i128, MULTIPLIER)),
            wide(args[2], args[3]),
        )
        new_hi = builder.trunc(builder.lshr(state, sixty_four), i64)
        return context.make_tuple(
            builder, signature.return_type, [new_hi, builder.trunc(state, i64)]
        )

    return sig, codegen


_lcg_step_call = cast(Any, _lcg_step)


@helper
def next_double(
    hi: np.uint64, lo: np.uint64, inc_hi: np.uint64, inc_lo: np.uint64
) -> tuple[float, np.uint64, np.uint64]:
    """One step of the generator whose state is (hi, lo) and increment (inc_hi, inc_lo):
    the double in [0, 1) ``Generator.random`` draws next, and the new state's two words."""
    s_hi, s_lo = _lcg_step_call(hi, lo, inc_hi, inc_lo)
    x = s_hi ^ s_lo
    r = s_hi >> np.uint64(58)
    out = (x >> r) | (x << ((np.uint64(64) - r) & np.uint64(63)))
    return float(out >> np.uint64(11)) * (1.0 / 9007199254740992.0), s_hi, s_lo


def words(rng: np.random.Generator) -> NDArray[np.uint64] | None:
    """(4,) the state's and the increment's words (high, low each) of a ``Generator`` on
    numpy's ``PCG64``; None for any other bit generator."""
    bits = rng.bit_generator
    if type(bits) is not np.random.PCG64:
        return None
    view = _memory(bits)
    if view is not None:
        out: NDArray[np.uint64] = view[_WORDS]
        return out
    s = bits.state["state"]
    state, inc = int(s["state"]), int(s["inc"])
    return np.array([state >> 64, state & _MASK64, inc >> 64, inc & _MASK64], dtype=np.uint64)


def restore(rng: np.random.Generator, hi: Any, lo: Any) -> None:
    """Set a PCG64 ``Generator``'s state to (hi, lo), its increment and its buffered 32-bit
    half (``has_uint32``, which ``random`` neither reads nor writes) kept."""
    bits = rng.bit_generator
    view = _memory(bits) if type(bits) is np.random.PCG64 else None
    if view is not None:
        view[0], view[1] = lo, hi
        return
    st = dict(bits.state)
    st["state"] = {"state": (int(hi) << 64) | int(lo), "inc": int(st["state"]["inc"])}
    bits.state = st


_WORDS = np.array([1, 0, 3, 2])  # the memory's words in words()' order
# the last generators' state memory (the generator kept with it: its memory stays its own)
_MEMORY: OrderedDict[int, tuple[np.random.PCG64, NDArray[np.uint64] | None]] = OrderedDict()


def _memory(bits: np.random.PCG64) -> NDArray[np.uint64] | None:
    """(4,) a view of the generator's state in its own memory (numpy's C struct: the state's
    low and high word, then the increment's, as a 128-bit integer lies on this machine),
    read and written there without the ``state`` dictionary's conversions; None where that
    memory does not read as the generator's state (another layout: the dictionary then)."""
    hit = _MEMORY.get(id(bits))
    if hit is not None and hit[0] is bits:
        return hit[1]
    address = ctypes.c_void_p.from_address(bits.ctypes.state_address).value
    view: NDArray[np.uint64] | None = None
    if address:
        view = np.ctypeslib.as_array((ctypes.c_uint64 * 4).from_address(address))
        s = bits.state["state"]
        if (int(view[1]) << 64 | int(view[0]), int(view[3]) << 64 | int(view[2])) != (
            int(s["state"]),
            int(s["inc"]),
        ):
            view = None
    _MEMORY[id(bits)] = (bits, view)
    while len(_MEMORY) > 16:
        _MEMORY.popitem(last=False)
    return view


def advanced(state: NDArray[np.uint64], delta: int) -> tuple[int, int]:
    """The state (high, low words) that ``state`` (:func:`words`) reaches after ``delta``
    draws, as ``PCG64.advance(delta)`` jumps it."""
    if delta < 0:
        raise ValueError(f"advanced() jumps forward, got {delta}")
    mult, plus = _jump((int(state[2]) << 64) | int(state[3]), delta)
    s = (mult * ((int(state[0]) << 64) | int(state[1])) + plus) & _MASK128
    return s >> 64, s & _MASK64


@lru_cache(maxsize=64)
def _jump(inc: int, delta: int) -> tuple[int, int]:
    """(a, c) with state_delta = a·state_0 + c (mod 2¹²⁸) for the increment ``inc``: the
    LCG's jump in O(log delta) steps (Brown 1994, as PCG's ``advance``). A caller drawing the
    same count again (a grid pass per step) finds it here."""
    acc_mult, acc_plus, mult, plus = 1, 0, MULTIPLIER, inc
    while delta:
        if delta & 1:
            acc_mult = (acc_mult * mult) & _MASK128
            acc_plus = (acc_plus * mult + plus) & _MASK128
        plus = ((mult + 1) * plus) & _MASK128
        mult = (mult * mult) & _MASK128
        delta >>= 1
    return acc_mult, acc_plus
