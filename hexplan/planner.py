"""GaitPlanner: DESIGN.md's planning cycle end to end, and the closed loop that drives a backend.

One cycle (:meth:`GaitPlanner.plan_step`): a lidar scan at the body pose → the terrain
feature (paper §2.1) → foothold grids → an action from the planner in charge (the shipped
policy for the recognized terrain kind, the tripod gait on flat ground as the paper's §2.3.2,
or the classical free-gait planner, or the plain tripod gait) → feasibility on the
quasi-static simulator's dry-run step (reach, stability margin with the posture QP, lower-leg
collision) with the redundancy rule (eq. 17) → fallbacks (the tripod gait, then the classical
planner) → the body path and swing paths → joint trajectories by inverse kinematics.

:meth:`GaitPlanner.run` drives a :class:`~hexplan.model.backend.JointBackend` closed-loop:
every gait step is planned from the measured body pose and feet (``observe``), its joint
trajectory is sent one control period at a time, and the episode record keeps the time series
(body pose, margin, phases, footholds) and what happened.
"""

from __future__ import annotations

import functools
import math
import time
from collections import Counter, deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from hexplan._jit import fma, helper, kernel
from hexplan._validation import (
    FloatArray,
    all_finite,
    as_float_array,
    check_numbers,
    finite,
    finite_scalar,
    positive_int,
)
from hexplan.errors import InvalidInputError
from hexplan.model.backend import JointBackend
from hexplan.model.geometry import BodyPose, BodyPoses, rotation_into
from hexplan.model.hexapod import Hexapod
from hexplan.phase.action import GaitAction
from hexplan.phase.free_gait import FreeGaitPlanner
from hexplan.phase.redundancy import has_room, redundancy
from hexplan.phase.swing import SwingConfig, swing_paths
from hexplan.phase.tripod import TripodPlanner
from hexplan.sim.quasistatic import (
    FALL_MARGIN,
    QuasiStaticConfig,
    QuasiStaticSimulator,
    RobotState,
    StepResult,
)
from hexplan.terrain.elevation import ElevationMap
from hexplan.terrain.features import TerrainFeature, TerrainFeatureExtractor, TerrainKind
from hexplan.terrain.foothold import FootholdGrids
from hexplan.terrain.lidar import Lidar, LidarConfig, PointCloud
from hexplan.terrain.surface import Footing, Terrain

__all__ = ["REFUSALS", "Episode", "GaitPlanner", "GaitPlannerConfig", "StepPlan", "check_elevation"]

PlannerName = Literal["learned", "classical", "tripod"]


#: Why the planner refused a policy step (Episode.refusals' keys; a failed dry run is
#: ``"dry run: <outcome>"``).
REFUSED_NO_STEP = "no phase passed the dry run"
REFUSED_MARGIN = "margin below accept_margin"
REFUSED_STALL = "stalled"
REFUSED_REDUNDANCY = "redundancy (eq. 17)"
REFUSED_EDGE = "foothold at an edge"
REFUSED_LIFT = "a support leg could not lift"
REFUSED_PIT = "a foot in a trench"
REFUSED_HANG = "a support foot hangs"
REFUSALS = (
    REFUSED_NO_STEP,
    REFUSED_MARGIN,
    REFUSED_STALL,
    REFUSED_REDUNDANCY,
    REFUSED_EDGE,
    REFUSED_LIFT,
    REFUSED_PIT,
    REFUSED_HANG,
    "dry run",
)


#: The learned planner's steering back to its path by default: the most the foothold grids
#: move across the heading in a step [m] (:attr:`GaitPlannerConfig.steer_shift`)
STEER_SHIFT = 0.01


