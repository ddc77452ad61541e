"""The quasi-static gait simulator: executes GaitActions on a Terrain, fast, without physics.

One step: the swing legs lift, travel along their swing paths and land on their footholds
while the body moves from its pose to one centred over the new footholds (following the
terrain's slope); the stance feet stay put. The step checks the support polygon's margin at
both ends of the body's motion (the margin is concave over the polygon, so the ends bound it),
every leg's reach along the motion, the lower legs against the terrain along the swing paths
(eq. 18 by default, FCL on request), and the body's clearance. It reports the next state, or
what went wrong. This is what learning trains on and what the classical planner is scored on.

Departure from DESIGN.md's import table: ``hexplan.sim`` imports ``hexplan.phase`` here (the
posture optimizer, margins and GaitAction); ``phase`` never imports ``sim``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import Literal, Protocol

import numpy as np

from hexplan._validation import FloatArray
from hexplan.errors import InvalidInputError
from hexplan.model.geometry import BodyPose
from hexplan.model.hexapod import NOMINAL_BODY_HEIGHT, Hexapod
from hexplan.phase.action import GaitAction
from hexplan.phase.posture import PostureConfig, PostureOptimizer
from hexplan.phase.stability import GRAVITY, static_stability_margin
from hexplan.phase.swing import SwingConfig, swing_path
from hexplan.terrain.collision import LegTerrainCollision, segment_collision
from hexplan.terrain.foothold import FootholdGridBuilder, FootholdGrids
from hexplan.terrain.surface import Terrain

__all__ = [
    "FALL_MARGIN",
    "Outcome",
    "QuasiStaticConfig",
    "QuasiStaticSimulator",
    "RobotState",
    "StepPlanner",
    "StepResult",
    "Walk",
]


#: The margin below which training, evaluation and the GaitPlanner call a step a fall [m]
#: (``QuasiStaticConfig`` itself defaults to 0: a plain kinematic check).
FALL_MARGIN = 0.002


class Outcome(Enum):
    OK = "ok"
    REACHED = "reached"  # the body passed the target
    FELL = "fell"  # stability margin below the required
    COLLIDED = "collided"  # a leg or the body met the terrain
    OUT_OF_REACH = "out_of_reach"  # a foot could not be reached within the joint limits
    MOTION_ERROR = "motion_error"  # the action itself is invalid (no foothold, off the map)

    @property
    def failed(self) -> bool:
        return self not in (Outcome.OK, Outcome.REACHED)


@dataclass(frozen=True, slots=True, eq=False)
class RobotState:
    """Where the robot is: body pose, the six feet in the world [m], joint angles [rad]."""

    body: BodyPose
    feet: FloatArray
    q: FloatArray
    steps: int = 0


@dataclass(slots=True)
class StepResult:
    """The outcome of one gait step (mutable result).

    Attributes:
        state: The new state (the old one when the step failed).
        outcome: What happened.
        margin: Least static stability margin during the step [m].
        progress: Body travel along +x [m].
        reason: Detail when the step failed.
    """

    state: RobotState
    outcome: Outcome
    margin: float
    progress: float = 0.0
    reason: str = ""
    body_path: tuple[BodyPose, ...] = field(default_factory=tuple)
    action: GaitAction | None = None


class StepPlanner(Protocol):
    """What :meth:`QuasiStaticSimulator.walk` drives: one action per call, or None."""

    def plan(
        self,
        grids: FootholdGrids,
        feet: FloatArray,
        body: BodyPose,
        *,
        check: Callable[[GaitAction], bool] | None = None,
    ) -> GaitAction | None: ...


@dataclass(slots=True)
class Walk:
    """A walk: every step's result in order, how it ended and why."""

    results: list[StepResult]
    outcome: Outcome
    state: RobotState
    reason: str = ""

    @property
    def success(self) -> bool:
        return self.outcome is Outcome.REACHED

    @property
    def min_margin(self) -> float:
        return min((r.margin for r in self.results), default=math.nan)


