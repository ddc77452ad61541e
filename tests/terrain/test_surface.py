"""Terrain surfaces: factories, sharp edges, queries, mesh, files, bad input."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexplan.errors import InvalidInputError, NonFiniteError
from hexplan.terrain import OutsideMapError, Segment, Terrain
from hexplan.terrain.surface import (
    _ALL_25,
    _blend,
    _departure_numpy,
    _departures,
    _pit_depth_numpy,
    _pit_depths,
    _rise_numpy,
    _rises,
    _square_offsets,
    cell_corners,
    mesh_height,
)


def test_flat_and_extents() -> None:
    t = Terrain.flat()
    assert t.height_at(0.3, 0.1) == 0.0
    assert t.x_range == pytest.approx((-1.0, 3.0)) and t.y_range == pytest.approx((-0.6, 0.6))


def test_a_replaced_terrain_derives_its_own_extents_and_queries() -> None:
    """``dataclasses.replace`` with other heights makes a terrain with its own cache: its
    extents, its batch and its highest sample, not the original's."""
    t = Terrain.flat()
    t.batch(), t.max_height()  # cached on t
    small = dataclasses.replace(t, heights=np.full((11, 21), 0.2), origin=(0.5, -0.3))
    assert small.shape == (11, 21) and t.shape != small.shape
    assert small.x_range == (0.5, 0.5 + 10 * t.resolution) and small.y_range[0] == -0.3
    assert small.max_height() == 0.2 and t.max_height() == 0.0
    assert small.batch() is not t.batch()
    assert small.height_at(0.6, -0.2) == pytest.approx(0.2) and t.height_at(0.6, -0.2) == 0.0


def test_trench_is_a_hole_with_sharp_edges() -> None:
    t = Terrain.trench(0.10, depth=0.15, start=0.6)
    # the opening at ground level is exactly [0.6, 0.7]; one cell in, the full depth
    assert t.height_at(0.6, 0.0) == 0.0 and t.height_at(0.7, 0.0) == 0.0
    assert t.height_at(0.61, 0.0) == pytest.approx(-0.15)
    assert t.height_at(0.69, 0.0) == pytest.approx(-0.15)
    assert t.height_at(0.65, 0.3) == pytest.approx(-0.15)
    assert t.height_at(0.59, 0.0) == 0.0 and t.height_at(0.71, 0.0) == 0.0


def test_steps_up_and_down_have_their_edge_at_start() -> None:
    up = Terrain.step(0.08, start=0.5)
    assert up.height_at(0.5, 0.0) == pytest.approx(0.08)
    assert up.height_at(0.49, 0.0) == 0.0
    down = Terrain.step(-0.08, start=0.5)
    assert down.height_at(0.5, 0.0) == 0.0
    assert down.height_at(0.51, 0.0) == pytest.approx(-0.08)
    assert up.features[0]["kind"] == "step_up" and down.features[0]["kind"] == "step_down"


def test_slope_height_and_normal() -> None:
    a = math.radians(33)
    t = Terrain.slope(a, start=0.5, length=1.0)
    assert t.height_at(1.0, 0.0) == pytest.approx(0.5 * math.tan(a))
    assert t.height_at(2.0, 0.0) == pytest.approx(1.0 * math.tan(a))  # flat top
    n = t.normal_at(1.0, 0.0)
    np.testing.assert_allclose(n, [-math.sin(a), 0.0, math.cos(a)], atol=1e-9)
    with pytest.raises(InvalidInputError, match="within ±80°"):
        Terrain.slope(math.radians(85))


@settings(max_examples=100, deadline=None)
@given(st.floats(-0.99, 2.99), st.floats(-0.59, 0.59))
def test_height_matches_the_mesh(x: float, y: float) -> None:
    t = Terrain.rough(0.04, seed=3)
    m = t.mesh
    # the mesh's vertex under the nearest sample has the sample's height
    i = round((x - t.origin[0]) / t.resolution)
    j = round((y - t.origin[1]) / t.resolution)
    v = m.vertices[i * t.shape[1] + j]
    assert v[2] == pytest.approx(t.height_at(v[0], v[1]), abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(["rough", "step", "trench"]))
