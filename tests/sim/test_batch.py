"""The batched quasi-static simulator: each robot as the single-robot simulator, bad input."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexplan.errors import InvalidInputError
from hexplan.model import BodyPose, Hexapod
from hexplan.phase import GAITS, PHASES
from hexplan.phase.action import GaitAction
from hexplan.phase.swing import SwingConfig
from hexplan.sim import Outcome, QuasiStaticConfig, QuasiStaticSimulator
from hexplan.sim.batch import OUTCOMES, BatchQuasiStaticSimulator, BatchState, BatchStepResult
from hexplan.sim.scenarios import SCENARIO_KINDS, sample_scenario
from hexplan.terrain import Terrain


def _random_actions(
    sims: list[QuasiStaticSimulator], state: BatchState, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, list[GaitAction]]:
    """A random phase and random candidate footholds per robot (many fail, on purpose)."""
    N = len(sims)
    S = np.zeros((N, 6), dtype=bool)
    F = np.full((N, 6, 3), np.nan)
    actions = []
    for i, sim in enumerate(sims):
        g = sim.grids(state.robot_state(i), rng)
        phase = PHASES[int(rng.integers(len(PHASES)))]
        S[i] = phase.support
        feet = state.feet[i].copy()
        for leg in phase.swing_legs:
            ij = np.argwhere(g.valid[leg])
            a, b = ij[rng.integers(len(ij))]
            feet[leg] = g.M[leg, :, a, b] + (0.0, 0.0, sim.foot_radius)
            F[i, leg] = feet[leg]
        actions.append(GaitAction.to(phase, feet))
    return S, F, actions


@pytest.mark.parametrize("collision", ["segment", "none"])
def test_every_robot_steps_as_the_single_robot_simulator(robot: Hexapod, collision: str) -> None:
    cfg = QuasiStaticConfig(collision=collision, target_x=0.3)  # type: ignore[arg-type]
    terrains = [sample_scenario(SCENARIO_KINDS[i % 6], i).terrain for i in range(12)]
    batch = BatchQuasiStaticSimulator(robot, terrains, cfg)
    sims = [QuasiStaticSimulator(robot, t, cfg) for t in terrains]
    state = batch.reset(0.0)
    for i, sim in enumerate(sims):
        alone = sim.reset(0.0)
        np.testing.assert_allclose(state.feet[i], alone.feet, atol=1e-12)
        np.testing.assert_allclose(state.position[i], alone.body.position, atol=1e-12)
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(8):
        S, F, actions = _random_actions(sims, state, rng)
        res = batch.step(state, S, F)
        for i, sim in enumerate(sims):
            one = sim.step(state.robot_state(i), actions[i])
            got = OUTCOMES[res.outcome[i]]
            seen.add(got)
            if abs(one.margin) > 1e-9:  # a margin of exactly zero may round either way
                assert got is one.outcome, (i, res.reasons[i], one.reason)
                assert res.margin[i] == pytest.approx(one.margin, abs=1e-6)
                assert res.reasons[i] == one.reason
            if not one.outcome.failed and got is one.outcome:
                np.testing.assert_allclose(res.state.feet[i], one.state.feet, atol=1e-9)
                np.testing.assert_allclose(
                    res.state.position[i], one.state.body.position, atol=1e-6
                )
                assert res.progress[i] == pytest.approx(one.progress, abs=1e-6)
        assert np.all(res.progress[res.failed] == 0.0)
        np.testing.assert_array_equal(res.state.feet[res.failed], state.feet[res.failed])
        state = state.replace_rows(~res.failed, res.state)
    assert Outcome.OK in seen and Outcome.FELL in seen  # both sides exercised


def test_the_stance_reach_check_is_the_same_with_or_without_a_halfway_sample(
    robot: Hexapod,
) -> None:
    """The stance legs' reach at the step's start, middle and end reads the swing samples' IK
    where the samples hold t = 1/2 (9 samples), and has its own where they do not (10): the
    same steps are refused for the same stance legs."""
    terrains = [sample_scenario(SCENARIO_KINDS[i % 6], 40 + i).terrain for i in range(12)]
    sims = {
        n: BatchQuasiStaticSimulator(
            robot, terrains, QuasiStaticConfig(swing=SwingConfig(samples=n))
        )
        for n in (9, 10)
    }
    singles = [QuasiStaticSimulator(robot, t) for t in terrains]
    rng = np.random.default_rng(3)
    state = sims[9].reset(0.0)
    stance = 0
    for _ in range(30):  # random steps from stretched stances: many refused for stance reach
        S, F, _ = _random_actions(singles, state, rng)
        shifted = state.replace_rows(
            np.ones(len(state), dtype=bool),
            BatchState(
                state.position + rng.normal(0.0, 0.03, (len(state), 3)) * (1, 1, 0),
                state.rpy,
                state.feet,
                state.q,
                state.steps,
            ),
        )
        r9, r10 = (sims[n].step(shifted, S, F) for n in (9, 10))
        for i, why in enumerate(r9.reasons):
            if why.startswith("stance legs") or r10.reasons[i].startswith("stance legs"):
                stance += 1
                assert r10.reasons[i] == why and r9.outcome[i] == r10.outcome[i]
                assert np.isnan(r9.swing_paths[i]).all() and not r9.touching[i].any()
        state = state.replace_rows(~r9.failed, r9.state)
    assert stance > 0


def test_reached_and_invalid_footholds(robot: Hexapod) -> None:
    batch = BatchQuasiStaticSimulator(robot, [Terrain.flat()] * 3)
    s = batch.reset(0.0)
    phase = GAITS["tripod"][0]
    S = np.tile(np.array(phase.support), (3, 1))
    F = s.feet.copy()
    F[:, list(phase.swing_legs), 0] += 0.04
    F[1, phase.swing_legs[0]] = np.nan  # no foothold
    F[2, phase.swing_legs[0], 0] = 50.0  # off the map
    res = batch.step(s, S, F, target_x=np.array([0.01, 0.0, 0.0]))
    assert res.outcomes() == [Outcome.REACHED, Outcome.MOTION_ERROR, Outcome.MOTION_ERROR]
    assert "not finite" in res.reasons[1] and "off the terrain" in res.reasons[2]
    assert math.isinf(res.margin[1]) and res.margin[1] < 0
    assert res.state.steps.tolist() == [1, 0, 0]


def test_a_new_terrain_leaves_the_terrains_own_batch_alone(robot: Hexapod) -> None:
    flat, step = Terrain.flat(), Terrain.step(0.08, start=0.1)
    sim = QuasiStaticSimulator(robot, flat)  # runs on flat's own, shared batch
    sim.batch.replace_terrain(0, step)
    assert sim.batch.terrains is not flat.batch()
    assert flat.batch().terrains == (flat,)
    assert sim.batch.terrains.height_at(0, 0.2, 0.0) == pytest.approx(0.08)


def test_bad_input(robot: Hexapod) -> None:
    batch = BatchQuasiStaticSimulator(robot, [Terrain.flat()] * 2)
    s = batch.reset(0.0)
    with pytest.raises(InvalidInputError, match="three support"):
        batch.step(s, np.zeros((2, 6), dtype=bool), s.feet)
    with pytest.raises(InvalidInputError, match="off the terrain"):
        batch.reset(x=np.array([0.0, 99.0]))
    with pytest.raises(InvalidInputError, match="at least one"):
        BatchQuasiStaticSimulator(robot, [])
    one = s.robot_state(0)
    with pytest.raises(InvalidInputError, match=r"support \(6,\) and feet \(6, 3\)"):
        batch.step_one(one, [True] * 5, one.feet)
    with pytest.raises(InvalidInputError, match="three support"):
        batch.step_one(one, [False] * 6, one.feet)
    with pytest.raises(InvalidInputError, match="tolerate takes legs"):
        batch.step_one(one, [True] * 6, one.feet, tolerate="all")


def _body_over_by_numpy(
    feet: np.ndarray, yaw: np.ndarray, cfg: QuasiStaticConfig, r: float
) -> tuple[np.ndarray, np.ndarray]:
    """The body's pose over its feet read in numpy: the centroid, the least-squares plane's
    gradient (lstsq's least-norm plane where the feet lie on a line), turned into pitch and
    roll along and across the heading."""
    c = feet.mean(axis=1)
    dx, dy, z = feet[..., 0] - c[:, None, 0], feet[..., 1] - c[:, None, 1], feet[..., 2]
    sxx, sxy, syy = (dx * dx).sum(1), (dx * dy).sum(1), (dy * dy).sum(1)
    sxz, syz = (dx * z).sum(1), (dy * z).sum(1)
    det = sxx * syy - sxy * sxy
    ok = det > 1e-12 * np.maximum(sxx * syy, 1e-30)
    safe = np.where(ok, det, 1.0)
    gx = np.where(ok, (syy * sxz - sxy * syz) / safe, 0.0)
    gy = np.where(ok, (sxx * syz - sxy * sxz) / safe, 0.0)
    for i in np.flatnonzero(~ok):
        X = np.column_stack((np.ones(6), dx[i], dy[i]))
        coef, *_ = np.linalg.lstsq(X, z[i], rcond=None)
        gx[i], gy[i] = coef[1], coef[2]
    cy, sy = np.cos(yaw), np.sin(yaw)
    along, across = cy * gx + sy * gy, -sy * gx + cy * gy
    pitch = np.clip(-np.arctan(along), -cfg.max_pitch, cfg.max_pitch)
    roll = np.clip(np.arctan(across), -cfg.max_pitch, cfg.max_pitch)
    pos = c.copy()
    pos[:, 2] += cfg.body_height - r
    return pos, np.stack((roll, pitch, yaw), axis=1)


def test_the_body_over_its_feet_is_the_rule_read_in_numpy(robot: Hexapod) -> None:
    sim = BatchQuasiStaticSimulator(robot, [Terrain.flat()] * 4)
    rng = np.random.default_rng(3)
    feet = sim.reset().feet[[0]] + rng.normal(0.0, 0.04, (400, 6, 3))
    feet[:20, :, 1] = 0.3 * feet[:20, :, 0]  # every foot on a line: no plane through them
    feet[20:40] = feet[20:40, :1]  # all six in one place
    feet[40:60, :, 2] += np.tan(0.9) * feet[40:60, :, 0]  # steeper than max_pitch: clipped
    yaw = rng.uniform(-np.pi, np.pi, 400)
    pos, rpy = sim.body_over(feet, yaw)
    want_pos, want_rpy = _body_over_by_numpy(feet, yaw, sim.config, sim.foot_radius)
    np.testing.assert_array_equal(pos, want_pos)
    np.testing.assert_array_equal(rpy, want_rpy)
    assert np.abs(rpy[40:60, 1]).max() == sim.config.max_pitch


def test_the_sample_poses_are_the_rule_read_in_numpy() -> None:
    """The compiled pass over the step's samples gives numpy's poses, rotations and feet in
    the body frame (``(f − P) @ R``) to the bit."""
    from hexplan.model.geometry import rotations_from_rpy
    from hexplan.sim.batch import _sample_poses

    rng = np.random.default_rng(4)
    M, n = 50, 9
    A_pos, B_pos = rng.normal(0, 1, (M, 3)), rng.normal(0, 1, (M, 3))
    A_rpy, B_rpy = rng.normal(0, 0.5, (M, 3)), rng.normal(0, 0.5, (M, 3))
    ts = np.linspace(0.0, 1.0, n)
    feet, paths = rng.normal(0, 0.3, (M, 6, 3)), rng.normal(0, 0.3, (M, 6, n, 3))
    swing = rng.random((M, 6)) < 0.5
    feet[:10] = A_pos[:10, None]  # feet at the body's start: zeros in the product
    P = A_pos[:, None] + ts[:, None] * (B_pos - A_pos)[:, None]
    rp = A_rpy[:, None] + ts[:, None] * (B_rpy - A_rpy)[:, None]
    R = rotations_from_rpy(rp)
    feet_k = np.where(swing[:, None, :, None], np.swapaxes(paths, 1, 2), feet[:, None])
    want = (feet_k - P[:, :, None]) @ R
    got = [np.empty((M, n, 3)), np.empty((M, n, 3)), np.empty((M, n, 3, 3)), np.empty((M, n, 6, 3))]
    _sample_poses(A_pos, B_pos, A_rpy, B_rpy, ts, feet, paths, swing, *got)
    for a, b in zip(got, (P, rp, R, want), strict=True):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(np.signbit(a), np.signbit(b))  # zeros' signs too


def test_the_body_frame_and_the_underside_are_the_rule_read_in_numpy(robot: Hexapod) -> None:
    """The compiled feet-into-the-body pass and the underside's gap to the terrain give
    numpy's ``(f − p) @ R`` and ``points @ R.T + p`` over bilinear heights to the bit."""
    from hexplan.model.geometry import rotations_from_rpy
    from hexplan.sim.batch import _into_body, _underside_gaps

    terrains = [Terrain.step(0.08, start=0.1), Terrain.rough(0.05, seed=2)]
    sim = BatchQuasiStaticSimulator(robot, terrains)
    rng = np.random.default_rng(9)
    M = 200
    env = rng.integers(2, size=M)
    pos = np.column_stack(
        (rng.uniform(-1.5, 3.5, M), rng.uniform(-0.7, 0.7, M), rng.uniform(-0.05, 0.2, M))
    )
    rpy = rng.normal(0.0, 0.3, (M, 3))
    feet = pos[:, None] + rng.normal(0.0, 0.2, (M, 6, 3))
    feet[:10, 0] = pos[:10]  # zeros in the product
    R = rotations_from_rpy(rpy)
    got = np.empty((M, 6, 3))
    _into_body(feet, pos, rpy, got)
    want = (feet - pos[:, None]) @ R
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(np.signbit(got), np.signbit(want))
    under = sim._underside @ np.swapaxes(R, -1, -2) + pos[:, None]
    ground = sim.terrains.height_at(env[:, None], under[..., 0], under[..., 1])
    want_gap = np.where(np.isfinite(ground), under[..., 2] - ground, np.inf).min(axis=1)
    gap = np.empty(M)
    _underside_gaps(sim.terrains.arrays, env, pos, rpy, sim._underside, gap)
    np.testing.assert_array_equal(gap, want_gap)
    assert np.isinf(gap).any() and (gap < 0).any() and (gap > 0).any()  # off, into, above


def test_the_body_over_its_feet_needs_six_feet(robot: Hexapod) -> None:
    sim = BatchQuasiStaticSimulator(robot, [Terrain.flat()])
    with pytest.raises(InvalidInputError, match=r"body_over needs feet \(N, 6, 3\)"):
        sim.body_over(np.zeros((1, 5, 3)), np.zeros(1))


def test_some_robots_reset_as_in_the_whole_batch(robot: Hexapod) -> None:
    """reset(env=...) gives the chosen robots the states a whole-batch reset gives them, to
    the bit, at other places and headings too; put_rows puts them back in their rows."""
    rng = np.random.default_rng(3)
    u = np.arange(101)[:, None] * 0.01 + np.zeros((1, 61))
    terrains = [  # the ground at each start its own: level at other heights, or tilted
        Terrain(level + tilt * u, resolution=0.01, origin=(-0.5, -0.3))
        for level, tilt in ((0.0, 0.0), (0.02, 0.1), (-0.03, -0.05), (0.05, 0.0), (0.01, 0.2))
    ]
    sim = BatchQuasiStaticSimulator(robot, terrains)
    N = len(terrains)
    for x, yaw in ((0.0, 0.0), (rng.uniform(0.0, 0.05, N), rng.uniform(-0.3, 0.3, N))):
        whole = sim.reset(x, 0.0, yaw)
        idx = np.array([4, 1, 3])
        part = sim.reset(
            np.asarray(x)[idx] if np.ndim(x) else x, 0.0, np.asarray(yaw)[idx] if np.ndim(yaw) else yaw,
            env=idx,
        )  # fmt: skip
        for name in ("position", "rpy", "feet", "q", "steps"):
            np.testing.assert_array_equal(getattr(part, name), getattr(whole, name)[idx])
        mixed = whole.put_rows(idx, part)
        for name in ("position", "rpy", "feet", "q", "steps"):
            np.testing.assert_array_equal(getattr(mixed, name), getattr(whole, name))
    with pytest.raises(InvalidInputError, match="terrain indices"):
        sim.reset(0.0, env=[N])
    with pytest.raises(InvalidInputError, match="2 rows but 3 robots"):
        whole.put_rows(np.array([0, 1]), part)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """The same shape, dtype and bytes (NaNs and the signs of zeros included)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _same_results(got: BatchStepResult, want: BatchStepResult) -> None:
    """Every field of two batched steps' results the same to the bit, the reasons' text too."""
    for name in ("position", "rpy", "feet", "q", "steps"):
        assert _same(getattr(got.state, name), getattr(want.state, name)), name
    for name in ("outcome", "margin", "progress", "planned_position", "planned_rpy"):
        assert _same(getattr(got, name), getattr(want, name)), name
    assert _same(got.touching, want.touching) and _same(got.swing_paths, want.swing_paths)
    assert got.reasons == want.reasons


def test_steps_out_of_reach_are_the_numpy_steps(robot: Hexapod) -> None:
    """Stance feet set back from their places leave reach at the end of a step, halfway or
    from its start (two of them, by different amounts, so that the first pose where one
    fails names a different leg than the last), and random steps from feet moved about send
    swing feet beyond reach: the compiled pass answers those steps itself (the pose or sample
    that names the reason, every leg's status there), each as the numpy step does, every
    field and the reason's text."""
    cfg = QuasiStaticConfig(target_x=3.0)
    phase = GAITS["tripod"][0]
    a, b = phase.support_legs[1:]
    back = np.linspace(0.0, 0.16, 12)
    da, db = (g.ravel() for g in np.meshgrid(back, back, indexing="ij"))
    terrains = [sample_scenario(SCENARIO_KINDS[i % 6], 90 + i).terrain for i in range(12)]
    seen: list[tuple[int, int]] = []
    for case in ("set back", "random"):
        ground = [Terrain.flat()] * len(da) if case == "set back" else terrains
        batch, numpy_only = (BatchQuasiStaticSimulator(robot, ground, cfg) for _ in range(2))
        numpy_only._clear_config, numpy_only._clear_args = cfg, None  # the numpy step alone
        one_pass = batch._clear_pass

        def passes(*args: object, one_pass: Any = one_pass) -> object:
            out = one_pass(*args)
            seen.extend((int(k), int(t)) for k, t in zip(out.unreached, out.at, strict=True) if k)
            return out

        batch._clear_pass = passes  # type: ignore[method-assign]
        start = batch.reset(0.0)
        rng = np.random.default_rng(11)
        for _ in range(1 if case == "set back" else 12):
            feet = start.feet.copy()
            if case == "set back":
                S = np.tile(np.array(phase.support), (len(da), 1))
                F = feet.copy()
                F[:, list(phase.swing_legs), 0] += 0.12  # the body goes some 60 mm
                feet[:, a, 0] -= da
                feet[:, b, 0] -= db
            else:
                feet[..., :2] += rng.normal(0.0, 0.035, feet[..., :2].shape)
                singles = [QuasiStaticSimulator(robot, t, cfg) for t in terrains]
                S, F, _ = _random_actions(singles, BatchState(*_fields(start, feet)), rng)
            moved = BatchState(*_fields(start, feet))
            for tol in (None, "start"):
                got, want = (s.step(moved, S, F, tolerate=tol) for s in (batch, numpy_only))
                _same_results(got, want)
    n = len(BatchQuasiStaticSimulator(robot, [Terrain.flat()], cfg)._ts)
    stance = {t for k, t in seen if k == 1}
    assert stance == {0, n // 2, n - 1} and any(k == 2 for k, _ in seen), seen


def _fields(state: BatchState, feet: np.ndarray) -> tuple[np.ndarray, ...]:
    return state.position, state.rpy, feet, state.q, state.steps


def _single_steps_are_rows(
    singles: list[QuasiStaticSimulator],
    state: BatchState,
    actions: list[GaitAction],
    tol: object,
    got: BatchStepResult,
    passed: np.ndarray,
    cfg: QuasiStaticConfig,
) -> None:
    """Each robot's step in its own simulator (which calls the compiled pass itself, for one
    robot) is the batch's row, every field to the bit, where the batch's pass carried it out
    or no posture optimizer ran (the optimizers' warm starts differ between the two: their
    steps agree in outcome and reason)."""
    for i, sim in enumerate(singles):
        held = tol if tol is None or isinstance(tol, str) else np.asarray(tol)[i]
        one = sim.step(state.robot_state(i), actions[i], tolerate=held)
        assert one.outcome is OUTCOMES[got.outcome[i]] and one.reason == got.reasons[i]
        if not (passed[i] or cfg.posture == "never"):
            continue
        assert _same(one.margin, got.margin[i]) and _same(one.progress, got.progress[i])
        assert _same(one.touching, got.touching[i])
        assert _same(one.swing_paths, got.swing_paths[i])
        row = got.state.robot_state(i)
        for name in ("feet", "q"):
            assert _same(getattr(one.state, name), getattr(row, name)), name
        assert one.state.steps == row.steps
        planned = BodyPose(got.planned_position[i], got.planned_rpy[i])
        ends = (one.state.body, row.body, one.body_path[-1], planned)
        for a in ends[1:] if not one.outcome.failed else ():
            for name in ("position", "rpy", "rotation"):
                assert _same(getattr(ends[0], name), getattr(a, name)), name
        assert _same(one.body_path[0].position, state.position[i])


@pytest.mark.parametrize(
    "settings",
    [
        {},
        {"posture": "never", "max_pitch": 0.3},
        {"posture": "always"},
        {"collision": "none", "required_margin": 0.02},
        {"leg_clearance": 0.01, "swing": SwingConfig(clearance=0.05, set_down=0.0)},
    ],
)
def test_the_one_pass_step_is_the_numpy_step(robot: Hexapod, settings: dict) -> None:
    """``step`` runs the robots whose step passes every check without the posture optimizer,
    or fails for reach alone, in one compiled pass (:func:`_clear_steps`) and the rest in
    numpy: every field of the
    result is the numpy step's for every robot, to the bit, with no tolerance, the start's
    and given legs; and both paths are taken. (Two simulators, each with its own warm
    posture optimizer: the one pass leaves the same robots to it, in the same order.)"""
    cfg = QuasiStaticConfig(target_x=0.3, **settings)
    terrains = [sample_scenario(SCENARIO_KINDS[i % 6], 60 + i).terrain for i in range(12)]
    batch, numpy_only = (BatchQuasiStaticSimulator(robot, terrains, cfg) for _ in range(2))
    numpy_only._clear_config, numpy_only._clear_args = cfg, None  # the numpy step alone
    singles = [QuasiStaticSimulator(robot, t, cfg) for t in terrains]
    numpy_step = batch._step
    sent = [0]

    def spy(state: BatchState, *args: object, **kw: object) -> object:
        sent[0] += len(state)
        return numpy_step(state, *args, **kw)  # type: ignore[arg-type]

    batch._step = spy  # type: ignore[method-assign,assignment]
    one_pass = batch._clear_pass
    passed: list[np.ndarray] = []
    unreached = [0]

    def passes(*args: object) -> object:
        out = one_pass(*args)  # type: ignore[arg-type]
        passed.append(out.done | (out.unreached != 0))  # the rows the pass answered
        unreached[0] += int((out.unreached != 0).sum())
        return out

    batch._clear_pass = passes  # type: ignore[method-assign]
    rng = np.random.default_rng(7)
    steps = touched = 0
    for k in range(12):
        if k % 6 == 0:  # from the start, then where some legs touch a riser already
            state = batch.reset(0.0 if k == 0 else 0.75)
            touched += int(batch.contacts(state).sum())
        S, F, actions = _random_actions(singles, state, rng)
        for tol in (None, "start", rng.random((len(terrains), 6)) < 0.3):
            got = batch.step(state, S, F, tolerate=tol)
            want = numpy_only.step(state, S, F, tolerate=tol)
            _single_steps_are_rows(singles, state, actions, tol, got, passed[-1], cfg)
            steps += len(terrains)
            _same_results(got, want)
        state = state.replace_rows(~got.failed, got.state)
    assert 0 < sent[0] < steps if cfg.posture != "always" else sent[0] == steps
    # steps that fail for reach alone are answered by the pass too (every field as numpy's)
    assert unreached[0] > 0 if cfg.posture != "always" else unreached[0] == 0
    assert touched > 0 or cfg.collision == "none"


@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.floats(-4.0, 4.0), min_size=12, max_size=12),
    st.sampled_from([0.0, -0.0, math.pi, -math.pi / 2]),
)
def test_the_compiled_body_path_is_the_poses_own(v: list[float], angle: float) -> None:
    """A dry run's halfway and end poses from the compiled pass (:func:`_body_path_to`):
    positions, angles and rotations to the bit those of the poses made one by one."""
    from hexplan.sim.batch import _body_path, _body_path_to

    a = np.array(v[:6])
    a[5] = angle
    A = BodyPose(position=a[:3], rpy=a[3:])
    p, r = np.array(v[6:9]), np.array(v[9:])
    got = _body_path_to(A, p, r)
    want = _body_path(A, BodyPose(position=p, rpy=r))
    assert got[0] is A
    for g, w in zip(got[1:], want[1:], strict=True):
        for name in ("position", "rpy", "rotation"):
            assert getattr(g, name).tobytes() == getattr(w, name).tobytes(), name
            assert not getattr(g, name).flags.writeable
