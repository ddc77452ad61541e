"""Leg and body collision with the terrain: FCL capsules against the terrain BVH, and eq. 18.

Each leg is three capsules (coxa, femur, tibia; radii from the geometry). A stance foot
touches the ground on purpose, so the tibia capsule stops ``foot_exclusion`` short of the
foot centre: what is checked is the lower leg above its tip, as the paper's §2.3.3 does.
The FCL objects are built once per checker and moved on every call.

FCL tests a capsule against the terrain's surface (its triangles). Before asking it,
:class:`LegTerrainCollision` samples each capsule's axis against the triangles' own heights
(:func:`mesh_height`): an axis point within the radius above the surface has that surface
point inside the capsule, which FCL would find (at some 17 µs a query for a tibia deep in a
riser), and an axis point under the surface has the capsule in the ground. Either is a hit
without FCL. So a capsule buried whole counts as touching, which FCL's surface test alone
would not find.

A leg's clearance (:meth:`LegTerrainCollision.check`'s ``distance``) is measured here too:
the least distance from its links' axes to the triangles, less their radii
(:func:`_clearance`, exact to round-off). FCL's distance queries took some 150 µs a link on
a 4 m terrain, and their GJK stops up to 0.2 mm long of the distance; FCL still measures a
link over no part of the map.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from hexplan._jit import helper, kernel
from hexplan._validation import FloatArray, as_float_array
from hexplan.errors import InvalidInputError
from hexplan.model.geometry import BodyPose
from hexplan.model.hexapod import Hexapod
from hexplan.terrain._fcl import FclShape, FclTerrain
from hexplan.terrain.batch import (
    KernelArrays,
    TerrainBatch,
    box_max,
    cells_around,
    cells_max,
    samples_inside,
    terrain_row,
)
from hexplan.terrain.surface import Terrain, mesh_height

__all__ = [
    "CollisionReport",
    "LegTerrainCollision",
    "default_foot_exclusion",
    "leg_collision_batch",
    "leg_penetration_batch",
    "segment_collision",
    "segment_collision_batch",
]

LINKS = ("coxa", "femur", "tibia")


@dataclass(slots=True)
class CollisionReport:
    """Per-leg result of a collision check.

    Attributes:
        colliding: (6,) whether any checked link of the leg touches the terrain.
        distance: (6,) smallest clearance of the leg's links to the terrain [m]; ≤ 0 when
            colliding; NaN when distances were not asked for.
        links: (6, 3) which of coxa, femur, tibia collide.
    """

    colliding: NDArray[np.bool_]
    distance: FloatArray
    links: NDArray[np.bool_]

    @property
    def any(self) -> bool:
        return bool(self.colliding.any())


def default_foot_exclusion(robot: Hexapod) -> float:
    """Length of the tibia's tip left out of collision checks [m]: the foot sphere's diameter
    plus the tibia radius, so that a foot standing on the ground does not count."""
    g = robot.geometry
    return 2 * max(leg.foot_radius for leg in g.legs) + max(leg.tibia_radius for leg in g.legs)


@helper
def _capsule_pose(a: FloatArray, b: FloatArray, pose: FloatArray) -> None:
    """The pose (7,) of the capsule from a to b (3,): ``0.5 * (a + b)``, then
    :func:`~hexplan.terrain._fcl.quaternion_z_to` of ``d / max(norm(d), 1e-12)`` for
    d = b − a, numpy's norm of three (its dot product: the squares summed in order)."""
    dx, dy, dz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    L = max(math.sqrt((dx * dx + dy * dy) + dz * dz), 1e-12)
    ux, uy, uz = dx / L, dy / L, dz / L
    for c in range(3):
        pose[c] = 0.5 * (a[c] + b[c])
    w = 1.0 + uz
    if w < 1e-9:  # the axis along -z: half a revolution about x
        pose[3], pose[4], pose[5], pose[6] = 0.0, 1.0, 0.0, 0.0
        return
    n = math.sqrt((w * w + ux * ux) + uy * uy)
    pose[3], pose[4], pose[5], pose[6] = w / n, -uy / n, ux / n, 0.0


