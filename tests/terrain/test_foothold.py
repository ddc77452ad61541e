"""Foothold grids (eq. 10–11): the paper's selection rule, borders, priority, shapes, errors."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hexplan.errors import InvalidInputError, NonFiniteError
from hexplan.model import BodyPose, Hexapod
from hexplan.terrain import (
    ElevationMap,
    EmptyPointCloudError,
    FootholdGridBuilder,
    FootholdGridConfig,
    Lidar,
    LidarConfig,
    Terrain,
    TerrainFeature,
    TerrainKind,
    foothold,
    leg_reach_square,
)
from hexplan.terrain.batch import TerrainBatch

BODY = BodyPose(position=(0.0, 0.0, 0.12))


@pytest.fixture(scope="module")
def builder(robot: Hexapod) -> FootholdGridBuilder:
    return FootholdGridBuilder(robot)


def test_shapes_and_flat_ground(builder: FootholdGridBuilder) -> None:
    g = builder.from_terrain(Terrain.flat(), BODY, np.random.default_rng(0))
    assert g.M.shape == (6, 3, 10, 10) and g.valid.shape == (6, 10, 10)
    assert g.valid.all()
    np.testing.assert_allclose(g.M[:, 2], 0.0)
    assert g.E(2).shape == (3, 10, 10)
    rel = g.relative_to(BODY)
    np.testing.assert_allclose(rel[:, 2], -0.12)
    # every candidate lies in its own cell
    half = g.side / g.cells / 2
    for leg in range(6):
        for i in range(10):
            for j in range(10):
                assert np.all(np.abs(g.candidate(leg, i, j)[:2] - g.cell_center(leg, i, j)) <= half)


def test_side_is_the_reach_square(robot: Hexapod, builder: FootholdGridBuilder) -> None:
    side = leg_reach_square(robot)
    assert builder.side == side and 0.1 < side < 0.3
    g = builder.from_terrain(Terrain.flat(), BODY, np.random.default_rng(0))
    feet = np.broadcast_to(robot.neutral_feet_in_body(), (100, 6, 3)).copy()
    feet[:, :, :] = np.moveaxis(g.relative_to(BODY).reshape(6, 3, 100), -1, 0)
    assert robot.inverse_kinematics_batch(feet).all_reachable


def test_selection_prefers_low_spread_then_centre_then_random(builder: FootholdGridBuilder) -> None:
    g0 = builder.from_terrain(Terrain.flat(), BODY, np.random.default_rng(0))
    c = g0.cell_center(0, 4, 4)
    cell = g0.side / 10
    # three points at the cell's median height and an outlier right at the centre
    pts = np.array(
        [
            [c[0], c[1], 0.05],  # at the centre but 5 cm above the others: high spread
            [c[0] + 0.3 * cell, c[1], 0.0],
            [c[0] - 0.2 * cell, c[1], 0.0],  # the closest of the low-spread points
            [c[0], c[1] + 0.35 * cell, 0.0],
        ]
    )
    g = builder.build(pts, BODY, np.random.default_rng(0))
    np.testing.assert_allclose(g.candidate(0, 4, 4), pts[2])
    assert g.valid.sum() == 1
    # two points equally good: the seeded generator decides, reproducibly
    tie = np.array([[c[0] + 0.2 * cell, c[1], 0.0], [c[0] - 0.2 * cell, c[1], 0.0]])
    picks = {
        tuple(builder.build(tie, BODY, np.random.default_rng(s)).candidate(0, 4, 4))
        for s in range(20)
    }
    assert len(picks) == 2
    a = builder.build(tie, BODY, np.random.default_rng(5)).candidate(0, 4, 4)
    b = builder.build(tie, BODY, np.random.default_rng(5)).candidate(0, 4, 4)
    np.testing.assert_array_equal(a, b)


def test_points_on_cell_borders_are_dropped(builder: FootholdGridBuilder) -> None:
    g0 = builder.from_terrain(Terrain.flat(), BODY, np.random.default_rng(0))
    c = g0.cell_center(1, 2, 7)
    cell = g0.side / 10
    on_border = np.array(
        [[c[0] + 0.5 * cell * np.cos(g0.yaw), c[1] + 0.5 * cell * np.sin(g0.yaw), 0.0]]
    )
    assert not builder.build(on_border, BODY, np.random.default_rng(0)).valid.any()


def test_trench_priority_keeps_footholds_off_the_trench(
    robot: Hexapod, builder: FootholdGridBuilder
) -> None:
    t = Terrain.trench(0.1, start=0.2)
    feature = TerrainFeature(TerrainKind.TRENCH, True, width=0.1, distance=0.2)
    g = builder.from_terrain(t, BODY, np.random.default_rng(0), feature=feature)
    x = g.M[:, 0][g.valid]
    margin = builder.config.edge_margin
    assert not np.any((x > 0.2 - margin) & (x < 0.3 + margin))
    assert np.all(g.M[:, 2][g.valid] == 0.0)  # no foothold in the trench
    plain = builder.from_terrain(t, BODY, np.random.default_rng(0))
    assert np.any(plain.M[:, 2][plain.valid] < -0.1)  # without the priority, some fall in


def test_from_accumulated_scans(robot: Hexapod, builder: FootholdGridBuilder) -> None:
    t = Terrain.flat()
    emap = ElevationMap(resolution=0.008)  # at most half a grid cell
    # the outer legs' squares lie ±0.26 m to the sides: mapping them takes a wide field of view
    lidar = Lidar(LidarConfig(horizontal_fov=np.radians(110), azimuths=23), seed=0)
    for x in np.arange(-0.6, 0.01, 0.04):
        body = BodyPose(position=(x, 0.0, 0.12))
        emap.update(lidar.scan(t, body), body)
    g = builder.from_elevation_map(emap, BODY, np.random.default_rng(0))
    assert g.valid[[0, 5]].mean() > 0.9  # the front legs' squares were scanned
    assert np.abs(g.M[:, 2][g.valid]).max() < 0.01


def _grids_by_numpy(
    builder: FootholdGridBuilder,
    terrains: TerrainBatch,
    pos: np.ndarray,
    yaw: np.ndarray,
    rng: np.random.Generator,
    env: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The grid rule read plainly in numpy (the library's kernels must give it to the bit):
    ``samples_per_cell`` uniform points per cell off its borders, their bilinear heights (NaN
    off the map); per cell the least spread from the upper median height (in
    ``spread_quantum`` steps), then the least distance from the centre (``distance_quantum``
    steps), then the least tie-breaker (drawn after the points)."""
    cfg = builder.config
    n, k, side = cfg.cells, cfg.samples_per_cell, builder.side
    c = side / n
    N = len(yaw)
    frac = rng.uniform(cfg.border, 1 - cfg.border, size=(N, 6, n, n, k, 2))
    i, j = (g[..., None] for g in np.indices((n, n), dtype=float))
    a = (i + frac[..., 0]) * c - side / 2
    b = (j + frac[..., 1]) * c - side / 2
    centers = builder.centers_batch(pos, yaw)
    cy, sy = (f(yaw)[:, None, None, None, None] for f in (np.cos, np.sin))
    x = centers[:, :, 0, None, None, None] + cy * a - sy * b
    y = centers[:, :, 1, None, None, None] + sy * a + cy * b
    z = terrains.height_at(env[:, None, None, None, None], x, y)
    tie = rng.random(z.shape)
    known = np.isfinite(z)
    zk = np.where(known, z, np.inf)
    cnt = known.sum(axis=-1)
    med = np.take_along_axis(np.sort(zk, axis=-1), (cnt // 2)[..., None], axis=-1)
    with np.errstate(invalid="ignore"):
        spread_q = np.floor(np.abs(zk - med) / cfg.spread_quantum)
    dist_q = np.floor(np.hypot(frac[..., 0] - 0.5, frac[..., 1] - 0.5) * c / cfg.distance_quantum)
    span = np.floor(0.71 * c / cfg.distance_quantum) + 1
    key = np.where(known, spread_q * span + dist_q + tie, np.inf)
    pick = np.argmin(key, axis=-1)[..., None]
    M = np.stack([np.take_along_axis(v, pick, axis=-1)[..., 0] for v in (x, y, z)], axis=2)
    valid = cnt > 0
    return np.where(valid[:, :, None], M, 0.0), valid


def _state(rng: np.random.Generator) -> object:
    """A generator's state, comparable with == (MT19937's holds an array)."""

    def plain(v: object) -> object:
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        return v.tolist() if isinstance(v, np.ndarray) else v

    return plain(rng.bit_generator.state)


@pytest.mark.parametrize(
    ("seed", "bits"),
    [(0, np.random.PCG64), (1, np.random.PCG64), (2, np.random.PCG64), (3, np.random.MT19937)],
)
def test_batched_grids_are_the_rule_read_in_numpy(
    builder: FootholdGridBuilder, seed: int, bits: type
) -> None:
    """The compiled sampling and selection give the numpy reading's grids to the bit: on
    sloped, stepped and trenched terrains, turned bodies, and squares partly off the map;
    with numpy's default generator (PCG64, drawn inside the pass) and another (MT19937, drawn
    by numpy), the same draws, leaving the generator where the numpy reading leaves it."""
    terrains = TerrainBatch(
        [
            Terrain.trench(0.08, depth=0.2, start=0.3),
            Terrain.step(0.06),
            Terrain.slope(0.4, start=0.1),
        ]
    )
    rng = np.random.default_rng(seed)
    N = 9
    pos = np.column_stack((rng.uniform(-0.2, 0.6, N), rng.uniform(-0.2, 0.2, N), np.full(N, 0.12)))
    yaw = rng.uniform(-0.8, 0.8, N)
    pos[2, 0] = -1.0  # at the map's edge: its rear squares lie off it
    pos[5, 1] = 0.55  # at its side
    env = np.arange(N) % 3
    ours, ref = np.random.Generator(bits(9)), np.random.Generator(bits(9))
    M, valid, centers = builder.from_terrains(terrains, pos, yaw, ours, env)
    M_ref, valid_ref = _grids_by_numpy(builder, terrains, pos, yaw, ref, env)
    assert _state(ours) == _state(ref)
    np.testing.assert_array_equal(valid, valid_ref)
    np.testing.assert_array_equal(M, M_ref)
    np.testing.assert_array_equal(centers, builder.centers_batch(pos, yaw))
    assert valid[2].mean() < 0.8 and valid[5].mean() < 0.8  # off the map: no candidate
    assert valid[[0, 1, 3]].all()
    # one body alone: the batch's rule and draws, through from_terrain
    one = builder.from_terrain(
        terrains.terrains[1],
        BodyPose(position=pos[1], rpy=(0, 0, yaw[1])),
        np.random.default_rng(4),
    )
    M1, valid1, _ = builder.from_terrains(
        terrains, pos[1:2], yaw[1:2], np.random.default_rng(4), env[1:2]
    )
    np.testing.assert_array_equal(one.M, M1[0])
    np.testing.assert_array_equal(one.valid, valid1[0])


@pytest.mark.parametrize(("k", "border"), [(1, 0.0), (3, 0.05), (7, 0.2)])
def test_grids_of_other_sample_counts_and_borders(robot: Hexapod, k: int, border: float) -> None:
    """Any samples per cell (the general pick, not the four-sample network) and border: the
    numpy reading's grids and draws."""
    b = FootholdGridBuilder(robot, FootholdGridConfig(samples_per_cell=k, border=border))
    terrains = TerrainBatch([Terrain.step(0.06, start=0.1), Terrain.trench(0.08, start=0.2)])
    pos = np.array([[0.0, 0.0, 0.12], [0.1, -0.05, 0.12], [0.05, 0.1, 0.12]])
    yaw, env = np.array([0.0, 0.4, -0.3]), np.array([0, 1, 1])
    ours, ref = np.random.default_rng(11), np.random.default_rng(11)
    M, valid, _ = b.from_terrains(terrains, pos, yaw, ours, env)
    M_ref, valid_ref = _grids_by_numpy(b, terrains, pos, yaw, ref, env)
    np.testing.assert_array_equal(valid, valid_ref)
    np.testing.assert_array_equal(M, M_ref)
    assert _state(ours) == _state(ref)


def test_rng_is_a_generator_or_a_seed(builder: FootholdGridBuilder) -> None:
    """A seed gives the grids of a generator seeded with it; anything else (a legacy
    RandomState, None, a float, a bool) raises a clear error before anything is drawn."""
    terrain = Terrain.step(0.05, start=0.1)
    seeded = builder.from_terrain(terrain, BODY, 7)
    ref = builder.from_terrain(terrain, BODY, np.random.default_rng(7))
    np.testing.assert_array_equal(seeded.M, ref.M)
    np.testing.assert_array_equal(seeded.valid, ref.valid)
    pts = np.column_stack((np.zeros(3), np.zeros(3), np.zeros(3)))
    for bad in (np.random.RandomState(0), None, 1.5, True, -1):
        with pytest.raises(
            InvalidInputError, match=r"rng must be a numpy\.random\.Generator or a seed"
        ):
            builder.from_terrain(terrain, BODY, bad)  # type: ignore[arg-type]
        with pytest.raises(InvalidInputError, match="rng must be"):
            builder.build(pts, BODY, bad)  # type: ignore[arg-type]
        with pytest.raises(InvalidInputError, match="rng must be"):
            builder.from_terrains(
                TerrainBatch([terrain]),
                BODY.position[None],
                np.zeros(1),
                bad,  # type: ignore[arg-type]
            )


def test_bad_input(builder: FootholdGridBuilder) -> None:
    with pytest.raises(EmptyPointCloudError, match="at least one point"):
        builder.build(np.zeros((0, 3)), BODY, np.random.default_rng(0))
    with pytest.raises(NonFiniteError, match="points must be finite"):
        builder.build(np.array([[0.0, 0.0, np.nan]]), BODY, np.random.default_rng(0))
    with pytest.raises(EmptyPointCloudError, match="no measured cell"):
        builder.from_elevation_map(ElevationMap(), BODY, np.random.default_rng(0))
    far = BodyPose(position=(50.0, 0.0, 0.12))
    with pytest.raises(EmptyPointCloudError, match="off the terrain map"):
        builder.from_terrain(Terrain.flat(), far, np.random.default_rng(0))
    terrains = TerrainBatch([Terrain.flat()])
    with pytest.raises(ValueError, match="finite body positions"):
        builder.from_terrains(
            terrains, np.array([[np.nan, 0.0, 0.12]]), np.zeros(1), np.random.default_rng(0)
        )
    with pytest.raises(ValueError, match="finite body positions"):
        builder.from_terrains(
            terrains, np.array([[0.0, 0.0, 0.12]]), np.array([np.inf]), np.random.default_rng(0)
        )
    for cells in (0, 2.5):
        with pytest.raises(ValueError, match="cells must be an integer >= 1"):
            FootholdGridBuilder(builder_robot(), FootholdGridConfig(cells=cells))  # type: ignore[arg-type]


def builder_robot() -> Hexapod:
    return Hexapod()


def _choose(
    z: np.ndarray, frac: np.ndarray, tie: np.ndarray, quanta: tuple[float, float, float, float]
) -> tuple[int, np.ndarray]:
    """:func:`foothold._choose` on one cell of k samples: its choice and the samples' keys."""
    k = len(z)
    med, key = np.empty(1), np.empty(k)
    count, choice = np.empty(1, dtype=np.intp), np.empty(1, dtype=np.intp)
    args = (np.asarray(z, dtype=float), frac[:, 0].copy(), frac[:, 1].copy(), tie)
    foothold._choose(*args, k, quanta, med, np.empty(k), key, count, choice)
    assert count[0] == (~np.isnan(z)).sum()
    return int(choice[0]), key


def _choice(
    z: np.ndarray, frac: np.ndarray, tie: np.ndarray, quanta: tuple[float, float, float, float]
) -> int:
    return _choose(z, frac, tie, quanta)[0]


@settings(max_examples=300, deadline=None)
@given(
    z=arrays(
        np.float64,
        st.integers(1, 7),
        elements=st.one_of(st.floats(-0.2, 0.2), st.just(np.nan), st.sampled_from([0.0, 0.004])),
    ),
    data=st.data(),
    cell=st.sampled_from([0.01, 0.0125, 0.02, 0.0137]),
)
def test_one_cells_pick_is_the_rule(z: np.ndarray, data: st.DataObject, cell: float) -> None:
    """The kernel's per-cell choice (any samples_per_cell: the four-sample network and the
    ranks, unknown heights, ties in spread and in distance, distances on a step's edge) is the
    rule's argmin."""
    k = len(z)
    on_edge = st.sampled_from([0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9])  # hypot 0.1, 0.5 ...
    frac = np.array(
        data.draw(
            st.lists(st.tuples(on_edge | st.floats(0.05, 0.95), on_edge), min_size=k, max_size=k)
        )
    )
    tie = np.array(data.draw(st.lists(st.floats(0.0, 0.999), min_size=k, max_size=k)))
    sq, dq = 0.002, 0.001
    span = float(np.floor(0.71 * cell / dq) + 1)
    got = _choice(z, frac, tie, (cell, sq, dq, span))
    known = ~np.isnan(z)
    if not known.any():
        assert got == -1
        return
    med = np.sort(z[known])[known.sum() // 2]
    dist_q = np.floor(np.hypot(frac[:, 0] - 0.5, frac[:, 1] - 0.5) * cell / dq)
    key = np.where(known, np.floor(np.abs(z - med) / sq) * span + dist_q + tie, np.inf)
    assert got == int(np.argmin(key))


def _nudged(x: float, ulps: int) -> float:
    for _ in range(abs(ulps)):
        x = float(np.nextafter(x, np.inf if ulps > 0 else -np.inf))
    return x


@pytest.mark.parametrize("k", [1, 2, 3, 4, 5, 7])
def test_a_squares_choices_are_the_rule(k: int) -> None:
    """:func:`_choose` over many cells at once (sample s of cell c at s·nn + c): every cell's
    choice is numpy's argmin of the rule, with unknown heights, equal heights, spreads and
    distances tied, and cells with no known sample."""
    rng = np.random.default_rng(k)
    nn, cell, sq, dq = 400, 0.016873989198356867, 0.002, 0.001
    span = float(np.floor(0.71 * cell / dq) + 1)
    z = np.round(rng.uniform(-0.03, 0.03, (k, nn)), 3)  # many equal heights and spreads
    z[rng.random((k, nn)) < 0.25] = np.nan
    z[:, :10] = np.nan  # cells off the map
    frac = rng.choice([0.3, 0.5, 0.7, 0.2], (k, nn, 2))  # equal distances, some on an edge
    free = rng.random(nn) < 0.3  # and anywhere in the cell
    frac[:, free] = rng.uniform(0.05, 0.95, (k, int(free.sum()), 2))
    tie = rng.choice([0.1, 0.2, 0.3], (k, nn))  # and equal tie-breakers
    med, key = np.empty(nn), np.empty(k * nn)
    count, choice = np.empty(nn, dtype=np.intp), np.empty(nn, dtype=np.intp)
    fa, fb = frac[..., 0].ravel(), frac[..., 1].ravel()
    foothold._choose(
        z.ravel(), fa, fb, tie.ravel(), k, (cell, sq, dq, span), med, np.empty(k * nn), key,
        count, choice,
    )  # fmt: skip
    known = ~np.isnan(z)
    upper = np.sort(np.where(known, z, np.inf), axis=0)[known.sum(axis=0) // 2, np.arange(nn)]
    dist_q = np.floor(np.hypot(frac[..., 0] - 0.5, frac[..., 1] - 0.5) * cell / dq)
    with np.errstate(invalid="ignore"):
        want = np.floor(np.abs(z - upper) / sq) * span + dist_q + tie
    want = np.where(known, want, np.inf)
    np.testing.assert_array_equal(count, known.sum(axis=0))
    np.testing.assert_array_equal(key, want.ravel())
    np.testing.assert_array_equal(choice, np.where(known.any(axis=0), want.argmin(axis=0), -1))
    assert (choice == -1).sum() >= 10


@settings(max_examples=600, deadline=None)
@given(
    k=st.integers(0, 60),
    ulps=st.integers(-3, 3),
    med=st.floats(-0.2, 0.2),
    ring=st.integers(1, 10),
    angle=st.floats(0.0, 2 * np.pi),
    free=st.tuples(st.floats(0.05, 0.95), st.floats(0.05, 0.95)) | st.none(),
    tie=st.floats(0.0, 0.999),
    cell=st.sampled_from([0.01, 0.0125, 0.02, 0.0137, 0.016873989198356867]),
)
def test_a_samples_key_is_the_rule(
    k: int,
    ulps: int,
    med: float,
    ring: int,
    angle: float,
    free: tuple[float, float] | None,
    tie: float,
    cell: float,
) -> None:
    """A sample's key in :func:`_choose` (the distance's square root in a product, hypot only
    near a step's edge) is numpy's reading of the rule to the bit: spreads on and about whole steps, and a sample either anywhere in its
    cell or on a distance step's edge (``ring`` quanta from the centre, where a product, a
    division, a square root and hypot can floor differently)."""
    sq, dq = 0.002, 0.001
    span = float(np.floor(0.71 * cell / dq) + 1)
    z = med - max(_nudged(k * sq, ulps), 0.0)  # at or below the other sample: the median
    if free is None:
        fa = 0.5 + ring * dq / cell * np.cos(angle)
        fb = 0.5 + ring * dq / cell * np.sin(angle)
    else:
        fa, fb = free
    want = (
        np.floor(np.abs(z - med) / sq) * span
        + np.floor(np.hypot(fa - 0.5, fb - 0.5) * cell / dq)
        + tie
    )
    frac = np.array([[0.5, 0.5], [fa, fb]])
    _, key = _choose(np.array([med, z]), frac, np.array([0.0, tie]), (cell, sq, dq, span))
    assert key[1] == want


def test_a_generator_shared_between_threads_loses_no_draws(builder: FootholdGridBuilder) -> None:
    """The pass holds the generator's lock while it draws from its state (as numpy does), so
    another thread's draws on the same generator wait: every draw is made once, and the
    generator ends where all of them, in any order, leave it."""
    import threading

    terrains = TerrainBatch([Terrain.step(0.05)])
    pos, yaw = np.array([[0.0, 0.0, 0.12], [0.2, 0.0, 0.12]]), np.array([0.0, 0.3])
    env = np.zeros(2, dtype=np.intp)
    rng = np.random.default_rng(21)
    grids, rounds = [], 15

    def build() -> None:
        for _ in range(rounds):
            grids.append(builder.from_terrains(terrains, pos, yaw, rng, env)[0])

    worker = threading.Thread(target=build)
    worker.start()
    for _ in range(rounds):
        rng.random(5_000)
    worker.join()
    cfg = builder.config
    per_pass = 2 * 6 * cfg.cells**2 * cfg.samples_per_cell * 3  # fractions (2) and a tie
    ref = np.random.default_rng(21)
    ref.bit_generator.advance(rounds * (per_pass + 5_000))
    assert rng.bit_generator.state == ref.bit_generator.state
    assert len(grids) == rounds


def _cloud_grids_by_numpy(
    builder: FootholdGridBuilder,
    P: np.ndarray,
    body: BodyPose,
    rng: np.random.Generator,
    feature: TerrainFeature | None = None,
    feature_body: BodyPose | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The cloud path's rule read in numpy (the compiled passes must give it to the bit):
    the points near the squares (and allowed by the priority), each in the cell of each leg's
    square it falls in away from the border; per cell the lowest (spread from the upper
    median height, distance from the centre, a random tie-breaker), stably sorted."""
    cfg, n = builder.config, builder.config.cells
    cell = builder.side / n
    centers = builder.centers(body)
    yaw = float(body.rpy[2])
    cy, sy = np.cos(yaw), np.sin(yaw)
    reach = builder.side * 0.7072
    lo, hi = centers[:, :2].min(axis=0) - reach, centers[:, :2].max(axis=0) + reach
    P = P[np.all((P[:, :2] >= lo) & (P[:, :2] <= hi), axis=1)]
    if feature is not None:
        P = P[builder._allowed(P, feature, feature_body or body)]
    d = P[None, :, :2] - centers[:, None, :2]
    a = (cy * d[..., 0] + sy * d[..., 1]) / cell + n / 2
    b = (-sy * d[..., 0] + cy * d[..., 1]) / cell + n / 2
    ia, ib = np.floor(a), np.floor(b)
    fa, fb = a - ia, b - ib
    ok = (ia >= 0) & (ia < n) & (ib >= 0) & (ib < n)
    ok &= (fa > cfg.border) & (fa < 1 - cfg.border) & (fb > cfg.border) & (fb < 1 - cfg.border)
    leg, pt = np.nonzero(ok)
    M, valid = np.zeros((6, 3, n, n)), np.zeros((6, n, n), dtype=bool)
    if len(pt) == 0:
        return M, valid
    cid = (leg * n + ia[leg, pt].astype(np.intp)) * n + ib[leg, pt].astype(np.intp)
    z = P[pt, 2]
    counts = np.bincount(cid, minlength=6 * n * n)
    starts = np.cumsum(counts) - counts
    med = np.zeros(6 * n * n)
    has = counts > 0
    med[has] = z[np.lexsort((z, cid))][starts[has] + counts[has] // 2]
    spread_q = np.floor(np.abs(z - med[cid]) / cfg.spread_quantum)
    dist_q = np.floor(np.hypot(fa[leg, pt] - 0.5, fb[leg, pt] - 0.5) * cell / cfg.distance_quantum)
    best = np.lexsort((rng.random(len(pt)), dist_q, spread_q, cid))
    first = np.flatnonzero(np.r_[True, cid[best][1:] != cid[best][:-1]])
    legs, rest = np.divmod(cid[best][first], n * n)
    ci, cj = np.divmod(rest, n)
    M[legs, :, ci, cj] = P[pt[best[first]]]
    valid[legs, ci, cj] = True
    return M, valid


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    kind=st.sampled_from(["step", "trench", "slope", "rough"]),
    ahead=st.floats(0.0, 0.5),
    yaw=st.floats(-0.7, 0.7),
    rounded=st.booleans(),
    priority=st.sampled_from([None, "step", "trench"]),
)
def test_cloud_grids_are_the_rule_read_in_numpy(
    builder: FootholdGridBuilder,
    seed: int,
    kind: str,
    ahead: float,
    yaw: float,
    rounded: bool,
    priority: str | None,
) -> None:
    """The compiled cloud path gives the numpy reading's grids to the bit, over lidar clouds
    of four terrains, headings, ties (coordinates rounded to the millimetre) and the step and
    trench priorities."""
    terrain = {
        "step": Terrain.step(0.08, start=0.5),
        "trench": Terrain.trench(0.1, start=0.5),
        "slope": Terrain.slope(0.4, start=0.3),
        "rough": Terrain.rough(0.04, seed=3),
    }[kind]
    rng = np.random.default_rng(seed)
    scan_at = BodyPose(position=(-0.3, 0.0, 0.12), rpy=(0.0, 0.0, yaw))
    lidar = Lidar(LidarConfig(horizontal_fov=np.radians(110), azimuths=23), seed=seed)
    P = lidar.scan(terrain, scan_at).to_world(scan_at)
    if rounded:
        P = np.round(P, 3)
    body = BodyPose(position=(-0.3 + ahead, 0.0, 0.12), rpy=(0.0, 0.0, yaw))
    feature = {
        None: None,
        "step": TerrainFeature(TerrainKind.STEP_UP, True, height=0.08, distance=0.8),
        "trench": TerrainFeature(TerrainKind.TRENCH, True, width=0.1, depth=0.2, distance=0.8),
    }[priority]
    state = rng.bit_generator.state
    got = builder.build(P, body, rng, feature=feature, feature_body=scan_at)
    after = rng.bit_generator.state
    rng.bit_generator.state = state
    M, valid = _cloud_grids_by_numpy(builder, P, body, rng, feature, scan_at)
    np.testing.assert_array_equal(got.M, M)
    np.testing.assert_array_equal(np.signbit(got.M), np.signbit(M))
    np.testing.assert_array_equal(got.valid, valid)
    assert rng.bit_generator.state == after  # the same draws


@settings(max_examples=60, deadline=None)
@given(
    arrays(np.float64, (5, 3), elements=st.floats(-3.0, 3.0)),
    arrays(np.float64, (5,), elements=st.floats(-7.0, 7.0)),
)
def test_the_grid_centres_are_numpys_sums(position: np.ndarray, yaw: np.ndarray) -> None:
    """The nominal footholds of N bodies, compiled, are numpy's sums to the bit."""
    from hexplan.terrain.foothold import _centers_numpy

    builder = _builder()
    got = builder.centers_batch(position, yaw)
    want = _centers_numpy(position, yaw, builder.nominal_in_body)
    assert got.tobytes() == want.tobytes()


@functools.cache
def _builder() -> FootholdGridBuilder:
    return FootholdGridBuilder(Hexapod())
