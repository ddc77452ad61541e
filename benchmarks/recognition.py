"""Terrain recognition accuracy: walk a noisy simulated lidar toward randomized features.

Prints the error per kind against the issue's targets and the share of kinds recognized
correctly. ``python benchmarks/recognition.py [N] [--seed S]``; the tests run a smaller set.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

import numpy as np

from hexplan.model import Hexapod
from hexplan.terrain import Lidar, LidarConfig, Terrain
from hexplan.terrain.features import (
    RobotTerrainLimits,
    TerrainFeature,
    TerrainFeatureExtractor,
    TerrainKind,
    walk_and_recognize,
)

KINDS = ("flat", "slope_up", "step_up", "step_down", "trench")  # the set
EXTRA = ("slope_down",)  # reported apart: a steep downhill slope is hidden behind its edge


@dataclass
class Trial:
    kind: str
    truth: float  # angle [rad], height [m] or width [m]
    found: TerrainFeature | None

    @property
    def expected(self) -> TerrainKind:
        return {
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
        if self.kind.startswith("step"):
            return (f.height - self.truth) * 1e3
        if self.kind == "trench":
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


def run(n: int, seed: int = 0, noise: float = 0.005, kinds: tuple[str, ...] = KINDS) -> list[Trial]:
    robot = Hexapod()
    limits = RobotTerrainLimits.from_robot(robot)
    rng = np.random.default_rng(seed)
    trials = []
    for i in range(n):
        kind = kinds[i % len(kinds)]
        terrain, truth = random_terrain(kind, rng)
        lidar = Lidar(LidarConfig(noise_std=noise), seed=int(rng.integers(1 << 31)))
        ex = TerrainFeatureExtractor(robot, limits=limits)
        stop = float(rng.uniform(0.3, 0.5))
        trials.append(Trial(kind, truth, walk_and_recognize(ex, lidar, terrain, stop)))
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
    }
    units = {
        "slope_up": "°",
        "slope_down": "°",
        "step_up": " mm",
        "step_down": " mm",
        "trench": " mm",
        "flat": "",
    }
    for kind in KINDS + EXTRA:
        ts = [t for t in trials if t.kind == kind]
        if not ts:
            continue
        errs = np.array([t.error for t in ts if t.correct])
        ok = sum(t.correct for t in ts)
        mean = f"{errs.mean():+.2f}{units[kind]}" if len(errs) else "-"
        mx = f"{np.abs(errs).max():.2f}{units[kind]}" if len(errs) else "-"
        lines.append(f"| {kind} | {len(ts)} | {ok}/{len(ts)} | {mean} | {mx} | {targets[kind]} |")
    core = [t for t in trials if t.kind in KINDS]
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
    print(table(trials))
    for t in trials:
        if not t.correct:
            print(f"  missed: {t.kind} truth={t.truth:.4f} found={t.found}")


if __name__ == "__main__":
    main()
