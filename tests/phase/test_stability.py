"""Stability margins against an independent geometric computation (shapely), 10,000 stances."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexplan.errors import InvalidInputError
from hexplan.model import Hexapod
from hexplan.phase import GAITS, energy_stability_margin, static_stability_margin, support_polygon

shapely = pytest.importorskip("shapely")
from shapely.geometry import MultiPoint, Point  # noqa: E402


def rotation_taking(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rodrigues: the rotation taking unit vector a onto unit vector b."""
    v = np.cross(a, b)
    c = float(a @ b)
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + K + K @ K / (1 + c)


def reference_ssm(
    com: np.ndarray, feet: np.ndarray, support: np.ndarray, gravity: np.ndarray
) -> float:
    R = rotation_taking(gravity / np.linalg.norm(gravity), np.array([0.0, 0.0, -1.0]))
    pts = (feet[support] @ R.T)[:, :2]
    p = Point(*(R @ com)[:2])
    hull = MultiPoint([tuple(x) for x in pts]).convex_hull
    if hull.geom_type != "Polygon":
        return -hull.distance(p)
    return hull.exterior.distance(p) if hull.contains(p) else -hull.distance(p)


def test_static_margin_agrees_with_shapely_on_10000_random_stances() -> None:
    rng = np.random.default_rng(0)
    worst = 0.0
    for k in range(10_000):
        feet = rng.uniform([-0.3, -0.3, -0.2], [0.3, 0.3, 0.0], size=(6, 3))
        n = int(rng.integers(3, 7))
        support = np.zeros(6, dtype=bool)
        support[rng.choice(6, size=n, replace=False)] = True
        com = rng.uniform([-0.2, -0.2, 0.0], [0.2, 0.2, 0.15])
        if k % 2:  # tilted gravity, as on a slope up to 35°
            tilt = rng.uniform(0, math.radians(35))
            az = rng.uniform(0, 2 * math.pi)
            gravity = 9.81 * np.array(
                [math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), -math.cos(tilt)]
            )
        else:
            gravity = np.array([0.0, 0.0, -9.81])
        ours = static_stability_margin(com, feet, support, gravity)
        ref = reference_ssm(com, feet, support, gravity)
        worst = max(worst, abs(ours - ref))
    assert worst < 1e-9


def test_energy_margin_on_level_feet_is_the_tipping_rise() -> None:
    rng = np.random.default_rng(1)
    for _ in range(500):
        feet = rng.uniform([-0.3, -0.3, 0.0], [0.3, 0.3, 0.0], size=(6, 3))
        support = np.ones(6, dtype=bool)
        h = float(rng.uniform(0.05, 0.2))
        com = np.array([*rng.uniform(-0.05, 0.05, 2), h])
        ssm = static_stability_margin(com, feet, support)
        if ssm <= 0:
            continue
        poly, _ = support_polygon(feet, support)
        p = com[:2]
        d = []
        for i in range(len(poly)):
            a, b = poly[i], poly[(i + 1) % len(poly)]
            e = b - a
            d.append(abs(e[0] * (p[1] - a[1]) - e[1] * (p[0] - a[0])) / np.linalg.norm(e))
        expected = min(math.sqrt(di**2 + h**2) - h for di in d)  # rise of a pendulum of arm (d, h)
        assert energy_stability_margin(com, feet, support) == pytest.approx(expected, abs=1e-12)
        assert expected <= ssm


def test_energy_margin_sees_the_downhill_side(robot: Hexapod) -> None:
    feet = np.array(robot.neutral_feet_in_body())
    support = np.ones(6, dtype=bool)
    com = np.array([0.0, 0.0, 0.12])
    level = energy_stability_margin(com, feet, support)
    # on a 25° slope (gravity tilted along -x: downhill is -x), the rear edge is the weak one
    a = math.radians(25)
    g = 9.81 * np.array([-math.sin(a), 0.0, -math.cos(a)])
    tilted = energy_stability_margin(com, feet, support, g)
    assert 0 < tilted < level
    assert static_stability_margin(com, feet, support, g) > 0


