"""Redundancy (paper eq. 17) and the phase choice that falls back to the tripod gait.

After the swing legs land, each support leg must still have room in its workspace, along the
body's direction of motion, to carry the body through the next swing. The redundancy of a
support leg is that room: how far the body can still move along the direction (the foot moving
the other way in the body frame) before the foot leaves reach. Below a threshold for any
support leg, the phase is refused and the tripod gait is chosen (§2.3.1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from hexplan._jit import fma, kernel
from hexplan._validation import FloatArray, as_float_array
from hexplan.errors import InvalidInputError
from hexplan.model.geometry import BodyPose
from hexplan.model.hexapod import Hexapod
from hexplan.model.kinematics import _inverse_legs
from hexplan.phase.phases import GAITS, Phase

__all__ = ["choose_phase", "has_room", "redundancy"]


@kernel
def _travels(
    feet: FloatArray,
    position: FloatArray,
    R: FloatArray,
    d: FloatArray,
    steps: FloatArray,
    max_travel: float,
    kin: tuple[FloatArray, ...],
    feet_body: FloatArray,
    along: FloatArray,
    out: FloatArray,
) -> None:
    """:func:`redundancy`'s scan for closed-form legs: the feet (6, 3) in the body of pose
    (``position``, rotation ``R``) into feet_body (6, 3) (``points_to_body``'s product,
    :func:`~hexplan._jit.fma`'s chain) and the unit direction ``d`` (3,) there into along
    (3,) (``R.T @ d``, the plain sum from zero), then the feet less ``along`` times each of
    ``steps`` (S,), their inverse kinematics
    (:func:`~hexplan.model.kinematics._inverse_legs`, with :class:`LegKinematics`' arrays
    ``kin``), and per leg the step before its first miss into out (6,) (``max_travel`` where
    it misses none, 0 where it misses the first)."""
    for leg in range(6):
        v0, v1, v2 = (
            feet[leg, 0] - position[0],
            feet[leg, 1] - position[1],
            feet[leg, 2] - position[2],
        )
        for j in range(3):
            feet_body[leg, j] = fma(v2, R[2, j], fma(v1, R[1, j], fma(v0, R[0, j], 0.0)))
    for j in range(3):
        along[j] = ((0.0 + R[0, j] * d[0]) + R[1, j] * d[1]) + R[2, j] * d[2]
    S = steps.shape[0]
    batch = np.empty((S, 6, 3))
    for k in range(S):
        for leg in range(6):
            for j in range(3):
                batch[k, leg, j] = feet_body[leg, j] - along[j] * steps[k]
    q, status = np.empty((S, 6, 3)), np.empty((S, 6), dtype=np.int8)
    mounts, cos_yaw, sin_yaw, lengths, ff, tt, ft2, lower, upper, lo_tol, up_tol = kin
    _inverse_legs(
        batch, mounts, cos_yaw, sin_yaw, lengths, ff, tt, ft2, lower, upper, lo_tol, up_tol, q,
        status,
    )  # fmt: skip
    for leg in range(6):
        travel = 0.0
        if status[0, leg] == 0:
            travel = max_travel
            for k in range(1, S):
                if status[k, leg] != 0:
                    travel = steps[k - 1]
                    break
        out[leg] = travel


def redundancy(
    robot: Hexapod,
    feet: Any,
    body: BodyPose,
    direction: Any = (1.0, 0.0, 0.0),
    *,
    max_travel: float = 0.3,  # [m]
    resolution: float = 0.002,  # [m]
) -> FloatArray:
    """(6,) travel left to each foot [m]: how far the body can move along ``direction``
    (world frame) with the foot fixed before the leg's IK fails. 0 if already out of reach."""
    f = as_float_array("feet", feet, (6, 3))
    d = as_float_array("direction", direction, (3,))
    n = math.sqrt(d.dot(d))  # np.linalg.norm's own sum and root, without its dispatch
    if n < 1e-9:
        raise InvalidInputError("direction must be a nonzero vector")
    d = d / n
    steps = np.arange(0.0, max_travel + resolution, resolution)
    # the body moves along d: each foot moves by −d in the body (rotation unchanged)
    if robot.analytic:  # the feet in the body, the scan and its closed-form IK in one pass
        travel = np.empty(6)
        _travels(
            f, body.position, body.rotation, d, steps, float(max_travel), robot._kin.ik_arrays,
            np.empty((6, 3)), np.empty(3), travel,
        )  # fmt: skip
        return travel
    feet_body = body.points_to_body(f)
    along = body.rotation.T @ d
    shift = along[None, :] * steps[:, None]  # (S, 3)
    batch = feet_body[None, :, :] - shift[:, None, :]  # (S, 6, 3)
    ok = robot.inverse_kinematics_batch(batch).reachable  # (S, 6)
    # per leg: the last sample before the first it cannot reach (all reached: max_travel)
    first_bad = np.argmax(~ok, axis=0)
    travel = np.where(ok.all(axis=0), max_travel, steps[first_bad - 1])
    out: FloatArray = np.where(ok[0], travel, 0.0)
    return out


def has_room(
    robot: Hexapod,
    feet: Any,
    body: BodyPose,
    legs: Sequence[int],
    threshold: float,
    direction: Any = (1.0, 0.0, 0.0),
    *,
    max_travel: float = 0.3,  # [m]
    resolution: float = 0.002,  # [m]
) -> bool:
    """Whether every leg of ``legs`` keeps at least ``threshold`` [m] of redundancy: the
    answer of ``min(redundancy(...)[legs]) >= threshold`` from a scan that stops one sample
    past the threshold (its samples are the first of the full scan's: a leg that leaves reach
    within them gets the same value, one that does not has more than the threshold either
    way), about a quarter of the cost at the planners' 20 mm."""
    travel = min(threshold + resolution, max_travel)
    red = redundancy(robot, feet, body, direction, max_travel=travel, resolution=resolution)
    return all(red[i] >= threshold for i in legs)


def choose_phase(
    robot: Hexapod,
    candidates: Sequence[Phase],
    feet_after: Sequence[Any],
    body: BodyPose,
    direction: Any = (1.0, 0.0, 0.0),
    *,
    threshold: float = 0.03,  # [m] the room a support leg needs for the next swing
    fallback: Phase | None = None,
) -> tuple[Phase, FloatArray]:
    """The first candidate whose support legs all keep at least ``threshold`` of redundancy
    once its swing legs land at ``feet_after[k]`` (6, 3); else the tripod phase (eq. 17).

    Returns the phase and the redundancy of its legs.
    """
    if len(candidates) != len(feet_after):
        raise InvalidInputError(
            f"{len(candidates)} candidate phases but {len(feet_after)} foot sets"
        )
    for phase, feet in zip(candidates, feet_after, strict=True):
        red = redundancy(robot, feet, body, direction)
        if all(red[i] >= threshold for i in phase.support_legs):
            return phase, red
    tripod = fallback or GAITS["tripod"][0]
    return tripod, redundancy(
        robot, feet_after[0] if feet_after else np.zeros((6, 3)), body, direction
    )