def test_mesh_height_is_the_triangles_plane(seed: int, kind: str) -> None:
    # mesh_height against the triangles themselves: the face of Terrain.triangles() that
    # holds the point (barycentric coordinates), its plane's height there; NaN off the map
    t = {
        "rough": Terrain.rough(0.05, seed=seed, x_range=(-0.1, 0.2), y_range=(-0.1, 0.1)),
        "step": Terrain.step(0.08, start=0.05, x_range=(-0.1, 0.2), y_range=(-0.1, 0.1)),
        "trench": Terrain.trench(0.1, start=0.03, x_range=(-0.1, 0.2), y_range=(-0.1, 0.1)),
    }[kind]
    verts, faces = t.triangles()
    (x0, y0), (x1, y1) = t.origin, (t.x_range[1], t.y_range[1])
    nx, ny = t.shape
    args = (t.heights.ravel(), 0, nx, ny, x0, y0, t.resolution, x1, y1)
    rng = np.random.default_rng(seed)
    tri = verts[faces]  # (F, 3, 3)
    for x, y in zip(rng.uniform(x0, x1, 25), rng.uniform(y0, y1, 25), strict=True):
        a, b, c = tri[:, 0, :2], tri[:, 1, :2], tri[:, 2, :2]
        det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
        l1 = ((x - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (y - a[:, 1])) / det
        l2 = ((b[:, 0] - a[:, 0]) * (y - a[:, 1]) - (x - a[:, 0]) * (b[:, 1] - a[:, 1])) / det
        inside = (l1 >= -1e-9) & (l2 >= -1e-9) & (l1 + l2 <= 1 + 1e-9)
        k = int(np.flatnonzero(inside)[0])
        want = (
            tri[k, 0, 2]
            + l1[k] * (tri[k, 1, 2] - tri[k, 0, 2])
            + l2[k] * (tri[k, 2, 2] - tri[k, 0, 2])
        )
        assert mesh_height(*args, x, y) == pytest.approx(want, abs=1e-12)
    assert math.isnan(mesh_height(*args, x1 + 1e-6, y0)) and math.isnan(
        mesh_height(*args, x0, y0 - 1e-6)
    )


def test_vectorized_queries_and_outside_the_map() -> None:
    t = Terrain.step(0.05, start=0.0)
    z = t.height_at(np.array([-0.5, 0.5]), np.array([0.0, 0.0]))
    np.testing.assert_allclose(z, [0.0, 0.05])
    with pytest.raises(OutsideMapError, match=r"point \(5\.000, 0\.000\) m is outside the terrain"):
        t.height_at(5.0, 0.0)
    z = t.height_at(np.array([0.5, 5.0]), np.array([0.0, 0.0]), outside="nan")
    assert z[0] == pytest.approx(0.05) and np.isnan(z[1])
    with pytest.raises(InvalidInputError, match="must be finite"):
        t.height_at(float("nan"), 0.0)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(["rough", "step", "trench", "course"]))
