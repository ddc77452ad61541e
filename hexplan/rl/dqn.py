"""A general DQN agent: dueling network, replay, target network, double-DQN targets, masks.

Works with any gymnasium environment with a ``Discrete`` action space and a ``Box``
observation (flattened). When ``info["action_mask"]`` is present it is honoured when acting
and in the target's max over next actions. Runs are reproducible from the seed; checkpoints
(weights + config JSON) load back to the same greedy actions.
"""

from __future__ import annotations

import copy
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from hexplan.errors import InvalidInputError
from hexplan.rl.networks import DuelingQNetwork

__all__ = ["DQNAgent", "DQNConfig", "ReplayBuffer", "TrainingLog"]


@dataclass(frozen=True, slots=True)
class DQNConfig:
    """DQN settings (steps count environment steps).

    Attributes:
        learning_rate: Adam step size.
        buffer_size: Replay capacity [transitions].
        batch_size: Transitions per gradient step.
        gamma: Discount.
        learning_starts: Steps of random play before learning.
        train_freq: Steps between gradient phases; ``gradient_steps`` updates each.
        target_update: ``"hard"`` (copy every ``target_interval`` steps) or ``"polyak"`` (τ each update).
        target_interval, tau: See ``target_update``.
        exploration_initial, exploration_final, exploration_fraction: ε decays linearly from
            initial to final over this fraction of the run.
        double: Double-DQN targets (the online network picks, the target network values).
        huber_delta: Huber loss threshold (the paper's text; its eq. 9 prints a squared error).
        max_grad_norm: Gradient clipping.
        hidden: Widths of the dueling network's trunk.
    """

    learning_rate: float = 1e-3
    buffer_size: int = 50_000
    batch_size: int = 64
    gamma: float = 0.99
    learning_starts: int = 1_000
    train_freq: int = 1
    gradient_steps: int = 1
    target_update: Literal["hard", "polyak"] = "hard"
    target_interval: int = 500
    tau: float = 0.005
    exploration_initial: float = 1.0
    exploration_final: float = 0.05
    exploration_fraction: float = 0.2
    double: bool = True
    huber_delta: float = 1.0
    max_grad_norm: float = 10.0
    hidden: tuple[int, ...] = (128, 128)

    def __post_init__(self) -> None:
        if self.target_update not in ("hard", "polyak"):
            raise InvalidInputError(
                f"DQNConfig.target_update must be 'hard' or 'polyak', got {self.target_update!r}"
            )
        if not 0 < self.gamma <= 1:
            raise InvalidInputError(f"DQNConfig.gamma must be in (0, 1], got {self.gamma}")
        if self.batch_size < 1 or self.buffer_size < self.batch_size:
            raise InvalidInputError("DQNConfig needs buffer_size >= batch_size >= 1")


class ReplayBuffer:
    """A ring buffer of transitions, with the next state's action mask."""

    def __init__(
        self, capacity: int, obs_dim: int, n_actions: int, rng: np.random.Generator
    ) -> None:
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.action = np.zeros(capacity, dtype=np.int64)
        self.reward = np.zeros(capacity, dtype=np.float32)
        self.done = np.zeros(capacity, dtype=np.float32)
        self.next_mask = np.ones((capacity, n_actions), dtype=bool)
        self.capacity, self.size, self._i = capacity, 0, 0
        self.rng = rng

    def add(
        self, obs: Any, action: int, reward: float, next_obs: Any, done: bool, next_mask: Any
    ) -> None:
        i = self._i
        self.obs[i], self.action[i], self.reward[i] = obs, action, reward
        self.next_obs[i], self.done[i], self.next_mask[i] = next_obs, float(done), next_mask
        self._i = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, n: int) -> tuple[NDArray[Any], ...]:
        idx = self.rng.integers(0, self.size, size=n)
        return (
            self.obs[idx],
            self.action[idx],
            self.reward[idx],
            self.next_obs[idx],
            self.done[idx],
            self.next_mask[idx],
        )


@dataclass
class TrainingLog:
    """Per finished episode: return, length, and the step it ended at; plus the wall time."""

    returns: list[float] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)
    end_steps: list[int] = field(default_factory=list)
    infos: list[dict[str, Any]] = field(default_factory=list)
    wall_time: float = 0.0


