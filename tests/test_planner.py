"""The GaitPlanner: one planning cycle, fallbacks, the closed loop (kinematic and in pybullet)."""

from __future__ import annotations

import math
import re
import time
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexplan import planner as planner_module
from hexplan.errors import InvalidInputError
from hexplan.model import BodyPose, Hexapod
from hexplan.model.backend import MockBackend
from hexplan.model.geometry import rotations_from_rpy
from hexplan.phase.tripod import TripodPlanner
from hexplan.planner import (
    REFUSED_EDGE,
    REFUSED_LIFT,
    REFUSED_NO_STEP,
    REFUSED_PIT,
    REFUSED_STALL,
    GaitPlanner,
    GaitPlannerConfig,
)
from hexplan.sim import RobotState
from hexplan.terrain import MAPPING_LIDAR, ElevationMap, Terrain, TerrainKind
from hexplan.terrain.lidar import Lidar


@pytest.fixture(scope="module")
def robot() -> Hexapod:
    return Hexapod()


class Kinematic:
    """Perfect tracking: the body and feet are where the last plan ends."""

    def __init__(self, planner: GaitPlanner) -> None:
        s = planner.sim.reset(0.0)
        self.start = (s.body, s.feet)
        self.planner = planner

    def observe(self):  # type: ignore[no-untyped-def]
        p = self.planner.last_plan
        return self.start if p is None else (p.body[-1], p.feet[-1])


@pytest.mark.parametrize("samples", [9, 5])
def test_one_cycle_gives_a_joint_trajectory_that_reaches_the_plan(
    robot: Hexapod, samples: int
) -> None:
    """With the dry run's swing shape (9 samples) the trajectory follows the dry run's own
    swing paths; with fewer it draws its own, at 9."""
    sim = GaitPlannerConfig().sim
    sim = replace(sim, swing=replace(sim.swing, samples=samples))
    gp = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(planner="tripod", sim=sim))
    s = gp.sim.reset(0.0)
    plan = gp.plan_step(RobotState(s.body, s.feet, s.q))
    assert plan is not None and plan.chosen_by == "tripod"
    k = round(gp.config.step_time / gp.config.control_period)
    assert plan.q.shape == (k, 6, 3) and len(plan.body) == k
    assert np.all(np.diff(plan.times) > 0) and plan.times[-1] == pytest.approx(gp.config.step_time)
    assert robot.within_limits(plan.q).all()
    for i in (0, k // 2, k - 1):  # the joints put the feet where the plan says
        np.testing.assert_allclose(
            robot.foot_positions(plan.q[i], plan.body[i]), plan.feet[i], atol=1e-6
        )
    np.testing.assert_allclose(plan.feet[-1], plan.dry_run.state.feet)
    for leg in plan.action.phase.support_legs:  # stance feet stay put
        np.testing.assert_allclose(plan.feet[:, leg], np.broadcast_to(s.feet[leg], (k, 3)))
    # the swing feet come straight down over the last quarter (SwingConfig.set_down)
    last = plan.times >= 0.75 * gp.config.step_time
    assert gp.config.sim.swing.set_down == 0.25 and last.sum() >= 7
    for leg in plan.action.phase.swing_legs:
        end = np.broadcast_to(plan.feet[-1, leg, :2], (int(last.sum()), 2))
        np.testing.assert_allclose(plan.feet[last, leg, :2], end, atol=1e-9)
        assert np.all(np.diff(plan.feet[last, leg, 2]) < 0)
        assert plan.feet[-1, leg, 0] - plan.feet[0, leg, 0] > 0.02  # it did travel
    assert plan.margin > 0.05


def test_kinematic_loop_reaches_the_target_and_records_it(robot: Hexapod) -> None:
    gp = GaitPlanner(robot, Terrain.step(0.05, start=0.5), GaitPlannerConfig(planner="classical"))
    loop = Kinematic(gp)
    backend = MockBackend(robot.lower, robot.upper, robot.neutral_configuration())
    ep = gp.run(backend, loop.observe, 1.0, max_steps=60)
    assert ep.success and ep.reason == "reached", ep.reason
    assert ep.distance >= 1.0 and ep.min_margin > 0.0
    assert len(ep.phases) == len(ep.footholds) == len(ep.step_index)
    assert len(backend.commands) == len(ep.phases) * round(0.6 / 0.02)
    assert any(f == TerrainKind.STEP_UP.value for f in ep.features)  # the lidar saw the step
    assert [k for k, _, _ in gp.seen] == [TerrainKind.STEP_UP]
    assert gp.seen[0][1] == pytest.approx(0.5, abs=0.02)  # where it is
    assert gp._kind(ep.body[-1]) is None  # passed it: the tripod gait again


class _Servos(MockBackend):
    """A mock that says it moves in wall time and how far a joint may move per target, and
    notes when each target came."""

    def __init__(self, robot: Hexapod, realtime: bool, max_step: float = math.inf) -> None:
        super().__init__(robot.lower, robot.upper, robot.neutral_configuration())
        self.realtime, self.times = realtime, []  # type: ignore[var-annotated]
        if math.isfinite(max_step):
            self.max_step = max_step

    def send(self, q) -> None:  # type: ignore[no-untyped-def]
        self.times.append(time.monotonic())
        super().send(q)


def test_a_hardware_back_end_gets_the_targets_a_period_apart(robot: Hexapod) -> None:
    """A ``realtime`` back-end (the servo driver) gets each target a control period after
    the one before, in wall time; a simulator's, as fast as they come."""
    gp = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(planner="tripod"))
    loop = Kinematic(gp)
    gp.run(MockBackend(robot.lower, robot.upper, robot.neutral_configuration()), loop.observe, 1.0, max_steps=1)  # fmt: skip
    servos = _Servos(robot, realtime=True)
    gp = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(planner="tripod"))
    ep = Kinematic(gp)
    gp.run(servos, ep.observe, 1.0, max_steps=2)
    times = np.array(servos.times) - servos.times[0]
    assert len(times) == 2 * 30
    # never ahead of its slot (one a little late, preempted, keeps the schedule: the next
    # gap is shorter), and a period apart as a rule
    assert np.all(times >= 0.02 * np.arange(len(times)) - 1e-3)
    assert np.median(np.diff(times)) == pytest.approx(0.02, abs=0.003)
    fast = _Servos(robot, realtime=False)
    gp = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(planner="tripod"))
    gp.run(fast, Kinematic(gp).observe, 1.0, max_steps=2, realtime=False)
    assert np.diff(fast.times)[:29].max() < 0.01  # one step's targets: no waiting


def test_a_rate_limited_back_end_gets_targets_within_its_limit(robot: Hexapod) -> None:
    """Where the plan moves a joint further per period than the back-end's ``max_step``,
    evenly spaced targets go between: every target within the limit of the one before, the
    plan's own among them in order, each a period of the record."""
    limit = 0.01  # [rad]
    servos = _Servos(robot, realtime=False, max_step=limit)
    gp = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(planner="tripod"))
    start = robot.neutral_configuration()
    ep = gp.run(servos, Kinematic(gp).observe, 1.0, max_steps=2)
    sent = np.array(servos.commands)
    steps = np.abs(np.diff(np.concatenate([start[None], sent]), axis=0)).max(axis=(1, 2))
    assert steps.max() <= limit + 1e-12
    assert len(sent) > 2 * 30  # some were spaced
    assert len(ep.t) == len(sent) + 1
    plan = gp.last_plan
    assert plan is not None
    assert np.array_equal(sent[-1], plan.q[-1])
    rows = [int(np.flatnonzero((sent == qk).all(axis=(1, 2)))[-1]) for qk in plan.q]
    assert rows == sorted(rows)  # the plan's own targets, in order
    with pytest.raises(InvalidInputError, match="max_step"):
        gp.run(_Servos(robot, realtime=False, max_step=0.0), Kinematic(gp).observe, 1.0)