@kernel
def _fcl_capsules(
    jp: FloatArray,
    exclusion: float,
    radius: FloatArray,
    links: NDArray[np.intp],
    T: KernelArrays,
    broad: bool,
    pts: FloatArray,
    need: NDArray[np.bool_],
    pose: FloatArray,
    hit: NDArray[np.bool_],
) -> int:
    """The capsules' end points pts (6, 4, 3) of legs whose joints are jp (6, 4, 3) in the
    world [m] (the tibia stopped ``exclusion`` short of the foot); hit (6, 3): which of
    ``links`` touch for certain (:func:`_certain_hit`); need (6, 3): which others the narrow
    phase must test. With ``broad``, a link goes only where its capsule's lowest point lies
    at or below the highest terrain under its box (first for the whole leg, at its widest
    radius): elsewhere no link can touch. Without, every one of ``links``. Each needed
    link's capsule pose into pose (6, 3, 7): its centre, and the quaternion (w, x, y, z)
    turning +z onto its axis (:func:`~hexplan.terrain._fcl.quaternion_z_to` of the axis over
    numpy's norm, the same numbers). Returns how many links are needed."""
    needed = 0
    for i in range(6):
        for k in range(3):
            for c in range(3):
                pts[i, k, c] = jp[i, k, c]
        kx, ky, kz = jp[i, 2, 0], jp[i, 2, 1], jp[i, 2, 2]
        dx, dy, dz = jp[i, 3, 0] - kx, jp[i, 3, 1] - ky, jp[i, 3, 2] - kz
        L = math.sqrt(dx * dx + dy * dy + dz * dz)
        sc = max(L - exclusion, 1e-4) / max(L, 1e-12)
        pts[i, 3, 0], pts[i, 3, 1], pts[i, 3, 2] = kx + dx * sc, ky + dy * sc, kz + dz * sc
        for j in range(3):
            need[i, j] = False
            hit[i, j] = False
        if broad:
            r = max(max(radius[i, 0], radius[i, 1]), radius[i, 2])
            x0, x1, y0, y1, z0 = (
                pts[i, 0, 0],
                pts[i, 0, 0],
                pts[i, 0, 1],
                pts[i, 0, 1],
                pts[i, 0, 2],
            )
            for k in range(1, 4):
                x0, x1 = min(x0, pts[i, k, 0]), max(x1, pts[i, k, 0])
                y0, y1 = min(y0, pts[i, k, 1]), max(y1, pts[i, k, 1])
                z0 = min(z0, pts[i, k, 2])
            if z0 - r > cells_max(T, 0, x0 - r, y0 - r, x1 + r, y1 + r):
                continue
        for j in links:
            if broad:
                rj = radius[i, j]
                a, b = pts[i, j], pts[i, j + 1]
                top = cells_max(
                    T, 0, min(a[0], b[0]) - rj, min(a[1], b[1]) - rj,
                    max(a[0], b[0]) + rj, max(a[1], b[1]) + rj,
                )  # fmt: skip
                if min(a[2], b[2]) - rj > top:
                    continue
            if _certain_hit(T, pts[i, j], pts[i, j + 1], radius[i, j]):
                hit[i, j] = True
                continue
            need[i, j] = True
            needed += 1
            _capsule_pose(pts[i, j], pts[i, j + 1], pose[i, j])
    return needed


#: How many points along a capsule's axis :func:`_certain_hit` samples (its ends included).
AXIS_SAMPLES = 5


@helper
def _certain_hit(T: KernelArrays, a: FloatArray, b: FloatArray, r: float) -> bool:
    """Whether the capsule a→b of radius r [m] surely touches terrain 0 of ``T``: one of
    :data:`AXIS_SAMPLES` points along its axis, over the map, lies less than r (less 1 nm)
    above the surface's triangles (:func:`mesh_height`), or under them. Above, the surface
    point straight below is inside the capsule (FCL's hit); under, the capsule is in the
    ground. False says nothing: FCL decides."""
    return _least_gap(T, a, b, AXIS_SAMPLES) < r - 1e-9  # (NaN off the map: False)


@helper
def _least_gap(T: KernelArrays, a: FloatArray, b: FloatArray, n: int) -> float:
    """The least height [m] over the triangles of terrain 0 of ``T`` (:func:`mesh_height`;
    negative under them) of ``n`` points evenly along a→b, its ends included, of those over
    the map; NaN where none is."""
    offset, nx, ny, ox, oy, res, x_max, y_max = terrain_row(T[1], 0)
    least = math.nan
    for k in range(n):
        s = k / (n - 1)
        x = a[0] + s * (b[0] - a[0])
        y = a[1] + s * (b[1] - a[1])
        h = mesh_height(T[0], offset, nx, ny, ox, oy, res, x_max, y_max, x, y)
        gap = a[2] + s * (b[2] - a[2]) - h
        if gap == gap and not least <= gap:  # (NaN off the map: passed over)
            least = gap
    return least


# ---------------------------------------------------------------- clearance without FCL


