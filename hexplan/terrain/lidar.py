"""A simulated body-mounted lidar: ray–heightfield intersection, Gaussian range noise.

Each ray is marched from where it may first reach the ground, in steps of
``LidarConfig.march_step``, to its first sample under the surface (or beside an edge it may
clip between two samples, looked at finely there), then bisected to about a micrometre.
Three compiled passes do this ray by ray (the march's start, the march, the bisection),
with the numbers of the vectorized numpy readings kept beside them (the tests hold each pass
to its reading, to the bit): a scan of 864 rays takes some 0.6 ms against numpy's 4. Where
the march cannot say which of two equally near crossings numpy's sort would keep, numpy
marches that scan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexplan._jit import kernel
from hexplan._validation import FloatArray, as_float_array, finite_scalar, positive_int
from hexplan.errors import InvalidInputError, NonFiniteError, ShapeError
from hexplan.model.geometry import BodyPose, rotation_from_rpy
from hexplan.terrain.batch import KernelArrays, box_max
from hexplan.terrain.surface import Terrain, bilinear_clamped, surface_and_top

__all__ = ["EmptyPointCloudError", "Lidar", "LidarConfig", "PointCloud"]


class EmptyPointCloudError(InvalidInputError):
    """A point cloud with no points was given where points are needed."""


@dataclass(frozen=True, slots=True, eq=False)
class PointCloud:
    """Lidar returns in the body frame.

    Attributes:
        points: (N, 3) hit points in the body frame [m]; N may be 0 (nothing hit).
        channels: (N,) index of the vertical channel that produced each point (any
            numbering: :class:`~hexplan.terrain.ElevationMap`, which follows each azimuth's
            returns from one channel to the next in elevation to find ground hidden past an
            edge, orders them by their returns' elevation; a cloud whose channels are all 0
            has none to follow).
        origin: The sensor's position in the body frame [m]; every point lies on a ray from
            it, which lets consumers model range noise along the rays.
    """

    points: FloatArray
    channels: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    origin: FloatArray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        arr = np.asarray(self.points, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ShapeError(
                f"PointCloud.points must have shape (N, 3) in the body frame, got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(arr), axis=1))[0])
            raise NonFiniteError(f"PointCloud.points must be finite, got {arr[bad]} at row {bad}")
        pts = arr.copy()
        pts.setflags(write=False)
        object.__setattr__(self, "points", pts)
        ch = np.asarray(self.channels, dtype=np.intp)
        if ch.size == 0:
            ch = np.zeros(len(pts), dtype=np.intp)
        if ch.shape != (len(pts),):
            raise ShapeError(f"PointCloud.channels must have shape ({len(pts)},), got {ch.shape}")
        ch = ch.copy()
        ch.setflags(write=False)
        object.__setattr__(self, "channels", ch)
        object.__setattr__(self, "origin", as_float_array("PointCloud.origin", self.origin, (3,)))

    def __len__(self) -> int:
        return len(self.points)

    def require_points(self, what: str) -> None:
        """Raise EmptyPointCloudError if the cloud is empty; ``what`` names the consumer."""
        if len(self.points) == 0:
            raise EmptyPointCloudError(
                f"{what} needs a point cloud with at least one point, got an empty one "
                "(did the lidar see no ground within its range?)"
            )

    def to_world(self, body: BodyPose) -> FloatArray:
        """(N, 3) the points in the world frame [m]."""
        return body.points_to_world(self.points)


@dataclass(frozen=True, slots=True)
class LidarConfig:
    """A multi-channel range sensor on the front of the body.

    Rays: for each of ``channels`` elevations evenly spread over ``vertical_fov`` and each of
    ``azimuths`` directions over ``horizontal_fov`` (both in the sensor frame, x forward, z up).

    Attributes:
        mount_position: Sensor origin in the body frame [m].
        mount_rpy: Sensor orientation in the body frame [rad] (positive pitch looks down).
        channels: Number of elevation angles.
        vertical_fov: (lowest, highest) elevation [rad]; negative is below the horizon.
        azimuths: Number of azimuth angles per channel.
        horizontal_fov: Total azimuth span [rad], centred on the sensor's x axis.
        min_range, max_range: Valid range [m]; nothing is returned outside it.
        noise_std: Standard deviation of the Gaussian range noise [m].
        march_step: Ray-marching step before bisection [m]. A ray grazing a sharp edge can
            pass through the edge's corner between two steps, so keep it well under half the
            terrain's resolution.
    """

    mount_position: tuple[float, float, float] = (0.16, 0.0, 0.03)
    mount_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    channels: int = 96
    vertical_fov: tuple[float, float] = (math.radians(-50.0), math.radians(-8.0))
    azimuths: int = 9
    horizontal_fov: float = math.radians(30.0)
    min_range: float = 0.05
    max_range: float = 2.5
    noise_std: float = 0.005
    march_step: float = 0.004

    def __post_init__(self) -> None:
        as_float_array("LidarConfig.mount_position", self.mount_position, (3,))
        as_float_array("LidarConfig.mount_rpy", self.mount_rpy, (3,))
        fov = as_float_array("LidarConfig.vertical_fov", self.vertical_fov, (2,))
        if not fov[0] <= fov[1]:
            raise InvalidInputError(
                f"LidarConfig.vertical_fov must be (low, high), got {tuple(fov)}"
            )
        for name in ("channels", "azimuths"):
            positive_int(f"LidarConfig.{name}", getattr(self, name))
        finite_scalar("LidarConfig.horizontal_fov", self.horizontal_fov, nonneg=True)
        finite_scalar("LidarConfig.noise_std", self.noise_std, nonneg=True)
        finite_scalar("LidarConfig.march_step", self.march_step, positive=True)
        lo = finite_scalar("LidarConfig.min_range", self.min_range, nonneg=True)
        hi = finite_scalar("LidarConfig.max_range", self.max_range, positive=True)
        if not lo < hi:
            raise InvalidInputError(f"LidarConfig.min_range {lo} must be below max_range {hi}")


#: The march's stretch [m] (:meth:`Lidar._march_start`), and how many it looks at at a time.
_STRETCH, _STRETCHES = 0.04, 5


@kernel
def _start_pass(
    T: KernelArrays,
    origin: FloatArray,
    dirs: FloatArray,
    s: FloatArray,
    step: float,
    top: float,
    ahead: FloatArray,
    cell: float,
    grid: FloatArray,
    start: NDArray[np.intp],
) -> None:
    """:meth:`Lidar._march_start_numpy` ray by ray, in its arithmetic: each ray from where it
    sinks to the terrain's ``top``, in stretches (``ahead``: numpy's ``size · arange(6)``)
    until the pyramid's bound (:func:`~hexplan.terrain.batch.box_max`) over one may reach
    it; ``grid`` the map (:func:`_grid`). Into ``start`` (rays,)."""
    S = s.shape[0]
    s0, s_last = s[0], s[S - 1]
    x0, x1, y0, y1 = grid[5], grid[6], grid[7], grid[8]
    o0, o1, o2 = origin[0], origin[1], origin[2]
    for r in range(dirs.shape[0]):
        dx, dy, dz = dirs[r, 0], dirs[r, 1], dirs[r, 2]
        first = float(S)
        if dz < 0:
            reach = (o2 - top) / -dz
        else:
            reach = 0.0 if o2 <= top else math.inf
        t_now = max(reach, s0)
        while t_now <= s_last:
            found = False
            for m in range(_STRETCHES):
                ta, tb = t_now + ahead[m], t_now + ahead[m + 1]
                ax, ay, az = o0 + ta * dx, o1 + ta * dy, o2 + ta * dz
                bx, by, bz = o0 + tb * dx, o1 + tb * dy, o2 + tb * dz
                lo0, lo1 = min(ax, bx) - cell, min(ay, by) - cell
                hi0, hi1 = max(ax, bx) + cell, max(ay, by) + cell
                bound = box_max(T, 0, lo0, lo1, hi0, hi1)
                if min(az, bz) <= bound:
                    sink = (az - bound) / -dz if dz < 0 else 0.0
                    t0 = ta + min(max(sink, 0.0), _STRETCH)
                    first = math.floor((t0 - s0) / step) - 2
                    found = True
                    break
            if found:
                break
            t_now = t_now + ahead[_STRETCHES]
        px, py = o0 + s0 * dx, o1 + s0 * dy
        if not (px >= x0 and px <= x1 and py >= y0 and py <= y1):
            first = 0.0  # off the map at the first sample: marched from there
        start[r] = int(min(max(first, 0.0), float(S)))


@kernel
def _march_pass(
    heights: FloatArray,
    grid: FloatArray,
    origin: FloatArray,
    dirs: FloatArray,
    start: NDArray[np.intp],
    s: FloatArray,
    sub: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
) -> bool:
    """:meth:`Lidar._brackets_numpy` ray by ray, in its arithmetic: each ray's samples in
    numpy's blocks (16, 32, then 64) from ``start``, to the first off the map or under the
    surface; a sample above the surface but under its cell's highest corner (a suspect) looked
    at finely (``sub``: 17 offsets), the nearest crossing kept. ``grid``: the map's nx, ny,
    origin x and y, resolution and (x0, x1, y0, y1). Into ``lo`` and ``hi`` (rays,): each
    ray's bracket of its first crossing (0 and inf where none). False where two of a ray's
    suspects cross at the same nearest sample from different ones before it: numpy's sort
    keeps one of them by an order of its own, so numpy marches."""
    nx, ny, ox, oy, res = int(grid[0]), int(grid[1]), grid[2], grid[3], grid[4]
    x0, x1, y0, y1 = grid[5], grid[6], grid[7], grid[8]
    S = s.shape[0]
    o0, o1, o2 = origin[0], origin[1], origin[2]
    for r in range(dirs.shape[0]):
        lo[r], hi[r] = 0.0, math.inf
        st = start[r]
        dx, dy, dz = dirs[r, 0], dirs[r, 1], dirs[r, 2]
        k0 = 0
        while st < S and k0 < S:
            block = min(16 << min(k0 // 16, 2), 64)
            ended = False  # a sample under the ground, or off the map (or past the last)
            near, near_lo, tied = math.inf, 0.0, False  # the suspects' nearest crossing
            for q in range(block):
                k = min(st + k0 + q, S)
                if k >= S:
                    ended = True
                    break
                t = s[k]
                px, py, pz = o0 + t * dx, o1 + t * dy, o2 + t * dz
                if not (px >= x0 and px <= x1 and py >= y0 and py <= y1):
                    ended = True
                    break
                surface, corner = surface_and_top(heights, 0, nx, ny, ox, oy, res, px, py)
                if pz <= surface:
                    ended = True
                    if k > 0:  # (a ray under ground at min_range returns nothing)
                        hi[r], lo[r] = s[k], s[k - 1]
                    break
                if pz <= corner:  # a suspect: the first fine sample under, after one above
                    before = 0.0
                    for m in range(sub.shape[0]):
                        tm = t + sub[m]
                        qx, qy, qz = o0 + tm * dx, o1 + tm * dy, o2 + tm * dz
                        on_map = qx >= x0 and qx <= x1 and qy >= y0 and qy <= y1
                        if m > 0 and on_map:
                            if qz <= bilinear_clamped(heights, 0, nx, ny, ox, oy, res, qx, qy):
                                if tm < near:
                                    near, near_lo, tied = tm, before, False
                                elif tm == near and before != near_lo:
                                    tied = True
                                break
                        before = tm
            if near < hi[r]:
                if tied:
                    return False
                hi[r], lo[r] = near, near_lo
            if ended or math.isfinite(hi[r]):
                break
            k0 += block
    return True


@kernel
def _bisect_pass(
    heights: FloatArray,
    grid: FloatArray,
    origin: FloatArray,
    dirs: FloatArray,
    rays: NDArray[np.intp],
    lo: FloatArray,
    hi: FloatArray,
    out: FloatArray,
) -> None:
    """:meth:`Lidar._ranges_numpy` ray by ray: twelve halvings of each bracket (``lo``,
    ``hi`` (n,) of the ``rays``), the midpoint under the surface or not, into ``out`` (n,)."""
    nx, ny, ox, oy, res = int(grid[0]), int(grid[1]), grid[2], grid[3], grid[4]
    o0, o1, o2 = origin[0], origin[1], origin[2]
    for q in range(rays.shape[0]):
        r = rays[q]
        a, b = lo[q], hi[q]
        dx, dy, dz = dirs[r, 0], dirs[r, 1], dirs[r, 2]
        for _ in range(12):
            mid = 0.5 * (a + b)
            px, py, pz = o0 + mid * dx, o1 + mid * dy, o2 + mid * dz
            if pz <= bilinear_clamped(heights, 0, nx, ny, ox, oy, res, px, py):
                b = mid
            else:
                a = mid
        out[q] = 0.5 * (a + b)


def _grid(terrain: Terrain) -> FloatArray:
    """The passes' map: nx, ny, origin x and y, resolution, then (x0, x1, y0, y1)."""
    (x0, x1), (y0, y1) = terrain.x_range, terrain.y_range
    nx, ny = terrain.shape
    return np.array([nx, ny, *terrain.origin, terrain.resolution, x0, x1, y0, y1], dtype=float)


