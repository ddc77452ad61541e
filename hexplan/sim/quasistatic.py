"""The quasi-static gait simulator: executes GaitActions on a Terrain, fast, without physics.

One step: the swing legs lift, travel along their swing paths and land on their footholds
while the body moves from its pose to one centred over the new footholds (following the
terrain's slope); the stance feet stay put. The step checks the support polygon's margin at
both ends of the body's motion (the margin is concave over the polygon, so the ends bound it),
every leg's reach along the motion, the lower legs against the terrain along the swing paths
(eq. 18 by default, FCL on request) and the hips and thighs with them, and the body's
clearance. It reports the next state, or
what went wrong. This is what learning trains on and what the classical planner is scored on.
:class:`QuasiStaticSimulator` runs the batched simulator (:mod:`hexplan.sim.batch`, the one
implementation of the step) for one robot.

Departure from DESIGN.md's import table: ``hexplan.sim`` imports ``hexplan.phase`` here (the
posture optimizer, margins and GaitAction); ``phase`` never imports ``sim``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from hexplan._validation import FloatArray, check_numbers, finite
from hexplan.errors import InvalidInputError
from hexplan.model.geometry import BodyPose
from hexplan.model.hexapod import NOMINAL_BODY_HEIGHT, Hexapod
from hexplan.phase.action import GaitAction
from hexplan.phase.posture import HOT_PATH_SOLVERS
from hexplan.phase.swing import SwingConfig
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
        body_path: The body's poses along the step (start, middle, end).
        touching: (6,) the legs the collision check found on the terrain at the step's start
            (all False where the step failed before that check).
        swing_paths: (6, S, 3) the swing feet's paths in the world [m] (the config's swing
            shape; NaN for the stance legs, and all NaN where the step failed before them).
    """

    state: RobotState
    outcome: Outcome
    margin: float
    progress: float = 0.0
    reason: str = ""
    body_path: tuple[BodyPose, ...] = field(default_factory=tuple)
    action: GaitAction | None = None
    touching: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(6, dtype=bool))
    swing_paths: FloatArray = field(default_factory=lambda: np.full((6, 0, 3), np.nan))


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
        posture_solver: The posture optimizer's QP workspace
            (:class:`~hexplan.phase.posture.PostureOptimizer`): ``"osqp"``, which trained the
            shipped policies (so training reproduces them), or ``"daqp"``, the same QP solved
            ~6× faster by an active-set method (the planner's choice).
        collision: How the lower legs are checked against the terrain: ``"segment"`` (eq. 18,
            no set-up cost), ``"fcl"`` (capsules, a BVH per terrain) or ``"none"`` (no leg
            check at all). With either check the coxa and the thigh are checked too, as
            capsules against the height samples (:func:`~hexplan.terrain.collision.
            leg_collision_batch`): on a steep slope the front hips touch first.
        leg_clearance: Gap every leg link must keep to the terrain in the collision check
            [m] (added to the link radii; the lower legs' FCL check takes none). 0 for
            training; a planner's dry run asks for a reserve against tracking error.
        touch_deepening: How much deeper a tolerated leg that stands (``tolerate`` in
            :meth:`QuasiStaticSimulator.step`) may press into the terrain during the step
            than at its start [m], by the height-sample depth
            (:func:`~hexplan.terrain.collision.leg_penetration_batch`, with either collision
            check). A leg found on the terrain at the start may stay there, but the body's
            advance may not drive it further in. ``inf``: tolerated however deep it goes.
        swing: Swing path shape.
        target_x: The body reaching this x [m] ends the run (REACHED).
        max_pitch: Largest body pitch and roll when following the terrain [rad].
    """

    body_height: float = NOMINAL_BODY_HEIGHT
    required_margin: float = 0.0
    posture: Literal["when_needed", "always", "never"] = "when_needed"
    posture_margin: float = 0.015
    posture_solver: Literal["osqp", "daqp"] = "osqp"
    collision: Literal["segment", "fcl", "none"] = "segment"
    leg_clearance: float = 0.0
    touch_deepening: float = 0.001
    swing: SwingConfig = field(default_factory=SwingConfig)
    target_x: float = math.inf
    max_pitch: float = math.radians(35)

    def __post_init__(self) -> None:
        check_numbers(self, positive=("body_height",), nonneg=("posture_margin", "max_pitch"))
        if self.posture_solver not in HOT_PATH_SOLVERS:
            raise InvalidInputError(
                f"QuasiStaticConfig.posture_solver must be one of {HOT_PATH_SOLVERS}, "
                f"got {self.posture_solver!r}"
            )
        if not (math.isfinite(self.leg_clearance) and self.leg_clearance >= 0):
            raise InvalidInputError(
                f"QuasiStaticConfig.leg_clearance must be >= 0 m, got {self.leg_clearance}"
            )
        if not self.touch_deepening >= 0:  # NaN fails too; inf is allowed
            raise InvalidInputError(
                f"QuasiStaticConfig.touch_deepening must be >= 0 m, got {self.touch_deepening}"
            )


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
        from hexplan.sim.batch import BatchQuasiStaticSimulator  # batch imports this module

        self.robot = robot
        self.terrain = terrain
        self.config = config or QuasiStaticConfig()
        self.grid_builder = grids or FootholdGridBuilder(robot)
        self.batch = BatchQuasiStaticSimulator(robot, terrain.batch(), self.config)
        self.foot_radius = self.batch.foot_radius

    # ------------------------------------------------------------------ states
    def reset(self, x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> RobotState:
        """Standing on the terrain at (x, y): feet at their nominal places, on the ground."""
        return self.batch.reset(x, y, yaw).robot_state(0)

    def grids(self, state: RobotState, rng: np.random.Generator) -> FootholdGrids:
        """Foothold grids around the body (perfect perception of the true terrain)."""
        return self.grid_builder.from_terrain(self.terrain, state.body, rng)

    def body_over(self, feet: FloatArray, yaw: float) -> BodyPose:
        """The body pose centred over ``feet``: ``body_height`` straight above their centroid,
        pitched and rolled to the plane through them (clipped to ``max_pitch``)."""
        pos, rpy = self.batch.body_over(np.asarray(feet, dtype=float)[None], np.array([yaw]))
        return BodyPose(position=pos[0], rpy=rpy[0])

    # ------------------------------------------------------------------ a step
    def resolve(
        self, state: RobotState, action: GaitAction, grids: FootholdGrids | None
    ) -> FloatArray | str:
        """The six feet after the step (world), or why the action cannot be carried out."""
        feet = state.feet.copy()
        for leg in action.phase.swing_legs:
            if action.footholds is not None:
                p = action.footholds[leg]
                if not finite(p):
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
        self,
        state: RobotState,
        action: GaitAction,
        grids: FootholdGrids | None = None,
        *,
        tolerate: Any = None,
    ) -> StepResult:
        """Carry out one gait step; the state is unchanged when it fails (the batched
        simulator's step for one robot; ``tolerate``: (6,) legs already touching the terrain
        in ``state`` (:meth:`contacts`), not held against the step while they stand, or
        ``"start"``: those the step's own check finds there, reported in
        :attr:`StepResult.touching`)."""
        resolved = self.resolve(state, action, grids)
        if isinstance(resolved, str):
            return StepResult(state, Outcome.MOTION_ERROR, -math.inf, reason=resolved)
        return self.batch.step_one(state, action.phase.support, resolved, tolerate=tolerate)

    def contacts(self, state: RobotState) -> NDArray[np.bool_]:
        """(6,) which legs touch the terrain (any link but the foot) in ``state``."""
        from hexplan.sim.batch import BatchState

        out: NDArray[np.bool_] = self.batch.contacts(BatchState.from_states([state]))[0]
        return out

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
