"""The general DQN agent on gymnasium's CartPole-v1: train, then the greedy average return.

``python benchmarks/cartpole.py [steps] [--seed S]``; the target is an average of ≥ 475 over
20 greedy episodes (500 is the cap).
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

from hexplan.rl.dqn import DQNAgent, DQNConfig

CARTPOLE = DQNConfig(
    learning_rate=1e-3,
    buffer_size=50_000,
    batch_size=64,
    gamma=0.99,
    learning_starts=1_000,
    train_freq=1,
    target_update="hard",
    target_interval=500,
    exploration_fraction=0.2,
    exploration_final=0.02,
    hidden=(128, 128),
)


def train(steps: int, seed: int) -> tuple[DQNAgent, float, list[float], float]:
    env = gym.make("CartPole-v1")
    agent = DQNAgent(env, CARTPOLE, seed=seed)
    best, best_state = -1.0, None
    t0 = time.time()

    def checkpoint(step: int, log) -> bool:  # type: ignore[no-untyped-def]
        nonlocal best, best_state
        if len(log.returns) % 10 == 0 and np.mean(log.returns[-10:]) >= 450:
            score = float(
                np.mean(agent.evaluate(gym.make("CartPole-v1"), episodes=5, seed=50_000 + step))
            )
            if score > best:
                best, best_state = score, {k: v.clone() for k, v in agent.q.state_dict().items()}
            return score >= 500
        return False

    agent.learn(steps, callback=checkpoint, progress=True)
    if best_state is not None:
        agent.q.load_state_dict(best_state)
    returns = agent.evaluate(gym.make("CartPole-v1"), episodes=20)
    return agent, float(np.mean(returns)), returns, time.time() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("steps", nargs="?", type=int, default=60_000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    agent, mean, returns, wall = train(args.steps, args.seed)
    print(
        f"CartPole-v1: {agent.steps} environment steps, {agent.updates} updates, {wall:.0f} s; "
        f"greedy mean return over 20 episodes {mean:.1f} (target ≥ 475), min {min(returns):.0f}"
    )


if __name__ == "__main__":
    main()
