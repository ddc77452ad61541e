"""Terrain recognition (paper §2.1): kinds, parameters within the issue's tolerances, limits."""

from __future__ import annotations

import math
import sys
import warnings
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

    calls = []  # the refinements' callers (kernels call kernels: those are not patched)
    for name in ("_rise", "_slope_angle", "_drop"):
        raw = getattr(TerrainFeatureExtractor, name)
        wrapped = lambda *a, raw=raw: calls.append(1) or raw(*a)  # noqa: E731
        monkeypatch.setattr(TerrainFeatureExtractor, name, wrapped)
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


def _bits(f: object) -> object:
    """A feature's (or a number's, an array's, a tuple's) every number as its bytes, with
    its type: what "the same to the bit" compares."""
    if isinstance(f, TerrainFeature):
        numbers = (f.angle, f.height, f.width, f.depth, f.distance)
        kinds = tuple(type(v) for v in numbers)
        return (f.kind, f.traversable, f.scans, kinds, *(np.float64(v).tobytes() for v in numbers))
    if isinstance(f, tuple):
        return tuple(_bits(v) for v in f)
    if isinstance(f, np.ndarray):
        return (f.dtype, f.shape, f.tobytes())
    if isinstance(f, float):
        return (type(f), np.float64(f).tobytes())
    return (type(f), f)


def _walk_the_terrains(robot: Hexapod, limits: RobotTerrainLimits) -> None:
    """Slopes up and down, steps up and down, a trench and the demo course, walked with
    scans every 3 cm, the body pitched and turned on every other terrain."""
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


