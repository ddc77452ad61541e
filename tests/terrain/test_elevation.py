"""The elevation map: scans at poses into mean heights, the rays' paths into a ceiling, and the
terrain a planner plans on from them (measured, shadowed, or taken from the nearest)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexplan.errors import InvalidInputError
from hexplan.model import BodyPose
from hexplan.terrain import MAPPING_LIDAR, ElevationMap, Lidar, PointCloud, Segment, Terrain
from hexplan.terrain.elevation import _below, _by_elevation


def scanned(terrain: Terrain, xs: np.ndarray, seed: int = 0) -> ElevationMap:
    """The map of scans from level bodies 0.12 m above the ground at each x."""
    emap = ElevationMap.over(terrain)
    lidar = Lidar(MAPPING_LIDAR, seed=seed)
    for x in xs:
        body = BodyPose(position=(float(x), 0.0, terrain.height_at(float(x), 0.0) + 0.12))
        emap.update(lidar.scan(terrain, body), body)
    return emap


def walked(terrain: Terrain, xs: np.ndarray, seed: int = 0, **attrs: float) -> ElevationMap:
    """The map of scans from bodies 0.12 m above the ground at each x, pitched with it;
    ``attrs`` set on the map first (its class constants)."""
    emap = ElevationMap.over(terrain)
    for name, value in attrs.items():
        setattr(emap, name, value)
    lidar = Lidar(MAPPING_LIDAR, seed=seed)
    for x in xs:
        rise = terrain.height_at(float(x) + 0.1, 0.0) - terrain.height_at(float(x) - 0.1, 0.0)
        body = BodyPose(
            position=(float(x), 0.0, terrain.height_at(float(x), 0.0) + 0.12),
            rpy=(0.0, -math.atan(rise / 0.2), 0.0),
        )
        emap.update(lidar.scan(terrain, body), body)
    return emap


def samples(terrain: Terrain) -> tuple[np.ndarray, np.ndarray]:
    nx, ny = terrain.shape
    x = terrain.origin[0] + np.arange(nx) * terrain.resolution
    y = terrain.origin[1] + np.arange(ny) * terrain.resolution
    return x, y


@settings(max_examples=25, deadline=None)
@given(
    resolution=st.sampled_from([0.005, 0.01, 0.02, 0.03]),
    x0=st.floats(-2.0, 1.0),
    y0=st.floats(-1.0, 0.0),
    nx=st.integers(2, 300),
    ny=st.integers(2, 100),
)
def test_a_map_over_a_terrain_gives_that_terrains_grid(
    resolution: float, x0: float, y0: float, nx: int, ny: int
) -> None:
    t = Terrain(np.zeros((nx, ny)), resolution, (x0, y0))
    emap = ElevationMap.over(t)
    m = emap.to_terrain()
    assert emap.shape == t.shape == m.shape
    assert m.origin == t.origin and m.resolution == t.resolution
    # each sample lies in the middle of its cell
    xs, ys = samples(t)
    i = np.floor((xs - emap.origin[0]) / resolution + 1e-9).astype(int)
    assert np.array_equal(i, np.arange(nx))
    np.testing.assert_allclose(xs - (emap.origin[0] + i * resolution), resolution / 2, atol=1e-9)
    np.testing.assert_allclose(ys[0] - emap.origin[1], resolution / 2, atol=1e-9)


@pytest.mark.parametrize(
    "terrain",
    [
        Terrain.rough(0.04, seed=3),
        Terrain.step(0.08, start=0.5),
        Terrain.trench(0.1, depth=0.2, start=0.5),
        Terrain.slope(math.radians(33), start=0.5),
    ],
    ids=["rough", "step", "trench", "slope"],
)
def test_no_ray_passes_below_the_ground(terrain: Terrain) -> None:
    """The ceiling is where rays passed on their way to a return: never below the ground
    (to its 5 mm range noise and the grid's bilinear corners)."""
    emap = scanned(terrain, np.arange(0.0, 0.5, 0.1))
    c = emap.ceiling
    seen = np.isfinite(c)
    assert seen.sum() > 1000
    assert np.all(c[seen] >= terrain.heights[seen] - 0.01)


def test_flat_ground_maps_flat_where_it_was_seen_and_beside_it() -> None:
    t = Terrain.flat()
    emap = scanned(t, np.arange(0.0, 0.4, 0.1))
    m = emap.to_terrain()
    x, _ = samples(t)
    near = (x > -0.3) & (x < 1.2)
    assert emap.known[near].mean() > 0.2  # measured: a share of the cells around the path
    assert np.abs(m.heights[near]).max() < 0.01  # all of them within the noise: none shadowed


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 12), st.integers(2, 12), st.integers(0, 2**32 - 1))
def test_an_unknown_cell_takes_the_nearest_value_in_its_row_else_in_the_plane(
    nx: int, ny: int, seed: int
) -> None:
    from hexplan.terrain.elevation import _nearest

    rng = np.random.default_rng(seed)
    where = rng.random((nx, ny)) < 0.3
    where[rng.integers(nx), rng.integers(ny)] = True
    values = rng.random((nx, ny))
    out = _nearest(values, where)
    for i in range(nx):
        for j in range(ny):
            if where[i, j]:
                assert out[i, j] == values[i, j]
            elif where[i].any():
                dj = np.abs(np.flatnonzero(where[i]) - j)
                best = np.flatnonzero(where[i])[dj == dj.min()]
                assert out[i, j] in values[i, best]
            else:
                ii, jj = np.nonzero(where)
                d2 = (ii - i) ** 2 + (jj - j) ** 2
                assert out[i, j] in values[ii[d2 == d2.min()], jj[d2 == d2.min()]]


