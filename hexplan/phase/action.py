"""GaitAction: what a planner (classical or learned) decides for one gait step (paper eq. 14)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hexplan._validation import FloatArray
from hexplan.errors import InvalidInputError
from hexplan.phase.phases import Phase

__all__ = ["GaitAction"]


@dataclass(frozen=True, slots=True, eq=False)
class GaitAction:
    """A phase and, for each swing leg, its next foothold.

    Attributes:
        phase: Which legs swing.
        cells: Per leg, the (i, j) foothold-grid cell to land in, None for stance legs.
        footholds: Optional (6, 3) explicit world footholds [m] (rows of stance legs ignored);
            when given they take the place of ``cells``.
    """

    phase: Phase
    cells: tuple[tuple[int, int] | None, ...] = (None,) * 6
    footholds: FloatArray | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.phase, Phase):
            raise InvalidInputError(
                f"GaitAction.phase must be a Phase, got {type(self.phase).__name__}"
            )
        cells = tuple(self.cells)
        if len(cells) != 6:
            raise InvalidInputError(
                f"GaitAction.cells needs one entry per leg (6), got {len(cells)}"
            )
        object.__setattr__(self, "cells", cells)
        if self.footholds is not None:
            f = np.array(self.footholds, dtype=float)
            if f.shape != (6, 3):
                raise InvalidInputError(
                    f"GaitAction.footholds must have shape (6, 3), got {f.shape}"
                )
            f.setflags(write=False)
            object.__setattr__(self, "footholds", f)
        elif any(cells[i] is None for i in self.phase.swing_legs):
            missing = [i for i in self.phase.swing_legs if cells[i] is None]
            raise InvalidInputError(f"GaitAction: swing legs {missing} have no foothold cell")

    @classmethod
    def to(cls, phase: Phase, footholds: Any) -> GaitAction:
        """An action with explicit world footholds."""
        return cls(phase, (None,) * 6, np.asarray(footholds, dtype=float))
