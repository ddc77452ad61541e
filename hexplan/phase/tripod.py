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
from numpy.typing import NDArray

from hexplan._jit import kernel
from hexplan._validation import FloatArray
from hexplan.errors import InvalidInputError
from hexplan.phase.action import GaitAction
from hexplan.phase.phases import GAITS, Phase
from hexplan.terrain.foothold import FootholdGrids

__all__ = ["TripodPlanner"]


@kernel
def _nearest_cells(
    M: FloatArray,
    valid: NDArray[np.bool_],
    centers: FloatArray,
    legs: NDArray[np.intp],
    ahead: FloatArray,
    out: NDArray[np.intp],
) -> None:
    """Per leg of ``legs``, the flat index (row-major) of its valid cell nearest its aim, the
    grid's centre plus ``ahead`` (2,) [m], into out; −1 where the leg has no valid cell. The
    first of equals, as numpy's argmin of the distances (:func:`_nearest_numpy`)."""
    n0, n1 = M.shape[2], M.shape[3]
    for a in range(legs.shape[0]):
        leg = legs[a]
        t0, t1 = centers[leg, 0] + ahead[0], centers[leg, 1] + ahead[1]
        best, k = math.inf, -1
        for i in range(n0):
            for j in range(n1):
                if valid[leg, i, j]:
                    d = math.hypot(M[leg, 0, i, j] - t0, M[leg, 1, i, j] - t1)
                    if d < best:
                        best, k = d, i * n1 + j
        out[a] = k


def _nearest_numpy(
    M: FloatArray,
    valid: NDArray[np.bool_],
    centers: FloatArray,
    legs: NDArray[np.intp],
    ahead: FloatArray,
) -> NDArray[np.intp]:
    """:func:`_nearest_cells` in numpy (the tests hold the kernel to it)."""
    target = centers[legs, :2] + ahead
    Ml = M[legs]
    d = np.hypot(Ml[:, 0] - target[:, 0, None, None], Ml[:, 1] - target[:, 1, None, None])
    d = np.where(valid[legs], d, np.inf).reshape(len(legs), -1)
    out: NDArray[np.intp] = np.where(np.isfinite(d).any(axis=1), np.argmin(d, axis=1), -1)
    return out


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
        legs = np.array(phase.swing_legs, dtype=np.intp)
        heading = float(body.rpy[2])
        head = np.array([math.cos(heading), math.sin(heading)])
        best = np.empty(len(legs), dtype=np.intp)
        _nearest_cells(
            np.ascontiguousarray(grids.M, dtype=float), np.ascontiguousarray(grids.valid),
            np.ascontiguousarray(grids.centers, dtype=float), legs, self.advance * head, best,
        )  # fmt: skip
        if (best < 0).any():
            return None
        n = grids.cells
        cells: list[tuple[int, int] | None] = [None] * 6
        for leg, k in zip(legs.tolist(), best.tolist(), strict=True):
            cells[leg] = divmod(k, n)
        self._k += 1
        return GaitAction(phase, tuple(cells))