def test_the_sides_of_a_slope_take_their_rows_height() -> None:
    """Beside the lidar's swath the nearest measured cell up or down a 33° slope is another
    height; the one across it, in the same row, is the same (the rows the lidar saw from
    the level ground before it)."""
    t = Terrain.slope(math.radians(33), start=0.5)
    emap = scanned(t, np.arange(0.0, 0.41, 0.05))
    m = emap.to_terrain()
    x, y = samples(t)
    rows = (x > 0.5) & emap.known[:, np.abs(y) < 0.05].any(axis=1)
    assert rows.sum() >= 15
    sides = np.ix_(rows, (np.abs(y) > 0.35) & (np.abs(y) < 0.55))
    assert emap.known[sides].mean() < 0.2  # most of them never measured
    # within the slope's rise over the 3 rows each measured cell is averaged over (13 mm)
    assert np.abs(m.heights[sides] - t.heights[sides]).max() < 0.012


def test_a_wall_can_be_mapped_at_its_top() -> None:
    """A trench's far wall faces the lidar: its cell's returns run from the floor to the rim,
    and their mean is a ledge partway down (the default); ``wall_spread`` maps it at its
    top."""
    t = Terrain.trench(0.1, depth=0.2, start=0.6)
    emap = scanned(t, np.arange(0.0, 0.31, 0.06))
    x, y = samples(t)
    wall = np.ix_((x > 0.695) & (x < 0.705), np.abs(y) < 0.1)  # the far rim's cell
    assert emap.known[wall].all() and np.all(emap.heights[wall] < -0.01)  # the mean: a ledge
    np.testing.assert_array_equal(emap.to_terrain().heights[wall], emap.heights[wall])
    top = emap.to_terrain(wall_spread=0.03).heights[wall]
    np.testing.assert_allclose(top, 0.0, atol=0.01)


def test_a_trench_floor_out_of_sight_is_deeper_than_a_foot_reaches() -> None:
    """From 0.3-0.6 m before it the lidar sees the trench's far wall over its rim and only
    a few points of its floor: the map keeps the rest a pit deeper than a foot reaches (a ray
    passed there lower than the rim), and both rims are measured where they are."""
    t = Terrain.trench(0.1, depth=0.2, start=0.6)
    emap = scanned(t, np.arange(0.0, 0.31, 0.06))
    m = emap.to_terrain()
    x, y = samples(t)
    mid = np.abs(y) < 0.1
    inside = np.ix_((x > 0.615) & (x < 0.685), mid)  # a cell in from either edge
    measured = emap.known[inside]
    assert measured.mean() < 0.2
    assert np.all(m.heights[inside][~measured] < -0.3)
    assert np.all(m.heights[inside] < -0.02)  # nowhere ground a foot would stand on
    for rim in ((x > 0.5) & (x < 0.595), (x > 0.725) & (x < 0.9)):  # a cell off either edge
        assert np.abs(m.heights[np.ix_(rim, mid)]).max() < 0.01


