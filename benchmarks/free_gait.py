"""The classical FreeGaitPlanner in the quasi-static simulator over randomized terrains.

Per kind (flat, slope up to 33°, trench up to 100 mm, step up and down up to 80 mm, and the
mixed course) N scenarios from :func:`hexplan.sim.scenarios.sample_scenario`, the same ones
``hexplan evaluate`` gives every planner; success = the target reached with the margin above
zero throughout. Prints a Markdown table and why runs failed.
``python benchmarks/free_gait.py [N] [--seed S]``.
"""

from __future__ import annotations

import argparse
import time

from hexplan.rl.evaluate import EVAL_SEED, evaluate, markdown_table
from hexplan.sim.scenarios import SCENARIO_KINDS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("n", nargs="?", type=int, default=50)
    ap.add_argument("--seed", type=int, default=EVAL_SEED)
    args = ap.parse_args()
    t0 = time.time()
    runs = evaluate(SCENARIO_KINDS, args.n, args.seed, planners=("classical",), progress=False)
    print(markdown_table(runs))
    total = sum(r.steps for r in runs)
    print(
        f"{len(runs)} runs, {total} gait steps in {time.time() - t0:.0f} s (dry-run checks included)"
    )


if __name__ == "__main__":
    main()
