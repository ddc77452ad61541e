"""TerrainBatch: many terrains (shapes, resolutions, origins) answer as each one alone."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexplan.errors import InvalidInputError
from hexplan.model import BodyPose, Hexapod
from hexplan.terrain import Terrain
from hexplan.terrain.batch import TerrainBatch, pyramid
from hexplan.terrain.collision import segment_collision, segment_collision_batch

TERRAINS = (
    Terrain.flat(),
    Terrain.step(0.08, start=0.1),
    Terrain.trench(0.1, start=0.05),
    Terrain.rough(0.05, seed=1),
    Terrain(
        np.random.default_rng(3).uniform(0, 0.1, (40, 25)), resolution=0.03, origin=(-0.4, -0.3)
    ),
)


def test_heights_agree_with_each_terrain() -> None:
    batch = TerrainBatch(TERRAINS)
    rng = np.random.default_rng(0)
    env = rng.integers(len(TERRAINS), size=4000)
    x, y = rng.uniform(-1.5, 2.5, 4000), rng.uniform(-1.0, 1.0, 4000)
    z = batch.height_at(env, x, y)
    for e, t in enumerate(TERRAINS):
        m = env == e
        np.testing.assert_array_equal(z[m], t.height_at(x[m], y[m], outside="nan"))
        np.testing.assert_array_equal(batch.contains(e, x[m], y[m]), t.contains(x[m], y[m]))
    assert np.isnan(z).any() and np.isfinite(z).any()  # both on and off the maps


def test_max_height_in_bounds_every_sample_in_the_box() -> None:
    batch = TerrainBatch(TERRAINS)
    rng = np.random.default_rng(1)
    env = rng.integers(len(TERRAINS), size=500)
    lo = np.column_stack((rng.uniform(-0.5, 1.5, 500), rng.uniform(-0.5, 0.5, 500)))
    hi = lo + rng.uniform(0.0, 0.3, (500, 2))
    bound = batch.max_height_in(env, lo, hi)
    _, _, H, inside = batch.samples_in_boxes(env, lo, hi)
    top = np.where(inside, H, -np.inf).max(axis=(1, 2))
    assert np.all(bound >= top)
    for e, t in enumerate(TERRAINS):  # the single terrain's method is the batch of one
        m = env == e
        np.testing.assert_array_equal(t.max_height_in(lo[m], hi[m]), bound[m])
    # the windows hold exactly the grid samples inside each box
    for k in range(0, 500, 50):
        t = TERRAINS[env[k]]
        pts = t.grid_points()
        ok = np.all((pts[:, :2] >= lo[k]) & (pts[:, :2] <= hi[k]), axis=1)
        assert inside[k].sum() == ok.sum()
        np.testing.assert_allclose(np.sort(H[k][inside[k]]), np.sort(pts[ok, 2]))


def test_top_samples_are_the_highest_sample_in_each_box() -> None:
    batch = TerrainBatch(TERRAINS)
    rng = np.random.default_rng(4)
    env = rng.integers(len(TERRAINS), size=600)
    lo = np.column_stack((rng.uniform(-1.3, 3.0, 600), rng.uniform(-0.9, 0.7, 600)))
    hi = lo + rng.uniform(-0.005, 0.08, (600, 2))  # some boxes too small for any sample
    lo[:20] = hi[:20] = [[0.3, 0.0]]  # a point on a sample of the flat and step maps
    _, _, H, inside = batch.samples_in_boxes(env, lo, hi)
    want = np.where(inside, H, -np.inf).max(axis=(1, 2))
    want[~inside.any(axis=(1, 2))] = np.nan
    got = batch.top_samples_in_boxes(env, lo, hi)
    np.testing.assert_array_equal(got, want)
    assert np.isnan(got).any() and np.isfinite(got).any()
    single = TERRAINS[1].batch().top_samples_in_boxes(0, lo[:50], hi[:50])
    np.testing.assert_array_equal(
        single,
        TerrainBatch([TERRAINS[1]]).top_samples_in_boxes(
            np.zeros(50, dtype=np.intp), lo[:50], hi[:50]
        ),
    )
    assert np.isnan(batch.top_samples_in_boxes(0, [[np.nan, 0.0]], [[0.1, 0.1]])).all()
    with pytest.raises(InvalidInputError, match="boxes need lo, hi"):
        batch.top_samples_in_boxes(0, lo[:3], hi[:2])
    with pytest.raises(InvalidInputError, match="terrain indices"):
        batch.top_samples_in_boxes(len(TERRAINS), lo[:3], hi[:3])


@pytest.mark.parametrize("radius", [0.0, 0.004, 0.011, 0.05])
def test_clearances_are_the_top_sample_and_the_ground_read_in_numpy(radius: float) -> None:
    """A sphere's clearance is its bottom above numpy's fmax of the highest sample in its
    square and the ground under its centre, to the bit: off the map, over a trench narrower
    than the sphere, exactly on samples, and with the centre's height NaN."""
    batch = TerrainBatch(TERRAINS)
    rng = np.random.default_rng(5)
    env = rng.integers(len(TERRAINS), size=800)
    c = np.column_stack(
        (rng.uniform(-1.3, 3.0, 800), rng.uniform(-0.9, 0.7, 800), rng.uniform(-0.2, 0.3, 800))
    )
    c[:20, :2] = (0.3, 0.0)
    c[20, 2] = np.nan
    top = batch.top_samples_in_boxes(env, c[:, :2] - radius, c[:, :2] + radius)
    want = c[:, 2] - radius - np.fmax(top, batch.height_at(env, c[:, 0], c[:, 1]))
    got = batch.clearances(env, c, radius)
    assert got.tobytes() == want.tobytes()
    assert np.isnan(got).any() and np.isfinite(got).any() and np.isnan(got[20])
    with pytest.raises(InvalidInputError, match="x and y must be finite"):
        batch.clearances(0, [[np.nan, 0.0, 0.1]], radius)
    with pytest.raises(InvalidInputError, match=r"centres \(B, 3\)"):
        batch.clearances(0, [[0.0, 0.1]], radius)


