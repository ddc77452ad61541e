"""The gait network's compiled pass: torch's scores to rounding, and torch's choices always."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from hexplan.errors import InvalidInputError
from hexplan.rl import HexapodGaitEnv, load_policy
from hexplan.rl.env import action_to_gait
from hexplan.rl.inference import MARGIN, CompiledScores, _images, _product
from hexplan.rl.networks import GaitQNetwork
from hexplan.rl.policy import GaitPolicy


def _torch_scores(pol: GaitPolicy, obs: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, list]:
    with torch.inference_mode():
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(1, -1))
        s, c = pol._scores(pol.network, x, torch.as_tensor(mask)[None])
    return s[0].numpy().astype(float), c[0].tolist()


def _random_state(layout, seed: int) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    obs = np.clip(rng.standard_normal(layout.size) * 0.2, -10, 10).astype(np.float32)
    obs[layout.grid_size : layout.grid_size + layout.valid_size] = (
        rng.random(layout.valid_size) > 0.2
    )
    mask = rng.random(sum(layout.branches)) > 0.3
    return obs, mask


def test_the_input_images_are_the_networks_to_the_bit() -> None:
    """The nine images of each leg, unfolded 3 × 3 as the convolution reads them: the
    network's own inputs (elementwise float32 arithmetic and maxima, so exact)."""
    pol = load_policy("slope")
    net = pol.network
    assert isinstance(net, GaitQNetwork)
    for seed in range(5):
        obs, _ = _random_state(pol.layout, seed)
        with torch.inference_mode():
            x, _ = net.inputs(torch.as_tensor(obs)[None])
            want = torch.nn.functional.unfold(x, 3, padding=1).permute(0, 2, 1).reshape(-1, 81)
        cols = np.empty((81, 600), dtype=np.float32)
        _images(obs, 6, 10, cols)
        np.testing.assert_array_equal(cols, want.numpy().T)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    outputs=st.integers(1, 19),
    taps=st.integers(1, 90),
    cells=st.integers(1, 70),
)
def test_the_convolutions_product_is_the_matrix_product(
    seed: int, outputs: int, taps: int, cells: int
) -> None:
    """``_product``'s blocks (two outputs, four taps at a time) and their tails (an odd
    output count, taps not a multiple of four) give ``w @ cols`` to float32 rounding, every
    entry written."""
    rng = np.random.default_rng(seed)
    cols = rng.standard_normal((taps, cells)).astype(np.float32)
    w = rng.standard_normal((outputs, taps)).astype(np.float32)
    out = np.full((outputs, cells), np.nan, dtype=np.float32)
    _product(cols, w, out)
    want = w.astype(np.float64) @ cols.astype(np.float64)
    scale = np.abs(w).astype(np.float64) @ np.abs(cols).astype(np.float64)
    assert np.all(np.abs(out - want) <= 1e-6 * scale + 1e-30)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), kind=st.sampled_from(["slope", "step_up"]))
def test_the_scores_are_torchs_to_rounding(seed: int, kind: str) -> None:
    """One network and an ensemble of three: the same allowed phases, each joint score
    within 2e-5 of torch's (a fifth of the margin), the best cell torch's wherever its
    runner-up is not within the margin."""
    pol = load_policy(kind)
    obs, mask = _random_state(pol.layout, seed)
    want, cells = _torch_scores(pol, obs, mask)
    got, best, gaps = CompiledScores(pol._swing).scores(pol.network, obs, mask)
    assert (np.isfinite(got) == np.isfinite(want)).all()
    fin = np.isfinite(want)
    assert np.abs(got[fin] - want[fin]).max() < 2e-5 <= MARGIN / 5
    clear = gaps >= MARGIN
    assert (best[clear] == np.array(cells)[clear]).all()


@pytest.mark.parametrize("kind", ["trench", "step_down"])
def test_every_choice_of_a_walk_is_torchs(kind: str) -> None:
    """Along greedy walks, each action the policy takes (``act``) and each phase ``plan``
    would try, in order, is the one torch's ranking gives; most come from the compiled pass."""
    pol = load_policy(kind)
    env = HexapodGaitEnv(kind, seed=11)
    compiled = total = 0
    for seed in (11, 12):
        obs, info = env.reset(seed=seed)
        for _ in range(12):
            x, m = np.asarray(obs, dtype=np.float32), info["action_mask"]
            phases, cells = pol._ranked_by_torch(x.ravel(), m)
            ranking = pol._ranking(x, m)
            assert len(ranking) == len(phases)
            for i in range(min(3, len(phases))):
                got = ranking.action(i)
                want = action_to_gait([phases[i], *cells])
                assert got[0] == phases[i] and action_to_gait(got).cells == want.cells
            compiled += not ranking.asked_torch
            total += 1
            assert ranking.action(0, every_leg=True) == [phases[0], *cells]
            obs, _, term, trunc, info = env.step(pol.act(obs, info))
            if term or trunc:
                break
    assert compiled >= total // 2  # (the compiled pass decides most)