@dataclass(frozen=True, slots=True)
class GaitPlannerConfig:
    """Planner settings.

    Attributes:
        planner: Who chooses the actions: ``"learned"`` (the shipped policy of the recognized
            terrain kind; the tripod gait on flat ground), ``"classical"`` or ``"tripod"``.
        step_time: Duration of one gait step [s].
        control_period: Time between joint targets [s] (the backend's period).
        redundancy_threshold: Room each support leg must keep (eq. 17) [m]; a learned
            action below it falls back to the tripod gait.
        sim: Feasibility settings (the quasi-static simulator's dry-run step). Its swing
            shape is the one walked: here the foot comes straight down over the last
            quarter of its swing (``SwingConfig.set_down``; training keeps the plain shape),
            and the posture QP is solved by the DAQP workspace (training keeps OSQP's; both
            solve the same QP).
        lidar: The body's lidar.
        fallback: Try the tripod gait, then the classical planner, when the chosen action
            does not pass the feasibility check.
        accept_margin: A learned action must keep at least this static margin [m] (the
            policies were trained to keep it above zero; the planner asks for a reserve).
        stall_progress, stall_steps: A learned action that moves the body less than
            ``stall_progress`` [m] after ``stall_steps`` such steps in a row gives way to the
            fallbacks (a greedy policy can settle on a step that goes nowhere).
        stall_window: A learned action also gives way when the policy chose the last
            ``stall_window`` steps and the measured body went less than ``stall_progress``
            [m] forward over them (0: off). Each of those steps can plan progress while the
            body rocks in place: in pybullet the slope policy's middle-legs step did so for
            up to eight steps, while a standing rear foot crept back over a trench's rim.
        handover_steps: Once a fallback has walked in the policy's place, the fallbacks keep
            this many more steps before the policy is asked again. Handing back and forth
            every step mixes two gaits' foot sequences: on the 33° slope in pybullet the
            feet then fell behind the body until no planner could step forward.
        handover_to: Which fallback is tried first while it keeps the steps (the other
            second); the step the policy was refused in tries the tripod gait first (eq. 17).
            In pybullet (20 seeds per terrain) "classical" did no better overall.
        handover_on: The refusals (of :data:`REFUSALS`) after which the fallbacks keep the
            next ``handover_steps``: a policy that stalls or runs out of workspace tends to
            again, while after a one-off refusal (a thin margin, an infeasible step) it is
            asked again at once. Handing over after every refusal crossed the mixed course
            in pybullet 6 times in 20, after these two 13.
        edge_tolerance, edge_radius: The learned planner refuses a step (the policy's, or
            the tripod gait's in its place) that puts a foot where the ground within
            ``edge_radius`` [m] departs more than ``edge_tolerance`` [m] from a plane
            (:meth:`~hexplan.terrain.Terrain.unevenness`): a foot on a trench's or a step's
            edge slips off in physics. A slope is a plane; its foot's kink is 6 mm. The
            classical planner's search (``planner="classical"``, and the learned planner's
            classical fallback), which picks flat footholds itself, first searches among the
            steps that make ``stall_progress`` without a foot at a riser's base (an edge
            where the ground rises beside the foot: such a foot cannot lift, its lower leg
            meets the riser), then (the last resort) among all; ``edge_tolerance = inf``
            turns both rules off.
        riser_behind: Whether that first search counts a riser behind a foot too (a foot
            set down a step has its riser behind it), or only one in front of it along the
            body's heading. None: the learned planner's fallback counts it, the classical
            planner does not. In pybullet (seeds 0–99) the classical planner counting it
            ended 4 step downs of 100 at the edge with no feasible step or a lower leg
            touching (it walks every step, each front foot's set-down included), and the
            learned planner's fallback not counting it let a front lower leg touch a
            drop's lip on 3 mixed courses of 100.
        lift_height: The learned planner refuses a step (the policy's, or the tripod gait's
            in its place) after which a support leg could not raise its foot this far [m]
            (straight up, inverse kinematics at the landed body pose). The redundancy rule
            looks along the direction of motion only; a leg folded against a joint limit
            can still have room there while it can neither swing nor carry the body much
            further, and in pybullet such a leg held the walk at a step down until the body
            slid back. The classical fallback is not refused; 0 turns the rule off.
        pit_depth, pit_reach: The learned planner refuses a step (the policy's, or the tripod
            gait's in its place) that puts a foot more than ``pit_depth`` [m] below the
            ground on both sides of it within ``pit_reach`` [m] along the heading
            (:meth:`~hexplan.terrain.Terrain.pit_depth`): in a trench shallow enough to reach
            the bottom of (the mixed course's 0.10-0.15 m). Feet go on the rims, as the
            paper has it; in pybullet a foot set in such a trench caught on its wall and the
            lower leg then touched the rim. The classical planner's first search keeps out
            of trenches too, its last resort does not; ``pit_depth = inf`` turns the rule off.
        hang_height: A measured foot more than this [m] above the highest ground within its
            radius (its sphere's bottom above the ground) hangs: it carries nothing. The
            learned planner refuses a step (the policy's, or the tripod gait's in its place)
            that keeps such a foot as a support, and the classical planner's first search
            swings it too; its last resort does not. In pybullet a rear foot set on a
            trench's far rim slid back over the trench and hung there, still planned as a
            support, until its leg touched. 0.1 m lies above the steps' 80 mm: at 25 mm the
            rule also fired on feet reaching down a step, and two step-down runs of 100 then
            ended with no feasible step. ``hang_height = inf`` turns the rule off.
        limit_slack: When no step is feasible from the measured state and a leg's measured
            joints lie past their limits by at most this [rad] (servo compliance; in
            pybullet a coxa stood 7e-5 rad past), the cycle is planned once more with that
            leg at its limits, its foot where they put it. Measured past a limit, the foot
            is out of inverse kinematics' reach: no step can lift it, and the three runs of
            seeds 0–99 that ended with no feasible step ended so. 0 turns it off.
        riser_radius, riser_height: The learned planner's policies choose among the cells
            off a riser's base on the planner's terrain (the ground within ``riser_radius``
            [m] departs from a plane and rises above the foot, each by more than
            ``riser_height`` [m]; :attr:`~hexplan.rl.env.GaitEnvConfig.riser_radius`), as
            they do in ``hexplan evaluate``; 0 turns it off (the plain mask).
        mask_edges: The learned planner's policies choose among the cells whose candidate
            is off an edge: the edge rule (``edge_tolerance`` within ``edge_radius``, a
            square off the map included) as a mask (:meth:`TerrainBatch.edge_cells
            <hexplan.terrain.batch.TerrainBatch.edge_cells>`), so that the policy's best
            step off the edges is the one tried, not its best step, which the rule would
            refuse and hand to the fallbacks; a leg whose every cell is at an edge is
            given them all back. Off by default: in pybullet the policies then chose 49–70 %
            of the steps instead of 21–49 %, but the learned planner crossed 498 runs of 500
            on seeds 0–99 (500 without), 250 of 250 on seeds 100–149 (249) and 98 of 100 on
            its own scans' map (100): docs/validation.md.
        steer_shift, steer_lookahead, steer_lane, steer_band: Steering back to the path
            (:meth:`GaitPlanner.run`'s ``path_y``: the line along x through the start)
            while the body is at least ``steer_band`` [m] off it (0: always). The foothold
            grids move across the heading by ``advance · sin(θ − ψ)`` [m], at most
            ``steer_shift``, where ψ is the body's heading, θ the direction from the body to
            the path's point ``steer_lookahead`` [m] ahead of it, and ``advance`` (0.05 m)
            the classical planner's and the tripod gait's aim ahead of a grid's centre; and
            a policy's swing feet keep to the cells whose candidate lies within
            ``steer_lane`` [m] across the heading of their moved grid's centre
            (:attr:`GaitPolicy.lane
            <hexplan.rl.policy.GaitPolicy.lane>`). Every planner then sets its feet, and the
            body follows them, toward the path. The policies' reward weighs only progress
            along x, and the slope policy sets its feet to the right: unsteered, the learned
            planner's body ended 0.28-0.33 m off the path on the 33° slope in pybullet.
            Within a band every step is as it would be without steering. ``steer_shift``
            None (the default): :data:`STEER_SHIFT` (0.01 m) for the learned planner, whose
            body then kept within 15-25 mm of the path at the median in pybullet (its
            largest 0.26-0.35 m unsteered on the slope), crossing 498 runs of 500 on seeds
            0-99 (500 unsteered) and 250 of 250 on seeds 100-149 (249); off for the
            classical planner and the tripod gait, which keep near the path by themselves
            (the classical planner steered crossed 496 runs of 500, against 498). 0 turns
            it off; a band of 0.05 m did no better (docs/validation.md, "Steering back to
            the path"). :meth:`GaitPlanner.run`'s episode records the largest distance off
            the path either way (:attr:`Episode.max_off_path`).
    """

    planner: PlannerName = "learned"
    step_time: float = 0.6
    control_period: float = 0.02
    redundancy_threshold: float = 0.02
    sim: QuasiStaticConfig = field(
        default_factory=lambda: QuasiStaticConfig(
            required_margin=FALL_MARGIN, swing=SwingConfig(set_down=0.25), posture_solver="daqp"
        )
    )
    lidar: LidarConfig = field(default_factory=LidarConfig)
    fallback: bool = True
    accept_margin: float = 0.03
    stall_progress: float = 0.003
    stall_steps: int = 2
    stall_window: int = 2
    handover_steps: int = 6
    handover_to: Literal["tripod", "classical"] = "tripod"
    handover_on: tuple[str, ...] = (REFUSED_STALL, REFUSED_REDUNDANCY)
    edge_tolerance: float = 0.01
    edge_radius: float = 0.03
    riser_behind: bool | None = None
    lift_height: float = 0.02
    pit_depth: float = 0.03
    pit_reach: float = 0.12
    hang_height: float = 0.10
    limit_slack: float = 0.01
    riser_radius: float = 0.05
    riser_height: float = 0.01
    mask_edges: bool = False
    steer_shift: float | None = None
    steer_lookahead: float = 0.5
    steer_lane: float = 0.01
    steer_band: float = 0.0

    @property
    def steering(self) -> float:
        """The steering's shift in effect [m]: ``steer_shift``, or where it is None
        :data:`STEER_SHIFT` for the learned planner and 0 (off) for the others."""
        if self.steer_shift is not None:
            return self.steer_shift
        return STEER_SHIFT if self.planner == "learned" else 0.0

    def __post_init__(self) -> None:
        check_numbers(self, counts0=("stall_steps", "stall_window", "handover_steps"))
        if self.planner not in ("learned", "classical", "tripod"):
            raise InvalidInputError(
                f"planner must be 'learned', 'classical' or 'tripod', got {self.planner!r}"
            )
        unknown = [r for r in self.handover_on if r not in REFUSALS]
        if unknown:
            raise InvalidInputError(
                f"GaitPlannerConfig.handover_on: unknown refusals {unknown}; expected of {REFUSALS}"
            )
        if not isinstance(self.mask_edges, bool):
            raise InvalidInputError(
                f"GaitPlannerConfig.mask_edges must be True or False, got {self.mask_edges!r}"
            )
        if self.riser_behind not in (None, True, False):
            raise InvalidInputError(
                f"GaitPlannerConfig.riser_behind must be None, True or False, got "
                f"{self.riser_behind!r}"
            )
        if not (self.edge_tolerance >= 0 and self.edge_radius > 0):
            raise InvalidInputError(
                "GaitPlannerConfig needs edge_tolerance >= 0 and edge_radius > 0 [m]"
            )
        if not (math.isfinite(self.lift_height) and self.lift_height >= 0):
            raise InvalidInputError(
                f"GaitPlannerConfig.lift_height must be a length >= 0 [m], got {self.lift_height}"
            )
        if not (self.pit_depth > 0 and math.isfinite(self.pit_reach) and self.pit_reach > 0):
            raise InvalidInputError(
                "GaitPlannerConfig needs pit_depth > 0 (inf: off) and a finite pit_reach > 0 [m]"
            )
        if not self.hang_height > 0:
            raise InvalidInputError(
                f"GaitPlannerConfig.hang_height must be > 0 m (inf: off), got {self.hang_height}"
            )
        if not self.steer_lane > 0:
            raise InvalidInputError(
                f"GaitPlannerConfig.steer_lane must be > 0 m (inf: off), got {self.steer_lane}"
            )
        if self.steer_shift is not None:
            finite_scalar("GaitPlannerConfig.steer_shift [m]", self.steer_shift, nonneg=True)
        for name in ("riser_radius", "riser_height", "steer_band"):
            finite_scalar(f"GaitPlannerConfig.{name} [m]", getattr(self, name), nonneg=True)
        finite_scalar("GaitPlannerConfig.steer_lookahead [m]", self.steer_lookahead, positive=True)
        if not (math.isfinite(self.limit_slack) and self.limit_slack >= 0):
            raise InvalidInputError(
                f"GaitPlannerConfig.limit_slack must be an angle >= 0 [rad], got {self.limit_slack}"
            )
        if not (self.step_time > 0 and 0 < self.control_period <= self.step_time):
            raise InvalidInputError(
                "GaitPlannerConfig needs step_time > 0 and 0 < control_period <= step_time"
            )