def test_the_compiled_passes_are_the_numpy_lines(
    robot: Hexapod, limits: RobotTerrainLimits, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Over walks of every kind of terrain, each step of the recognizer by its compiled pass
    and by the numpy lines it stands for, the same to the bit, type and all: the scans
    pooled (``_pool_pass``), the profile (``_profile_pass``), the shadow vote, the drop, the
    rise and the slope angle. The passes answer nearly every call themselves, and every kind
    of answer is met."""
    from hexplan._lstsq import gelsd_address

    if not (gelsd_address() and features._products_agree()):
        pytest.skip("numpy's LAPACK or products are not the passes': the numpy lines serve")
    E = TerrainFeatureExtractor
    methods = ("_is_shadow", "_drop", "_rise", "_slope_angle")
    answers: dict[str, list[object]] = {name: [] for name in ("_pool", "_profile", *methods)}
    handed_back = dict.fromkeys(answers, 0)  # the calls of the numpy lines from the passes

    def checked(name: str, compiled, numpy_lines):  # type: ignore[no-untyped-def]
        def run(self: TerrainFeatureExtractor, *args: object) -> object:
            got, want = compiled(self, *args), numpy_lines(self, *args)
            if name == "_is_shadow":
                want = bool(want)  # (the numpy lines' vote is numpy's bool)
            assert _bits(got) == _bits(want), name
            answers[name].append(got)
            return want

        return run

    def counted(name: str, numpy_lines):  # type: ignore[no-untyped-def]
        def run(self: TerrainFeatureExtractor, *args: object) -> object:
            handed_back[name] += 1
            return numpy_lines(self, *args)

        return run

    for name in methods:
        numpy_lines = getattr(E, name + "_numpy")
        monkeypatch.setattr(E, name, checked(name, getattr(E, name), numpy_lines))
        monkeypatch.setattr(E, name + "_numpy", counted(name, numpy_lines))
    pool_numpy, profile_numpy, classify = E._pool_numpy, E._profile_numpy, E._classify
    monkeypatch.setattr(E, "_pool_numpy", counted("_pool", pool_numpy))

    def classify_checked(self: TerrainFeatureExtractor, scans: features._Scans) -> object:
        # the pooled scans against the numpy pooling of the same scans (their order by u)
        u_all, lens = scans.u, scans.counts
        n = len(u_all)
        pooled, chans, counts = np.empty((5, n)), np.empty(n, np.intp), lens * 0
        ranges, ray_u, ray_z, _ = scans._pooled
        pts = np.stack((u_all, u_all, scans.z), axis=1)
        dirs = np.stack((ray_u, ray_z, ray_z), axis=1)
        shuffled = np.random.default_rng(n).permutation  # each scan's points out of order
        order = np.concatenate(
            [start + shuffled(c) for start, c in zip(np.cumsum(lens) - lens, lens, strict=True)]
        )
        args = (u_all[order], lens, pts[order], dirs[order], ray_u[order], ranges[order])
        want = pool_numpy(self, *args, np.arange(n)[order], counts, pooled, chans)
        lo, hi = self.config.window
        got_pooled, got_chans, got_counts = np.empty((5, n)), np.empty(n, np.intp), lens * 0
        hint = np.concatenate([shuffled(c) for c in lens])  # any order to start from
        got = features._pool_pass(
            args[0], lens, lo, hi, args[2], args[3], args[4], args[5],
            np.arange(n)[order], hint, got_counts, got_pooled, got_chans,
        )  # fmt: skip
        assert got == want and _bits(got_counts) == _bits(counts)
        assert _bits(got_pooled[:, :got]) == _bits(pooled[:, :want])
        assert _bits(got_chans[:got]) == _bits(chans[:want])
        answers["_pool"].append(got)
        # the profile against its numpy lines
        bu, bz, res = np.empty(n), np.empty(n), np.empty(n)
        flags, out = np.empty(n, dtype=np.int8), np.empty(2)
        cfg = self._pass_cfg()[1]
        address = gelsd_address()
        nb = features._profile_pass(
            address, u_all, scans.z, cfg, self.config.persistence, bu, bz, res, flags, out
        )
        expected = profile_numpy(self, u_all, scans.z)
        if nb <= 0:
            assert nb == 0 and expected is None
        else:
            got_profile = (bu[:nb], bz[:nb], res[:nb], flags[: nb - 1], *map(float, out))
            assert _bits(got_profile) == _bits(expected)
        answers["_profile"].append(nb)
        return classify(self, scans)

    monkeypatch.setattr(E, "_classify", classify_checked)
    update = E.update

    def update_checked(self: TerrainFeatureExtractor, cloud: PointCloud, body: BodyPose) -> object:
        # the scan taken in (world points, channels, sensor, ranges, directions)
        band = float(self.config.band)
        head = np.array([math.cos(body.rpy[2]), math.sin(body.rpy[2])])
        *got, hint = features._ingest_pass(
            cloud.points, cloud.channels, band, body.rotation, body.position, cloud.origin, head
        )
        assert _bits(tuple(got)) == _bits(self._ingest_numpy(cloud, body, band))
        assert sorted(hint.tolist()) == list(range(len(got[0])))
        answers["_ingest"].append(len(got[0]))
        return update(self, cloud, body)

    answers["_ingest"] = []
    monkeypatch.setattr(E, "update", update_checked)
    _walk_the_terrains(robot, limits)
    kinds = {
        name: {f.kind if isinstance(f, TerrainFeature) else type(f) for f in answers[name]}
        for name in ("_drop", "_rise")
    }
    assert kinds["_rise"] == {type(None), TerrainKind.STEP_UP, TerrainKind.SLOPE}
    assert {TerrainKind.TRENCH, TerrainKind.STEP_DOWN} <= kinds["_drop"]
    assert set(map(bool, answers["_is_shadow"])) == {True, False}
    for name, calls in answers.items():
        assert len(calls) > 20, name
        assert handed_back.get(name, 0) <= len(calls) // 20, name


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


def _random_scans(rng: np.random.Generator, n_scans: int) -> features._Scans:
    """Pooled scans of random points (each scan's ordered by u), rays and sensor origins: the
    passes' arithmetic on input no walk gives (ground well below the line, gaps anywhere)."""
    scans = []
    for _ in range(n_scans):
        n = int(rng.integers(0, 60))
        u = np.sort(rng.uniform(0.12, 0.9, n))
        if n > 10 and rng.random() < 0.7:  # a hole
            lo = rng.uniform(0.2, 0.6)
            u = u[(u < lo) | (u > lo + rng.uniform(0.0, 0.15))]
        n = len(u)
        z = rng.choice([0.0, -0.05, 0.03], n) + rng.normal(0.0, 0.01, n) * rng.integers(0, 2)
        scans.append(
            features._Scan(
                u=u,
                z=z,
                origin_u=float(rng.uniform(-0.1, 0.1)),
                origin_z=float(rng.uniform(0.1, 0.3)),
                ranges=rng.uniform(0.1, 1.0, n),
                ray_u=rng.uniform(0.3, 1.0, n),
                ray_z=rng.uniform(-1.0, 0.1, n),
                channels=np.zeros(n, dtype=np.intp),
            )
        )
    fields = ("u", "z", "ranges", "ray_u", "ray_z", "channels")
    pooled = [np.concatenate([getattr(s, f) for s in scans]) for f in fields]
    counts = np.array([len(s.u) for s in scans], dtype=np.intp)
    origins = (np.array([s.origin_u for s in scans]), np.array([s.origin_z for s in scans]))
    return features._Scans(*pooled, counts, origins)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 8))
