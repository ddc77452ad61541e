"""Kinematics benchmarks: FK and IK of all six legs, batched IK throughput (DESIGN.md budgets)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _harness import machine_factor, per_call_us, report

from hexplan.model import Hexapod


def main() -> None:
    robot = Hexapod()
    machine_factor()
    q = robot.neutral_configuration()
    feet = robot.foot_positions_in_body(q)
    report(
        "forward kinematics, all six feet",
        per_call_us(lambda: robot.foot_positions_in_body(q)),
        5,
        "µs",
    )
    report(
        "inverse kinematics, all six legs (analytic)",
        per_call_us(lambda: robot.inverse_kinematics_in_body(feet)),
        10,
        "µs",
    )
    rng = np.random.default_rng(0)
    n = 200_000
    targets = robot.foot_positions_batch(rng.uniform(robot.lower, robot.upper, size=(n, 6, 3)))
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        robot.inverse_kinematics_batch(targets)
        best = min(best, time.perf_counter() - t0)
    report(
        "batched IK (200,000 configurations)",
        n * 6 / best,
        1_000_000,
        "legs/s",
        higher_is_better=True,
    )
    qs = rng.uniform(robot.lower, robot.upper, size=(n, 6, 3))
    t0 = time.perf_counter()
    robot.foot_positions_batch(qs)
    report(
        "batched FK (200,000 configurations)",
        (time.perf_counter() - t0) / n * 1e6,
        0.4 * 6,
        "µs/config",
    )


if __name__ == "__main__":
    main()