def test_segment_collision_batch_is_each_configuration_alone(robot: Hexapod) -> None:
    rng = np.random.default_rng(2)
    batch = TerrainBatch(TERRAINS)
    q0 = robot.neutral_configuration()
    qs, bodies, env = [], [], []
    for _ in range(300):
        qs.append(q0 + rng.normal(0, 0.4, (6, 3)))
        bodies.append(
            BodyPose(
                position=(rng.uniform(-0.2, 0.4), rng.uniform(-0.1, 0.1), rng.uniform(0.02, 0.2)),
                rpy=rng.normal(0, 0.2, 3),
            )
        )
        env.append(int(rng.integers(len(TERRAINS))))
    jp = np.array(
        [
            b.points_to_world(robot.joint_positions_in_body(q))
            for q, b in zip(qs, bodies, strict=True)
        ]
    )
    hits = segment_collision_batch(robot, batch, np.array(env), jp[:, :, 2], jp[:, :, 3])
    alone = np.array(
        [
            segment_collision(robot, TERRAINS[e], q, b)
            for q, b, e in zip(qs, bodies, env, strict=True)
        ]
    )
    np.testing.assert_array_equal(hits, alone)
    assert hits.any() and not hits.all()


def test_bad_input() -> None:
    with pytest.raises(InvalidInputError, match="at least one"):
        TerrainBatch([])
    with pytest.raises(InvalidInputError, match="Terrain"):
        TerrainBatch([np.zeros((3, 3))])  # type: ignore[list-item]
    with pytest.raises(InvalidInputError, match="finite"):
        TerrainBatch(TERRAINS).height_at(0, np.nan, 0.0)


