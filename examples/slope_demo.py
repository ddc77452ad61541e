"""The slope demo: the paper's 33° slope, crossed by the classical free-gait planner.

    python examples/slope_demo.py                 # 33° slope, writes out/slope_demo.png
    python examples/slope_demo.py --terrain trench --out /tmp/demo

For now it runs on the quasi-static simulator (kinematics, support polygon, collision) with the
classical planner; pybullet physics and the learned Dueling-DQN policy come with the planner
issue and will plug in behind the same options. Prints a one-line JSON summary last and exits
non-zero if the robot did not cross.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from hexplan.model import Hexapod
from hexplan.phase.free_gait import FreeGaitPlanner
from hexplan.sim import Outcome, QuasiStaticConfig, QuasiStaticSimulator
from hexplan.terrain import Terrain

TERRAINS = {
    "slope": lambda: Terrain.slope(math.radians(33), start=0.4, length=1.2),  # the paper's 33°
    "trench": lambda: Terrain.trench(0.10, depth=0.2, start=0.5),  # 100 mm wide
    "step_up": lambda: Terrain.step(0.08, start=0.5),  # 80 mm
    "step_down": lambda: Terrain.step(-0.08, start=0.5),
}


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--terrain", choices=sorted(TERRAINS), default="slope")
    ap.add_argument(
        "--planner",
        choices=["classical"],
        default="classical",
        help="learned and tripod planners arrive with the planner issue",
    )
    ap.add_argument("--distance", type=float, default=1.4, help="how far to walk [m]")
    ap.add_argument("--out", default="out", help="folder for the figure")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    # 1. The robot, the terrain and the simulator.
    robot = Hexapod()
    terrain = TERRAINS[args.terrain]()
    sim = QuasiStaticSimulator(robot, terrain, QuasiStaticConfig(target_x=args.distance))
    planner = FreeGaitPlanner(robot)
    rng = np.random.default_rng(args.seed)
    state = sim.reset(0.0)

    # 2. Walk: each step is planned on the foothold grids, checked on the simulator, taken.
    t0 = time.time()
    log: dict[str, list] = {"x": [], "z": [], "pitch": [], "margin": [], "phase": []}  # type: ignore[type-arg]
    footholds = [state.feet.copy()]

    def record(step: int, result) -> None:  # type: ignore[no-untyped-def]
        if result.outcome.failed:
            return
        s = result.state
        log["x"].append(float(s.body.position[0]))
        log["z"].append(float(s.body.position[2]))
        log["pitch"].append(math.degrees(float(s.body.rpy[1])))
        log["margin"].append(result.margin * 1e3)
        log["phase"].append(
            "".join(
                "1" if not np.allclose(a, b) else "0"
                for a, b in zip(s.feet, footholds[-1], strict=True)
            )
        )
        footholds.append(s.feet.copy())
        if step % 10 == 0:
            print(
                f"step {step:3d}  x = {s.body.position[0]:.2f} m  margin {result.margin * 1e3:5.1f} mm",
                file=sys.stderr,
                flush=True,
            )

    walk = sim.walk(planner, state, rng, max_steps=300, on_step=record)
    state, outcome, reason = walk.state, walk.outcome, walk.reason
    elapsed = time.time() - t0

    # 3. The figure: body height, pitch and margin against distance; footholds over the profile.
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    figure = out / f"{args.terrain}_demo.png"
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    xs = np.linspace(-0.3, args.distance + 0.4, 400)
    axes[0].plot(xs, terrain.height_at(xs, np.zeros_like(xs)), color="0.4", label="terrain (y = 0)")
    allfeet = np.concatenate(footholds)
    axes[0].scatter(
        allfeet[:, 0], allfeet[:, 2] - sim.foot_radius, s=6, color="C1", label="footholds"
    )
    axes[0].plot(log["x"], log["z"], color="C0", label="body")
    axes[0].set_ylabel("height [m]")
    axes[0].legend(loc="upper left", fontsize=8)
    axes[1].plot(log["x"], log["pitch"], color="C2")
    axes[1].set_ylabel("body pitch [°]\n(negative: nose up)")
    axes[2].plot(log["x"], log["margin"], color="C3")
    axes[2].axhline(0, color="k", lw=0.8)
    axes[2].set_ylabel("stability margin [mm]")
    swing = (
        np.array([[c == "1" for c in p] for p in log["phase"]]).T
        if log["phase"]
        else np.zeros((6, 0))
    )
    axes[3].imshow(
        swing,
        aspect="auto",
        cmap="Greys",
        interpolation="nearest",
        extent=(log["x"][0] if log["x"] else 0, log["x"][-1] if log["x"] else 1, 5.5, -0.5),
    )
    axes[3].set_yticks(range(6), ["FR", "MR", "RR", "RL", "ML", "FL"])
    axes[3].set_ylabel("swing (black)")
    axes[3].set_xlabel("body x [m]")
    fig.suptitle(
        f"hexplan: {args.terrain}, classical planner, quasi-static simulator — {outcome.value}"
    )
    fig.tight_layout()
    fig.savefig(figure, dpi=110)

    crossed = outcome is Outcome.REACHED
    summary = {
        "success": crossed,
        "terrain": args.terrain,
        "planner": args.planner,
        "distance_m": round(float(state.body.position[0]), 3),
        "steps": len(log["x"]),
        "min_margin": round(min(log["margin"], default=float("nan")) / 1e3, 4),
        "max_tilt_deg": round(max((abs(p) for p in log["pitch"]), default=0.0), 1),
        "wall_time_s": round(elapsed, 1),
        "figure": str(figure),
        "reason": reason,
    }
    print(json.dumps(summary))
    return 0 if crossed else 1


if __name__ == "__main__":
    raise SystemExit(main())
