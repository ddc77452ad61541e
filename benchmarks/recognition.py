"""Terrain recognition accuracy: walk a noisy simulated lidar toward randomized features.

Prints the error per kind against the issue's targets and the share of kinds recognized
correctly. ``python benchmarks/recognition.py [N] [--seed S]``; the tests run a smaller set.
A second table reads the features a mixed course puts at a slope's top, the body climbing
the slope, pitched with it.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

import numpy as np

from hexplan.model import BodyPose, Hexapod
from hexplan.terrain import Lidar, LidarConfig, Segment, Terrain
from hexplan.terrain.features import (
    RobotTerrainLimits,
    TerrainFeature,
    TerrainFeatureExtractor,
    TerrainKind,
    walk_and_recognize,
)

KINDS = ("flat", "slope_up", "step_up", "step_down", "trench")  # the set
EXTRA = ("slope_down",)  # reported apart: a steep downhill slope is hidden behind its edge
TOP = ("top_step_up", "top_step_down", "top_trench")  # at a 10-20° slope's top


@dataclass
class Trial:
    kind: str
    truth: float  # angle [rad], height [m] or width [m]
    found: TerrainFeature | None

    @property
    def expected(self) -> TerrainKind:
        return {
            "top_step_up": TerrainKind.STEP_UP,
            "top_step_down": TerrainKind.STEP_DOWN,
            "top_trench": TerrainKind.TRENCH,
            "flat": TerrainKind.FLAT,
            "slope_up": TerrainKind.SLOPE,
            "slope_down": TerrainKind.SLOPE,
            "step_up": TerrainKind.STEP_UP,
            "step_down": TerrainKind.STEP_DOWN,
            "trench": TerrainKind.TRENCH,
        }[self.kind]

    @property
    def correct(self) -> bool:
        return self.found is not None and self.found.kind is self.expected

    @property
    def error(self) -> float:
        """Parameter error: degrees for slopes, millimetres for steps and trenches."""
        f = self.found
        if f is None or not self.correct:
            return math.nan
        if self.kind.startswith("slope"):
            return math.degrees(f.angle - self.truth)
        if "step" in self.kind:
            return (f.height - self.truth) * 1e3
        if "trench" in self.kind:
            return (f.width - self.truth) * 1e3
        return 0.0


def random_terrain(kind: str, rng: np.random.Generator) -> tuple[Terrain, float]:
    """A random terrain of ``kind`` and the true parameter, read back from the terrain
    (factories round positions and widths to the grid)."""
    start = float(rng.uniform(0.5, 0.9))
    if kind == "flat":
        return Terrain.flat(), 0.0
    if kind in ("slope_up", "slope_down"):
        a = math.radians(rng.uniform(5.0, 35.0)) * (1 if kind == "slope_up" else -1)
        t = Terrain.slope(a, start=start)
        return t, t.features[0]["angle"]
    if kind in ("step_up", "step_down"):
        h = float(rng.uniform(0.03, 0.10)) * (1 if kind == "step_up" else -1)
        t = Terrain.step(h, start=start)
        return t, t.features[0]["height"]
    w = float(rng.uniform(0.05, 0.15))
    t = Terrain.trench(w, depth=float(rng.uniform(0.08, 0.3)), start=start)
    return t, t.features[0]["width"]


def at_a_slopes_top(kind: str, rng: np.random.Generator) -> tuple[Terrain, float, float]:
    """A 0.8 m slope of 10-20° (a mixed course's) with a step 30-80 mm up or down, or a
    trench 40-100 mm wide, at its top: (terrain, the slope's angle, the true parameter)."""
    angle = math.radians(rng.uniform(10.0, 20.0))
    if kind == "top_trench":
        after = Segment("trench", width=float(rng.uniform(0.04, 0.10)), depth=0.2)
    else:
        h = float(rng.uniform(0.03, 0.08)) * (1 if kind == "top_step_up" else -1)
        after = Segment("step", height=h)
    t = Terrain.course(
        [Segment("slope", length=0.8, angle=angle), after],
        start=float(rng.uniform(0.5, 0.7)),
        x_range=(-0.6, 3.4),
    )
    f = t.features[1]
    return t, angle, float(f["width"] if kind == "top_trench" else f["height"])


def climb_and_recognize(
    extractor: TerrainFeatureExtractor,
    lidar: Lidar,
    terrain: Terrain,
    angle: float,
    stop_distance: float,
    step: float = 0.02,
) -> TerrainFeature | None:
    """Climb the terrain's first feature, a slope of ``angle``, pitched with it at the
    nominal height, from 0.12 m past its foot until its second feature lies
    ``stop_distance`` ahead, scanning every ``step``; the last estimate."""
    foot, edge = (float(f["start"]) for f in terrain.features[:2])
    last = None
    for x in np.arange(foot + 0.12, edge - stop_distance + 1e-9, step):
        body = BodyPose(position=(x, 0.0, terrain.height_at(x, 0.0) + 0.12), rpy=(0, -angle, 0))
        last = extractor.update(lidar.scan(terrain, body), body)
    return last


def run(n: int, seed: int = 0, noise: float = 0.005, kinds: tuple[str, ...] = KINDS) -> list[Trial]:
    robot = Hexapod()
    limits = RobotTerrainLimits.from_robot(robot)
    rng = np.random.default_rng(seed)
    trials = []
    for i in range(n):
        kind = kinds[i % len(kinds)]
        if kind in TOP:
            terrain, angle, truth = at_a_slopes_top(kind, rng)
        else:
            terrain, truth = random_terrain(kind, rng)
        lidar = Lidar(LidarConfig(noise_std=noise), seed=int(rng.integers(1 << 31)))
        ex = TerrainFeatureExtractor(robot, limits=limits)
        if kind in TOP:  # from the planner's reliable range, 0.32 m on
            stop = float(rng.uniform(0.32, 0.5))
            found = climb_and_recognize(ex, lidar, terrain, angle, stop)
        else:
            stop = float(rng.uniform(0.3, 0.5))
            found = walk_and_recognize(ex, lidar, terrain, stop)
        trials.append(Trial(kind, truth, found))
    return trials


def table(trials: list[Trial]) -> str:
    lines = [
        "| kind | n | kind correct | mean error | max abs error | target |",
        "|---|---|---|---|---|---|",
    ]
    targets = {
        "slope_up": "≤ 1°",
        "slope_down": "≤ 1°",
        "step_up": "≤ 5 mm",
        "step_down": "≤ 5 mm",
        "trench": "≤ 10 mm",
        "flat": "-",
        "top_step_up": "≤ 5 mm",
        "top_step_down": "≤ 5 mm",
        "top_trench": "≤ 10 mm",
    }
    units = {
        "slope_up": "°",
        "slope_down": "°",
        "step_up": " mm",
        "step_down": " mm",
        "trench": " mm",
        "flat": "",
        "top_step_up": " mm",
        "top_step_down": " mm",
        "top_trench": " mm",
    }
    for kind in KINDS + EXTRA + TOP:
        ts = [t for t in trials if t.kind == kind]
        if not ts:
            continue
        errs = np.array([t.error for t in ts if t.correct])
        ok = sum(t.correct for t in ts)
        mean = f"{errs.mean():+.2f}{units[kind]}" if len(errs) else "-"
        mx = f"{np.abs(errs).max():.2f}{units[kind]}" if len(errs) else "-"
        lines.append(f"| {kind} | {len(ts)} | {ok}/{len(ts)} | {mean} | {mx} | {targets[kind]} |")
    core = [t for t in trials if t.kind in KINDS]
    if not core:
        return "\n".join(lines)
    total = sum(t.correct for t in core)
    lines.append(
        f"| **issue's set** | {len(core)} | {total}/{len(core)} = {100 * total / max(len(core), 1):.1f}% | | | ≥ 95% |"
    )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("n", nargs="?", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    trials = run(args.n, args.seed) + run(max(args.n // 10, 1), args.seed + 1, kinds=EXTRA)
    top = run(max(args.n * 3 // 10, 3), args.seed + 2, kinds=TOP)
    print(table(trials))
    print("\nAt a slope's top (the body climbing it, pitched with it):\n")
    print(table(top))
    for t in trials + top:
        if not t.correct:
            print(f"  missed: {t.kind} truth={t.truth:.4f} found={t.found}")


if __name__ == "__main__":
    main()
