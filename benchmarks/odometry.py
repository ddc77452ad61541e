"""Leg odometry (hexplan.model.LegOdometry) against pybullet's ground truth.

    .venv/bin/python benchmarks/odometry.py

The learned planner walks flat ground, the paper's 33° slope and an 80 mm step up in pybullet,
planning from pybullet's true body pose as the demos do. Beside it, leg odometry reads the
joints back from the simulated servos after every step (the legs that stood during it held)
and estimates the body's pose as it would on the robot: how far it drifts from the truth
(position, and the angles: roll and pitch, which an IMU would give, and yaw) with real
contact, where standing feet may slip; and how far the standing feet's centres moved along x
in a step (the median; negative: back), which the odometry takes to be zero.
"""

from __future__ import annotations

import math

import numpy as np

from hexplan.model import Hexapod, LegOdometry
from hexplan.planner import GaitPlanner, GaitPlannerConfig, StepPlan
from hexplan.sim.pybullet_world import PyBulletBackend, PyBulletWorld
from hexplan.terrain import Terrain

COURSES = {
    "flat, 1 m": (Terrain.flat(), 1.0),
    "33° slope": (Terrain.slope(math.radians(33), start=0.4), 1.4),
    "80 mm step up": (Terrain.step(0.08, start=0.4), 1.0),
}


def drift(terrain: Terrain, target_x: float) -> dict[str, float]:
    robot = Hexapod()
    world = PyBulletWorld(robot, terrain)
    try:
        world.send(robot.neutral_configuration())
        world.step(0.5)  # settle on the feet
        backend = PyBulletBackend(world)
        gp = GaitPlanner(robot, terrain, GaitPlannerConfig(planner="learned"))
        odometry = LegOdometry(robot, world.body_pose(), backend.read().q)
        errors: list[tuple[float, float, float]] = []
        feet = [world.foot_positions()]
        slips: list[float] = []  # [m] how far the standing feet's centres went, along x

        def on_step(n: int, plan: StepPlan, ep: object) -> None:
            now, stand = world.foot_positions(), np.asarray(plan.action.phase.support)
            slips.append(float((now - feet[0])[stand, 0].mean()))
            feet[0] = now
            est, _ = odometry.update(backend.read().q, plan.action.phase.support)
            true = world.body_pose()
            d_rpy = np.angle(np.exp(1j * (est.rpy - true.rpy)))  # wrapped [rad]
            errors.append(
                (
                    float(np.linalg.norm(est.position - true.position)),
                    float(np.abs(d_rpy[:2]).max()),
                    float(abs(d_rpy[2])),
                )
            )

        ep = gp.run(
            backend, world.observe, target_x, max_steps=150, on_step=on_step,
            fell=world.fallen, pose=world.body_pose,
        )  # fmt: skip
        walked = float(world.body_pose().position[0] - ep.body[0].position[0])
    finally:
        world.close()
    e = np.array(errors)
    return {
        "crossed": float(ep.success),
        "steps": float(len(e)),
        "walked": walked,
        "end": float(e[-1, 0]),
        "worst": float(e[:, 0].max()),
        "tilt": float(e[:, 1].max()),
        "yaw": float(e[:, 2].max()),
        "slip": float(np.median(slips)),
    }


def main() -> None:
    print("leg odometry against pybullet's true body pose, after every step (learned planner)")
    print(
        f"{'course':<16} {'steps':>5} {'walked':>8} {'error at the end':>17} {'largest':>8} "
        f"{'per m walked':>13} {'roll/pitch':>11} {'yaw':>7} {'feet moved a step':>18}"
    )
    for name, (terrain, target) in COURSES.items():
        r = drift(terrain, target)
        print(
            f"{name:<16} {r['steps']:>5.0f} {r['walked']:>6.2f} m {r['end'] * 1e3:>14.1f} mm "
            f"{r['worst'] * 1e3:>5.1f} mm {r['end'] / max(r['walked'], 1e-9) * 1e2:>11.1f} % "
            f"{math.degrees(r['tilt']):>9.2f}° {math.degrees(r['yaw']):>5.2f}° "
            f"{r['slip'] * 1e3:>+15.1f} mm" + ("" if r["crossed"] else "  (did not cross)"),
            flush=True,
        )


if __name__ == "__main__":
    main()
