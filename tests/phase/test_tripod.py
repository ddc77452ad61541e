"""The plain tripod gait: alternating tripods, the cell nearest the aim, no search."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexplan.errors import InvalidInputError
from hexplan.model import Hexapod
from hexplan.phase import GAITS, PHASES
from hexplan.phase.tripod import TripodPlanner, _nearest_cells, _nearest_numpy
from hexplan.sim import QuasiStaticSimulator, RobotState
from hexplan.terrain import FootholdGrids, Terrain


def _standing_on_flat_ground() -> tuple[RobotState, FootholdGrids]:
    sim = QuasiStaticSimulator(Hexapod(), Terrain.flat())
    state = sim.reset(0.0)
    return state, sim.grids(state, np.random.default_rng(0))


def test_alternates_and_aims_ahead() -> None:
    state, grids = _standing_on_flat_ground()
    planner = TripodPlanner(advance=0.05)
    a = planner.plan(grids, state.feet, state.body)
    b = planner.plan(grids, state.feet, state.body)
    assert a is not None and b is not None
    assert (a.phase, b.phase) == GAITS["tripod"]
    for leg in a.phase.swing_legs:
        cell = a.cells[leg]
        assert cell is not None
        p = grids.M[leg, :2, cell[0], cell[1]]
        aim = grids.centers[leg, :2] + (0.05, 0.0)
        d = np.hypot(*(grids.M[leg, :2] - aim[:, None, None]))
        assert np.hypot(*(p - aim)) == pytest.approx(np.where(grids.valid[leg], d, np.inf).min())
    planner.reset()
    again = planner.plan(grids, state.feet, state.body)
    assert again is not None and again.phase == GAITS["tripod"][0]
    planner.follow(GAITS["tripod"][0])  # after the first tripod: the second
    nxt = planner.plan(grids, state.feet, state.body)
    assert nxt is not None and nxt.phase == GAITS["tripod"][1]
    planner.follow(None)
    first = planner.plan(grids, state.feet, state.body)
    assert first is not None and first.phase == GAITS["tripod"][0]
    # after a free-gait phase: the tripod that swings the leg asked for
    single = next(p for p in PHASES if p.swing_legs == (0,))
    for leg in range(6):
        planner.follow(single, first_leg=leg)
        pick = planner.plan(grids, state.feet, state.body)
        assert pick is not None and leg in pick.phase.swing_legs
    planner.follow(GAITS["tripod"][1], first_leg=1)  # a tripod before: the cycle goes on
    nxt = planner.plan(grids, state.feet, state.body)
    assert nxt is not None and nxt.phase == GAITS["tripod"][0]
    with pytest.raises(InvalidInputError, match="first_leg"):
        planner.follow(single, first_leg=6)


def test_walks_flat_ground_and_refuses_bad_settings() -> None:
    robot = Hexapod()
    from hexplan.sim import QuasiStaticConfig

    sim = QuasiStaticSimulator(robot, Terrain.flat(), QuasiStaticConfig(target_x=0.5))
    walk = sim.walk(TripodPlanner(), sim.reset(0.0), np.random.default_rng(0), max_steps=40)
    assert walk.success and walk.min_margin > 0.05
    with pytest.raises(InvalidInputError, match="advance"):
        TripodPlanner(advance=float("nan"))


def test_a_swing_leg_without_candidates_gets_no_step_and_ties_take_the_first_cell() -> None:
    state, grids = _standing_on_flat_ground()
    planner = TripodPlanner(advance=0.05)
    leg = GAITS["tripod"][0].swing_legs[1]
    valid = grids.valid.copy()
    valid[leg] = False
    blind = replace(grids, valid=valid)
    assert planner.plan(blind, state.feet, state.body) is None
    a = planner.plan(grids, state.feet, state.body)  # the cycle did not move on
    assert a is not None and a.phase == GAITS["tripod"][0]
    # every cell of one leg equally far from its aim: the first valid one, row by row
    M = grids.M.copy()
    M[leg, :2] = (grids.centers[leg, :2] + (0.05, 0.0))[:, None, None]
    valid = grids.valid.copy()
    valid[leg, 0, :3] = False
    planner.reset()
    a = planner.plan(replace(grids, M=M, valid=valid), state.feet, state.body)
    assert a is not None and a.cells[leg] == (0, 3)


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(-math.pi, math.pi), st.floats(0.0, 0.2))
def test_the_nearest_cells_are_numpys_argmin(seed: int, heading: float, advance: float) -> None:
    """The compiled choice is numpy's argmin of the distances to the aim: the first of
    equals (cells on a coarse lattice tie), -1 for a leg without a valid cell."""
    rng = np.random.default_rng(seed)
    M = rng.uniform(-0.3, 0.3, (6, 3, 10, 10))
    M[:, :2] = np.round(M[:, :2], 1)  # many cells equally far
    valid = rng.random((6, 10, 10)) < 0.7
    valid[int(rng.integers(6))] = False
    centers = rng.uniform(-0.2, 0.2, (6, 3))
    ahead = advance * np.array([math.cos(heading), math.sin(heading)])
    for legs in ((0, 2, 4), (1, 3, 5), (0, 1, 2, 3, 4, 5)):
        idx = np.array(legs, dtype=np.intp)
        got = np.empty(len(idx), dtype=np.intp)
        _nearest_cells(M, valid, centers, idx, ahead, got)
        np.testing.assert_array_equal(got, _nearest_numpy(M, valid, centers, idx, ahead))
