"""Q-networks: the dueling aggregation of eq. 7, branch shapes, the gait encoder."""

from __future__ import annotations

import torch

from hexplan.rl import BranchingDuelingQNetwork, DuelingQNetwork, GaitEncoder


def test_dueling_head_is_value_plus_centred_advantage() -> None:
    torch.manual_seed(0)
    net = DuelingQNetwork(4, 3, hidden=(16, 16))
    x = torch.randn(5, 4)
    q = net(x)
    h = net.trunk(x)
    V, A = net.value(h), net.advantage(h)
    torch.testing.assert_close(q, V + A - A.mean(dim=1, keepdim=True))
    torch.testing.assert_close(q.mean(dim=1, keepdim=True), V)  # eq. 7: mean_a Q = V
    assert q.shape == (5, 3)


def test_branching_network_over_the_gait_state() -> None:
    torch.manual_seed(0)
    enc = GaitEncoder(grid_shape=(6, 4, 10, 10), tau_dim=40, width=64)
    net = BranchingDuelingQNetwork(enc, branches=[40] + [100] * 6, width=64)
    grids, tau = torch.randn(3, 6, 4, 10, 10), torch.randn(3, 40)
    out = net(grids, tau)
    assert [o.shape for o in out] == [(3, 40)] + [(3, 100)] * 6
    V = net.value(enc(grids, tau))
    for o in out:  # one shared value: every branch averages to it
        torch.testing.assert_close(o.mean(dim=1, keepdim=True), V)
