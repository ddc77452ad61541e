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
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexplan._jit import kernel
from hexplan._validation import FloatArray, check_numbers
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

    def __post_init__(self) -> None:
        check_numbers(
            self,
            positive=("stride",),
            nonneg=("max_step_up", "weight_progress", "weight_roughness", "weight_height"),
        )


StepCheck = Callable[[GaitAction], bool]


@dataclass(slots=True)
class _Scores:
    """The six legs' cell scores, usable cells and forward progress (6, n, n) of one plan,
    and each leg's best cell per backoff fraction as found (None: no usable cell)."""

    score: FloatArray
    usable: NDArray[np.bool_]
    progress: FloatArray
    best: dict[tuple[int, float], tuple[int, int] | None] = field(default_factory=dict)


@kernel
def _best_cell(
    usable: NDArray[np.bool_], progress: FloatArray, score: FloatArray, cap: float
) -> int:
    """The flat index of one leg's best cell (n, n) with its progress at most ``cap``, -1
    where there is none: ``np.argmax(np.where(usable & (progress <= cap), score, -inf))``
    (the first of equals, the first NaN where there is one) where that score is finite."""
    n = score.shape[1]
    best, top = 0, -math.inf
    for i in range(score.shape[0]):
        for j in range(n):
            v = score[i, j] if usable[i, j] and progress[i, j] <= cap else -math.inf
            if math.isnan(v):
                return -1  # argmax's pick, and not finite
            if v > top:
                best, top = i * n + j, v
    return best if math.isfinite(top) else -1


def _best_cell_numpy(
    usable: NDArray[np.bool_], progress: FloatArray, score: FloatArray, cap: float
) -> int:
    """:func:`_best_cell` in numpy (the tests hold the kernel to it)."""
    s = np.where(usable & (progress <= cap), score, -np.inf)
    k = int(np.argmax(s))  # the first of equals
    return k if np.isfinite(s.flat[k]) else -1