def test_the_foot_of_a_step_down_stays_a_pit_until_it_is_seen() -> None:
    """From the upper level the lidar never sees the lower ground just past the edge (from
    afar the edge hides it, from near it lies below the fan): the map keeps it deeper than a
    foot reaches, and measures the lower ground beyond it once it comes into view."""
    t = Terrain.step(-0.08, start=0.6)
    x, y = samples(t)
    mid = np.abs(y) < 0.1
    foot = np.ix_((x > 0.615) & (x < 0.64), mid)  # from a cell past the edge on
    beyond = np.ix_((x > 0.7) & (x < 0.76), mid)
    far = scanned(t, np.array([0.0])).to_terrain()
    assert np.mean(far.heights[foot] < -0.3) > 0.9  # the odd return aside
    near = scanned(t, np.array([0.0, 0.3, 0.45])).to_terrain()
    assert np.mean(near.heights[foot] < -0.3) > 0.9
    np.testing.assert_allclose(near.heights[beyond], -0.08, atol=0.01)


def test_standing_feet_map_the_ground_the_lidar_never_saw() -> None:
    """The lidar looks ahead and down: the ground under and behind the body it started on is
    never measured. The feet standing there are (sphere centres, less the radius); a foot
    over a shadow (hanging above a trench's floor) and a cell the lidar measured are not
    taken from the feet."""
    t = Terrain.trench(0.1, depth=0.2, start=0.6)
    emap = scanned(t, np.array([0.0]))
    x, y = samples(t)
    feet = np.array([[-0.15, 0.2, 0.032], [0.0, -0.25, 0.032], [0.64, 0.0, 0.012], [0.8, 0.0, 0.5]])
    cells = [(np.argmin(np.abs(x - f[0])), np.argmin(np.abs(y - f[1]))) for f in feet]
    assert not emap.known[cells[0]] and not emap.known[cells[1]]  # behind, beside: unseen
    assert emap.known[cells[3]]  # far ahead: measured
    before = emap.to_terrain().heights
    assert emap.add_feet(feet, 0.012) == 4
    after = emap.to_terrain().heights
    assert after[cells[0]] == pytest.approx(0.02) and after[cells[1]] == pytest.approx(0.02)
    assert after[cells[2]] == before[cells[2]] < -0.3  # hangs over the trench: still a pit
    assert after[cells[3]] == before[cells[3]]  # the lidar's height, not the foot's
    for bad, match in (([[0.0, np.nan, 0.1]], "finite"), (np.zeros((2, 2)), "shape")):
        with pytest.raises(InvalidInputError, match=match):
            emap.add_feet(bad, 0.012)
    with pytest.raises(InvalidInputError, match="radius"):
        emap.add_feet(feet, -0.01)


CREST = math.radians(19)


def test_a_trench_at_a_slopes_crest_stays_a_pit_though_the_rays_pass_it_at_the_rim() -> None:
    """Coming up a slope, the lidar sees a trench at its crest only past its rim: the rays
    that cross it pass near the rim's height to the far side, and none dips in. Followed from
    the return before them, they pass under the slope's ground extrapolated over the trench:
    hidden, a pit. Without that (the tolerance infinite) half the trench's unseen cells read
    as ground at the rim."""
    t = Terrain.course(
        [Segment("slope", angle=CREST, length=0.5), Segment("trench", 0.6, width=0.06, depth=0.14)],
        start=0.3,
    )
    rim = 0.5 * math.tan(CREST)
    x, y = samples(t)
    trench = np.ix_((x > 0.8 + 1e-9) & (x < 0.86 - 1e-9), np.abs(y) < 0.25)
    shares = []
    for tolerance in (ElevationMap.HIDE_TOLERANCE, math.inf):
        emap = walked(t, np.arange(0.0, 0.45, 0.03), HIDE_TOLERANCE=tolerance)
        unseen = ~emap.known[trench]
        assert unseen.mean() > 0.7
        assert np.all(emap.ceiling[trench][unseen] > rim - 0.03)  # no ray dipped in
        near_rim = emap.to_terrain().heights[trench] > rim - 0.03
        shares.append(near_rim[unseen].mean())
    assert shares[0] < 0.2 and shares[1] > 0.35, shares
    assert emap.hidden.sum() == 0


