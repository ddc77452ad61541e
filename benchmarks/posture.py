"""Posture QP on random feasible stances: margin before/after, QP vs IPOPT, warm-started timing.

``python benchmarks/posture.py [N]`` (default 1000 stances; IPOPT on the first N/10).
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _harness import per_call_us, report

from hexplan.model import BodyPose, Hexapod
from hexplan.phase import PHASES
from hexplan.phase.posture import PostureOptimizer, solve_posture


def random_stances(
    robot: Hexapod, n: int, seed: int = 0
) -> list[tuple[np.ndarray, np.ndarray, BodyPose]]:
    """Feet near the nominal footholds, a random phase, the body slightly off: all reachable."""
    rng = np.random.default_rng(seed)
    out = []
    nominal = robot.neutral_feet_in_body()
    while len(out) < n:
        feet = BodyPose(position=(0, 0, 0.12)).points_to_world(nominal) + rng.uniform(
            -0.03, 0.03, (6, 3)
        ) * [1, 1, 0.3]
        phase = PHASES[int(rng.integers(len(PHASES)))]
        body = BodyPose(
            position=(*rng.uniform(-0.03, 0.03, 2), 0.12 + rng.uniform(-0.02, 0.02)),
            rpy=rng.uniform(-0.08, 0.08, 3),
        )
        support = np.array(phase.support)
        if robot.inverse_kinematics(feet, body).reachable[support].all():
            out.append((feet, support, body))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("n", nargs="?", type=int, default=1000)
    n = ap.parse_args().n
    warnings.simplefilter("ignore")
    robot = Hexapod()
    stances = random_stances(robot, n)
    hot = PostureOptimizer(robot)  # the planner's: one warm DAQP workspace for all stances
    for name, solve in (
        ("OSQP via qpsolvers", lambda f, s, b: solve_posture(robot, f, s, b, solver="osqp")),
        ("the warm DAQP workspace", hot.solve),
    ):
        before, after, found = [], [], 0
        for feet, sup, body in stances:
            r = solve(feet, sup, body)
            before.append(r.margin_before)
            after.append(r.margin)
            found += r.found
        b, a = np.array(before), np.array(after)
        print(
            f"{n} random feasible stances (3–6 supports), {name}: margin before "
            f"{b.mean() * 1e3:.1f} mm mean, after {a.mean() * 1e3:.1f} mm mean; raised on "
            f"{np.mean(a > b + 1e-6) * 100:.1f}%, lowered on {np.sum(a < b - 1e-12)}; required "
            f"margin met on {found}/{n}"
        )
    gaps = []
    for feet, sup, body in stances[: max(n // 10, 1)]:
        q = solve_posture(robot, feet, sup, body, solver="osqp")
        i = solve_posture(robot, feet, sup, body, solver="ipopt")
        if q.found and i.found:
            gaps.append(i.margin - q.margin)
    g = np.array(gaps)
    print(
        f"QP vs IPOPT (exact kinematics) on {len(g)} stances: margin gap IPOPT − QP mean "
        f"{g.mean() * 1e3:+.2f} mm, max |gap| {np.abs(g).max() * 1e3:.2f} mm"
    )
    opt = PostureOptimizer(robot)
    feet, sup, body = stances[0]
    opt.solve(feet, sup, body)
    solve_only = float(np.median([opt.solve(feet, sup, body).solve_time for _ in range(200)]))
    report("posture QP, warm-started DAQP solve only", solve_only * 1e6, 50, "µs")
    report(
        "posture QP, warm-started, update + solve (whole call)",
        per_call_us(lambda: opt.solve(feet, sup, body)),
        50,
        "µs",
    )
    t0 = time.perf_counter()
    solve_posture(robot, feet, sup, body, solver="osqp")
    report(
        "posture QP via qpsolvers (dense, for comparison)",
        (time.perf_counter() - t0) * 1e6,
        620,
        "µs",
        reference="DESIGN.md's measured dense qpsolvers call",
    )


if __name__ == "__main__":
    main()
