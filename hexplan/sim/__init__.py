"""Simulation: the quasi-static gait simulator (pybullet validation comes next)."""

from hexplan.sim.quasistatic import (
    Outcome,
    QuasiStaticConfig,
    QuasiStaticSimulator,
    RobotState,
    StepPlanner,
    StepResult,
    Walk,
)

__all__ = [
    "Outcome",
    "QuasiStaticConfig",
    "QuasiStaticSimulator",
    "RobotState",
    "StepPlanner",
    "StepResult",
    "Walk",
]