def test_tripod_margins_and_outside(robot: Hexapod) -> None:
    feet = robot.neutral_feet_in_body()
    sup = GAITS["tripod"][0].support
    assert static_stability_margin(np.zeros(3), feet, sup) > 0.05
    far = np.array([0.5, 0.0, 0.0])
    assert static_stability_margin(far, feet, sup) < 0
    assert energy_stability_margin(far, feet, sup) == static_stability_margin(far, feet, sup)
    one_side = [True, True, True, False, False, False]  # collinear-ish: right side only
    assert static_stability_margin(np.zeros(3), feet, one_side) < 0


def test_bad_input(robot: Hexapod) -> None:
    feet = robot.neutral_feet_in_body()
    with pytest.raises(InvalidInputError, match="at least three stance feet, got 2"):
        static_stability_margin(np.zeros(3), feet, [True, True] + [False] * 4)
    with pytest.raises(InvalidInputError, match="six booleans"):
        static_stability_margin(np.zeros(3), feet, [True] * 5)
    with pytest.raises(InvalidInputError, match="gravity must be a nonzero"):
        static_stability_margin(np.zeros(3), feet, [True] * 6, gravity=(0, 0, 0))
    bad = np.array(feet)
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="feet must be finite"):
        static_stability_margin(np.zeros(3), bad, [True] * 6)


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402

from hexplan.phase import PHASES, support_margins  # noqa: E402
from hexplan.phase.stability import stability_margins  # noqa: E402

_ALL_SUPPORTS = np.array([p.support for p in PHASES])


@settings(max_examples=300, deadline=None)
@given(
    feet=arrays(float, (6, 3), elements=st.floats(-0.3, 0.3)),
    com=arrays(float, (3,), elements=st.floats(-0.15, 0.15)),
    tilt=arrays(float, (2,), elements=st.floats(-0.6, 0.6)),
)
def test_support_margins_agree_with_the_static_margin(
    feet: np.ndarray, com: np.ndarray, tilt: np.ndarray
) -> None:
    gravity = (tilt[0], tilt[1], -1.0)
    many = support_margins(com, feet, _ALL_SUPPORTS, gravity)
    # inside, outside and on degenerate polygons, to 10 nm: feet a nanometre apart (hypothesis
    # tries them) make a triangle of 1e-10 m² that one method calls a line and the other not
    for k, s in enumerate(_ALL_SUPPORTS):
        assert many[k] == pytest.approx(static_stability_margin(com, feet, s, gravity), abs=1e-8)


@settings(max_examples=100, deadline=None)
@given(
    feet=arrays(float, (4, 6, 3), elements=st.floats(-0.3, 0.3)),
    com=arrays(float, (4, 3), elements=st.floats(-0.15, 0.15)),
    pick=arrays(np.int64, (4,), elements=st.integers(0, len(PHASES) - 1)),
)
def test_stability_margins_batch_each_stance_as_alone(
    feet: np.ndarray, com: np.ndarray, pick: np.ndarray
) -> None:
    feet[1, :, 1] = 0.4 * feet[1, :, 0]  # one stance with every foot on a line
    feet[2, 3] = feet[2, 0]  # one with two feet in one place
    S = _ALL_SUPPORTS[pick]
    many = stability_margins(com, feet, S)
    assert many.shape == (4,)
    for i in range(4):
        assert many[i] == pytest.approx(static_stability_margin(com[i], feet[i], S[i]), abs=1e-9)
    # broadcasting: two centres of mass over each stance
    two = stability_margins(np.stack((com, com + 0.01), axis=1), feet[:, None], S[:, None])
    assert two.shape == (4, 2)
    np.testing.assert_allclose(two[:, 0], many)
    # the compiled pass gives the numpy reading's margins to the bit, also with every foot
    # in one place
    feet[3] = feet[3, 0]
    got = stability_margins(com, feet, S)
    np.testing.assert_array_equal(got, _margins_by_numpy(feet[..., :2], com[:, :2], S))


