"""The steps demo: up an 80 mm step, along the top, and down an 80 mm step, in pybullet.

    python examples/steps_demo.py [--planner learned|classical|tripod] [--height 0.08] [--out out]

The planner switches between the step-up and step-down policies as the lidar recognizes each
edge (the paper's per-terrain models, §2.3.2). Prints progress, then a one-line JSON summary;
writes ``OUT/steps.png`` and ``OUT/steps.gif``; exits non-zero if the robot did not cross.
"""

from __future__ import annotations

import argparse
import json

from hexplan.demo import run_demo
from hexplan.terrain import Segment, Terrain


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--planner", choices=["learned", "classical", "tripod"], default="learned")
    ap.add_argument("--height", type=float, default=0.08, help="step height [m]")
    ap.add_argument("--gui", action="store_true")
    ap.add_argument("--out", default="out")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    terrain = Terrain.course(
        [
            Segment("step", length=0.6, height=args.height),
            Segment("step", length=0.6, height=-args.height),
        ],
        start=0.6,
    )
    result = run_demo(
        "steps",
        terrain,
        1.8,
        planner=args.planner,
        out=args.out,
        gui=args.gui,
        seed=args.seed,
        warm=True,
    )
    print(json.dumps(result.summary))
    return 0 if result.episode.success else 1


if __name__ == "__main__":
    raise SystemExit(main())
