"""Support polygon and stability margins for any gravity direction and 3–6 supports.

* Static stability margin (SSM): the signed distance from the centre of mass, projected along
  gravity, to the edges of the support polygon (the convex hull of the stance feet projected
  the same way); positive inside, negative outside.
* Normalized energy stability margin (NESM, Hirose et al.): over the polygon's edges, the least
  rise of the centre of mass when the robot tips about that edge [m] (the energy margin divided
  by m·g). On a slope it falls on the downhill side, where the SSM alone does not tell.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexplan._jit import helper, kernel
from hexplan._validation import FloatArray, as_float_array, finite
from hexplan.errors import InvalidInputError

__all__ = [
    "energy_stability_margin",
    "plane_basis",
    "stability_margins",
    "static_stability_margin",
    "support_margins",
    "support_polygon",
]

GRAVITY = (0.0, 0.0, -9.81)  # [m/s²]


def plane_basis(gravity: Any = GRAVITY) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(e1, e2, up): an orthonormal basis with ``up`` against gravity; e1, e2 span the plane."""
    g = as_float_array("gravity", gravity, (3,))
    return _basis(float(g[0]), float(g[1]), float(g[2]))


@functools.lru_cache(maxsize=64)
def _basis(gx: float, gy: float, gz: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    g = np.array([gx, gy, gz])
    n = float(np.linalg.norm(g))
    if n < 1e-9:
        raise InvalidInputError("gravity must be a nonzero vector [m/s²]")
    up = -g / n
    seed = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = seed - (seed @ up) * up
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)
    for v in (e1, e2, up):
        v.setflags(write=False)  # shared through the cache
    return e1, e2, up


_DEFAULT_BASIS = np.stack(plane_basis(GRAVITY)[:2], axis=1)
_DEFAULT_BASIS.setflags(write=False)


def _inputs(com: Any, feet: Any, support: Any) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    c = as_float_array("com", com, (3,))
    f = as_float_array("feet", feet, (6, 3))
    s = np.asarray(support, dtype=bool)
    if s.shape != (6,):
        raise InvalidInputError(f"support must be six booleans (one per leg), got shape {s.shape}")
    if int(s.sum()) < 3:
        raise InvalidInputError(
            f"a support polygon needs at least three stance feet, got {int(s.sum())}"
        )
    return c, f, s


