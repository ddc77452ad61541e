"""Terrain recognition (paper §2.1): kinds, parameters within the issue's tolerances, limits."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexplan.errors import InvalidInputError
from hexplan.model import BodyPose, Hexapod
from hexplan.terrain import (
    EmptyPointCloudError,
    Lidar,
    PointCloud,
    RobotTerrainLimits,
    Segment,
    Terrain,
    TerrainFeatureExtractor,
    TerrainKind,
    features,
    walk_and_recognize,
)
from hexplan.terrain.features import TerrainFeature, along_heading


@pytest.fixture(scope="module")
def limits(robot: Hexapod) -> RobotTerrainLimits:
    return RobotTerrainLimits.from_robot(robot)


def recognize(
    robot: Hexapod, limits: RobotTerrainLimits, terrain: Terrain, stop: float = 0.4, seed: int = 0
):  # type: ignore[no-untyped-def]
    ex = TerrainFeatureExtractor(robot, limits=limits)
    f = walk_and_recognize(ex, Lidar(seed=seed), terrain, stop)
    assert f is not None
    return f, ex


def test_limits_come_from_the_robot(limits: RobotTerrainLimits) -> None:
    # the paper's 80 mm step and 100 mm trench must be within reach, a 120 mm step not
    assert 0.08 <= limits.max_step_height < 0.12
    assert limits.max_trench_width > 0.10
    assert limits.max_slope == pytest.approx(math.radians(35))


@pytest.mark.parametrize("deg", [5.0, 15.0, 25.0, 33.0])
def test_slope_angle_within_one_degree(
    robot: Hexapod, limits: RobotTerrainLimits, deg: float
) -> None:
    f, ex = recognize(robot, limits, Terrain.slope(math.radians(deg), start=0.7))
    assert f.kind is TerrainKind.SLOPE and f.traversable
    assert abs(math.degrees(f.angle) - deg) <= 1.0
    body_x = ex._poses[-1].position[0]
    assert f.distance == pytest.approx(0.7 - body_x, abs=0.03)


@pytest.mark.parametrize("h", [0.03, 0.05, 0.08, 0.10, -0.03, -0.05, -0.08, -0.10])
def test_step_height_within_5_mm(robot: Hexapod, limits: RobotTerrainLimits, h: float) -> None:
    f, ex = recognize(robot, limits, Terrain.step(h, start=0.6))
    assert f.kind is (TerrainKind.STEP_UP if h > 0 else TerrainKind.STEP_DOWN)
    assert abs(f.height - h) <= 0.005
    assert f.traversable == (abs(h) <= limits.max_step_height)
    assert f.distance == pytest.approx(0.6 - ex._poses[-1].position[0], abs=0.02)


@pytest.mark.parametrize("w", [0.05, 0.08, 0.10, 0.15])
def test_trench_width_within_10_mm(robot: Hexapod, limits: RobotTerrainLimits, w: float) -> None:
    f, ex = recognize(robot, limits, Terrain.trench(w, depth=0.2, start=0.6))
    assert f.kind is TerrainKind.TRENCH
    assert abs(f.width - w) <= 0.010
    assert f.traversable
    assert f.distance == pytest.approx(0.6 - ex._poses[-1].position[0], abs=0.015)


def test_flat_ground_and_untraversable_features(robot: Hexapod, limits: RobotTerrainLimits) -> None:
    assert recognize(robot, limits, Terrain.flat())[0].kind is TerrainKind.FLAT
    steep = recognize(robot, limits, Terrain.slope(math.radians(42), start=0.7))[0]
    assert steep.kind is TerrainKind.SLOPE and not steep.traversable
    wide = recognize(robot, limits, Terrain.trench(0.30, start=0.6))[0]
    assert wide.kind is TerrainKind.TRENCH and not wide.traversable
    tall = recognize(robot, limits, Terrain.step(0.14, start=0.6))[0]
    assert tall.kind is TerrainKind.STEP_UP and not tall.traversable


def test_randomized_terrains_kind_correct() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from recognition import run

    trials = run(30, seed=7)
    assert sum(t.correct for t in trials) >= 28


def test_randomized_features_at_a_slopes_top_kind_correct() -> None:
    # the benchmark's second table: 16/20 step ups, 16/20 step downs and 20/20 trenches
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from recognition import TOP, run

    trials = run(12, seed=7, kinds=TOP)
    assert sum(t.correct for t in trials) >= 10
    assert all(abs(t.error) <= (10.0 if "trench" in t.kind else 5.0) for t in trials if t.correct)


def test_needs_scans_and_rejects_bad_clouds(robot: Hexapod, limits: RobotTerrainLimits) -> None:
    ex = TerrainFeatureExtractor(robot, limits=limits)
    t = Terrain.flat()
    body = BodyPose(position=(0.0, 0.0, 0.12))
    lidar = Lidar(seed=0)
    assert ex.update(lidar.scan(t, body), body) is None  # fewer than min_scans
    assert ex.update(lidar.scan(t, body), body) is None
    before = len(ex._points)
    with pytest.raises(
        EmptyPointCloudError, match=r"TerrainFeatureExtractor\.update needs a point cloud"
    ):
        ex.update(PointCloud(np.zeros((0, 3))), body)
    with pytest.raises(InvalidInputError, match="update\\(\\) takes a PointCloud, got ndarray"):
        ex.update(np.zeros((10, 3)), body)  # type: ignore[arg-type]
    assert len(ex._points) == before  # nothing lost, nothing added
    assert ex.update(lidar.scan(t, body), body) is not None


@pytest.mark.parametrize(
    ("deg", "after"),
    [
        (12.5, Segment("step", length=0.45, height=0.04)),
        (18.0, Segment("step", length=0.45, height=0.06)),
        (12.5, Segment("step", length=0.45, height=-0.03)),
        (20.0, Segment("step", length=0.45, height=-0.08)),
        (10.0, Segment("trench", length=0.45, width=0.09, depth=0.2)),
        (20.0, Segment("trench", length=0.45, width=0.1, depth=0.2)),
    ],
)
def test_a_feature_at_a_slopes_top_reads_as_itself(
    robot: Hexapod, limits: RobotTerrainLimits, deg: float, after: Segment
) -> None:
    # the body climbs the slope, pitched with it. The ground past the top is level, not on
    # the slope's line extended: a step down there was measured against that line (a 72 mm
    # step read as 228 mm, beyond the robot's reach, and the learned planner never
    # remembered it), a trench's far rim never came back to it (the trench read as a step
    # down), and a step up's top was not level against it (it read as a slope)
    slope = math.radians(deg)
    terrain = Terrain.course(
        [Segment("slope", length=0.8, angle=slope), after], start=0.5, x_range=(-0.6, 3.4)
    )
    edge = float(terrain.features[1]["start"])
    ex, lidar = TerrainFeatureExtractor(robot, limits=limits), Lidar(seed=0)
    f = None
    for x in np.arange(0.62, edge - 0.4, 0.02):
        body = BodyPose(position=(x, 0.0, terrain.height_at(x, 0.0) + 0.12), rpy=(0, -slope, 0))
        f = ex.update(lidar.scan(terrain, body), body)
    assert f is not None and f.traversable
    if after.kind == "step":
        assert f.kind is (TerrainKind.STEP_UP if after.height > 0 else TerrainKind.STEP_DOWN)
        assert abs(f.height - after.height) <= 0.005
    else:
        assert f.kind is TerrainKind.TRENCH
        assert abs(f.width - after.width) <= 0.010
    assert f.distance == pytest.approx(edge - ex._poses[-1].position[0], abs=0.02)


def test_no_step_up_where_a_line_fitted_across_an_edge_slopes(
    robot: Hexapod, limits: RobotTerrainLimits
) -> None:
    # the course demo's body from its step up's tread over the step down's edge (poses from a
    # pybullet walk, pitched nose down at the end): the ground right ahead straddles the
    # edge, so the reference line slopes, and the level ground past it rose against that
    # line. A level top is read against the line at the riser only where the ground rises
    # there in the world too; without that, four of these six lidar seeds read a 26-47 mm
    # step up on the flat 0.33-0.41 m ahead (the learned planner remembered one)
    terrain = Terrain.demo_course()
    poses = [  # x, y, z [m], roll, pitch, yaw [rad]
        (2.238, -0.022, 0.293, -0.002, -0.131, 0.019),
        (2.272, -0.021, 0.293, -0.002, -0.13, 0.014),
        (2.301, -0.015, 0.303, -0.036, -0.071, 0.019),
        (2.347, -0.013, 0.313, -0.001, -0.001, 0.022),
        (2.359, -0.029, 0.314, 0.001, 0.0, 0.023),
        (2.38, -0.038, 0.304, 0.039, 0.076, 0.016),
        (2.429, -0.038, 0.293, -0.003, 0.137, 0.008),
        (2.464, -0.046, 0.293, -0.002, 0.133, 0.012),
    ]
    for seed in range(6):
        ex, lidar = TerrainFeatureExtractor(robot, limits=limits), Lidar(seed=seed)
        for p in poses:
            body = BodyPose(position=p[:3], rpy=p[3:])
            f = ex.update(lidar.scan(terrain, body), body)
        assert f is None or f.kind is not TerrainKind.STEP_UP, (seed, f)


def test_a_feature_must_last_at_least_one_bin() -> None:
    from hexplan.terrain.features import FeatureConfig

    with pytest.raises(InvalidInputError, match="persistence must be at least one bin"):
        FeatureConfig(persistence=0)


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(0, 300),
    cols=st.sampled_from([2, 3]),
    seed=st.integers(0, 2**32 - 1),
    yaw=st.floats(-math.pi, math.pi),
)
def test_along_heading_is_the_broadcast_product(n: int, cols: int, seed: int, yaw: float) -> None:
    """The distances ahead are numpy's ``(points[:, :2] − origin[:2]) @ head`` to the bit,
    for strided and contiguous points, zeros and signed zeros among them."""
    rng = np.random.default_rng(seed)
    pts = rng.normal(scale=2.0, size=(n, cols))
    pts[: n // 5] = 0.0
    pts[n // 5 : n // 4] = -0.0
    origin = np.array([pts[0, 0] if n else 0.3, -0.2, 0.12])
    head = np.array([math.cos(yaw), math.sin(yaw)])
    got = along_heading(pts, origin, head)
    want = (pts[:, :2] - origin[:2]) @ head
    assert got.shape == (n,)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(np.signbit(got), np.signbit(want))


@settings(max_examples=80, deadline=None)
@given(
    res=st.lists(
        st.sampled_from([0.0, -0.0, 0.004, -0.004, 0.05, -0.05, 0.3, -0.2, math.nan]),
        min_size=1,
        max_size=40,
    ),
    p=st.integers(1, 8),
)
def test_lasting_departures_are_the_sliding_windows(res: list[float], p: int) -> None:
    """A departure lasting p bins (all big, all on one side of the line) is the recognizer's
    former sliding-window reading, with zeros of either sign and NaN among the residuals."""
    r, jump = np.array(res), 0.01
    if p > len(r):
        return
    big = np.abs(r) > jump
    windows = np.lib.stride_tricks.sliding_window_view
    want = windows(big, p).all(axis=1) & (np.abs(windows(np.sign(r), p).sum(axis=1)) == p)
    got = features._all_in_windows(big & (r > 0), p) | features._all_in_windows(big & (r < 0), p)
    np.testing.assert_array_equal(got, want)


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 300), st.integers(0, 2**32 - 1), st.floats(-2.0, 2.0), st.floats(-1.0, 1.0))
def test_the_gauss_newton_system_is_numpys_to_the_bit(
    n: int, seed: int, m: float, a: float
) -> None:
    """The refinement's compiled system (Jacobian and residuals along the rays) against the
    numpy lines it stands for, bit for bit."""
    from hexplan.terrain.features import _gauss_newton_system

    rng = np.random.default_rng(seed)
    Uo, Zo = rng.uniform(-0.2, 0.2, n), rng.uniform(0.1, 0.3, n)
    r, du, dz = rng.uniform(0.05, 1.5, n), rng.uniform(0.3, 1.0, n), rng.uniform(-1.0, -0.05, n)
    den = dz - m * du
    t = (a + m * Uo - Zo) / den
    e = r - t
    Ja = -1.0 / den
    Jm = -(Uo * den + (a + m * Uo - Zo) * du) / den**2
    J, minus_e = np.empty((n, 2)), np.empty(n)
    _gauss_newton_system(Uo, Zo, r, du, dz, a, m, J, minus_e)
    np.testing.assert_array_equal(J, np.stack((Ja, Jm), axis=1), strict=True)
    np.testing.assert_array_equal(minus_e, -e, strict=True)
    assert np.array_equal(np.signbit(minus_e), np.signbit(-e))


def test_the_compiled_gauss_newton_loop_is_the_python_loop(
    robot: Hexapod, limits: RobotTerrainLimits, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Slope walks recognized with the refinement's loop in one kernel (numpy's own LAPACK
    called from it; the rise and slope passes run it within them) and with the numpy lines
    and the Python loop they stand for: every estimate the same, bit for bit."""
    from hexplan._lstsq import gelsd_address

    if not gelsd_address():
        pytest.skip("numpy's bundled LAPACK not found: the Python loop is the only one")

    def walk() -> list[TerrainFeature | None]:
        out = []
        for angle, yaw, seed in ((math.radians(33), 0.0, 0), (math.radians(12), 0.2, 1)):
            terrain = Terrain.slope(angle, start=0.5)
            ex, lidar = TerrainFeatureExtractor(robot, limits=limits), Lidar(seed=seed)
            for x in np.arange(0.0, 1.4, 0.02):
                body = BodyPose(
                    position=(x, 0.0, terrain.height_at(x, 0.0) + 0.12), rpy=(0, 0, yaw)
                )
                out.append(ex.update(lidar.scan(terrain, body), body))
        return out

    calls = []
    for name in ("_gauss_newton", "_rise_pass", "_slope_angle_pass"):
        raw = getattr(features, name)
        monkeypatch.setattr(features, name, lambda *a, raw=raw: calls.append(1) or raw(*a))
    compiled = walk()
    monkeypatch.setattr(features, "gelsd_address", lambda: 0)  # the Python loop
    assert walk() == compiled
    slopes = [f for f in compiled if f is not None and f.kind is TerrainKind.SLOPE]
    assert len(calls) > 20 and len(slopes) > 20


