"""Q-networks (torch): the paper's dueling head (eq. 7) and a branching dueling head for gaits.

``DuelingQNetwork``: ``Q(s, a) = V(s) + A(s, a) − mean_a A(s, a)`` over one flat action set.
``BranchingDuelingQNetwork``: one shared state value and one advantage branch per decision
(the phase, and the foothold cell of each leg): ``Q_d(s, a_d) = V(s) + A_d(s, a_d) − mean A_d``.
The gait encoder reads the six foothold grids (eq. 10–11) with a small CNN and the rest of the
state τ and the target (eq. 12–13) with an MLP.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import torch
from torch import nn

from hexplan.errors import InvalidInputError

__all__ = [
    "BranchingDuelingQNetwork",
    "DuelingQNetwork",
    "GaitEncoder",
    "GaitQEnsemble",
    "GaitQNetwork",
    "aten_convolutions",
    "conv2d_aten",
    "mlp",
]


def mlp(
    sizes: Sequence[int], activation: type[nn.Module] = nn.ReLU, *, last_activation: bool = False
) -> nn.Sequential:
    """Linear layers of the given sizes with activations between them."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2 or last_activation:
            layers.append(activation())
    return nn.Sequential(*layers)


class DuelingQNetwork(nn.Module):
    """The paper's eq. 7 over a flat action set, on a vector observation.

    Args:
        obs_dim: Observation length.
        n_actions: Number of actions.
        hidden: Widths of the shared trunk.
    """

    def __init__(self, obs_dim: int, n_actions: int, hidden: Sequence[int] = (128, 128)) -> None:
        super().__init__()
        self.trunk = mlp([obs_dim, *hidden], last_activation=True)
        self.value = nn.Linear(hidden[-1], 1)  # V(s)
        self.advantage = nn.Linear(hidden[-1], n_actions)  # A(s, a)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        h = self.trunk(obs)
        V, A = self.value(h), self.advantage(h)
        q: torch.Tensor = V + A - A.mean(dim=-1, keepdim=True)  # eq. 7
        return q


