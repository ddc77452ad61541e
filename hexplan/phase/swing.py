"""Swing trajectories: lift-off to touchdown over the terrain with a set clearance."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexplan._jit import helper, kernel
from hexplan._validation import FloatArray, as_float_array, check_numbers, finite_scalar
from hexplan.errors import InvalidInputError
from hexplan.terrain.batch import KernelArrays, TerrainBatch, height_on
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
        check_numbers(self, positive=("duration",), nonneg=("clearance",), counts=("samples",))
        if not 0.0 <= self.set_down < 1.0:
            raise InvalidInputError(f"SwingConfig.set_down must be in [0, 1), got {self.set_down}")


_DEFAULT = SwingConfig()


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


@functools.lru_cache(maxsize=32)
def _profile(samples: int, set_down: float) -> tuple[FloatArray, FloatArray, FloatArray, int]:
    """A swing's shape in time, once per config: the sample times s (n,) in [0, 1], the
    horizontal progress h (n,) at them, the dense progress along the path (F,) where the
    terrain is read (``_PER`` points per interval, then the last), and the last sample before
    the set-down (n − 1 when there is none)."""
    n = max(int(samples), 5)
    s = np.linspace(0.0, 1.0, n)
    # horizontal progress, slow at both ends, done before the set-down
    h = 0.5 - 0.5 * np.cos(np.pi * np.minimum(s / (1.0 - set_down), 1.0))
    # each interval's np.linspace(h[j], h[j + 1], _PER, endpoint=False), in one expression
    fine = np.append(
        (np.arange(_PER)[None, :] * ((h[1:] - h[:-1]) / _PER)[:, None]) + h[:-1, None], h[-1]
    )
    last = int(np.searchsorted(s, 1.0 - set_down, side="right")) - 1 if set_down > 0 else n - 1
    for a in (s, h, fine):
        a.flags.writeable = False
    return s, h, fine, last


_PER = 8  # terrain reads per interval between two samples
_BIG = float(np.finfo(float).max)


@helper
def _max(a: float, b: float) -> float:
    """numpy's maximum: NaN when either is."""
    if math.isnan(a) or math.isnan(b):
        return math.nan
    return a if a >= b else b


@kernel
def _shape(
    a: FloatArray,
    b: FloatArray,
    s: FloatArray,
    h: FloatArray,
    ground: FloatArray,
    clearance: float,
    set_down: float,
    last: int,
    out: FloatArray,
) -> None:
    """M paths from a to b (M, 3) into out (M, n, 3), given the ground (M, F) under the dense
    points of :func:`_profile` (NaN: unknown)."""
    n = s.shape[0]
    for m in range(a.shape[0]):
        az, bz = a[m, 2], b[m, 2]
        d0, d1 = b[m, 0] - a[m, 0], b[m, 1] - a[m, 1]
        for k in range(n):
            out[m, k, 0] = a[m, 0] + h[k] * d0
            out[m, k, 1] = a[m, 1] + h[k] * d1
            # lift by the clearance over the first quarter, set down over the last
            rise = min(max(min(s[k], 1.0 - s[k]) / 0.25, 0.0), 1.0)
            z = az + (bz - az) * s[k] + rise * clearance
            if set_down > 0.0 and s[k] >= 0.25 and s[k] <= 1.0 - set_down:
                z = _max(z, az + clearance)  # once lifted, not below the clearance over the start
            out[m, k, 2] = z
        if set_down > 0.0:  # then straight down from the last sample before the set-down
            zl = out[m, last, 2]
            for k in range(n):
                if s[k] > s[last]:
                    out[m, k, 2] = bz + (zl - bz) * (1.0 - s[k]) / (1.0 - s[last])
        # each interior sample clears the highest terrain in the intervals either side of it
        prev = -math.inf
        for j in range(n - 1):
            seg = -math.inf
            for f in range(j * _PER, (j + 1) * _PER + 1):
                g = ground[m, f]  # as np.nan_to_num(ground, nan=-inf)
                if math.isnan(g):
                    g = -math.inf
                elif math.isinf(g):
                    g = _BIG if g > 0 else -_BIG
                seg = _max(seg, g)
            if j > 0:
                out[m, j, 2] = _max(out[m, j, 2], _max(prev, seg) + clearance)
            prev = seg


@kernel
def _path_ground(
    T: KernelArrays,
    env: NDArray[np.intp],
    a: FloatArray,
    b: FloatArray,
    fine: FloatArray,
    out: FloatArray,
) -> None:
    """The ground (M, F) under the dense points ``fine`` of M paths a → b on terrains env."""
    for m in range(a.shape[0]):
        d0, d1 = b[m, 0] - a[m, 0], b[m, 1] - a[m, 1]
        for f in range(fine.shape[0]):
            out[m, f] = height_on(T, env[m], a[m, 0] + fine[f] * d0, a[m, 1] + fine[f] * d1)


def swing_paths(
    starts: FloatArray,
    ends: FloatArray,
    heights: Callable[[FloatArray, FloatArray], FloatArray] | tuple[TerrainBatch, Any],
    config: SwingConfig | None = None,
) -> tuple[FloatArray, FloatArray]:
    """(times (S,) [s], positions (M, S, 3) [m]): :func:`swing_path` for M feet at once.

    ``heights(x, y)`` gives the ground under (M, K) points, NaN where unknown; or
    ``(terrains, env)``, a :class:`~hexplan.terrain.batch.TerrainBatch` and each foot's
    terrain (M,), read by a compiled pass. The paths are shaped in one too (:func:`_shape`).
    """
    cfg = config or _DEFAULT
    finite_scalar("clearance", cfg.clearance, nonneg=True)
    a = np.ascontiguousarray(starts, dtype=float).reshape(-1, 3)
    b = np.ascontiguousarray(ends, dtype=float).reshape(-1, 3)
    if len(a) != len(b):
        raise InvalidInputError(f"swing_paths: {len(a)} starts but {len(b)} ends")
    s, h, fine, last = _profile(int(cfg.samples), float(cfg.set_down))
    if isinstance(heights, tuple):
        terrains, env = heights
        ground = np.empty((len(a), len(fine)))
        e = terrains.env_for(env, len(a))
        _path_ground(terrains.arrays, e, a, b, fine, ground)
    else:
        d = b[:, None, :2] - a[:, None, :2]  # (M, 1, 2)
        pts = a[:, None, :2] + fine[None, :, None] * d  # (M, F, 2)
        ground = np.ascontiguousarray(heights(pts[..., 0], pts[..., 1]), dtype=float)
        if ground.shape != pts.shape[:2]:
            raise InvalidInputError(
                f"swing_paths: heights(x, y) gave shape {ground.shape} for {pts.shape[:2]} points"
            )
    out = np.empty((len(a), len(s), 3))
    _shape(a, b, s, h, ground, float(cfg.clearance), float(cfg.set_down), last, out)
    return s * cfg.duration, out
