"""The ravine demo: a 100 mm wide, 200 mm deep trench (the paper's), walked in pybullet.

    python examples/ravine_demo.py [--planner learned|classical|tripod] [--width 0.1] [--out out]

The lidar finds the near and far rims (paper eq. 3), the trench policy places the feet short
of and beyond the gap. Prints progress, then a one-line JSON summary; writes
``OUT/ravine.png`` and ``OUT/ravine.gif``; exits non-zero if the robot did not cross.
"""

from __future__ import annotations

import argparse
import json

from hexplan.demo import run_demo
from hexplan.terrain import Terrain


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--planner", choices=["learned", "classical", "tripod"], default="learned")
    ap.add_argument("--width", type=float, default=0.10, help="trench width [m]")
    ap.add_argument("--gui", action="store_true")
    ap.add_argument("--out", default="out")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    terrain = Terrain.trench(args.width, depth=0.2, start=0.6)
    result = run_demo(
        "ravine",
        terrain,
        1.3,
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