@dataclass(frozen=True, slots=True, eq=False)
class StepPlan:
    """One planned gait step.

    Attributes:
        action: The phase and footholds.
        chosen_by: Which planner chose it (``"learned:slope"``, ``"tripod"``,
            ``"tripod (fallback)"``, ``"classical (fallback)"``...).
        feature: The terrain feature recognized before planning (None: nothing yet).
        margin: Least static stability margin of the step [m] (from the dry run).
        times: (K,) sample times from the step's start [s].
        body: (K,) planned body poses (their arrays, each pose made when read).
        feet: (K, 6, 3) planned feet in the world [m].
        q: (K, 6, 3) joint targets [rad].
        dry_run: The quasi-static step that accepted it.
        tolerated: Legs the feasibility check found on the terrain before the step (from
            the measured state), not held against it while they stand.
        at_limits: Legs measured a hair past their joint limits, planned from the limits
            (:attr:`GaitPlannerConfig.limit_slack`; no step was feasible otherwise).
    """

    action: GaitAction
    chosen_by: str
    feature: TerrainFeature | None
    margin: float
    times: FloatArray
    body: BodyPoses
    feet: FloatArray
    q: FloatArray
    dry_run: StepResult
    tolerated: tuple[int, ...] = ()
    at_limits: tuple[int, ...] = ()


@dataclass(slots=True)
class Episode:
    """What a run did: time series and events (mutable record).

    Attributes:
        success: The target was reached with the margin above zero throughout.
        reason: How it ended.
        t, body, margin: Time [s], measured body pose, planned margin of the step in progress [m].
        phases: Per gait step, its 6-bit phase string and who chose it.
        footholds: Per gait step, the (6, 3) feet it planned.
        events: Text events with their times (fallbacks, recognitions, the ending).
        refusals: How often the policy's step was refused, by reason (learned planner).
        path_y: The path's line y = path_y [m] along x (:meth:`GaitPlanner.run`'s).
    """

    success: bool = False
    reason: str = ""
    t: list[float] = field(default_factory=list)
    body: list[BodyPose] = field(default_factory=list)
    margin: list[float] = field(default_factory=list)
    phases: list[tuple[str, str]] = field(default_factory=list)
    footholds: list[FloatArray] = field(default_factory=list)
    features: list[str] = field(default_factory=list)
    events: list[tuple[float, str]] = field(default_factory=list)
    step_index: list[int] = field(default_factory=list)  # where each gait step begins in t/body
    refusals: Counter[str] = field(default_factory=Counter)
    path_y: float = 0.0

    @property
    def min_margin(self) -> float:
        return min(self.margin, default=math.nan)

    @property
    def max_tilt(self) -> float:
        """Largest body roll or pitch [rad]."""
        return max((max(abs(b.rpy[0]), abs(b.rpy[1])) for b in self.body), default=0.0)

    @property
    def max_off_path(self) -> float:
        """The body's largest distance across the path [m] (from the line y = path_y)."""
        return max((abs(float(b.position[1]) - self.path_y) for b in self.body), default=0.0)

    @property
    def distance(self) -> float:
        return float(self.body[-1].position[0] - self.body[0].position[0]) if self.body else 0.0


def _check_state(state: RobotState, cloud: object) -> None:
    """Raise with a clear message unless ``state`` is a RobotState with finite (6, 3) feet and
    joints and ``cloud`` a PointCloud or None (the compiled check first: one pass each)."""
    if not isinstance(state, RobotState):
        raise InvalidInputError(f"state must be a RobotState, got {type(state).__name__}")
    for name in ("feet", "q"):
        a = getattr(state, name)
        if not (
            isinstance(a, np.ndarray)
            and a.shape == (6, 3)
            and a.dtype == np.float64
            and all_finite(a.reshape(-1))
        ):
            as_float_array(f"state.{name}", a, (6, 3))  # raises, naming what is wrong
    if cloud is not None and not isinstance(cloud, PointCloud):
        raise InvalidInputError(
            f"cloud must be a PointCloud (body frame) or None, got {type(cloud).__name__}"
        )


@functools.lru_cache(maxsize=16)
def _unit_grid(n: int) -> FloatArray:
    """``np.linspace(0.0, 1.0, n)``, read-only, once per n."""
    out = np.linspace(0.0, 1.0, n)
    out.setflags(write=False)
    return out


@helper
def _interp(x: float, xp: FloatArray, fp: FloatArray) -> float:
    """``np.interp(x, xp, fp)`` for increasing xp: numpy's rules and arithmetic (its
    ``arr_interp``: the ends held, an exact knot's own value, the slope form)."""
    n = xp.shape[0]
    if math.isnan(x):
        return x
    if x < xp[0]:
        return float(fp[0])
    if x > xp[n - 1]:
        return float(fp[n - 1])
    lo, hi = 0, n  # the last j with xp[j] <= x
    while lo < hi:
        mid = (lo + hi) // 2
        if x >= xp[mid]:
            lo = mid + 1
        else:
            hi = mid
    j = lo - 1
    if j == n - 1 or xp[j] == x:
        return float(fp[j])
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    y: float = slope * (x - xp[j]) + fp[j]
    if math.isnan(y):  # NaN one way: the other
        y = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(y) and fp[j] == fp[j + 1]:
            y = fp[j]
    return y


