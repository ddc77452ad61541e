"""Stand the robot up through hexplan.hw, then sit it down — on real servos or on the emulator.

    python examples/hw_stand.py                      # 18 emulated STS3215 servos on a pty
    python examples/hw_stand.py --port /dev/ttyUSB0  # the real robot (check the calibration!)

Prints a one-line JSON summary last.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time

import numpy as np

from hexplan.hw import Calibration, DriverConfig, HexapodDriver, ServoBus, ServoBusEmulator
from hexplan.model import Hexapod


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--port", help="serial port of the servo bus; without it, an emulator")
    ap.add_argument("--calibration", help="calibration JSON (default: ids 1-18, zero at mid-range)")
    ap.add_argument("--seconds", type=float, default=5.0, help="time limit for each ramp [s]")
    args = ap.parse_args()

    # 1. The robot model gives the joint limits and the two postures.
    robot = Hexapod()
    stand = robot.neutral_configuration(height=0.12)  # [m]
    sit = robot.neutral_configuration(height=0.05)
    cal = (
        Calibration.load(args.calibration)
        if args.calibration
        else Calibration.default(robot.lower, robot.upper)
    )

    # 2. A bus: the real one, or fake servos that answer the same packets.
    with contextlib.ExitStack() as stack:
        port = args.port or stack.enter_context(ServoBusEmulator(ids=cal.ids)).port
        bus = stack.enter_context(ServoBus(port))

        # 3. The driver reads where the joints are and ramps from there, within the limits.
        driver = HexapodDriver(
            bus, cal, DriverConfig(max_step=0.03, watchdog_timeout=0.5), sit_pose=sit
        )
        driver.start()
        worst = 0.0
        for goal in (stand, sit):
            end = time.monotonic() + args.seconds
            error = np.inf
            while time.monotonic() < end and error > 0.01:  # [rad]
                driver.send(goal)
                time.sleep(0.02)  # 50 Hz
                error = float(np.max(np.abs(driver.read().q - goal)))
            worst = max(worst, error)

        # 4. Sitting, release the torque.
        driver.close(release=True)
    print(
        json.dumps(
            {
                "success": worst < 0.02,
                "max_tracking_error_rad": round(worst, 4),
                "emulated": args.port is None,
                "events": len(driver.status.events),
            }
        )
    )
    return 0 if worst < 0.02 else 1


if __name__ == "__main__":
    raise SystemExit(main())