@settings(max_examples=300, deadline=None)
@given(
    st.one_of(
        st.lists(st.sampled_from([-0.0, 0.0, 1.0, -1.0, 0.5]), max_size=40),
        st.lists(st.floats(-1e6, 1e6, allow_nan=False), max_size=3000),
        st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=20),
    )
)
def test_the_median_is_sorteds_middle_and_numpys(values: list[float]) -> None:
    """The recognizer's median (selections, O(n)) is the middle of Python's stable sort, to
    the sign of a zero, and numpy's median's value; NaN where a value is NaN or none given."""
    from hexplan.terrain.features import _median

    got = _median(values)
    if not values or any(math.isnan(v) for v in values):
        assert math.isnan(got)
        return
    s, m = sorted(values), len(values) // 2
    want = s[m] if len(s) % 2 else (s[m - 1] + s[m]) / 2
    assert np.array([got]).tobytes() == np.array([want]).tobytes()
    assert got == float(np.median(values)) or (math.isnan(want) and math.isnan(got))


def _bits(f: TerrainFeature | float | None) -> object:
    """A feature's (or an angle's) every number as its float64 bytes, its kind by value."""
    if f is None or isinstance(f, float):
        return None if f is None else np.float64(f).tobytes()
    numbers = (f.angle, f.height, f.width, f.depth, f.distance)
    return (f.kind, f.traversable, f.scans, *(np.float64(v).tobytes() for v in numbers))


