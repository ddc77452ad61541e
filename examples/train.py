"""Train a Dueling-DQN gait policy on one terrain kind, then walk it greedily on new terrains.

    python examples/train.py                          # trench, 4,000 steps (a few minutes)
    python examples/train.py --terrain step_up --steps 24000 --out out/train

The shipped policies are trained the same way (``make policies``, ``hexplan train``) with more
steps. Writes the checkpoint, the per-episode CSV and the training curve to ``--out``; prints
a one-line JSON summary last.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hexplan.rl import GaitPolicy, HexapodGaitEnv
from hexplan.rl.evaluate import EVAL_SEED, run_learned
from hexplan.rl.train import train_policy
from hexplan.sim.scenarios import SCENARIO_KINDS, sample_scenario


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--terrain", choices=SCENARIO_KINDS, default="trench")
    ap.add_argument("--steps", type=int, default=4_000)
    ap.add_argument("--episodes", type=int, default=10, help="greedy test walks afterwards")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="out/train")
    args = ap.parse_args()

    # 1. Train: the environment samples a new terrain of the kind every episode.
    out = Path(args.out) / args.terrain
    _, result = train_policy(args.terrain, steps=args.steps, seed=args.seed, out=out)

    # 2. Load the checkpoint back as a policy and walk unseen terrains greedily.
    policy = GaitPolicy.load(out)
    env = HexapodGaitEnv(args.terrain)
    runs = [
        run_learned(policy, sample_scenario(args.terrain, EVAL_SEED + k), env)
        for k in range(args.episodes)
    ]
    wins = sum(r.success for r in runs)
    print(
        json.dumps(
            {
                "success": wins > 0,
                "terrain": args.terrain,
                "steps": result.steps,
                "episodes": result.episodes,
                "converged_episode": result.converged_episode,
                "greedy_success": f"{wins}/{len(runs)}",
                "min_margin": round(min((r.min_margin for r in runs), default=float("nan")), 4),
                "wall_time_s": round(result.wall_time, 1),
                "out": str(out),
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
