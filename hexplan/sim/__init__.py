"""Simulation: the quasi-static gait simulator (training, evaluation, the planner's
feasibility check) for one robot or a batch of robots on their own terrains, randomized
scenarios, and the pybullet world with its JointBackend (pybullet is imported when a world is
built)."""

from hexplan.sim.batch import OUTCOMES, BatchQuasiStaticSimulator, BatchState, BatchStepResult
from hexplan.sim.pybullet_world import PyBulletBackend, PyBulletConfig, PyBulletWorld, ServoLimits
from hexplan.sim.quasistatic import (
    FALL_MARGIN,
    Outcome,
    QuasiStaticConfig,
    QuasiStaticSimulator,
    RobotState,
    StepPlanner,
    StepResult,
    Walk,
)
from hexplan.sim.scenarios import SCENARIO_KINDS, Scenario, ScenarioLimits, sample_scenario

__all__ = [
    "FALL_MARGIN",
    "OUTCOMES",
    "SCENARIO_KINDS",
    "BatchQuasiStaticSimulator",
    "BatchState",
    "BatchStepResult",
    "Outcome",
    "PyBulletBackend",
    "PyBulletConfig",
    "PyBulletWorld",
    "QuasiStaticConfig",
    "QuasiStaticSimulator",
    "RobotState",
    "Scenario",
    "ScenarioLimits",
    "ServoLimits",
    "StepPlanner",
    "StepResult",
    "Walk",
    "sample_scenario",
]