@kernel
def _score_cells(
    M: FloatArray,
    valid: NDArray[np.bool_],
    feet: FloatArray,
    centers: FloatArray,
    h0: float,
    h1: float,
    cfg: FloatArray,
    score: FloatArray,
    usable: NDArray[np.bool_],
    progress: FloatArray,
) -> None:
    """:meth:`FreeGaitPlanner._scores_numpy` cell by cell, in its arithmetic: the progress
    along the heading (h0, h1) as numpy's product of one row (``(0 + h0·dx) + h1·dy``), the
    miss (the C library's hypot), the roughness from the neighbours' second differences
    (the grid's edge its own neighbour; NaN where a neighbour has no candidate), the height
    change, the score and the usable cells, into ``score``, ``usable`` and ``progress``
    (legs, n, n). ``cfg``: advance, the progress cap (advance + 0.02), the three weights,
    max_step_up, the foot radius."""
    advance, cap, w_p, w_r, w_h, step_up, radius = (
        cfg[0],
        cfg[1],
        cfg[2],
        cfg[3],
        cfg[4],
        cfg[5],
        cfg[6],
    )
    L, n = valid.shape[0], valid.shape[1]
    for leg in range(L):
        tx, ty = centers[leg, 0] + advance * h0, centers[leg, 1] + advance * h1
        fx, fy, sole = feet[leg, 0], feet[leg, 1], feet[leg, 2] - radius
        for i in range(n):
            for j in range(n):
                ok = valid[leg, i, j]
                x, y, z = M[leg, 0, i, j], M[leg, 1, i, j], M[leg, 2, i, j]
                prog = (0.0 + h0 * (x - fx)) + h1 * (y - fy)
                miss = math.hypot(x - tx, y - ty)
                rough = 1.0
                if ok:
                    twice = 2 * z
                    a, b = max(i - 1, 0), min(i + 1, n - 1)
                    c, d = max(j - 1, 0), min(j + 1, n - 1)
                    za = M[leg, 2, a, j] if valid[leg, a, j] else math.nan
                    zb = M[leg, 2, b, j] if valid[leg, b, j] else math.nan
                    zc = M[leg, 2, i, c] if valid[leg, i, c] else math.nan
                    zd = M[leg, 2, i, d] if valid[leg, i, d] else math.nan
                    along_i, along_j = abs(zb + za - twice), abs(zd + zc - twice)
                    if along_i == along_i and along_j == along_j:  # (np.maximum: NaN wins)
                        rough = along_i if along_i > along_j else along_j
                dz = abs(z - sole) if ok else 1.0
                first = prog if (prog != prog or prog < cap) else cap  # np.minimum
                score[leg, i, j] = w_p * (first - 0.5 * miss) - w_r * rough - w_h * dz
                usable[leg, i, j] = ok and dz <= step_up and rough < 0.02
                progress[leg, i, j] = prog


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

    def _scores(self, grids: FootholdGrids, feet: FloatArray, heading: float) -> _Scores:
        """Every leg's cell scores (6, n, n), which cells are usable at any progress, and
        each cell's forward progress [m]: :meth:`_scores_numpy`'s numbers in one compiled
        pass (:func:`_score_cells`)."""
        cfg = self.config
        M, valid = grids.M, grids.valid
        score, progress = np.empty(valid.shape), np.empty(valid.shape)
        usable = np.empty(valid.shape, dtype=bool)
        c = np.ascontiguousarray
        _score_cells(
            c(M, dtype=float), c(valid, dtype=bool), c(feet, dtype=float),
            c(grids.centers, dtype=float), math.cos(heading), math.sin(heading),
            np.array([
                cfg.advance, cfg.advance + 0.02, cfg.weight_progress, cfg.weight_roughness,
                cfg.weight_height, cfg.max_step_up, self.foot_radius,
            ]),
            score, usable, progress,
        )  # fmt: skip
        return _Scores(score, usable, progress)

    def _scores_numpy(self, grids: FootholdGrids, feet: FloatArray, heading: float) -> _Scores:
        """:meth:`_scores` in numpy, one pass over the six grids: the reading
        :func:`_score_cells` is held to."""
        cfg = self.config
        M, valid = grids.M, grids.valid
        head = np.array([math.cos(heading), math.sin(heading)])
        ahead = np.moveaxis(M[:, :2] - feet[:, :2, None, None], 1, 0)  # (2, 6, n, n)
        progress = np.tensordot(head, ahead, axes=1)
        target = grids.centers[:, :2] + cfg.advance * head
        miss = np.hypot(M[:, 0] - target[:, 0, None, None], M[:, 1] - target[:, 1, None, None])
        # roughness: departure from a plane (second differences), so a slope is smooth and an
        # edge or a hole is not
        # (each cell's neighbours along i and j, the edge's own value past the grid's edge;
        # a neighbour without a candidate, NaN, makes the cell rough)
        zi = np.where(valid, M[:, 2], np.nan)
        twice = 2 * zi
        up, down = (
            np.concatenate((zi[:, :1], zi[:, :-1]), 1),
            np.concatenate((zi[:, 1:], zi[:, -1:]), 1),
        )
        left, right = (
            np.concatenate((zi[:, :, :1], zi[:, :, :-1]), 2),
            np.concatenate((zi[:, :, 1:], zi[:, :, -1:]), 2),
        )
        d2 = np.maximum(np.abs(down + up - twice), np.abs(right + left - twice))
        rough = np.where(valid & ~np.isnan(d2), d2, 1.0)
        sole = (feet[:, 2] - self.foot_radius)[:, None, None]
        dz = np.where(valid, np.abs(np.where(valid, M[:, 2], 0.0) - sole), 1.0)
        score = (
            cfg.weight_progress * (np.minimum(progress, cfg.advance + 0.02) - 0.5 * miss)
            - cfg.weight_roughness * rough
            - cfg.weight_height * dz
        )
        usable = valid & (dz <= cfg.max_step_up) & (rough < 0.02)
        return _Scores(score, usable, progress)

    def candidates(
        self,
        grids: FootholdGrids,
        feet: FloatArray,
        phase: Phase,
        heading: float,
        fraction: float,
        *,
        scores: _Scores | None = None,
    ) -> GaitAction | None:
        """Best cells for ``phase``'s swing legs with progress capped at ``fraction`` · stride
        (``scores``: the legs' scores and best cells so far, kept between the calls of one
        :meth:`plan`: a leg's scores do not depend on the phase it swings in)."""
        table = scores if scores is not None else self._scores(grids, feet, heading)
        cells: list[tuple[int, int] | None] = [None] * 6
        cfg = self.config
        cap = min(cfg.stride, fraction * cfg.stride if fraction < 1.0 else math.inf) + 1e-9
        for leg in phase.swing_legs:
            key = (leg, fraction)
            if key not in table.best:
                k = _best_cell(table.usable[leg], table.progress[leg], table.score[leg], cap)
                table.best[key] = divmod(k, table.score.shape[2]) if k >= 0 else None
            cell = table.best[key]
            if cell is None:
                return None
            cells[leg] = cell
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
        scores = self._scores(grids, f, heading)
        for fraction in self.config.backoff:
            for phase in order:
                action = self.candidates(grids, f, phase, heading, fraction, scores=scores)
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