def test_the_shadow_and_drop_passes_are_the_numpy_lines_on_any_scans(
    robot: Hexapod, limits: RobotTerrainLimits, seed: int, n_scans: int
) -> None:
    """On random scans, profiles and holes, the shadow vote and the drop's answer by their
    compiled passes and by the numpy lines, the same to the bit."""
    from hexplan._lstsq import gelsd_address

    if not gelsd_address():
        pytest.skip("numpy's bundled LAPACK not found: the numpy lines are the only path")
    rng = np.random.default_rng(seed)
    scans = _random_scans(rng, n_scans)
    ex = TerrainFeatureExtractor(robot, limits=limits)
    m = int(rng.integers(6, 60))
    bu = np.sort(rng.uniform(0.12, 0.9, m))
    res = rng.choice([0.0, -0.03, -0.08, 0.02], m) + rng.normal(0.0, 0.005, m)
    k = int(rng.integers(0, m - 1))
    a, g = float(rng.uniform(-0.05, 0.05)), float(rng.choice([0.0, rng.uniform(-0.3, 0.3)]))
    u_a, u_b = float(bu[k]), float(bu[k + 1])
    assert ex._is_shadow(scans, u_a, u_b) == bool(ex._is_shadow_numpy(scans, u_a, u_b))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", np.exceptions.RankWarning)
        got = ex._drop(scans, bu, res, k, a, g, n_scans)
        want = ex._drop_numpy(scans, bu, res, k, a, g, n_scans)
    assert _bits(got) == _bits(want)


def test_points_equally_far_ahead_are_pooled_by_numpys_sort(
    robot: Hexapod, limits: RobotTerrainLimits, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two points of one scan equally far ahead (here every point twice): the compiled
    pooling hands the scans to numpy's argsort, whose order among ties is its own, and the
    estimate is what it is without the duplicates' tie order mattering to it."""
    terrain = Terrain.slope(math.radians(15), start=0.5)
    lidar = Lidar(seed=3)
    ex = TerrainFeatureExtractor(robot, limits=limits)
    numpy_pooled = []
    raw = TerrainFeatureExtractor._pool_numpy
    monkeypatch.setattr(
        TerrainFeatureExtractor,
        "_pool_numpy",
        lambda self, *a: numpy_pooled.append(1) or raw(self, *a),
    )
    for x in np.arange(0.0, 0.3, 0.03):
        body = BodyPose(position=(x, 0.0, terrain.height_at(x, 0.0) + 0.12))
        scan = lidar.scan(terrain, body)
        twice = PointCloud(
            points=np.concatenate([scan.points, scan.points]),
            origin=scan.origin,
            channels=np.concatenate([scan.channels, scan.channels]),
        )
        f = ex.update(twice, body)
    assert len(numpy_pooled) == 8  # every estimate (from the third scan on)
    assert f is not None and f.kind is TerrainKind.SLOPE
    assert abs(math.degrees(f.angle) - 15.0) < 1.0


@settings(max_examples=200, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(2, 400),
    st.tuples(*[st.floats(-0.6, 0.6)] * 3),
    st.floats(0.0, 0.2),
)
def test_the_ingest_and_heading_passes_are_numpys_products(
    robot: Hexapod, seed: int, n: int, rpy: tuple[float, float, float], band: float
) -> None:
    """A scan taken in (the band's points and the sensor into the world, the rays' ranges and
    directions) and the estimate's products with the heading, by their compiled passes and
    by numpy's matrix products, the same to the bit, signed zeros among the coordinates."""
    if not features._products_agree():
        pytest.skip("numpy's matrix products here are not the passes': numpy's serve")
    rng = np.random.default_rng(seed)
    points = rng.normal(0.0, 0.3, (n, 3))
    points[rng.random((n, 3)) < 0.1] = -0.0
    origin = rng.normal(0.0, 0.1, 3)
    origin[rng.random(3) < 0.3] = 0.0
    cloud = PointCloud(points, rng.integers(0, 16, n), origin)
    body = BodyPose(rng.normal(0.0, 1.0, 3), rpy)
    ex = TerrainFeatureExtractor(robot, features.FeatureConfig(band=band))
    want = ex._ingest_numpy(cloud, body, band)
    head = np.array([math.cos(rpy[2]), math.sin(rpy[2])])
    *got, hint = features._ingest_pass(
        points, cloud.channels, band, body.rotation, body.position, cloud.origin, head
    )
    assert _bits(tuple(got)) == _bits(want)
    ahead = along_heading(want[0], body.position, head)[hint]  # the hint: ordered ahead
    assert np.all(np.diff(ahead) >= -1e-12)
    pts, dirs = np.concatenate([want[0], points]), np.concatenate([want[4], points])
    u, ray_u, origin_u = features._heading_pass(pts, dirs, points[:8], body.position, head)
    assert _bits(u) == _bits(along_heading(pts, body.position, head))
    assert _bits(ray_u) == _bits(dirs[:, :2] @ head)
    dots = [(o[:2] - body.position[:2]) @ head for o in points[:8]]
    assert _bits(origin_u) == _bits(np.array(dots))


def test_the_passes_take_the_scans_in_where_openblas_runs_haswells_kernels() -> None:
    """With OpenBLAS's Haswell kernels (this machine's, and every machine's under
    hexplan.pinned) numpy's matrix products are the passes' own: the check finds no bit
    apart, and the scans are taken in by the compiled passes."""
    from hexplan._lstsq import openblas_core

    if openblas_core() != "Haswell":
        pytest.skip(f"OpenBLAS runs its {openblas_core() or 'unknown'} kernels here")
    assert features._products_agree()
