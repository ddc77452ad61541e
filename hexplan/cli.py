"""The hexplan command line.

``hexplan hw scan|ping|read|stand|sit|torque-off|calibrate|walk`` talks to the servos (``walk``:
the planner walks on them, :func:`hexplan.hw.walk`);
``hexplan train --terrain KIND`` trains a gait policy; ``hexplan evaluate`` compares the
shipped policies with the classical and tripod planners in the quasi-static simulator;
``hexplan validate`` runs all three planners in pybullet.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

import numpy as np

__all__ = ["main"]


def _bus(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    from hexplan.hw import ServoBus

    return ServoBus(args.port, baudrate=args.baudrate, series=args.series, timeout=args.timeout)


def _calibration(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    from hexplan.hw import Calibration
    from hexplan.model import Hexapod

    if args.calibration:
        return Calibration.load(args.calibration)
    robot = Hexapod()
    return Calibration.default(robot.lower, robot.upper, series=args.series)


def _hw(args: argparse.Namespace) -> int:
    from hexplan._validation import finite_scalar
    from hexplan.hw import DriverConfig, HexapodDriver, calibrate
    from hexplan.hw.walking import ramp
    from hexplan.model import Hexapod

    if args.command in ("stand", "sit"):  # refused before the bus opens
        finite_scalar("--seconds", args.seconds, positive=True)
    with _bus(args) as bus:
        if args.command == "scan":
            ids = bus.scan(range(args.first, args.last + 1))
            print(json.dumps({"found": ids}))
            return 0 if ids else 1
        if args.command == "ping":
            ok = {sid: bus.ping(sid) for sid in args.ids}
            print(json.dumps(ok))
            return 0 if all(ok.values()) else 1
        if args.command == "torque-off":
            bus.torque(0xFE, False)
            print("torque off (broadcast)")
            return 0
        cal = _calibration(args)
        if args.command == "read":
            ticks = bus.sync_read_positions(cal.ids)
            q = cal.radians_from_ticks(ticks)
            print(json.dumps({"ticks": ticks, "degrees": np.round(np.degrees(q), 1).tolist()}))
            return 0
        if args.command == "calibrate":
            new = calibrate(bus, cal)
            out = args.output or "calibration.json"
            new.save(out)
            print(f"written {out}")
            return 0
        robot = Hexapod()
        if args.command == "walk":
            from hexplan.hw import walk

            def step(n: int, plan: object, x: float) -> None:
                who = getattr(plan, "chosen_by", "")
                print(f"step {n + 1}: {who}, body at x = {x * 1e3:.0f} mm", flush=True)

            done = walk(
                bus, cal, planner=args.planner, distance=args.distance, max_steps=args.steps,
                robot=robot, on_step=step,
            )  # fmt: skip
            print(json.dumps(done.summary()))
            return 0 if done.success else 1
        height = 0.12 if args.command == "stand" else 0.05  # [m]
        goal = robot.neutral_configuration(height)
        driver = HexapodDriver(
            bus, cal, DriverConfig(watchdog_timeout=0.5), sit_pose=robot.neutral_configuration(0.05)
        )
        driver.start()
        try:
            ramp(driver, goal, args.seconds)  # the driver's rate limit makes it a ramp
        finally:
            driver.close(release=args.command == "sit")
        print(json.dumps({"done": args.command, "height_m": height}))
        return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="hexplan", description="Hexapod gait planning and hardware tools."
    )
    sub = ap.add_subparsers(dest="group", required=True)
    hw = sub.add_parser("hw", help="talk to the Feetech servos")
    hw.add_argument(
        "command",
        choices=["scan", "ping", "read", "stand", "sit", "torque-off", "calibrate", "walk"],
    )
    hw.add_argument(
        "--port", required=True, help="serial device or pyserial URL, e.g. /dev/ttyUSB0"
    )
    hw.add_argument("--baudrate", type=int, default=1_000_000, help="[bit/s]")
    hw.add_argument("--series", choices=["sts", "scs"], default="sts")
    hw.add_argument("--timeout", type=float, default=0.02, help="reply timeout [s]")
    hw.add_argument("--calibration", help="calibration JSON (default: ids 1-18, zero at mid-range)")
    hw.add_argument("--ids", type=int, nargs="*", default=list(range(1, 19)), help="for ping")
    hw.add_argument("--first", type=int, default=0, help="scan from this id")
    hw.add_argument("--last", type=int, default=253, help="scan to this id")
    hw.add_argument(
        "--seconds", type=float, default=3.0, help="stand/sit: the most the ramp takes [s]"
    )
    hw.add_argument("--output", help="calibrate: where to write the calibration")
    hw.add_argument(
        "--planner", choices=["learned", "classical", "tripod"], default="learned",
        help="walk: who plans the steps",
    )  # fmt: skip
    hw.add_argument("--distance", type=float, default=0.2, help="walk: how far along x [m]")
    hw.add_argument("--steps", type=int, default=12, help="walk: the most gait steps")
    for name, text in (
        ("train", "train a gait policy (hexplan train --help)"),
        ("evaluate", "evaluate the shipped policies (hexplan evaluate --help)"),
        ("validate", "the planners in pybullet over many seeds (hexplan validate --help)"),
    ):
        p = sub.add_parser(name, help=text, add_help=False)
        p.add_argument("rest", nargs=argparse.REMAINDER)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    from hexplan.errors import HexplanError

    try:
        if argv and argv[0] in ("train", "evaluate", "validate"):  # their own parsers and --help
            if argv[0] == "train":
                from hexplan.rl.train import main as train_main

                return train_main(argv[1:])
            if argv[0] == "evaluate":
                from hexplan.rl.evaluate import main as evaluate_main

                return evaluate_main(argv[1:])
            from hexplan.validate import main as validate_main

            return validate_main(argv[1:])
        args = build_parser().parse_args(argv)
        if args.group == "hw":
            return _hw(args)
    except HexplanError as e:
        print(f"hexplan: {e}", file=sys.stderr)
        return 2
    return 1  # pragma: no cover


if __name__ == "__main__":
    sys.exit(main())