def _hull(points: FloatArray) -> list[int]:
    """Indices of the convex hull of 2-D points, counter-clockwise (monotone chain)."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))

    def cross(o: int, a: int, b: int) -> float:
        return float(
            (points[a][0] - points[o][0]) * (points[b][1] - points[o][1])
            - (points[a][1] - points[o][1]) * (points[b][0] - points[o][0])
        )

    lower: list[int] = []
    for i in order:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], i) <= 1e-15:
            lower.pop()
        lower.append(i)
    upper: list[int] = []
    for i in reversed(order):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], i) <= 1e-15:
            upper.pop()
        upper.append(i)
    return lower[:-1] + upper[:-1]


def support_polygon(
    feet: Any, support: Any, gravity: Any = GRAVITY
) -> tuple[FloatArray, list[int]]:
    """The support polygon: (vertices (K, 2) in the plane ⟂ gravity, counter-clockwise, and
    the legs they belong to). K is 2 when the supports are collinear (a degenerate polygon)."""
    _, f, s = _inputs(np.zeros(3), feet, support)
    e1, e2, _ = plane_basis(gravity)
    legs = np.flatnonzero(s)
    # to a picometre: coordinates that differ by round-off (1e-113 after a projection) would
    # otherwise reorder nearly collinear feet in the monotone chain and lose an extreme one
    p2: FloatArray = np.asarray(
        np.round(np.stack((f[legs] @ e1, f[legs] @ e2), axis=1), 12), dtype=float
    )
    idx = _hull(p2)
    return p2[idx], [int(legs[i]) for i in idx]


def _segment_distance(p: FloatArray, a: FloatArray, b: FloatArray) -> float:
    d = b - a
    t = 0.0 if float(d @ d) < 1e-24 else min(max(float((p - a) @ d / (d @ d)), 0.0), 1.0)
    return float(np.linalg.norm(p - (a + t * d)))


def static_stability_margin(com: Any, feet: Any, support: Any, gravity: Any = GRAVITY) -> float:
    """Signed distance [m] from the projected centre of mass to the support polygon's edges:
    the smallest edge distance inside, minus the distance to the polygon outside. A degenerate
    (collinear) polygon gives minus the distance to it, never a positive margin."""
    c, _, _ = _inputs(com, feet, support)
    poly, _ = support_polygon(feet, support, gravity)
    e1, e2, _ = plane_basis(gravity)
    p = np.array([c @ e1, c @ e2])
    k = len(poly)
    if k < 3:
        return -_segment_distance(p, poly[0], poly[-1])
    inside = True
    best = math.inf
    for i in range(k):
        a, b = poly[i], poly[(i + 1) % k]
        edge = b - a
        L = float(np.linalg.norm(edge))
        signed = float(edge[0] * (p[1] - a[1]) - edge[1] * (p[0] - a[0])) / L  # > 0: left = inside
        inside &= signed >= 0.0
        best = min(best, signed)
    if inside:
        return best
    return -min(_segment_distance(p, poly[i], poly[(i + 1) % k]) for i in range(k))


_PAIRS = np.array([(i, j) for i in range(6) for j in range(6) if i != j])  # (30, 2) ordered


#: For each ordered pair of _PAIRS, the index of the reversed pair.
_REVERSED = np.array(
    [int(np.flatnonzero((_PAIRS[:, 0] == j) & (_PAIRS[:, 1] == i))[0]) for i, j in _PAIRS]
)


@helper
def _stance_sides(
    p: FloatArray,
    S: NDArray[np.bool_],
    a: FloatArray,
    d: FloatArray,
    length: FloatArray,
    edge: NDArray[np.bool_],
) -> None:
    """Which of the 30 ordered pairs (start a, direction d, length (30,), as
    :func:`_stance_edges` left them) are edges of the support polygon of S (6,) into edge
    (30,): both feet stand, apart, and every other support lies on the pair's left."""
    for n in range(30):
        i, j = _PAIRS[n, 0], _PAIRS[n, 1]
        L0 = length[n]
        ok = S[i] and S[j] and L0 > 1e-9
        tol = _tolerance(L0)
        for k in range(6):
            if not ok:
                break
            ok = _side(p, a, d, n, k) >= tol or not S[k]
        edge[n] = ok


@helper
def _side(p: FloatArray, a: FloatArray, d: FloatArray, n: int, k: int) -> float:
    """Foot k's side of pair n (start a, direction d): > 0 on its left (twice the area)."""
    side: float = d[n, 0] * (p[k, 1] - a[n, 1]) - d[n, 1] * (p[k, 0] - a[n, 0])
    return side


@helper
def _tolerance(length: float) -> float:
    """How far right of a pair of this length a support may lie and still count as left."""
    return -1e-12 * max(length, 1e-12)


@helper
def _stance_edges(
    p: FloatArray,
    S: NDArray[np.bool_],
    a: FloatArray,
    d: FloatArray,
    length: FloatArray,
    edge: NDArray[np.bool_],
) -> None:
    """One stance's edge table (:func:`_pair_edges`): p (6, 2), S (6,) into a (30, 2),
    d (30, 2), each pair's length (30,; 0 unless both feet are supports) and edge (30,)."""
    for n in range(30):
        i, j = _PAIRS[n, 0], _PAIRS[n, 1]
        a[n, 0], a[n, 1] = p[i, 0], p[i, 1]
        d[n, 0], d[n, 1] = p[j, 0] - a[n, 0], p[j, 1] - a[n, 1]
        # only a pair of supports can be an edge: its length alone is needed (hypot is dear)
        length[n] = math.hypot(d[n, 0], d[n, 1]) if S[i] and S[j] else 0.0
    _stance_sides(p, S, a, d, length, edge)


@kernel
def _edges_batch(
    p: FloatArray, S: NDArray[np.bool_], a: FloatArray, d: FloatArray, edge: NDArray[np.bool_]
) -> None:
    """:func:`_stance_edges` of M stances into a (M, 30, 2), d (M, 30, 2), edge (M, 30)."""
    length = np.empty(30)
    for m in range(p.shape[0]):
        _stance_edges(p[m], S[m], a[m], d[m], length, edge[m])