def test_heights_are_numpys_bilinear_to_the_bit(seed: int, kind: str) -> None:
    # the compiled interpolation against numpy's corners-and-blend arithmetic (ground_tests'):
    # points anywhere, on the map's edges and its samples, and off it (clamped, or NaN)
    t = {
        "rough": lambda: Terrain.rough(0.05, seed=seed % 5),
        "step": lambda: Terrain.step(0.08, start=0.3),
        "trench": lambda: Terrain.trench(0.1, start=0.3),
        "course": Terrain.demo_course,
    }[kind]()
    rng = np.random.default_rng(seed)
    (x0, x1), (y0, y1) = t.x_range, t.y_range
    x, y = rng.uniform(x0 - 0.1, x1 + 0.1, 400), rng.uniform(y0 - 0.1, y1 + 0.1, 400)
    x[:100] = x0 + rng.integers(0, t.shape[0], 100) * t.resolution  # on the samples
    y[:100] = y0 + rng.integers(0, t.shape[1], 100) * t.resolution
    x[100:110], x[110:120], y[120:130], y[130:140] = x0, x1, y0, y1
    nx, ny = t.shape
    numpy = _blend(*cell_corners(t.heights.reshape(-1), 0, nx, ny, *t.origin, t.resolution, x, y))
    np.testing.assert_array_equal(t._bilinear(x, y).view(np.uint64), numpy.view(np.uint64))
    inside = t.contains(x, y)
    assert inside.any() and not inside.all()
    z = t.height_at(x, y, outside="nan")
    np.testing.assert_array_equal(z[inside].view(np.uint64), numpy[inside].view(np.uint64))
    assert np.isnan(z[~inside]).all()
    # broadcast shapes, a scalar, and a NaN coordinate (NaN, not a read off the map)
    grid = t.height_at(x[:5, None], y[None, :7], outside="nan")
    assert grid.shape == (5, 7)
    np.testing.assert_array_equal(grid[:, 0], t.height_at(x[:5], y[0], outside="nan"))
    assert isinstance(t.height_at(float(x[0]), float(y[0])), float)
    assert np.isnan(t._bilinear(np.array([np.nan, x[0]]), y[0])[0])


def test_height_at_names_a_bad_outside() -> None:
    with pytest.raises(InvalidInputError, match="outside is 'raise' or 'nan', got 'clamp'"):
        Terrain.flat().height_at(0.0, 0.0, outside="clamp")  # type: ignore[arg-type]


def test_rough_is_seeded() -> None:
    a, b, c = Terrain.rough(0.03, seed=1), Terrain.rough(0.03, seed=1), Terrain.rough(0.03, seed=2)
    np.testing.assert_array_equal(a.heights, b.heights)
    assert not np.array_equal(a.heights, c.heights)
    assert np.abs(a.heights).max() == pytest.approx(0.03)


def test_course_chains_features_and_carries_the_level() -> None:
    t = Terrain.course(
        [
            Segment("step", height=0.05, length=0.4),
            Segment("trench", width=0.1, length=0.4),
            Segment("slope", angle=math.radians(10), length=0.5),
        ],
        start=0.2,
    )
    assert t.height_at(0.1, 0) == 0.0
    assert t.height_at(0.3, 0) == pytest.approx(0.05)  # on the step
    assert t.height_at(0.65, 0) == pytest.approx(0.05 - 0.15)  # in the trench, below the tread
    assert t.height_at(0.9, 0) == pytest.approx(0.05)  # past it
    assert t.height_at(1.5, 0) == pytest.approx(0.05 + 0.4 * math.tan(math.radians(10)))
    assert t.height_at(1.8, 0) == pytest.approx(0.05 + 0.5 * math.tan(math.radians(10)))
    assert [f["kind"] for f in t.features] == ["step_up", "trench", "slope"]


def test_demo_course_is_the_documented_sequence() -> None:
    t = Terrain.demo_course()
    assert [f["kind"] for f in t.features] == ["slope", "trench", "step_up", "step_down"]
    top = 0.5 * math.tan(math.radians(15))
    assert t.height_at(0.5, 0) == 0.0
    assert t.height_at(1.1, 0) == pytest.approx(top)  # the slope's top
    assert t.height_at(1.54, 0) == pytest.approx(top - 0.2)  # in the trench
    assert t.height_at(2.3, 0) == pytest.approx(top + 0.06)  # on the step up
    assert t.height_at(3.2, 0) == pytest.approx(top)  # the goal, past the step down
    assert t.height_at(3.4, 0) == pytest.approx(top)  # the map reaches past the goal


def test_save_and_load_round_trip(tmp_path: Path) -> None:
    t = Terrain.trench(0.1, start=0.4)
    t.save(tmp_path / "t.npz")
    u = Terrain.load(tmp_path / "t.npz")
    np.testing.assert_array_equal(u.heights, t.heights)
    assert (u.resolution, u.origin, u.name, u.features) == (
        t.resolution,
        t.origin,
        t.name,
        t.features,
    )
    with pytest.raises(InvalidInputError, match="does not exist"):
        Terrain.load(tmp_path / "missing.npz")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(InvalidInputError, match="is not a hexplan terrain file"):
        Terrain.load(tmp_path / "bad.npz")