@pytest.mark.parametrize(
    "terrain",
    [Terrain.flat(), Terrain.slope(CREST, start=0.3), Terrain.slope(math.radians(33), start=0.3)],
    ids=["flat", "slope19", "slope33"],
)
@pytest.mark.parametrize("seed", [0, 1])
def test_a_walk_over_open_ground_hides_nothing_that_is_there(terrain: Terrain, seed: int) -> None:
    """Range noise can open a gap between two returns and put a ray under the ground seen
    before it; the map does not make a pit of it (a later scan clears it, or it stands
    alone): 30 scans over level and sloped ground map the lidar's swath to its noise."""
    emap = walked(terrain, np.arange(0.0, 0.9, 0.03), seed=seed)
    x, y = samples(terrain)
    swath = np.ix_((x > 0.2) & (x < 1.2), np.abs(y) < 0.25)
    error = emap.to_terrain().heights[swath] - terrain.heights[swath]
    assert np.abs(error).max() < 0.015


def test_the_ground_past_a_drop_hidden_from_below_takes_the_lower_ground() -> None:
    """Coming up a slope to a step down at its crest, the edge hides the lower ground: the
    rays pass under the slope's ground extrapolated past the edge. The map keeps the step's
    foot a pit, and no cell past the edge at the upper level (a foot planned there would
    step off), but where a hidden ray passed well above the lower ground measured beyond,
    that ground is taken."""
    t = Terrain.course(
        [Segment("slope", angle=CREST, length=0.5), Segment("step", height=-0.08)], start=0.3
    )
    x, y = samples(t)
    mid = np.abs(y) < 0.25
    emap = walked(t, np.arange(0.0, 0.75, 0.03))
    past = (x > 0.8 + 1e-9) & (x < 1.0)
    assert emap.hidden[np.ix_(past, mid)].mean() > 0.6
    m = emap.to_terrain().heights
    top = 0.5 * math.tan(CREST)
    lower = top - 0.08
    # (from a cell off the edge, and in from the fan's sides, where the nearest measured
    # cell may still be the edge's)
    assert np.all(m[np.ix_(past & (x > 0.815), np.abs(y) < 0.15)] < top - 0.03)
    assert np.mean(m[np.ix_((x > 0.805) & (x < 0.86), mid)] < lower - 0.1) > 0.8
    beyond = np.abs(m[np.ix_((x > 0.88) & (x < 1.0), mid)] - lower) < 0.01
    assert beyond.mean() > 0.95


def test_hidden_ground_needs_the_channels_but_not_their_numbering() -> None:
    """A lidar may number its channels in any order (some interleave them): the map orders
    them by elevation, so shuffled labels map the same. A cloud without channels (all 0)
    maps as with no ray ever hidden."""
    t = Terrain.course(
        [Segment("slope", angle=CREST, length=0.5), Segment("trench", 0.6, width=0.06, depth=0.14)],
        start=0.3,
    )
    lidar = Lidar(MAPPING_LIDAR, seed=0)
    shuffle = np.random.default_rng(0).permutation(MAPPING_LIDAR.channels) * 7 + 3
    maps = [ElevationMap.over(t) for _ in range(3)]
    maps[2].HIDE_TOLERANCE = math.inf
    for x in np.arange(0.0, 0.45, 0.03):
        rise = t.height_at(x + 0.1, 0.0) - t.height_at(x - 0.1, 0.0)
        body = BodyPose(
            position=(x, 0.0, t.height_at(x, 0.0) + 0.12), rpy=(0, -math.atan(rise / 0.2), 0)
        )
        cloud = lidar.scan(t, body)
        maps[0].update(cloud, body)
        maps[1].update(PointCloud(cloud.points, shuffle[cloud.channels], cloud.origin), body)
        maps[2].update(PointCloud(cloud.points, origin=cloud.origin), body)
    assert maps[0].hidden.sum() > 100
    np.testing.assert_array_equal(maps[1].hidden, maps[0].hidden)
    np.testing.assert_array_equal(maps[1].to_terrain().heights, maps[0].to_terrain().heights)
    unhidden = walked(t, np.arange(0.0, 0.45, 0.03), HIDE_TOLERANCE=math.inf)
    assert not maps[2].hidden.any()
    np.testing.assert_array_equal(maps[2].to_terrain().heights, unhidden.to_terrain().heights)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 400), st.integers(1, 30), st.integers(0, 2**32 - 1))
