"""The classical FreeGaitPlanner in the quasi-static simulator over randomized terrains.

Per kind (flat, slope up to 33°, trench up to 100 mm, step up and down up to 80 mm) N terrains
with random parameters; success = the body passes the feature by 0.5 m without a failed step.
Prints a Markdown table (success rate, minimum stability margin, steps) and why runs failed.
``python benchmarks/free_gait.py [N] [--seed S]``.
"""

from __future__ import annotations

import argparse
import collections
import math
import time
from dataclasses import dataclass

import numpy as np

from hexplan.model import Hexapod
from hexplan.phase.free_gait import FreeGaitPlanner
from hexplan.sim import Outcome, QuasiStaticConfig, QuasiStaticSimulator
from hexplan.terrain import Terrain

KINDS = ("flat", "slope", "trench", "step_up", "step_down")


@dataclass
class Run:
    kind: str
    parameter: float
    success: bool
    min_margin: float
    steps: int
    reason: str


def terrain_for(kind: str, rng: np.random.Generator) -> tuple[Terrain, float, float]:
    start = float(rng.uniform(0.4, 0.6))
    if kind == "flat":
        return Terrain.flat(), 0.0, start
    if kind == "slope":
        a = math.radians(rng.uniform(5.0, 33.0))
        return Terrain.slope(a, start=start, length=1.2), a, start
    if kind == "trench":
        w = float(rng.uniform(0.04, 0.10))
        t = Terrain.trench(w, depth=float(rng.uniform(0.1, 0.3)), start=start)
        return t, t.features[0]["width"], start
    h = float(rng.uniform(0.02, 0.08)) * (1 if kind == "step_up" else -1)
    t = Terrain.step(h, start=start)
    return t, t.features[0]["height"], start


def run_one(robot: Hexapod, kind: str, rng: np.random.Generator, max_steps: int = 200) -> Run:
    terrain, param, start = terrain_for(kind, rng)
    sim = QuasiStaticSimulator(robot, terrain, QuasiStaticConfig(target_x=start + 0.5))
    walk = sim.walk(FreeGaitPlanner(robot), sim.reset(0.0), rng, max_steps=max_steps)
    reason = walk.reason if walk.outcome.failed or not walk.success else ""
    if walk.outcome.failed and walk.outcome is not Outcome.MOTION_ERROR:
        reason = f"{walk.outcome.value}: {walk.reason}"
    return Run(kind, param, walk.success, walk.min_margin, len(walk.results), reason)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("n", nargs="?", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    robot = Hexapod()
    rng = np.random.default_rng(args.seed)
    runs: list[Run] = []
    t0 = time.time()
    for kind in KINDS:
        for _ in range(args.n):
            runs.append(run_one(robot, kind, rng))
    print(
        "| terrain | runs | success | min margin (worst run) | min margin (median run) | steps (median) |"
    )
    print("|---|---|---|---|---|---|")
    for kind in KINDS:
        rs = [r for r in runs if r.kind == kind]
        ok = sum(r.success for r in rs)
        mins = np.array([r.min_margin for r in rs])
        print(
            f"| {kind} | {len(rs)} | {ok}/{len(rs)} = {100 * ok / len(rs):.0f}% | "
            f"{np.nanmin(mins) * 1e3:.1f} mm | {np.nanmedian(mins) * 1e3:.1f} mm | "
            f"{int(np.median([r.steps for r in rs]))} |"
        )
    total = sum(r.steps for r in runs)
    print(
        f"\n{len(runs)} runs, {total} gait steps in {time.time() - t0:.0f} s (planning with dry-run checks included)"
    )
    reasons = collections.Counter(
        (r.kind, r.reason.split(" at ")[0][:80]) for r in runs if not r.success
    )
    for (kind, why), count in reasons.most_common():
        print(f"  {kind}: {count} × {why}")


if __name__ == "__main__":
    main()