def test_plan_step_refuses_a_state_or_cloud_it_cannot_use(robot: Hexapod) -> None:
    """NaN feet reached LAPACK (an SVD that did not converge, with its stderr), NaN joints
    were planned from, and a bare array as the cloud was an AttributeError; each is now a
    clear error, and the planner is as it was (its next plan the same as a fresh one's)."""
    gp = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(planner="tripod"))
    start = gp.sim.reset(0.0)
    nan = np.full((6, 3), np.nan)
    bad = [
        (replace(start, feet=nan), "state.feet must be finite"),
        (replace(start, q=nan), "state.q must be finite"),
        (replace(start, q=start.q[:5]), r"state.q must have shape \(6, 3\)"),
    ]
    for state, match in bad:
        with pytest.raises(InvalidInputError, match=match):
            gp.plan_step(state)
    with pytest.raises(InvalidInputError, match="cloud must be a PointCloud"):
        gp.plan_step(start, np.zeros((5, 3)))  # type: ignore[arg-type]
    assert gp.last_plan is None and gp.feature is None
    plan = gp.plan_step(start)
    fresh = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(planner="tripod"))
    again = fresh.plan_step(start)
    assert plan is not None and again is not None
    assert np.array_equal(plan.q, again.q)


@pytest.mark.parametrize(
    ("target", "steps", "match"),
    [
        (float("nan"), 10, "target_x must be finite"),
        (math.inf, 10, "target_x must be finite"),
        (1.0, 0, "max_steps must be an integer >= 1"),
        (1.0, 2.5, "max_steps must be an integer >= 1"),
        (1.0, True, "max_steps must be an integer >= 1"),
    ],
)
def test_run_refuses_a_target_or_budget_it_cannot_walk_to(
    robot: Hexapod, target: float, steps: object, match: str
) -> None:
    """A NaN target walked to the step budget; now it, and a budget below one step, is a
    clear error before a target is sent. A numpy integer is a budget like any other."""
    gp = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(planner="tripod"))
    servos = _Servos(robot, realtime=False)
    with pytest.raises(InvalidInputError, match=match):
        gp.run(servos, Kinematic(gp).observe, target, max_steps=steps)  # type: ignore[arg-type]
    assert servos.commands == []
    ep = gp.run(servos, Kinematic(gp).observe, 0.05, max_steps=np.int64(3))  # type: ignore[arg-type]
    assert ep.success and len(ep.phases) <= 3


def test_a_walk_plans_from_the_robots_own_scans(robot: Hexapod) -> None:
    """``run(..., scan=...)`` plans each step from the cloud the robot's lidar returns at
    the measured pose (here the simulated lidar, called from outside): the same walk as the
    planner's own scans, one scan a step."""
    terrain = Terrain.step(0.05, start=0.5)
    runs = []
    for own in (False, True):
        gp = GaitPlanner(robot, terrain, GaitPlannerConfig(planner="classical"))
        lidar = Lidar(gp.lidar.config)
        poses: list[BodyPose] = []

        def scan(body: BodyPose, lidar: Lidar = lidar, poses: list[BodyPose] = poses) -> object:
            poses.append(body)
            return lidar.scan(terrain, body)

        backend = MockBackend(robot.lower, robot.upper, robot.neutral_configuration())
        ep = gp.run(backend, Kinematic(gp).observe, 0.8, max_steps=40, scan=scan if own else None)  # type: ignore[arg-type]
        runs.append((ep, backend.commands, poses))
    (ep0, cmd0, _), (ep1, cmd1, poses) = runs
    assert ep1.success and ep1.reason == ep0.reason and ep1.phases == ep0.phases
    assert len(cmd1) == len(cmd0) and all(
        np.array_equal(a, b) for a, b in zip(cmd0, cmd1, strict=True)
    )
    assert len(poses) == len(ep1.phases)
    assert [p.position.tolist() for p in poses] == [
        ep1.body[i].position.tolist() for i in ep1.step_index
    ]


def walk_commands(gp: GaitPlanner, target: float, **kw: object) -> tuple[object, list[np.ndarray]]:
    backend = MockBackend(gp.robot.lower, gp.robot.upper, gp.robot.neutral_configuration())
    ep = gp.run(backend, Kinematic(gp).observe, target, max_steps=40, **kw)  # type: ignore[arg-type]
    return ep, backend.commands


def test_a_planner_given_a_new_map_plans_on_it(robot: Hexapod) -> None:
    """``replace_terrain`` swaps the map the dry runs, the grids and the rules read: built on
    flat ground and given the step, the planner walks as one built on the step."""
    step = Terrain.step(0.05, start=0.5)
    config = GaitPlannerConfig(planner="classical")
    ep0, cmd0 = walk_commands(GaitPlanner(robot, step, config), 0.8)
    swapped = GaitPlanner(robot, Terrain.flat(), config)
    swapped.replace_terrain(step)
    assert swapped.terrain is step and swapped.sim.terrain is step
    ep1, cmd1 = walk_commands(swapped, 0.8)
    assert ep0.success and ep1.phases == ep0.phases  # type: ignore[attr-defined]
    assert len(cmd1) == len(cmd0) and all(
        np.array_equal(a, b) for a, b in zip(cmd0, cmd1, strict=True)
    )
    with pytest.raises(InvalidInputError, match="takes a Terrain"):
        swapped.replace_terrain(step.heights)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match=r"401×121 grid; the new one is 10×10"):
        swapped.replace_terrain(Terrain(np.zeros((10, 10))))
    assert swapped.terrain is step


def test_a_walk_on_the_map_of_its_own_scans_stands_on_the_true_ground(robot: Hexapod) -> None:
    """``run(..., scan=f, elevation=emap)``: the planner is never given the step, only its
    scans of it, mapped at the measured poses; it crosses, and every foot it sets down off
    the riser's own cell (a ramp in the true map, the mean of the riser's returns in the
    scanned one) lands on the true ground, within 1 cm (the lidar's noise, the map's
    cells)."""
    true = Terrain.step(0.05, start=0.5)
    emap = ElevationMap.over(true)
    config = GaitPlannerConfig(planner="classical", lidar=MAPPING_LIDAR)
    gp = GaitPlanner(robot, emap.to_terrain(), config)
    lidar = Lidar(MAPPING_LIDAR, seed=1)
    ep, _ = walk_commands(gp, 0.8, scan=lambda body: lidar.scan(true, body), elevation=emap)
    assert ep.success  # type: ignore[attr-defined]
    assert emap.scans == len(ep.phases)  # type: ignore[attr-defined]
    assert gp.terrain.name == "elevation map" and gp.sim.terrain is gp.terrain
    feet = np.array(ep.footholds).reshape(-1, 3)  # type: ignore[attr-defined]
    feet = feet[np.abs(feet[:, 0] - 0.5) > true.resolution]
    ground = true.height_at(feet[:, 0], feet[:, 1])
    assert np.abs(feet[:, 2] - gp.sim.foot_radius - ground).max() < 0.01
    assert (feet[:, 2] - gp.sim.foot_radius > 0.04).any()  # some of them on the step
    with pytest.raises(InvalidInputError, match="pass scan= as well"):
        walk_commands(gp, 0.8, elevation=emap)
    with pytest.raises(InvalidInputError, match=r"build it with ElevationMap\.over"):
        walk_commands(gp, 0.8, scan=lambda b: lidar.scan(true, b), elevation=ElevationMap())
    assert emap.scans == len(ep.phases)  # type: ignore[attr-defined]


