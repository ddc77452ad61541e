"""A general DQN agent: dueling network, replay, target network, double-DQN targets, masks.

Works with any gymnasium environment with a ``Discrete`` action space and a ``Box``
observation (flattened). When ``info["action_mask"]`` is present it is honoured when acting
and in the target's max over next actions. Runs are reproducible from the seed; checkpoints
(weights + config JSON) load back to the same greedy actions.
"""

from __future__ import annotations

import collections
import contextlib
import copy
import json
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from hexplan._validation import check_numbers
from hexplan.errors import InvalidInputError
from hexplan.rl.networks import (
    BranchingDuelingQNetwork,
    DuelingQNetwork,
    GaitQNetwork,
    aten_convolutions,
    mlp,
)

__all__ = ["DQNAgent", "DQNConfig", "ReplayBuffer", "TrainingLog"]


@dataclass(frozen=True, slots=True)
class DQNConfig:
    """DQN settings (steps count environment steps).

    Attributes:
        learning_rate: Adam step size.
        buffer_size: Replay capacity [transitions].
        batch_size: Transitions per gradient step.
        gamma: Discount.
        n_step: Returns over this many steps before bootstrapping (1: plain DQN).
        learning_starts: Steps of random play before learning.
        train_freq: Steps between gradient phases; ``gradient_steps`` updates each.
        target_update: ``"hard"`` (copy every ``target_interval`` steps) or ``"polyak"`` (τ each update).
        target_interval, tau: See ``target_update``.
        exploration_initial, exploration_final, exploration_fraction: ε decays linearly from
            initial to final over this fraction of the run.
        double: Double-DQN targets (the online network picks, the target network values).
        huber_delta: Huber loss threshold (the paper's text; its eq. 9 prints a squared error).
        max_grad_norm: Gradient clipping.
        hidden: Widths of the dueling network's trunk (``network="mlp"``).
        network: ``"mlp"`` (the flat dueling network, or a branching one over an MLP for a
            MultiDiscrete space) or ``"gait"`` (:class:`~hexplan.rl.networks.GaitQNetwork`,
            for :class:`~hexplan.rl.env.HexapodGaitEnv`).
        width: Feature width of the ``"gait"`` network.
    """

    learning_rate: float = 1e-3
    buffer_size: int = 50_000
    batch_size: int = 64
    gamma: float = 0.99
    n_step: int = 1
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
    network: Literal["mlp", "gait"] = "mlp"
    width: int = 16

    def __post_init__(self) -> None:
        check_numbers(
            self,
            positive=("learning_rate", "huber_delta", "max_grad_norm"),
            counts=(
                "buffer_size",
                "batch_size",
                "n_step",
                "train_freq",
                "target_interval",
                "width",
            ),
            counts0=("learning_starts", "gradient_steps"),
        )
        for name in ("tau", "exploration_initial", "exploration_final", "exploration_fraction"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise InvalidInputError(
                    f"DQNConfig.{name} must be in [0, 1], got {getattr(self, name)}"
                )
        if self.target_update not in ("hard", "polyak"):
            raise InvalidInputError(
                f"DQNConfig.target_update must be 'hard' or 'polyak', got {self.target_update!r}"
            )
        if not 0 < self.gamma <= 1:
            raise InvalidInputError(f"DQNConfig.gamma must be in (0, 1], got {self.gamma}")
        if self.n_step < 1:
            raise InvalidInputError(f"DQNConfig.n_step must be >= 1, got {self.n_step}")
        if self.network not in ("mlp", "gait"):
            raise InvalidInputError(
                f"DQNConfig.network must be 'mlp' or 'gait', got {self.network!r}"
            )
        if self.batch_size < 1 or self.buffer_size < self.batch_size:
            raise InvalidInputError("DQNConfig needs buffer_size >= batch_size >= 1")


def branch_table(env: Any, branches: tuple[int, ...]) -> torch.Tensor:
    """(n₀, D) bool: for each choice of the first branch, which branches count. From the
    environment's ``active_branches(actions)`` when it has one, else all."""
    n0, D = branches[0], len(branches)
    fn = getattr(getattr(env, "unwrapped", env), "active_branches", None)
    if fn is None or D == 1:
        return torch.ones((n0, D), dtype=torch.bool)
    probe = np.zeros((n0, D), dtype=np.int64)
    probe[:, 0] = np.arange(n0)
    t = np.asarray(fn(probe), dtype=bool)
    if t.shape != (n0, D):
        raise InvalidInputError(f"active_branches returned shape {t.shape}, expected {(n0, D)}")
    t[:, 0] = True
    return torch.as_tensor(t)


def _uniform_choice(rng: np.random.Generator, allowed: NDArray[np.bool_]) -> int:
    """``rng.choice(np.flatnonzero(allowed))``: the same draw (``choice`` of an array takes
    ``integers(0, len)`` and indexes), without ``choice``'s checks, some 7 µs a call."""
    options = np.flatnonzero(allowed)
    return int(options[rng.integers(0, len(options))])


def joint_scores(
    outs: list[torch.Tensor], masks: list[torch.Tensor], table: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """For branch outputs ``Q_d = V + A_d`` (A_d centred), the joint advantage of the best
    action for every choice of the first branch, and each other branch's best allowed choice.

    Joint ``Q(s, a) = V + A_0(a_0) + Σ_{d active under a_0} A_d(a_d)``, so for a given a_0 the
    best a_d are independent: scores ``(B, n₀)``, best ``(B, D − 1)``.
    """
    V = outs[0].mean(dim=1, keepdim=True)
    A0 = (outs[0] - V).masked_fill(~masks[0], -torch.inf)
    if len(outs) == 1:
        return A0, torch.zeros((A0.shape[0], 0), dtype=torch.long)
    if len({o.shape[1] for o in outs[1:]}) == 1:  # branches of one size (the legs' cells)
        # in one pass: the same elementwise values and first maxima as branch by branch
        rest = (torch.stack(outs[1:], dim=1) - V[:, :, None]).masked_fill(
            ~torch.stack(masks[1:], dim=1), -torch.inf
        )
        best, cells = rest.max(dim=2)
    else:
        branches = [
            (o - V).masked_fill(~m, -torch.inf) for o, m in zip(outs[1:], masks[1:], strict=True)
        ]
        best = torch.stack([r.max(dim=1).values for r in branches], dim=1)
        cells = torch.stack([r.argmax(dim=1) for r in branches], dim=1)
    T = table[:, 1:]
    scores = A0 + torch.where(T[None], best[:, None, :], 0.0).sum(dim=-1)
    return scores, cells


def _as_recorded() -> contextlib.AbstractContextManager[Any]:
    """``torch.jit.optimized_execution(False)`` (a trace runs as recorded), or nothing where
    this torch has no such switch."""
    switch = getattr(torch.jit, "optimized_execution", None)
    return switch(False) if switch is not None else contextlib.nullcontext()


class _JointScores(nn.Module):
    """:func:`joint_scores` of a network's branches, for observations (B, size) and their
    whole masks (B, actions)."""

    def __init__(self, network: nn.Module, sizes: Sequence[int], table: torch.Tensor) -> None:
        super().__init__()
        self.network, self.sizes = network, [int(k) for k in sizes]
        self.register_buffer("table", table, persistent=False)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.network(x)
        outs = list(out) if isinstance(out, (list, tuple)) else [out]
        table: torch.Tensor = self.table  # type: ignore[assignment]
        return joint_scores(outs, list(torch.split(mask, self.sizes, dim=1)), table)


class TracedScores:
    """:func:`joint_scores` of a network on one observation at a time, through a trace.

    The first call traces the network and the scores (``torch.jit.trace``) and keeps the
    trace while it is called with the same network object (the trace shares its
    parameters: an optimizer's steps and loaded weights are seen). The trace runs the
    same torch operators on the same kernels as the module called from Python, so the
    same bits (the tests hold it to the eager module's on the shipped policies' walks), in
    about half the time on one observation: most of an eager forward there is the
    modules' and operators' Python dispatch. Where tracing fails (a torch without
    TorchScript), the module runs from Python.

    Call it inside ``torch.inference_mode()``; it runs the network's convolutions on
    ATen's path (:func:`~hexplan.rl.networks.aten_convolutions`), as the eager network
    does, because a trace records the convolutions, not that switch, and runs the trace as
    recorded (``torch.jit.optimized_execution(False)``: no graph rewrites). The trace costs
    some 30-80 ms, once per network object.

    Args:
        sizes: The branches' sizes (the mask's parts, in order).
        table: :func:`branch_table`'s (n₀, D) table.
    """

    def __init__(self, sizes: Sequence[int], table: torch.Tensor) -> None:
        self.sizes, self.table = [int(k) for k in sizes], table
        self._kept: tuple[nn.Module, Callable[..., Any]] | None = None

    @property
    def traced(self) -> bool:
        """Whether the kept scorer is a trace (False before the first call)."""
        return self._kept is not None and isinstance(self._kept[1], torch.jit.ScriptModule)

    def __call__(
        self, network: nn.Module, x: torch.Tensor, mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Scores (1, n₀) and best cells (1, D − 1) of one observation ``x`` (1, size) with
        its ``mask`` (1, actions), as :func:`joint_scores` of ``network(x)``."""
        # the graph runs as recorded: no profiling executor's rewrites (its specialization
        # also cost the second call some 10-25 ms), and the same kernels as the eager module
        with aten_convolutions(), _as_recorded():
            if self._kept is None or self._kept[0] is not network:
                module = _JointScores(network, self.sizes, self.table)
                scorer: Callable[..., Any]
                try:
                    with warnings.catch_warnings():
                        # its TracerWarnings: the trace holds for this network and one
                        # observation, which is all it is called on
                        warnings.simplefilter("ignore")
                        scorer = torch.jit.trace(  # type: ignore[no-untyped-call]
                            module, (x, mask), check_trace=False
                        )
                except Exception:  # no TorchScript in this torch build: the module itself
                    scorer = module
                self._kept = (network, scorer)
            scores, cells = self._kept[1](x, mask)
        return scores, cells


def greedy_actions(
    outs: list[torch.Tensor], masks: list[torch.Tensor], table: torch.Tensor
) -> torch.Tensor:
    """(B, D) the joint greedy actions (see :func:`joint_scores`)."""
    scores, cells = joint_scores(outs, masks, table)
    return torch.cat((scores.argmax(dim=1, keepdim=True), cells), dim=1)


def joint_q(outs: list[torch.Tensor], actions: torch.Tensor, table: torch.Tensor) -> torch.Tensor:
    """(B,) the joint Q-value of ``actions`` (B, D): ``V + A_0 + Σ_active A_d``."""
    q = outs[0].gather(1, actions[:, :1])[:, 0]  # V + A_0(a_0)
    if len(outs) == 1:
        return q
    V = outs[0].mean(dim=1)
    T = table[actions[:, 0]]
    for d, o in enumerate(outs[1:], start=1):
        q = q + torch.where(T[:, d], o.gather(1, actions[:, d : d + 1])[:, 0] - V, 0.0)
    return q


def build_network(name: str, env: Any, config: DQNConfig) -> nn.Module:
    """The Q-network ``config.network`` names, sized for ``env``'s spaces."""
    branches = _branches_of(env.action_space)
    obs_dim = int(np.prod(env.observation_space.shape))
    if name == "gait":
        layout = getattr(env.unwrapped, "layout", None)
        if layout is None:
            raise InvalidInputError('network="gait" needs a HexapodGaitEnv (its .layout)')
        return GaitQNetwork(layout.legs, layout.cells, layout.tau_size, branches[0], config.width)
    if len(branches) == 1 and not hasattr(env.action_space, "nvec"):
        return DuelingQNetwork(obs_dim, branches[0], config.hidden)
    encoder = mlp([obs_dim, *config.hidden], last_activation=True)
    return BranchingDuelingQNetwork(encoder, branches, config.hidden[-1])


class ReplayBuffer:
    """A ring buffer of transitions: actions with one entry per branch, the next state's mask."""

    def __init__(
        self, capacity: int, obs_dim: int, branches: tuple[int, ...], rng: np.random.Generator
    ) -> None:
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.action = np.zeros((capacity, len(branches)), dtype=np.int64)
        self.reward = np.zeros(capacity, dtype=np.float32)
        self.done = np.zeros(capacity, dtype=np.float32)
        self.discount = np.zeros(capacity, dtype=np.float32)
        self.next_mask = np.ones((capacity, sum(branches)), dtype=bool)
        self.capacity, self.size, self._i = capacity, 0, 0
        self.rng = rng

    def add(
        self,
        obs: Any,
        action: Any,
        reward: float,
        next_obs: Any,
        done: bool,
        next_mask: Any,
        discount: float = 0.99,
    ) -> None:
        """One transition; ``reward`` may be an n-step return and ``discount`` then γⁿ."""
        i = self._i
        self.obs[i], self.action[i], self.reward[i] = obs, action, reward
        self.next_obs[i], self.done[i], self.next_mask[i] = next_obs, float(done), next_mask
        self.discount[i] = discount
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
            self.discount[idx],
        )


@dataclass
class TrainingLog:
    """Per finished episode: return, length, the step it ended at and its last info; plus the
    wall time."""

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
    return m


def _branches_of(space: Any) -> tuple[int, ...]:
    import gymnasium as gym

    if isinstance(space, gym.spaces.Discrete):
        if int(space.start) != 0:
            raise InvalidInputError(f"DQNAgent needs a Discrete space starting at 0, got {space}")
        return (int(space.n),)
    if isinstance(space, gym.spaces.MultiDiscrete):
        if space.nvec.ndim != 1 or (np.asarray(space.start) != 0).any():
            raise InvalidInputError(f"DQNAgent needs a flat MultiDiscrete from 0, got {space}")
        return tuple(int(k) for k in space.nvec)
    raise InvalidInputError(f"DQNAgent needs a Discrete or MultiDiscrete action space, got {space}")


class DQNAgent:
    """Dueling DQN on a gymnasium environment with a discrete action space.

    A ``Discrete`` space gets the paper's flat dueling head (eq. 7). A ``MultiDiscrete``
    space gets a branching dueling network (one value V, one centred advantage branch A_d per
    decision) read as one joint Q-function, ``Q(s, a) = V + A_0(a_0) + Σ_d A_d(a_d)`` over the
    branches that count: the environment's ``active_branches(actions)`` says which (in the gait
    environment the phase and its swing legs' cells). The joint greedy action and the double-DQN
    target ``r + γ Q_target(s', argmax_a' Q(s', a'))`` are exact under this sum (for each phase
    the best cells are independent). Regressing each branch on its own to the common target
    instead (BDQ's per-branch loss) marginalizes a phase's value over exploratory cells: in a
    test it learned to prefer the phase whose cells did not matter. ``info["action_mask"]``
    holds the branches' masks concatenated.

    Args:
        env: The environment (its spaces are read; ``learn`` steps it).
        config: Hyperparameters.
        seed: Seeds torch, the replay sampling, exploration and the first reset.
        network: A Q-network to use instead of the one ``config.network`` names.
    """

    def __init__(
        self,
        env: Any,
        config: DQNConfig | None = None,
        *,
        seed: int = 0,
        network: nn.Module | None = None,
    ) -> None:
        import gymnasium as gym

        if not isinstance(env.observation_space, gym.spaces.Box):
            raise InvalidInputError(
                f"DQNAgent needs a Box observation space, got {env.observation_space}"
            )
        self.env = env
        self.config = config or DQNConfig()
        self.seed = int(seed)
        self.branches = _branches_of(env.action_space)
        self.multi = isinstance(env.action_space, gym.spaces.MultiDiscrete)
        self.obs_dim = int(np.prod(env.observation_space.shape))
        self.n_actions = int(sum(self.branches))
        self._splits = np.cumsum(self.branches)[:-1]
        self.table = branch_table(env, self.branches)
        self._scores = TracedScores(self.branches, self.table)  # predict()'s greedy choice
        torch.manual_seed(self.seed)
        self.rng = np.random.default_rng(self.seed)
        self.q = network or build_network(self.config.network, env, self.config)
        self.q_target = copy.deepcopy(self.q)
        self.q_target.requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.q.parameters(), lr=self.config.learning_rate)
        self.buffer = ReplayBuffer(self.config.buffer_size, self.obs_dim, self.branches, self.rng)
        self.steps = 0
        self.updates = 0

    # ------------------------------------------------------------------ acting
    def _forward(self, net: nn.Module, x: torch.Tensor) -> list[torch.Tensor]:
        out = net(x)
        return list(out) if isinstance(out, (list, tuple)) else [out]

    def q_values(self, obs: Any) -> list[NDArray[np.float64]]:
        """The Q-values of each branch for one observation."""
        with torch.inference_mode():
            x = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(1, -1))
            return [q[0].numpy().astype(np.float64) for q in self._forward(self.q, x)]

    def _masks(self, info: dict[str, Any] | None) -> list[NDArray[np.bool_]]:
        masks = np.split(_mask_of(info, self.n_actions), self._splits)
        for k, m in enumerate(masks):
            if not m.any():
                raise InvalidInputError(f'info["action_mask"] allows no action in branch {k}')
        return masks

    def _pack(self, a: list[int]) -> Any:
        return np.array(a, dtype=np.int64) if self.multi else int(a[0])

    def predict(self, obs: Any, info: dict[str, Any] | None = None) -> Any:
        """The greedy action (an int, or one entry per branch), among those
        ``info["action_mask"]`` allows."""
        masks = self._masks(info)
        with torch.inference_mode():  # (greedy_actions of the branches, through the trace)
            x = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(1, -1))
            scores, cells = self._scores(self.q, x, torch.as_tensor(np.concatenate(masks))[None])
        return self._pack([int(scores[0].argmax()), *cells[0].tolist()])

    def act(self, obs: Any, info: dict[str, Any] | None, epsilon: float) -> Any:
        """ε-greedy among the allowed actions."""
        if self.rng.random() < epsilon:  # one allowed choice per branch, uniformly
            return self._pack([_uniform_choice(self.rng, m) for m in self._masks(info)])
        return self.predict(obs, info)

    def epsilon(self, step: int, total: int) -> float:
        c = self.config
        frac = min(step / max(c.exploration_fraction * total, 1.0), 1.0)
        return c.exploration_initial + frac * (c.exploration_final - c.exploration_initial)

    # ------------------------------------------------------------------ learning
    def _update(self) -> float:
        c = self.config
        obs, act, rew, nxt, done, nmask, disc = self.buffer.sample(c.batch_size)
        o, a = torch.as_tensor(obs), torch.as_tensor(act)
        r, n, d = torch.as_tensor(rew), torch.as_tensor(nxt), torch.as_tensor(done)
        masks = list(torch.split(torch.as_tensor(nmask), list(self.branches), dim=1))
        q = joint_q(self._forward(self.q, o), a, self.table)
        with torch.no_grad():
            target_outs = self._forward(self.q_target, n)
            # double DQN: the online network picks, the target network values
            pick_outs = self._forward(self.q, n) if c.double else target_outs
            pick = greedy_actions(pick_outs, masks, self.table)
            g = torch.as_tensor(disc)
            y = r + g * (1.0 - d) * joint_q(target_outs, pick, self.table)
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

    def _emit(
        self,
        pending: collections.deque[tuple[Any, Any, float]],
        nxt: Any,
        next_info: dict[str, Any],
        terminated: bool,
        ended: bool,
    ) -> None:
        """Store the n-step transitions that are complete: the oldest when ``n_step`` are
        pending, all of them when the episode ended (shorter returns, discount γᵏ)."""
        c = self.config
        mask = _mask_of(next_info, self.n_actions)
        while pending and (ended or len(pending) >= c.n_step):
            ret, g = 0.0, 1.0
            for _, _, r in pending:
                ret += g * r
                g *= c.gamma
            o, a, _ = pending.popleft()
            self.buffer.add(o, a, ret, np.ravel(nxt), terminated, mask, g)
            if not ended:
                break

    def learn(
        self,
        total_steps: int,
        *,
        callback: Callable[[int, TrainingLog], bool | None] | None = None,
        progress: bool = False,
    ) -> TrainingLog:
        """Train for ``total_steps`` environment steps. ``callback(step, log)`` runs after each
        episode; returning True stops early. ``progress`` prints a progress bar line per 10 % to stderr."""
        import sys

        c = self.config
        log = TrainingLog()
        t0 = time.time()
        obs, info = self.env.reset(seed=self.seed)
        self.env.action_space.seed(self.seed)
        ep_return, ep_len = 0.0, 0
        pending: collections.deque[tuple[Any, Any, float]] = collections.deque()
        for t in range(total_steps):
            eps = self.epsilon(t, total_steps) if self.steps >= c.learning_starts else 1.0
            action = self.act(obs, info, eps)
            nxt, reward, terminated, truncated, next_info = self.env.step(action)
            pending.append((np.ravel(obs), action, float(reward)))
            self._emit(pending, nxt, next_info, bool(terminated), terminated or truncated)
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
                log.infos.append({k: v for k, v in next_info.items() if k != "action_mask"})
                ep_return, ep_len = 0.0, 0
                obs, info = self.env.reset()
                if callback is not None and callback(self.steps, log):
                    break
            if progress and (t + 1) % max(total_steps // 10, 1) == 0:
                recent = np.mean(log.returns[-20:]) if log.returns else float("nan")
                done = round(10 * (t + 1) / total_steps)
                print(
                    f"[dqn] [{'#' * done}{'.' * (10 - done)}] {t + 1}/{total_steps} steps, "
                    f"episodes {len(log.returns)}, mean return (last 20) {recent:.2f}, "
                    f"{time.time() - t0:.0f} s",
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
            "branches": list(self.branches),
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
        saved = tuple(meta.get("branches", [meta["n_actions"]]))
        if (agent.obs_dim, agent.branches) != (meta["obs_dim"], saved):
            raise InvalidInputError(
                f"checkpoint was trained on obs {meta['obs_dim']} / actions {saved}, "
                f"this env has {agent.obs_dim} / {agent.branches}"
            )
        agent.q.load_state_dict(torch.load(p / "weights.pt", weights_only=True))
        agent.q_target.load_state_dict(agent.q.state_dict())
        agent.steps = int(meta.get("steps", 0))
        return agent
