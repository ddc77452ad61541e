"""The general DQN agent: masks, reproducibility, checkpoints, double-DQN targets, errors."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hexplan.errors import InvalidInputError
from hexplan.rl import DQNAgent, DQNConfig
from hexplan.rl.dqn import _uniform_choice

SMALL = DQNConfig(
    buffer_size=2_000, batch_size=32, learning_starts=100, target_interval=100, hidden=(32, 32)
)


class MaskedBandit(gym.Env):  # type: ignore[type-arg]
    """Five actions; action 4 pays most but is masked out on odd steps; 0 is always masked."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Discrete(5)

    def reset(self, *, seed: int | None = None, options: Any = None):  # type: ignore[no-untyped-def]
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), self._info()

    def _obs(self) -> np.ndarray:
        return np.array([self.t % 2, 1.0], dtype=np.float32)

    def _info(self) -> dict[str, Any]:
        mask = np.ones(5, dtype=bool)
        mask[0] = False
        mask[4] = self.t % 2 == 0
        return {"action_mask": mask}

    def step(self, action: int):  # type: ignore[no-untyped-def]
        assert self._info()["action_mask"][action], f"masked action {action} taken at t={self.t}"
        reward = {1: 0.1, 2: 0.2, 3: 0.5, 4: 1.0}[int(action)]
        self.t += 1
        return self._obs(), reward, False, self.t >= 20, self._info()


def test_masks_are_honoured_when_acting_and_learning() -> None:
    env = MaskedBandit()
    agent = DQNAgent(env, SMALL, seed=0)
    agent.learn(1_500)  # the env asserts that no masked action is ever taken
    obs, info = env.reset()
    assert agent.predict(obs, info) == 4  # even step: the best action is allowed
    env.t = 1
    assert agent.predict(env._obs(), env._info()) == 3  # odd step: best among the allowed
    with pytest.raises(InvalidInputError, match="allows no action"):
        agent.predict(obs, {"action_mask": np.zeros(5, dtype=bool)})


class Fixed(torch.nn.Module):
    """Q-values that do not depend on the state (and a parameter for the optimizer)."""

    def __init__(self, values: list[float]) -> None:
        super().__init__()
        self.values = torch.tensor(values)
        self.w = torch.nn.Parameter(torch.zeros(1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.values.expand(x.shape[0], -1) + 0.0 * self.w


@settings(max_examples=200, deadline=None)
@given(
    allowed=arrays(np.bool_, st.integers(1, 400)).filter(lambda m: bool(m.any())),
    seed=st.integers(0, 2**32 - 1),
)
def test_exploring_draws_are_rng_choices(allowed: np.ndarray, seed: int) -> None:
    """The ε-greedy random action draws what ``rng.choice`` of the allowed indices draws and
    leaves the generator where ``choice`` leaves it (the shipped policies' runs rest on it)."""
    a, b = np.random.default_rng(seed), np.random.default_rng(seed)
    for _ in range(3):
        assert _uniform_choice(a, allowed) == int(b.choice(np.flatnonzero(allowed)))
    assert a.random() == b.random()


@pytest.mark.parametrize("double", [False, True])
def test_the_target_max_skips_masked_next_actions(double: bool) -> None:
    env = MaskedBandit()
    agent = DQNAgent(
        env,
        DQNConfig(buffer_size=64, batch_size=8, learning_starts=1, hidden=(8,), double=double),
        seed=1,
    )
    big = 1e6  # masked actions look hugely valuable
    agent.q = Fixed([big, 0.0, 0.0, 0.0, big]) if not double else Fixed([big, 0.0, 0.0, 1.0, big])
    agent.q_target = Fixed([big, 1.0, 2.0, 3.0, big])
    agent.optimizer = torch.optim.SGD(agent.q.parameters(), lr=0.0)
    mask = np.array([False, True, True, True, False])
    for _ in range(8):
        agent.buffer.add(np.zeros(2), 1, 0.0, np.zeros(2), False, mask)  # Q(s, 1) = 0 online
    loss = agent._update()
    y = 0.99 * 3.0  # the best allowed next action is 3 (valued 3 by the target network)
    assert loss == pytest.approx(y - 0.5, rel=1e-6)  # Huber with δ = 1 of |0 − y| > 1


def test_same_seed_same_run_and_checkpoints_reload(tmp_path: Path) -> None:
    def run() -> DQNAgent:
        a = DQNAgent(gym.make("CartPole-v1"), SMALL, seed=7)
        a.learn(1_500)
        return a

    a, b = run(), run()
    for pa, pb in zip(a.q.parameters(), b.q.parameters(), strict=True):
        torch.testing.assert_close(pa, pb, rtol=0, atol=0)
    a.save(tmp_path / "ckpt")
    c = DQNAgent.load(tmp_path / "ckpt", gym.make("CartPole-v1"))
    rng = np.random.default_rng(0)
    for obs in rng.normal(size=(50, 4)).astype(np.float32):
        assert c.predict(obs) == a.predict(obs)
    assert c.config == a.config


def test_greedy_actions_through_the_trace_follow_learning_as_the_eager_network() -> None:
    """predict() takes its greedy action from a trace of the online network: after every
    stretch of learning (the optimizer's steps change the weights in place) the scores and
    the action are the eager network's, bit for bit, on a flat and on a branching net."""
    from hexplan.rl.dqn import _JointScores, greedy_actions
    from hexplan.rl.networks import aten_convolutions

    rng = np.random.default_rng(1)
    for env in (gym.make("CartPole-v1"), MaskedBandit()):
        agent = DQNAgent(env, SMALL, seed=3)
        eager = _JointScores(agent.q, agent.branches, agent.table)
        before = [p.detach().clone() for p in agent.q.parameters()]
        for stretch in range(3):
            if stretch:
                agent.learn(300)
            obs = rng.uniform(-1, 1, size=env.observation_space.shape).astype(np.float32)
            mask = np.ones(agent.n_actions, dtype=bool)
            mask[rng.integers(0, agent.n_actions)] = agent.n_actions == 2  # one masked out
            x, m = torch.as_tensor(obs[None]), torch.as_tensor(mask[None])
            with torch.inference_mode():
                with aten_convolutions():
                    want = eager(x, m)
                got = agent._scores(agent.q, x, m)
                outs = agent._forward(agent.q, x)
                act = greedy_actions(outs, list(torch.split(m, agent.branches, dim=1)), agent.table)
            for a, b in zip(want, got, strict=True):
                assert torch.equal(a, b)
            assert agent.predict(obs, {"action_mask": mask}) == int(act[0, 0])
        assert agent._scores.traced
        moved = [not torch.equal(a, b) for a, b in zip(before, agent.q.parameters(), strict=True)]
        assert any(moved)  # the weights did change between the checks


def test_bad_setups() -> None:
    with pytest.raises(InvalidInputError, match="needs a Discrete or MultiDiscrete action space"):
        DQNAgent(gym.make("Pendulum-v1"))
    with pytest.raises(InvalidInputError, match="target_update must be 'hard' or 'polyak'"):
        DQNConfig(target_update="soft")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="is not a DQN checkpoint"):
        DQNAgent.load("/nonexistent", gym.make("CartPole-v1"))


@pytest.mark.slow
def test_cartpole_reaches_475() -> None:
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from cartpole import train

    _, mean, _, _ = train(60_000, seed=0)
    assert mean >= 475