@helper
def _point_triangle_sq(
    px: float, py: float, pz: float,
    ax: float, ay: float, az: float,
    bx: float, by: float, bz: float,
    cx: float, cy: float, cz: float,
) -> float:  # fmt: skip
    """The squared distance from p to the triangle abc (Ericson, *Real-Time Collision
    Detection*, §5.1.5: the closest point by the Voronoi region p lies in)."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:  # vertex a
        qx, qy, qz = ax, ay, az
    else:
        bpx, bpy, bpz = px - bx, py - by, pz - bz
        d3 = abx * bpx + aby * bpy + abz * bpz
        d4 = acx * bpx + acy * bpy + acz * bpz
        cpx, cpy, cpz = px - cx, py - cy, pz - cz
        d5 = abx * cpx + aby * cpy + abz * cpz
        d6 = acx * cpx + acy * cpy + acz * cpz
        vc = d1 * d4 - d3 * d2
        vb = d5 * d2 - d1 * d6
        va = d3 * d6 - d5 * d4
        if d3 >= 0.0 and d4 <= d3:  # vertex b
            qx, qy, qz = bx, by, bz
        elif d6 >= 0.0 and d5 <= d6:  # vertex c
            qx, qy, qz = cx, cy, cz
        elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:  # edge ab
            v = d1 / (d1 - d3)
            qx, qy, qz = ax + v * abx, ay + v * aby, az + v * abz
        elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:  # edge ac
            w = d2 / (d2 - d6)
            qx, qy, qz = ax + w * acx, ay + w * acy, az + w * acz
        elif va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:  # edge bc
            w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
            qx, qy, qz = bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz)
        else:  # the face
            denom = 1.0 / (va + vb + vc)
            v, w = vb * denom, vc * denom
            qx = ax + abx * v + acx * w
            qy = ay + aby * v + acy * w
            qz = az + abz * v + acz * w
    dx, dy, dz = px - qx, py - qy, pz - qz
    return dx * dx + dy * dy + dz * dz


@helper
def _segments_sq(
    p1x: float, p1y: float, p1z: float, q1x: float, q1y: float, q1z: float,
    p2x: float, p2y: float, p2z: float, q2x: float, q2y: float, q2z: float,
) -> float:  # fmt: skip
    """The squared distance between the segments p1q1 and p2q2 (Ericson §5.1.9)."""
    d1x, d1y, d1z = q1x - p1x, q1y - p1y, q1z - p1z
    d2x, d2y, d2z = q2x - p2x, q2y - p2y, q2z - p2z
    rx, ry, rz = p1x - p2x, p1y - p2y, p1z - p2z
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    eps = 1e-18
    if a <= eps and e <= eps:
        s = t = 0.0
    elif a <= eps:
        s, t = 0.0, min(max(f / e, 0.0), 1.0)
    else:
        c = d1x * rx + d1y * ry + d1z * rz
        if e <= eps:
            s, t = min(max(-c / a, 0.0), 1.0), 0.0
        else:
            b = d1x * d2x + d1y * d2y + d1z * d2z
            denom = a * e - b * b
            s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > 0.0 else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t, s = 0.0, min(max(-c / a, 0.0), 1.0)
            elif t > 1.0:
                t, s = 1.0, min(max((b - c) / a, 0.0), 1.0)
    dx = p1x + d1x * s - (p2x + d2x * t)
    dy = p1y + d1y * s - (p2y + d2y * t)
    dz = p1z + d1z * s - (p2z + d2z * t)
    return dx * dx + dy * dy + dz * dz


@helper
def _segment_triangle_sq(
    a: FloatArray,
    b: FloatArray,
    ux: float, uy: float, uz: float,
    vx: float, vy: float, vz: float,
    wx: float, wy: float, wz: float,
) -> float:  # fmt: skip
    """The squared distance between the segment a→b and the triangle uvw: 0 where the
    segment passes through it, else the least of its ends' distances to the triangle and
    its distances to the triangle's three edges."""
    e1x, e1y, e1z = vx - ux, vy - uy, vz - uz
    e2x, e2y, e2z = wx - ux, wy - uy, wz - uz
    nx_, ny_, nz_ = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
    sa = nx_ * (a[0] - ux) + ny_ * (a[1] - uy) + nz_ * (a[2] - uz)
    sb = nx_ * (b[0] - ux) + ny_ * (b[1] - uy) + nz_ * (b[2] - uz)
    if (sa <= 0.0 <= sb) or (sb <= 0.0 <= sa):  # the segment meets the plane: inside?
        if sa != sb:
            t = sa / (sa - sb)
            px, py, pz = (
                a[0] + t * (b[0] - a[0]),
                a[1] + t * (b[1] - a[1]),
                a[2] + t * (b[2] - a[2]),
            )
            if _point_triangle_sq(px, py, pz, ux, uy, uz, vx, vy, vz, wx, wy, wz) <= 1e-24:
                return 0.0
    d = min(
        _point_triangle_sq(a[0], a[1], a[2], ux, uy, uz, vx, vy, vz, wx, wy, wz),
        _point_triangle_sq(b[0], b[1], b[2], ux, uy, uz, vx, vy, vz, wx, wy, wz),
    )
    d = min(d, _segments_sq(a[0], a[1], a[2], b[0], b[1], b[2], ux, uy, uz, vx, vy, vz))
    d = min(d, _segments_sq(a[0], a[1], a[2], b[0], b[1], b[2], vx, vy, vz, wx, wy, wz))
    return min(d, _segments_sq(a[0], a[1], a[2], b[0], b[1], b[2], wx, wy, wz, ux, uy, uz))


@helper
def _clearance(T: KernelArrays, a: FloatArray, b: FloatArray, r: float, cap: float) -> float:
    """The clearance [m] of the capsule a→b of radius r over terrain 0 of ``T``'s triangles
    (:meth:`Terrain.triangles`), or ``cap`` where that is the less: the least distance from
    its axis to a triangle, less r; NaN where no point of the axis lies over the map (the
    caller asks FCL).

    The gap straight down from :data:`CLEARANCE_SAMPLES` points of the axis bounds it from
    above (U): only triangles within U of the axis, across the ground, can be nearer. On
    ground lower than the axis by U all over that reach, U is the distance. Else, of the
    triangles in reach, a triangle's bound from below (its cell's distance across the ground
    from the axis's box, and the height over the triangle's highest corner of the axis's
    lowest point within reach of the cell's column) passes most; the rest are measured."""
    lo0, hi0 = min(a[0], b[0]), max(a[0], b[0])
    lo1, hi1 = min(a[1], b[1]), max(a[1], b[1])
    zlow = min(a[2], b[2])
    best = cap + r
    if best < math.inf:  # all the ground within the cap's reach lower than it: the cap
        if zlow - cells_max(T, 0, lo0 - best, lo1 - best, hi0 + best, hi1 + best) >= best:
            return cap
    gap = _least_gap(T, a, b, CLEARANCE_SAMPLES)
    if gap != gap:
        return math.nan
    best = min(best, max(gap, 0.0))
    offset, _, ny, ox, oy, res, _, _ = terrain_row(T[1], 0)
    heights = T[0]
    if zlow - cells_max(T, 0, lo0 - best, lo1 - best, hi0 + best, hi1 + best) >= best:
        return best - r
    i0, i1, j0, j1 = cells_around(T, 0, lo0 - best, lo1 - best, hi0 + best, hi1 + best)
    best2 = best * best
    d0, d2 = b[0] - a[0], b[2] - a[2]
    for i in range(i0, i1):
        cx0 = ox + i * res
        gx = max(max(lo0 - (cx0 + res), cx0 - hi0), 0.0)
        if gx * gx >= best2:
            continue
        # the axis's lowest point within reach of the column along x (a nearer point must be)
        zcol = zlow
        if abs(d0) > 1e-12:
            reach = math.sqrt(best2)
            s0 = min(max((cx0 - reach - a[0]) / d0, 0.0), 1.0)
            s1 = min(max((cx0 + res + reach - a[0]) / d0, 0.0), 1.0)
            zcol = min(a[2] + s0 * d2, a[2] + s1 * d2)
        for j in range(j0, j1):
            cy0 = oy + j * res
            gy = max(max(lo1 - (cy0 + res), cy0 - hi1), 0.0)
            k00 = offset + i * ny + j
            h00, h10 = heights[k00], heights[k00 + ny]
            h01, h11 = heights[k00 + 1], heights[k00 + ny + 1]
            cx1, cy1 = cx0 + res, cy0 + res
            g2 = gx * gx + gy * gy
            gz = max(zcol - max(max(h00, h10), h11), 0.0)  # each triangle's own bound
            if g2 + gz * gz < best2:
                best2 = min(
                    best2, _segment_triangle_sq(a, b, cx0, cy0, h00, cx1, cy0, h10, cx1, cy1, h11)
                )
            gz = max(zcol - max(max(h00, h01), h11), 0.0)
            if g2 + gz * gz < best2:
                best2 = min(
                    best2, _segment_triangle_sq(a, b, cx0, cy0, h00, cx1, cy1, h11, cx0, cy1, h01)
                )
    return math.sqrt(best2) - r


