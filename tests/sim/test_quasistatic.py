"""The quasi-static simulator: each outcome on purpose, purity, standing on every terrain."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexplan.errors import InvalidInputError
from hexplan.model import Hexapod
from hexplan.phase import GAITS, Phase
from hexplan.phase.action import GaitAction
from hexplan.phase.swing import SwingConfig, swing_paths
from hexplan.sim import Outcome, QuasiStaticConfig, QuasiStaticSimulator
from hexplan.sim.batch import OUTCOMES, BatchQuasiStaticSimulator
from hexplan.terrain import Segment, Terrain


@pytest.fixture(scope="module")
def flat_sim(robot: Hexapod) -> QuasiStaticSimulator:
    return QuasiStaticSimulator(robot, Terrain.flat())


def forward(state, phase: Phase, dx: float) -> GaitAction:  # type: ignore[no-untyped-def]
    feet = state.feet.copy()
    feet[list(phase.swing_legs), 0] += dx
    return GaitAction.to(phase, feet)


def test_reset_stands_on_the_ground(robot: Hexapod) -> None:
    for terrain in (
        Terrain.flat(),
        Terrain.slope(math.radians(20), start=-1.0, length=3.0),
        Terrain.rough(0.02, seed=1),
    ):
        sim = QuasiStaticSimulator(robot, terrain)
        s = sim.reset(0.2)
        ground = terrain.height_at(s.feet[:, 0], s.feet[:, 1])
        np.testing.assert_allclose(s.feet[:, 2], ground + sim.foot_radius)
        np.testing.assert_allclose(robot.foot_positions(s.q, s.body), s.feet, atol=1e-9)
    slope = QuasiStaticSimulator(
        robot, Terrain.slope(math.radians(20), start=-1.0, length=3.0)
    ).reset(0.2)
    assert slope.body.rpy[1] == pytest.approx(-math.radians(20), abs=1e-6)  # nose up, along it


def test_a_tripod_step_moves_forward_and_is_pure(flat_sim: QuasiStaticSimulator) -> None:
    s = flat_sim.reset(0.0)
    feet_before = s.feet.copy()
    res = flat_sim.step(s, forward(s, GAITS["tripod"][0], 0.06))
    assert res.outcome is Outcome.OK and res.margin > 0.05
    assert res.progress == pytest.approx(0.03, abs=1e-9)  # three feet by 6 cm: the centroid by 3
    np.testing.assert_array_equal(s.feet, feet_before)  # the input state is untouched
    assert res.state.steps == 1


def test_cell_actions_use_the_grids(flat_sim: QuasiStaticSimulator) -> None:
    s = flat_sim.reset(0.0)
    grids = flat_sim.grids(s, np.random.default_rng(0))
    ph = GAITS["tripod"][1]
    res = flat_sim.step(s, GaitAction(ph, tuple((7, 5) if sw else None for sw in ph.swing)), grids)
    assert res.outcome is Outcome.OK
    for leg in ph.swing_legs:
        np.testing.assert_allclose(res.state.feet[leg, :2], grids.M[leg, :2, 7, 5])


def test_each_failure_is_reported(robot: Hexapod, flat_sim: QuasiStaticSimulator) -> None:
    s = flat_sim.reset(0.0)
    grids = flat_sim.grids(s, np.random.default_rng(0))
    ph = GAITS["tripod"][0]
    bad_cell = GaitAction(ph, tuple((12, 0) if sw else None for sw in ph.swing))
    r = flat_sim.step(s, bad_cell, grids)
    assert r.outcome is Outcome.MOTION_ERROR and "outside the 10×10 grid" in r.reason
    one_side = Phase.from_bits("000111")  # supports on the right only
    r = flat_sim.step(s, forward(s, one_side, 0.02))
    assert r.outcome is Outcome.FELL and r.margin < 0
    r = flat_sim.step(s, forward(s, GAITS["wave"][2], 0.25))  # one foot 25 cm ahead
    assert r.outcome is Outcome.OUT_OF_REACH and "legs [0]" in r.reason
    ridge = Terrain.course(
        [Segment("step", height=0.2, length=0.04), Segment("step", height=-0.2, length=0.5)],
        start=0.10,
    )
    sim = QuasiStaticSimulator(robot, ridge)
    s2 = sim.reset(-0.05)
    r = sim.step(s2, forward(s2, GAITS["tripod"][1], 0.04))
    assert r.outcome is Outcome.COLLIDED
    assert r.state is s2


def test_target_and_bad_reset(robot: Hexapod) -> None:
    sim = QuasiStaticSimulator(robot, Terrain.flat(), QuasiStaticConfig(target_x=0.02))
    s = sim.reset(0.0)
    assert sim.step(s, forward(s, GAITS["tripod"][0], 0.06)).outcome is Outcome.REACHED
    with pytest.raises(InvalidInputError, match="cannot stand at x"):
        QuasiStaticSimulator(robot, Terrain.step(0.5, start=0.1)).reset(0.0)


@pytest.mark.parametrize(
    ("below_hip", "outcome"), [(-0.004, Outcome.COLLIDED), (0.006, Outcome.OK)]
)
def test_a_post_under_a_hip_is_a_collision(
    robot: Hexapod, below_hip: float, outcome: Outcome
) -> None:
    """One height sample just outside the body's side, under the front-left coxa (radius
    20 mm at the body's height): the lower legs and the underside miss it, the hip does not."""
    z_hip = QuasiStaticSimulator(robot, Terrain.flat()).reset(0.0).body.position[2]
    h = np.zeros((61, 61))
    h[44, 39] = z_hip - robot.geometry.legs[5].coxa_radius - below_hip  # at (0.14, 0.09) m
    sim = QuasiStaticSimulator(robot, Terrain(h, resolution=0.01, origin=(-0.3, -0.3)))
    s = sim.reset(0.0)
    res = sim.step(s, forward(s, GAITS["tripod"][0], 0.04))
    assert res.outcome is outcome
    if outcome is Outcome.COLLIDED:
        assert res.reason.startswith("legs [5] touch the terrain")


