"""Phase benchmarks: stability margin, warm posture QP, quasi-static gait steps per second.

The quasi-static budget (DESIGN.md: ≥ 5,000 gait steps/s) is read as throughput: the batched
simulator steps N robots, each on its own terrain, per numpy call; one robot alone is shown too.
"""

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
    # the hot path's two workspaces: DAQP (active set, the default) and OSQP (ADMM)
    from posture import random_stances

    stances = random_stances(robot, 300)
    for solver in ("daqp", "osqp"):
        opt = PostureOptimizer(robot, solver=solver)
        opt.solve(feet, sup, body)
        same = float(np.median([opt.solve(feet, sup, body).solve_time for _ in range(100)]))
        report(f"posture QP, warm {solver.upper()}: update + solve", same * 1e6, 50, "µs")
        # the same workspace on a new stance every call (random phases and feet, as
        # benchmarks/posture.py draws them): the warm start helps less
        varied = PostureOptimizer(robot, solver=solver)
        runs = [varied.solve(f, s, b) for f, s, b in stances]
        report(
            "  the same, a new stance each call (median)",
            float(np.median([r.solve_time for r in runs])) * 1e6,
            50,
            "µs",
        )
        print(
            f"{'  its iterations, median':<52} "
            f"{np.median([r.extras.get('iterations', 0) for r in runs]):>12,.0f}",
            flush=True,
        )
    opt = PostureOptimizer(robot)
    report(
        "PostureOptimizer.solve (+ linearization, check)",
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


def batched(n: int = 256) -> None:
    """Batched steps on n scenario terrains (all six kinds): tripod steps forward, then random
    phases the action mask allows with random candidate footholds (as exploration takes)."""
    from hexplan.phase import PHASES
    from hexplan.rl.env import action_mask
    from hexplan.sim import FALL_MARGIN
    from hexplan.sim.batch import BatchQuasiStaticSimulator
    from hexplan.sim.scenarios import SCENARIO_KINDS, sample_scenario
    from hexplan.terrain.foothold import FootholdGridBuilder

    robot = Hexapod()
    terrains = [sample_scenario(SCENARIO_KINDS[i % 6], i).terrain for i in range(n)]
    sim = BatchQuasiStaticSimulator(robot, terrains, QuasiStaticConfig())
    s = sim.reset(0.0)
    ph = GAITS["tripod"][0]
    S = np.tile(np.array(ph.support), (n, 1))
    F = s.feet.copy()
    F[:, list(ph.swing_legs), 0] += 0.05
    sim.step(s, S, F)
    t0 = time.perf_counter()
    for _ in range(5):
        sim.step(s, S, F)
    report(
        f"quasi-static, batched {n} robots, tripod steps",
        5 * n / (time.perf_counter() - t0),
        5000,
        "steps/s",
        higher_is_better=True,
    )
    rng = np.random.default_rng(0)
    builder = FootholdGridBuilder(robot)
    elapsed, steps, postures = 0.0, 0, 0
    for _ in range(4):
        S = np.zeros((n, 6), dtype=bool)
        F = np.full((n, 6, 3), np.nan)
        for i in range(n):
            g = builder.from_terrain(terrains[i], s.body(i), rng)
            ok = np.flatnonzero(action_mask(g, s.feet[i], s.body(i), FALL_MARGIN)[: len(PHASES)])
            phase = PHASES[int(rng.choice(ok))]
            S[i] = phase.support
            for leg in phase.swing_legs:
                ij = np.argwhere(g.valid[leg])
                a, b = ij[rng.integers(len(ij))]
                F[i, leg] = g.M[leg, :, a, b] + (0.0, 0.0, sim.foot_radius)
        before = sim._posture.solves if sim._posture else 0
        t0 = time.perf_counter()
        res = sim.step(s, S, F)
        elapsed += time.perf_counter() - t0
        postures += (sim._posture.solves if sim._posture else 0) - before
        steps += n
        s = s.replace_rows(~res.failed, res.state)
    report(
        f"quasi-static, batched {n}, masked random ({postures / steps:.0%} posture)",
        steps / elapsed,
        5000,
        "steps/s",
        higher_is_better=True,
    )


if __name__ == "__main__":
    main()
    batched()