#: How many points along a capsule's axis :func:`_clearance` takes its first bound from.
CLEARANCE_SAMPLES = 9


@kernel
def _clearances(
    T: KernelArrays,
    pts: FloatArray,
    links: NDArray[np.intp],
    radius: FloatArray,
    hit: NDArray[np.bool_],
    out: FloatArray,
    ask: NDArray[np.bool_],
    touching: NDArray[np.bool_],
) -> int:
    """Whether each leg touches into touching (6,): one of its links ``hit``; each leg's
    clearance into out (6,): 0 where it touches, else the least
    :func:`_clearance` of its ``links`` (capsules pts (6, 4, 3), radii radius (6, 3)), the
    lowest link first so the others stop at its figure. Into ask (6, 3): the links FCL must
    measure (over no part of the map, or clear by FCL's test but not by the triangles'
    distance: a graze). Returns how many links FCL must measure."""
    asked = 0
    for i in range(6):
        out[i] = math.inf
        for j in range(3):
            ask[i, j] = False
        touched = False
        for j in links:
            touched |= hit[i, j]
        touching[i] = touched
        if touched:
            out[i] = 0.0
            continue
        for n in range(len(links) - 1, -1, -1):  # the tibia, the thigh, the coxa
            j = links[n]
            c = _clearance(T, pts[i, j], pts[i, j + 1], radius[i, j], out[i])
            if not c > 0.0:
                ask[i, j] = True
                asked += 1
            else:
                out[i] = min(out[i], c)
    return asked