def test_a_slope_passed_long_ago_is_not_where_a_later_pitch_is(robot: Hexapod) -> None:
    """While pitched the body is taken to be on the slope it passed, however far it went:
    unless another feature has been reached since (the course demo: tipping over a step
    down 1.9 m on, the slope policy walked it, its steps were refused and a leg touched)."""
    gp = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(planner="classical"))
    pitched = BodyPose(position=(2.48, 0.0, 0.15), rpy=(0.0, 0.12, 0.0))
    level = BodyPose(position=(2.48, 0.0, 0.15), rpy=(0.0, 0.0, 0.0))
    gp.seen = [(TerrainKind.SLOPE, 0.6, 0.6)]
    assert gp._kind(pitched) == "slope" and gp._kind(level) is None
    gp.seen.append((TerrainKind.STEP_UP, 2.09, 2.09))
    assert gp._kind(pitched) is None  # past the step up's zone: the tripod gait
    on_slope = BodyPose(position=(1.0, 0.0, 0.25), rpy=(0.0, -0.26, 0.0))
    assert gp._kind(on_slope) == "slope"  # the step up lies ahead: still on the slope


def test_a_feature_read_too_near_is_not_remembered(robot: Hexapod) -> None:
    """Nearer than RELIABLE_RANGE's bound a step can read as a slope (the course demo's step
    down did, from 0.29 m): such a reading is not recorded; from farther it is."""
    from hexplan.planner import RELIABLE_RANGE
    from hexplan.terrain.features import TerrainFeature

    gp = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(planner="classical"))
    body = BodyPose(position=(2.45, 0.0, 0.15), rpy=(0.0, 0.0, 0.0))
    assert RELIABLE_RANGE[0] > 0.29
    gp.feature = TerrainFeature(TerrainKind.SLOPE, True, angle=0.2, distance=0.29)
    gp._remember(body)
    assert gp.seen == []
    gp.feature = TerrainFeature(TerrainKind.STEP_DOWN, True, height=-0.06, distance=0.35)
    gp._remember(body)
    assert gp.seen == [(TerrainKind.STEP_DOWN, pytest.approx(2.8), pytest.approx(2.8))]


def test_the_next_feature_is_remembered_from_inside_a_zone(robot: Hexapod) -> None:
    """Inside a remembered feature's zone a new one is recorded only beyond that feature's
    far edge (mixed course 8: a slope 0.45 m past a trench was never remembered, and the
    tripod gait walked it); a slope read from afar becomes the step read nearer, and a step
    stays a step."""
    from hexplan.terrain.features import TerrainFeature

    gp = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(planner="classical"))
    trench = (TerrainKind.TRENCH, 0.57, 0.63)
    gp.seen = [trench]
    body = BodyPose(position=(0.3, 0.0, 0.15), rpy=(0.0, 0.0, 0.0))
    assert gp._kind(body) == "trench"
    gp.feature = TerrainFeature(TerrainKind.STEP_UP, True, height=0.05, distance=0.4)
    gp._remember(body)  # at 0.7 m: the trench's own far side, not 0.2 m beyond its rim
    assert gp.seen == [trench]
    gp.feature = TerrainFeature(TerrainKind.SLOPE, True, angle=0.35, distance=0.77)
    gp._remember(body)  # at 1.07 m: the next feature
    assert gp.seen == [trench, (TerrainKind.SLOPE, pytest.approx(1.07), pytest.approx(1.07))]
    far = BodyPose(position=(1.6, 0.0, 0.15), rpy=(0.0, 0.0, 0.0))
    gp.seen = [(TerrainKind.SLOPE, 2.05, 2.05)]
    gp.feature = TerrainFeature(TerrainKind.STEP_UP, True, height=0.06, distance=0.49)
    gp._remember(far)
    assert gp.seen == [(TerrainKind.STEP_UP, pytest.approx(2.09), pytest.approx(2.09))]
    gp.feature = TerrainFeature(TerrainKind.SLOPE, True, angle=0.2, distance=0.45)
    gp._remember(far)
    assert gp.seen == [(TerrainKind.STEP_UP, pytest.approx(2.09), pytest.approx(2.09))]


def test_a_step_at_a_slopes_top_is_remembered_from_the_slope(robot: Hexapod) -> None:
    """A slope's length is unknown to the memory (its zone reaches 0.5 m past its foot), so
    on a slope a step or trench read more than 0.2 m past the slope's foot is recorded; a
    slope reading there is the slope's own top and is not (mixed courses 8 and 11: the step
    down at a 0.5 m slope's top was never remembered, and a lower leg touched)."""
    from hexplan.terrain.features import TerrainFeature

    gp = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(planner="classical"))
    slope = (TerrainKind.SLOPE, 1.08, 1.08)
    gp.seen = [slope]
    body = BodyPose(position=(1.15, 0.0, 0.3), rpy=(0.0, -0.23, 0.0))
    assert gp._kind(body) == "slope"
    gp.feature = TerrainFeature(TerrainKind.SLOPE, True, angle=0.1, distance=0.35)
    gp._remember(body)  # at 1.5 m: the slope's own top
    assert gp.seen == [slope]
    gp.feature = TerrainFeature(TerrainKind.STEP_DOWN, True, height=-0.07, distance=0.42)
    gp._remember(body)  # at 1.57 m: the step down at its top
    assert gp.seen == [slope, (TerrainKind.STEP_DOWN, pytest.approx(1.57), pytest.approx(1.57))]
    gp.seen = [slope]
    foot = BodyPose(position=(0.85, 0.0, 0.15), rpy=(0.0, 0.0, 0.0))
    gp.feature = TerrainFeature(TerrainKind.STEP_UP, True, height=0.03, distance=0.4)
    gp._remember(foot)  # at 1.25 m: near the slope's foot, not 0.2 m past it
    assert gp.seen == [slope]


class Refusing:
    """A policy whose every step the feasibility check refuses."""

    def __init__(self) -> None:
        self.asked = 0
        self.target_x: float | None = None
        self.last_phase = None

    def plan(self, grids, feet, body, check=None):  # type: ignore[no-untyped-def]
        self.asked += 1
        return None


def refused_walk(robot: Hexapod, gp: GaitPlanner, policy: Refusing, steps: int) -> list[str]:
    """``steps`` planned steps with ``policy`` as the slope policy (the slope's zone from
    x = -0.3 m) and perfect tracking; who chose each."""
    gp._policies["slope"] = policy
    gp.seen = [(TerrainKind.SLOPE, 0.0, 0.0)]
    loop = Kinematic(gp)
    who = []
    for n in range(steps):
        body, feet = loop.observe()
        plan = gp.plan_step(RobotState(body, feet, robot.neutral_configuration(), n))
        assert plan is not None
        who.append(plan.chosen_by)
    return who


@pytest.mark.parametrize(
    ("handover", "on", "asked"),
    [
        (0, (REFUSED_NO_STEP,), 10),
        (3, (REFUSED_NO_STEP,), 3),
        (6, (REFUSED_NO_STEP,), 2),
        (6, None, 10),
    ],
)
def test_a_refused_policy_hands_over_to_the_fallbacks(
    robot: Hexapod, handover: int, on: tuple[str, ...] | None, asked: int
) -> None:
    """Refused (no phase passed): the fallbacks keep ``handover`` more steps when that refusal
    is one to hand over on; by default only stalls and the redundancy rule are."""
    cfg = GaitPlannerConfig(handover_steps=handover)
    if on is not None:
        cfg = replace(cfg, handover_on=on)
    gp = GaitPlanner(robot, Terrain.flat(), cfg)
    policy = Refusing()
    who = refused_walk(robot, gp, policy, 10)
    # asked at steps 0, h + 1, 2 (h + 1), ...; the fallbacks walked every step
    assert policy.asked == asked
    assert all(w.endswith("(fallback)") for w in who)
    assert gp.refusals == {"no phase passed the dry run": asked}


