"""Randomized test and training terrains, one kind at a time: what training, the evaluation
tables and validation all sample from, so they agree on what "a 33° slope" means.

Parameters are drawn uniformly up to the paper's experiments (§3): slopes 5–33°, trenches
40–100 mm wide (100–300 mm deep), steps 20–80 mm up or down; ``mixed`` is a course of a slope, a
trench and a step in random order. The feature starts 0.4–0.6 m ahead of the robot and the
target lies ``past`` metres beyond the last feature.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hexplan._validation import check_numbers
from hexplan.errors import InvalidInputError
from hexplan.terrain.surface import Segment, Terrain

__all__ = ["SCENARIO_KINDS", "Scenario", "ScenarioLimits", "sample_scenario"]

SCENARIO_KINDS = ("flat", "slope", "trench", "step_up", "step_down", "mixed")


@dataclass(frozen=True, slots=True)
class ScenarioLimits:
    """Parameter ranges (SI units): uniform between the two values."""

    slope: tuple[float, float] = (math.radians(5.0), math.radians(33.0))
    trench_width: tuple[float, float] = (0.04, 0.10)
    trench_depth: tuple[float, float] = (0.10, 0.30)
    step: tuple[float, float] = (0.02, 0.08)
    start: tuple[float, float] = (0.4, 0.6)
    past: float = 0.5  # the target: this far beyond the end of the last feature [m]

    def __post_init__(self) -> None:
        check_numbers(self, nonneg=("past",))


@dataclass(frozen=True, slots=True, eq=False)
class Scenario:
    """A terrain, what it holds, and where the robot must get to.

    Attributes:
        kind: One of :data:`SCENARIO_KINDS`.
        terrain: The ground.
        parameter: The feature's size: slope angle [rad], trench width or step height [m]
            (signed); 0 for flat and mixed.
        start: Where the (first) feature begins [m].
        target_x: The body passing this x is success [m].
        seed: The seed it was drawn with, when drawn from a seed.
    """

    kind: str
    terrain: Terrain
    parameter: float
    start: float
    target_x: float
    seed: int | None = None
    features: tuple[dict[str, Any], ...] = field(default_factory=tuple)


def _end_of(feature: dict[str, Any]) -> float:
    start = float(feature.get("start", 0.0))
    return (
        start
        + float(feature.get("length", 0.0) if feature["kind"] == "slope" else 0.0)
        + float(feature.get("width", 0.0))
    )


def sample_scenario(
    kind: str,
    rng: np.random.Generator | int,
    limits: ScenarioLimits | None = None,
) -> Scenario:
    """A random scenario of ``kind``; ``rng`` a Generator or a seed."""
    if kind not in SCENARIO_KINDS:
        raise InvalidInputError(f"unknown terrain kind {kind!r}; expected one of {SCENARIO_KINDS}")
    seed = int(rng) if isinstance(rng, (int, np.integer)) else None
    g = np.random.default_rng(rng) if seed is not None else rng
    assert isinstance(g, np.random.Generator)
    lim = limits or ScenarioLimits()
    start = float(g.uniform(*lim.start))
    param = 0.0
    if kind == "flat":
        terrain = Terrain.flat()
        end = start
    elif kind == "slope":
        param = float(g.uniform(*lim.slope))
        terrain = Terrain.slope(param, start=start, length=1.2)
        end = start + 0.3  # the slope goes on for 1.2 m; half a body length onto it is enough
    elif kind == "trench":
        w = float(g.uniform(*lim.trench_width))
        terrain = Terrain.trench(w, depth=float(g.uniform(*lim.trench_depth)), start=start)
        param = float(terrain.features[0]["width"])
        end = _end_of(terrain.features[0])
    elif kind in ("step_up", "step_down"):
        h = float(g.uniform(*lim.step)) * (1.0 if kind == "step_up" else -1.0)
        terrain = Terrain.step(h, start=start)
        param = float(terrain.features[0]["height"])
        end = start
    else:  # mixed: a short course of three features in random order
        segs = [
            Segment("slope", length=0.5, angle=float(g.uniform(lim.slope[0], math.radians(20)))),
            Segment(
                "trench",
                length=0.45,
                width=float(g.uniform(*lim.trench_width)),
                depth=float(g.uniform(*lim.trench_depth)),
            ),
            Segment("step", length=0.45, height=float(g.uniform(*lim.step)) * g.choice([-1, 1])),
        ]
        order = g.permutation(3)
        terrain = Terrain.course([segs[i] for i in order], start=start, x_range=(-0.6, 3.4))
        end = max(_end_of(f) for f in terrain.features)
    return Scenario(
        kind=kind,
        terrain=terrain,
        parameter=param,
        start=start,
        target_x=end + lim.past,
        seed=seed,
        features=tuple(terrain.features),
    )
