"""HexapodGaitEnv: the paper's gait-learning problem (§2.2) as a gymnasium environment.

One step is one gait step on the quasi-static simulator over a terrain sampled per kind
(:func:`hexplan.sim.scenarios.sample_scenario`).

Observation — the paper's state S = (M, τ, P_target) (eq. 10–13), one float32 vector:

====================  =====  ==========================================================
part                  size   content
====================  =====  ==========================================================
M                     1800   the six foothold grids, X, Y, Z of each cell's candidate in
                             the body frame [m] (eq. 10–11), zero where a cell is empty
valid                 600    1 where a cell has a candidate
P_c                   3      centre of mass minus the mean of the feet [m]
Euler angles          3      roll, pitch, yaw [rad]
P (feet)              18     the six feet in the body frame [m]
D (phase)             6      the last phase taken, 1 = that leg swung
P_target              3      the target in the body frame [m]
====================  =====  ==========================================================

Action — (phase, P_k) (eq. 14), a ``MultiDiscrete([40, 100, 100, 100, 100, 100, 100])``:
the index into :data:`hexplan.phase.PHASES`, then for each leg the foothold cell
``i * 10 + j`` (ignored for stance legs). ``info["action_mask"]`` (640 bools, the branches
concatenated) allows the phases whose support polygon holds the centre of mass now and whose
swing legs have a candidate, and the cells that have one; with
:attr:`GaitEnvConfig.riser_radius` (as the shipped policies walk, :data:`RISER_RADIUS`; not
the default, which all but the mixed course's were trained with) not the cells whose
candidate stands at a riser's base (:func:`riser_cells`).

Reward r = r_m + r_z + r_s (eq. 15), weights in :class:`RewardConfig`: r_m a bonus per swing
foot landed within reach, a penalty when a foothold is out of reach; r_z the body's forward
travel; r_s a penalty when the stability margin falls below zero, and (hexplan's addition) a
small bonus growing with the margin up to 60 mm on steps that move the body forward. hexplan adds a penalty for a
collision or an impossible action and a bonus for reaching the target (the paper is silent on
both; without them an episode that ends early in a trench would cost less than one that
tries). Episodes end on reaching the target, a fall, a collision or an impossible action, or
truncate after a step budget; a foothold out of reach costs the penalty and leaves the robot
where it was (the step is refused, as the planner's reach check refuses it; the issue's list
of endings leaves it out). Ending the episode there instead was tried and learned worse in
short runs (0 of 20 trench walks after 8,000 steps against 12 of 20 after 16,000 this way).
A refused step leaves the observation as it was, so a greedy policy that takes it again is
refused again until the step budget runs out; :meth:`GaitPolicy.act
<hexplan.rl.policy.GaitPolicy.act>` leaves the refused cells out instead
(:class:`RefusalMemory`). At the end
``info["success"]`` is True when
the target was reached with the margin above zero throughout and no collision.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from hexplan._jit import fma, kernel
from hexplan._validation import FloatArray, check_numbers, finite_scalar
from hexplan.errors import InvalidInputError
from hexplan.model.geometry import BodyPose, rotation_into
from hexplan.model.hexapod import Hexapod
from hexplan.phase.action import GaitAction
from hexplan.phase.phases import PHASES, Phase, phase_index
from hexplan.phase.stability import GRAVITY, support_margins
from hexplan.sim.quasistatic import (
    FALL_MARGIN,
    Outcome,
    QuasiStaticConfig,
    QuasiStaticSimulator,
    RobotState,
)
from hexplan.sim.scenarios import SCENARIO_KINDS, Scenario, ScenarioLimits, sample_scenario
from hexplan.terrain.batch import TerrainBatch
from hexplan.terrain.foothold import FootholdGridBuilder, FootholdGrids
from hexplan.terrain.surface import Terrain

__all__ = [
    "GRID_CELLS",
    "RISER_HEIGHT",
    "RISER_RADIUS",
    "GaitEnvConfig",
    "HexapodGaitEnv",
    "ObservationLayout",
    "RefusalMemory",
    "RewardConfig",
    "action_mask",
    "action_masks",
    "action_to_gait",
    "gait_observation",
    "gait_observations",
    "gait_to_action",
    "riser_cells",
]

GRID_CELLS = 10
N_PHASES = len(PHASES)
_SWING = np.array([p.swing for p in PHASES], dtype=bool)  # (40, 6)
_SUPPORTS = ~_SWING


@dataclass(frozen=True, slots=True)
class ObservationLayout:
    """Where each part of the observation vector lies (see the module docstring)."""

    legs: int = 6
    cells: int = GRID_CELLS

    @property
    def grid_size(self) -> int:
        return self.legs * 3 * self.cells**2

    @property
    def valid_size(self) -> int:
        return self.legs * self.cells**2

    @property
    def tau_size(self) -> int:
        return 3 + 3 + 3 * self.legs + self.legs + 3

    @property
    def size(self) -> int:
        return self.grid_size + self.valid_size + self.tau_size

    @property
    def branches(self) -> tuple[int, ...]:
        return (N_PHASES,) + (self.cells**2,) * self.legs


@dataclass(frozen=True, slots=True)
class RewardConfig:
    """Reward weights (eq. 15 and hexplan's additions).

    Attributes:
        reach_bonus: r_m per swing foot landed within reach.
        reach_penalty: r_m when a foothold cannot be reached: the step is refused, as the
            planner's feasibility check refuses it, and the robot stays where it was.
        progress: r_z per metre the body travels forward [1/m].
        fall_penalty: r_s when the stability margin falls below zero (the episode ends).
        margin_bonus, margin_cap, margin_min_progress: r_s also pays ``margin_bonus ·
            min(margin, margin_cap) / margin_cap`` per step that moves the body at least
            ``margin_min_progress`` forward (hexplan's addition: with the paper's penalty alone
            the policies walked at 3–10 mm of margin, which physics does not forgive; paid for
            standing still as well, it taught the policies to stand).
        collision_penalty: A leg or the body meets the terrain (the episode ends).
        motion_penalty: The action cannot be carried out (the episode ends).
        success_bonus: The target is reached.
    """

    reach_bonus: float = 0.02
    reach_penalty: float = -0.5
    progress: float = 10.0
    fall_penalty: float = -1.0
    margin_bonus: float = 0.1
    margin_cap: float = 0.06
    margin_min_progress: float = 0.01
    collision_penalty: float = -1.0
    motion_penalty: float = -1.0
    success_bonus: float = 1.0

    def __post_init__(self) -> None:
        check_numbers(self, nonneg=("margin_cap", "margin_min_progress"))


#: The riser rule the shipped policies walk with (:attr:`GaitEnvConfig.riser_radius`) [m]:
#: picked on terrains apart from training's and the evaluation's (docs/learning.md).
RISER_RADIUS = 0.05
#: How far the ground must depart from a plane and rise above a foot to be a riser [m].
RISER_HEIGHT = 0.01


@dataclass(frozen=True, slots=True)
class GaitEnvConfig:
    """Environment settings.

    Attributes:
        steps_per_metre: The episode is truncated after this many gait steps per metre from
            the start to the target (a walking step advances the body 35–40 mm).
        reward: Reward weights.
        limits: Terrain parameter ranges.
        sim: The quasi-static simulator's settings (its ``target_x`` is set per episode). Its
            ``required_margin`` (2 mm) is where a fall begins, and the action mask allows a
            phase only when its supports hold the body by at least that much now; a margin of
            exactly zero (the centre of mass on a support edge) is not a stance.
        riser_radius, riser_height: With ``riser_radius`` > 0 [m], the action mask also
            leaves out the cells whose candidate stands at a riser's base (the ground within
            ``riser_radius`` departs from a plane and rises above the foot, each by more
            than ``riser_height`` [m]: a riser in front of it or behind it, a trench's wall;
            :meth:`~hexplan.terrain.batch.TerrainBatch.riser_bases`), unless that leaves a
            leg none: a lower leg set against a wall meets it as the leg turns over its
            foot (most collisions of the policies alone, docs/learning.md). 0 (the
            default) is the plain mask, which the shipped policies but the mixed course's
            were trained with (:data:`~hexplan.rl.train.TRAIN_ENV`); they all walk with
            :data:`RISER_RADIUS` (``hexplan evaluate``, docs/learning.md).
    """

    steps_per_metre: float = 40.0
    reward: RewardConfig = field(default_factory=RewardConfig)
    limits: ScenarioLimits = field(default_factory=ScenarioLimits)
    sim: QuasiStaticConfig = field(
        default_factory=lambda: QuasiStaticConfig(required_margin=FALL_MARGIN)
    )
    riser_radius: float = 0.0
    riser_height: float = RISER_HEIGHT

    def __post_init__(self) -> None:
        check_numbers(self, positive=("steps_per_metre",))
        for name in ("riser_radius", "riser_height"):
            finite_scalar(f"GaitEnvConfig.{name} [m]", getattr(self, name), nonneg=True)

    def step_budget(self, target_x: float) -> int:
        """Gait steps an episode gets to reach ``target_x`` [m] from x = 0."""
        return max(1, math.ceil(self.steps_per_metre * target_x))


def gait_observation(
    grids: FootholdGrids,
    body: BodyPose,
    feet: FloatArray,
    last_phase: Phase | None,
    target: FloatArray,
    layout: ObservationLayout | None = None,
) -> NDArray[np.float32]:
    """The observation vector S = (M, τ, P_target) for a state (see the module docstring)."""
    obs: NDArray[np.float32] = gait_observations(
        grids.M[None],
        grids.valid[None],
        body.position[None],
        np.asarray(body.rpy, dtype=float)[None],
        np.asarray(feet, dtype=float)[None],
        np.array([last_phase.swing if last_phase is not None else (False,) * 6]),
        np.asarray(target, dtype=float)[None],
    )[0]
    lay = layout or ObservationLayout()
    if obs.shape != (lay.size,):
        raise InvalidInputError(f"observation has {obs.shape[0]} values, expected {lay.size}")
    return obs


def gait_observations(
    M: FloatArray,
    valid: NDArray[np.bool_],
    position: FloatArray,
    rpy: FloatArray,
    feet: FloatArray,
    last_swing: NDArray[np.bool_],
    target: FloatArray,
) -> NDArray[np.float32]:
    """(N, size) observations of N states at once: grids M (N, 6, 3, n, n) and valid
    (N, 6, n, n) in the world, body positions and rpy (N, 3), feet (N, 6, 3), the last phase's
    swing legs (N, 6), targets (N, 3). One compiled pass (:func:`_observations`)."""
    N, legs, _, n, _ = np.shape(M)
    shapes = {
        "valid": (np.shape(valid), (N, legs, n, n)),
        "position": (np.shape(position), (N, 3)),
        "rpy": (np.shape(rpy), (N, 3)),
        "feet": (np.shape(feet), (N, legs, 3)),
        "last_swing": (np.shape(last_swing), (N, legs)),
        "target": (np.shape(target), (N, 3)),
    }
    for name, (got, want) in shapes.items():
        if got != want:
            raise InvalidInputError(f"gait_observations: {name} has shape {got}, not {want}")
    out = np.empty((N, ObservationLayout(legs, n).size), dtype=np.float32)
    c = np.ascontiguousarray
    _observations(
        c(M, dtype=float), c(valid, dtype=bool), c(position, dtype=float), c(rpy, dtype=float),
        c(feet, dtype=float), c(last_swing, dtype=bool), c(target, dtype=float), out,
    )  # fmt: skip
    return out


@kernel
def _observations(
    M: FloatArray,
    valid: NDArray[np.bool_],
    position: FloatArray,
    rpy: FloatArray,
    feet: FloatArray,
    last_swing: NDArray[np.bool_],
    target: FloatArray,
    out: NDArray[np.float32],
) -> None:
    """:func:`gait_observations` into out (N, size): the module docstring's parts in order,
    each in the arithmetic of its numpy reading (the points into the body frame as numpy's
    ``(p − position) @ R``, :func:`~hexplan._jit.fma`'s chain; the target, a single row, the
    plain sum), rounded to float32 once."""
    R = np.empty((3, 3))
    N, L, _, n, _ = M.shape
    nn = n * n
    for b in range(N):
        rotation_into(rpy[b, 0], rpy[b, 1], rpy[b, 2], R)
        x0, x1, x2 = position[b, 0], position[b, 1], position[b, 2]
        for leg in range(L):
            for i in range(n):
                for j in range(n):
                    cell = leg * 3 * nn + i * n + j
                    ok = valid[b, leg, i, j]
                    v0, v1, v2 = (
                        M[b, leg, 0, i, j] - x0,
                        M[b, leg, 1, i, j] - x1,
                        M[b, leg, 2, i, j] - x2,
                    )
                    for k in range(3):
                        rel = fma(v2, R[2, k], fma(v1, R[1, k], fma(v0, R[0, k], 0.0)))
                        out[b, cell + k * nn] = rel if ok else 0.0
                    out[b, L * 3 * nn + leg * nn + i * n + j] = 1.0 if ok else 0.0
        o = L * 4 * nn
        for k in range(3):  # the centre of mass less the mean of the feet, numpy's sum
            acc = feet[b, 0, k]
            for leg in range(1, L):
                acc += feet[b, leg, k]
            out[b, o + k] = position[b, k] - acc / L
            out[b, o + 3 + k] = rpy[b, k]
        o += 6
        for leg in range(L):
            v0, v1, v2 = feet[b, leg, 0] - x0, feet[b, leg, 1] - x1, feet[b, leg, 2] - x2
            for k in range(3):
                out[b, o + 3 * leg + k] = fma(v2, R[2, k], fma(v1, R[1, k], fma(v0, R[0, k], 0.0)))
            out[b, o + 3 * L + leg] = 1.0 if last_swing[b, leg] else 0.0
        o += 4 * L
        v0, v1, v2 = target[b, 0] - x0, target[b, 1] - x1, target[b, 2] - x2
        for k in range(3):
            out[b, o + k] = ((0.0 + v0 * R[0, k]) + v1 * R[1, k]) + v2 * R[2, k]


def riser_cells(
    terrains: TerrainBatch,
    env: Any,
    M: FloatArray,
    valid: NDArray[np.bool_],
    radius: float = RISER_RADIUS,
    height: float = RISER_HEIGHT,
) -> NDArray[np.bool_]:
    """(N, 6, n, n) the cells of N states' grids (M (N, 6, 3, n, n), valid (N, 6, n, n)) on
    ``terrains`` (indices ``env`` (N,)) whose candidate stands at a riser's base
    (:meth:`TerrainBatch.riser_cells`); none where ``radius`` is 0."""
    if radius == 0:
        return np.zeros(np.shape(valid), dtype=bool)
    out: NDArray[np.bool_] = terrains.riser_cells(env, M, valid, radius, height)
    return out


def _grid_riser_cells(
    terrain: Terrain, grids: FootholdGrids, radius: float, height: float
) -> NDArray[np.bool_] | None:
    """(6, n, n) :func:`riser_cells` of one state's grids on ``terrain``; None (no cell left
    out) where ``radius`` is 0."""
    if radius == 0:
        return None
    out: NDArray[np.bool_] = riser_cells(
        terrain.batch(), 0, grids.M[None], grids.valid[None], radius, height
    )[0]
    return out


def action_mask(
    grids: FootholdGrids,
    feet: FloatArray,
    body: BodyPose,
    required_margin: float = 0.0,
    blocked: NDArray[np.bool_] | None = None,
) -> NDArray[np.bool_]:
    """(40 + 6·n²,) the phases and cells an action may use now.

    A phase is allowed when its support feet hold the centre of mass with at least
    ``required_margin`` at the current body pose (otherwise lifting its swing legs tips the
    robot at once) and every swing leg has a candidate; a cell when it has a candidate and is
    not ``blocked`` (6, n, n) (e.g. :func:`riser_cells`), unless every candidate of its leg
    is. When no phase qualifies, every phase whose swing legs have a candidate is allowed
    (the step then reports the fall). :func:`action_masks` for many states."""
    mask: NDArray[np.bool_] = action_masks(
        grids.valid[None],
        np.asarray(feet, dtype=float)[None],
        body.position[None],
        required_margin,
        None if blocked is None else np.asarray(blocked, dtype=bool)[None],
    )[0]
    return mask


_LEG_BITS = 1 << np.arange(6)
#: (64, 40) for each set of legs with a candidate (as bits, leg i bit i), which phases' swing
#: legs all have one
_SWING_LEGS_HAVE: NDArray[np.bool_] = np.asarray(
    ~(_SWING[None] & ~((np.arange(64)[:, None] & _LEG_BITS) > 0)[:, None]).any(-1)
)


def _swing_legs_have_cells(has: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """(..., 40) which phases' swing legs all have a candidate, from (..., 6) which legs do
    (one lookup of the 64 sets of legs)."""
    out: NDArray[np.bool_] = _SWING_LEGS_HAVE[(has * _LEG_BITS).sum(axis=-1)]
    return out


def action_masks(
    valid: NDArray[np.bool_],
    feet: FloatArray,
    com: FloatArray,
    required_margin: float = 0.0,
    blocked: NDArray[np.bool_] | None = None,
) -> NDArray[np.bool_]:
    """(N, 40 + 6·n²) :func:`action_mask` of N states: valid (N, 6, n, n), feet (N, 6, 3),
    centres of mass (N, 3), blocked cells (N, 6, n, n) or None. The support margins of the
    40 phases (:func:`~hexplan.phase.stability.support_margins`), then the rules in one
    compiled pass (:func:`_masks`; their numpy reading is :func:`_action_masks_numpy`)."""
    N = len(valid)
    if blocked is not None and np.shape(blocked) != np.shape(valid):
        raise InvalidInputError(
            f"blocked cells must have the grids' shape {np.shape(valid)}, got {np.shape(blocked)}"
        )
    margins = support_margins(com, feet, _SUPPORTS, GRAVITY)
    v = np.ascontiguousarray(valid, dtype=bool).reshape(N, 6, -1)
    b = v if blocked is None else np.ascontiguousarray(blocked, dtype=bool).reshape(N, 6, -1)
    out = np.empty((N, len(_SWING) + v.shape[1] * v.shape[2]), dtype=bool)
    _masks(v, b, blocked is not None, margins, float(required_margin), _SWING_LEGS_HAVE, out)
    return out


@kernel
def _masks(
    valid: NDArray[np.bool_],
    blocked: NDArray[np.bool_],
    use_blocked: bool,
    margins: FloatArray,
    required: float,
    have: NDArray[np.bool_],
    out: NDArray[np.bool_],
) -> None:
    """:func:`action_masks`' rules for N states into out (N, P + 6·C): valid and blocked
    cells (N, 6, C) (blocked read where ``use_blocked``), the phases' margins (N, P), and
    :data:`_SWING_LEGS_HAVE` (64, P). A phase is allowed where its swing legs all have a
    candidate and its margin is at least ``required`` (none allowed: those whose swing legs
    have one, or all); a cell where it has a candidate and is not blocked (unless its leg's
    every candidate is), any cell of a leg without one."""
    N, L, C = valid.shape
    P = have.shape[1]
    for b in range(N):
        bits = 0
        for leg in range(L):
            has, kept = False, False
            for c in range(C):
                if valid[b, leg, c]:
                    has = True
                    if not (use_blocked and blocked[b, leg, c]):
                        kept = True
            if has:
                bits |= 1 << leg
            o = P + leg * C
            for c in range(C):
                if not has:
                    out[b, o + c] = True
                elif kept and use_blocked:
                    out[b, o + c] = valid[b, leg, c] and not blocked[b, leg, c]
                else:
                    out[b, o + c] = valid[b, leg, c]
        anyone, reach_any = False, False
        for p in range(P):
            ok = have[bits, p] and margins[b, p] >= required
            out[b, p] = ok
            anyone |= ok
            reach_any |= have[bits, p]
        if not anyone:  # no phase holds the body: those whose swing legs have a cell, or all
            for p in range(P):
                out[b, p] = have[bits, p] if reach_any else True


def _action_masks_numpy(
    valid: NDArray[np.bool_],
    feet: FloatArray,
    com: FloatArray,
    required_margin: float = 0.0,
    blocked: NDArray[np.bool_] | None = None,
) -> NDArray[np.bool_]:
    """:func:`action_masks` in numpy (the tests hold the compiled rules to it)."""
    N = len(valid)
    v = valid.reshape(N, 6, -1)
    has: NDArray[np.bool_] = np.asarray(v.any(axis=2))  # (N, 6)
    if blocked is not None:
        keep = v & ~np.asarray(blocked, dtype=bool).reshape(N, 6, -1)
        v = np.where(keep.any(axis=2)[..., None], keep, v)  # a leg keeps one cell at least
    reachable = _swing_legs_have_cells(has)
    margins = support_margins(com, feet, _SUPPORTS, GRAVITY)
    phases: NDArray[np.bool_] = np.asarray(reachable & (margins >= required_margin))
    none: NDArray[np.bool_] = np.asarray(~phases.any(axis=1))
    fallback: NDArray[np.bool_] = reachable[none]
    phases[none] = np.where(np.asarray(fallback.any(axis=1))[:, None], fallback, True)
    cells = np.where(has[..., None], v, True)  # a leg with no candidate: any cell (unused)
    out: NDArray[np.bool_] = np.concatenate((phases, cells.reshape(N, -1)), axis=1)
    return out


class RefusalMemory:
    """Keeps a greedy agent from taking a refused step again.

    A step whose foothold is out of reach is refused and leaves the robot, its grids and so
    the observation as they were, so a greedy choice would make it again at every step until
    the episode's budget runs out. Before each choice :meth:`mask` narrows
    ``info["action_mask"]``: when ``info["outcome"]`` is ``"out_of_reach"`` and the
    observation is the one the last choice (:meth:`chose`) was made in, the cells that choice
    gave its swing legs are left out. They stay out over further refusals in that observation
    and are forgotten at any other step or a reset, or when they would leave no phase whose
    swing legs all have a cell. One memory serves one environment.
    """

    def __init__(self, layout: ObservationLayout | None = None) -> None:
        self.layout = layout or ObservationLayout()
        self._banned = np.zeros(int(sum(self.layout.branches)), dtype=bool)
        self._last: tuple[NDArray[np.float32], NDArray[np.int64]] | None = None

    def mask(self, obs: Any, info: dict[str, Any]) -> NDArray[np.bool_]:
        """The action mask to choose from in ``obs``: ``info["action_mask"]`` less the cells
        refused in it."""
        x = np.asarray(obs, dtype=np.float32)
        full = np.asarray(info["action_mask"], dtype=bool)
        last = self._last
        if (
            last is not None
            and info.get("outcome") == "out_of_reach"
            and np.array_equal(last[0], x)
        ):
            lay = self.layout
            for leg in PHASES[int(last[1][0])].swing_legs:
                self._banned[lay.branches[0] + lay.cells**2 * leg + int(last[1][1 + leg])] = True
        else:
            self._banned[:] = False
        if not self._banned.any():
            return full
        narrowed = full & ~self._banned
        n = self.layout.branches[0]
        has = np.asarray(narrowed[n:].reshape(self.layout.legs, -1).any(axis=1))
        if not (narrowed[:n] & _swing_legs_have_cells(has)).any():
            self._banned[:] = False
            return full
        return narrowed

    def chose(self, obs: Any, action: Any) -> None:
        """Record the action chosen in ``obs`` (phase index, then a cell per leg)."""
        self._last = (np.array(obs, dtype=np.float32), np.array(action, dtype=np.int64).ravel())


def action_to_gait(action: Any, cells: int = GRID_CELLS) -> GaitAction:
    """The GaitAction of an environment action (phase index, then a cell index per leg)."""
    raw = np.asarray(action)
    if raw.dtype.kind not in "iub" and not (
        raw.dtype.kind == "f" and np.isfinite(raw).all() and (raw == np.round(raw)).all()
    ):
        raise InvalidInputError(f"a gait action is 7 integers (phase, 6 cells), got {action!r}")
    a = raw.astype(np.int64).ravel()
    if a.shape != (7,):
        raise InvalidInputError(f"a gait action has 7 entries (phase, 6 cells), got {a.shape}")
    if not 0 <= a[0] < N_PHASES:
        raise InvalidInputError(f"phase index {a[0]} is outside 0..{N_PHASES - 1}")
    phase = PHASES[int(a[0])]
    out: list[tuple[int, int] | None] = [None] * 6
    for leg in phase.swing_legs:
        c = int(a[1 + leg])
        if not 0 <= c < cells * cells:
            raise InvalidInputError(f"leg {leg}: cell index {c} is outside 0..{cells * cells - 1}")
        out[leg] = divmod(c, cells)
    return GaitAction(phase, tuple(out))


def gait_to_action(action: GaitAction, cells: int = GRID_CELLS) -> NDArray[np.int64]:
    """The environment action of a cell GaitAction (stance legs' cells are 0)."""
    a = np.zeros(7, dtype=np.int64)
    a[0] = phase_index(action.phase)
    for leg in action.phase.swing_legs:
        c = action.cells[leg]
        if c is None:
            raise InvalidInputError(f"leg {leg} swings but has no cell (explicit footholds?)")
        a[1 + leg] = c[0] * cells + c[1]
    return a


def active_branches(actions: NDArray[np.int64]) -> NDArray[np.bool_]:
    """(B, 7) which branches of each action matter: the phase, and the cells of its swing legs."""
    a = np.asarray(actions).reshape(-1, 7)
    out = np.ones(a.shape, dtype=bool)
    out[:, 1:] = _SWING[a[:, 0]]
    return out


class HexapodGaitEnv(gym.Env[NDArray[np.float32], NDArray[np.int64]]):
    """Gait steps on randomized terrain of one kind.

    Args:
        terrain: ``"flat" "slope" "trench" "step_up" "step_down" "mixed"``, or a fixed
            :class:`~hexplan.sim.scenarios.Scenario` (every episode on it).
        seed: Seeds the first reset (later resets continue the stream unless given a seed).
        config: Episode length, reward weights, terrain ranges, simulator settings.
        robot: The robot (default geometry).
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        terrain: str | Scenario = "slope",
        seed: int | None = None,
        config: GaitEnvConfig | None = None,
        robot: Hexapod | None = None,
    ) -> None:
        if isinstance(terrain, str) and terrain not in SCENARIO_KINDS:
            raise InvalidInputError(
                f"unknown terrain kind {terrain!r}; expected one of {SCENARIO_KINDS}"
            )
        self.kind = terrain if isinstance(terrain, str) else terrain.kind
        self._fixed = terrain if isinstance(terrain, Scenario) else None
        self.config = config or GaitEnvConfig()
        self.robot = robot or Hexapod()
        self.layout = ObservationLayout()
        self.grid_builder = FootholdGridBuilder(self.robot, height=self.config.sim.body_height)
        self.observation_space = gym.spaces.Box(
            -10.0, 10.0, shape=(self.layout.size,), dtype=np.float32
        )
        self.action_space = gym.spaces.MultiDiscrete(np.array(self.layout.branches))
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        self.scenario: Scenario | None = None
        self.sim: QuasiStaticSimulator | None = None
        self.state: RobotState | None = None
        self.grids: FootholdGrids | None = None
        self._last: Phase | None = None
        self._min_margin = math.inf
        self._steps = 0
        self.max_steps = 1

    # ------------------------------------------------------------------ gymnasium
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        unknown = sorted(set(options or {}) - {"scenario"})
        if unknown:  # refused before the seed or the episode changes
            raise InvalidInputError(
                f"unknown reset options {unknown}; the one known: 'scenario' (a Scenario)"
            )
        super().reset(seed=seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        scenario = (options or {}).get("scenario", self._fixed)
        if scenario is None:
            scenario = sample_scenario(self.kind, self._rng, self.config.limits)
        self.scenario = scenario
        self.sim = QuasiStaticSimulator(
            self.robot,
            scenario.terrain,
            replace(self.config.sim, target_x=scenario.target_x),
            grids=self.grid_builder,
        )
        self.state = self.sim.reset(0.0)
        self._last = None
        self._min_margin = math.inf
        self._steps = 0
        self.max_steps = self.config.step_budget(scenario.target_x)
        self.grids = self.sim.grids(self.state, self._rng)
        return self._observe(), self._info()

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if self.sim is None or self.state is None or self.grids is None:
            raise InvalidInputError("HexapodGaitEnv.step called before reset")
        gait = action_to_gait(action)
        res = self.sim.step(self.state, gait, self.grids)
        w = self.config.reward
        self._steps += 1
        out = res.outcome
        reward = 0.0
        if not out.failed:
            reward += w.reach_bonus * len(gait.phase.swing_legs) + w.progress * res.progress
            if res.progress >= w.margin_min_progress:  # standing still earns no margin bonus
                reward += w.margin_bonus * min(max(res.margin, 0.0), w.margin_cap) / w.margin_cap
            self._min_margin = min(self._min_margin, res.margin)
            self.state = res.state
            self._last = gait.phase
            self.grids = self.sim.grids(self.state, self._rng)
        elif out is Outcome.FELL:
            reward += w.fall_penalty
            self._min_margin = min(self._min_margin, res.margin)
        elif out is Outcome.OUT_OF_REACH:
            reward += w.reach_penalty
        elif out is Outcome.COLLIDED:
            reward += w.collision_penalty
        else:
            reward += w.motion_penalty
        terminated = (out.failed and out is not Outcome.OUT_OF_REACH) or out is Outcome.REACHED
        if out is Outcome.REACHED:
            reward += w.success_bonus
        truncated = not terminated and self._steps >= self.max_steps
        info = self._info()
        info.update(outcome=out.value, margin=res.margin, progress=res.progress, reason=res.reason)
        if terminated or truncated:
            info["success"] = out is Outcome.REACHED and self._min_margin > 0.0
            info["min_margin"] = self._min_margin
        return self._observe(), float(reward), terminated, truncated, info

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def active_branches(actions: NDArray[np.int64]) -> NDArray[np.bool_]:
        """Which action branches matter (for the branching DQN's loss and targets)."""
        return active_branches(actions)

    def _target(self) -> FloatArray:
        assert self.scenario is not None and self.state is not None
        p = self.state.body.position
        return np.array([self.scenario.target_x, p[1], p[2]])

    def _observe(self) -> NDArray[np.float32]:
        assert self.state is not None and self.grids is not None
        s = self.state
        return np.clip(
            gait_observation(self.grids, s.body, s.feet, self._last, self._target(), self.layout),
            -10.0,
            10.0,
        )

    def _info(self) -> dict[str, Any]:
        assert self.state is not None and self.grids is not None and self.scenario is not None
        s = self.state
        assert self.sim is not None
        cfg = self.config
        blocked = _grid_riser_cells(
            self.sim.terrain, self.grids, cfg.riser_radius, cfg.riser_height
        )
        return {
            "action_mask": action_mask(
                self.grids, s.feet, s.body, self.config.sim.required_margin, blocked
            ),
            "x": float(s.body.position[0]),
            "kind": self.scenario.kind,
            "parameter": self.scenario.parameter,
            "steps": self._steps,
        }
