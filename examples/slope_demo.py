"""The slope demo: the paper's 33° slope, walked in pybullet.

    python examples/slope_demo.py                          # no arguments needed
    python examples/slope_demo.py --planner classical      # the classical free-gait planner
    python examples/slope_demo.py --terrain trench --out /tmp/demo
    python examples/slope_demo.py --gui                     # watch it (needs a display)
    python examples/slope_demo.py --mapped                  # planned on its own scans alone
    python examples/slope_demo.py --steer 0                 # not steered back to its path

The GaitPlanner scans with the lidar, recognizes the slope, plans every step (the shipped
slope policy on the slope, the tripod gait on the flat approach, as the paper's §2.3.2),
checks its reach, margin and collisions, and sends the joint trajectories to pybullet. A
policy step the check or the redundancy rule refuses goes to the fallbacks (the tripod
gait, then the classical planner), which keep the next few steps; the summary counts who
chose the steps (``chosen_by``) and why the policy's were refused (``policy_refused``).
With ``--mapped`` the planner is not given the terrain: it plans each step on the
elevation map its 90° lidar has built (``ElevationMap``), as a robot on unknown ground.
Prints progress, then a one-line JSON summary last; writes ``OUT/slope.png`` and
``OUT/slope.gif``; exits non-zero if the robot did not cross.
"""

from __future__ import annotations

import argparse
import json
import math

from hexplan.demo import run_demo
from hexplan.errors import InvalidInputError
from hexplan.terrain import Terrain

TERRAINS = {  # the paper's experiments (§3)
    "slope": (lambda: Terrain.slope(math.radians(33), start=0.6, length=1.2), 1.4),
    "trench": (lambda: Terrain.trench(0.10, depth=0.2, start=0.6), 1.3),
    "step_up": (lambda: Terrain.step(0.08, start=0.6), 1.2),
    "step_down": (lambda: Terrain.step(-0.08, start=0.6), 1.2),
}


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--terrain", choices=sorted(TERRAINS), default="slope")
    ap.add_argument("--planner", choices=["learned", "classical", "tripod"], default="learned")
    ap.add_argument("--gui", action="store_true", help="open pybullet's window")
    ap.add_argument("--out", default="out", help="folder for the PNG and the GIF")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--mapped", action="store_true", help="plan on the map of its own scans, not the terrain"
    )
    ap.add_argument(
        "--steer",
        type=float,
        default=None,
        metavar="M",
        help="steer back to the path, moving the grids at most M metres a step (0: off; "
        "default: 0.01 m for the learned planner, off for the others)",
    )
    args = ap.parse_args()
    make, target = TERRAINS[args.terrain]
    try:
        result = run_demo(
            args.terrain,
            make(),
            target,
            planner=args.planner,
            out=args.out,
            gui=args.gui,
            seed=args.seed,
            warm=True,
            mapped=args.mapped,
            steer=args.steer,
        )
    except InvalidInputError as e:  # a bad argument: one line, exit 2
        ap.error(str(e))
    print(json.dumps(result.summary))
    return 0 if result.episode.success else 1


if __name__ == "__main__":
    raise SystemExit(main())
