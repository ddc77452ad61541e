"""HexapodGaitVectorEnv: shapes, rewards against outcomes, same-step autoreset, seeding."""

from __future__ import annotations

import numpy as np
import pytest

from hexplan.errors import InvalidInputError
from hexplan.model import Hexapod
from hexplan.rl.env import (
    RISER_RADIUS,
    GaitEnvConfig,
    RewardConfig,
    action_mask,
    gait_observation,
    riser_cells,
)
from hexplan.rl.vector import HexapodGaitVectorEnv
from hexplan.terrain.foothold import FootholdGrids


def _masked_random(mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    a = np.zeros((len(mask), 7), dtype=np.int64)
    for i, m in enumerate(mask):
        a[i, 0] = rng.choice(np.flatnonzero(m[:40]))
        for leg in range(6):
            a[i, 1 + leg] = rng.choice(np.flatnonzero(m[40 + 100 * leg : 140 + 100 * leg]))
    return a


def _grids_of(env: HexapodGaitVectorEnv, i: int) -> FootholdGrids:
    """Robot i's foothold grids as the single environment holds them."""
    assert env.state is not None
    body = env.state.body(i)
    return FootholdGrids(
        env._M[i], env._valid[i], env.grid_builder.centers(body), float(body.rpy[2]),
        env.grid_builder.side,
    )  # fmt: skip


@pytest.fixture(scope="module")
def env(robot: Hexapod) -> HexapodGaitVectorEnv:
    return HexapodGaitVectorEnv(6, "step_up", seed=3, robot=robot)


def test_spaces_and_single_state_agreement(env: HexapodGaitVectorEnv) -> None:
    obs, info = env.reset(seed=3)
    assert obs.shape == (6, 2433) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    assert info["action_mask"].shape == (6, 640)
    assert env.state is not None
    for i in range(6):  # the batched observation and mask are the single functions'
        body = env.state.body(i)
        grids = _grids_of(env, i)
        target = np.array([env.scenarios[i].target_x, body.position[1], body.position[2]])
        single = np.clip(gait_observation(grids, body, env.state.feet[i], None, target), -10, 10)
        np.testing.assert_allclose(obs[i], single, atol=1e-6)
        np.testing.assert_array_equal(
            info["action_mask"][i],
            action_mask(grids, env.state.feet[i], body, env.config.sim.required_margin),
        )


def test_the_riser_rule_is_the_single_environments(robot: Hexapod) -> None:
    venv = HexapodGaitVectorEnv(
        6, "step_up", seed=3, config=GaitEnvConfig(riser_radius=RISER_RADIUS), robot=robot
    )
    rng = np.random.default_rng(0)
    _, info = venv.reset(seed=3)
    blocked_any = False
    for _ in range(12):  # walk on toward the risers
        assert venv.state is not None and venv._sim is not None
        for i in range(6):
            body = venv.state.body(i)
            grids = _grids_of(venv, i)
            blocked = riser_cells(
                venv.scenarios[i].terrain.batch(), 0, grids.M[None], grids.valid[None],
            )[0]  # fmt: skip
            blocked_any |= bool(blocked.any())
            np.testing.assert_array_equal(
                info["action_mask"][i],
                action_mask(
                    grids, venv.state.feet[i], body, venv.config.sim.required_margin, blocked
                ),
            )
        _, _, _, _, info = venv.step(_masked_random(info["action_mask"], rng))
    assert blocked_any


def test_rewards_follow_outcomes_and_episodes_restart(robot: Hexapod) -> None:
    w = RewardConfig()
    env = HexapodGaitVectorEnv(6, "step_up", config=GaitEnvConfig(steps_per_metre=8), robot=robot)
    obs, info = env.reset(seed=4)
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(40):
        steps_before = info["steps"].copy()
        obs, reward, term, trunc, info = env.step(_masked_random(info["action_mask"], rng))
        out = info["outcome"]
        for i in range(6):
            if out[i] == "fell":
                assert reward[i] == pytest.approx(w.fall_penalty)
            elif out[i] == "out_of_reach":
                assert reward[i] == pytest.approx(w.reach_penalty) and not term[i]
            elif out[i] == "ok":
                assert reward[i] >= 0.0 or info["progress"][i] < 0.0
        done = term | trunc
        assert np.all(info["_final_obs"] == done)
        ended += int(done.sum())
        # a finished sub-environment starts over in the same step
        assert np.all(info["steps"][done] == 0)
        assert np.all(info["steps"][~done] == steps_before[~done] + 1)
        if done.any():
            assert info["final_obs"].shape == obs.shape
    assert ended > 0


def test_seeded_runs_repeat(robot: Hexapod) -> None:
    runs = []
    for _ in range(2):
        e = HexapodGaitVectorEnv(3, "trench", seed=11, robot=robot)
        obs, info = e.reset()
        rng = np.random.default_rng(1)
        trace = [obs]
        for _ in range(5):
            obs, r, *_, info = e.step(_masked_random(info["action_mask"], rng))
            trace += [obs, r]
        runs.append(trace)
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a, b)


def test_bad_input(robot: Hexapod) -> None:
    with pytest.raises(InvalidInputError, match="unknown terrain"):
        HexapodGaitVectorEnv(2, "moon", robot=robot)
    with pytest.raises(InvalidInputError, match="num_envs"):
        HexapodGaitVectorEnv(0, "flat", robot=robot)
    e = HexapodGaitVectorEnv(2, "flat", robot=robot)
    with pytest.raises(InvalidInputError, match="before reset"):
        e.step(np.zeros((2, 7), dtype=np.int64))
    e.reset(seed=0)
    with pytest.raises(InvalidInputError, match="phase"):
        e.step(np.full((2, 7), 40))
    with pytest.raises(InvalidInputError, match="cell"):
        e.step(np.array([[0, 100, 0, 0, 0, 0, 0]] * 2))