@settings(max_examples=60, deadline=None)
@given(
    feet=arrays(float, (5, 6, 3), elements=st.floats(-0.3, 0.3)),
    com=arrays(float, (5, 3), elements=st.floats(-0.15, 0.15)),
)
def test_batched_support_margins_are_each_support_set_alone(
    feet: np.ndarray, com: np.ndarray
) -> None:
    feet[1, :, 1] = 0.4 * feet[1, :, 0]  # every foot on a line
    feet[2, 3] = feet[2, 0]  # two feet in one place
    feet[3] = feet[3, 0]  # all six in one place
    many = support_margins(com, feet, _ALL_SUPPORTS)  # the pair lengths shared per state
    assert many.shape == (5, len(_ALL_SUPPORTS))
    want = stability_margins(com[:, None], feet[:, None], _ALL_SUPPORTS[None])
    np.testing.assert_array_equal(many, want)  # to the bit
    np.testing.assert_array_equal(many[0], support_margins(com[0], feet[0], _ALL_SUPPORTS))


def test_stability_margins_bad_input() -> None:
    with pytest.raises(InvalidInputError, match="com"):
        stability_margins(np.zeros(2), np.zeros((6, 3)), np.ones(6, dtype=bool))
    with pytest.raises(InvalidInputError, match="finite"):
        stability_margins(np.full(3, np.nan), np.zeros((6, 3)), np.ones(6, dtype=bool))
    with pytest.raises(InvalidInputError, match="at least three"):
        stability_margins(np.zeros(3), np.zeros((6, 3)), np.array([1, 1, 0, 0, 0, 0], bool))


def test_support_margins_bad_input() -> None:
    feet = np.zeros((6, 3))
    with pytest.raises(InvalidInputError, match="shape"):
        support_margins(np.zeros(3), feet, np.ones(6, dtype=bool))
    with pytest.raises(InvalidInputError, match="at least three"):
        support_margins(np.zeros(3), feet, np.array([[1, 1, 0, 0, 0, 0]], dtype=bool))
    with pytest.raises(InvalidInputError, match="finite"):
        support_margins(np.zeros(3), np.full((6, 3), np.inf), np.ones((1, 6), dtype=bool))
    with pytest.raises(InvalidInputError, match=r"feet \(\.\.\., 6, 3\)"):
        support_margins(np.zeros((2, 3)), feet, np.ones((1, 6), dtype=bool))


def _margins_by_numpy(p: np.ndarray, q: np.ndarray, S: np.ndarray) -> np.ndarray:
    """The batched static margin read in numpy over the 30 ordered foot pairs (the compiled
    pass must give it to the bit): feet p (M, 6, 2) and centres of mass q (M, 2) projected,
    supports S (M, 6)."""
    pairs = np.array([(i, j) for i in range(6) for j in range(6) if i != j])
    rev = np.array([int(np.flatnonzero((pairs == (j, i)).all(1))[0]) for i, j in pairs])
    a = p[:, pairs[:, 0]]
    d = p[:, pairs[:, 1]] - a
    L0 = np.hypot(d[..., 0], d[..., 1])
    side = d[..., 0, None] * (p[:, None, :, 1] - a[:, :, None, 1]) - d[..., 1, None] * (
        p[:, None, :, 0] - a[:, :, None, 0]
    )
    left = side >= -1e-12 * np.maximum(L0, 1e-12)[..., None]
    edge = np.all(left | ~S[:, None], axis=-1) & S[:, pairs[:, 0]] & S[:, pairs[:, 1]] & (L0 > 1e-9)
    L = np.maximum(L0, 1e-12)
    rel = q[:, None] - a
    inner = np.where(edge, (d[..., 0] * rel[..., 1] - d[..., 1] * rel[..., 0]) / L, np.inf)
    t = np.clip((rel[..., 0] * d[..., 0] + rel[..., 1] * d[..., 1]) / (L * L), 0.0, 1.0)
    gap = np.hypot(rel[..., 0] - t * d[..., 0], rel[..., 1] - t * d[..., 1])
    outer = -np.where(edge, gap, np.inf).min(-1)
    line = (edge & edge[:, rev]).any(-1)
    out = np.where((inner.min(-1) >= 0.0) & ~line, inner.min(-1), outer)
    to_feet = np.hypot(q[:, None, 0] - p[..., 0], q[:, None, 1] - p[..., 1])
    return np.where(edge.any(-1), out, -np.where(S, to_feet, np.inf).min(-1))