def test_a_block_under_the_body_is_an_underside_collision(robot: Hexapod) -> None:
    """A 3 × 3 cm block under the body's centre, 10 mm above its underside: the legs miss
    it, the underside does not, and the reason says by how much."""
    z = QuasiStaticSimulator(robot, Terrain.flat()).reset(0.0).body.position[2]
    h = np.zeros((61, 61))
    h[30:33, 29:32] = z - robot.geometry.body_height / 2 + 0.01
    sim = QuasiStaticSimulator(robot, Terrain(h, resolution=0.01, origin=(-0.3, -0.3)))
    s = sim.reset(0.0)
    res = sim.step(s, forward(s, GAITS["tripod"][0], 0.04))
    assert res.outcome is Outcome.COLLIDED
    assert res.reason == "the body's underside is 0.010 m into the terrain"


def test_a_leg_clearance_reserve_widens_the_check(robot: Hexapod) -> None:
    z_hip = QuasiStaticSimulator(robot, Terrain.flat()).reset(0.0).body.position[2]
    h = np.zeros((61, 61))
    h[44, 39] = z_hip - robot.geometry.legs[5].coxa_radius - 0.006  # 6 mm under the hip
    terrain = Terrain(h, resolution=0.01, origin=(-0.3, -0.3))
    for clearance, outcome in ((0.0, Outcome.OK), (0.01, Outcome.COLLIDED)):
        sim = QuasiStaticSimulator(robot, terrain, QuasiStaticConfig(leg_clearance=clearance))
        s = sim.reset(0.0)
        assert sim.step(s, forward(s, GAITS["tripod"][0], 0.04)).outcome is outcome
    with pytest.raises(InvalidInputError, match="leg_clearance"):
        QuasiStaticConfig(leg_clearance=-0.01)