def test_bad_heightfields() -> None:
    with pytest.raises(NonFiniteError, match=r"Terrain\.heights must be finite"):
        Terrain(np.array([[0.0, np.nan], [0.0, 0.0]]))
    with pytest.raises(InvalidInputError, match="at least 2×2"):
        Terrain(np.zeros((1, 5)))
    with pytest.raises(InvalidInputError, match=r"Terrain\.resolution must be > 0"):
        Terrain(np.zeros((3, 3)), resolution=0.0)


def test_max_height_bound_is_an_upper_bound() -> None:
    t = Terrain.rough(0.05, seed=4)
    rng = np.random.default_rng(0)
    lo = rng.uniform([-0.9, -0.5], [2.5, 0.4], size=(300, 2))
    hi = lo + rng.uniform(0.0, 0.3, size=(300, 2))
    bound = t.max_height_in(lo, hi)
    for k in range(300):
        xs = np.linspace(lo[k, 0], min(hi[k, 0], 2.99), 15)
        ys = np.linspace(lo[k, 1], min(hi[k, 1], 0.59), 15)
        X, Y = np.meshgrid(xs, ys)
        assert t.height_at(X, Y).max() <= bound[k] + 1e-12
        assert t.max_height_in_box(*lo[k], *hi[k]) == bound[k]


@settings(max_examples=40, deadline=None)
@given(
    st.floats(-0.6, 0.6),
    st.floats(-0.6, 0.6),
    st.floats(-0.5, 0.5),
    st.floats(0.0, 1.0),
    st.floats(-0.3, 0.3),
)
def test_a_plane_is_even_anywhere(gx: float, gy: float, z0: float, x: float, y: float) -> None:
    xs, ys = np.meshgrid(np.arange(81) * 0.02 - 0.4, np.arange(41) * 0.02 - 0.4, indexing="ij")
    t = Terrain(z0 + gx * xs + gy * ys, resolution=0.02, origin=(-0.4, -0.4))
    assert t.unevenness([x], [y])[0] == pytest.approx(0.0, abs=1e-9)


def test_unevenness_finds_edges_and_the_map_border() -> None:
    trench = Terrain.trench(0.1, depth=0.2, start=0.6)
    u = trench.unevenness([0.3, 0.6, 0.7, 0.9], [0.0, 0.0, 0.0, 0.0])
    assert u[0] == 0.0 and u[3] == 0.0  # flat ground on either side
    assert u[1] > 0.05 and u[2] > 0.05  # the trench's two edges
    step = Terrain.step(0.08, start=0.6)
    assert step.unevenness([0.59], [0.0])[0] > 0.02
    slope = Terrain.slope(0.576, start=0.6, length=1.2)  # 33°: a plane but at its foot
    assert slope.unevenness([0.9], [0.0])[0] < 1e-9
    assert slope.unevenness([0.6], [0.0])[0] < 0.01
    x_end = trench.x_range[1]
    assert trench.unevenness([x_end - 0.01], [0.0])[0] == np.inf  # the square leaves the map
    with pytest.raises(InvalidInputError, match="finite"):
        trench.unevenness([np.nan], [0.0])
    with pytest.raises(InvalidInputError, match="radius"):
        trench.unevenness([0.3], [0.0], radius=0.0)