def test_the_compiled_rise_and_slope_passes_are_the_numpy_lines(
    robot: Hexapod, limits: RobotTerrainLimits, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Walks over slopes up and down, steps up and down, a trench and the demo course, the
    body pitched and turned: every departure the recognizer reads without a shadow (``_rise``)
    and every slope angle it measures (``_slope_angle``), by the compiled pass and by the
    numpy lines it stands for, the same to the bit, type and all; the passes answer nearly
    all of them and each of their answers is met."""
    from hexplan._lstsq import gelsd_address

    if not gelsd_address():
        pytest.skip("numpy's bundled LAPACK not found: the numpy lines are the only path")
    E = TerrainFeatureExtractor
    seen: dict[str, list[object]] = {"rise": [], "slope": []}
    rise, slope = E._rise, E._slope_angle
    rise_pass, slope_pass = features._rise_pass, features._slope_angle_pass

    def both_rise(self: TerrainFeatureExtractor, *args: object) -> TerrainFeature | None:
        got, want = rise(self, *args), self._rise_numpy(*args)  # type: ignore[arg-type]
        assert _bits(got) == _bits(want) and type(got) is type(want)
        return want

    def both_slope(self: TerrainFeatureExtractor, *args: object) -> float:
        got, want = slope(self, *args), self._slope_angle_numpy(*args)  # type: ignore[arg-type]
        assert _bits(got) == _bits(want) and type(got) is type(want) is float
        return want

    def counted(raw, key):  # type: ignore[no-untyped-def]
        return lambda *a: seen[key].append(raw(*a)) or seen[key][-1]

    monkeypatch.setattr(E, "_rise", both_rise)
    monkeypatch.setattr(E, "_slope_angle", both_slope)
    monkeypatch.setattr(features, "_rise_pass", counted(rise_pass, "rise"))
    monkeypatch.setattr(features, "_slope_angle_pass", counted(slope_pass, "slope"))
    terrains = [
        Terrain.slope(math.radians(33), start=0.7),
        Terrain.slope(math.radians(-20), start=0.7),
        Terrain.step(0.08, start=0.7),
        Terrain.step(-0.08, start=0.7),
        Terrain.trench(0.1, start=0.7),
        Terrain.demo_course(),
    ]
    for k, terrain in enumerate(terrains):
        ex, lidar = TerrainFeatureExtractor(robot, limits=limits), Lidar(seed=k)
        pitch, yaw = (0.08, 0.05) if k % 2 else (0.0, 0.0)
        for x in np.arange(-0.2, 1.6 if k < 5 else 3.0, 0.03):
            z = terrain.height_at(x, 0.0) + 0.12
            body = BodyPose(position=(x, 0.0, z), rpy=(0.0, pitch, yaw))
            cloud = lidar.scan(terrain, body)
            if len(cloud.points):
                ex.update(cloud, body)
    rises, slopes = seen["rise"], seen["slope"]
    answers = {features._NONE, features._STEP_UP, features._SLOPE}
    assert answers <= set(rises) and len(rises) > 200
    assert sum(code == features._IN_NUMPY for code in rises) < len(rises) // 20
    assert len(slopes) > 20 and 0 in slopes  # (the rise pass's own slopes are counted there)


@settings(max_examples=300, deadline=None)
@given(
    st.one_of(
        st.lists(st.sampled_from([-0.0, 0.0, 1.0, -1e-3, 2.5]), min_size=1, max_size=300),
        st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=700),
    )
)
def test_the_compiled_mean_is_numpys(values: list[float]) -> None:
    """The passes' mean (numpy's pairwise sum, in blocks of 128 and halves above) is
    ``np.mean``'s, to the bit and the sign of a zero."""
    a = np.array(values)
    assert np.float64(features._np_mean(a)).tobytes() == np.mean(a).tobytes()


@settings(max_examples=300, deadline=None)
@given(st.floats(-2.0, 2.0), st.floats(0.0, 3.0), st.floats(1e-3, 0.5))
def test_the_compiled_arange_is_numpys(start: float, length: float, step: float) -> None:
    """The slope pass's resampling edges are ``np.arange``'s, every bit and the count."""
    want = np.arange(start, start + length + step, step)
    got = features._np_arange(start, start + length + step, step)
    assert got.shape == want.shape and got.tobytes() == want.tobytes()