class Seeing(Refusing):
    """A refusing policy that records the terrain, riser and edge rules it is given to plan on."""

    def __init__(self) -> None:
        super().__init__()
        self.terrain = None
        self.seen: list[tuple[object, float, float]] = []

    def plan(self, grids, feet, body, check=None):  # type: ignore[no-untyped-def]
        self.seen.append((self.terrain, self.riser_radius, self.edge_tolerance))  # type: ignore[attr-defined]
        return super().plan(grids, feet, body, check)


@pytest.mark.parametrize(
    ("radius", "edges"), [(0.05, True), (0.0, True), (0.05, False), (0.0, False)]
)
def test_the_policy_plans_on_the_planners_terrain_with_the_riser_and_edge_rules(
    robot: Hexapod, radius: float, edges: bool
) -> None:
    """The policy leaves out cells at a riser's base on the planner's own terrain, as
    ``hexplan evaluate`` has it walk (GaitPolicy.plan), and those at an edge by the
    planner's edge rule; riser_radius 0 and mask_edges False give it neither."""
    from hexplan.rl.env import RISER_HEIGHT, RISER_RADIUS

    assert GaitPlannerConfig().riser_radius == RISER_RADIUS
    assert GaitPlannerConfig().riser_height == RISER_HEIGHT
    terrain = Terrain.step(0.06, start=0.4)
    cfg = GaitPlannerConfig(riser_radius=radius, mask_edges=edges, edge_tolerance=0.012)
    gp = GaitPlanner(robot, terrain, cfg)
    policy = Seeing()
    refused_walk(robot, gp, policy, 2)
    on = terrain if radius or edges else None
    assert policy.seen == [(on, radius, 0.012 if edges else math.inf)] * len(policy.seen)
    assert policy.seen


@pytest.mark.parametrize("edges", [True, False])
def test_the_policies_choose_their_steps_off_edges(robot: Hexapod, edges: bool) -> None:
    """The course demo's walk (perfect tracking): with the edge rule in the policies' mask,
    the rule refuses none of their steps and none of their feet lands at an edge; without
    it, it refuses some, and the fallbacks walk those steps."""
    terrain = Terrain.demo_course()
    gp = GaitPlanner(robot, terrain, GaitPlannerConfig(mask_edges=edges))
    loop = Kinematic(gp)
    backend = MockBackend(robot.lower, robot.upper, robot.neutral_configuration())
    plans = []
    raw = gp.plan_step

    def plan_step(state, cloud=None):  # type: ignore[no-untyped-def]
        plans.append(raw(state, cloud))
        return plans[-1]

    gp.plan_step = plan_step  # type: ignore[method-assign]
    ep = gp.run(backend, loop.observe, 3.2, max_steps=150)
    assert ep.success, ep.reason
    learned = [p for p in plans if p is not None and p.chosen_by.startswith("learned:")]
    assert {p.chosen_by for p in learned} >= {"learned:trench", "learned:step_up"}
    for p in learned:
        landed = p.feet[-1][list(p.action.phase.swing_legs)]
        at_edge = terrain.unevenness(landed[:, 0], landed[:, 1], gp.config.edge_radius) > 0.01
        assert not at_edge.any()  # held to the rule either way
    if edges:
        assert REFUSED_EDGE not in gp.refusals
    else:
        assert gp.refusals[REFUSED_EDGE] >= 10


@settings(max_examples=80, deadline=None)
@given(
    y=st.floats(-0.5, 0.5),
    yaw=st.floats(-0.7, 0.7),
    path=st.floats(-0.5, 0.5),
    cap=st.sampled_from([0.0, 0.004, 0.01, 0.05]),
    band=st.sampled_from([0.0, 0.05]),
)
def test_the_steering_turns_the_grids_toward_the_path(
    robot: Hexapod, y: float, yaw: float, path: float, cap: float, band: float
) -> None:
    """Off the path by steer_band or more, the grids move across the heading by
    advance · sin(θ − ψ), capped at steer_shift: toward the path's point steer_lookahead
    ahead, from any heading (not at all within the band, without a path, or with
    steer_shift 0); plan_step builds them around the body so moved."""
    cfg = GaitPlannerConfig(planner="tripod", steer_shift=cap, steer_band=band)
    gp = GaitPlanner(robot, Terrain.flat(), cfg)
    body = BodyPose(position=np.array([0.3, y, 0.1]), rpy=np.array([0.02, -0.03, yaw]))
    assert gp.steer_offset(body) == 0.0  # no path yet
    gp.path_y = path
    s = gp.steer_offset(body)
    turn = math.atan2(path - y, gp.config.steer_lookahead) - yaw  # θ − ψ
    want = gp.classical.config.advance * math.sin(turn)
    if abs(y - path) < gp.config.steer_band:
        want = 0.0
    assert s == pytest.approx(max(-cap, min(cap, want)), abs=1e-15)
    assert abs(s) <= cap and s * math.sin(turn) >= 0  # toward the path's point
    # the grids are built around the body moved by s to its left
    s0 = gp.sim.reset(0.0)
    state = RobotState(body, s0.feet, s0.q, 0)
    seen = []
    raw = gp.sim.grids
    gp.sim.grids = lambda st, rng: seen.append(st.body) or raw(st, rng)  # type: ignore[method-assign]
    gp.plan_step(state)
    left = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    np.testing.assert_allclose(seen[0].position, body.position + s * left, atol=1e-15)
    np.testing.assert_array_equal(seen[0].rpy, body.rpy)


@pytest.mark.parametrize("planner", ["learned", "classical"])
def test_the_steering_keeps_a_walk_on_its_path(robot: Hexapod, planner: str) -> None:
    """The validation's 33° slope of seed 0, perfectly tracked: the slope policy sets its
    feet to the right (its reward weighs only progress along x), and without steering the
    learned planner's body ends some 0.3 m off the path; steered (the grids moved, the
    policy's feet kept in their lane), within 3 cm. The classical planner keeps within a
    band of 5 cm by itself, where the steering leaves every step as it was."""
    from hexplan.validate import scenario

    terrain, target = scenario("slope", 0)
    off, feet = {}, {}
    band = 0.0 if planner == "learned" else 0.05
    for shift in (0.0, 0.01):
        cfg = GaitPlannerConfig(planner=planner, steer_shift=shift, steer_band=band)  # type: ignore[arg-type]
        gp = GaitPlanner(robot, terrain, cfg)
        loop = Kinematic(gp)
        backend = MockBackend(robot.lower, robot.upper, robot.neutral_configuration())
        ep = gp.run(backend, loop.observe, target, max_steps=150)
        assert ep.success, ep.reason
        assert gp.path_y == ep.path_y == ep.body[0].position[1]  # the start's y
        off[shift], feet[shift] = ep.max_off_path, np.array(ep.footholds)
    if planner == "learned":
        assert off[0.0] > 0.2 and off[0.01] < 0.03
    else:
        assert off[0.0] < band
        np.testing.assert_array_equal(feet[0.01], feet[0.0])