def test_replace_puts_a_new_terrain_in_its_slot_and_shared_batches_stay_put() -> None:
    a, b = Terrain.flat(), Terrain.step(0.08, start=0.1)
    batch = TerrainBatch([a, a])
    batch.replace(1, b)
    x, y = np.linspace(-0.5, 1.5, 50), np.zeros(50)
    np.testing.assert_array_equal(batch.height_at(1, x, y), b.height_at(x, y, outside="nan"))
    np.testing.assert_array_equal(batch.height_at(0, x, y), a.height_at(x, y, outside="nan"))
    lo, hi = np.array([[0.05, -0.05]]), np.array([[0.15, 0.05]])
    assert batch.max_height_in(1, lo, hi)[0] == b.max_height_in(lo, hi)[0] > 0.0
    with pytest.raises(InvalidInputError, match="grid"):
        batch.replace(0, Terrain(np.zeros((5, 5))))
    with pytest.raises(InvalidInputError, match="shared"):
        a.batch().replace(0, b)  # a terrain's own batch is read-only


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 37), st.integers(1, 23), st.integers(0, 2**32 - 1))
def test_each_pyramid_level_holds_the_maxima_of_its_blocks(nx: int, ny: int, seed: int) -> None:
    h = np.random.default_rng(seed).normal(size=(nx, ny))
    levels = pyramid(h)
    assert levels[0] is h and min(levels[-1].shape) == 1
    for k, level in enumerate(levels[1:], start=1):
        b = 2**k  # a sample of level k covers b × b samples of the field (fewer at its edges)
        want = [
            [h[i * b : (i + 1) * b, j * b : (j + 1) * b].max() for j in range(level.shape[1])]
            for i in range(level.shape[0])
        ]
        np.testing.assert_array_equal(level, want)


def _pyramid_by_numpy(heights: np.ndarray) -> list[np.ndarray]:
    """The pyramid in numpy: each level the maxima of the −inf-padded field's strided
    corners (its reading before the compiled pass)."""
    levels = [heights]
    while min(levels[-1].shape) > 1:
        h = levels[-1]
        nx, ny = (h.shape[0] + 1) // 2, (h.shape[1] + 1) // 2
        pad = np.full((2 * nx, 2 * ny), -np.inf)
        pad[: h.shape[0], : h.shape[1]] = h
        levels.append(
            np.maximum(
                np.maximum(pad[0::2, 0::2], pad[1::2, 0::2]),
                np.maximum(pad[0::2, 1::2], pad[1::2, 1::2]),
            )
        )
    return levels


@settings(max_examples=80, deadline=None)
@given(
    st.integers(1, 45),
    st.integers(1, 45),
    st.integers(0, 2**32 - 1),
    st.sampled_from(["normal", "zeros", "nan"]),
)
def test_the_compiled_pyramid_is_numpys(nx: int, ny: int, seed: int, values: str) -> None:
    """The compiled levels are numpy's to the bit: the signs of zeros (of +0 and −0 numpy's
    maximum keeps the second) and NaN included."""
    rng = np.random.default_rng(seed)
    pick = {"zeros": [0.0, -0.0, 0.5, -1.0], "nan": [np.nan, 0.0, -0.0, 1.0]}
    h = rng.normal(size=(nx, ny)) if values == "normal" else rng.choice(pick[values], (nx, ny))
    got, want = pyramid(h), _pyramid_by_numpy(h)
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(np.signbit(a), np.signbit(b))