@dataclass(frozen=True, slots=True)
class QuasiStaticConfig:
    """Simulator settings.

    Attributes:
        body_height: Body height above the mean foothold [m].
        required_margin: A margin below this is a fall [m].
        posture: ``"when_needed"`` runs the posture optimizer only when the plain body motion
            leaves less than ``posture_margin``; ``"always"``; ``"never"``.
        posture_margin: See ``posture`` [m].
        collision: ``"segment"`` (eq. 18, no set-up cost), ``"fcl"`` (capsules, a BVH per
            terrain) or ``"none"``.
        swing: Swing path shape.
        target_x: The body reaching this x [m] ends the run (REACHED).
        max_pitch: Largest body pitch and roll when following the terrain [rad].
    """

    body_height: float = NOMINAL_BODY_HEIGHT
    required_margin: float = 0.0
    posture: Literal["when_needed", "always", "never"] = "when_needed"
    posture_margin: float = 0.015
    collision: Literal["segment", "fcl", "none"] = "segment"
    swing: SwingConfig = field(default_factory=SwingConfig)
    target_x: float = math.inf
    max_pitch: float = math.radians(35)


class QuasiStaticSimulator:
    """Kinematic gait steps on one terrain (build once per terrain; step many times)."""

    def __init__(
        self,
        robot: Hexapod,
        terrain: Terrain,
        config: QuasiStaticConfig | None = None,
        *,
        grids: FootholdGridBuilder | None = None,
    ) -> None:
        self.robot = robot
        self.terrain = terrain
        self.config = config or QuasiStaticConfig()
        self.grid_builder = grids or FootholdGridBuilder(robot)
        self.foot_radius = max(leg.foot_radius for leg in robot.geometry.legs)
        self._fcl = LegTerrainCollision(robot, terrain) if self.config.collision == "fcl" else None
        self._posture: PostureOptimizer | None = None
        self._nominal = robot.neutral_feet_in_body(self.config.body_height)
        g = robot.geometry
        gx, gy = np.meshgrid([-0.5, 0.0, 0.5], [-0.5, 0.0, 0.5], indexing="ij")
        self._underside = np.column_stack(
            (gx.ravel() * g.body_length, gy.ravel() * g.body_width, np.full(9, -g.body_height / 2))
        )  # a 3×3 grid of points on the body's bottom face, body frame

    # ------------------------------------------------------------------ states
    def reset(self, x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> RobotState:
        """Standing on the terrain at (x, y): feet at their nominal places, on the ground."""
        body = BodyPose(position=(x, y, 0.0), rpy=(0.0, 0.0, yaw))
        feet = body.points_to_world(self._nominal)
        feet[:, 2] = self.terrain.height_at(feet[:, 0], feet[:, 1]) + self.foot_radius
        body = self.body_over(feet, yaw)
        sol = self.robot.inverse_kinematics(feet, body)
        if not sol.all_reachable:
            raise InvalidInputError(
                f"cannot stand at x = {x} m: legs {np.flatnonzero(~sol.reachable)} out of reach"
            )
        return RobotState(body, feet, sol.q, 0)

    def grids(self, state: RobotState, rng: np.random.Generator) -> FootholdGrids:
        """Foothold grids around the body (perfect perception of the true terrain)."""
        return self.grid_builder.from_terrain(self.terrain, state.body, rng)

    def body_over(self, feet: FloatArray, yaw: float) -> BodyPose:
        """The body pose centred over ``feet``: ``body_height`` straight above their centroid,
        pitched and rolled to the plane through them (clipped to ``max_pitch``)."""
        c = feet.mean(axis=0)
        X = np.column_stack((np.ones(6), feet[:, 0] - c[0], feet[:, 1] - c[1]))
        coef, *_ = np.linalg.lstsq(X, feet[:, 2], rcond=None)
        gx, gy = float(coef[1]), float(coef[2])
        lim = self.config.max_pitch
        cy, sy = math.cos(yaw), math.sin(yaw)
        along, across = cy * gx + sy * gy, -sy * gx + cy * gy
        pitch = float(np.clip(-math.atan(along), -lim, lim))
        roll = float(np.clip(math.atan(across), -lim, lim))
        # straight above the feet's centroid (the foothold grids are centred the same way)
        ground = c - np.array([0.0, 0.0, self.foot_radius])
        return BodyPose(
            position=ground + np.array([0.0, 0.0, self.config.body_height]), rpy=(roll, pitch, yaw)
        )

    # ------------------------------------------------------------------ a step
    def resolve(
        self, state: RobotState, action: GaitAction, grids: FootholdGrids | None
    ) -> FloatArray | str:
        """The six feet after the step (world), or why the action cannot be carried out."""
        feet = state.feet.copy()
        for leg in action.phase.swing_legs:
            if action.footholds is not None:
                p = action.footholds[leg]
                if not np.all(np.isfinite(p)):
                    return f"leg {leg}: foothold {p} is not finite"
            else:
                if grids is None:
                    return "a cell action needs foothold grids"
                i, j = action.cells[leg]  # type: ignore[misc]
                n = grids.cells
                if not (0 <= i < n and 0 <= j < n):
                    return f"leg {leg}: cell ({i}, {j}) is outside the {n}×{n} grid"
                if not grids.valid[leg, i, j]:
                    return f"leg {leg}: cell ({i}, {j}) has no foothold candidate"
                p = grids.M[leg, :, i, j] + np.array([0.0, 0.0, self.foot_radius])
            if not self.terrain.contains(p[0], p[1]):
                return f"leg {leg}: foothold ({p[0]:.3f}, {p[1]:.3f}) is off the terrain"
            feet[leg] = p
        return feet

    def step(
        self, state: RobotState, action: GaitAction, grids: FootholdGrids | None = None
    ) -> StepResult:
        """Carry out one gait step; the state is unchanged when it fails."""
        cfg = self.config
        support = np.array(action.phase.support)
        resolved = self.resolve(state, action, grids)
        if isinstance(resolved, str):
            return StepResult(state, Outcome.MOTION_ERROR, -math.inf, reason=resolved)
        new_feet = resolved
        yaw = float(state.body.rpy[2])
        A = state.body
        B = self.body_over(new_feet, yaw)
        com = self._com
        m_a = static_stability_margin(com(A), state.feet, support, GRAVITY)
        m_b = static_stability_margin(com(B), state.feet, support, GRAVITY)
        if cfg.posture != "never" and (
            cfg.posture == "always" or min(m_a, m_b) < cfg.posture_margin
        ):
            opt = self._posture_optimizer()
            res = opt.solve(state.feet, support, B, ground_height=None)
            if res.margin > m_b:
                B, m_b = res.pose, res.margin
        margin = min(m_a, m_b)
        path = (A, self._between(A, B, 0.5), B)
        if margin < cfg.required_margin:
            return StepResult(
                state,
                Outcome.FELL,
                margin,
                reason=f"support margin {margin:.4f} m while the legs {action.phase.swing_legs} swing",
                body_path=path,
            )
        # reach of the stance legs along the body's motion
        for pose in path:
            sol = self.robot.inverse_kinematics(state.feet, pose)
            if not sol.reachable[support].all():
                bad = [int(i) for i in np.flatnonzero(~sol.reachable & support)]
                return StepResult(
                    state,
                    Outcome.OUT_OF_REACH,
                    margin,
                    reason=f"stance legs {bad}: {[sol.reasons[i] for i in bad]}",
                    body_path=path,
                )
        # the swing paths: reach and lower-leg collision at every sample
        swing = action.phase.swing_legs
        paths = {
            leg: swing_path(state.feet[leg], new_feet[leg], self.terrain, cfg.swing)[1]
            for leg in swing
        }
        n = max(cfg.swing.samples, 5)
        # every sample at once: feet in the interpolated body frames, one batched IK
        ts = np.linspace(0.0, 1.0, n)
        P = A.position + ts[:, None] * (B.position - A.position)  # (n, 3)
        rpys = A.rpy + ts[:, None] * (B.rpy - A.rpy)
        feet_k = np.broadcast_to(state.feet, (n, 6, 3)).copy()
        for leg in swing:
            feet_k[:, leg] = paths[leg]
        poses = [BodyPose(position=P[k], rpy=rpys[k]) for k in range(n)]
        in_body = np.stack([poses[k].points_to_body(feet_k[k]) for k in range(n)])
        sol = self.robot.inverse_kinematics_batch(in_body)
        if not sol.all_reachable:
            k = int(np.flatnonzero(~sol.reachable.all(axis=1))[0])
            bad = [int(i) for i in np.flatnonzero(~sol.reachable[k])]
            return StepResult(
                state,
                Outcome.OUT_OF_REACH,
                margin,
                reason=f"legs {bad} at swing sample {k}: unreachable",
                body_path=path,
            )
        if cfg.collision != "none":
            for k in range(n):
                hit = self._collides(sol.q[k], poses[k])
                if hit.any():
                    return StepResult(
                        state,
                        Outcome.COLLIDED,
                        margin,
                        reason=f"legs {[int(i) for i in np.flatnonzero(hit)]} touch the terrain at swing sample {k}",
                        body_path=path,
                    )
        # the body's underside against the terrain below it
        under = B.points_to_world(self._underside)
        ground = self.terrain.height_at(under[:, 0], under[:, 1], outside="nan")
        gap = under[:, 2] - ground
        if np.nanmin(gap) < 0.0:
            return StepResult(
                state,
                Outcome.COLLIDED,
                margin,
                reason=f"the body's underside is {-float(np.nanmin(gap)):.3f} m into the terrain",
                body_path=path,
            )
        q_new = self.robot.inverse_kinematics(new_feet, B).q
        m_all = static_stability_margin(com(B), new_feet, np.ones(6, dtype=bool), GRAVITY)
        margin = min(margin, m_all)
        new = RobotState(B, new_feet, q_new, state.steps + 1)
        outcome = Outcome.REACHED if B.position[0] >= cfg.target_x else Outcome.OK
        return StepResult(
            new, outcome, margin, float(B.position[0] - A.position[0]), body_path=path
        )

    def walk(
        self,
        planner: StepPlanner,
        state: RobotState,
        rng: np.random.Generator,
        *,
        max_steps: int = 200,
        on_step: Callable[[int, StepResult], None] | None = None,
    ) -> Walk:
        """Let ``planner`` walk from ``state``: each step it plans on the foothold grids, with
        this simulator's pure :meth:`step` as its feasibility check, and the step is taken.
        Ends when the target is reached, a step fails, no action passes, or ``max_steps``."""
        results: list[StepResult] = []
        for k in range(max_steps):
            grids = self.grids(state, rng)

            def check(a: GaitAction, s: RobotState = state, g: FootholdGrids = grids) -> bool:
                return not self.step(s, a, g).outcome.failed

            action = planner.plan(grids, state.feet, state.body, check=check)
            if action is None:
                return Walk(
                    results,
                    Outcome.MOTION_ERROR,
                    state,
                    f"no feasible action at x = {state.body.position[0]:.2f} m",
                )
            res = self.step(state, action, grids)
            results.append(res)
            if on_step is not None:
                on_step(k, res)
            if res.outcome.failed:
                return Walk(results, res.outcome, state, res.reason)
            state = res.state
            if res.outcome is Outcome.REACHED:
                return Walk(results, res.outcome, state)
        return Walk(
            results,
            Outcome.OK,
            state,
            f"step limit ({max_steps}) at x = {state.body.position[0]:.2f} m",
        )

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _com(body: BodyPose) -> FloatArray:
        return body.position  # the body's centre; legs are light and symmetric

    @staticmethod
    def _between(a: BodyPose, b: BodyPose, t: float) -> BodyPose:
        return BodyPose(
            position=a.position + t * (b.position - a.position), rpy=a.rpy + t * (b.rpy - a.rpy)
        )

    def _collides(self, q: FloatArray, body: BodyPose) -> np.ndarray:
        if self.config.collision == "none":
            return np.zeros(6, dtype=bool)
        if self._fcl is not None:
            return self._fcl.check(q, body, distance=False).colliding
        return segment_collision(self.robot, self.terrain, q, body)

    def _posture_optimizer(self) -> PostureOptimizer:
        if self._posture is None:
            self._posture = PostureOptimizer(self.robot, PostureConfig(required_margin=0.0))
        return self._posture
