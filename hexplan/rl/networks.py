"""Q-networks (torch): the paper's dueling head (eq. 7) and a branching dueling head for gaits.

``DuelingQNetwork``: ``Q(s, a) = V(s) + A(s, a) − mean_a A(s, a)`` over one flat action set.
``BranchingDuelingQNetwork``: one shared state value and one advantage branch per decision
(the phase, and the foothold cell of each leg): ``Q_d(s, a_d) = V(s) + A_d(s, a_d) − mean A_d``.
The gait encoder reads the six foothold grids (eq. 10–11) with a small CNN and the rest of the
state τ and the target (eq. 12–13) with an MLP.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

__all__ = ["BranchingDuelingQNetwork", "DuelingQNetwork", "GaitEncoder", "mlp"]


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
