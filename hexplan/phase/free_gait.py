"""FreeGaitPlanner: the classical baseline — terrain-aware footholds, phase by redundancy.

For each swing leg it scores the foothold-grid cells: forward progress (up to a stride), a flat
neighbourhood (small height spread among the neighbouring candidates), a small height change,
and no edge nearby; then it tries the tripod phase of the cycle, checking candidates with the
redundancy rule (eq. 17), and, when a step checker is given (the quasi-static simulator's pure
``step``), keeps the first candidate that passes, backing off to shorter steps and to gaits
with fewer swing legs. It returns the same GaitAction a learned policy does.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hexplan._validation import FloatArray
from hexplan.model.hexapod import Hexapod
from hexplan.phase.action import GaitAction
from hexplan.phase.phases import GAITS, Phase
from hexplan.phase.redundancy import has_room
from hexplan.terrain.foothold import FootholdGrids

__all__ = ["FreeGaitConfig", "FreeGaitPlanner"]


@dataclass(frozen=True, slots=True)
class FreeGaitConfig:
    """Foothold scoring (lengths [m]).

    Attributes:
        advance: Where a swing foot aims: its nominal foothold (the grid's centre) this far
            ahead along the heading [m]; scores fall with the distance from that target.
        stride: Largest forward progress of one foot [m].
        weight_progress, weight_roughness, weight_height: Score weights (progress: toward the
            target).
        max_step_up: Largest height change of one foothold.
        redundancy_threshold: Room each support leg must keep (eq. 17).
        backoff: Progress fractions tried when the first choice fails.
    """

    advance: float = 0.05
    stride: float = 0.15
    weight_progress: float = 1.0
    weight_roughness: float = 4.0
    weight_height: float = 0.3
    max_step_up: float = 0.11
    redundancy_threshold: float = 0.02
    backoff: tuple[float, ...] = (1.0, 0.6, 0.3, 0.0)


StepCheck = Callable[[GaitAction], bool]


class FreeGaitPlanner:
    """Plans one gait step at a time from the foothold grids."""

    def __init__(
        self, robot: Hexapod, config: FreeGaitConfig | None = None, *, gait: str = "tripod"
    ) -> None:
        self.robot = robot
        self.config = config or FreeGaitConfig()
        self.cycle = GAITS[gait]
        self.fallbacks: tuple[Phase, ...] = GAITS["tetrapod"] + GAITS["wave"]
        self.foot_radius = max(leg.foot_radius for leg in robot.geometry.legs)  # [m]
        self._k = 0

    def reset(self) -> None:
        self._k = 0

    def _scores(
        self, grids: FootholdGrids, feet: FloatArray, leg: int, heading: float, max_progress: float
    ) -> FloatArray:
        """(n, n) score of every cell for one leg (−inf where unusable or beyond
        ``max_progress`` [m] of forward progress)."""
        cfg = self.config
        M, valid = grids.M[leg], grids.valid[leg]
        head = np.array([math.cos(heading), math.sin(heading)])
        progress = np.tensordot(head, M[:2] - feet[leg, :2, None, None], axes=1)
        target = grids.centers[leg, :2] + cfg.advance * head
        miss = np.hypot(M[0] - target[0], M[1] - target[1])
        # roughness: departure from a plane (second differences), so a slope is smooth and an
        # edge or a hole is not
        zi = np.where(valid, M[2], np.nan)
        pz = np.pad(zi, 1, mode="edge")
        d2i = np.abs(pz[2:, 1:-1] + pz[:-2, 1:-1] - 2 * zi)
        d2j = np.abs(pz[1:-1, 2:] + pz[1:-1, :-2] - 2 * zi)
        rough = np.where(valid, np.nan_to_num(np.maximum(d2i, d2j), nan=1.0), 1.0)
        dz = np.where(
            valid, np.abs(np.where(valid, M[2], 0.0) - (feet[leg, 2] - self.foot_radius)), 1.0
        )
        score = (
            cfg.weight_progress * (np.minimum(progress, cfg.advance + 0.02) - 0.5 * miss)
            - cfg.weight_roughness * rough
            - cfg.weight_height * dz
        )
        usable = valid & (dz <= cfg.max_step_up) & (rough < 0.02)
        usable &= progress <= min(cfg.stride, max_progress) + 1e-9
        return np.where(usable, score, -np.inf)

    def candidates(
        self, grids: FootholdGrids, feet: FloatArray, phase: Phase, heading: float, fraction: float
    ) -> GaitAction | None:
        """Best cells for ``phase``'s swing legs with progress capped at ``fraction`` · stride."""
        cells: list[tuple[int, int] | None] = [None] * 6
        cfg = self.config
        for leg in phase.swing_legs:
            s = self._scores(
                grids, feet, leg, heading, fraction * cfg.stride if fraction < 1.0 else np.inf
            )
            if not np.isfinite(s).any():
                return None
            i, j = np.unravel_index(int(np.argmax(s)), s.shape)
            cells[leg] = (int(i), int(j))
        return GaitAction(phase, tuple(cells))

    def plan(
        self, grids: FootholdGrids, feet: Any, body: Any, *, check: StepCheck | None = None
    ) -> GaitAction | None:
        """The next action, or None when nothing passes ``check``.

        Args:
            grids: Foothold grids around the body.
            feet: (6, 3) current feet in the world [m].
            body: The current BodyPose.
            check: Returns whether an action can be carried out (e.g. the simulator's step).
        """
        f = np.asarray(feet, dtype=float)
        heading = float(body.rpy[2])
        direction = (math.cos(heading), math.sin(heading), 0.0)
        first = self.cycle[self._k % len(self.cycle)]
        order = [first] + [p for p in self.cycle if p != first] + list(self.fallbacks)
        for fraction in self.config.backoff:
            for phase in order:
                action = self.candidates(grids, f, phase, heading, fraction)
                if action is None:
                    continue
                after = f.copy()
                for leg in phase.swing_legs:
                    i, j = action.cells[leg]  # type: ignore[misc]
                    after[leg] = grids.M[leg, :, i, j] + (0.0, 0.0, self.foot_radius)  # as landed
                if phase in self.cycle and not has_room(
                    self.robot,
                    after,
                    body,
                    phase.support_legs,
                    self.config.redundancy_threshold,
                    direction,
                ):
                    continue  # eq. 17: not enough room left for the next swing
                if check is None or check(action):
                    if phase in self.cycle:
                        self._k += 1
                    return action
        return None
