"""Swing trajectories: lift-off to touchdown over the terrain with a set clearance."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hexplan._validation import FloatArray, as_float_array, finite_scalar
from hexplan.errors import InvalidInputError
from hexplan.terrain.surface import Terrain

__all__ = ["SwingConfig", "swing_path", "swing_paths"]


@dataclass(frozen=True, slots=True)
class SwingConfig:
    """Swing shape and timing.

    Attributes:
        clearance: Least height of the foot above the terrain along the path [m].
        samples: Points per path (including both ends).
        duration: Phase duration [s]; the path's times run from 0 to it.
        set_down: Fraction of the swing, at its end, in which the foot only moves down onto
            its foothold; until then the lifted foot keeps the clearance over its start
            (0: the horizontal motion spans the whole swing, and the foot comes down as it
            goes). Servos lag most in the horizontal motion; a foot still moving forward as
            it sets down lands short, and in pybullet its lower leg then met the edge it had
            just stepped over.
    """

    clearance: float = 0.03
    samples: int = 9
    duration: float = 0.5
    set_down: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.set_down < 1.0:
            raise InvalidInputError(f"SwingConfig.set_down must be in [0, 1), got {self.set_down}")


def swing_path(
    start: Any, end: Any, terrain: Terrain, config: SwingConfig | None = None
) -> tuple[FloatArray, FloatArray]:
    """(times (S,) [s], positions (S, 3) [m]) of a foot from ``start`` to ``end`` (world).

    Horizontal motion follows a smooth (cosine) profile, slow at both ends (and done before
    the last ``set_down`` of the swing); the foot lifts by the clearance over the first
    quarter and sets down over the last, and every sample stays the clearance above the
    highest terrain between its neighbours (sampled densely, so a step edge between two
    samples still counts). :func:`swing_paths` for many feet at once.
    """
    a = as_float_array("start", start, (3,))
    b = as_float_array("end", end, (3,))

    def heights(x: FloatArray, y: FloatArray) -> FloatArray:
        z: FloatArray = terrain.height_at(x, y, outside="nan")
        return z

    times, paths = swing_paths(a[None], b[None], heights, config)
    return times, paths[0]


def swing_paths(
    starts: FloatArray,
    ends: FloatArray,
    heights: Callable[[FloatArray, FloatArray], FloatArray],
    config: SwingConfig | None = None,
) -> tuple[FloatArray, FloatArray]:
    """(times (S,) [s], positions (M, S, 3) [m]): :func:`swing_path` for M feet at once.

    ``heights(x, y)`` gives the ground under (M, K) points, NaN where unknown (a
    :class:`~hexplan.terrain.batch.TerrainBatch` query with each foot's terrain, say).
    """
    cfg = config or SwingConfig()
    finite_scalar("clearance", cfg.clearance, nonneg=True)
    a, b = np.asarray(starts, dtype=float), np.asarray(ends, dtype=float)
    n = max(int(cfg.samples), 5)
    s = np.linspace(0.0, 1.0, n)
    # horizontal progress, slow at both ends, done before the set-down
    h = 0.5 - 0.5 * np.cos(np.pi * np.minimum(s / (1.0 - cfg.set_down), 1.0))
    d = b[:, None, :2] - a[:, None, :2]  # (M, 1, 2)
    xy = a[:, None, :2] + h[None, :, None] * d
    # lift by the clearance over the first quarter, set down over the last; each sample also
    # clears the highest terrain between its neighbours (sampled densely along the path, so an
    # edge between two samples counts)
    az, bz = a[:, 2, None], b[:, 2, None]
    rise = np.clip(np.minimum(s, 1.0 - s) / 0.25, 0.0, 1.0)
    z = az + (bz - az) * s + rise * cfg.clearance  # (M, n)
    if cfg.set_down > 0.0:
        # once lifted, not below the clearance over the start until the set-down (a foot
        # stepping down stays over the edge it passes); then straight down from there
        across = (s >= 0.25) & (s <= 1.0 - cfg.set_down)
        z = np.where(across, np.maximum(z, az + cfg.clearance), z)
        k = int(np.searchsorted(s, 1.0 - cfg.set_down, side="right")) - 1  # the last across
        z = np.where(s > s[k], bz + (z[:, k, None] - bz) * (1.0 - s) / (1.0 - s[k]), z)
    # the terrain along the path, densely: per interval between samples, its highest point
    per = 8
    # each interval's np.linspace(h[j], h[j + 1], per, endpoint=False), in one expression
    fine = np.append(
        (np.arange(per)[None, :] * ((h[1:] - h[:-1]) / per)[:, None]) + h[:-1, None], h[-1]
    )
    pts = a[:, None, :2] + fine[None, :, None] * d  # (M, F, 2)
    ground = np.nan_to_num(heights(pts[..., 0], pts[..., 1]), nan=-np.inf)
    seg = np.maximum.reduceat(ground[:, :-1], np.arange(0, per * (n - 1), per), axis=1)
    seg = np.maximum(seg, ground[:, per::per][:, : n - 1])  # each interval's far end too
    local = np.maximum(seg[:, :-1], seg[:, 1:])  # interior sample k: intervals k − 1 and k
    z[:, 1:-1] = np.maximum(z[:, 1:-1], local + cfg.clearance)
    return s * cfg.duration, np.concatenate((xy, z[..., None]), axis=-1)
