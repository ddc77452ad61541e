"""HexapodGaitEnv: gymnasium's checker, the observation layout, masks, rewards, endings."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

from hexplan.errors import InvalidInputError
from hexplan.phase import PHASES, GaitAction, static_stability_margin
from hexplan.phase.tripod import TripodPlanner
from hexplan.rl.env import (
    RISER_RADIUS,
    GaitEnvConfig,
    HexapodGaitEnv,
    ObservationLayout,
    RefusalMemory,
    action_masks,
    action_to_gait,
    gait_to_action,
    riser_cells,
)
from hexplan.sim.scenarios import Scenario, sample_scenario
from hexplan.terrain import Terrain


@pytest.fixture(scope="module")
def env() -> HexapodGaitEnv:
    return HexapodGaitEnv("flat", seed=0)


def test_passes_gymnasiums_checker_and_is_registered() -> None:
    check_env(HexapodGaitEnv("trench", seed=0), skip_render_check=True)
    made = gym.make("hexplan/HexapodGait-v0", terrain="step_up")
    assert isinstance(made.unwrapped, HexapodGaitEnv) and made.unwrapped.kind == "step_up"


def test_observation_is_the_papers_state(env: HexapodGaitEnv) -> None:
    obs, _ = env.reset(seed=3)
    lay = ObservationLayout()
    assert obs.shape == (lay.size,) == (1800 + 600 + 33,)
    assert env.grids is not None and env.state is not None
    body = env.state.body
    np.testing.assert_allclose(obs[:1800], env.grids.relative_to(body).ravel(), atol=1e-6)
    np.testing.assert_array_equal(obs[1800:2400], env.grids.valid.ravel())
    tau = obs[2400:]
    np.testing.assert_allclose(tau[6:24], body.points_to_body(env.state.feet).ravel(), atol=1e-6)
    assert not tau[24:30].any()  # no phase yet
    assert env.scenario is not None
    assert tau[30] == pytest.approx(env.scenario.target_x - body.position[0], abs=1e-5)


def test_same_seed_same_episode() -> None:
    a, b = HexapodGaitEnv("slope"), HexapodGaitEnv("slope")
    oa, _ = a.reset(seed=11)
    ob, _ = b.reset(seed=11)
    np.testing.assert_array_equal(oa, ob)
    assert a.scenario is not None and b.scenario is not None
    assert a.scenario.parameter == b.scenario.parameter


def test_action_round_trip_and_bad_actions() -> None:
    g = action_to_gait([0, 5, 99, 0, 42, 0, 7])
    assert g.phase is PHASES[0]
    for leg in range(6):
        assert (g.cells[leg] is None) == (not PHASES[0].swing[leg])
    np.testing.assert_array_equal(
        gait_to_action(action_to_gait(gait_to_action(g))), gait_to_action(g)
    )
    with pytest.raises(InvalidInputError, match="7 entries"):
        action_to_gait([0, 1])
    with pytest.raises(InvalidInputError, match="phase index 40"):
        action_to_gait([40, 0, 0, 0, 0, 0, 0])
    for bad in ([np.nan] * 7, [0.5, 0, 0, 0, 0, 0, 0], ["a"] * 7):
        with pytest.raises(InvalidInputError, match="7 integers"):
            action_to_gait(bad)
    assert action_to_gait(np.array([0.0, 5, 99, 0, 42, 0, 7])).cells == g.cells  # whole floats


def test_the_mask_allows_exactly_the_phases_that_hold_the_body(env: HexapodGaitEnv) -> None:
    _, info = env.reset(seed=5)
    assert env.state is not None and env.grids is not None
    # walk a few tripod steps so the stance is not symmetric any more
    tripod = TripodPlanner()
    for _ in range(3):
        act = tripod.plan(env.grids, env.state.feet, env.state.body)
        assert act is not None
        _, _, term, _, info = env.step(gait_to_action(act))
        assert not term
    mask = info["action_mask"]
    assert mask.shape == (40 + 600,) and mask.dtype == bool
    com, feet = env.state.body.position, env.state.feet
    for k, p in enumerate(PHASES):
        ok = static_stability_margin(com, feet, p.support) >= 0.0
        assert mask[k] == ok, p
    assert 0 < mask[:40].sum() < 40
    np.testing.assert_array_equal(mask[40:], env.grids.valid.ravel())


def test_a_tripod_step_on_flat_ground_earns_progress(env: HexapodGaitEnv) -> None:
    env.reset(seed=1)
    assert env.state is not None and env.grids is not None
    act = TripodPlanner().plan(env.grids, env.state.feet, env.state.body)
    assert act is not None
    x0 = env.state.body.position[0]
    _, r, term, trunc, info = env.step(gait_to_action(act))
    w = env.config.reward
    assert info["outcome"] == "ok" and not term and not trunc
    assert info["progress"] == pytest.approx(env.state.body.position[0] - x0)
    assert info["progress"] > 0.01
    bonus = w.margin_bonus * min(info["margin"], w.margin_cap) / w.margin_cap  # it moved
    assert r == pytest.approx(3 * w.reach_bonus + w.progress * info["progress"] + bonus)
    assert obs_phase(env) == act.phase.swing


def obs_phase(env: HexapodGaitEnv) -> tuple[bool, ...]:
    o = env._observe()
    return tuple(bool(v) for v in o[2424:2430])


def test_an_unreachable_foothold_is_refused_and_costs_the_penalty(env: HexapodGaitEnv) -> None:
    outcomes = set()
    for phase in (p for p in PHASES if len(p.swing_legs) == 1):
        for cell in ((0, 0), (9, 9), (0, 9), (9, 0)):
            env.reset(seed=2)
            before = env.state
            act = GaitAction(phase, tuple(cell if s else None for s in phase.swing))
            _, r, term, _, info = env.step(gait_to_action(act))
            outcomes.add(info["outcome"])
            if info["outcome"] == "out_of_reach":
                assert r == env.config.reward.reach_penalty and not term
                assert env.state is before  # nothing moved
                return
    raise AssertionError(f"no corner cell was out of reach: {outcomes}")


def test_reaching_the_target_ends_with_success() -> None:
    env = HexapodGaitEnv("flat", seed=0)
    env.reset(seed=0)
    tripod = TripodPlanner()
    term = trunc = False
    total = 0.0
    info: dict = {}
    while not (term or trunc):
        assert env.state is not None and env.grids is not None
        act = tripod.plan(env.grids, env.state.feet, env.state.body)
        assert act is not None
        _, r, term, trunc, info = env.step(gait_to_action(act))
        total += r
    assert term and info["outcome"] == "reached" and info["success"] is True
    assert info["min_margin"] > 0.0
    assert total > env.config.reward.success_bonus


def test_a_fall_ends_the_episode() -> None:
    env = HexapodGaitEnv("flat", seed=0)
    env.reset(seed=0)
    assert env.state is not None and env.grids is not None
    # swing legs 1, 3, 5 toward the rear corner: the body moves back over a thin support
    phase = next(p for p in PHASES if p.swing_legs == (0, 1, 5))
    act = GaitAction(phase, tuple((0, 0) if s else None for s in phase.swing))
    _, r, term, _, info = env.step(gait_to_action(act))
    assert info["outcome"] in ("fell", "out_of_reach", "collided")
    if info["outcome"] == "fell":
        assert term and r == env.config.reward.fall_penalty and info["success"] is False


def test_episode_budget_and_fixed_scenarios() -> None:
    sc = sample_scenario("step_up", 4)
    env = HexapodGaitEnv(sc, config=GaitEnvConfig(steps_per_metre=2.0))
    env.reset(seed=0)
    assert env.scenario is sc
    assert env.max_steps == math.ceil(2.0 * sc.target_x)
    trunc = False
    for _ in range(env.max_steps):
        assert env.state is not None and env.grids is not None
        act = TripodPlanner().plan(env.grids, env.state.feet, env.state.body)
        assert act is not None
        _, _, term, trunc, info = env.step(gait_to_action(act))
        if term:
            break
    assert trunc and info["success"] is False


def test_bad_setup() -> None:
    with pytest.raises(InvalidInputError, match="unknown terrain kind 'lava'"):
        HexapodGaitEnv("lava")
    with pytest.raises(InvalidInputError, match="before reset"):
        HexapodGaitEnv("flat").step(np.zeros(7, dtype=np.int64))
    env = HexapodGaitEnv("slope")
    with pytest.raises(InvalidInputError, match=r"unknown reset options \['kind'\]"):
        env.reset(seed=0, options={"kind": "flat"})  # silently a slope before
    obs, _ = env.reset(seed=0, options={})
    assert env.kind == "slope" and obs.shape == env.observation_space.shape


def test_standing_still_earns_no_margin_bonus(env: HexapodGaitEnv) -> None:
    env.reset(seed=1)
    stand = next(k for k, p in enumerate(PHASES) if not p.swing_legs)
    _, r, term, _, info = env.step(np.array([stand, 0, 0, 0, 0, 0, 0]))
    assert info["outcome"] == "ok" and not term
    assert abs(info["progress"]) < env.config.reward.margin_min_progress
    assert r == pytest.approx(env.config.reward.progress * info["progress"])


def test_refusal_memory_leaves_out_refused_cells_until_the_robot_moves() -> None:
    obs = np.zeros(10, dtype=np.float32)
    full = np.ones(640, dtype=bool)
    k = next(i for i, p in enumerate(PHASES) if len(p.swing_legs) == 3)
    action = np.array([k, 11, 22, 33, 44, 55, 66])
    swing_cells = [40 + 100 * leg + int(action[1 + leg]) for leg in PHASES[k].swing_legs]
    memory = RefusalMemory()
    assert memory.mask(obs, {"action_mask": full}).all()  # nothing chosen yet
    memory.chose(obs, action)
    m = memory.mask(obs, {"action_mask": full, "outcome": "out_of_reach"})
    assert not m[swing_cells].any() and m.sum() == 640 - 3  # the stance legs' cells stay
    memory.chose(obs, action)  # chosen again (say): the same cells, still out
    assert memory.mask(obs, {"action_mask": full, "outcome": "out_of_reach"}).sum() == 637
    # forgotten after a step taken, and after a refusal in another observation
    assert memory.mask(obs, {"action_mask": full, "outcome": "ok"}).all()
    memory.chose(obs, action)
    assert memory.mask(obs + 1, {"action_mask": full, "outcome": "out_of_reach"}).all()
    # and when the cells left out would leave no phase with a cell for every swing leg
    only = np.zeros(640, dtype=bool)
    only[k] = True
    only[swing_cells] = True
    memory.chose(obs, action)
    assert np.array_equal(memory.mask(obs, {"action_mask": only, "outcome": "out_of_reach"}), only)


def _observations_by_numpy(
    M: np.ndarray,
    valid: np.ndarray,
    position: np.ndarray,
    rpy: np.ndarray,
    feet: np.ndarray,
    last: np.ndarray,
    target: np.ndarray,
) -> np.ndarray:
    """The observation vector read in numpy: its parts in the module docstring's order."""
    from hexplan.model.geometry import rotations_from_rpy

    N = len(position)
    R = rotations_from_rpy(rpy)
    rel = (np.moveaxis(M, 2, -1) - position[:, None, None, None]) @ R[:, None, None]
    rel[~valid] = 0.0
    parts = [
        np.moveaxis(rel, -1, 2).reshape(N, -1),
        valid.reshape(N, -1).astype(float),
        position - feet.mean(axis=1),
        rpy,
        ((feet - position[:, None]) @ R).reshape(N, -1),
        last.astype(float),
        ((target - position)[:, None] @ R)[:, 0],
    ]
    out: np.ndarray = np.concatenate(parts, axis=1).astype(np.float32)
    return out