def _mask_of(info: dict[str, Any] | None, n: int) -> NDArray[np.bool_]:
    if info is None or "action_mask" not in info:
        return np.ones(n, dtype=bool)
    m = np.asarray(info["action_mask"], dtype=bool)
    if m.shape != (n,):
        raise InvalidInputError(f'info["action_mask"] must have shape ({n},), got {m.shape}')
    if not m.any():
        raise InvalidInputError('info["action_mask"] allows no action')
    return m


class DQNAgent:
    """Dueling DQN on a gymnasium environment with a discrete action space."""

    def __init__(
        self,
        env: Any,
        config: DQNConfig | None = None,
        *,
        seed: int = 0,
        network: nn.Module | None = None,
    ) -> None:
        import gymnasium as gym

        if not isinstance(env.action_space, gym.spaces.Discrete):
            raise InvalidInputError(
                f"DQNAgent needs a Discrete action space, got {env.action_space}"
            )
        if not isinstance(env.observation_space, gym.spaces.Box):
            raise InvalidInputError(
                f"DQNAgent needs a Box observation space, got {env.observation_space}"
            )
        self.env = env
        self.config = config or DQNConfig()
        self.seed = int(seed)
        self.obs_dim = int(np.prod(env.observation_space.shape))
        self.n_actions = int(env.action_space.n)
        torch.manual_seed(self.seed)
        self.rng = np.random.default_rng(self.seed)
        self.q = network or DuelingQNetwork(self.obs_dim, self.n_actions, self.config.hidden)
        self.q_target = copy.deepcopy(self.q)
        self.q_target.requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.q.parameters(), lr=self.config.learning_rate)
        self.buffer = ReplayBuffer(self.config.buffer_size, self.obs_dim, self.n_actions, self.rng)
        self.steps = 0
        self.updates = 0

    # ------------------------------------------------------------------ acting
    def _q_values(self, obs: Any) -> NDArray[np.float64]:
        with torch.no_grad():
            x = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(1, -1))
            values: NDArray[np.float64] = self.q(x)[0].numpy().astype(np.float64)
            return values

    def predict(self, obs: Any, info: dict[str, Any] | None = None) -> int:
        """The greedy action, among those ``info["action_mask"]`` allows."""
        q = self._q_values(obs)
        mask = _mask_of(info, self.n_actions)
        return int(np.argmax(np.where(mask, q, -np.inf)))

    def act(self, obs: Any, info: dict[str, Any] | None, epsilon: float) -> int:
        """ε-greedy among the allowed actions."""
        mask = _mask_of(info, self.n_actions)
        if self.rng.random() < epsilon:
            return int(self.rng.choice(np.flatnonzero(mask)))
        return self.predict(obs, info)

    def epsilon(self, step: int, total: int) -> float:
        c = self.config
        frac = min(step / max(c.exploration_fraction * total, 1.0), 1.0)
        return c.exploration_initial + frac * (c.exploration_final - c.exploration_initial)

    # ------------------------------------------------------------------ learning
    def _update(self) -> float:
        c = self.config
        obs, act, rew, nxt, done, nmask = self.buffer.sample(c.batch_size)
        o, a = torch.as_tensor(obs), torch.as_tensor(act)
        r, n, d = torch.as_tensor(rew), torch.as_tensor(nxt), torch.as_tensor(done)
        m = torch.as_tensor(nmask)
        q = self.q(o).gather(1, a[:, None])[:, 0]
        with torch.no_grad():
            q_next_target = self.q_target(n).masked_fill(~m, -torch.inf)
            if c.double:  # the online network picks, the target network values
                pick = self.q(n).masked_fill(~m, -torch.inf).argmax(dim=1, keepdim=True)
                v_next = q_next_target.gather(1, pick)[:, 0]
            else:
                v_next = q_next_target.max(dim=1).values
            y = r + c.gamma * (1.0 - d) * v_next
        loss = nn.functional.huber_loss(q, y, delta=c.huber_delta)
        self.optimizer.zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]
        nn.utils.clip_grad_norm_(self.q.parameters(), c.max_grad_norm)
        self.optimizer.step()
        self.updates += 1
        if c.target_update == "polyak":
            with torch.no_grad():
                for p, tp in zip(self.q.parameters(), self.q_target.parameters(), strict=True):
                    tp.mul_(1 - c.tau).add_(p, alpha=c.tau)
        return float(loss.detach())

    def learn(
        self,
        total_steps: int,
        *,
        callback: Callable[[int, TrainingLog], bool | None] | None = None,
        progress: bool = False,
    ) -> TrainingLog:
        """Train for ``total_steps`` environment steps. ``callback(step, log)`` runs after each
        episode; returning True stops early. ``progress`` prints a line per 10 % to stderr."""
        import sys

        c = self.config
        log = TrainingLog()
        t0 = time.time()
        obs, info = self.env.reset(seed=self.seed)
        self.env.action_space.seed(self.seed)
        ep_return, ep_len = 0.0, 0
        for t in range(total_steps):
            eps = self.epsilon(t, total_steps) if self.steps >= c.learning_starts else 1.0
            action = self.act(obs, info, eps)
            nxt, reward, terminated, truncated, next_info = self.env.step(action)
            self.buffer.add(
                np.ravel(obs),
                action,
                float(reward),
                np.ravel(nxt),
                bool(terminated),
                _mask_of(next_info, self.n_actions),
            )
            self.steps += 1
            ep_return += float(reward)
            ep_len += 1
            obs, info = nxt, next_info
            if self.steps >= c.learning_starts and self.steps % c.train_freq == 0:
                for _ in range(c.gradient_steps):
                    self._update()
            if c.target_update == "hard" and self.steps % c.target_interval == 0:
                self.q_target.load_state_dict(self.q.state_dict())
            if terminated or truncated:
                log.returns.append(ep_return)
                log.lengths.append(ep_len)
                log.end_steps.append(self.steps)
                log.infos.append(dict(next_info))
                ep_return, ep_len = 0.0, 0
                obs, info = self.env.reset()
                if callback is not None and callback(self.steps, log):
                    break
            if progress and (t + 1) % max(total_steps // 10, 1) == 0:
                recent = np.mean(log.returns[-20:]) if log.returns else float("nan")
                print(
                    f"[dqn] {t + 1}/{total_steps} steps, episodes {len(log.returns)}, "
                    f"mean return (last 20) {recent:.1f}",
                    file=sys.stderr,
                    flush=True,
                )
        log.wall_time = time.time() - t0
        return log

    def evaluate(self, env: Any, episodes: int = 20, seed: int = 10_000) -> list[float]:
        """Greedy returns on ``episodes`` episodes seeded from ``seed``."""
        out = []
        for k in range(episodes):
            obs, info = env.reset(seed=seed + k)
            total, done = 0.0, False
            while not done:
                obs, r, term, trunc, info = env.step(self.predict(obs, info))
                total += float(r)
                done = term or trunc
            out.append(total)
        return out

    # ------------------------------------------------------------------ checkpoints
    def save(self, path: str | Path) -> None:
        """``path/weights.pt`` and ``path/config.json``."""
        p = Path(path)
        p.mkdir(parents=True, exist_ok=True)
        torch.save(self.q.state_dict(), p / "weights.pt")
        meta = {
            "config": asdict(self.config),
            "obs_dim": self.obs_dim,
            "n_actions": self.n_actions,
            "seed": self.seed,
            "steps": self.steps,
        }
        (p / "config.json").write_text(json.dumps(meta, indent=2))

    @classmethod
    def load(cls, path: str | Path, env: Any) -> DQNAgent:
        """An agent with the saved config and weights on ``env`` (same spaces)."""
        p = Path(path)
        if not (p / "weights.pt").is_file() or not (p / "config.json").is_file():
            raise InvalidInputError(
                f"{str(p)!r} is not a DQN checkpoint (weights.pt + config.json)"
            )
        meta = json.loads((p / "config.json").read_text())
        cfg = dict(meta["config"])
        cfg["hidden"] = tuple(cfg["hidden"])
        agent = cls(env, DQNConfig(**cfg), seed=int(meta["seed"]))
        if (agent.obs_dim, agent.n_actions) != (meta["obs_dim"], meta["n_actions"]):
            raise InvalidInputError(
                f"checkpoint was trained on obs {meta['obs_dim']} / {meta['n_actions']} actions, "
                f"this env has {agent.obs_dim} / {agent.n_actions}"
            )
        agent.q.load_state_dict(torch.load(p / "weights.pt", weights_only=True))
        agent.q_target.load_state_dict(agent.q.state_dict())
        agent.steps = int(meta.get("steps", 0))
        return agent