def test_a_walk_keeps_to_the_path_it_is_given(robot: Hexapod) -> None:
    gp = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(planner="tripod", steer_shift=0.01))
    loop = Kinematic(gp)
    backend = MockBackend(robot.lower, robot.upper, robot.neutral_configuration())
    ep = gp.run(backend, loop.observe, 0.8, max_steps=60, path_y=0.06)
    assert ep.success and gp.path_y == ep.path_y == 0.06
    assert ep.max_off_path == pytest.approx(0.06, abs=0.005)  # from 0.06 m to its right
    assert abs(ep.body[-1].position[1] - 0.06) < 0.02
    with pytest.raises(InvalidInputError, match="path_y"):
        gp.run(backend, loop.observe, 0.8, path_y=math.nan)


def test_the_handover_can_go_to_the_classical_planner(robot: Hexapod) -> None:
    cfg = GaitPlannerConfig(
        handover_steps=2, handover_to="classical", handover_on=(REFUSED_NO_STEP,)
    )
    who = refused_walk(robot, GaitPlanner(robot, Terrain.flat(), cfg), Refusing(), 4)
    # refused: the tripod gait first (eq. 17); handing over: the classical planner first
    assert who == [
        "tripod (fallback)",
        "classical (fallback)",
        "classical (fallback)",
        "tripod (fallback)",
    ]


class TripodAhead:
    """A policy stub: the first tripod's feet 40 mm ahead (onto a step's edge if one is there)."""

    def __init__(self, terrain: Terrain) -> None:
        self.terrain = terrain
        self.target_x: float | None = None
        self.last_phase = None

    def plan(self, grids, feet, body, check=None):  # type: ignore[no-untyped-def]
        from hexplan.phase import GAITS
        from hexplan.phase.action import GaitAction

        phase = GAITS["tripod"][0]
        f = np.array(feet, dtype=float)
        f[list(phase.swing_legs), 0] += 0.04
        f[list(phase.swing_legs), 2] = (
            self.terrain.height_at(f[list(phase.swing_legs), 0], f[list(phase.swing_legs), 1])
            + 0.012
        )
        a = GaitAction.to(phase, f)
        return a if check is None or check(a) else None


@pytest.mark.parametrize("tolerance", [0.01, math.inf])
def test_a_foothold_on_an_edge_is_refused(robot: Hexapod, tolerance: float) -> None:
    start = GaitPlanner(robot, Terrain.flat()).sim.reset(0.0)
    x_edge = float(start.feet[0, 0]) + 0.04
    terrain = Terrain.step(0.08, start=x_edge)
    gp = GaitPlanner(robot, terrain, GaitPlannerConfig(edge_tolerance=tolerance))
    gp._policies["step_up"] = TripodAhead(terrain)
    gp.seen = [(TerrainKind.STEP_UP, x_edge, x_edge)]
    s = gp.sim.reset(0.0)
    plan = gp.plan_step(RobotState(s.body, s.feet, s.q, 0))
    assert plan is not None
    if math.isfinite(tolerance):
        assert gp.refusals == {REFUSED_EDGE: 1}
        assert plan.chosen_by.endswith("(fallback)")
        landed = plan.feet[-1][list(plan.action.phase.swing_legs)]
        assert (terrain.unevenness(landed[:, 0], landed[:, 1]) <= 0.01).all()
    else:
        assert plan.chosen_by == "learned:step_up" and not gp.refusals


@pytest.mark.parametrize("lift", [0.0, 0.02, 0.4])
def test_a_step_that_leaves_a_support_leg_unable_to_lift_is_refused(
    robot: Hexapod, lift: float
) -> None:
    # the policy's tripod step 40 mm ahead on flat ground: every leg can lift 20 mm after
    # it, none 0.4 m (the rule then refuses the tripod fallback too; the classical one walks)
    terrain = Terrain.flat()
    gp = GaitPlanner(robot, terrain, GaitPlannerConfig(lift_height=lift))
    gp._policies["step_up"] = TripodAhead(terrain)
    gp.seen = [(TerrainKind.STEP_UP, 0.1, 0.1)]
    s = gp.sim.reset(0.0)
    plan = gp.plan_step(RobotState(s.body, s.feet, s.q, 0))
    assert plan is not None
    if lift < 0.1:
        assert plan.chosen_by == "learned:step_up" and not gp.refusals
        raised = plan.feet[-1] + (0.0, 0.0, 0.02)  # what the rule asks of the step taken
        assert robot.inverse_kinematics(raised, plan.body[-1]).reachable.all()
    else:
        assert gp.refusals == {REFUSED_LIFT: 1}
        assert plan.chosen_by == "classical (fallback)"


@pytest.mark.parametrize("behind", [0, 3])
def test_after_a_free_gait_step_the_tripod_swings_the_leg_with_least_room(
    robot: Hexapod, behind: int
) -> None:
    from hexplan.phase import PHASES
    from hexplan.phase.redundancy import redundancy

    gp = GaitPlanner(robot, Terrain.flat())
    s = gp.sim.reset(0.0)
    feet = s.feet.copy()
    feet[behind, 0] -= 0.06  # this foot far back: the least room along +x
    state = RobotState(s.body, feet, s.q, 0)
    room = redundancy(robot, feet, s.body)
    assert int(np.argmin(room)) == behind
    grids = gp.sim.grids(state, gp.rng)
    gp.last_phase = next(p for p in PHASES if p.swing_legs == (1, 4))
    a = gp._tripod(grids, state, lambda _: True)
    assert a is not None and behind in a.phase.swing_legs
    gp.last_phase = None  # the first step: the cycle's first tripod, whatever the room
    b = gp._tripod(grids, state, lambda _: True)
    assert b is not None and b.phase.swing_legs == (0, 2, 4)


@pytest.mark.parametrize("pit", [0.03, math.inf])
def test_a_foothold_in_a_trench_is_refused(robot: Hexapod, pit: float) -> None:
    # a trench 0.1 m wide and 0.05 m deep around where the policy puts the front right foot:
    # its bottom is flat there (no edge within 30 mm) and within reach
    start = GaitPlanner(robot, Terrain.flat()).sim.reset(0.0)
    x_mid = float(start.feet[0, 0]) + 0.04
    terrain = Terrain.trench(0.1, depth=0.05, start=x_mid - 0.05)
    gp = GaitPlanner(robot, terrain, GaitPlannerConfig(pit_depth=pit))
    gp._policies["trench"] = TripodAhead(terrain)
    gp.seen = [(TerrainKind.TRENCH, x_mid - 0.05, x_mid + 0.05)]
    s = gp.sim.reset(0.0)
    plan = gp.plan_step(RobotState(s.body, s.feet, s.q, 0))
    assert plan is not None
    landed = plan.feet[-1][list(plan.action.phase.swing_legs)]
    depth = terrain.pit_depth(landed[:, 0], landed[:, 1])
    if math.isfinite(pit):
        assert gp.refusals == {REFUSED_PIT: 1}
        assert plan.chosen_by.endswith("(fallback)") and (depth <= 0.03).all()
    else:  # the rule off: the policy's step, its front right foot on the trench's bottom
        assert plan.chosen_by == "learned:trench" and not gp.refusals
        assert depth.max() == pytest.approx(0.05)


class EdgeFirst:
    """A classical-planner stub: the front right foot 40 mm ahead onto a step's edge, else
    the rear right foot 40 mm ahead on flat ground, whichever ``check`` passes first."""

    def __init__(self, terrain: Terrain) -> None:
        self.terrain = terrain

    def plan(self, grids, feet, body, check=None):  # type: ignore[no-untyped-def]
        from hexplan.phase import PHASES
        from hexplan.phase.action import GaitAction

        for leg in (0, 2):
            phase = next(p for p in PHASES if p.swing_legs == (leg,))
            f = np.array(feet, dtype=float)
            f[leg, 0] += 0.04
            f[leg, 2] = self.terrain.height_at(f[leg, 0], f[leg, 1]) + 0.012
            a = GaitAction.to(phase, f)
            if check is None or check(a):
                return a
        return None