def test_compiled_observations_are_the_rule_read_in_numpy() -> None:
    from hexplan.rl.env import gait_observations

    rng = np.random.default_rng(6)
    N = 40
    M = rng.normal(0.0, 1.0, (N, 6, 3, 10, 10))
    valid = rng.random((N, 6, 10, 10)) < 0.8
    position, rpy = rng.normal(0.0, 1.0, (N, 3)), rng.normal(0.0, 0.4, (N, 3))
    feet = position[:, None] + rng.normal(0.0, 0.2, (N, 6, 3))
    feet[:5, 0] = position[:5]  # a foot at the body's origin: zeros in the product
    target = position.copy()
    target[:, 0] += rng.uniform(0.0, 2.0, N)
    target[:5] = position[:5]  # at the target
    last = rng.random((N, 6)) < 0.5
    got = gait_observations(M, valid, position, rpy, feet, last, target)
    want = _observations_by_numpy(M, valid, position, rpy, feet, last, target)
    assert got.dtype == np.float32 and got.shape == want.shape
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(np.signbit(got), np.signbit(want))  # zeros' signs too


def test_observations_refuse_parts_of_the_wrong_shape() -> None:
    from hexplan.rl.env import gait_observations

    M, valid = np.zeros((2, 6, 3, 10, 10)), np.zeros((2, 6, 10, 10), dtype=bool)
    p, feet, last = np.zeros((2, 3)), np.zeros((2, 6, 3)), np.zeros((2, 6), dtype=bool)
    with pytest.raises(InvalidInputError, match=r"feet has shape \(2, 5, 3\), not \(2, 6, 3\)"):
        gait_observations(M, valid, p, p, feet[:, :5], last, p)
    with pytest.raises(InvalidInputError, match="valid has shape"):
        gait_observations(M, valid[:1], p, p, feet, last, p)