def _max_height_by_numpy(batch: TerrainBatch, env: Any, lo: Any, hi: Any) -> Any:
    """The pyramid's bound read in numpy: per box the level where it spans at most two
    blocks, the four blocks' maximum there."""
    e = np.broadcast_to(np.asarray(env, dtype=np.intp), lo.shape[:-1])
    res, ox, oy = batch.res[e], batch.ox[e], batch.oy[e]
    nx1, ny1 = batch.nx[e] - 1, batch.ny[e] - 1
    i0 = np.clip(np.floor((lo[..., 0] - ox) / res).astype(np.intp), 0, nx1)
    j0 = np.clip(np.floor((lo[..., 1] - oy) / res).astype(np.intp), 0, ny1)
    i1 = np.clip(np.ceil((hi[..., 0] - ox) / res).astype(np.intp), 0, nx1)
    j1 = np.clip(np.ceil((hi[..., 1] - oy) / res).astype(np.intp), 0, ny1)
    span = np.maximum(i1 - i0, j1 - j0)
    k = np.where(span > 0, np.floor(np.log2(np.maximum(span, 1))).astype(np.intp) + 1, 0)
    k = np.minimum(k, batch.top[e])
    base = batch.pyramid_offset[e, k]
    stride = batch.pyramid_ny[e, k]
    corners = [(i >> k) * stride + (j >> k) for i in (i0, i1) for j in (j0, j1)]
    return np.maximum.reduce([batch.pyramid[base + c] for c in corners])


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_max_height_in_is_the_pyramid_rule_read_in_numpy(seed: int) -> None:
    batch = TerrainBatch(TERRAINS)
    rng = np.random.default_rng(seed)
    env = rng.integers(len(TERRAINS), size=200)
    lo = np.column_stack((rng.uniform(-1.0, 2.0, 200), rng.uniform(-0.8, 0.8, 200)))
    hi = lo + rng.uniform(0.0, 1.0, (200, 2)) ** 3  # points, small boxes and large ones
    np.testing.assert_array_equal(
        batch.max_height_in(env, lo, hi), _max_height_by_numpy(batch, env, lo, hi)
    )
    np.testing.assert_array_equal(  # one terrain for every box
        batch.max_height_in(1, lo, hi), _max_height_by_numpy(batch, 1, lo, hi)
    )


def test_compiled_queries_refuse_terrain_indices_off_the_batch(robot: Hexapod) -> None:
    """The compiled queries do not check their indices: the batch does, before them."""
    from hexplan.phase.swing import swing_paths
    from hexplan.terrain.collision import leg_collision_batch

    batch = TerrainBatch(TERRAINS[:2])
    lo, hi = np.zeros((3, 2)), np.ones((3, 2))
    with pytest.raises(InvalidInputError, match=r"terrain indices must lie in 0\.\.1, got 0\.\.2"):
        batch.height_at(np.array([0, 1, 2]), np.zeros(3), np.zeros(3))
    with pytest.raises(InvalidInputError, match="terrain indices"):
        batch.max_height_in(-1, lo, hi)
    with pytest.raises(InvalidInputError, match=r"lo, hi \(\.\.\., 2\)"):
        batch.max_height_in(0, np.zeros((3, 3)), hi)
    joints = np.zeros((3, 6, 4, 3))
    with pytest.raises(InvalidInputError, match="terrain indices"):
        leg_collision_batch(robot, batch, np.array([0, 5, 1]), joints)
    with pytest.raises(InvalidInputError, match="3 joint sets but env has shape"):
        leg_collision_batch(robot, batch, np.array([0, 1]), joints)
    with pytest.raises(InvalidInputError, match=r"joints must have shape \(B, 6, 4, 3\)"):
        leg_collision_batch(robot, batch, np.array([0]), np.zeros((1, 6, 3, 3)))
    with pytest.raises(InvalidInputError, match="terrain indices"):
        swing_paths(np.zeros((2, 3)), np.ones((2, 3)), (batch, np.array([0, 7])))
    # one terrain's index as an int (the planner's queries) is checked the same way
    centres = np.zeros((2, 3))
    for env in (2, -1):
        with pytest.raises(InvalidInputError, match=r"terrain indices must lie in 0\.\.1"):
            batch.clearances(env, centres, 0.01)
        with pytest.raises(InvalidInputError, match="terrain indices"):
            batch.top_samples_in_boxes(env, lo, hi)
    np.testing.assert_array_equal(batch.env_for(1, 3), [1, 1, 1])
    np.testing.assert_array_equal(batch.env_for(np.array([1, 0]), 2), [1, 0])
    np.testing.assert_array_equal(
        batch.clearances(1, centres, 0.01), batch.clearances(np.array([1, 1]), centres, 0.01)
    )


def _riser_rule(t: Terrain, x: np.ndarray, y: np.ndarray, r: float, h: float):
    """The rule read from :meth:`Terrain.unevenness` and :meth:`Terrain.rise`, and which
    points lie within 1e-9 m of either threshold (where round-off may decide)."""
    uneven, rise = t.unevenness(x, y, r), t.rise(x, y, r)
    close = (np.abs(uneven - h) < 1e-9) | (np.abs(rise - h) < 1e-9)
    return (uneven > h) & (rise > h), close