@pytest.mark.parametrize("tolerance", [0.01, math.inf])
def test_the_classical_fallback_searches_off_edges_first(robot: Hexapod, tolerance: float) -> None:
    start = GaitPlanner(robot, Terrain.flat()).sim.reset(0.0)
    x_edge = float(start.feet[0, 0]) + 0.04
    terrain = Terrain.step(0.08, start=x_edge)
    # the policy's and the tripod gait's steps refused (no leg can lift 0.4 m after them)
    gp = GaitPlanner(robot, terrain, GaitPlannerConfig(edge_tolerance=tolerance, lift_height=0.4))
    gp._policies["step_up"] = TripodAhead(terrain)
    gp.classical = EdgeFirst(terrain)  # type: ignore[assignment]
    gp.seen = [(TerrainKind.STEP_UP, x_edge, x_edge)]
    s = gp.sim.reset(0.0)
    plan = gp.plan_step(RobotState(s.body, s.feet, s.q, 0))
    assert plan is not None and plan.chosen_by == "classical (fallback)"
    assert plan.action.phase.swing_legs == ((2,) if math.isfinite(tolerance) else (0,))


@pytest.mark.parametrize("tolerance", [0.01, math.inf])
def test_the_classical_planner_searches_off_edges_first(robot: Hexapod, tolerance: float) -> None:
    start = GaitPlanner(robot, Terrain.flat()).sim.reset(0.0)
    x_edge = float(start.feet[0, 0]) + 0.04
    terrain = Terrain.step(0.08, start=x_edge)
    gp = GaitPlanner(
        robot, terrain, GaitPlannerConfig(planner="classical", edge_tolerance=tolerance)
    )
    gp.classical = EdgeFirst(terrain)  # type: ignore[assignment]
    s = gp.sim.reset(0.0)
    plan = gp.plan_step(RobotState(s.body, s.feet, s.q, 0))
    # its own step either way (not a fallback's); the foot on the edge only when unguarded
    assert plan is not None and plan.chosen_by == "classical"
    assert plan.action.phase.swing_legs == ((2,) if math.isfinite(tolerance) else (0,))


class Offers:
    """A classical-planner stub: single-leg steps, each ``(leg, dx)`` moving that foot ``dx``
    [m] ahead onto the ground, the first that ``check`` passes."""

    def __init__(self, terrain: Terrain, steps: list[tuple[int, float]]) -> None:
        self.terrain, self.steps = terrain, steps

    def plan(self, grids, feet, body, check=None):  # type: ignore[no-untyped-def]
        from hexplan.phase import PHASES
        from hexplan.phase.action import GaitAction

        for leg, dx in self.steps:
            phase = next(p for p in PHASES if p.swing_legs == (leg,))
            f = np.array(feet, dtype=float)
            f[leg, 0] += dx
            f[leg, 2] = self.terrain.height_at(f[leg, 0], f[leg, 1]) + 0.012
            a = GaitAction.to(phase, f)
            if check is None or check(a):
                return a
        return None


@pytest.mark.parametrize("behind", [None, False, True])
def test_the_classical_planner_may_set_a_foot_down_beside_a_risers_foot(
    robot: Hexapod, behind: bool | None
) -> None:
    # the front right foot 40 mm ahead lands 30 mm past a step down's edge, where the ground
    # rises behind it; the other offer, the rear right foot set down where it stands, gets
    # nowhere and is the last resort's pick. The classical planner's guarded search counts
    # only a riser in front of a foot (riser_behind None or False), so it takes the step down
    start = GaitPlanner(robot, Terrain.flat()).sim.reset(0.0)
    x_edge = float(start.feet[0, 0]) + 0.01
    terrain = Terrain.step(-0.08, start=x_edge)
    offers = [(2, 0.0), (0, 0.04)]
    gp = GaitPlanner(robot, terrain, GaitPlannerConfig(planner="classical", riser_behind=behind))
    gp.classical = Offers(terrain, offers)  # type: ignore[assignment]
    s = gp.sim.reset(0.0)
    plan = gp.plan_step(RobotState(s.body, s.feet, s.q, 0))
    assert plan is not None and plan.chosen_by == "classical"
    assert plan.action.phase.swing_legs == ((2,) if behind else (0,))
    foot = s.feet[0] + [0.04, 0.0, 0.0]
    assert terrain.height_at(foot[0], foot[1]) < -0.05  # down the step, at its edge
    assert terrain.unevenness([foot[0]], [foot[1]])[0] > gp.config.edge_tolerance
    assert terrain.rise([foot[0]], [foot[1]])[0] > gp.config.edge_tolerance
    assert terrain.rise([foot[0]], [foot[1]], ahead=(1.0, 0.0))[0] == 0.0
    # with every guard off there is only the last resort: the first offer that passes
    off = GaitPlannerConfig(
        planner="classical", edge_tolerance=math.inf, pit_depth=math.inf, hang_height=math.inf
    )
    gu = GaitPlanner(robot, terrain, off)
    gu.classical = Offers(terrain, offers)  # type: ignore[assignment]
    plan = gu.plan_step(RobotState(s.body, s.feet, s.q, 0))
    assert plan is not None and plan.action.phase.swing_legs == (2,)


def test_a_planner_without_options_stops_cleanly(robot: Hexapod) -> None:
    # a trench far too wide, no fallback: the tripod gait has nowhere to step
    terrain = Terrain.trench(0.6, depth=0.5, start=0.25)
    gp = GaitPlanner(robot, terrain, GaitPlannerConfig(planner="tripod", fallback=False))
    loop = Kinematic(gp)
    backend = MockBackend(robot.lower, robot.upper, robot.neutral_configuration())
    ep = gp.run(backend, loop.observe, 2.0, max_steps=40)
    assert not ep.success and "no feasible step" in ep.reason
    assert ep.events and ep.events[-1][1] == ep.reason
    # the event before says how the candidates' dry runs ended, as the planner kept it
    assert gp.infeasible and all(re.fullmatch(r"\d+ × \S.*", t) for t in gp.infeasible)
    assert ep.events[-2][1].endswith("the candidates' dry runs: " + ", ".join(gp.infeasible))
    counts = [int(t.split(" × ")[0]) for t in gp.infeasible]
    assert counts == sorted(counts, reverse=True)


def test_the_tally_of_a_cycle_without_a_step(robot: Hexapod) -> None:
    from hexplan.planner import _tally
    from hexplan.sim.quasistatic import Outcome, StepResult

    state = GaitPlanner(robot, Terrain.flat()).sim.reset(0.0)
    reach = StepResult(state, Outcome.OUT_OF_REACH, 0.0, reason="legs [0]")
    fell = StepResult(state, Outcome.FELL, -0.01)
    passed = StepResult(state, Outcome.OK, 0.05)
    # a dry run reused for several candidates (the same cells) counts once
    results = [reach, StepResult(state, Outcome.OUT_OF_REACH, 0.0, reason="legs [0]"), fell]
    assert _tally([*results, reach, passed]) == (
        "2 × out_of_reach (legs [0])",
        "1 × fell",
        "1 × passed the dry run",
    )
    assert _tally([]) == ()