@kernel
def _joint_targets(
    ts: FloatArray,
    knots: FloatArray,
    P: FloatArray,
    A: FloatArray,
    feet: FloatArray,
    legs: NDArray[np.intp],
    s: FloatArray,
    paths: FloatArray,
    Pt: FloatArray,
    At: FloatArray,
    F: FloatArray,
    R: FloatArray,
    in_body: FloatArray,
) -> None:
    """A step's targets at the times ts (k,) in [0, 1]: the body along its path (positions
    P and rpy A (K, 3) at ``knots`` (K,), piecewise linear) into Pt, At (k, 3) and its
    rotations into R (k, 3, 3); the feet (6, 3), the swing ``legs`` (L,) along their
    ``paths`` (L, S, 3) at ``s`` (S,), into F (k, 6, 3); and F in the body into in_body
    (k, 6, 3). numpy's ``np.interp`` per coordinate, ``rotations_from_rpy`` and
    ``(F - Pt[:, None]) @ R`` (:func:`~hexplan._jit.fma`'s chain), in one pass."""
    for t in range(ts.shape[0]):
        x = ts[t]
        for j in range(3):
            Pt[t, j] = _interp(x, knots, P[:, j])
            At[t, j] = _interp(x, knots, A[:, j])
        rotation_into(At[t, 0], At[t, 1], At[t, 2], R[t])
        for leg in range(6):
            for j in range(3):
                F[t, leg, j] = feet[leg, j]
        for i in range(legs.shape[0]):
            for j in range(3):
                F[t, legs[i], j] = _interp(x, s, paths[i, :, j])
        for leg in range(6):
            v0, v1, v2 = F[t, leg, 0] - Pt[t, 0], F[t, leg, 1] - Pt[t, 1], F[t, leg, 2] - Pt[t, 2]
            for j in range(3):
                in_body[t, leg, j] = fma(
                    v2, R[t, 2, j], fma(v1, R[t, 1, j], fma(v0, R[t, 0, j], 0.0))
                )


def _spaced(start: FloatArray, targets: FloatArray, limit: float) -> Iterable[FloatArray]:
    """``targets`` (K, 6, 3) in order, from ``start`` (6, 3), with evenly spaced targets
    before each that lies further than ``limit`` [rad] from the one before in any joint (the
    plan's own targets exactly; all of them as they are where ``limit`` is inf)."""
    if limit == math.inf:
        yield from targets
        return
    prev = np.asarray(start, dtype=float)
    for q in targets:
        far = float(np.max(np.abs(q - prev)))
        n = math.ceil(far / limit) if far > limit else 1
        for k in range(1, n):
            yield prev + (q - prev) * (k / n)
        yield q
        prev = q


def _tally(results: Iterable[StepResult]) -> tuple[str, ...]:
    """How distinct dry runs ended, the most common first: ``"50 × out_of_reach (legs
    [0])"``; those that passed but were not taken (a rule refused them) as ``"passed the
    dry run"``."""
    seen = {id(r): r for r in results}.values()
    ends = Counter(
        "passed the dry run"
        if not r.outcome.failed
        else (f"{r.outcome.value} ({r.reason})" if r.reason else r.outcome.value)
        for r in seen
    )
    return tuple(f"{n} × {what}" for what, n in ends.most_common())


_POLICY_OF = {
    TerrainKind.SLOPE: "slope",
    TerrainKind.TRENCH: "trench",
    TerrainKind.STEP_UP: "step_up",
    TerrainKind.STEP_DOWN: "step_down",
}


#: Where the recognizer's estimates are trusted [m ahead]. Nearer, a step shows too few points
#: beyond its edge and can read as a slope: the course demo's step down read as a slope from
#: 0.29 m, that slope was remembered, and its policy's refused steps left a creeping fallback
#: whose leg touched (the near bound was 0.28 m until then).
RELIABLE_RANGE = (0.32, 0.8)
#: A remembered slope's zone reaches this far past its foot, farther while pitched [m].
SLOPE_ZONE = 0.5
#: Inside a remembered feature's zone, a new feature is recorded only this far beyond that
#: feature's far edge [m].
BEYOND_ZONE = 0.2


def check_elevation(elevation: Any, scan: Any, terrain: Terrain) -> None:
    """Refuse a map :meth:`GaitPlanner.run` cannot plan on: not an
    :class:`~hexplan.terrain.ElevationMap`, no scans to build it, or another grid than the
    planner's ``terrain``."""
    if not isinstance(elevation, ElevationMap):
        raise InvalidInputError(
            f"elevation must be an ElevationMap, got {type(elevation).__name__}"
        )
    if scan is None:
        raise InvalidInputError("run(elevation=...) maps the robot's own scans: pass scan= as well")
    if elevation.shape != terrain.shape:
        raise InvalidInputError(
            f"the elevation map has {elevation.shape[0]}×{elevation.shape[1]} cells, the "
            f"planner's terrain {terrain.shape[0]}×{terrain.shape[1]} samples (build it with "
            "ElevationMap.over(the planner's terrain))"
        )