def test_phases_whose_swing_legs_have_cells_for_every_set_of_legs() -> None:
    """The 64-entry lookup is the rule itself for each set of legs with a candidate: a phase
    qualifies when none of its swing legs lacks one (any batch shape)."""
    import itertools

    from hexplan.rl import env as gait_env

    has = np.array(list(itertools.product([False, True], repeat=6)))
    swing = np.array([p.swing for p in PHASES])
    want = np.array([[not (s & ~h).any() for s in swing] for h in has])
    np.testing.assert_array_equal(gait_env._swing_legs_have_cells(has), want)
    np.testing.assert_array_equal(gait_env._swing_legs_have_cells(has[5]), want[5])
    batch = has[np.random.default_rng(0).integers(0, 64, (3, 4))]
    assert gait_env._swing_legs_have_cells(batch).shape == (3, 4, 40)


def test_the_riser_rule_leaves_out_the_cells_at_a_risers_base() -> None:
    """With ``riser_radius`` the mask is the plain one less the cells whose candidate stands
    at a riser's base; the observation, the grids and the draws stay the plain env's."""
    sc = Scenario("step_up", Terrain.step(0.08, start=0.3), 0.08, 0.3, 1.0)
    plain = HexapodGaitEnv(sc)
    riser = HexapodGaitEnv(sc, config=GaitEnvConfig(riser_radius=RISER_RADIUS))
    obs0, info0 = plain.reset(seed=1)
    obs1, info1 = riser.reset(seed=1)
    np.testing.assert_array_equal(obs0, obs1)
    assert riser.grids is not None and riser.state is not None and riser.sim is not None
    blocked = riser_cells(
        riser.sim.terrain.batch(),
        0,
        riser.grids.M[None],
        riser.grids.valid[None],
    )[0].reshape(6, -1)
    assert blocked.any()  # the front legs' grids reach the riser's base
    m0, m1 = info0["action_mask"], info1["action_mask"]
    np.testing.assert_array_equal(m0[:40], m1[:40])  # the phases: unchanged
    c0, c1 = m0[40:].reshape(6, -1), m1[40:].reshape(6, -1)
    np.testing.assert_array_equal(c1, c0 & ~blocked)
    # the same step in both: the same state and grids after it
    act = TripodPlanner().plan(riser.grids, riser.state.feet, riser.state.body)
    assert act is not None
    o0, *_ = plain.step(gait_to_action(act))
    o1, *_ = riser.step(gait_to_action(act))
    np.testing.assert_array_equal(o0, o1)