def test_legs_already_on_the_terrain_are_tolerated_while_they_stand(robot: Hexapod) -> None:
    """A post 4 mm into the front-left coxa from the start (a measured state can be so):
    every step fails the check unless the leg is tolerated; tolerated, it may stand, and
    swinging it is still checked from its first move."""
    z_hip = QuasiStaticSimulator(robot, Terrain.flat()).reset(0.0).body.position[2]
    h = np.zeros((61, 61))
    h[44, 39] = z_hip - robot.geometry.legs[5].coxa_radius + 0.004
    sim = QuasiStaticSimulator(robot, Terrain(h, resolution=0.01, origin=(-0.3, -0.3)))
    s = sim.reset(0.0)
    touching = sim.contacts(s)
    assert touching.tolist() == [False] * 5 + [True]
    assert not QuasiStaticSimulator(robot, Terrain.flat()).contacts(s).any()
    stand, swing = GAITS["tripod"]  # leg 5 stands in the first, swings in the second
    assert 5 in stand.support_legs and 5 in swing.swing_legs
    for phase in (stand, swing):
        assert sim.step(s, forward(s, phase, 0.04)).outcome is Outcome.COLLIDED
    assert sim.step(s, forward(s, stand, 0.04), tolerate=touching).outcome is Outcome.OK
    res = sim.step(s, forward(s, swing, 0.04), tolerate=touching)
    assert res.outcome is Outcome.COLLIDED
    assert res.reason == "legs [5] touch the terrain at swing sample 1"
    none = QuasiStaticSimulator(robot, sim.terrain, QuasiStaticConfig(collision="none"))
    assert not none.contacts(s).any()
    # "start": the step finds the same legs itself (what the planner's dry runs use)
    for phase in (stand, swing):
        given = sim.step(s, forward(s, phase, 0.04), tolerate=touching)
        found = sim.step(s, forward(s, phase, 0.04), tolerate="start")
        assert (found.outcome, found.reason) == (given.outcome, given.reason)
        assert found.touching.tolist() == touching.tolist() == given.touching.tolist()
    assert not sim.step(s, forward(s, stand, 0.04)).touching[:5].any()
    with pytest.raises(InvalidInputError, match="'start'"):
        sim.step(s, forward(s, stand, 0.04), tolerate="begin")


@pytest.mark.parametrize("collision", ["segment", "fcl"])
def test_a_tolerated_leg_may_not_be_driven_further_in(robot: Hexapod, collision: str) -> None:
    """A tall post 2 mm into the front right lower leg at the start, ahead of it: standing,
    the leg is tolerated while the body steps back (the knee moves away from the post), but
    a step forward drives the knee into it, and the dry run refuses that step (unless
    ``touch_deepening`` is inf, which tolerates the leg however deep it goes). The depth is
    the height samples' with either check of the lower legs."""
    s0 = QuasiStaticSimulator(robot, Terrain.flat()).reset(0.0)
    knee, foot = s0.body.points_to_world(robot.joint_positions_in_body(s0.q))[0, 2:4]
    mid = (knee + foot) / 2
    x = mid[0] + robot.geometry.legs[0].tibia_radius - 0.002
    h = np.zeros((81, 81))
    h[round((x + 0.4) / 0.01), round((mid[1] + 0.4) / 0.01)] = 0.2
    terrain = Terrain(h, resolution=0.01, origin=(-0.4, -0.4))
    stand = next(p for p in GAITS["tripod"] if 0 in p.support_legs)
    for deepening, ahead in ((0.001, Outcome.COLLIDED), (math.inf, Outcome.OK)):
        cfg = QuasiStaticConfig(collision=collision, touch_deepening=deepening)  # type: ignore[arg-type]
        sim = QuasiStaticSimulator(robot, terrain, cfg)
        s = sim.reset(0.0)
        assert sim.contacts(s).tolist() == [True] + [False] * 5
        back = sim.step(s, forward(s, stand, -0.04), tolerate="start")
        assert back.outcome is Outcome.OK and back.state.body.position[0] < -0.015
        res = sim.step(s, forward(s, stand, 0.04), tolerate="start")
        assert res.outcome is ahead
        if ahead is Outcome.COLLIDED:
            assert res.reason.startswith("legs [0] touch the terrain at swing sample")
    # in one batch, each robot by its own start: forward on flat ground, back and forward
    # at the post
    batch = BatchQuasiStaticSimulator(robot, [Terrain.flat(), terrain, terrain])
    state = batch.reset(0.0)
    one = state.robot_state(0)
    moves = [forward(one, stand, dx) for dx in (0.04, -0.04, 0.04)]
    res = batch.step(
        state,
        np.tile(stand.support, (3, 1)),
        np.stack([m.footholds for m in moves]),
        tolerate="start",
    )
    assert [OUTCOMES[c] for c in res.outcome] == [Outcome.OK, Outcome.OK, Outcome.COLLIDED]
    assert res.touching[:, 0].tolist() == [False, True, True]
    for bad in (-0.001, math.nan):
        with pytest.raises(InvalidInputError, match="touch_deepening"):
            QuasiStaticConfig(touch_deepening=bad)