class GaitPlanner:
    """Plans gait steps on a terrain map, perceiving terrain kinds with the lidar. The map is
    the site's, known beforehand, or the one the robot's own scans build as it walks
    (:meth:`run`'s ``elevation``; :meth:`replace_terrain`).

    Args:
        robot: The robot.
        terrain: The terrain map (foothold grids and feasibility use it; the simulated lidar
            scans it where no cloud is given); for a walk on the scans' map, that map's
            :meth:`~hexplan.terrain.ElevationMap.to_terrain`.
        config: Settings.
        seed: Seeds the lidar noise and the foothold sampling.
    """

    def __init__(
        self,
        robot: Hexapod,
        terrain: Terrain,
        config: GaitPlannerConfig | None = None,
        *,
        seed: int = 0,
    ) -> None:
        self.robot = robot
        self.terrain = terrain
        self.config = config or GaitPlannerConfig()
        self.sim = QuasiStaticSimulator(robot, terrain, self.config.sim)
        self.lidar = Lidar(self.config.lidar, seed=seed)
        self.extractor = TerrainFeatureExtractor(robot)
        self.rng = np.random.default_rng(seed)
        self.tripod = TripodPlanner()
        self.classical = FreeGaitPlanner(robot)
        self._policies: dict[str, Any] = {}
        self.feature: TerrainFeature | None = None
        self.last_phase: Any = None
        self.target_x: float | None = None
        #: The path's line y = path_y [m] along x that the steering keeps to
        #: (:attr:`GaitPlannerConfig.steer_shift`); :meth:`run` sets it, None: no steering
        self.path_y: float | None = None
        self.last_plan: StepPlan | None = None
        #: When :meth:`plan_step` found no step: how its dry runs ended, worst first
        #: ("50 × out_of_reach (legs [0])", and "passed the dry run" for those the rules
        #: refused)
        self.infeasible: tuple[str, ...] = ()
        self.seen: list[tuple[TerrainKind, float, float]] = []  # (kind, x start, x end) [m]
        self._stalls = 0
        # the last stall_window planned steps: the measured body x each started from, and
        # whether the policy chose it
        self._trail: deque[tuple[float, bool]] = deque(maxlen=self.config.stall_window)
        self._handover = 0  # steps left to the fallbacks before the policy is asked again
        self._hanging = np.zeros(6, dtype=bool)  # the measured feet that hang (this cycle)
        self.refusals: Counter[str] = Counter()  # why the policy's steps were refused
        # this cycle's ground checks where each dry run's swing feet landed (by the result's
        # id, with the result)
        self._footings: dict[int, tuple[StepResult, Footing]] = {}
        # the swing paths a trajectory follows (at least 9 samples a path), and whether they
        # are not the dry run's own shape
        swing = self.config.sim.swing
        self._swing = replace(swing, samples=max(swing.samples, 9))
        self._own_swing = self._swing != swing

    def replace_terrain(self, terrain: Terrain) -> None:
        """Plan on ``terrain`` from now on: a newer map of the ground, on the grid the
        planner was built on (its shape; an :class:`~hexplan.terrain.ElevationMap` made
        :meth:`~hexplan.terrain.ElevationMap.over` that terrain gives it). The dry runs, the
        foothold grids and the rules (edges, trenches, risers, hanging feet) read the new
        map; what the planner learned of the walk so far (the features it recognized, the
        last phase) stays."""
        if not isinstance(terrain, Terrain):
            raise InvalidInputError(
                f"replace_terrain takes a Terrain, got {type(terrain).__name__}"
            )
        if terrain.shape != self.terrain.shape:
            raise InvalidInputError(
                f"the planner's terrain is a {self.terrain.shape[0]}×{self.terrain.shape[1]} "
                f"grid; the new one is {terrain.shape[0]}×{terrain.shape[1]} "
                "(build the map with ElevationMap.over(the planner's terrain))"
            )
        self.terrain = terrain
        self.sim.terrain = terrain
        self.sim.batch.replace_terrain(0, terrain)

    def policy(self, kind: str) -> Any:
        """The shipped policy for a terrain kind (loaded once)."""
        if kind not in self._policies:
            from hexplan.rl.policy import load_policy

            self._policies[kind] = load_policy(kind).warm()  # traced now, not mid-walk
        return self._policies[kind]

    # ------------------------------------------------------------------ one cycle
    def perceive(self, body: BodyPose, cloud: PointCloud | None = None) -> TerrainFeature | None:
        """One lidar scan at ``body`` (the simulated lidar's, or ``cloud``: a scan taken there
        by a real sensor, body frame) into the feature extractor; the current estimate."""
        if cloud is None:
            cloud = self.lidar.scan(self.terrain, body)
        if len(cloud.points) == 0:  # nothing in range (tipped over, or past the map's edge)
            return self.feature  # keep the last estimate; the scan history stays as it was
        self.feature = self.extractor.update(cloud, body)
        return self.feature

    def _remember(self, body: BodyPose) -> None:
        """Keep what the lidar recognized where it lies (world x), from scans at a reliable
        range: nearer than ~0.3 m a step shows too few points beyond its edge and reads as a
        slope, so features are recorded while they are still ahead and remembered after.

        A reading within 0.12 m of a remembered feature's start is that feature: the newer,
        nearer estimate replaces it, and a slope read from afar becomes the step a nearer
        reading shows (never the other way: a step or trench stays what it was). While the
        body is in a remembered feature's zone its own edges and pitch mislead the scans, so
        a new feature is recorded there only when it lies more than :data:`BEYOND_ZONE`
        beyond that feature's far edge (a trench's far rim, a step's edge, 0.5 m up a
        slope): the next feature of a course (a slope 0.45 m past a trench, a step down
        0.5 m past a step up) was otherwise never remembered. A slope's length is unknown, so
        from a slope's zone a step or a trench counts from the slope's foot, and only a slope
        reading (the slope's own top) from 0.5 m up it: a step down at a 0.5 m slope's top
        was otherwise never remembered, and the slope policy walked it."""
        f = self.feature
        if f is None or f.kind is TerrainKind.FLAT or not f.traversable:
            return
        if not RELIABLE_RANGE[0] <= f.distance <= RELIABLE_RANGE[1]:
            return
        x = float(body.position[0])
        x0 = x + f.distance
        extent = f.width if f.kind is TerrainKind.TRENCH else 0.0
        for k, (kind, a, _) in enumerate(self.seen):
            if abs(a - x0) < 0.12:  # a feature already remembered
                if kind is f.kind or kind is TerrainKind.SLOPE:
                    self.seen[k] = (f.kind, x0, x0 + extent)  # the newer, nearer estimate
                return
        zone = self._zone(body)
        if zone is not None:
            kind, a, b = zone
            if kind is TerrainKind.SLOPE:
                far = a + SLOPE_ZONE if f.kind is TerrainKind.SLOPE else a
            else:
                far = b
            if x0 <= max(far, x) + BEYOND_ZONE:
                return
        self.seen.append((f.kind, x0, x0 + extent))

    def _zone(self, body: BodyPose) -> tuple[TerrainKind, float, float] | None:
        """The remembered feature whose zone the body is in (the nearest start where zones
        overlap): from 0.3 m before it to 0.35 m past its end (the rear legs' reach; on a
        slope, within 0.5 m of its foot or while the body is pitched and has reached no other
        feature since); None off every zone."""
        x = float(body.position[0])
        best: tuple[float, tuple[TerrainKind, float, float]] | None = None
        for kind, a, b in self.seen:
            end = b + 0.35
            if kind is TerrainKind.SLOPE:
                # still on it while pitched, unless another feature has been reached since:
                # a body pitched at a later step is not on this slope
                later = any(a < a2 <= x for _, a2, _ in self.seen)
                pitched = abs(float(body.rpy[1])) > 0.035 and not later
                end = max(a + SLOPE_ZONE, x + 0.01) if pitched else a + SLOPE_ZONE
            if a - 0.3 <= x <= end and (best is None or abs(a - x) < best[0]):
                best = (abs(a - x), (kind, a, b))
        return best[1] if best else None

    def _kind(self, body: BodyPose) -> str | None:
        """The policy for where the body is: that of the remembered feature whose zone it is
        in (:meth:`_zone`); None for the tripod gait."""
        zone = self._zone(body)
        return _POLICY_OF[zone[0]] if zone is not None else None

    def plan_step(self, state: RobotState, cloud: PointCloud | None = None) -> StepPlan | None:
        """Plan the next gait step from ``state`` (measured body and feet) and the lidar scan
        at its pose (``cloud``; None: the simulated lidar scans the terrain); None when no
        planner finds a feasible step (:attr:`infeasible` then says how the dry runs
        ended). A state whose feet or joints are not finite (6, 3) arrays, or a cloud that is
        not a :class:`~hexplan.terrain.lidar.PointCloud`, is refused before anything changes
        (an empty cloud keeps the last terrain estimate: :meth:`perceive`)."""
        _check_state(state, cloud)
        self.infeasible = ()
        self.perceive(state.body, cloud)
        self._remember(state.body)
        grids = self.sim.grids(self._steered(state), self.rng)
        stalls, handover, refusals = self._stalls, self._handover, self.refusals.copy()
        plan = self._plan(state, grids)
        if plan is None:
            # a measured joint a hair past its limit (servo compliance) puts its foot out of
            # inverse kinematics' reach: no step can lift it, and as a support it cannot
            # carry the body on. Planned again from the foot at the limit, if that helps, as
            # if the first time (the first attempt's stall, handover and refusal counts undone)
            at_limits = self._at_limits(state)
            if at_limits is not None:
                held, legs = at_limits
                tried = self.infeasible
                self._stalls, self._handover = stalls, handover
                self.refusals.clear()
                self.refusals.update(refusals)
                plan = self._plan(held, grids)
                if plan is None:
                    self.infeasible = tried
                else:
                    self.infeasible = ()
                    plan = self.last_plan = replace(plan, at_limits=legs)
        return plan

    def steer_offset(self, body: BodyPose) -> float:
        """How far [m] the foothold grids move to the body's left (negative: right) this
        cycle, toward the path (:attr:`GaitPlannerConfig.steer_shift`); 0 with steering off,
        no path (:attr:`path_y`) or the body nearer it than ``steer_band``."""
        cap, path = self.config.steering, self.path_y
        if path is None or not self._off_path(body):
            return 0.0
        y = float(body.position[1])
        heading = float(body.rpy[2])
        aim = math.atan2(path - y, self.config.steer_lookahead)  # θ, from +x
        shift = self.classical.config.advance * math.sin(aim - heading)
        return min(cap, max(-cap, shift))

    def _off_path(self, body: BodyPose) -> bool:
        """Whether the steering acts: it is on, there is a path, and the body lies at least
        ``steer_band`` from it (with the default band of 0, always)."""
        if self.config.steering == 0 or self.path_y is None:
            return False
        return abs(float(body.position[1]) - self.path_y) >= self.config.steer_band

    def _steered(self, state: RobotState) -> RobotState:
        """``state`` with its body moved by :meth:`steer_offset` across its heading (the
        pose the grids are built around)."""
        s = self.steer_offset(state.body)
        if s == 0:
            return state
        heading = float(state.body.rpy[2])
        moved = state.body.position + s * np.array([-math.sin(heading), math.cos(heading), 0.0])
        return replace(state, body=BodyPose(position=moved, rpy=state.body.rpy))

    def _at_limits(self, state: RobotState) -> tuple[RobotState, tuple[int, ...]] | None:
        """``state`` with each leg whose measured joints lie past their limits by at most
        ``limit_slack`` moved to them (its foot where the limited joints put it), and those
        legs; None when no leg is so (or one is further past)."""
        slack = self.config.limit_slack
        lo, hi = self.robot.lower, self.robot.upper
        q = np.asarray(state.q, dtype=float)
        past = np.maximum(lo - q, q - hi).max(axis=1)  # (6,) how far past, per leg [rad]
        legs = past > 0
        if not legs.any() or past.max() > slack:
            return None
        inside = 1e-9  # within the limits, not on them (FK to IK round-trips to ~1e-12)
        q_in = np.where(legs[:, None], np.clip(q, lo + inside, hi - inside), q)
        feet = np.array(state.feet, dtype=float)
        feet[legs] = self.robot.foot_positions(q_in, state.body)[legs]
        return replace(state, feet=feet, q=q_in), tuple(int(k) for k in np.flatnonzero(legs))

    def _plan(self, state: RobotState, grids: FootholdGrids) -> StepPlan | None:
        """The planning cycle after perception: the tries in order, from ``grids``."""
        results: dict[int, StepResult] = {}
        # legs the check finds on the terrain already (a measured state: slip, servo lag) are
        # not held against every step, or no step would pass and the walk would end here:
        # each dry run tolerates those its own check finds at its start (StepResult.touching)

        # which measured feet hang: only the guards (the learned and the classical planner's)
        # read it
        learned = self.config.planner == "learned"
        guarded = learned or self.config.planner == "classical"
        self._hanging = self._hangs(state.feet) if guarded else np.zeros(6, dtype=bool)

        dry_runs: dict[tuple[str, tuple[Any, ...]], StepResult] = {}
        self._footings.clear()

        def check(a: GaitAction) -> bool:
            # the same cells again (the classical search's second pass, after the first
            # found nothing off risers' bases) reuse their dry run: the step is pure
            key = (a.phase.bits, a.cells) if a.footholds is None else None
            r = dry_runs.get(key) if key is not None else None
            if r is None:
                r = self.sim.step(state, a, grids, tolerate="start")
                if key is not None:
                    dry_runs[key] = r
            results[id(a)] = r
            return not r.outcome.failed

        behind = self.config.riser_behind
        ahead_only = not (learned if behind is None else behind)

        def off_edges(a: GaitAction) -> bool:  # the classical planner's search, guarded: a
            # step that gets on without a foot at a riser's base (a foot against a riser cannot
            # lift; standing still instead would stall the walk) or in a trench, and swings
            # every hanging foot
            if self._holds_hanging(a) or not check(a):
                return False
            res = results[id(a)]
            return (
                res.progress >= self.config.stall_progress
                and not self._at_edge(a, res, rising=True, ahead=ahead_only)
                and not self._in_pit(a, res)
            )

        def classical_with(c: Callable[[GaitAction], bool]) -> GaitAction | None:
            return self.classical.plan(grids, state.feet, state.body, check=c)

        # the classical planner's search (its own, or the learned planner's fallback) first
        # keeps off edges, and only then goes anywhere (the last resort)
        guards_on = (
            math.isfinite(self.config.edge_tolerance)
            or math.isfinite(self.config.pit_depth)
            or math.isfinite(self.config.hang_height)
        )

        heading = float(state.body.rpy[2])
        direction = (math.cos(heading), math.sin(heading), 0.0)
        tries: list[tuple[str, Callable[[], GaitAction | None]]] = []
        name = self.config.planner
        handing_over = False
        if name == "learned":
            kind = self._kind(state.body)
            if kind is not None and self._handover > 0:
                self._handover -= 1  # the fallbacks below keep this step
                handing_over = True
            elif kind is not None:
                pol = self.policy(kind)
                pol.target_x = self.target_x
                pol.last_phase = self.last_phase
                cfg = self.config
                pol.terrain = self.terrain if cfg.riser_radius > 0 or cfg.mask_edges else None
                pol.riser_radius = cfg.riser_radius
                pol.riser_height = cfg.riser_height
                pol.edge_radius = cfg.edge_radius
                pol.edge_tolerance = cfg.edge_tolerance if cfg.mask_edges else math.inf
                pol.lane = cfg.steer_lane if self._off_path(state.body) else math.inf
                tries.append(
                    (
                        f"learned:{kind}",
                        lambda: pol.plan(grids, state.feet, state.body, check=check),
                    )
                )
            else:
                tries.append(("tripod", lambda: self._tripod(grids, state, check)))
        elif name == "classical":
            if guards_on:
                tries.append(("classical", lambda: classical_with(off_edges)))
            tries.append(("classical", lambda: classical_with(check)))
        else:
            tries.append(("tripod", lambda: self._tripod(grids, state, check)))
        if self.config.fallback:
            classical: list[tuple[str, Callable[[], GaitAction | None]]] = [
                ("classical (fallback)", lambda: classical_with(check))
            ]
            if name == "learned" and guards_on:
                classical.insert(0, ("classical (fallback)", lambda: classical_with(off_edges)))
            tripod = ("tripod (fallback)", lambda: self._tripod(grids, state, check))
            if handing_over and self.config.handover_to == "classical":
                tries += [*classical, tripod]
            else:
                tries += [tripod, *classical]
        why = ""  # why the policy's step was refused, if it was
        for who, make in tries:
            policy = who.startswith("learned")
            action = make()
            if action is None:
                if policy:
                    why = self._refused(REFUSED_NO_STEP)
                continue
            res = results.get(id(action)) or self.sim.step(state, action, grids, tolerate="start")
            if res.outcome.failed:
                if policy:
                    why = self._refused(f"dry run: {res.outcome.value}")
                continue
            if name == "learned" and who != "classical (fallback)":
                refusal = self._guard(action, res)
                if refusal:
                    if policy:
                        why = self._refused(refusal)
                    continue
            if policy:
                if res.margin < self.config.accept_margin:
                    why = self._refused(REFUSED_MARGIN)
                    continue
                if res.progress < self.config.stall_progress:
                    self._stalls += 1
                    if self._stalls > self.config.stall_steps:
                        why = self._refused(REFUSED_STALL)
                        continue  # going nowhere: let the fallbacks take this step
                else:
                    self._stalls = 0
                if self._rocking(float(state.body.position[0])):
                    why = self._refused(REFUSED_STALL)
                    continue  # planned forward, measured in place: the fallbacks take over
                if self.config.redundancy_threshold > 0 and not has_room(
                    self.robot,
                    res.state.feet,
                    res.state.body,
                    action.phase.support_legs,
                    self.config.redundancy_threshold,
                    direction,
                ):
                    why = self._refused(REFUSED_REDUNDANCY)
                    continue  # eq. 17: fall back to the tripod gait
            if who.endswith("(fallback)") and tries[0][0].startswith("learned"):
                # the policy was asked and refused: after a stall or the redundancy rule the
                # fallbacks keep the next steps too
                if why.split(":")[0] in self.config.handover_on:
                    self._handover = self.config.handover_steps
            self.last_phase = action.phase
            self._trail.append((float(state.body.position[0]), policy))
            self.last_plan = self._trajectory(
                state, action, res, who, tuple(int(i) for i in np.flatnonzero(res.touching))
            )
            return self.last_plan
        self.infeasible = _tally(results.values())
        return None

    def _rocking(self, x: float) -> bool:
        """Whether the policy chose each of the last ``stall_window`` steps and the measured
        body (now at ``x`` [m]) went less than ``stall_progress`` forward over them."""
        w = self.config.stall_window
        if w == 0 or len(self._trail) < w:
            return False
        return all(p for _, p in self._trail) and x - self._trail[0][0] < self.config.stall_progress

    def _guard(self, action: GaitAction, res: StepResult) -> str:
        """Why the learned planner refuses a step that passed the dry run ('' if it does
        not): a hanging foot kept as a support, a foot landed at an edge or in a trench, or
        a support leg left unable to lift."""
        cfg = self.config
        if self._holds_hanging(action):
            return REFUSED_HANG
        if self._at_edge(action, res):
            return REFUSED_EDGE
        if self._in_pit(action, res):
            return REFUSED_PIT
        if cfg.lift_height > 0:
            raised = res.state.feet + np.array([0.0, 0.0, cfg.lift_height])
            ok = self.robot.inverse_kinematics(raised, res.state.body).reachable
            if not ok[list(action.phase.support_legs)].all():
                return REFUSED_LIFT
        return ""

    def _at_edge(
        self, action: GaitAction, res: StepResult, *, rising: bool = False, ahead: bool = False
    ) -> bool:
        """Whether a swing foot of the step landed where the ground departs from a plane
        (``edge_tolerance`` within ``edge_radius``); ``rising``: and rises above the foot
        there as much (a riser's base, not a rim); ``ahead``: rises in front of the foot,
        along the body's heading (not only behind a foot set down a step)."""
        cfg = self.config
        if not math.isfinite(cfg.edge_tolerance):
            return False
        f = self._footing(action, res)
        edge = f.unevenness > cfg.edge_tolerance
        if rising:  # of the feet at an edge, those where the ground rises
            edge &= (f.rise_ahead if ahead else f.rise) > cfg.edge_tolerance
        return bool(edge.any())

    def _in_pit(self, action: GaitAction, res: StepResult) -> bool:
        """Whether a swing foot of the step landed in a trench (``pit_depth`` below the
        ground on both sides within ``pit_reach`` along the body's heading)."""
        if not math.isfinite(self.config.pit_depth):
            return False
        return bool((self._footing(action, res).pit_depth > self.config.pit_depth).any())

    def _footing(self, action: GaitAction, res: StepResult) -> Footing:
        """The ground checks where the step's swing feet landed in the dry run
        (:meth:`Terrain.footing <hexplan.terrain.surface.Terrain.footing>` along the body's
        heading there), once per dry run in a cycle (the edge and the trench rules read
        them)."""
        hit = self._footings.get(id(res))
        if hit is None or hit[0] is not res:
            cfg = self.config
            landed = self._landed(action, res)
            h = float(res.state.body.rpy[2])
            footing = self.terrain.footing(
                landed[:, 0], landed[:, 1], cfg.edge_radius, (math.cos(h), math.sin(h)),
                cfg.pit_reach,
            )  # fmt: skip
            hit = self._footings[id(res)] = (res, footing)  # (res kept: its id stays its own)
        return hit[1]

    def _hangs(self, feet: FloatArray) -> NDArray[np.bool_]:
        """(6,) which measured feet hang: their sphere's bottom more than ``hang_height``
        above the highest ground within the foot's radius (a foot resting on a corner does
        not)."""
        if not math.isfinite(self.config.hang_height):
            return np.zeros(6, dtype=bool)
        # the heightfield's own samples within the foot's square (the pyramid's bound would
        # reach the rim beside a foot hanging over a narrow trench), and the ground under it
        # (NaN off the map: unknown ground, not hanging)
        clear = self.terrain.batch().clearances(0, feet, self.sim.foot_radius)
        hangs: NDArray[np.bool_] = clear > self.config.hang_height
        return hangs

    def _holds_hanging(self, action: GaitAction) -> bool:
        """Whether the step keeps a hanging foot (of this cycle's state) as a support."""
        return bool((self._hanging & np.asarray(action.phase.support)).any())

    @staticmethod
    def _landed(action: GaitAction, res: StepResult) -> FloatArray:
        """(L, 3) where the step's swing feet landed in the dry run [m]."""
        return res.state.feet[list(action.phase.swing_legs)]

    def _refused(self, reason: str) -> str:
        self.refusals[reason] += 1
        return reason

    def _tripod(
        self, grids: Any, state: RobotState, check: Callable[[GaitAction], bool]
    ) -> GaitAction | None:
        first = None
        if self.last_phase is not None and self.last_phase not in self.tripod.cycle:
            # after a free-gait step: the tripod that swings the leg with the least room
            # left along the heading (eq. 17), not always the first
            h = float(state.body.rpy[2])
            room = redundancy(self.robot, state.feet, state.body, (math.cos(h), math.sin(h), 0.0))
            first = int(np.argmin(room))
        self.tripod.follow(self.last_phase, first)
        a = self.tripod.plan(grids, state.feet, state.body)
        return a if a is not None and check(a) else None

    def _trajectory(
        self,
        state: RobotState,
        action: GaitAction,
        res: StepResult,
        who: str,
        tolerated: tuple[int, ...] = (),
    ) -> StepPlan:
        cfg = self.config
        k = max(2, round(cfg.step_time / cfg.control_period))
        ts = _unit_grid(k + 1)[1:]  # the targets after each control period
        path = res.body_path or (state.body, res.state.body)
        # the body along its path (piecewise linear through the dry run's poses), the swing
        # feet along theirs, and the feet in the body, in one pass (_joint_targets)
        P = np.array([p.position for p in path])
        R = np.array([p.rpy for p in path])
        legs = list(action.phase.swing_legs)
        pts = np.zeros((0, 2, 3))
        if legs:
            pts = res.swing_paths[legs]  # (L, S, 3): the dry run's, when it has the shape
            if self._own_swing or not finite(pts):
                _, pts = swing_paths(
                    state.feet[legs],
                    res.state.feet[legs],
                    lambda x, y: self.terrain.height_at(x, y, outside="nan"),
                    self._swing,
                )
        Pt, Rt, feet = np.empty((k, 3)), np.empty((k, 3)), np.empty((k, 6, 3))
        in_body = np.empty((k, 6, 3))
        _joint_targets(
            ts, _unit_grid(len(path)), P, R, np.ascontiguousarray(state.feet, dtype=float),
            np.array(legs, dtype=np.intp), _unit_grid(pts.shape[1]),
            np.ascontiguousarray(pts, dtype=float), Pt, Rt, feet, np.empty((k, 3, 3)), in_body,
        )  # fmt: skip
        bodies = BodyPoses(Pt, Rt)  # (each pose made when read)
        q = self.robot.clamped_inverse_batch(in_body)
        return StepPlan(
            action,
            who,
            self.feature,
            res.margin,
            ts * cfg.step_time,
            bodies,
            feet,
            q,
            res,
            tolerated,
        )

    # ------------------------------------------------------------------ the closed loop
    def run(
        self,
        backend: JointBackend,
        observe: Callable[[], tuple[BodyPose, FloatArray]],
        target_x: float,
        *,
        max_steps: int = 200,
        on_step: Callable[[int, StepPlan, Episode], None] | None = None,
        fell: Callable[[], str] | None = None,
        pose: Callable[[], BodyPose] | None = None,
        realtime: bool | None = None,
        scan: Callable[[BodyPose], PointCloud] | None = None,
        elevation: ElevationMap | None = None,
        path_y: float | None = None,
    ) -> Episode:
        """Walk until the body passes ``target_x`` [m].

        On hardware (a back-end whose ``realtime`` attribute is true, as
        :class:`~hexplan.hw.HexapodDriver`'s) the joint targets go out one control period
        apart in wall time, as planned: sent as fast as they are made, the servos would
        run each step's targets together and cut its swing short. A back-end with a rate
        limit (a ``max_step`` attribute [rad], the most any joint may move per target, as
        the driver's) gets the plan's targets with evenly spaced ones between those further
        apart than that, a period each: the step takes longer and keeps its path (the
        driver would otherwise clip each target and trail the plan). Plan once before the
        driver starts (the first plan of a fresh install compiles the planner's kernels,
        longer than the driver's watchdog waits for a command).

        Args:
            backend: Receives the joint targets, one control period each.
            observe: Returns the measured (body pose, (6, 3) feet in the world); on a robot
                without a pose sensor, :meth:`LegOdometry.observer
                <hexplan.model.LegOdometry.observer>`.
            target_x: Success line along x [m] (finite).
            max_steps: Gait-step budget (at least one).
            on_step: Called after every gait step (progress output, recording frames).
            fell: Returns a reason when the robot has fallen or touched the ground with its
                body or legs (physics back-ends), '' otherwise.
            pose: Returns the measured body pose alone, for the record between plans (each
                control period); ``observe``'s pose by default (the feet are read only when
                a step is planned).
            realtime: Send the targets a control period apart in wall time; default: the
                back-end's ``realtime`` attribute (False where it has none: a simulator
                steps its own clock at each target).
            scan: Returns the lidar's point cloud at the measured body pose (the robot's own
                sensor, body frame), once per step; None: the simulated lidar scans the
                planner's terrain.
            elevation: Walk without a map of the site: each step's scan goes into this map
                at the measured pose, with the measured feet
                (:meth:`~hexplan.terrain.ElevationMap.add_feet`), and the step is planned on
                :meth:`~hexplan.terrain.ElevationMap.to_terrain` (:meth:`replace_terrain`).
                Needs ``scan``, and a map made :meth:`~hexplan.terrain.ElevationMap.over`
                the planner's terrain; the lidar's field must cover the feet
                (:data:`~hexplan.terrain.MAPPING_LIDAR`).
            path_y: The path's line y = path_y [m] along x, which the steering keeps to
                (:attr:`GaitPlannerConfig.steer_shift`); default: the start's y.
        """
        target_x = finite_scalar("target_x", target_x)
        if path_y is not None:
            path_y = finite_scalar("path_y", path_y)
        max_steps = positive_int("max_steps", max_steps)
        if elevation is not None:
            check_elevation(elevation, scan, self.terrain)
        paced = bool(getattr(backend, "realtime", False)) if realtime is None else realtime
        period = self.config.control_period
        due: float | None = None  # when the next target goes out (paced)
        limit = float(getattr(backend, "max_step", math.inf))  # [rad] per target
        if not limit > 0:
            raise InvalidInputError(f"the back-end's max_step must be > 0 rad, got {limit}")
        sent: FloatArray | None = None  # the last target sent
        self.target_x = target_x
        body_now = pose or (lambda: observe()[0])
        self.refusals = Counter()
        self._trail.clear()
        ep = Episode(refusals=self.refusals)
        t = 0.0
        body, feet = observe()
        self.path_y = ep.path_y = float(body.position[1]) if path_y is None else path_y
        ep.t.append(t)
        ep.body.append(body)
        for n in range(max_steps):
            q_meas = backend.read().q
            state = RobotState(body, np.asarray(feet, dtype=float), q_meas, n)
            cloud = None if scan is None else scan(body)
            if elevation is not None and cloud is not None:
                elevation.update(cloud, body)
                elevation.add_feet(feet, self.sim.foot_radius)  # on the ground between steps
                self.replace_terrain(elevation.to_terrain())
            plan = self.plan_step(state, cloud)
            if plan is None:
                ep.reason = f"no feasible step at x = {body.position[0]:.2f} m"
                if self.infeasible:
                    tried = ", ".join(self.infeasible)
                    ep.events.append((t, f"step {n}: the candidates' dry runs: {tried}"))
                ep.events.append((t, ep.reason))
                return ep
            if plan.chosen_by.endswith("(fallback)"):
                ep.events.append((t, f"step {n}: {plan.chosen_by}"))
            if plan.tolerated:
                ep.events.append(
                    (t, f"step {n}: legs {list(plan.tolerated)} start on the terrain (tolerated)")
                )
            if plan.at_limits:
                ep.events.append(
                    (t, f"step {n}: legs {list(plan.at_limits)} planned from their joint limits")
                )
            ep.step_index.append(len(ep.body) - 1)
            ep.phases.append((plan.action.phase.bits, plan.chosen_by))
            ep.footholds.append(plan.feet[-1].copy())
            ep.features.append(plan.feature.kind.value if plan.feature else "")
            # (a back-end with a rate limit gets targets no further apart than it: the
            # plan's, with steps in between where it moves faster)
            for qk in _spaced(q_meas if sent is None else sent, plan.q, limit):
                if paced:
                    now = time.monotonic()
                    if due is None or now - due > period:
                        due = now  # the first target, or one late by a period: from now on
                    elif due > now:
                        time.sleep(due - now)
                    due += period
                backend.send(qk)
                sent = qk
                t += self.config.control_period
                body = body_now()
                ep.t.append(t)
                ep.body.append(body)
                ep.margin.append(plan.margin)
                why = fell() if fell is not None else ""
                if why:
                    ep.reason = f"{why} at x = {body.position[0]:.2f} m"
                    ep.events.append((t, ep.reason))
                    return ep
            body, feet = observe()
            if on_step is not None:
                on_step(n, plan, ep)
            if body.position[0] >= target_x:
                ep.success = ep.min_margin > 0.0
                ep.reason = "reached" if ep.success else "reached with a margin below zero"
                ep.events.append((t, ep.reason))
                return ep
        ep.reason = f"step limit ({max_steps}) at x = {body.position[0]:.2f} m"
        ep.events.append((t, ep.reason))
        return ep