class LegTerrainCollision:
    """Collision of the robot's legs and body with one terrain.

    Args:
        robot: The robot; link radii come from its geometry.
        terrain: The terrain; its BVH is built here, once.
        foot_exclusion: Length of the tibia's tip left out [m] (default: the foot sphere's
            diameter plus the tibia radius, so a foot standing on the ground does not count).
        links: Which links to check.
    """

    def __init__(
        self,
        robot: Hexapod,
        terrain: Terrain,
        *,
        foot_exclusion: float | None = None,
        links: Sequence[str] = LINKS,
    ) -> None:
        bad = [name for name in links if name not in LINKS]
        if bad:
            raise InvalidInputError(f"links must be among {LINKS}, got {bad}")
        self.robot = robot
        self.terrain = terrain
        self.links = tuple(LINKS.index(name) for name in links)
        g = robot.geometry
        self.foot_exclusion = (
            default_foot_exclusion(robot) if foot_exclusion is None else float(foot_exclusion)
        )
        cache = terrain._cache
        if "fcl" not in cache:
            cache["fcl"] = FclTerrain(*terrain.triangles())
        self._terrain: FclTerrain = cache["fcl"]
        self._radius = np.array(
            [[leg.coxa_radius, leg.femur_radius, leg.tibia_radius] for leg in g.legs]
        )
        # one capsule object per (leg, link); the length is fixed by the geometry
        self._shapes: list[list[FclShape]] = []
        for i, leg in enumerate(g.legs):
            lengths = (leg.coxa, leg.femur, max(leg.tibia - self.foot_exclusion, 1e-4))
            self._shapes.append(
                [FclShape.capsule(float(self._radius[i, j]), lengths[j]) for j in range(3)]
            )
        self._body = FclShape.box(g.body_length, g.body_width, g.body_height)
        self._links = np.array(self.links, dtype=np.intp)
        self._heights: KernelArrays = terrain.batch().arrays

    def check(
        self, q: object, body: BodyPose | None = None, *, distance: bool = True
    ) -> CollisionReport:
        """Collision of each leg at joint angles ``q`` (6, 3) [rad] and body pose ``body``.

        ``distance=False`` skips the clearances and leaves ``distance`` NaN. The clearance
        of a link is its axis's least distance to the terrain's triangles less its radius,
        measured here (:func:`_clearance`), FCL's distance only off the map (an FCL distance
        query costs some 150 µs a link on a large terrain). A link with a point of its axis within
        its radius over the surface, or under it, touches without asking FCL (the module's
        docstring): a capsule in the ground touches, buried whole or not, and its leg's
        distance is 0.
        """
        body = body or BodyPose.identity()
        jp = self.robot.joint_positions_in_world(q, body)  # (6, 4, 3)
        pts, need = np.empty((6, 4, 3)), np.empty((6, 3), dtype=bool)
        pose, links = np.empty((6, 3, 7)), np.empty((6, 3), dtype=bool)
        # the capsules and the broad phase: a link whose lowest point lies above the highest
        # terrain under its box cannot touch; the certain hits (links); each other needed
        # capsule's pose
        needed = _fcl_capsules(
            jp, self.foot_exclusion, self._radius, self._links, self._heights, True,
            pts, need, pose, links,
        )  # fmt: skip
        for i, j in zip(*np.nonzero(need), strict=True) if needed else ():
            shape = self._shapes[i][j]
            shape.set_pose(pose[i, j, :3], pose[i, j, 3:])
            links[i, j] = shape.collides(self._terrain)
        if not distance:
            return CollisionReport(np.asarray(links.any(axis=1)), np.full(6, np.nan), links)
        dist, ask, colliding = np.empty(6), np.empty((6, 3), dtype=bool), np.empty(6, dtype=bool)
        asked = _clearances(
            self._heights, pts, self._links, self._radius, links, dist, ask, colliding
        )
        for i, j in zip(*np.nonzero(ask), strict=True) if asked else ():
            shape = self._shapes[i][j]
            _capsule_pose(pts[i, j], pts[i, j + 1], pose[i, j])
            shape.set_pose(pose[i, j, :3], pose[i, j, 3:])
            dist[i] = min(dist[i], shape.distance(self._terrain))
        return CollisionReport(colliding, dist, links)

    def check_body(self, body: BodyPose) -> tuple[bool, float]:
        """(colliding, clearance [m]) of the body box."""
        w, x, y, z = _quat_from_rpy(body.rpy)
        self._body.set_pose(np.array(body.position), (w, x, y, z))
        hit = self._body.collides(self._terrain)
        return hit, 0.0 if hit else self._body.distance(self._terrain)

    def check_path(
        self, q_path: object, bodies: BodyPose | Sequence[BodyPose]
    ) -> NDArray[np.bool_]:
        """Swept check of a sampled motion: (T, 6, 3) joint angles and one body pose or T.

        Returns (6,): whether each leg collides at any sample.
        """
        qp = as_float_array("q_path", q_path, (None, 6, 3))
        poses = [bodies] * len(qp) if isinstance(bodies, BodyPose) else list(bodies)
        if len(poses) != len(qp):
            raise InvalidInputError(f"check_path: {len(qp)} samples but {len(poses)} body poses")
        hit = np.zeros(6, dtype=bool)
        for q, b in zip(qp, poses, strict=True):
            hit |= self.check(q, b, distance=False).colliding
        return hit