def test_a_leg_measured_a_hair_past_its_limit_is_planned_from_the_limit(robot: Hexapod) -> None:
    # the front right coxa measured 7e-5 rad past its lower limit (as pybullet's servo left
    # it on trench seed 40): its foot is out of reach, so no step can lift it or stand on it
    def measured(gp: GaitPlanner, past: float) -> RobotState:
        s = gp.sim.reset(0.0)
        q = np.array(s.q, dtype=float)
        q[0, 0] = robot.lower[0, 0] - past
        return RobotState(s.body, robot.foot_positions(q, s.body), q, 0)

    strict = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(limit_slack=0.0))
    assert strict.plan_step(measured(strict, 7e-5)) is None
    assert any("legs [0] at swing sample 0: unreachable" in t for t in strict.infeasible)
    assert any("stance legs [0]: ['coxa_limit']" in t for t in strict.infeasible)

    gp = GaitPlanner(robot, Terrain.flat())
    state = measured(gp, 7e-5)
    plan = gp.plan_step(state)
    assert plan is not None and plan.at_limits == (0,) and gp.infeasible == ()
    assert (plan.q >= robot.lower - 1e-12).all() and (plan.q <= robot.upper + 1e-12).all()
    assert gp.last_plan is plan
    # planned from the foot at the limit, a hair from the measured one; the other legs keep
    # their measured feet
    at_limits = gp._at_limits(state)
    assert at_limits is not None and at_limits[1] == (0,)
    held = at_limits[0]
    assert robot.lower[0, 0] < held.q[0, 0] < robot.lower[0, 0] + 1e-8
    assert 0 < np.linalg.norm(held.feet[0] - state.feet[0]) < 1e-4
    assert np.array_equal(held.feet[1:], state.feet[1:])
    # further past than limit_slack, or within the limits: nothing to move
    assert gp._at_limits(measured(gp, 0.05)) is None
    assert gp._at_limits(gp.sim.reset(0.0)) is None


def test_walks_in_pybullet(robot: Hexapod) -> None:
    from hexplan.sim.pybullet_world import PyBulletBackend, PyBulletWorld

    terrain = Terrain.slope(math.radians(12), start=0.15)
    with PyBulletWorld(robot, terrain) as world:
        world.step(0.3)
        gp = GaitPlanner(robot, terrain, GaitPlannerConfig(planner="tripod"))
        ep = gp.run(PyBulletBackend(world), world.observe, 0.35, max_steps=25, fell=world.fallen)
        assert ep.success, ep.reason
        assert world.foot_contacts().sum() >= 3 and not world.body_contact()
        assert ep.body[-1].rpy[1] < -0.1  # pitched nose-up on the slope


def test_bad_config() -> None:
    with pytest.raises(InvalidInputError, match="planner must be"):
        GaitPlannerConfig(planner="dqn")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="mask_edges"):
        GaitPlannerConfig(mask_edges="yes")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="control_period"):
        GaitPlannerConfig(step_time=0.1, control_period=0.5)
    with pytest.raises(InvalidInputError, match="handover_steps"):
        GaitPlannerConfig(handover_steps=-1)
    with pytest.raises(InvalidInputError, match="stall_window"):
        GaitPlannerConfig(stall_window=-1)
    with pytest.raises(InvalidInputError, match="unknown refusals"):
        GaitPlannerConfig(handover_on=("bored",))
    with pytest.raises(InvalidInputError, match="edge_tolerance"):
        GaitPlannerConfig(edge_radius=0.0)
    with pytest.raises(InvalidInputError, match="riser_behind"):
        GaitPlannerConfig(riser_behind="yes")  # type: ignore[arg-type]
    for slack in (-0.01, math.nan, math.inf):
        with pytest.raises(InvalidInputError, match="limit_slack"):
            GaitPlannerConfig(limit_slack=slack)
    with pytest.raises(InvalidInputError, match="lift_height"):
        GaitPlannerConfig(lift_height=math.nan)
    with pytest.raises(InvalidInputError, match="pit_depth"):
        GaitPlannerConfig(pit_depth=0.0)
    with pytest.raises(InvalidInputError, match="pit_reach"):
        GaitPlannerConfig(pit_reach=math.inf)
    for bad in (-0.01, math.nan):
        with pytest.raises(InvalidInputError, match="riser_radius"):
            GaitPlannerConfig(riser_radius=bad)
    with pytest.raises(InvalidInputError, match="riser_height"):
        GaitPlannerConfig(riser_height=math.inf)
    for bad in (-0.01, math.nan, math.inf):
        with pytest.raises(InvalidInputError, match="steer_shift"):
            GaitPlannerConfig(steer_shift=bad)
    for bad in (0.0, math.inf, math.nan):
        with pytest.raises(InvalidInputError, match="steer_lookahead"):
            GaitPlannerConfig(steer_lookahead=bad)
    for bad in (0.0, -0.01, math.nan):
        with pytest.raises(InvalidInputError, match="steer_lane"):
            GaitPlannerConfig(steer_lane=bad)
    assert GaitPlannerConfig(steer_lane=math.inf).steer_lane == math.inf  # off
    # the learned planner steers by default, the others do not; 0 turns it off
    assert GaitPlannerConfig().steering == planner_module.STEER_SHIFT == 0.01
    assert GaitPlannerConfig(planner="classical").steering == 0.0
    assert GaitPlannerConfig(planner="tripod", steer_shift=0.02).steering == 0.02
    assert GaitPlannerConfig(steer_shift=0.0).steering == 0.0
    for bad in (-0.01, math.nan, math.inf):
        with pytest.raises(InvalidInputError, match="steer_band"):
            GaitPlannerConfig(steer_band=bad)


def test_a_scan_that_sees_nothing_keeps_the_last_estimate(robot: Hexapod) -> None:
    from hexplan.model import BodyPose

    gp = GaitPlanner(robot, Terrain.step(0.05, start=0.5))
    s = gp.sim.reset(0.0)
    for _ in range(4):
        seen = gp.perceive(s.body)
    assert seen is not None
    up_high = BodyPose(position=(0.0, 0.0, 50.0))  # far beyond the lidar's range
    assert len(gp.lidar.scan(gp.terrain, up_high).points) == 0
    assert gp.perceive(up_high) is seen


def test_a_given_point_cloud_is_what_the_planner_perceives(robot: Hexapod) -> None:
    """plan_step(state, cloud): a real sensor's scan in place of the simulated lidar's."""
    from hexplan.terrain import Lidar

    gp = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(planner="tripod"))
    s = gp.sim.reset(0.0)
    state = RobotState(s.body, s.feet, s.q, 0)
    cloud = Lidar(seed=1).scan(Terrain.step(0.08, start=0.45), s.body)
    for _ in range(4):
        plan = gp.plan_step(state, cloud)
    assert plan is not None and gp.feature is not None
    assert gp.feature.kind is TerrainKind.STEP_UP
    own = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(planner="tripod"))
    for _ in range(4):
        own.plan_step(state)  # its own lidar, on its own (flat) terrain
    assert own.feature is not None and own.feature.kind is TerrainKind.FLAT


def test_a_leg_already_on_the_terrain_does_not_end_the_walk(robot: Hexapod) -> None:
    """Measured feet can leave a link on the terrain by the planner's check (in pybullet a
    slipped foot left every step failing at its first sample): the leg is tolerated while it
    stands, and the plan says so."""
    z_hip = GaitPlanner(robot, Terrain.flat()).sim.reset(0.0).body.position[2]
    h = np.zeros((61, 61))
    h[44, 39] = z_hip - robot.geometry.legs[5].coxa_radius + 0.004  # into leg 5's hip
    terrain = Terrain(h, resolution=0.01, origin=(-0.3, -0.3))
    gp = GaitPlanner(robot, terrain, GaitPlannerConfig(planner="tripod", fallback=False))
    s = gp.sim.reset(0.0)
    plan = gp.plan_step(RobotState(s.body, s.feet, s.q, 0))
    assert plan is not None and plan.tolerated == (5,)
    assert 5 in plan.action.phase.support_legs  # swinging it would not clear the post
    clear = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(planner="tripod"))
    assert clear.plan_step(RobotState(s.body, s.feet, s.q, 0)).tolerated == ()  # type: ignore[union-attr]


