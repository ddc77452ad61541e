"""The shipped policies: one per terrain kind, loadable, acting within the mask, planning."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hexplan.errors import InvalidInputError
from hexplan.model import Hexapod
from hexplan.rl import HexapodGaitEnv, load_policy, shipped_policies
from hexplan.rl.policy import GaitPolicy
from hexplan.sim import QuasiStaticConfig, QuasiStaticSimulator
from hexplan.sim.quasistatic import FALL_MARGIN
from hexplan.sim.scenarios import SCENARIO_KINDS, sample_scenario


def test_every_kind_has_a_small_shipped_policy() -> None:
    assert shipped_policies() == list(SCENARIO_KINDS)
    from hexplan.rl.policy import policy_path

    total = sum(f.stat().st_size for k in SCENARIO_KINDS for f in policy_path(k).iterdir())
    assert total < 5_000_000  # a few MB in all


@pytest.mark.parametrize("kind", SCENARIO_KINDS)
def test_shipped_policy_acts_within_the_mask(kind: str) -> None:
    policy = load_policy(kind)
    assert policy.kind == kind and policy.meta["config"]["network"] == "gait"
    env = HexapodGaitEnv(kind)
    obs, info = env.reset(seed=123)
    for _ in range(5):
        a = policy.act(obs, info)
        m = info["action_mask"]
        assert m[a[0]] and all(m[40 + 100 * leg + a[1 + leg]] for leg in range(6))
        obs, _, term, trunc, info = env.step(a)
        if term or trunc:
            break


def test_the_trench_policy_walks_trenches_with_the_simulators_check() -> None:
    """Eight trenches the policy never saw: most crossed, the margin above zero on every one
    crossed (the evaluation in docs/policy_evaluation.md has the rate over 50)."""
    robot = Hexapod()
    policy = load_policy("trench")
    crossed = 0
    for k in range(8):
        sc = sample_scenario("trench", 2_000_000 + k)
        sim = QuasiStaticSimulator(
            robot, sc.terrain, QuasiStaticConfig(target_x=sc.target_x, required_margin=FALL_MARGIN)
        )
        policy.reset(target_x=sc.target_x)
        walk = sim.walk(policy, sim.reset(0.0), np.random.default_rng(0), max_steps=80)
        if walk.success:
            crossed += 1
            assert walk.min_margin > 0.0
    assert crossed >= 6


def test_missing_and_bad_policies(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match="unknown terrain kind 'sand'"):
        load_policy("sand")
    with pytest.raises(InvalidInputError, match="not a gait policy checkpoint"):
        GaitPolicy.load(tmp_path)
    (tmp_path / "weights.pt").write_bytes(b"")
    (tmp_path / "config.json").write_text('{"config": {"network": "mlp"}}')
    with pytest.raises(InvalidInputError, match="not a gait policy"):
        GaitPolicy.load(tmp_path)


def test_the_policy_computes_the_same_on_any_torch_thread_count() -> None:
    """Its network runs on one torch thread whatever the process has set (training and
    validation ran on one): the Q-values, and so the greedy actions, do not depend on it."""
    import torch

    pol = load_policy("slope")
    env = HexapodGaitEnv("slope", seed=3)
    obs, _ = env.reset(seed=3)
    before = torch.get_num_threads()
    try:
        out = []
        for threads in (2, 1):
            torch.set_num_threads(threads)
            out.append(pol.q_values(obs))
            assert torch.get_num_threads() == threads  # left as the caller set it
    finally:
        torch.set_num_threads(before)
    for a, b in zip(*out, strict=True):
        np.testing.assert_array_equal(a, b)