def test_rise_tells_a_risers_base_from_a_rim() -> None:
    step = Terrain.step(0.08, start=0.6)
    # before the riser, within 30 mm: the ground rises by the step; on top at its edge: no
    assert step.rise([0.58, 0.62, 0.3], [0.0, 0.0, 0.0]) == pytest.approx([0.08, 0.0, 0.0])
    down = Terrain.step(-0.08, start=0.6)
    assert down.rise([0.58, 0.62], [0.0, 0.0]) == pytest.approx([0.0, 0.08])  # below it
    trench = Terrain.trench(0.1, depth=0.2, start=0.6)
    r = trench.rise([0.58, 0.72, 0.62], [0.0, 0.0, 0.0])
    assert r[0] == 0.0 and r[1] == 0.0 and r[2] == pytest.approx(0.2)  # rims; inside it
    slope = Terrain.slope(0.576, start=0.6, length=1.2)  # even, though it rises
    assert slope.rise([0.9], [0.0])[0] == pytest.approx(0.03 * math.tan(0.576), rel=1e-6)
    assert slope.unevenness([0.9], [0.0])[0] < 1e-9
    assert trench.rise([trench.x_range[1] - 0.01], [0.0])[0] == np.inf
    with pytest.raises(InvalidInputError, match="rise: x and y"):
        trench.rise([0.3, 0.4], [0.0])


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 10_000),
    st.sampled_from(["rough", "step", "trench", "course"]),
    st.floats(0.005, 0.2),
    st.floats(-math.pi, math.pi),
)
def test_the_ground_queries_samples_and_rules_are_numpys(
    seed: int, kind: str, r: float, yaw: float
) -> None:
    """unevenness, rise and pit_depth sample the ground around their points in one compiled
    pass (Terrain._around) and read their rules in kernels: the samples are height_at's to
    the bit, on and off the map, and each rule is its numpy reading's value (a zero's sign
    aside: numpy's maximum of +0 and -0 is its own) on those samples, with unknown ones, ties
    and a row off the map among them."""
    t = {
        "rough": Terrain.rough(0.05, seed=seed % 7),
        "step": Terrain.step(0.08, start=0.6),
        "trench": Terrain.trench(0.1, depth=0.15, start=0.6),
        "course": Terrain.demo_course(),
    }[kind]
    rng = np.random.default_rng(seed)
    (x0, x1), (y0, y1) = t.x_range, t.y_range
    x = rng.uniform(x0 - 0.1, x1 + 0.1, 12)
    y = rng.uniform(y0 - 0.1, y1 + 0.1, 12)
    x[:3] = (x0, x1 - r / 2, x1)  # on the map's edge, a square over it, the far corner
    ox, oy, fit, A_T = _square_offsets(r)
    Z = t._around(x, y, ox, oy)
    want = t.height_at(x[:, None] + ox, y[:, None] + oy, outside="nan")
    assert Z.tobytes() == np.asarray(want).tobytes()
    assert np.isnan(Z).any(axis=1).any() and (~np.isnan(Z).any(axis=1)).any()
    Z[3] = Z[3, 12]  # a flat square: every sample ties
    Z[4, ::3] = np.nan  # unknown samples inside the map
    front = ox * math.cos(yaw) + oy * math.sin(yaw) > 0.0
    front[12] = True
    for counted in (front, _ALL_25):
        got = np.empty(len(Z))
        _rises(Z, counted, got)
        np.testing.assert_array_equal(got, _rise_numpy(Z, counted))
    resid = Z - (Z @ fit) @ A_T
    got = np.empty(len(Z))
    _departures(Z, resid, got)
    np.testing.assert_array_equal(got, _departure_numpy(Z, resid))
    line = t._around(x, y, np.linspace(-r, r, 9) * math.cos(yaw), np.linspace(-r, r, 9) * 0.3)
    line[5, :4] = np.nan  # nothing known behind one point
    line[6, 4] = np.nan  # the point itself unknown
    line[7] = line[7, 0]  # level all along
    got = np.empty(len(line))
    _pit_depths(line, got)
    np.testing.assert_array_equal(got, _pit_depth_numpy(line))


