"""Walk the planner on the servos through hexplan.hw — on the emulator, or on the real robot.

    python examples/hw_walk.py                      # 18 emulated STS3215 servos on a pty
    python examples/hw_walk.py --planner classical  # the classical free-gait planner
    python examples/hw_walk.py --port /dev/ttyUSB0  # the real robot on flat ground (check the
                                                    # calibration first: hexplan hw calibrate)

The GaitPlanner plans each step on flat ground and ``run`` sends its joint targets to the
HexapodDriver a control period apart in wall time (clamped to the joint limits and
rate-limited by the driver, watched by its watchdog). The robot has no pose sensor: the body's
pose comes from leg odometry (``LegOdometry``: the measured joints, the standing feet held
where they stand), and the planner plans from it. It stands up first, sits down at the end.
Prints a line per step, then a one-line JSON summary last; exits non-zero if the walk did not
reach its distance or the driver faulted.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time

import numpy as np

from hexplan import warm
from hexplan.hw import Calibration, DriverConfig, HexapodDriver, ServoBus, ServoBusEmulator
from hexplan.model import BodyPose, Hexapod, LegOdometry
from hexplan.model.backend import MockBackend
from hexplan.planner import GaitPlanner, GaitPlannerConfig
from hexplan.sim import RobotState
from hexplan.terrain import Terrain


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--port", help="serial port of the servo bus; without it, an emulator")
    ap.add_argument("--calibration", help="calibration JSON (default: ids 1-18, zero at mid-range)")
    ap.add_argument("--planner", choices=("learned", "classical", "tripod"), default="learned")
    ap.add_argument("--distance", type=float, default=0.2, help="how far to walk [m]")
    ap.add_argument("--steps", type=int, default=12, help="the most gait steps")
    args = ap.parse_args()

    # 1. The robot, its calibration, and a planner on flat ground.
    robot = Hexapod()
    cal = (
        Calibration.load(args.calibration)
        if args.calibration
        else Calibration.default(robot.lower, robot.upper)
    )
    terrain = Terrain.flat()
    config = GaitPlannerConfig(planner=args.planner)
    start = GaitPlanner(robot, terrain, config).sim.reset(0.0)  # standing, over the origin
    # the walk rehearsed first, with the servos off: a fresh install's first plans compile
    # the planner's kernels, far longer than the driver's watchdog waits for a command
    _rehearse(robot, terrain, config, start, args.distance, args.steps)
    planner = GaitPlanner(robot, terrain, config)

    with contextlib.ExitStack() as stack:
        port = args.port or stack.enter_context(ServoBusEmulator(ids=cal.ids)).port
        bus = stack.enter_context(ServoBus(port))
        # 2. The driver reads where the joints are and ramps from there to the standing pose.
        driver = HexapodDriver(bus, cal, DriverConfig(watchdog_timeout=0.5))
        driver.start()
        stand_error = _ramp(driver, start.q, seconds=5.0)

        # 3. Walk: the body's pose from the joints read back, the targets paced in wall time.
        odometry = LegOdometry(robot, start.body, driver.read().q)
        t0 = time.monotonic()

        def progress(n: int, plan: object, ep: object) -> None:
            x = odometry.body.position[0]
            print(f"step {n + 1}: {plan.chosen_by}, body at x = {x * 1e3:.0f} mm", flush=True)  # type: ignore[attr-defined]

        try:
            ep = planner.run(
                driver,
                odometry.observer(driver, planner),
                args.distance,
                max_steps=args.steps,
                on_step=progress,
            )
        finally:
            wall = time.monotonic() - t0
            # 4. How far the measured joints trail the last target, then sit and release.
            last = planner.last_plan
            lag = float(np.max(np.abs(driver.read().q - last.q[-1]))) if last else 0.0
            if driver.status.started:
                driver.sit()
            driver.close(release=True)
    planned = last.body[-1].position if last else start.body.position
    ok = bool(ep.success) and not driver.status.fault
    print(
        json.dumps(
            {
                "success": ok,
                "reason": ep.reason,
                "steps": len(ep.phases),
                "distance_m": round(float(odometry.body.position[0]), 4),
                "odometry_vs_plan_mm": round(
                    float(np.linalg.norm(odometry.body.position - planned)) * 1e3, 2
                ),
                "stand_error_rad": round(stand_error, 4),
                "joint_lag_rad": round(lag, 4),
                "wall_time_s": round(wall, 2),
                "driver_fault": driver.status.fault,
                "emulated": args.port is None,
            }
        )
    )
    return 0 if ok else 1


def _rehearse(
    robot: Hexapod,
    terrain: Terrain,
    config: GaitPlannerConfig,
    start: RobotState,
    distance: float,
    steps: int,
) -> None:
    """The same walk on a mock back-end that reaches every target at once, each step's
    plan taken as measured (every kernel the walk needs compiled or loaded; on a fresh
    install with a second core, a warm run compiles the later ones beside it)."""
    rehearsal = GaitPlanner(robot, terrain, config)

    def observe() -> tuple[BodyPose, np.ndarray]:
        p = rehearsal.last_plan
        return (start.body, start.feet) if p is None else (p.body[-1], p.feet[-1])

    helper = warm.start()
    try:
        mock = MockBackend(robot.lower, robot.upper, start.q)
        rehearsal.run(mock, observe, distance, max_steps=steps)
    finally:
        warm.stop(helper)


def _ramp(driver: HexapodDriver, goal: np.ndarray, seconds: float) -> float:
    """Command ``goal`` at 50 Hz (the driver's rate limit ramps it) until the joints are
    within 0.01 rad of it or ``seconds`` pass; the largest error left [rad]."""
    end = time.monotonic() + seconds
    error = np.inf
    while time.monotonic() < end and error > 0.01:
        driver.send(goal)
        time.sleep(0.02)
        error = float(np.max(np.abs(driver.read().q - goal)))
    return error


if __name__ == "__main__":
    raise SystemExit(main())
