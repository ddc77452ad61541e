"""Redundancy (eq. 17), swing paths, GaitAction, and the FreeGaitPlanner across terrains."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from hexplan.errors import InvalidInputError
from hexplan.model import BodyPose, Hexapod
from hexplan.phase import GAITS, Phase
from hexplan.phase.action import GaitAction
from hexplan.phase.redundancy import choose_phase, has_room, redundancy
from hexplan.phase.swing import SwingConfig, swing_path, swing_paths
from hexplan.terrain import Terrain
from hexplan.terrain.batch import TerrainBatch

BODY = BodyPose(position=(0.0, 0.0, 0.12))


def test_redundancy_is_the_room_left_along_the_motion(robot: Hexapod) -> None:
    feet = BODY.points_to_world(robot.neutral_feet_in_body())
    red = redundancy(robot, feet, BODY)
    assert np.all(red > 0.03)
    ahead = feet.copy()
    ahead[:, 0] -= red  # each foot moved back by its room: the body can go no further
    assert np.all(redundancy(robot, ahead, BODY) < 0.005)
    moved = BodyPose(position=(red[0] + 0.01, 0.0, 0.12))
    assert not robot.inverse_kinematics(feet, moved).reachable[0]


@settings(max_examples=150, deadline=None)
@given(
    st.integers(0, 2**31 - 1),
    st.sampled_from([0.0, 0.005, 0.02, 0.021, 0.05, 0.3, 0.35]),
    st.floats(-math.pi, math.pi),
)
def test_has_room_answers_as_the_full_redundancy_scan(
    robot: Hexapod, seed: int, threshold: float, heading: float
) -> None:
    rng = np.random.default_rng(seed)
    feet = BODY.points_to_world(robot.neutral_feet_in_body())
    feet[:, :2] += rng.uniform(-0.12, 0.12, (6, 2))  # near and past the workspace's limits
    body = BodyPose(position=(*rng.uniform(-0.03, 0.03, 2), 0.12), rpy=(0.0, 0.0, heading / 4))
    legs = tuple(int(i) for i in np.flatnonzero(rng.random(6) < 0.6)) or (0,)
    d = (math.cos(heading), math.sin(heading), 0.0)
    full = redundancy(robot, feet, body, d)
    assert has_room(robot, feet, body, legs, threshold, d) == all(
        full[i] >= threshold for i in legs
    )


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(-math.pi, math.pi))
def test_redundancy_is_the_scan_read_leg_by_leg(robot: Hexapod, seed: int, heading: float) -> None:
    """Each leg's travel is the sample before the first its IK misses (0 where it misses
    the first, the whole travel where it misses none), as a loop over the legs reads it."""
    rng = np.random.default_rng(seed)
    feet = BODY.points_to_world(robot.neutral_feet_in_body())
    feet[:, :2] += rng.uniform(-0.15, 0.15, (6, 2))  # some out of reach from the start
    body = BodyPose(position=(0.0, 0.0, 0.12), rpy=(0.0, 0.0, heading / 4))
    d = np.array([math.cos(heading), math.sin(heading), 0.0])
    steps = np.arange(0.0, 0.3 + 0.002, 0.002)
    shift = (body.rotation.T @ d)[None, :] * steps[:, None]
    ok = robot.inverse_kinematics_batch(body.points_to_body(feet)[None] - shift[:, None]).reachable
    want = np.zeros(6)
    for leg in range(6):
        bad = np.flatnonzero(~ok[:, leg])
        if ok[0, leg]:
            want[leg] = steps[bad[0] - 1] if len(bad) else 0.3
    np.testing.assert_array_equal(redundancy(robot, feet, body, d), want)


@settings(max_examples=80, deadline=None)
@given(
    st.integers(0, 2**31 - 1),
    st.tuples(*[st.floats(-math.pi, math.pi)] * 3),
    st.floats(-math.pi, math.pi),
    st.sampled_from([0.0, -0.0, 0.3]),
)
@example(seed=0, rpy=(0.0, 0.0, 0.0), h=-2.0, dz=-0.0)  # along's last entry: a sum of -0.0s
def test_the_scan_moves_the_feet_into_the_body_as_numpy(
    robot: Hexapod, seed: int, rpy: tuple[float, float, float], h: float, dz: float
) -> None:
    """The compiled scan's feet in the body and direction there are ``points_to_body`` and
    ``R.T @ d`` to the bit (any pose, zero components of either sign)."""
    from hexplan.phase.redundancy import _travels

    rng = np.random.default_rng(seed)
    body = BodyPose(position=rng.uniform(-1.0, 1.0, 3), rpy=rpy)
    feet = body.points_to_world(robot.neutral_feet_in_body()) + rng.uniform(-0.1, 0.1, (6, 3))
    feet[0] = body.position  # a foot at the body's origin: zeros
    d = np.array([math.cos(h), math.sin(h), dz])
    d = d / math.sqrt(d.dot(d))
    steps = np.arange(0.0, 0.3 + 0.002, 0.002)
    fb, along, out = np.empty((6, 3)), np.empty(3), np.empty(6)
    _travels(
        feet, body.position, body.rotation, d, steps, 0.3, robot._kin.ik_arrays, fb, along, out
    )
    want_fb, want_along = body.points_to_body(feet), body.rotation.T @ d
    assert fb.tobytes() == want_fb.tobytes() and along.tobytes() == want_along.tobytes()
    np.testing.assert_array_equal(out, redundancy(robot, feet, body, d))


def test_choose_phase_falls_back_to_the_tripod(robot: Hexapod) -> None:
    feet = BODY.points_to_world(robot.neutral_feet_in_body())
    wave = GAITS["wave"][0]
    phase, _ = choose_phase(robot, [wave], [feet], BODY, threshold=0.01)
    assert phase == wave
    behind = feet.copy()
    behind[:, 0] -= 0.2  # supports at the back of their workspace: no room for the next swing
    phase, _ = choose_phase(robot, [wave], [behind], BODY, threshold=0.01)
    assert phase == GAITS["tripod"][0]
    with pytest.raises(InvalidInputError, match="1 candidate phases but 2 foot sets"):
        choose_phase(robot, [wave], [feet, feet], BODY)


@pytest.mark.parametrize("set_down", [0.0, 0.25])
def test_swing_path_clears_a_step_edge(set_down: float) -> None:
    t = Terrain.step(0.08, start=0.5)
    cfg = SwingConfig(clearance=0.03, samples=9, set_down=set_down)
    times, path = swing_path((0.45, 0.1, 0.012), (0.56, 0.1, 0.092), t, cfg)
    assert times[0] == 0.0 and times[-1] == pytest.approx(cfg.duration)
    np.testing.assert_allclose(path[0], (0.45, 0.1, 0.012))
    np.testing.assert_allclose(path[-1], (0.56, 0.1, 0.092))
    # densely along the polyline, the foot stays above the terrain
    for a, b in itertools.pairwise(path):
        for s in np.linspace(0, 1, 20):
            p = a + s * (b - a)
            assert p[2] >= t.height_at(p[0], p[1]) - 1e-9


def test_a_set_down_lowers_the_foot_straight_onto_its_foothold() -> None:
    t = Terrain.step(-0.08, start=0.5)  # a step down: the foot lands 30 mm past the edge
    a, b = (0.42, 0.1, 0.012), (0.53, 0.1, -0.068)
    _, plain = swing_path(a, b, t, SwingConfig(samples=9))
    _, down = swing_path(a, b, t, SwingConfig(samples=9, set_down=0.25))
    # plain: below the edge's top while still short of the foothold
    assert ((plain[:, 2] < 0.0) & (plain[:, 0] < b[0] - 0.004)).any()
    np.testing.assert_allclose(down[-3:, :2], np.broadcast_to(b[:2], (3, 2)), atol=1e-12)  # down
    assert np.all(np.diff(down[:, 0]) >= 0) and down[-3, 2] >= 0.03  # from above the edge's top
    assert not ((down[:, 2] < 0.0) & (down[:, 0] < b[0])).any()
    with pytest.raises(InvalidInputError, match="set_down"):
        SwingConfig(set_down=1.0)


def test_swing_paths_batch_every_foot_as_alone() -> None:
    terrains = (Terrain.step(0.08, start=0.5), Terrain.trench(0.1, start=0.5))
    batch = TerrainBatch(terrains)
    rng = np.random.default_rng(5)
    a = np.column_stack((rng.uniform(0.35, 0.5, 20), rng.uniform(-0.2, 0.2, 20), np.zeros(20)))
    b = a + np.column_stack((rng.uniform(0.0, 0.2, 20), rng.uniform(-0.05, 0.05, 20), np.zeros(20)))
    env = np.arange(20) % 2
    b[:, 2] = batch.height_at(env, b[:, 0], b[:, 1])
    cfg = SwingConfig(clearance=0.03, samples=7)
    times, paths = swing_paths(a, b, lambda x, y: batch.height_at(env[:, None], x, y), cfg)
    assert paths.shape == (20, 7, 3)
    for k in range(20):
        t1, p1 = swing_path(a[k], b[k], terrains[env[k]], cfg)
        np.testing.assert_array_equal(t1, times)
        np.testing.assert_allclose(p1, paths[k], atol=1e-12)


def _swing_by_numpy(a: Any, b: Any, heights: Any, cfg: SwingConfig) -> Any:
    """The swing's rule read in numpy: the cosine progress, the lift and set-down, and each
    interior sample the clearance above the highest terrain read densely either side of it."""
    n, per = max(cfg.samples, 5), 8
    s = np.linspace(0.0, 1.0, n)
    h = 0.5 - 0.5 * np.cos(np.pi * np.minimum(s / (1.0 - cfg.set_down), 1.0))
    d = b[:, None, :2] - a[:, None, :2]
    xy = a[:, None, :2] + h[None, :, None] * d
    az, bz = a[:, 2, None], b[:, 2, None]
    rise = np.clip(np.minimum(s, 1.0 - s) / 0.25, 0.0, 1.0)
    z = az + (bz - az) * s + rise * cfg.clearance
    if cfg.set_down > 0.0:
        across = (s >= 0.25) & (s <= 1.0 - cfg.set_down)
        z = np.where(across, np.maximum(z, az + cfg.clearance), z)
        k = int(np.searchsorted(s, 1.0 - cfg.set_down, side="right")) - 1
        z = np.where(s > s[k], bz + (z[:, k, None] - bz) * (1.0 - s) / (1.0 - s[k]), z)
    fine = np.append(
        (np.arange(per)[None, :] * ((h[1:] - h[:-1]) / per)[:, None]) + h[:-1, None], h[-1]
    )
    pts = a[:, None, :2] + fine[None, :, None] * d
    ground = np.nan_to_num(heights(pts[..., 0], pts[..., 1]), nan=-np.inf)
    seg = np.maximum.reduceat(ground[:, :-1], np.arange(0, per * (n - 1), per), axis=1)
    seg = np.maximum(seg, ground[:, per::per][:, : n - 1])
    z[:, 1:-1] = np.maximum(z[:, 1:-1], np.maximum(seg[:, :-1], seg[:, 1:]) + cfg.clearance)
    return np.concatenate((xy, z[..., None]), axis=-1)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([0.0, 0.25, 0.4]), st.integers(3, 12))
def test_compiled_swing_paths_are_the_rule_read_in_numpy(
    seed: int, set_down: float, samples: int
) -> None:
    terrains = (Terrain.step(0.08, start=0.3), Terrain.trench(0.1, start=0.2), Terrain.rough(0.04))
    batch = TerrainBatch(terrains)
    rng = np.random.default_rng(seed)
    M = 40
    env = rng.integers(len(terrains), size=M)
    a = np.column_stack(
        (rng.uniform(-1.2, 3.2, M), rng.uniform(-0.7, 0.7, M), rng.uniform(-0.1, 0.1, M))
    )
    b = a + rng.normal(0.0, 0.1, (M, 3))  # some reach off the maps: unknown ground there
    cfg = SwingConfig(clearance=0.03, samples=samples, set_down=set_down)
    heights = lambda x, y: batch.height_at(env[:, None], x, y)  # noqa: E731
    want = _swing_by_numpy(a, b, heights, cfg)
    for ground in (heights, (batch, env)):  # a callback, or the terrains read in the kernel
        times, paths = swing_paths(a, b, ground, cfg)
        np.testing.assert_array_equal(paths, want)
        np.testing.assert_array_equal(times, np.linspace(0.0, 1.0, max(samples, 5)) * cfg.duration)


def test_gait_action_validation() -> None:
    with pytest.raises(InvalidInputError, match=r"swing legs \[0, 2, 4\] have no foothold cell"):
        GaitAction(GAITS["tripod"][0])
    with pytest.raises(InvalidInputError, match="one entry per leg"):
        GaitAction(GAITS["tripod"][0], ((1, 1),))
    with pytest.raises(InvalidInputError, match=r"shape \(6, 3\)"):
        GaitAction.to(Phase.swinging(0), np.zeros((5, 3)))


@pytest.mark.parametrize("kind", ["flat", "slope", "trench", "step_up", "step_down"])
def test_free_gait_planner_crosses_each_terrain(robot: Hexapod, kind: str) -> None:
    from hexplan.rl.evaluate import run_planner
    from hexplan.sim.scenarios import sample_scenario

    sc = sample_scenario(
        kind, {"flat": 1, "slope": 2, "trench": 3, "step_up": 4, "step_down": 5}[kind]
    )
    run = run_planner("classical", robot, sc)
    assert run.success, run.reason
    assert run.min_margin > 0
    if kind == "slope":
        assert 0 < run.parameter <= math.radians(33)


def test_swing_paths_refuse_a_ground_of_the_wrong_shape() -> None:
    a, b = np.zeros((3, 3)), np.full((3, 3), 0.1)
    with pytest.raises(InvalidInputError, match=r"heights\(x, y\) gave shape \(3,\)"):
        swing_paths(a, b, lambda x, y: np.zeros(3))
    with pytest.raises(InvalidInputError, match="3 starts but 2 ends"):
        swing_paths(a, b[:2], lambda x, y: np.zeros_like(x))


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 2**31 - 1),
    st.floats(-math.pi, math.pi),
    st.sampled_from([1.0, 0.8, 0.3]),
    st.sampled_from(["zero", "nan", "any"]),
)
def test_free_gait_scores_are_the_numpy_pass_to_the_bit(
    robot: Hexapod, seed: int, heading: float, density: float, invalid: str
) -> None:
    """The classical planner's compiled scoring (every leg's cell scores, usable cells and
    progress) against its numpy reading, to the bit: grids over rough ground and steps (the
    roughness's second differences), cells without a candidate among them (their
    neighbours read rough; the cell itself zero, NaN or anything, as callers may give),
    any heading."""
    from hexplan.phase.free_gait import FreeGaitPlanner
    from hexplan.terrain.foothold import FootholdGrids

    rng = np.random.default_rng(seed)
    n = 10
    centers = rng.uniform(-0.3, 0.3, (6, 3))
    ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    M = np.empty((6, 3, n, n))
    M[:, 0] = centers[:, 0, None, None] + 0.012 * ii + rng.normal(0, 0.002, (6, n, n))
    M[:, 1] = centers[:, 1, None, None] + 0.012 * jj + rng.normal(0, 0.002, (6, n, n))
    M[:, 2] = rng.choice([0.0, 0.08], (6, 1, 1)) * (ii > rng.integers(0, n)) + rng.normal(
        0, 0.004, (6, n, n)
    )
    valid = rng.random((6, n, n)) < density
    fill = {"zero": 0.0, "nan": np.nan, "any": 5.0}[invalid]
    M = np.where(valid[:, None], M, fill)
    grids = FootholdGrids(M, valid, centers, heading, 0.12)
    feet = centers + rng.normal(0, 0.03, (6, 3))
    feet[0, :2] = M[0, :2, 3, 3]  # a foot on a candidate: its progress zero (which zero?)
    planner = FreeGaitPlanner(robot)
    got, want = planner._scores(grids, feet, heading), planner._scores_numpy(grids, feet, heading)
    np.testing.assert_array_equal(got.usable, want.usable, strict=True)
    for name in ("score", "progress"):
        a, b = getattr(got, name), getattr(want, name)
        same = ((a == b) & (np.signbit(a) == np.signbit(b))) | (np.isnan(a) & np.isnan(b))
        assert same.all(), (name, a[~same], b[~same])
    # each leg's best cell under progress caps, and with scores of NaN, ties and infinities
    from hexplan.phase.free_gait import _best_cell, _best_cell_numpy

    score = want.score.copy()
    score[1, rng.integers(0, n), rng.integers(0, n)] = np.nan
    score[5][want.usable[5]] = np.where(rng.random(int(want.usable[5].sum())) < 0.1, np.nan, 0.0)
    score[2] = np.round(score[2], 1)  # ties
    score[3, 0, 0], score[4] = np.inf, -np.inf
    for leg in range(6):
        for cap in (-np.inf, -0.01, 0.0, 0.02, 0.05, np.inf, np.nan):
            args = (want.usable[leg], want.progress[leg], score[leg], float(cap))
            assert _best_cell(*args) == _best_cell_numpy(*args), (leg, cap)
