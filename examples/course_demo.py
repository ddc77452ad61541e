"""The course demo: a slope, a trench, a step up and a step down in one run, in pybullet.

    python examples/course_demo.py [--planner learned|classical|tripod] [--out out]

The most complete run: the planner recognizes each feature as it comes and switches policy
(tripod gait on the flat stretches). Prints progress, then a one-line JSON summary; writes
``OUT/course.png`` and ``OUT/course.gif``; exits non-zero if the robot did not cross.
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
    ap.add_argument("--gui", action="store_true")
    ap.add_argument("--out", default="out")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    terrain = Terrain.demo_course()
    result = run_demo(
        "course",
        terrain,
        3.2,
        planner=args.planner,
        out=args.out,
        gui=args.gui,
        seed=args.seed,
        warm=True,
        max_steps=250,
    )
    print(json.dumps(result.summary))
    return 0 if result.episode.success else 1


if __name__ == "__main__":
    raise SystemExit(main())
