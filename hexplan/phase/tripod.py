"""TripodPlanner: the plain tripod gait, the simplest baseline.

The two tripods (legs 1, 3, 5 and 2, 4, 6) alternate; every swing foot goes to the grid cell
nearest its nominal foothold ``advance`` metres ahead along the heading, wherever the ground
is (any cell with a candidate point): no terrain awareness beyond the grid, no search, no
fallback. It is what the paper's redundancy rule falls back to, and what a learned or
classical planner has to beat on rough ground.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from hexplan.errors import InvalidInputError
from hexplan.phase.action import GaitAction
from hexplan.phase.phases import GAITS, Phase
from hexplan.terrain.foothold import FootholdGrids

__all__ = ["TripodPlanner"]


class TripodPlanner:
    """Alternating tripods, fixed stride.

    Args:
        advance: Where each swing foot aims, ahead of its nominal foothold [m].
    """

    def __init__(self, advance: float = 0.05) -> None:
        if not (math.isfinite(advance) and advance >= 0.0):
            raise InvalidInputError(f"advance must be a finite length >= 0 [m], got {advance}")
        self.advance = float(advance)
        self.cycle = GAITS["tripod"]
        self._k = 0

    def reset(self) -> None:
        self._k = 0

    def follow(self, last: Phase | None, first_leg: int | None = None) -> None:
        """Continue the cycle after ``last``: the other tripod next. After anything that is
        not a tripod, the tripod that swings ``first_leg`` (e.g. the leg with the least
        room left), or the first tripod."""
        if last in self.cycle:
            self._k = 1 if last == self.cycle[0] else 0
        elif first_leg is not None:
            if not 0 <= first_leg < 6:
                raise InvalidInputError(f"first_leg must be a leg index 0..5, got {first_leg}")
            self._k = 0 if first_leg in self.cycle[0].swing_legs else 1
        else:
            self._k = 0

    def plan(
        self,
        grids: FootholdGrids,
        feet: Any,
        body: Any,
        *,
        check: Callable[[GaitAction], bool] | None = None,
    ) -> GaitAction | None:
        """The next tripod step (``check`` is not consulted: the plain gait does not search);
        None when a swing leg's grid has no candidate at all."""
        phase = self.cycle[self._k % 2]
        legs = list(phase.swing_legs)
        heading = float(body.rpy[2])
        head = np.array([math.cos(heading), math.sin(heading)])
        # the three swing legs at once: each cell's distance to its leg's aim (the nominal
        # foothold advanced along the heading), the nearest valid cell (the first, in the
        # grid's row-major order, of equals)
        target = grids.centers[legs, :2] + self.advance * head
        M = grids.M[legs]
        d = np.hypot(M[:, 0] - target[:, 0, None, None], M[:, 1] - target[:, 1, None, None])
        d = np.where(grids.valid[legs], d, np.inf).reshape(len(legs), -1)
        if not np.isfinite(d).any(axis=1).all():
            return None
        n = grids.cells
        cells: list[tuple[int, int] | None] = [None] * 6
        for leg, k in zip(legs, np.argmin(d, axis=1).tolist(), strict=True):
            cells[leg] = divmod(k, n)
        self._k += 1
        return GaitAction(phase, tuple(cells))