def test_rise_ahead_counts_only_the_ground_in_front() -> None:
    step = Terrain.step(0.08, start=0.6)
    down = Terrain.step(-0.08, start=0.6)
    x, y = [0.58, 0.62], [0.0, 0.0]
    # walking +x: the riser before a foot at a step's base counts, the one behind a foot set
    # down a step does not; walking back (-x) the other way round
    assert step.rise(x, y, ahead=(1.0, 0.0)) == pytest.approx([0.08, 0.0])
    assert down.rise(x, y, ahead=(1.0, 0.0)) == pytest.approx([0.0, 0.0])
    assert down.rise(x, y, ahead=(-1.0, 0.0)) == pytest.approx([0.0, 0.08])
    # a heading askew still sees the riser in front (its length does not matter)
    yaw = 0.4
    d = (3 * math.cos(yaw), 3 * math.sin(yaw))
    assert step.rise([0.58], [0.0], ahead=d)[0] == pytest.approx(0.08)
    # a slope rises ahead of a foot walking up it, not of one walking down
    slope = Terrain.slope(0.576, start=0.6, length=1.2)
    assert slope.rise([0.9], [0.0], ahead=(1.0, 0.0))[0] == pytest.approx(
        0.03 * math.tan(0.576), rel=1e-6
    )
    assert slope.rise([0.9], [0.0], ahead=(-1.0, 0.0))[0] == 0.0
    assert step.rise([step.x_range[1] - 0.01], [0.0], ahead=(1.0, 0.0))[0] == np.inf
    for bad in ((0.0, 0.0), (np.nan, 1.0), (1.0,)):
        with pytest.raises(InvalidInputError, match="ahead"):
            step.rise([0.58], [0.0], ahead=bad)


def test_pit_depth_is_the_depth_of_a_trench_inside_it_only() -> None:
    trench = Terrain.trench(0.1, depth=0.12, start=0.6)
    x = np.array([0.3, 0.58, 0.62, 0.65, 0.68, 0.72, 0.9])
    d = trench.pit_depth(x, np.zeros_like(x))
    assert d[2:5] == pytest.approx([0.12] * 3)  # inside: both rims within reach
    assert (d[[0, 1, 5, 6]] == 0.0).all()  # the rims and the ground beyond
    # a trench wider than the reach: its middle reads 0 (one side's rim out of reach)
    wide = Terrain.trench(0.4, depth=0.12, start=0.6)
    assert wide.pit_depth([0.8], [0.0], reach=0.12)[0] == 0.0
    assert wide.pit_depth([0.8], [0.0], reach=0.25)[0] == pytest.approx(0.12)
    # along y the walls are not on either side: no pit
    assert trench.pit_depth([0.65], [0.0], direction=(0.0, 1.0))[0] == 0.0
    # steps up and down and slopes have no ground higher on both sides
    for t in (
        Terrain.step(0.08, start=0.6),
        Terrain.step(-0.08, start=0.6),
        Terrain.slope(0.576, start=0.6, length=0.5),
    ):
        assert (t.pit_depth(x, np.zeros_like(x)) < 1e-9).all()
    assert trench.pit_depth([trench.x_range[1] + 1.0], [0.0])[0] == 0.0  # off the map
    with pytest.raises(InvalidInputError, match="pit_depth: x and y"):
        trench.pit_depth([np.nan], [0.0])
    with pytest.raises(InvalidInputError, match="reach"):
        trench.pit_depth([0.6], [0.0], reach=-1.0)
    with pytest.raises(InvalidInputError, match="direction"):
        trench.pit_depth([0.6], [0.0], direction=(0.0, 0.0))


