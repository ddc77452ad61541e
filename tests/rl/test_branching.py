"""The DQN agent on MultiDiscrete actions: branching targets, masks, active branches, checkpoints."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

from hexplan.rl import DQNAgent, DQNConfig

SMALL = DQNConfig(
    buffer_size=4_000,
    batch_size=32,
    learning_starts=200,
    target_interval=100,
    hidden=(32, 32),
    exploration_fraction=0.5,
)


class PickBoth(gym.Env):  # type: ignore[type-arg]
    """Two decisions per step: a 'phase' in 0..2 and a 'cell' in 0..3. The observation names
    the right cell; the phase pays 0, 0.5 or 1 and phase 0 makes the cell irrelevant (as a
    stance leg's cell is). Cell 3 is always masked."""

    observation_space = gym.spaces.Box(0.0, 1.0, (4,), np.float32)
    action_space = gym.spaces.MultiDiscrete([3, 4])

    def reset(self, *, seed: int | None = None, options: Any = None):  # type: ignore[no-untyped-def]
        super().reset(seed=seed)
        self.t = 0
        self.right = int(self.np_random.integers(0, 3))
        return self._obs(), self._info()

    def _obs(self) -> np.ndarray:
        o = np.zeros(4, dtype=np.float32)
        o[self.right] = 1.0
        return o

    def _info(self) -> dict[str, Any]:
        return {"action_mask": np.array([True] * 3 + [True, True, True, False])}

    @staticmethod
    def active_branches(actions: np.ndarray) -> np.ndarray:
        a = np.asarray(actions).reshape(-1, 2)
        return np.stack((np.ones(len(a), bool), a[:, 0] != 0), axis=1)

    def step(self, action: Any):  # type: ignore[no-untyped-def]
        a = np.asarray(action)
        assert a.shape == (2,) and a[1] != 3, f"masked action {a}"
        reward = 0.5 * a[0] * (1.0 if a[1] == self.right else -1.0) if a[0] else 0.0
        self.t += 1
        self.right = int(self.np_random.integers(0, 3))
        return self._obs(), float(reward), False, self.t >= 10, self._info()


def test_branching_agent_learns_both_decisions() -> None:
    env = PickBoth()
    agent = DQNAgent(env, SMALL, seed=0)
    assert agent.branches == (3, 4)
    agent.learn(3_000)  # the env asserts that no masked action is ever taken
    _, info = env.reset(seed=1)
    for right in range(3):
        env.right = right
        a = agent.predict(env._obs(), info)
        assert isinstance(a, np.ndarray) and a.tolist() == [2, right]


def test_inactive_branches_get_no_gradient() -> None:
    env = PickBoth()
    agent = DQNAgent(env, DQNConfig(buffer_size=64, batch_size=16, learning_starts=1), seed=0)
    for _ in range(16):  # phase 0: the cell branch does not count
        agent.buffer.add(np.zeros(4), np.array([0, 1]), 1.0, np.zeros(4), True, np.ones(7, bool))
    agent._update()
    cell_weights = agent.q.branches[1].weight  # type: ignore[index]
    assert cell_weights.grad is not None and torch.count_nonzero(cell_weights.grad) == 0
    phase_weights = agent.q.branches[0].weight  # type: ignore[index]
    assert phase_weights.grad is not None and torch.count_nonzero(phase_weights.grad) > 0


def test_branching_checkpoint_reloads_to_the_same_actions(tmp_path: Path) -> None:
    env = PickBoth()
    agent = DQNAgent(env, SMALL, seed=3)
    agent.learn(400)
    agent.save(tmp_path / "ckpt")
    again = DQNAgent.load(tmp_path / "ckpt", PickBoth())
    _, info = env.reset(seed=0)
    for obs in np.random.default_rng(0).random((20, 4)).astype(np.float32):
        assert agent.predict(obs, info).tolist() == again.predict(obs, info).tolist()
    with pytest.raises(Exception, match="trained on obs"):
        DQNAgent.load(tmp_path / "ckpt", gym.make("CartPole-v1"))


def _branch_by_branch(
    outs: list[torch.Tensor], masks: list[torch.Tensor], table: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """joint_scores one branch at a time (its reading before the branches ran in one pass)."""
    V = outs[0].mean(dim=1, keepdim=True)
    A0 = (outs[0] - V).masked_fill(~masks[0], -torch.inf)
    rest = [(o - V).masked_fill(~m, -torch.inf) for o, m in zip(outs[1:], masks[1:], strict=True)]
    best = torch.stack([r.max(dim=1).values for r in rest], dim=1)
    cells = torch.stack([r.argmax(dim=1) for r in rest], dim=1)
    return A0 + torch.where(table[:, 1:][None], best[:, None, :], 0.0).sum(dim=-1), cells


@pytest.mark.parametrize("batch", [1, 3, 32])
@pytest.mark.parametrize("sizes", [(40, *([100] * 6)), (40, 100, 30, 100, 7, 100, 100)])
def test_joint_scores_in_one_pass_are_branch_by_branch(batch: int, sizes: tuple[int, ...]) -> None:
    """The legs' branches in one pass give the same scores and cells to the bit: ties (the
    first maximum wins), fully masked legs, NaN outputs; branches of other sizes take them
    one at a time."""
    from hexplan.rl.dqn import joint_scores

    gen = torch.Generator().manual_seed(batch)
    for trial in range(20):
        ties = trial % 2 == 0  # quantized outputs: many equal values
        outs = [torch.randn(batch, n, generator=gen) for n in sizes]
        if ties:
            outs = [torch.round(o * 2) / 2 for o in outs]
        if trial % 5 == 4:
            outs[2][0, 7] = float("nan")
        masks = [torch.rand(batch, o.shape[1], generator=gen) < 0.6 for o in outs]
        masks[3][0] = False  # a leg with no allowed cell
        table = torch.rand(40, 7, generator=gen) < 0.5
        got, want = joint_scores(outs, masks, table), _branch_by_branch(outs, masks, table)
        torch.testing.assert_close(got[0], want[0], rtol=0, atol=0, equal_nan=True)
        assert torch.equal(got[1], want[1])