def test_near_ties_are_left_to_torch() -> None:
    """With its heads' weights zeroed every phase and every cell ties: the compiled pass
    decides nothing, and the ranking is torch's (the first of equals first)."""
    pol = load_policy("slope")
    net = pol.network
    assert isinstance(net, GaitQNetwork)
    with torch.no_grad():
        for layer in (net.phase_head, net.cell_head):
            layer.weight.zero_()
            layer.bias.zero_()
    env = HexapodGaitEnv("slope", seed=3)
    obs, info = env.reset(seed=3)
    m = info["action_mask"]
    ranking = pol._ranking(obs, m)
    assert ranking._certain == 0 and not ranking._clear.any()
    phases, cells = pol._ranked_by_torch(np.asarray(obs, dtype=np.float32), m)
    assert phases == sorted(phases) and ranking.action(0, every_leg=True) == [phases[0], *cells]
    assert ranking.full() == (phases, cells)


def test_it_follows_the_networks_weights_and_refuses_what_it_cannot_read() -> None:
    pol, flat = load_policy("slope"), load_policy("flat")
    env = HexapodGaitEnv("slope", seed=7)
    obs, info = env.reset(seed=7)
    m = info["action_mask"]
    cs = CompiledScores(pol._swing)
    before = cs.scores(pol.network, obs, m)[0].copy()
    pol.network.load_state_dict(flat.network.state_dict())  # in place: torch counts it
    after = cs.scores(pol.network, obs, m)[0]
    np.testing.assert_array_equal(after, CompiledScores(pol._swing).scores(flat.network, obs, m)[0])
    assert not np.array_equal(before, after)
    with torch.no_grad():  # through .data, which torch's version counter does not see
        pol.network.phase_head.weight.data.mul_(2.0)
    doubled = cs.scores(pol.network, obs, m)[0]
    np.testing.assert_array_equal(
        doubled, CompiledScores(pol._swing).scores(pol.network, obs, m)[0]
    )
    assert not np.array_equal(doubled, after)
    with pytest.raises(InvalidInputError, match="observation"):
        cs.scores(pol.network, obs[:-1], m)
    with pytest.raises(InvalidInputError, match="swing"):
        CompiledScores(pol._swing[:, :5]).scores(pol.network, obs, m)
    with pytest.raises(InvalidInputError, match="margin"):
        CompiledScores(pol._swing, margin=0.0)
    assert not CompiledScores.supports(torch.nn.Linear(3, 3))


def test_a_score_that_is_not_a_number_is_left_to_torch() -> None:
    pol = load_policy("slope")
    env = HexapodGaitEnv("slope", seed=2)
    obs, info = env.reset(seed=2)
    bad = np.array(obs, dtype=np.float32)
    bad[-1] = np.nan  # the target's height: every score is NaN
    ranking = pol._ranking(bad, info["action_mask"])
    assert ranking._certain == 0
    assert ranking.full() == pol._ranked_by_torch(bad, info["action_mask"])


def test_weights_it_cannot_read_are_left_to_torch() -> None:
    """A network in float64 (or off the CPU) is scored by torch alone, with the same
    choices as ever."""
    pol = load_policy("slope")
    env = HexapodGaitEnv("slope", seed=9)
    obs, info = env.reset(seed=9)
    m = info["action_mask"]
    want = pol._ranked(obs, m)
    pol.network.double()
    assert not pol._compiled.usable(pol.network)
    with pytest.raises(InvalidInputError, match="float32"):
        pol._compiled.scores(pol.network, obs, m)
    pol.network.float()
    assert pol._compiled.usable(pol.network) and pol._ranked(obs, m) == want


def test_it_sees_a_parameter_replaced_or_moved() -> None:
    """A new tensor in a parameter's slot, or new memory under it (``.data =``), is read
    again: the scores are a fresh pass's."""
    pol = load_policy("slope")
    env = HexapodGaitEnv("slope", seed=5)
    obs, info = env.reset(seed=5)
    m = info["action_mask"]
    cs = CompiledScores(pol._swing)
    before = cs.scores(pol.network, obs, m)[0].copy()
    head = pol.network.phase_head
    head.weight = torch.nn.Parameter(head.weight.detach() * 3.0)
    replaced = cs.scores(pol.network, obs, m)[0].copy()
    trunk = pol.network.trunk[0]
    trunk.bias.data = trunk.bias.detach() + 0.5  # (the heads' biases cancel in the scores)
    moved = cs.scores(pol.network, obs, m)[0].copy()
    assert not np.array_equal(replaced, before) and not np.array_equal(moved, replaced)
    np.testing.assert_array_equal(moved, CompiledScores(pol._swing).scores(pol.network, obs, m)[0])


def test_a_parameter_of_another_size_is_left_to_torch() -> None:
    """The pass reads each parameter in the shape its layer's sizes give (and checks no
    bounds): one of another size (the trunk's bias cut short) leaves the network to torch,
    which refuses it, rather than letting the kernel read past its end."""
    pol = load_policy("slope")
    env = HexapodGaitEnv("slope", seed=3)
    obs, info = env.reset(seed=3)
    assert pol._compiled.usable(pol.network)
    trunk = pol.network.trunk[0]
    trunk.bias = torch.nn.Parameter(trunk.bias.detach()[:-1].clone())
    assert not pol._compiled.usable(pol.network)
    with pytest.raises(InvalidInputError, match="float32"):
        pol._compiled.scores(pol.network, obs, info["action_mask"])
    with pytest.raises(RuntimeError):
        pol._ranked(obs, info["action_mask"])