def test_either_posture_workspace_walks_the_same(robot: Hexapod) -> None:
    """The posture QP solved by DAQP (the planner's) or OSQP (training's): on a slope, with
    the optimizer run every step, the same outcomes and the same bodies to 0.1 mm."""
    terrain = Terrain.slope(math.radians(25), start=0.05, length=2.0)
    states = []
    for solver in ("osqp", "daqp"):
        sim = QuasiStaticSimulator(
            robot, terrain, QuasiStaticConfig(posture="always", posture_solver=solver)
        )
        s, walk = sim.reset(0.0), []
        for k in range(8):
            ph = GAITS["tripod"][k % 2]
            feet = s.feet.copy()
            feet[list(ph.swing_legs), 0] += 0.05
            feet[:, 2] = terrain.height_at(feet[:, 0], feet[:, 1]) + sim.foot_radius
            res = sim.step(s, GaitAction.to(ph, feet))
            walk.append((res.outcome, res.margin, res.state.body.position.copy()))
            s = res.state
        states.append(walk)
    for (o1, m1, p1), (o2, m2, p2) in zip(*states, strict=True):
        assert o1 is o2 is Outcome.OK
        assert m1 == pytest.approx(m2, abs=1e-4)
        np.testing.assert_allclose(p1, p2, atol=1e-4)
    with pytest.raises(InvalidInputError, match="posture_solver"):
        QuasiStaticConfig(posture_solver="quadprog")  # type: ignore[arg-type]


def test_a_step_reports_its_swing_paths(robot: Hexapod) -> None:
    """StepResult.swing_paths: the swing feet's paths the step checked (what the planner's
    joint trajectory then follows), NaN for the stance legs and for a step refused early."""
    terrain = Terrain.slope(math.radians(15), start=0.1)
    sim = QuasiStaticSimulator(robot, terrain, QuasiStaticConfig(swing=SwingConfig(set_down=0.25)))
    s = sim.reset(0.0)
    res = sim.step(s, forward(s, GAITS["tripod"][0], 0.05))
    assert res.outcome is Outcome.OK
    legs = list(GAITS["tripod"][0].swing_legs)
    _, want = swing_paths(
        s.feet[legs],
        res.state.feet[legs],
        lambda x, y: terrain.height_at(x, y, outside="nan"),
        sim.config.swing,
    )
    np.testing.assert_array_equal(res.swing_paths[legs], want)
    assert np.isnan(res.swing_paths[list(GAITS["tripod"][0].support_legs)]).all()
    far = sim.step(s, forward(s, GAITS["tripod"][0], 0.5))  # refused before the swing
    assert far.outcome.failed and np.isnan(far.swing_paths).all()