def test_channels_are_numbered_by_their_median_elevation(n: int, labels: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    channel = rng.integers(0, labels, n) * 5 - 7
    elevation = rng.normal(size=n)
    names = np.unique(channel)
    median = [np.median(elevation[channel == c]) for c in names]
    rank = np.argsort(np.argsort(median, kind="stable"), kind="stable")
    expected = rank[np.searchsorted(names, channel)] if len(names) > 1 else np.zeros(n)
    np.testing.assert_array_equal(_by_elevation(channel, elevation), expected)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 6), st.integers(1, 12), st.floats(0.05, 1.5), st.integers(0, 2**32 - 1))
def test_each_return_pairs_with_the_channel_below_at_its_azimuth(
    channels: int, azimuths: int, fov: float, seed: int
) -> None:
    """A scan's returns, some rays missing, in any order: each pairs with the return of the
    channel below it at its own azimuth where that ray returned, else with none."""
    rng = np.random.default_rng(seed)
    ch, az = np.meshgrid(np.arange(channels), np.arange(azimuths), indexing="ij")
    bearing = (az - (azimuths - 1) / 2) * (fov / max(azimuths - 1, 1))
    bearing = bearing + rng.normal(0.0, 1e-4, bearing.shape) * (azimuths > 1)
    kept = rng.random(ch.shape) < 0.8
    ch, az, bearing = ch[kept], az[kept], bearing[kept]
    order = rng.permutation(len(ch))
    ch, az, bearing = ch[order], az[order], bearing[order]
    below = _below(ch, bearing)
    for k in range(len(ch)):
        match = np.flatnonzero((ch == ch[k] - 1) & (az == az[k]))
        assert below[k] == (match[0] if len(match) else -1)


def test_a_map_with_nothing_measured_is_the_unknown_height() -> None:
    emap = ElevationMap.over(Terrain.flat())
    emap.update(PointCloud(np.zeros((0, 3))), BodyPose(position=(0.0, 0.0, 0.12)))
    assert emap.scans == 1 and not emap.known.any()
    assert np.all(emap.to_terrain(unknown=-0.05).heights == -0.05)


def test_bad_input_is_refused_and_the_map_unchanged() -> None:
    t = Terrain.flat()
    emap = scanned(t, np.array([0.0]))
    before = (emap.heights.copy(), emap.ceiling, emap.scans)
    body = BodyPose(position=(0.0, 0.0, 0.12))
    with pytest.raises(InvalidInputError, match="takes a PointCloud"):
        emap.update(np.zeros((3, 3)), body)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="takes a BodyPose"):
        emap.update(PointCloud(np.zeros((1, 3))), (0, 0, 0.12))  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="points must be finite"):
        emap.add_points([[0.0, 0.0, np.nan]], origin=(0.0, 0.0, 0.2))
    with pytest.raises(InvalidInputError, match="origin"):
        emap.add_points([[0.0, 0.0, 0.0]], origin=(0.0, np.inf, 0.2))
    np.testing.assert_array_equal(emap.heights, before[0])
    np.testing.assert_array_equal(emap.ceiling, before[1])
    assert emap.scans == before[2]
    for kw in (
        {"unknown": math.nan},
        {"shadow_depth": -0.1},
        {"shadow_tolerance": math.inf},
        {"wall_spread": math.nan},
    ):
        with pytest.raises(InvalidInputError):
            emap.to_terrain(**kw)
    with pytest.raises(InvalidInputError, match="takes a Terrain"):
        ElevationMap.over(emap)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="2×2"):
        ElevationMap((0.0, 0.01), (0.0, 1.0), 0.02).to_terrain()