def _quat_from_rpy(rpy: FloatArray) -> tuple[float, float, float, float]:
    r, p, y = (0.5 * float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return (
        float(cr * cp * cy + sr * sp * sy),
        float(sr * cp * cy - cr * sp * sy),
        float(cr * sp * cy + sr * cp * sy),
        float(cr * cp * sy - sr * sp * cy),
    )


def segment_collision(
    robot: Hexapod,
    terrain: Terrain,
    q: object,
    body: BodyPose | None = None,
    *,
    foot_exclusion: float | None = None,
) -> NDArray[np.bool_]:
    """The paper's test (eq. 18): (6,) whether terrain rises above each lower leg.

    The lower leg is the segment from the thigh end (tibia joint) to the foot, less
    ``foot_exclusion`` at the tip (as :class:`LegTerrainCollision`). Every heightfield sample
    in the square around the segment's ground projection (grown by the tibia radius) is
    compared with the segment's height at the nearest point of the projection: a sample higher
    than that, less the tibia radius, is a collision. (:func:`segment_collision_batch` for
    many configurations and terrains at once.)
    """
    qa = as_float_array("q", q, (6, 3))
    body = body or BodyPose.identity()
    jp = body.points_to_world(robot.joint_positions_in_body(qa))
    hit = segment_collision_batch(
        robot,
        terrain.batch(),
        np.zeros(1, dtype=np.intp),
        jp[None, :, 2],
        jp[None, :, 3],
        foot_exclusion=foot_exclusion,
    )
    out: NDArray[np.bool_] = hit[0]
    return out


def segment_collision_batch(
    robot: Hexapod,
    terrains: TerrainBatch,
    env: NDArray[np.intp],
    knees: FloatArray,
    feet: FloatArray,
    *,
    foot_exclusion: float | None = None,
    radius: FloatArray | None = None,
) -> NDArray[np.bool_]:
    """Eq. 18 for B configurations at once: (B, 6) whether terrain rises above a lower leg.

    Args:
        robot: Link radii and the default foot exclusion.
        terrains: The terrains; ``env`` (B,) says which one each configuration stands on.
        knees: (B, 6, 3) tibia joints in the world [m] (a segment's upper ends).
        feet: (B, 6, 3) feet in the world [m] (its lower ends).
        foot_exclusion: As :func:`segment_collision`; 0 for a segment without a foot.
        radius: (6,) the segments' radii [m]; the tibia radii by default.

    A broad phase (the terrain's max-pooled pyramid over each segment's box) leaves only the
    segments that may touch for the exact sample test.
    """
    g = robot.geometry
    excl = default_foot_exclusion(robot) if foot_exclusion is None else float(foot_exclusion)
    a = np.asarray(knees, dtype=float)
    r = (
        np.array([leg.tibia_radius for leg in g.legs])
        if radius is None
        else np.broadcast_to(np.asarray(radius, dtype=float), (6,))
    )
    return _segment_hits(terrains, env, a, _shortened(a, np.asarray(feet, dtype=float), excl), r)


def _shortened(a: FloatArray, b: FloatArray, exclusion: float) -> FloatArray:
    """Segments a→b less ``exclusion`` at b (the foot's end of a lower leg)."""
    if exclusion <= 0:
        return b
    d = b - a
    L = np.linalg.norm(d, axis=-1, keepdims=True)
    out: FloatArray = a + d * np.maximum(L - exclusion, 1e-4) / np.maximum(L, 1e-12)
    return out


class _NearSamples(NamedTuple):
    """The height samples in the boxes of the capsules a broad phase cannot clear."""

    rows: NDArray[np.intp]  # (C,) the capsules' rows and columns in the batch
    cols: NDArray[np.intp]
    inside: NDArray[np.bool_]  # (C, W, W) which window entries are samples of the box
    X: FloatArray  # (C, W, W) the samples' coordinates and heights [m]
    Y: FloatArray
    H: FloatArray
    a: FloatArray  # (C, 3) the capsules' ends
    b: FloatArray
    s: FloatArray  # (C, W, W) where along a→b each sample's nearest point over the ground is
    z: FloatArray  # (C, W, W) the segment's height there [m]
    radius: FloatArray  # (C,)


def _segment_candidates(
    terrains: TerrainBatch, env: NDArray[np.intp], a: FloatArray, b: FloatArray, r: FloatArray
) -> tuple[NDArray[np.bool_], _NearSamples | None]:
    """((B, L) whether the broad phase leaves the capsules a→b (B, L, 3) of radii r (L,) [m]
    in: the highest terrain in the capsule's box above the segment's lower end less the
    radius; the height samples in those capsules' boxes, None when there are none)."""
    lo = np.minimum(a[..., :2], b[..., :2]) - r[:, None]
    hi = np.maximum(a[..., :2], b[..., :2]) + r[:, None]
    e = np.broadcast_to(np.asarray(env, dtype=np.intp)[:, None], a.shape[:2])
    # broad phase: the segment is nowhere lower than its lower end
    bound = terrains.max_height_in(e, lo, hi)
    out: NDArray[np.bool_] = np.asarray(bound > np.minimum(a[..., 2], b[..., 2]) - r)
    if not out.any():
        return out, None
    ci, cl = np.nonzero(out)
    A, Bq = a[ci, cl], b[ci, cl]
    X, Y, H, inside = terrains.samples_in_boxes(e[ci, cl], lo[ci, cl], hi[ci, cl])
    D = Bq[:, :2] - A[:, :2]
    dd = np.einsum("ij,ij->i", D, D)
    safe = np.where(dd > 1e-12, dd, 1.0)[:, None, None]
    s = ((X - A[:, 0, None, None]) * D[:, 0, None, None]) + (Y - A[:, 1, None, None]) * D[
        :, 1, None, None
    ]
    s = np.where(dd[:, None, None] > 1e-12, np.clip(s / safe, 0.0, 1.0), 0.0)
    z_seg = A[:, 2, None, None] + s * (Bq[:, 2] - A[:, 2])[:, None, None]
    return out, _NearSamples(ci, cl, inside, X, Y, H, A, Bq, s, z_seg, r[cl])


@helper
def _capsule_hit(
    T: KernelArrays,
    t: int,
    a0: float,
    a1: float,
    a2: float,
    b0: float,
    b1: float,
    b2: float,
    r: float,
) -> bool:
    """One capsule a→b of radius r [m] on terrain ``t`` (:func:`_segment_hits`): the broad
    phase of :func:`_segment_candidates`, then its box's samples, in its arithmetic."""
    lo0, lo1 = min(a0, b0) - r, min(a1, b1) - r
    hi0, hi1 = max(a0, b0) + r, max(a1, b1) + r
    if not box_max(T, t, lo0, lo1, hi0, hi1) > min(a2, b2) - r:
        return False
    offset, _, ny, ox, oy, res, _, _ = terrain_row(T[1], t)
    heights = T[0]
    i0, i1, j0, j1 = samples_inside(T, t, lo0, lo1, hi0, hi1)
    d0, d1 = b0 - a0, b1 - a1
    dd = d0 * d0 + d1 * d1
    for i in range(i0, i1 + 1):
        x = ox + i * res
        for j in range(j0, j1 + 1):
            y = oy + j * res
            s = 0.0
            if dd > 1e-12:
                s = min(max(((x - a0) * d0 + (y - a1) * d1) / dd, 0.0), 1.0)
            if heights[offset + i * ny + j] > a2 + s * (b2 - a2) - r:
                return True
    return False


@kernel
def _capsule_hits(
    T: KernelArrays,
    env: NDArray[np.intp],
    a: FloatArray,
    b: FloatArray,
    r: FloatArray,
    out: NDArray[np.bool_],
) -> None:
    """:func:`_capsule_hit` of capsules a→b (C, 3) of radii r (C,) on terrains env (C,)
    into out (C,)."""
    for c in range(env.shape[0]):
        out[c] = _capsule_hit(
            T, env[c],
            a[c, 0], a[c, 1], a[c, 2], b[c, 0], b[c, 1], b[c, 2], r[c],
        )  # fmt: skip


def _segment_hits(
    terrains: TerrainBatch, env: NDArray[np.intp], a: FloatArray, b: FloatArray, r: FloatArray
) -> NDArray[np.bool_]:
    """(B, L) whether terrain rises into the capsules a→b (B, L, 3) of radii r (L,) [m]: every
    height sample in the capsule's box against the segment's height at the nearest point of
    its ground projection, less the radius (after :func:`_segment_candidates`' broad phase;
    compiled, :func:`_capsule_hit`)."""
    B, L = a.shape[:2]
    out = np.empty(B * L, dtype=bool)
    _capsule_hits(
        terrains.arrays,
        np.broadcast_to(terrains.check_env(env)[:, None], (B, L)).ravel(),
        np.ascontiguousarray(a, dtype=float).reshape(-1, 3),
        np.ascontiguousarray(b, dtype=float).reshape(-1, 3),
        np.ascontiguousarray(np.broadcast_to(r, (B, L)), dtype=float).ravel(),
        out,
    )  # fmt: skip
    return out.reshape(B, L)


def _segment_depths(
    terrains: TerrainBatch, env: NDArray[np.intp], a: FloatArray, b: FloatArray, r: FloatArray
) -> FloatArray:
    """(B, L) how far the terrain reaches into the capsules a→b (B, L, 3) of radii r (L,) [m]
    (negative: the gap): the radius less the smallest distance from a height sample's column
    (the terrain under the sample's height) to the segment's point nearest the sample over
    the ground. It measures sideways as well as down: a leg beside a riser comes deeper as it
    nears it. -inf where the broad phase clears the capsule."""
    out, near = _segment_candidates(terrains, env, a, b, r)
    depth = np.full(out.shape, -np.inf)
    if near is not None:
        A, Bq, s = near.a, near.b, near.s
        px = A[:, 0, None, None] + s * (Bq[:, 0] - A[:, 0])[:, None, None]
        py = A[:, 1, None, None] + s * (Bq[:, 1] - A[:, 1])[:, None, None]
        above = np.maximum(near.z - near.H, 0.0)  # the segment over the column's top
        gap = np.sqrt((near.X - px) ** 2 + (near.Y - py) ** 2 + above**2)
        depth[near.rows, near.cols] = np.where(
            near.inside, near.radius[:, None, None] - gap, -np.inf
        ).max(axis=(1, 2))
    return depth


def _leg_capsules(
    robot: Hexapod,
    terrains: TerrainBatch,
    env: NDArray[np.intp],
    joints: FloatArray,
    links: Sequence[int],
    clearance: float,
) -> list[tuple[int, NDArray[np.intp], FloatArray, FloatArray, FloatArray]]:
    """The chosen links of every leg in :func:`leg_collision_batch`'s rows as groups of
    capsules: (how many links the group holds, the rows to test them in, ends a and b
    (R, 6·links, 3), radii (6·links,)). The coxa and the thigh are tested only in the rows where one box over
    all the hips and thighs does not clear them (most stand well clear)."""
    legs = robot.geometry.legs
    names = ("coxa_radius", "femur_radius", "tibia_radius")
    excl = default_foot_exclusion(robot)
    B = len(joints)
    groups: list[tuple[list[int], NDArray[np.intp]]] = []  # links, the rows to test them in
    upper = [k for k in links if k < 2]
    if upper:
        pts = joints[:, :, min(upper) : max(upper) + 2, :].reshape(B, -1, 3)
        rad = max(getattr(leg, names[k]) for leg in legs for k in upper) + clearance
        lo, hi = pts[..., :2].min(axis=1) - rad, pts[..., :2].max(axis=1) + rad
        bound = terrains.max_height_in(env, lo, hi)
        groups.append((upper, np.flatnonzero(bound > pts[..., 2].min(axis=1) - rad)))
    if 2 in links:
        groups.append(([2], np.arange(B)))
    out = []
    for ks, rows in groups:
        if not len(rows):
            continue
        jr = joints[rows]
        # every chosen link of every leg as one (R, 6·links) batch of capsules
        a = np.concatenate([jr[..., k, :] for k in ks], axis=1)
        b = np.concatenate(
            [_shortened(jr[..., k, :], jr[..., k + 1, :], excl if k == 2 else 0.0) for k in ks],
            axis=1,
        )
        r = np.concatenate([[getattr(leg, names[k]) + clearance for leg in legs] for k in ks])
        out.append((len(ks), rows, a, b, r))
    return out


@kernel
def _legs_hit(
    T: KernelArrays,
    env: NDArray[np.intp],
    joints: FloatArray,
    radius: FloatArray,
    upper: int | np.int64,
    lower: bool | np.bool_,
    exclusion: float,
    out: NDArray[np.bool_],
) -> None:
    """:func:`leg_collision_batch` compiled, as :func:`_leg_capsules` groups its links:
    joints (B, 6, 4, 3) on terrains env (B,), radius (3, 6) each link's radius and the
    clearance; ``upper`` the upper links to test (0: none, 1: the coxa, 2: the thigh, 3:
    both), ``lower`` whether the lower legs. Into out (B, 6)."""
    first = 0 if upper & 1 else 1
    last = 1 if upper & 2 else 0
    rad = -math.inf  # one box over the chosen upper links of all six legs
    for leg in range(6):
        for k in range(first, last + 1):
            rad = max(rad, radius[k, leg])
    for row in range(env.shape[0]):
        t = env[row]
        for leg in range(6):
            out[row, leg] = False
        if upper:
            lo0 = lo1 = zmin = math.inf
            hi0 = hi1 = -math.inf
            for leg in range(6):
                for k in range(first, last + 2):
                    lo0, hi0 = min(lo0, joints[row, leg, k, 0]), max(hi0, joints[row, leg, k, 0])
                    lo1, hi1 = min(lo1, joints[row, leg, k, 1]), max(hi1, joints[row, leg, k, 1])
                    zmin = min(zmin, joints[row, leg, k, 2])
            bound = box_max(T, t, lo0 - rad, lo1 - rad, hi0 + rad, hi1 + rad)
            if bound > zmin - rad:
                for k in range(first, last + 1):
                    for leg in range(6):
                        j = joints[row, leg]
                        out[row, leg] |= _capsule_hit(
                            T, t,
                            j[k, 0], j[k, 1], j[k, 2], j[k + 1, 0], j[k + 1, 1], j[k + 1, 2],
                            radius[k, leg],
                        )  # fmt: skip
        if lower:
            for leg in range(6):
                j = joints[row, leg]
                b0, b1, b2 = j[3, 0], j[3, 1], j[3, 2]
                if exclusion > 0:  # _shortened: less the foot
                    d0, d1, d2 = b0 - j[2, 0], b1 - j[2, 1], b2 - j[2, 2]
                    L = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                    f, g = max(L - exclusion, 1e-4), max(L, 1e-12)
                    b0, b1, b2 = j[2, 0] + d0 * f / g, j[2, 1] + d1 * f / g, j[2, 2] + d2 * f / g
                out[row, leg] |= _capsule_hit(
                    T, t,
                    j[2, 0], j[2, 1], j[2, 2], b0, b1, b2, radius[2, leg],
                )  # fmt: skip


def leg_collision_batch(
    robot: Hexapod,
    terrains: TerrainBatch,
    env: NDArray[np.intp],
    joints: FloatArray,
    *,
    links: Sequence[int] = (0, 1, 2),
    clearance: float = 0.0,
) -> NDArray[np.bool_]:
    """(B, 6) whether terrain touches any link of a leg: the coxa and the thigh as capsules of
    their radii, the lower leg as in eq. 18 (less the foot). The paper checks the lower leg
    only; on a steep slope the front hips are what touches first.

    Args:
        robot: Link radii.
        terrains, env: As :func:`segment_collision_batch`.
        joints: (B, 6, 4, 3) each leg's mount, thigh joint, knee and foot in the world [m]
            (:meth:`~hexplan.model.Hexapod.joint_positions_batch`, moved to the world).
        links: Which links: 0 the coxa, 1 the thigh, 2 the lower leg.
        clearance: Gap every link must keep to the terrain [m] (added to its radius).

    The coxa and the thigh are tested only in the rows where one box over all six legs' hips
    and thighs does not clear them (most stand well clear); compiled (:func:`_legs_hit`).
    """
    j = np.ascontiguousarray(joints, dtype=float)
    if j.ndim != 4 or j.shape[1:] != (6, 4, 3):
        raise InvalidInputError(f"joints must have shape (B, 6, 4, 3), got {j.shape}")
    chosen = set(links)
    if not chosen <= {0, 1, 2}:
        raise InvalidInputError(f"links are 0 (coxa), 1 (thigh) and 2 (lower leg), got {links}")
    legs = robot.geometry.legs
    radius = np.array(
        [
            [leg.coxa_radius + clearance for leg in legs],
            [leg.femur_radius + clearance for leg in legs],
            [leg.tibia_radius + clearance for leg in legs],
        ]
    )
    e = terrains.check_env(env)
    if e.shape != (len(j),):
        raise InvalidInputError(f"{len(j)} joint sets but env has shape {e.shape}")
    out = np.empty((len(j), 6), dtype=bool)
    _legs_hit(
        terrains.arrays, e, j, radius,
        (0 in chosen) | 2 * (1 in chosen), 2 in chosen, default_foot_exclusion(robot), out,
    )  # fmt: skip
    return out


def leg_penetration_batch(
    robot: Hexapod,
    terrains: TerrainBatch,
    env: NDArray[np.intp],
    joints: FloatArray,
    *,
    links: Sequence[int] = (0, 1, 2),
    clearance: float = 0.0,
) -> FloatArray:
    """(B, 6) how far the terrain reaches into each leg [m] (negative: the leg's gap to it),
    over the chosen links of :func:`leg_collision_batch` (the same arguments): each link's
    radius and the clearance less the distance from the nearest height sample's column (the
    terrain under the sample) to the link. Finer than that check, which counts any sample in
    a link's box that rises above the link less its radius: a leg that check finds touching
    may have a gap here, and a depth above zero is always a touch there. Sideways counts as
    well as down, so a lower leg beside a riser goes deeper as it nears it. A link's depth is
    at most its radius and the clearance (a column through its axis): how far past a column
    a link has gone is not measured. -inf where the broad phase clears every link."""
    j = np.asarray(joints, dtype=float)
    e = np.asarray(env, dtype=np.intp)
    out = np.full((len(j), 6), -np.inf)
    for n, rows, a, b, r in _leg_capsules(robot, terrains, e, j, links, clearance):
        depth = _segment_depths(terrains, e[rows], a, b, r)
        out[rows] = np.maximum(out[rows], depth.reshape(len(rows), n, 6).max(axis=1))
    return out
