"""Q-networks: the dueling aggregation of eq. 7, branch shapes, the gait encoder, ensembles."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hexplan.errors import InvalidInputError
from hexplan.rl import BranchingDuelingQNetwork, DuelingQNetwork, GaitEncoder
from hexplan.rl.dqn import joint_q
from hexplan.rl.env import N_PHASES, ObservationLayout, active_branches
from hexplan.rl.networks import GaitQEnsemble, GaitQNetwork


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


def test_window_maxima_are_max_pooling_for_any_batch() -> None:
    """The gait network's height ranges: max pooling for one observation, a chain of shifted
    maxima for a batch; both give the same values (ties, steps and equal heights included)."""
    from hexplan.rl.networks import _window_max

    gen = torch.Generator().manual_seed(0)
    for images in (6, 12, 192):
        z = torch.randn(images, 1, 10, 10, generator=gen)
        z[: images // 2, :, :, 5:] = 0.08  # a step: many equal maxima
        z[0, 0, 3, 3] = -1e9
        for k in (3, 5, 7):
            ref = torch.nn.functional.max_pool2d(z, k, 1, k // 2)
            assert torch.equal(_window_max(z, k), ref)
            assert torch.equal(_window_max(-z, k), torch.nn.functional.max_pool2d(-z, k, 1, k // 2))


def test_convolutions_on_atens_path_are_the_layers_and_restore_the_flag() -> None:
    from hexplan.rl.networks import aten_convolutions, conv2d_aten

    torch.manual_seed(0)
    for k, c in ((3, 9), (1, 16)):
        layer = torch.nn.Conv2d(c, 4, k, padding=k // 2)
        x = torch.randn(12, c, 10, 10)
        torch.testing.assert_close(conv2d_aten(layer, x), layer(x))
    before = torch.backends.mkldnn.enabled
    with pytest.raises(RuntimeError, match="inside"), aten_convolutions():
        assert not torch.backends.mkldnn.enabled
        raise RuntimeError("inside")
    assert torch.backends.mkldnn.enabled == before


def _gait_network(seed: int, width: int = 4) -> GaitQNetwork:
    lay = ObservationLayout()
    torch.manual_seed(seed)
    return GaitQNetwork(lay.legs, lay.cells, lay.tau_size, N_PHASES, width)


def test_an_ensemble_is_its_members_mean_joint_q() -> None:
    """Branch by branch the members' mean, so the joint Q of every action is the mean of the
    members' joint Q (it is linear in the branch outputs): the greedy action is the one the
    members value best on average."""
    members = [_gait_network(s) for s in (0, 1, 2)]
    ens = GaitQEnsemble(members)
    lay = ObservationLayout()
    gen = torch.Generator().manual_seed(0)
    obs = torch.randn(5, lay.size, generator=gen)
    probe = np.zeros((N_PHASES, 7), dtype=np.int64)
    probe[:, 0] = np.arange(N_PHASES)
    table = torch.as_tensor(active_branches(probe))  # each phase's active branches
    actions = torch.stack([torch.randint(0, k, (5,), generator=gen) for k in lay.branches], 1)
    with torch.no_grad():
        outs = [m(obs) for m in members]
        mean = ens(obs)
        for d, o in enumerate(mean):
            torch.testing.assert_close(o, (outs[0][d] + outs[1][d] + outs[2][d]) / 3)
        q_members = [joint_q(o, actions, table) for o in outs]
        torch.testing.assert_close(joint_q(mean, actions, table), sum(q_members) / 3)
        one = GaitQEnsemble(members[:1])
        for a, b in zip(one(obs), members[0](obs), strict=True):
            assert torch.equal(a, b)  # one member: its own values, bit for bit


def test_an_ensemble_needs_members_of_one_layout() -> None:
    with pytest.raises(InvalidInputError, match="at least one member"):
        GaitQEnsemble([])
    lay = ObservationLayout()
    other = GaitQNetwork(lay.legs, lay.cells, lay.tau_size, N_PHASES - 1, 4)
    with pytest.raises(InvalidInputError, match="share one layout"):
        GaitQEnsemble([_gait_network(0), other])