RISER_TERRAINS = (
    Terrain.step(0.08, start=0.3),
    Terrain.step(-0.06, start=0.2),
    Terrain.trench(0.08, depth=0.15, start=0.25),
    Terrain.slope(math.radians(25), start=0.2, length=0.4),
    Terrain.rough(0.03, seed=2),
    TERRAINS[-1],
)


@settings(max_examples=12, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.sampled_from([0.03, 0.05, 0.08]),
    st.sampled_from([0.005, 0.01, 0.03]),
)
def test_riser_bases_are_the_edge_and_rise_rules(seed: int, r: float, h: float) -> None:
    """On steps, a trench, a slope, rough and random ground: the compiled test (with its
    shortcuts: the map of bends, the pyramid's bound) is unevenness > h and rise > h, as the
    Terrain's own numpy queries read them."""
    rng = np.random.default_rng(seed)
    batch = TerrainBatch(RISER_TERRAINS)
    for e, t in enumerate(RISER_TERRAINS):
        (x0, x1), (y0, y1) = t.x_range, t.y_range
        x = rng.uniform(x0 + r, x1 - r, 400)
        y = rng.uniform(y0 + r, y1 - r, 400)
        ref, close = _riser_rule(t, x, y, r, h)
        got = batch.riser_bases(e, x, y, r, h)
        np.testing.assert_array_equal(got[~close], ref[~close])
        np.testing.assert_array_equal(t.riser_bases(x, y, r, h), got)


def test_a_riser_counts_at_its_base_not_at_its_rim() -> None:
    up, down = Terrain.step(0.08, start=0.6), Terrain.step(-0.08, start=0.6)
    x = np.array([0.57, 0.63, 0.9])
    # below a step up, before its riser: at its base; on its top or far from it: not
    np.testing.assert_array_equal(up.riser_bases(x, 0.0), [True, False, False])
    # set down a step down, the riser behind: at its base too; at its rim: not
    np.testing.assert_array_equal(down.riser_bases(x, 0.0), [False, True, False])
    # in a trench, by either wall; on its rims: not
    trench = Terrain.trench(0.1, depth=0.15, start=0.6)
    np.testing.assert_array_equal(
        trench.riser_bases([0.57, 0.63, 0.67, 0.73], 0.0), [False, True, True, False]
    )
    # a 30° slope rises 29 mm in 50 mm, but is a plane away from its foot
    slope = Terrain.slope(math.radians(30), start=0.3, length=0.8)
    assert not slope.riser_bases(np.linspace(0.45, 0.9, 10), 0.0).any()
    # a square reaching off the map: no riser seen
    end = up.x_range[1]
    late = Terrain.step(0.08, start=end - 0.03)
    assert late.x_range[1] == end
    np.testing.assert_array_equal(late.riser_bases([end - 0.06, end - 0.04], 0.0), [True, False])


def test_riser_cells_are_the_riser_bases_of_the_candidates(robot: Hexapod) -> None:
    from hexplan.sim.scenarios import sample_scenario
    from hexplan.terrain.foothold import FootholdGridBuilder

    terrains = [
        sample_scenario(k, s).terrain for k in ("step_up", "trench", "mixed") for s in range(4)
    ]
    batch = TerrainBatch(terrains)
    n = len(terrains)
    rng = np.random.default_rng(5)
    pos = np.c_[rng.uniform(0.3, 1.4, n), rng.uniform(-0.05, 0.05, n), np.full(n, 0.12)]
    yaw = rng.uniform(-0.3, 0.3, n)
    M, valid, _ = FootholdGridBuilder(robot, height=0.12).from_terrains(
        batch, pos, yaw, np.random.default_rng(0), env=np.arange(n)
    )
    cells = batch.riser_cells(np.arange(n), M, valid)
    env = np.broadcast_to(np.arange(n)[:, None, None, None], valid.shape)[valid]
    points = batch.riser_bases(env, M[:, :, 0][valid], M[:, :, 1][valid])
    np.testing.assert_array_equal(cells[valid], points)
    assert points.sum() > 20 and not cells[~valid].any()  # some cells at a riser, as a test


