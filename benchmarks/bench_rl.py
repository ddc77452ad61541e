"""Gait-learning benchmarks: environment steps per second (DESIGN.md: ≥ 5,000 gait steps / s),
one environment and the vectorized one, where a step's time goes, and the DQN update and
greedy-action costs (the agent's network, and the shipped policies: one network, an ensemble).

``python benchmarks/bench_rl.py [--envs N]`` (default 128 sub-environments).
"""

from __future__ import annotations

import time

import numpy as np
import torch
from _harness import dump, per_call_us, report

from hexplan.rl import DQNAgent, HexapodGaitEnv, HexapodGaitVectorEnv, load_policy, riser_cells
from hexplan.rl.env import action_mask, gait_observation
from hexplan.rl.networks import GaitQEnsemble
from hexplan.rl.train import GAIT_DQN


def main() -> None:
    torch.set_num_threads(1)
    env = HexapodGaitEnv("trench", seed=0)
    agent = DQNAgent(env, GAIT_DQN, seed=0)
    obs, info = env.reset(seed=0)
    # environment steps with random allowed actions, resets included
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < 5.0:
        a = agent.act(obs, info, 1.0)
        nxt, r, term, trunc, info = env.step(a)
        agent.buffer.add(obs, a, r, nxt, term, info["action_mask"])
        obs = nxt
        n += 1
        if term or trunc:
            obs, info = env.reset()
    report(
        "gait environment steps (random actions)",
        n / (time.perf_counter() - t0),
        5_000,
        "steps/s",
        higher_is_better=True,
    )
    # where one step goes: from the first state of seed 0's episode and its tripod step (the
    # state the timed loop ended in depends on how many steps it took, and a random action
    # from there may fail at once or take the numpy path)
    from hexplan.phase.tripod import TripodPlanner

    obs, info = env.reset(seed=0)
    assert env.sim is not None and env.state is not None and env.grids is not None
    s, g = env.state, env.grids
    rng = np.random.default_rng(0)
    gait = TripodPlanner().plan(g, s.feet, s.body)
    assert gait is not None and not env.sim.step(s, gait, g).outcome.failed
    parts = {
        "  of which: simulator step": per_call_us(lambda: env.sim.step(s, gait, g), repeat=3),  # type: ignore[union-attr]
        "  of which: foothold grids (from the terrain)": per_call_us(
            lambda: env.sim.grids(s, rng),  # type: ignore[union-attr]
            repeat=3,
        ),
        "  of which: action mask (40 support margins)": per_call_us(
            lambda: action_mask(g, s.feet, s.body, 0.002), repeat=3
        ),
        "  of which: observation vector": per_call_us(
            lambda: gait_observation(g, s.body, s.feet, None, np.array([1.0, 0.0, 0.1])),
            repeat=3,
        ),
        # not in training's steps: the mask the shipped policies walk with (EVAL_ENV)
        "  the riser rule's cells (as the policies walk)": per_call_us(
            lambda: riser_cells(env.sim.terrain.batch(), 0, g.M[None], g.valid[None]),  # type: ignore[union-attr]
            repeat=3,
        ),
        # the planner's edge rule as a mask (GaitPlannerConfig.mask_edges, off by default)
        "  the edge rule's cells (planner option mask_edges)": per_call_us(
            lambda: env.sim.terrain.batch().edge_cells(0, g.M[None], g.valid[None]),  # type: ignore[union-attr]
            repeat=3,
        ),
    }
    for name, us in parts.items():
        print(f"{name:<52} {us:>12,.1f} µs", flush=True)
    report(
        "greedy action (GaitQNetwork forward)",
        per_call_us(lambda: agent.predict(obs, info), repeat=3),
        1_000,
        "µs",
        reference="the planning cycle's 1 ms",
    )
    # the shipped policies' greedy choice (GaitPolicy: phases ranked, best cells): one
    # network (the slope's) and a three-network ensemble (the step up's)
    for kind in ("slope", "step_up"):
        policy = load_policy(kind)
        net = policy.network
        members = len(net.networks) if isinstance(net, GaitQEnsemble) else 1
        mask = info["action_mask"]
        report(
            f"greedy choice, shipped {kind} policy ({members} network{'s' * (members > 1)})",
            per_call_us(lambda p=policy, m=mask: p._ranked(obs, m), repeat=3),
            1_000,
            "µs",
            reference="the planning cycle's 1 ms",
        )
        # the compiled pass decides where its ranking is clear, torch's trace elsewhere
        x = np.asarray(obs, dtype=np.float32)
        clear = not policy._ranking(x, mask).asked_torch
        torch_us = per_call_us(lambda p=policy, m=mask, x=x: p._ranked_by_torch(x, m), repeat=3)
        print(
            f"{'  (this observation: ' + ('the compiled pass' if clear else 'torch') + ')':<52}"
            f" {'through torch alone':>12} {torch_us:,.1f} µs",
            flush=True,
        )
    upd = per_call_us(agent._update, repeat=3, min_time=1.0) / 1e3
    print(
        f"{'DQN update (batch 32, double, joint targets)':<52} {upd:>12,.1f} ms   "
        f"(every {GAIT_DQN.train_freq} env steps: {upd / GAIT_DQN.train_freq:.1f} ms per step)",
        flush=True,
    )
    vector(args.envs)
    dump()


def vector(num_envs: int) -> None:
    """The vectorized environment: N robots per step, masked random actions, resets included."""
    venv = HexapodGaitVectorEnv(num_envs, "trench", seed=0)
    _, info = venv.reset()
    rng = np.random.default_rng(0)
    sim_s = steps = 0.0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < 8.0:
        mask = info["action_mask"]
        a = np.zeros((num_envs, 7), dtype=np.int64)
        for i, m in enumerate(mask):  # (random choice stands in for the policy; not timed)
            for d, part in enumerate(np.split(m, np.cumsum(venv.layout.branches)[:-1])):
                allowed = np.flatnonzero(part)  # rng.choice's draw, in a fifth of its time
                a[i, d] = allowed[rng.integers(0, len(allowed))]
        t1 = time.perf_counter()
        *_, info = venv.step(a)
        sim_s += time.perf_counter() - t1
        steps += num_envs
    report(
        f"vectorized gait environment, {num_envs} robots (random actions)",
        steps / sim_s,
        5_000,
        "steps/s",
        higher_is_better=True,
    )
    # the riser rule (not the environment's default, nor training's) on the same robots
    assert venv._sim is not None
    rows = np.arange(num_envs)
    us = per_call_us(
        lambda: riser_cells(venv._sim.terrains, rows, venv._M, venv._valid),  # type: ignore[union-attr]
        repeat=3,
    )
    print(f"{'  the riser rule for them (as the policies walk)':<52} {us / 1e3:>12,.2f} ms")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--envs", type=int, default=128)
    args = ap.parse_args()
    main()
