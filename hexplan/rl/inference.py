"""The gait network's greedy scores in one compiled pass, for the planner's cycle.

A greedy choice through torch costs 0.7-0.9 ms for one network and 1.5-2 ms for a three-member
ensemble on one observation, nearly all of it operator dispatch (the arithmetic, some 0.8 M
multiply-adds a member, takes some 50 µs). :class:`CompiledScores` runs the same network
(:class:`~hexplan.rl.networks.GaitQNetwork`, or a
:class:`~hexplan.rl.networks.GaitQEnsemble` of them) as one numba kernel: the input images,
the convolution as one matrix product, the heads, the members' mean and
:func:`~hexplan.rl.dqn.joint_scores`, in float32 as torch computes them, with no BLAS call
(a threaded BLAS beside another process on two cores ran it 3-6 times slower).

Its sums are not torch's (MKL's matrix products add in an order of their own, and these
are vectorized: :func:`~hexplan._jit.reassociating_kernel`), so its
joint scores differ from torch's in their last bits: by at most 8.1e-6 on greedy walks,
the scores being of order 1 to 10, and the differences a ranking compares by at most 3.8e-6
(``benchmarks/compiled_pass.py``). A choice is only handed on where that cannot matter:
where every two scores that the choice compares (each leg's best cell and its runner-up,
and each phase and the next one in the ranking) lie at least :data:`MARGIN` apart, the
compiled ranking is the network's own. Elsewhere (a near tie, or a score that is not a
number) :meth:`CompiledScores.rank` returns None and the caller asks torch (the policy's
:class:`~hexplan.rl.dqn.TracedScores`), so a greedy choice is always the one the trained
network makes.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from hexplan._jit import kernel, reassociating_kernel
from hexplan.errors import InvalidInputError
from hexplan.rl.networks import GaitQEnsemble, GaitQNetwork

__all__ = ["MARGIN", "CompiledScores", "Ranking"]

#: The least difference between two compared scores for the compiled ranking to stand: 26
#: times the largest difference from torch's of what a ranking compares (3.8e-6 between two
#: phases next in the ranking, 2.4e-6 between two of a leg's best cells; a joint score
#: itself within 8.1e-6), over 4,534 states: greedy walks of every shipped policy and random
#: observations (``benchmarks/compiled_pass.py``; the differences are float32 round-off). A
#: choice could only part from torch's if a compared difference's error passed it. Near ties
#: are rare above it: torch decides 3 % of the planner's first tries and 8 % of ``act``'s
#: choices (every leg's cell), against 36 and 56 % at 1e-3.
MARGIN = 1e-4

# the order of one member's parameters as the kernel reads them (torch's names), each a view
# of the parameter's own memory in torch's layout (a linear layer's (outputs, inputs), the
# convolution's (width, 9·3·3): im2col's rows; :func:`_shapes`)
_PARAMETERS = (
    "context.0.weight",
    "context.0.bias",
    "context.2.weight",
    "context.2.bias",
    "conv.weight",
    "conv.bias",
    "cell_head.weight",
    "cell_head.bias",
    "tau.0.weight",
    "tau.0.bias",
    "trunk.0.weight",
    "trunk.0.bias",
    "value.weight",
    "value.bias",
    "phase_head.weight",
    "phase_head.bias",
)


def _shapes(net: GaitQNetwork) -> tuple[tuple[int, ...], ...]:
    """The shape the kernel reads each of a member's parameters in, in :data:`_PARAMETERS`'
    order: a linear layer's (outputs, inputs), the convolution's (width, 81), the rest flat."""
    T, L = int(net.tau_dim), int(net.legs)
    hidden, width = int(net.value.in_features), int(net.conv.out_channels)
    phases = int(net.phase_head.out_features)
    return (
        (hidden, T + L), (hidden,), (width, hidden), (width,), (width, 81), (width,),
        (width,), (1,), (hidden, T), (hidden,), (hidden, L * 2 * width + hidden), (hidden,),
        (1, hidden), (1,), (phases, hidden), (phases,),
    )  # fmt: skip


def _views(
    net: GaitQNetwork, shapes: tuple[tuple[int, ...], ...]
) -> tuple[tuple[NDArray[np.float32], ...], list[tuple[Any, str, Any, int]]] | None:
    """One member's parameters in :data:`_PARAMETERS`' order as float32 views of the
    tensors' memory in ``shapes`` (:func:`_shapes`; so the kernel reads the weights as they
    are now, however they were changed in place), and where each came from (its module's
    parameter slots, its name there, the tensor and its memory's address); None where one is
    not a contiguous float32 CPU tensor of its shape's size (the kernel checks no bounds)."""
    views, slots = [], []
    for name, shape in zip(_PARAMETERS, shapes, strict=True):
        owner, _, leaf = name.rpartition(".")
        module = net.get_submodule(owner)
        t = module._parameters.get(leaf)
        if t is None or t.device.type != "cpu" or t.dtype != torch.float32:
            return None
        if not t.is_contiguous() or t.numel() != math.prod(shape):
            return None
        views.append(t.detach().numpy().reshape(shape))
        slots.append((module._parameters, leaf, t, t.data_ptr()))
    return tuple(views), slots


@kernel
def _images(obs: NDArray[np.float32], L: int, n: int, cols: NDArray[np.float32]) -> None:
    """The nine input images of each leg (:meth:`GaitQNetwork.inputs`), unfolded: cols
    (81, L·n·n) holds, for each cell (leg, row, column), its 3 × 3 neighbourhood (zero beyond
    the grid) of every channel, in the order of a convolution weight's (channel, row,
    column). Elementwise float32 arithmetic and maxima, as torch's: exact."""
    g_end = L * 3 * n * n
    v_end = g_end + L * n * n
    m = n + 2
    img = np.zeros((9, m, m), dtype=np.float32)
    z = np.empty((n, n), dtype=np.float32)
    rmax = np.empty((n, n), dtype=np.float32)
    rmin = np.empty((n, n), dtype=np.float32)
    for leg in range(L):
        for c in range(3):
            foot = obs[v_end + 6 + 3 * leg + c]
            for i in range(n):
                for j in range(n):
                    g = obs[((leg * 3 + c) * n + i) * n + j]
                    v = obs[g_end + (leg * n + i) * n + j]
                    img[c, i + 1, j + 1] = g
                    img[3 + c, i + 1, j + 1] = (g - foot) * v
                    if c == 0:
                        img[6, i + 1, j + 1] = v
        for i in range(n):
            for j in range(n):
                z[i, j] = img[5, i + 1, j + 1]
        for w in range(2):  # the height range over the 3 × 3 and the 7 × 7 cells around
            r = 1 + 2 * w
            for i in range(n):  # along the rows first, then along the columns
                for j in range(n):
                    hi, lo = -math.inf, math.inf
                    for b in range(max(0, j - r), min(n, j + r + 1)):
                        hi, lo = max(hi, z[i, b]), min(lo, z[i, b])
                    rmax[i, j], rmin[i, j] = hi, lo
            for i in range(n):
                for j in range(n):
                    hi, lo = -math.inf, math.inf
                    for a in range(max(0, i - r), min(n, i + r + 1)):
                        hi, lo = max(hi, rmax[a, j]), min(lo, rmin[a, j])
                    img[7 + w, i + 1, j + 1] = hi - lo
        for c in range(9):
            for a in range(3):
                for b in range(3):
                    row = cols[(c * 3 + a) * 3 + b]
                    for i in range(n):
                        for j in range(n):
                            row[(leg * n + i) * n + j] = img[c, i + a, j + b]


@reassociating_kernel
def _affine(x: NDArray[np.float32], w: NDArray[np.float32], b: NDArray[np.float32], relu: bool,
            out: NDArray[np.float32]) -> None:  # fmt: skip
    """out = w @ x + b (w (O, K) as torch's linear layer holds it, x (K,), b (O,)), through
    a ReLU where ``relu``."""
    for o in range(w.shape[0]):
        acc = np.float32(0.0)
        row = w[o]
        for k in range(x.shape[0]):
            acc += row[k] * x[k]
        acc += b[o]
        out[o] = max(acc, np.float32(0.0)) if relu else acc


@reassociating_kernel
def _product(cols: NDArray[np.float32], w: NDArray[np.float32], out: NDArray[np.float32]) -> None:
    """out (O, R) = w @ cols for cols (K, R), w (O, K): the convolution, two outputs and four
    of their taps at a time along the cells (the loops LLVM vectorizes; each cell's four
    taps read once for both outputs, a third faster than one output at a time)."""
    K, R = cols.shape
    outputs = w.shape[0]
    for o in range(0, outputs - 1, 2):
        row, nxt = out[o], out[o + 1]
        row[:] = 0.0
        nxt[:] = 0.0
        k = 0
        while k + 3 < K:
            b0, b1, b2, b3 = w[o, k], w[o, k + 1], w[o, k + 2], w[o, k + 3]
            c0, c1, c2, c3 = w[o + 1, k], w[o + 1, k + 1], w[o + 1, k + 2], w[o + 1, k + 3]
            a0, a1, a2, a3 = cols[k], cols[k + 1], cols[k + 2], cols[k + 3]
            for r in range(R):
                x0, x1, x2, x3 = a0[r], a1[r], a2[r], a3[r]
                row[r] += (b0 * x0 + b1 * x1) + (b2 * x2 + b3 * x3)
                nxt[r] += (c0 * x0 + c1 * x1) + (c2 * x2 + c3 * x3)
            k += 4
        while k < K:
            b, c, a = w[o, k], w[o + 1, k], cols[k]
            for r in range(R):
                row[r] += b * a[r]
                nxt[r] += c * a[r]
            k += 1
    if outputs % 2:  # the last output of an odd count alone
        o = outputs - 1
        row = out[o]
        row[:] = 0.0
        k = 0
        while k + 3 < K:
            b0, b1, b2, b3 = w[o, k], w[o, k + 1], w[o, k + 2], w[o, k + 3]
            a0, a1, a2, a3 = cols[k], cols[k + 1], cols[k + 2], cols[k + 3]
            for r in range(R):
                row[r] += (b0 * a0[r] + b1 * a1[r]) + (b2 * a2[r] + b3 * a3[r])
            k += 4
        while k < K:
            b, a = w[o, k], cols[k]
            for r in range(R):
                row[r] += b * a[r]
            k += 1


@reassociating_kernel
def _member(
    cols: NDArray[np.float32],
    tau: NDArray[np.float32],
    w: tuple[NDArray[np.float32], ...],
    L: int,
    n: int,
    hidden: int,
    width: int,
    phases: int,
    out0: NDArray[np.float32],
    cells: NDArray[np.float32],
) -> None:
    """One member's branches (:meth:`GaitQNetwork.heads`) added into out0 (phases,) and
    cells (L, n·n); ``w`` its parameters (:func:`_views`)."""
    T = tau.shape[0]
    # in the shapes _views gave them (no reshape here: numba's reshape compiles its error
    # message's formatting, some 2 s of a first run)
    c1w, c1b = w[0], w[1]
    c2w, c2b = w[2], w[3]
    convw, convb = w[4], w[5]
    cellw, cellb = w[6], w[7][0]
    t1w, t1b = w[8], w[9]
    trw, trb = w[10], w[11]
    vw, vb = w[12], w[13]
    pw, pb = w[14], w[15]
    nn = n * n
    # the context MLP of τ and the leg's identity (one-hot), with the conv's bias: its first
    # layer's τ part is the same for every leg, taken once
    base = np.empty(hidden, dtype=np.float32)
    for o in range(hidden):
        acc0 = np.float32(0.0)
        for k in range(T):
            acc0 += c1w[o, k] * tau[k]
        base[o] = acc0 + c1b[o]
    hid = np.empty(hidden, dtype=np.float32)
    ctx = np.empty((L, width), dtype=np.float32)
    for leg in range(L):
        for o in range(hidden):
            hid[o] = max(base[o] + c1w[o, T + leg], np.float32(0.0))
        _affine(hid, c2w, c2b, False, ctx[leg])
        for o in range(width):
            ctx[leg, o] += convb[o]
    pre = np.empty((width, L * nn), dtype=np.float32)
    _product(cols, convw, pre)
    feats = np.zeros(L * 2 * width + hidden, dtype=np.float32)  # (a ReLU's max is >= 0)
    h = np.empty(nn, dtype=np.float32)
    bits = h.view(np.int32)  # a ReLU's outputs (>= 0) order as their bits do, as integers
    for leg in range(L):
        acc = cells[leg]
        acc[:] = cellb
        for o in range(width):
            bias, wo, at = ctx[leg, o], cellw[o], leg * nn
            for c in range(nn):  # (four loops, each of which LLVM vectorizes)
                h[c] = max(pre[o, at + c] + bias, np.float32(0.0))
            total = np.float32(0.0)
            for c in range(nn):
                total += h[c]
            top = np.int32(0)
            for c in range(nn):
                top = max(top, bits[c])
            for c in range(nn):
                acc[c] += wo * h[c]
            feats[leg * 2 * width + o] = total / nn
            bits[0] = top  # (read back as the float it is)
            feats[leg * 2 * width + width + o] = h[0]
    _affine(tau, t1w, t1b, True, feats[L * 2 * width :])
    z = np.empty(hidden, dtype=np.float32)
    _affine(feats, trw, trb, True, z)
    V = np.empty(1, dtype=np.float32)
    _affine(z, vw, vb, False, V)
    A = np.empty(phases, dtype=np.float32)
    _affine(z, pw, pb, False, A)
    mean = np.float32(A.sum() / phases)
    for p in range(phases):
        out0[p] += V[0] + A[p] - mean
    for leg in range(L):
        mean = np.float32(cells[leg].sum() / nn)
        for c in range(nn):
            cells[leg, c] = V[0] + cells[leg, c] - mean


@kernel
def _scores(
    obs: NDArray[np.float32],
    mask: NDArray[np.bool_],
    members: tuple[tuple[NDArray[np.float32], ...], ...],
    swing: NDArray[np.bool_],
    L: int,
    n: int,
    hidden: int,
    width: int,
    scores: NDArray[np.float64],
    best: NDArray[np.int64],
    gaps: NDArray[np.float64],
) -> None:
    """The joint scores (phases,) into ``scores``, each leg's best allowed cell into ``best``
    (L,) (the first of equals; 0 where none is allowed, as torch's max) and how far its
    runner-up lies below it into ``gaps`` (L,) (inf with fewer than two allowed; NaN where
    a score is not a number), of the ``members``' (each's parameters, :func:`_views`), with
    the whole ``mask`` (phases + L·n·n); ``swing`` (phases, L) the legs each phase moves."""
    phases = swing.shape[0]
    nn = n * n
    cols = np.empty((81, L * nn), dtype=np.float32)
    _images(obs, L, n, cols)
    tau = obs[L * 4 * nn :].copy()
    out0 = np.zeros(phases, dtype=np.float32)
    cells = np.zeros((L, nn), dtype=np.float32)
    one = np.empty((L, nn), dtype=np.float32)
    M = len(members)
    for w in members:
        _member(cols, tau, w, L, n, hidden, width, phases, out0, one)
        cells += one
    out0 /= np.float32(M)
    cells /= np.float32(M)
    V = np.float32(out0.sum() / phases)
    top = np.empty(L, dtype=np.float64)
    for leg in range(L):
        b, first, second, nan = 0, -math.inf, -math.inf, False
        for c in range(nn):
            if not mask[phases + leg * nn + c]:
                continue
            v = float(cells[leg, c] - V)
            nan |= math.isnan(v)
            if v > first:
                b, first, second = c, v, first
            elif v > second:
                second = v
        best[leg], top[leg] = b, first
        gaps[leg] = math.nan if nan else (math.inf if second == -math.inf else first - second)
    for p in range(phases):
        s = float(out0[p] - V) if mask[p] else -math.inf
        for leg in range(L):
            if swing[p, leg]:
                s += top[leg]
        scores[p] = s


class CompiledScores:
    """A gait network's greedy ranking in one compiled call (see the module).

    Like :class:`~hexplan.rl.dqn.TracedScores` it is called with the network each time and
    follows it: the kernel reads the parameters' own memory (numpy views of the tensors), so
    a change in place (an optimizer's step, ``load_state_dict``, ``.data``) is seen at the
    next call, and the views are made again when the network object, a parameter tensor in
    its module's slot, or the memory under one (``.to()``, ``.double()``) is not the one
    seen last. Weights it cannot read (not float32 on the CPU) leave the choice to torch.

    Args:
        swing: (phases, legs) bool, the legs each phase swings (the branch table's columns
            after the first).
        margin: The least gap between compared scores for a ranking to stand.
    """

    def __init__(self, swing: NDArray[np.bool_], margin: float = MARGIN) -> None:
        self.swing = np.ascontiguousarray(swing, dtype=bool)
        if self.swing.ndim != 2:
            raise InvalidInputError(f"swing must be (phases, legs), got {self.swing.shape}")
        if not margin > 0:
            raise InvalidInputError(f"margin must be > 0, got {margin}")
        self.margin = float(margin)
        self._key: int | None = None  # the id of the network packed
        self._packed: _Packed | None = None

    @staticmethod
    def supports(network: object) -> bool:
        """Whether ``network`` is of the kind this pass computes (a GaitQNetwork, or an
        ensemble of them); :meth:`usable` also asks for float32 weights on the CPU."""
        nets = network.networks if isinstance(network, GaitQEnsemble) else [network]
        return bool(nets) and all(type(m) is GaitQNetwork for m in nets)

    def usable(self, network: object) -> bool:
        """Whether this pass can score ``network`` as it is now (:meth:`supports`, with
        contiguous float32 weights on the CPU, each of the size its layer's shape gives)."""
        return self.supports(network) and self._for(network) is not None  # type: ignore[arg-type]

    def _for(self, network: GaitQNetwork | GaitQEnsemble) -> _Packed | None:
        """The network's parameters as the kernel reads them: views of its tensors' memory,
        made again where the network object is not the one seen last, or one of its
        parameters was replaced (a new tensor in a module's slot, or new memory under it:
        ``.to()``, ``.double()``). A change in place needs nothing: the views see it. (The
        check reads the slots the views came from: a submodule replaced wholesale is not
        seen; give the policy the network again, ``policy.network = net``, after that.)"""
        p = self._packed
        if p is None or self._key != id(network) or not p.current():
            self._packed = _Packed.of(network, self.swing)
            self._key = id(network)
        return self._packed

    def scores(
        self,
        network: GaitQNetwork | GaitQEnsemble,
        obs: NDArray[np.float32],
        mask: NDArray[np.bool_],
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
        """The joint scores (phases,), each leg's best allowed cell (legs,) and how far that
        leg's runner-up lies below it (legs,; inf with fewer than two allowed, NaN where a
        score is not a number) of ``network`` on one observation (size,) with its whole
        mask (phases + legs·cells²,)."""
        p = self._for(network)
        if p is None:
            raise InvalidInputError(
                "CompiledScores computes a GaitQNetwork (or an ensemble) with contiguous "
                "float32 weights on the CPU, each of its layer's size"
            )
        return self._scores_of(p, obs, mask)

    def _scores_of(
        self, p: _Packed, obs: NDArray[np.float32], mask: NDArray[np.bool_]
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
        o = np.ascontiguousarray(obs, dtype=np.float32).ravel()
        m = np.ascontiguousarray(mask, dtype=bool).ravel()
        if o.shape != (p.size,) or m.shape != (p.actions,):
            raise InvalidInputError(
                f"an observation of {p.size} and a mask of {p.actions} entries expected, "
                f"got {o.shape} and {m.shape}"
            )
        sc, best = np.empty(self.swing.shape[0]), np.empty(p.legs, dtype=np.int64)
        gaps = np.empty(p.legs)
        _scores(o, m, p.members, self.swing, p.legs, p.cells, p.hidden, p.width, sc, best, gaps)
        return sc, best, gaps

    def rank(
        self,
        network: object,
        obs: NDArray[np.float32],
        mask: NDArray[np.bool_],
        exact: Callable[[], tuple[list[int], list[int]]],
    ) -> Ranking | None:
        """``network``'s ranking of one observation's allowed phases, read lazily: the
        compiled pass's as far as it is clear, ``exact()`` (torch's ranking: the allowed
        phases best first and each leg's best allowed cell) beyond; None where this pass
        cannot read the network (:meth:`usable`)."""
        p = self._for(network) if self.supports(network) else None  # type: ignore[arg-type]
        if p is None:
            return None
        sc, best, gaps = self._scores_of(p, obs, mask)
        order = np.argsort(-sc, kind="stable")
        finite = order[np.isfinite(sc[order])]
        if np.isnan(sc).any() or np.isnan(gaps).any():
            return Ranking([], best.tolist(), 0, np.zeros(len(best), bool), self.swing, exact)
        apart = np.diff(sc[finite]) <= -self.margin  # each from the next
        certain = len(finite) if apart.all() else int(np.argmin(apart))  # the first too near
        return Ranking(
            finite.tolist(), best.tolist(), certain, gaps >= self.margin, self.swing, exact
        )


class Ranking:
    """The allowed phases best first and each leg's best allowed cell, as a network ranks
    them (:meth:`CompiledScores.rank`).

    The compiled pass's order stands for its first ``certain`` phases (each at least the
    margin above the next: torch's order begins the same), and a leg's cell where its
    runner-up lies the margin below. Anything beyond comes from ``exact()``, asked once, the
    first time it is needed.

    Args:
        phases: The compiled pass's allowed phases, best first.
        cells: Its best allowed cell of each leg.
        certain: How many of ``phases`` stand.
        clear: (legs,) whose ``cells`` stand.
        swing: (phases, legs) the legs each phase swings.
        exact: torch's ranking (phases, cells).
    """

    def __init__(
        self,
        phases: list[int],
        cells: list[int],
        certain: int,
        clear: NDArray[np.bool_],
        swing: NDArray[np.bool_],
        exact: Callable[[], tuple[list[int], list[int]]],
    ) -> None:
        self._phases, self._cells, self._certain = phases, cells, certain
        self._clear, self._swing, self._exact = clear, swing, exact
        self._full: tuple[list[int], list[int]] | None = None

    @property
    def asked_torch(self) -> bool:
        """Whether ``exact()`` (torch) has been asked so far."""
        return self._full is not None

    def __len__(self) -> int:
        """How many phases are allowed (their scores are finite)."""
        return len(self.full()[0]) if self._certain == 0 else len(self._phases)

    def full(self) -> tuple[list[int], list[int]]:
        """The whole ranking (phases best first, each leg's best cell), the network's own:
        the compiled pass's where all of it stands, else ``exact()``."""
        if self._certain == len(self._phases) and self._clear.all() and self._certain > 0:
            return self._phases, self._cells
        if self._full is None:
            self._full = self._exact()
        return self._full

    def action(self, i: int, *, every_leg: bool = False) -> list[int]:
        """The i-th best phase with the cells (phase, then a cell per leg): the swing legs'
        cells as the network chooses them (``every_leg``: every leg's)."""
        if not 0 <= i < len(self):
            raise IndexError(f"phase rank {i} is outside 0..{len(self) - 1}")
        if self._full is None and i < self._certain:
            k = self._phases[i]
            legs = self._clear if every_leg else self._clear[self._swing[k]]
            if legs.all():
                return [k, *self._cells]
        phases, cells = self.full()
        return [phases[i], *cells]


class _Packed:
    """A network's parameters as the kernel reads them: each member's as views of the
    tensors' own memory (:func:`_views`), so a change to the weights in place, by any means,
    is read at the next call; :meth:`CompiledScores._for` makes a new one where the network
    or a parameter tensor was replaced."""

    def __init__(
        self, members: tuple[tuple[NDArray[np.float32], ...], ...],
        slots: list[tuple[Any, str, Any, int]], first: GaitQNetwork, swing: NDArray[np.bool_],
    ) -> None:  # fmt: skip
        self.legs, self.cells = int(first.legs), int(first.cells)
        self.width = int(first.conv.out_channels)
        self.hidden = int(first.value.in_features)
        phases = int(first.phase_head.out_features)
        if swing.shape != (phases, self.legs):
            raise InvalidInputError(
                f"swing must be ({phases}, {self.legs}) for this network, got {swing.shape}"
            )
        self.size = self.legs * 4 * self.cells**2 + int(first.tau_dim)
        self.actions = phases + self.legs * self.cells**2
        self.members, self.slots = members, slots  # the views, and where each came from
        # the slots' four columns (module slots, names, tensors, addresses)
        self._columns = tuple(list(c) for c in zip(*slots, strict=True))

    def current(self) -> bool:
        """Whether every parameter is still the tensor its view was made from, over the
        same memory (the slots read in C-level loops: some 50 of them every call)."""
        dicts, keys, tensors, ptrs = self._columns
        return all(map(operator.is_, map(dict.get, dicts, keys), tensors)) and (
            list(map(torch.Tensor.data_ptr, tensors)) == ptrs
        )

    @classmethod
    def of(cls, network: object, swing: NDArray[np.bool_]) -> _Packed | None:
        """The network's parameters, or None where the pass cannot read them (not a
        GaitQNetwork or an ensemble of them, or weights not contiguous float32 on the CPU)."""
        if not CompiledScores.supports(network):
            return None
        nets: Sequence[GaitQNetwork] = (
            network.networks if isinstance(network, GaitQEnsemble) else [network]  # type: ignore[list-item]
        )
        shapes = _shapes(nets[0])
        read = [r for r in (_views(m, shapes) for m in nets) if r is not None]
        if len(read) != len(nets):
            return None
        return cls(tuple(v for v, _ in read), [s for _, sl in read for s in sl], nets[0], swing)
