"""Phase benchmarks: stability margin, warm posture QP, quasi-static gait steps per second."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _harness import per_call_us, report

from hexplan.model import BodyPose, Hexapod
from hexplan.phase import GAITS, PostureOptimizer, static_stability_margin
from hexplan.phase.action import GaitAction
from hexplan.sim import QuasiStaticConfig, QuasiStaticSimulator
from hexplan.terrain import Terrain


def main() -> None:
    robot = Hexapod()
    body = BodyPose(position=(0.03, 0.02, 0.12), rpy=(0.02, -0.03, 0.05))
    feet = BodyPose(position=(0, 0, 0.12)).points_to_world(robot.neutral_feet_in_body())
    sup = GAITS["tripod"][0].support
    report(
        "static stability margin, tripod",
        per_call_us(lambda: static_stability_margin(body.position, feet, sup)),
        50,
        "µs",
        reference="a twentieth of the 1 ms planning cycle",
    )
    opt = PostureOptimizer(robot)
    opt.solve(feet, sup, body)
    solve_only = float(np.median([opt.solve(feet, sup, body).solve_time for _ in range(100)]))
    report("posture QP, warm-started OSQP solve only", solve_only * 1e6, 50, "µs")
    report(
        "posture QP, warm-started, update + solve",
        per_call_us(lambda: opt.solve(feet, sup, body), repeat=3),
        50,
        "µs",
    )
    for collision in ("segment", "none"):
        sim = QuasiStaticSimulator(robot, Terrain.flat(), QuasiStaticConfig(collision=collision))
        s = sim.reset(0.0)
        ph = GAITS["tripod"][0]
        f = s.feet.copy()
        f[list(ph.swing_legs), 0] += 0.05
        action = GaitAction.to(ph, f)
        n = 200
        t0 = time.perf_counter()
        for _ in range(n):
            sim.step(s, action)
        report(
            f"quasi-static gait steps, collision={collision}",
            n / (time.perf_counter() - t0),
            5000,
            "steps/s",
            higher_is_better=True,
        )


if __name__ == "__main__":
    main()