_FOOTING_TERRAINS = (
    Terrain.trench(0.1, depth=0.12, start=0.6),
    Terrain.step(0.08, start=0.6),
    Terrain.step(-0.08, start=0.6),
    Terrain.slope(0.576, start=0.6, length=0.5),
    Terrain.rough(0.05, seed=3),
)


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 10_000),
    st.sampled_from(range(len(_FOOTING_TERRAINS))),
    st.integers(0, 6),
    st.floats(-math.pi, math.pi),
    st.sampled_from([0.01, 0.03, 0.05]),
    st.sampled_from([0.05, 0.12, 0.3]),
)
def test_footing_is_the_queries_one_by_one(
    seed: int, k: int, n: int, heading: float, radius: float, reach: float
) -> None:
    """Every check of :meth:`Terrain.footing` equals its query's to the bit: no points,
    points over the map, at its edges and off it, any heading."""
    t = _FOOTING_TERRAINS[k]
    rng = np.random.default_rng(seed)
    x = rng.uniform(t.x_range[0] - 0.1, t.x_range[1] + 0.1, n)
    y = rng.uniform(t.y_range[0] - 0.1, t.y_range[1] + 0.1, n)
    x[: n // 2] = rng.uniform(0.5, 0.8, n // 2)  # about the feature
    d = (math.cos(heading), math.sin(heading))
    f = t.footing(x, y, radius, d, reach)
    want = (
        t.unevenness(x, y, radius),
        t.rise(x, y, radius),
        t.rise(x, y, radius, ahead=d),
        t.pit_depth(x, y, d, reach),
    )
    got = (f.unevenness, f.rise, f.rise_ahead, f.pit_depth)
    for a, b in zip(got, want, strict=True):
        assert a.shape == (n,) and a.tobytes() == b.tobytes()


def test_footing_refuses_what_its_queries_refuse() -> None:
    t = _FOOTING_TERRAINS[0]
    with pytest.raises(InvalidInputError, match="footing: x and y"):
        t.footing([0.6, np.inf], [0.0, 0.0])
    with pytest.raises(InvalidInputError, match="footing: x and y"):
        t.footing([0.6, 0.7], [0.0])
    with pytest.raises(InvalidInputError, match="footing: radius"):
        t.footing([0.6], [0.0], radius=0.0)
    with pytest.raises(InvalidInputError, match="footing: reach"):
        t.footing([0.6], [0.0], reach=math.nan)
    with pytest.raises(InvalidInputError, match="footing: heading"):
        t.footing([0.6], [0.0], heading=(0.0, 0.0))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000))
def test_ground_tests_agree_with_the_separate_queries(seed: int) -> None:
    t = Terrain.rough(0.05, seed=seed % 7)
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(-1.2, 3.2, 200), rng.uniform(-0.7, 0.7, 200)
    # under the surface, between it and its cell's highest corner, and above both
    ground, top = t._bilinear(x, y), t.cell_max_at(x, y)
    top = np.where(np.isfinite(top), top, ground)  # off the map
    z = np.choose(
        np.arange(200) % 3,
        [ground - rng.uniform(0, 0.02, 200), 0.5 * (ground + top), top + rng.uniform(0, 0.02, 200)],
    )
    inside, below, suspect = t.ground_tests(x, y, z)
    np.testing.assert_array_equal(inside, t.contains(x, y))
    np.testing.assert_array_equal(below, inside & (z <= t._bilinear(x, y)))
    np.testing.assert_array_equal(suspect, inside & ~below & (z <= t.cell_max_at(x, y)))
    assert below.any() and suspect.any() and (inside & ~below & ~suspect).any()


_EDGES = st.sampled_from([-1.0, -0.0, 0.0, 2.0, -2.0, math.nan, math.inf, -math.inf])


@settings(max_examples=300, deadline=None)
@given(
    st.one_of(st.floats(-3.0, 6.0), _EDGES),
    st.one_of(st.floats(-3.0, 3.0), _EDGES),
    st.booleans(),
)
def test_one_point_is_on_the_map_as_the_vectorized_test_says(
    x: float, y: float, boxed: bool
) -> None:
    """``contains`` of two floats (Python's or numpy's) answers as its array test does, on
    the map's edges and off them, NaN and infinities among them; a numpy bool either way."""
    t = Terrain.demo_course()
    (x0, x1), (y0, y1) = t.x_range, t.y_range
    for px, py in ((x, y), (x0, y), (x1, y), (x, y0), (x, y1)):
        a, b = (np.float64(px), np.float64(py)) if boxed else (float(px), float(py))
        xa, ya = np.asarray(px), np.asarray(py)
        want = (xa >= x0) & (xa <= x1) & (ya >= y0) & (ya <= y1)
        got = t.contains(a, b)
        assert got == want and type(got) is type(want)