def _pair_edges(
    p: FloatArray, S: NDArray[np.bool_]
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """The support polygons' edges among the 30 ordered foot pairs.

    Args:
        p: (M, 6, 2) feet projected on the plane ⟂ gravity.
        S: (M, 6) support sets.

    Returns:
        (a, d, edge): each pair's start (M, 30, 2) and direction (M, 30, 2), and whether it is
        an edge of that support polygon, counter-clockwise (every other support on its left,
        within 1e-12 of the pair's length). Collinear supports on the hull make both the short
        and the long pairs edges; supports all on one line make every pair along it an edge in
        both directions.
    """
    M = len(p)
    a, d = np.empty((M, 30, 2)), np.empty((M, 30, 2))
    edge = np.empty((M, 30), dtype=bool)
    _edges_batch(np.ascontiguousarray(p, dtype=float), np.ascontiguousarray(S), a, d, edge)
    return a, d, edge


@helper
def _inner_distance(
    q0: float, q1: float, a: FloatArray, d: FloatArray, length: FloatArray, n: int
) -> float:
    """The centre of mass's distance to the left of pair n's line (negative to its right)."""
    L = max(length[n], 1e-12)
    r0, r1 = q0 - a[n, 0], q1 - a[n, 1]
    dist: float = (d[n, 0] * r1 - d[n, 1] * r0) / L
    return dist


@helper
def _margin_of(
    p: FloatArray,
    q0: float,
    q1: float,
    S: NDArray[np.bool_],
    a: FloatArray,
    d: FloatArray,
    length: FloatArray,
    edge: NDArray[np.bool_],
    inner: float,
    line: bool,
    any_edge: bool,
) -> float:
    """One stance's margin from its edge table (:func:`_stance_edges`), feet p (6, 2),
    centre of mass (q0, q1) and supports S (6,), given the least distance inside its edges
    (``inner``), whether an edge runs both ways (the supports on a line) and whether there is
    any."""
    if not any_edge:  # every support at one point: minus the distance to it
        near = math.inf
        for k in range(6):
            if S[k]:
                near = min(near, math.hypot(q0 - p[k, 0], q1 - p[k, 1]))
        return -near
    if inner >= 0.0 and not line:
        return inner
    gap_min = math.inf  # outside, or on a line: minus the distance to the nearest edge
    for n in range(30):
        if edge[n]:
            L = max(length[n], 1e-12)
            r0, r1 = q0 - a[n, 0], q1 - a[n, 1]
            t = min(max((r0 * d[n, 0] + r1 * d[n, 1]) / (L * L), 0.0), 1.0)
            gap_min = min(gap_min, math.hypot(r0 - t * d[n, 0], r1 - t * d[n, 1]))
    return -gap_min


@helper
def _check(S: NDArray[np.bool_]) -> bool:
    """Whether every support set S (M, 6) has three feet or more."""
    for m in range(S.shape[0]):
        if S[m].sum() < 3:
            return False
    return True


@kernel
def _margins(p: FloatArray, q: FloatArray, S: NDArray[np.bool_], out: FloatArray) -> bool:
    """:func:`stability_margins` of M stances, projected: feet p (M, 6, 2), centres of mass
    q (M, 2), supports S (M, 6), into out (M,); False (nothing written) where a support set
    has fewer than three feet."""
    if not _check(S):
        return False
    a, d, length = np.empty((30, 2)), np.empty((30, 2)), np.empty(30)
    edge = np.empty(30, dtype=np.bool_)
    for m in range(p.shape[0]):
        pm, q0, q1 = p[m], q[m, 0], q[m, 1]
        _stance_edges(pm, S[m], a, d, length, edge)
        inner, line, any_edge = math.inf, False, False
        for n in range(30):
            if edge[n]:
                any_edge = True
                line = line or edge[_REVERSED[n]]
                inner = min(inner, _inner_distance(q0, q1, a, d, length, n))
        out[m] = _margin_of(pm, q0, q1, S[m], a, d, length, edge, inner, line, any_edge)
    return True


@kernel
def _shared_feet_margins(
    p: FloatArray, q: FloatArray, S: NDArray[np.bool_], out: FloatArray
) -> bool:
    """The margins of P support sets S (P, 6) for each of N states, feet p (N, 6, 2) and
    centres of mass q (N, 2), into out (N, P); as :func:`_margins` (False: too few feet),
    the ordered pairs' lengths taken once per state."""
    if not _check(S):
        return False
    a, d, length = np.empty((30, 2)), np.empty((30, 2)), np.empty(30)
    edge = np.empty(30, dtype=np.bool_)
    right, dist = np.empty(30, dtype=np.int64), np.empty(30)
    bits = np.zeros(S.shape[0], dtype=np.int64)  # each support set's feet as bits
    for k in range(S.shape[0]):
        for f in range(6):
            if S[k, f]:
                bits[k] |= 1 << f
    for m in range(p.shape[0]):
        pm, q0, q1 = p[m], q[m, 0], q[m, 1]
        # what no support set changes, once per state: every pair's start, direction and
        # length, which feet lie right of it (as bits), and the centre of mass's distance
        # inside it
        for n in range(30):
            i, j = _PAIRS[n, 0], _PAIRS[n, 1]
            a[n, 0], a[n, 1] = pm[i, 0], pm[i, 1]
            d[n, 0], d[n, 1] = pm[j, 0] - a[n, 0], pm[j, 1] - a[n, 1]
            length[n] = math.hypot(d[n, 0], d[n, 1])
            tol = _tolerance(length[n])
            right[n] = 0
            for f in range(6):
                if not _side(pm, a, d, n, f) >= tol:
                    right[n] |= 1 << f
            # a pair of one foot (or of feet closer than 1e-9) is never an edge
            if not length[n] > 1e-9:
                right[n] = -1
            dist[n] = _inner_distance(q0, q1, a, d, length, n)
        for k in range(S.shape[0]):  # each support set: _stance_sides, then its margin
            Sk, b = S[k], bits[k]
            inner, line, any_edge = math.inf, False, False
            for n in range(30):  # both feet stand, and no other support lies right of it
                pair = (1 << _PAIRS[n, 0]) | (1 << _PAIRS[n, 1])
                edge[n] = (b & pair) == pair and (right[n] & b) == 0
            for n in range(30):
                if edge[n]:
                    any_edge = True
                    line = line or edge[_REVERSED[n]]
                    inner = min(inner, dist[n])
            out[m, k] = _margin_of(pm, q0, q1, Sk, a, d, length, edge, inner, line, any_edge)
    return True


def _basis_matrix(gravity: Any) -> FloatArray:
    """(3, 2) the plane's basis (e1, e2) as columns: feet @ it projects them."""
    if gravity is GRAVITY:
        return _DEFAULT_BASIS
    e1, e2, _ = plane_basis(gravity)
    return np.stack((e1, e2), axis=1)


def _require_finite(c: FloatArray, f: FloatArray) -> None:
    if not (finite(c) and finite(f)):
        raise InvalidInputError("stability_margins: com and feet must be finite")


def _run(
    kernel_fn: Any, p: FloatArray, q: FloatArray, S: NDArray[np.bool_], out: FloatArray
) -> None:
    if not kernel_fn(p, q, S, out):
        raise InvalidInputError("every support set needs at least three stance feet")


def support_margins(com: Any, feet: Any, supports: Any, gravity: Any = GRAVITY) -> FloatArray:
    """Static margins of many support sets for one state or a batch of them.

    Args:
        com: (..., 3) centres of mass [m].
        feet: (..., 6, 3) feet [m], the same batch shape.
        supports: (P, 6) booleans, at least three stance feet per row.
        gravity: Direction of projection.

    Returns:
        (..., P) each row's static stability margin in each state, as
        :func:`static_stability_margin` (:func:`stability_margins` with the feet shared; the
        30 foot pairs' lengths are taken once per state).
    """
    S = np.ascontiguousarray(supports, dtype=bool)
    if S.ndim != 2 or S.shape[1] != 6:
        raise InvalidInputError(f"supports must have shape (P, 6), got {S.shape}")
    c = np.asarray(com, dtype=float)
    f = np.asarray(feet, dtype=float)
    if c.shape[-1:] != (3,) or f.shape != (*c.shape[:-1], 6, 3):
        raise InvalidInputError(
            f"support_margins needs com (..., 3) and feet (..., 6, 3); got {c.shape}, {f.shape}"
        )
    _require_finite(c, f)
    basis = _basis_matrix(gravity)
    batch = c.shape[:-1]
    N = math.prod(batch)
    # one vector at a time (as stability_margins projects one centre of mass)
    q = (c.reshape(N, 1, 3) @ basis).reshape(N, 2)
    out = np.empty((N, len(S)))
    _run(_shared_feet_margins, (f.reshape(N, 6, 3) @ basis), q, S, out)
    return out.reshape(*batch, len(S))


def stability_margins(com: Any, feet: Any, supports: Any, gravity: Any = GRAVITY) -> FloatArray:
    """Static stability margins of many stances at once [m], as :func:`static_stability_margin`.

    Args:
        com: (..., 3) centres of mass [m].
        feet: (..., 6, 3) feet [m].
        supports: (..., 6) booleans, at least three stance feet each.
        gravity: Direction of projection.

    The batch shapes broadcast (one set of feet against many support sets, say;
    :func:`support_margins` is quicker for that). The hull edges of every support set come
    from one (30, 6) table of which side of each ordered foot pair the other feet lie on: a
    pair is an edge when every other support lies to its left. Inside, the least edge
    distance; outside (or with every support on one line), minus the distance to the nearest
    edge.
    """
    c = np.asarray(com, dtype=float)
    f = np.asarray(feet, dtype=float)
    S = np.asarray(supports, dtype=bool)
    if c.shape[-1:] != (3,) or f.shape[-2:] != (6, 3) or S.shape[-1:] != (6,):
        raise InvalidInputError(
            f"stability_margins needs com (..., 3), feet (..., 6, 3), supports (..., 6); got "
            f"{c.shape}, {f.shape}, {S.shape}"
        )
    _require_finite(c, f)
    basis = _basis_matrix(gravity)
    p, q = f @ basis, c @ basis  # (..., 6, 2), (..., 2)
    if p.shape[:-2] == q.shape[:-1] == S.shape[:-1]:  # nothing to broadcast
        shape = S.shape[:-1]
    else:
        shape = np.broadcast_shapes(p.shape[:-2], q.shape[:-1], S.shape[:-1])
        p = np.broadcast_to(p, (*shape, 6, 2))
        q = np.broadcast_to(q, (*shape, 2))
        S = np.broadcast_to(S, (*shape, 6))
    M = math.prod(shape)
    out = np.empty(M)
    _run(
        _margins,
        np.ascontiguousarray(p).reshape(M, 6, 2),
        np.ascontiguousarray(q).reshape(M, 2),
        np.ascontiguousarray(S).reshape(M, 6),
        out,
    )
    return out.reshape(shape)


def energy_stability_margin(com: Any, feet: Any, support: Any, gravity: Any = GRAVITY) -> float:
    """Normalized energy stability margin [m]: over the support polygon's edges, the least rise
    of the centre of mass, against gravity, when the robot tips about that edge (the line
    through the two stance feet in 3-D). When the projected centre of mass is outside the
    polygon the robot is already tipping: the static margin (negative) is returned."""
    ssm = static_stability_margin(com, feet, support, gravity)
    if ssm <= 0.0:
        return ssm
    c, f, _ = _inputs(com, feet, support)
    _, legs = support_polygon(feet, support, gravity)
    _, _, up = plane_basis(gravity)
    best = math.inf
    for i in range(len(legs)):
        a, b = f[legs[i]], f[legs[(i + 1) % len(legs)]]
        u = (b - a) / np.linalg.norm(b - a)
        o = a + ((c - a) @ u) * u  # the centre of mass's circle about the edge
        r = c - o
        R = float(np.linalg.norm(r))
        up_perp = up - (up @ u) * u  # the highest point of the circle lies along this
        h = R * float(np.linalg.norm(up_perp)) - float(r @ up)
        best = min(best, h)
    return best