class GaitEncoder(nn.Module):
    """A small CNN over the grids (legs × channels × n × n) and an MLP over the vector τ."""

    def __init__(
        self, grid_shape: tuple[int, int, int, int], tau_dim: int, width: int = 128
    ) -> None:
        super().__init__()
        legs, channels, n, _ = grid_shape
        self.cnn = nn.Sequential(
            nn.Conv2d(legs * channels, 32, kernel_size=3, padding=1),
            nn.ReLU(),
            nn.Conv2d(32, 32, kernel_size=3, padding=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        self.tau = mlp([tau_dim, width], last_activation=True)
        self.out = mlp([32 * n * n + width, width], last_activation=True)
        self.grid_shape = grid_shape

    def forward(self, grids: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
        b = grids.shape[0]
        g = grids.reshape(b, -1, self.grid_shape[2], self.grid_shape[3])
        features: torch.Tensor = self.out(torch.cat((self.cnn(g), self.tau(tau)), dim=-1))
        return features


class BranchingDuelingQNetwork(nn.Module):
    """One state value, one advantage branch per decision.

    Args:
        encoder: Maps the observation to a feature vector of size ``width``.
        branches: Number of choices in each branch (e.g. 40 phases, then 100 cells per leg).
        width: Feature size of the encoder.
    """

    def __init__(self, encoder: nn.Module, branches: Sequence[int], width: int = 128) -> None:
        super().__init__()
        self.encoder = encoder
        self.value = nn.Linear(width, 1)
        self.branches = nn.ModuleList([nn.Linear(width, k) for k in branches])
        self.sizes = tuple(int(k) for k in branches)

    def forward(self, *inputs: torch.Tensor) -> list[torch.Tensor]:
        h = self.encoder(*inputs)
        V = self.value(h)
        return [
            V + A - A.mean(dim=-1, keepdim=True) for A in (branch(h) for branch in self.branches)
        ]


@contextmanager
def aten_convolutions() -> Iterator[None]:
    """Within it, torch's CPU convolutions, forward and backward, take ATen's own path (an
    unfold and an MKL product) instead of oneDNN's.

    oneDNN's kernels are picked per CPU and round differently from one machine to the next;
    ATen's path and MKL are held to one code path on every x86-64 machine by
    :mod:`hexplan.pinned`. Training runs inside it (:func:`~hexplan.rl.train.train_policy`),
    so a run repeats to the byte across machines (``make policies``); it is as fast here.
    The switch is torch's process-wide oneDNN flag: a convolution in another thread meanwhile
    takes ATen's path too (the same values, to rounding)."""
    mkldnn: Any = torch.backends.mkldnn  # (its flags are typed as descriptors)
    before = bool(mkldnn.enabled)
    mkldnn.enabled = False
    try:
        yield
    finally:
        mkldnn.enabled = before


def conv2d_aten(layer: nn.Conv2d, x: torch.Tensor) -> torch.Tensor:
    """``layer(x)`` inside :func:`aten_convolutions`: the gait network's convolutions, so that
    its greedy actions (the planner, the evaluation) come from the code path it was trained
    with."""
    with aten_convolutions():
        out: torch.Tensor = layer(x)
    return out


def _window_max(z: torch.Tensor, k: int) -> torch.Tensor:
    """``max_pool2d(z, k, stride 1, padding k // 2)``, the same values (a maximum is exact).

    torch's CPU max pooling is slow on many small images: a training batch of 32
    observations (192 grids of 10 × 10) took 7.4 ms for the four poolings, a chain of
    shifted maxima over the padded grid 1.0 ms. For one observation the pooling call is the
    faster (0.25 against 0.38 ms), so it stays there."""
    if z.shape[0] <= 8:
        return nn.functional.max_pool2d(z, k, 1, k // 2)
    p = k // 2
    n, m = z.shape[-2:]
    zp = nn.functional.pad(z, (p, p, p, p), value=float("-inf"))
    rows = zp[..., 0:n, :]
    for i in range(1, k):
        rows = torch.maximum(rows, zp[..., i : i + n, :])
    out = rows[..., 0:m]
    for j in range(1, k):
        out = torch.maximum(out, rows[..., j : j + m])
    return out


class GaitQNetwork(nn.Module):
    """The branching dueling network for :class:`~hexplan.rl.env.HexapodGaitEnv`.

    Reads the flat observation (grids, valid mask, τ; see the environment). The encoder is a
    one 3×3 convolution shared by the six legs (one layer: on two CPU cores a second one
    doubled the update time): each leg's grid enters as 9 channels (the candidates in
    the body frame, the candidates relative to that foot, the valid mask, and the height
    range over the 3×3 and 7×7 cells around each cell, which shows an edge or a hole nearby
    beyond the convolution's reach), plus a bias from an
    MLP over τ and the leg's identity. Its output gives

    * each leg's cell branch fully convolutionally: one advantage per cell (a 1×1 convolution),
      so the same local pattern (an edge, a hole) means the same thing in every cell;
    * the phase branch and the state value from the legs' pooled features and τ.

    ``Q_d = V + A_d − mean A_d`` per branch (eq. 7, branched). About 25 k parameters at
    ``width=16``.

    Args:
        legs, cells: Grid layout (6, 10).
        tau_dim: Length of τ + target (33).
        n_phases: Phase branch size (40).
        width: Channels of the CNN (the MLPs use 8 × width).
    """

    def __init__(self, legs: int, cells: int, tau_dim: int, n_phases: int, width: int = 16) -> None:
        super().__init__()
        self.legs, self.cells, self.tau_dim = legs, cells, tau_dim
        hidden = 8 * width
        self.context = mlp([tau_dim + legs, hidden, width])
        self.conv = nn.Conv2d(9, width, kernel_size=3, padding=1)
        self.cell_head = nn.Conv2d(width, 1, kernel_size=1)
        self.tau = mlp([tau_dim, hidden], last_activation=True)
        self.trunk = mlp([legs * 2 * width + hidden, hidden], last_activation=True)
        self.value = nn.Linear(hidden, 1)
        self.phase_head = nn.Linear(hidden, n_phases)
        self.register_buffer("eye", torch.eye(legs), persistent=False)

    def forward(self, obs: torch.Tensor) -> list[torch.Tensor]:
        return self.heads(*self.inputs(obs))

    def inputs(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The per-leg input images (B·legs, 9, n, n) and τ (B, tau_dim) of observations
        (B, size): they hold no weights, so an ensemble computes them once for all members."""
        B, L, n = obs.shape[0], self.legs, self.cells
        g_end = L * 3 * n * n
        v_end = g_end + L * n * n
        grids = obs[:, :g_end].reshape(B, L, 3, n, n)
        valid = obs[:, g_end:v_end].reshape(B, L, 1, n, n)
        tau = obs[:, v_end:]
        feet = tau[:, 6 : 6 + 3 * L].reshape(B, L, 3, 1, 1)  # feet in the body frame
        rel = (grids - feet) * valid
        z = rel[:, :, 2].reshape(B * L, 1, n, n)  # empty cells count as level with the foot
        rough = [  # the height range around each cell: edges and holes nearby
            _window_max(z, k) + _window_max(-z, k) for k in (3, 7)
        ]
        x = torch.cat(
            (
                grids.reshape(B * L, 3, n, n),
                rel.reshape(B * L, 3, n, n),
                valid.reshape(B * L, 1, n, n),
                *rough,
            ),
            dim=1,
        )
        return x, tau

    def heads(self, x: torch.Tensor, tau: torch.Tensor) -> list[torch.Tensor]:
        """The branches' Q-values from :meth:`inputs`: phase first, then each leg's cells."""
        B, L, n = tau.shape[0], self.legs, self.cells
        eye: torch.Tensor = self.eye  # type: ignore[assignment]
        ctx_in = torch.cat((tau[:, None, :].expand(B, L, self.tau_dim), eye.expand(B, L, L)), -1)
        ctx = self.context(ctx_in).reshape(B * L, -1, 1, 1)
        h = torch.relu(conv2d_aten(self.conv, x) + ctx)
        cell_adv = conv2d_aten(self.cell_head, h).reshape(B, L, n * n)
        pooled = torch.cat((h.mean(dim=(2, 3)), h.amax(dim=(2, 3))), dim=-1).reshape(B, -1)
        z = self.trunk(torch.cat((pooled, self.tau(tau)), dim=-1))
        V = self.value(z)
        A_phase = self.phase_head(z)
        out = [V + A_phase - A_phase.mean(dim=-1, keepdim=True)]
        out += [V + A - A.mean(dim=-1, keepdim=True) for A in cell_adv.unbind(dim=1)]
        return out


class GaitQEnsemble(nn.Module):
    """Several :class:`GaitQNetwork` of one layout (trained with different seeds), read as one:
    each branch's output is the members' mean.

    The joint Q-value is linear in the branch outputs (:func:`~hexplan.rl.dqn.joint_q`), so
    the ensemble's joint Q of every action is the mean of the members' joint Q: the greedy
    action is the one the members value best on average. One DQN run's greedy policy varies
    a lot from seed to seed (docs/learning.md); the mean of a few runs' Q-functions varies
    less. (Anschel et al., "Averaged-DQN", 2017, average Q-networks the same way: one run's
    past ones, and independent ones as Ensemble-DQN.)

    Args:
        members: The networks (one or more, of the same legs, cells, τ size and phases).
    """

    def __init__(self, members: Sequence[GaitQNetwork]) -> None:
        super().__init__()
        if not members:
            raise InvalidInputError("GaitQEnsemble needs at least one member network")
        shapes = {(m.legs, m.cells, m.tau_dim, m.phase_head.out_features) for m in members}
        if len(shapes) > 1:
            raise InvalidInputError(
                f"GaitQEnsemble members must share one layout (legs, cells, tau, phases), "
                f"got {sorted(shapes)}"
            )
        self.members = nn.ModuleList(members)

    @property
    def networks(self) -> list[GaitQNetwork]:
        """The member networks, in order."""
        return [m for m in self.members if isinstance(m, GaitQNetwork)]

    def forward(self, obs: torch.Tensor) -> list[torch.Tensor]:
        nets = self.networks
        x, tau = nets[0].inputs(obs)  # the same for every member: computed once
        outs = [m.heads(x, tau) for m in nets]
        return [torch.stack(branch).mean(dim=0) for branch in zip(*outs, strict=True)]