@settings(max_examples=12, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.sampled_from([0.02, 0.03, 0.05]),
    st.sampled_from([0.003, 0.01, 0.03]),
)
def test_edge_cells_are_the_unevenness_rule(seed: int, r: float, tol: float) -> None:
    """Every valid candidate on steps, a trench, a slope, rough and random ground, some of
    them by the map's border: the compiled mask (with its map of bends) is unevenness >
    tol, as the Terrain's own numpy query reads it, a square off the map included (+inf,
    unknown ground); an invalid cell reads False."""
    rng = np.random.default_rng(seed)
    batch = TerrainBatch(RISER_TERRAINS)
    N, L, n = len(RISER_TERRAINS), 6, 8
    M = np.empty((N, L, 3, n, n))
    for e, t in enumerate(RISER_TERRAINS):
        (x0, x1), (y0, y1) = t.x_range, t.y_range
        M[e, :, 0] = rng.uniform(x0 - 0.01, x1 + 0.01, (L, n, n))
        M[e, :, 1] = rng.uniform(y0, y1, (L, n, n))
        M[e, 0, 0] = rng.uniform(x1 - 2 * r, x1, (n, n))  # squares at and over the border
        M[e, 1, 1] = rng.uniform(y0, y0 + 2 * r, (n, n))
        M[e, :, 2] = 0.0
    valid = rng.random((N, L, n, n)) < 0.9
    got = batch.edge_cells(np.arange(N), M, valid, r, tol)
    assert not got[~valid].any()
    off_map, edges = 0, 0
    for e, t in enumerate(RISER_TERRAINS):
        x, y = M[e, :, 0][valid[e]], M[e, :, 1][valid[e]]
        uneven = t.unevenness(x, y, r)
        far = np.abs(uneven - tol) > 1e-9  # round-off may decide within 1e-9 m of it
        np.testing.assert_array_equal(got[e][valid[e]][far], (uneven > tol)[far])
        off_map += int(np.isinf(uneven).sum())
        edges += int((np.isfinite(uneven) & (uneven > tol)).sum())
    assert off_map > 0 and edges > 5  # both kinds met, as a test
    # the riser cells are among the edge cells (at a riser's base the ground departs)
    assert not (batch.riser_cells(np.arange(N), M, valid, r, tol) & ~got).any()


def test_riser_tests_follow_a_replaced_terrain_and_refuse_bad_input() -> None:
    batch = TerrainBatch([Terrain.flat(), Terrain.flat()])
    x = np.linspace(0.4, 0.8, 41)
    assert not batch.riser_bases(1, x, 0.0).any()  # its map of bends is built now
    step = Terrain.step(0.08, start=0.6)
    batch.replace(1, step)
    np.testing.assert_array_equal(batch.riser_bases(1, x, 0.0), step.riser_bases(x, 0.0))
    assert step.riser_bases(x, 0.0).any()
    for bad in ({"radius": 0.0}, {"radius": math.nan}, {"height": -0.01}):
        with pytest.raises(InvalidInputError):
            batch.riser_bases(0, x, 0.0, **bad)
    with pytest.raises(InvalidInputError):
        batch.riser_bases(0, [math.nan], 0.0)
    with pytest.raises(InvalidInputError):
        batch.riser_bases(2, x, 0.0)
    with pytest.raises(InvalidInputError, match="riser_cells"):
        batch.riser_cells(0, np.zeros((1, 6, 3, 10, 10)), np.zeros((1, 6, 10, 9), bool))
    with pytest.raises(InvalidInputError, match="edge_cells"):
        batch.edge_cells(0, np.full((1, 6, 3, 2, 2), math.nan), np.ones((1, 6, 2, 2), bool))
    with pytest.raises(InvalidInputError):
        batch.edge_cells(0, np.zeros((1, 6, 3, 2, 2)), np.ones((1, 6, 2, 2), bool), 0.03, -1.0)
