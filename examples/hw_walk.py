"""Walk the planner on the servos through hexplan.hw — on the emulator, or on the real robot.

    python examples/hw_walk.py                      # 18 emulated STS3215 servos on a pty
    python examples/hw_walk.py --planner classical  # the classical free-gait planner
    python examples/hw_walk.py --port /dev/ttyUSB0  # the real robot on flat ground (check the
                                                    # calibration first: hexplan hw calibrate)

``hexplan.hw.walk`` rehearses the walk on a mock back-end first (a fresh install's first plans
compile the planner's kernels, far longer than the driver's watchdog waits for a command),
stands the robot up, walks, and sits it down. The GaitPlanner plans each step on flat ground
and ``run`` sends its joint targets to the HexapodDriver a control period apart in wall time,
within the driver's rate limit (the driver clamps them to the joint limits; its watchdog
watches). The robot has no pose sensor: the body's pose comes from leg odometry
(``LegOdometry``: the measured joints, the standing feet held where they stand), and the
planner plans from it. ``hexplan hw walk --port ...`` does the same. Prints a line per step,
then a one-line JSON summary last; exits non-zero if the walk did not reach its distance or
the driver faulted.
"""

from __future__ import annotations

import argparse
import contextlib
import json
from typing import Any

from hexplan.hw import Calibration, ServoBus, ServoBusEmulator, walk
from hexplan.model import Hexapod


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

    robot = Hexapod()
    cal = (
        Calibration.load(args.calibration)
        if args.calibration
        else Calibration.default(robot.lower, robot.upper)
    )

    def progress(n: int, plan: Any, x: float) -> None:
        print(f"step {n + 1}: {plan.chosen_by}, body at x = {x * 1e3:.0f} mm", flush=True)

    with contextlib.ExitStack() as stack:
        port = args.port or stack.enter_context(ServoBusEmulator(ids=cal.ids)).port
        bus = stack.enter_context(ServoBus(port))
        done = walk(
            bus,
            cal,
            planner=args.planner,
            distance=args.distance,
            max_steps=args.steps,
            robot=robot,
            on_step=progress,
        )
    print(json.dumps({**done.summary(), "emulated": args.port is None}))
    return 0 if done.success else 1


if __name__ == "__main__":
    raise SystemExit(main())