@pytest.mark.parametrize("hang", [0.025, math.inf])
def test_a_hanging_foot_is_swung_not_stood_on(robot: Hexapod, hang: float) -> None:
    """A measured foot 50 mm above the ground carries nothing: with ``hang_height`` below
    that the learned planner's tripod step that keeps it as a support is refused, and the
    other tripod swings it; with the rule off the first tripod keeps standing on it."""
    gp = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(hang_height=hang))
    s = gp.sim.reset(0.0)
    first = gp.plan_step(RobotState(s.body, s.feet, s.q, 0))
    assert first is not None and first.chosen_by == "tripod"
    leg = first.action.phase.support_legs[0]
    feet = s.feet.copy()
    feet[leg, 2] += 0.05
    gp = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(hang_height=hang))
    plan = gp.plan_step(RobotState(s.body, feet, s.q, 0))
    assert plan is not None
    if math.isfinite(hang):
        assert leg in plan.action.phase.swing_legs
        assert gp._hanging.tolist() == [k == leg for k in range(6)]
    else:
        assert plan.action.phase == first.action.phase and not gp._hanging.any()
    with pytest.raises(InvalidInputError, match="hang_height"):
        GaitPlannerConfig(hang_height=0.0)


def test_which_feet_hang(robot: Hexapod) -> None:
    """Over a narrow trench at the rims' height a foot hangs; on a rim's corner, or on the
    ground, it does not."""
    terrain = Terrain.trench(0.05, depth=0.24, start=0.305)
    gp = GaitPlanner(robot, terrain)
    feet = gp.sim.reset(0.0).feet.copy()
    r = gp.sim.foot_radius
    feet[3] = (0.33, feet[3, 1], r)  # over the trench's middle, level with the rims
    feet[4] = (0.30, feet[4, 1], r)  # its sphere on the near rim's corner
    feet[5] = (feet[5, 0], feet[5, 1], r + 0.09)  # 90 mm up: within the default 0.1 m
    assert gp._hangs(feet).tolist() == [False, False, False, True, False, False]
    feet[5, 2] = r + 0.11
    assert gp._hangs(feet).tolist() == [False, False, False, True, False, True]
    feet[5, :2] = (5.0, 5.0)  # off the map: the ground is unknown there, not far below
    assert gp._hangs(feet).tolist() == [False, False, False, True, False, False]


class Forward:
    """A policy that always plans the tripod gait's next step (forward, feasible)."""

    def __init__(self) -> None:
        self.tripod = TripodPlanner()
        self.target_x: float | None = None
        self.last_phase = None

    def plan(self, grids, feet, body, check=None):  # type: ignore[no-untyped-def]
        a = self.tripod.plan(grids, feet, body)
        return a if a is not None and (check is None or check(a)) else None


@pytest.mark.parametrize(("window", "moves"), [(2, False), (0, False), (2, True)])
def test_a_policy_that_plans_forward_but_stays_in_place_gives_way(
    robot: Hexapod, window: int, moves: bool
) -> None:
    """Every step plans progress; when the measured body does not follow (it rocks in place,
    as the slope policy's did in pybullet), the policy's third step is refused as a stall and
    the fallbacks take over. Off (window 0), or with the body following, the policy walks."""
    gp = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(stall_window=window))
    gp._policies["slope"] = Forward()
    gp.seen = [(TerrainKind.SLOPE, 0.0, 0.0)]
    loop = Kinematic(gp)
    start = loop.observe()
    who = []
    for n in range(5):
        body, feet = loop.observe() if moves else start
        plan = gp.plan_step(RobotState(body, feet, robot.neutral_configuration(), n))
        assert plan is not None and plan.dry_run.progress > gp.config.stall_progress
        who.append(plan.chosen_by)
    if window and not moves:
        assert who[:2] == ["learned:slope"] * 2
        assert all(w.endswith("(fallback)") for w in who[2:])  # refused, then handed over
        assert gp.refusals == {REFUSED_STALL: 1}
    else:
        assert who == ["learned:slope"] * 5 and not gp.refusals


@settings(max_examples=300, deadline=None)
@given(
    xp=st.lists(st.floats(-2.0, 2.0), min_size=2, max_size=9, unique=True).map(sorted),
    fp=st.lists(st.floats(-1e3, 1e3) | st.just(np.inf) | st.just(np.nan), min_size=9, max_size=9),
    data=st.data(),
)
def test_interpolation_is_numpys(xp: list[float], fp: list[float], data: st.DataObject) -> None:
    """The trajectory pass's ``_interp`` is ``np.interp`` to the bit: between knots, on them,
    past both ends, at NaN, and over infinite or NaN values (numpy's retries)."""
    x = np.array(xp)
    f = np.array(fp[: len(xp)])
    at = data.draw(
        st.lists(
            st.sampled_from(xp) | st.floats(-3.0, 3.0) | st.just(np.nan), min_size=1, max_size=8
        )
    )
    want = np.interp(np.array(at), x, f)
    got = np.array([planner_module._interp(v, x, f) for v in at])
    assert got.tobytes() == want.tobytes()


def test_a_steps_joint_targets_are_the_numpy_lines(robot: Hexapod) -> None:
    """``_joint_targets`` gives what the trajectory's numpy lines gave, to the bit: the body
    along its path, the swing feet along theirs, the rotations and the feet in the body."""
    rng = np.random.default_rng(5)
    for k, K, S, legs in ((25, 3, 9, [0, 2, 4]), (7, 2, 12, [1]), (40, 5, 9, [])):
        ts = np.linspace(0.0, 1.0, k + 1)[1:]
        knots, s = np.linspace(0.0, 1.0, K), np.linspace(0.0, 1.0, S)
        P, A = rng.normal(0, 0.3, (K, 3)), rng.normal(0, 0.4, (K, 3))
        feet, paths = rng.normal(0, 0.2, (6, 3)), rng.normal(0, 0.2, (len(legs), S, 3))
        Pt, At, F = np.empty((k, 3)), np.empty((k, 3)), np.empty((k, 6, 3))
        R, in_body = np.empty((k, 3, 3)), np.empty((k, 6, 3))
        planner_module._joint_targets(
            ts, knots, P, A, feet, np.array(legs, dtype=np.intp), s,
            paths.reshape(len(legs), S, 3), Pt, At, F, R, in_body,
        )  # fmt: skip
        want_P = np.column_stack([np.interp(ts, knots, P[:, d]) for d in range(3)])
        want_A = np.column_stack([np.interp(ts, knots, A[:, d]) for d in range(3)])
        want_F = np.broadcast_to(feet, (k, 6, 3)).copy()
        for i, leg in enumerate(legs):
            want_F[:, leg] = np.column_stack([np.interp(ts, s, paths[i, :, d]) for d in range(3)])
        want_R = rotations_from_rpy(want_A)
        for got, want in (
            (Pt, want_P), (At, want_A), (F, want_F), (R, want_R),
            (in_body, (want_F - want_P[:, None]) @ want_R),
        ):  # fmt: skip
            assert got.tobytes() == want.tobytes()