class Lidar:
    """Casts the configured rays against a :class:`Terrain`; seeded noise."""

    def __init__(
        self, config: LidarConfig | None = None, *, seed: int | np.random.Generator | None = 0
    ):
        self.config = config or LidarConfig()
        c = self.config
        el = np.linspace(c.vertical_fov[0], c.vertical_fov[1], c.channels)
        az = (
            np.linspace(-c.horizontal_fov / 2, c.horizontal_fov / 2, c.azimuths)
            if c.azimuths > 1
            else np.zeros(1)
        )
        E, A = np.meshgrid(el, az, indexing="ij")
        d_sensor = np.stack((np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)), -1).reshape(
            -1, 3
        )
        R = rotation_from_rpy(c.mount_rpy)
        self._dirs_body = d_sensor @ R.T  # (R, 3)
        self._channel = np.repeat(np.arange(c.channels), len(az))
        self._origin_body = np.array(c.mount_position, dtype=float)
        self._steps = np.arange(c.min_range, c.max_range + c.march_step, c.march_step)
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)

    @property
    def ray_count(self) -> int:
        return len(self._dirs_body)

    def _brackets(
        self, terrain: Terrain, origin: FloatArray, dirs: FloatArray, start: NDArray[np.intp]
    ) -> tuple[FloatArray, FloatArray]:
        """Each ray's bracket (lo, hi) [m] of its first ground crossing, marched from its
        sample ``start`` (hi = inf where none): :func:`_march_pass`, or numpy's march
        (:meth:`_brackets_numpy`) where the pass cannot say."""
        lo, hi = np.empty(len(dirs)), np.empty(len(dirs))
        sub = np.linspace(-1.0, 1.0, 17) * self.config.march_step
        h = terrain.heights.reshape(-1)
        if _march_pass(h, _grid(terrain), origin, dirs, start, self._steps, sub, lo, hi):
            return lo, hi
        return self._brackets_numpy(terrain, origin, dirs, start)

    def _brackets_numpy(
        self, terrain: Terrain, origin: FloatArray, dirs: FloatArray, start: NDArray[np.intp]
    ) -> tuple[FloatArray, FloatArray]:
        """:meth:`_brackets` in numpy, all rays a block of samples at a time: the reading
        :func:`_march_pass` is held to."""
        s = self._steps
        step = self.config.march_step
        n_rays = len(dirs)
        # bracket (lo, hi) of each ray's first ground crossing; hi = inf while none is found
        lo = np.zeros(n_rays)
        hi = np.full(n_rays, np.inf)
        active = np.flatnonzero(start < len(s))
        sub = np.linspace(-1.0, 1.0, 17)[None, :] * step  # fine samples around a suspect one
        s_end = np.append(s, np.inf)  # index len(s): past the last sample, off the map
        k0 = 0
        while k0 < len(s):
            # short blocks first: most rays, started near the ground, hit within a few samples
            block = min(16 << min(k0 // 16, 2), 64)  # 16, 32, 64, 64, ... samples
            rel = np.arange(block)
            kk = np.minimum(start[active, None] + (k0 + rel), len(s))  # (A, B) sample indices
            k0 += block
            sk = s_end[kk]
            skf = np.where(np.isfinite(sk), sk, 0.0)
            px, py, pz = (origin[c] + skf * dirs[active, c, None] for c in range(3))
            # a sample above the surface but under its cell's highest corner may sit beside an
            # edge the ray clips between two samples (suspect): look there finely
            inside, below, suspect = terrain.ground_tests(px, py, pz)
            inside &= kk < len(s)
            below &= inside
            suspect &= inside
            out_at = np.where((~inside).any(axis=1), np.argmax(~inside, axis=1), block + 1)
            hit_at = np.where(below.any(axis=1), np.argmax(below, axis=1), block + 1)
            got = hit_at < out_at
            rows = np.flatnonzero(got)
            k = kk[rows, hit_at[rows]]
            ok = k > 0  # a ray already under ground at min_range returns nothing
            hi[active[rows[ok]]] = s[k[ok]]
            lo[active[rows[ok]]] = s[k[ok] - 1]
            if suspect.any():
                ri, ci = np.nonzero(suspect & (rel[None, :] < np.minimum(hit_at, out_at)[:, None]))
                if len(ri):
                    t = sk[ri, ci][:, None] + sub  # (S, 17)
                    Q = origin + t[..., None] * dirs[active[ri], None, :]
                    q_in = terrain.contains(Q[..., 0], Q[..., 1])
                    q_below = q_in & (Q[..., 2] <= terrain._bilinear(Q[..., 0], Q[..., 1]))
                    q_below[:, 0] = False  # need a sample above before the first one below
                    has = q_below.any(axis=1)
                    first = np.argmax(q_below, axis=1)
                    ray = active[ri[has]]
                    t_hi = t[has, first[has]]
                    t_lo = t[has, first[has] - 1]
                    better = t_hi < hi[ray]
                    # several suspects of one ray: keep the nearest crossing
                    order = np.argsort(-t_hi[better])
                    hi[ray[better][order]] = t_hi[better][order]
                    lo[ray[better][order]] = t_lo[better][order]
            done = got | (out_at <= block) | np.isfinite(hi[active])
            active = active[~done]
            if len(active) == 0:
                break
        return lo, hi

    @staticmethod
    def _ranges(
        terrain: Terrain,
        origin: FloatArray,
        dirs: FloatArray,
        rays: NDArray[np.intp],
        lo: FloatArray,
        hi: FloatArray,
    ) -> FloatArray:
        """The ``rays``' ranges [m]: their brackets ``lo``, ``hi`` halved twelve times
        (:func:`_bisect_pass`)."""
        out = np.empty(len(rays))
        h = terrain.heights.reshape(-1)
        _bisect_pass(h, _grid(terrain), origin, dirs, rays, lo, hi, out)
        return out

    @staticmethod
    def _ranges_numpy(
        terrain: Terrain,
        origin: FloatArray,
        dirs: FloatArray,
        rays: NDArray[np.intp],
        lo: FloatArray,
        hi: FloatArray,
    ) -> FloatArray:
        """:meth:`_ranges` in numpy: the reading :func:`_bisect_pass` is held to."""
        o, d = origin, dirs[rays]
        for _ in range(12):  # bisection: 4 mm / 4096 ≈ 1 µm
            mid = 0.5 * (lo + hi)
            p = o + mid[:, None] * d
            under = p[:, 2] <= terrain._bilinear(p[:, 0], p[:, 1])
            hi = np.where(under, mid, hi)
            lo = np.where(under, lo, mid)
        out: FloatArray = 0.5 * (lo + hi)
        return out

    def _march_start(
        self, terrain: Terrain, origin: FloatArray, dirs: FloatArray
    ) -> NDArray[np.intp]:
        """Per ray, the first march sample worth testing (len(steps) where none is): see
        :meth:`_march_start_numpy`, whose numbers :func:`_start_pass` gives ray by ray."""
        start = np.empty(len(dirs), dtype=np.intp)
        ahead: FloatArray = _STRETCH * np.arange(_STRETCHES + 1.0)  # numpy's reading's
        _start_pass(
            terrain.batch().arrays, origin, dirs, self._steps, self.config.march_step,
            terrain.max_height(), ahead, terrain.resolution, _grid(terrain), start,
        )  # fmt: skip
        return start

    def _march_start_numpy(self, terrain: Terrain, origin: FloatArray, dirs: FloatArray) -> Any:
        """Per ray, the first march sample worth testing (len(steps) where none is), in
        numpy: the reading :func:`_start_pass` is held to.

        No sample above the surface's highest point around it can be under ground or beside
        an edge. Each ray first goes down to the terrain's highest point, then on in stretches
        of 4 cm, each skipped while its lowest point stays above the highest point of the
        terrain within a cell of it (:meth:`~Terrain.max_height_in`); marching starts two
        samples before the ray sinks to that height in the first stretch that may reach the
        ground. The samples tested are the same ones, so are the hits. A ray that starts off
        the map is marched from its first sample.
        """
        s, step, size, cell = self._steps, self.config.march_step, _STRETCH, terrain.resolution
        top = terrain.max_height()
        dz = dirs[:, 2]
        start = np.full(len(dirs), float(len(s)))
        with np.errstate(divide="ignore", invalid="ignore"):
            reach = np.where(dz < 0, (origin[2] - top) / -dz, np.where(origin[2] <= top, 0, np.inf))
            t_now = np.maximum(reach, s[0])
            todo = np.flatnonzero(t_now <= s[-1])
            t_now = t_now[todo]
            ahead = size * np.arange(_STRETCHES + 1)  # five stretches at a time
            while len(todo):
                t = t_now[:, None] + ahead
                P = origin + t[..., None] * dirs[todo, None, :]  # (T, 6, 3)
                low = np.minimum(P[:, :-1, 2], P[:, 1:, 2])
                a, b = P[:, :-1, :2], P[:, 1:, :2]
                bound = terrain.max_height_in(np.minimum(a, b) - cell, np.maximum(a, b) + cell)
                may = low <= bound
                found = may.any(axis=1)
                f = np.argmax(may, axis=1)
                rows = np.flatnonzero(found)
                fr = f[rows]
                sink = np.where(
                    dz[todo[rows]] < 0,
                    (P[rows, fr, 2] - bound[rows, fr]) / -dz[todo[rows]],
                    0.0,
                )
                t0 = t[rows, fr] + np.clip(sink, 0.0, size)
                start[todo[rows]] = np.floor((t0 - s[0]) / step) - 2
                t_now = t[:, -1]
                go = ~found & (t_now <= s[-1])
                todo, t_now = todo[go], t_now[go]
        start = np.where(terrain.contains(*(origin[:2] + s[0] * dirs[:, :2]).T), start, 0)
        return np.clip(start, 0, len(s)).astype(np.intp)

    def scan(self, terrain: Terrain, body: BodyPose) -> PointCloud:
        """One scan from ``body`` (world pose): the first ground hit of every ray, body frame."""
        origin = body.points_to_world(self._origin_body)
        dirs = self._dirs_body @ body.rotation.T  # world
        step = self.config.march_step
        lo, hi = self._brackets(terrain, origin, dirs, self._march_start(terrain, origin, dirs))
        rays = np.flatnonzero(np.isfinite(hi) & (lo >= self.config.min_range - step))
        o, d = origin, dirs[rays]
        rng_m = self._ranges(terrain, origin, dirs, rays, lo[rays], hi[rays])
        if self.config.noise_std > 0:
            rng_m = rng_m + self.rng.normal(0.0, self.config.noise_std, size=rng_m.shape)
        keep = (rng_m >= self.config.min_range) & (rng_m <= self.config.max_range)
        pts_world = o + rng_m[keep, None] * d[keep]
        return PointCloud(
            body.points_to_body(pts_world), self._channel[rays[keep]], self._origin_body
        )