def test_a_leg_whose_every_cell_is_blocked_keeps_them() -> None:
    rng = np.random.default_rng(0)
    valid = rng.random((2, 6, 10, 10)) < 0.7
    feet = np.tile(np.array([[0.3, -0.2, 0], [0, -0.3, 0], [-0.3, -0.2, 0],
                             [-0.3, 0.2, 0], [0, 0.3, 0], [0.3, 0.2, 0]]), (2, 1, 1))  # fmt: skip
    com = np.zeros((2, 3))
    blocked = np.zeros_like(valid)
    blocked[0, 1] = True  # every cell of leg 1 of state 0
    blocked[1, 2, :5] = True  # half of leg 2's of state 1
    plain = action_masks(valid, feet, com)
    m = action_masks(valid, feet, com, 0.0, blocked)
    np.testing.assert_array_equal(m[:, :40], plain[:, :40])
    cells, v = m[:, 40:].reshape(2, 6, -1), valid.reshape(2, 6, -1)
    np.testing.assert_array_equal(cells[0, 1], v[0, 1])
    np.testing.assert_array_equal(cells[1, 2], v[1, 2] & ~blocked[1, 2].ravel())
    np.testing.assert_array_equal(cells[0, [0, 2, 3, 4, 5]], v[0, [0, 2, 3, 4, 5]])
    with pytest.raises(InvalidInputError, match="blocked"):
        action_masks(valid, feet, com, 0.0, blocked[:, :3])
    for bad in (-0.01, math.nan, math.inf):
        with pytest.raises(InvalidInputError, match="riser_radius"):
            GaitEnvConfig(riser_radius=bad)
    with pytest.raises(InvalidInputError, match="riser_height"):
        GaitEnvConfig(riser_height=-1.0)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 5),
    density=st.sampled_from([0.0, 0.02, 0.3, 1.0]),
    blocked_share=st.sampled_from([None, 0.0, 0.5, 1.0]),
    required=st.sampled_from([-1.0, 0.0, 0.02, 0.5]),
)
def test_the_compiled_masks_are_the_numpy_rules(
    seed: int, n: int, density: float, blocked_share: float | None, required: float
) -> None:
    """action_masks' compiled rules against their numpy reading over batches: legs without
    a candidate, cells blocked (some, none, all of a leg's), states where no phase holds the
    body (a margin asked for that none keeps) and where every phase does."""
    from hexplan.rl.env import _action_masks_numpy

    rng = np.random.default_rng(seed)
    valid = rng.random((n, 6, 10, 10)) < density
    valid[:, rng.integers(0, 6)] = False if density < 1.0 else valid[:, 0]
    feet = rng.normal(0, 0.15, (n, 6, 3))
    com = rng.normal(0, 0.05, (n, 3))
    blocked = None if blocked_share is None else rng.random(valid.shape) < blocked_share
    got = action_masks(valid, feet, com, required, blocked)
    want = _action_masks_numpy(valid, feet, com, required, blocked)
    assert got.dtype == want.dtype and got.shape == want.shape
    np.testing.assert_array_equal(got, want)
