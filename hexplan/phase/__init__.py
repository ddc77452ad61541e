"""Gait phases, stability margins, redundancy, posture optimization, swing paths, and the
classical planners (the free-gait planner and the plain tripod gait)."""

from hexplan.phase.action import GaitAction
from hexplan.phase.free_gait import FreeGaitConfig, FreeGaitPlanner
from hexplan.phase.phases import (
    GAITS,
    PAPER_TABLE_2,
    PHASES,
    Phase,
    compare_with_paper,
    phase_index,
)
from hexplan.phase.posture import (
    PostureConfig,
    PostureOptimizer,
    PostureQP,
    PostureResult,
    available_posture_solvers,
    build_posture_qp,
    solve_posture,
)
from hexplan.phase.redundancy import choose_phase, has_room, redundancy
from hexplan.phase.stability import (
    energy_stability_margin,
    plane_basis,
    static_stability_margin,
    support_margins,
    support_polygon,
)
from hexplan.phase.swing import SwingConfig, swing_path
from hexplan.phase.tripod import TripodPlanner

__all__ = [
    "GAITS",
    "PAPER_TABLE_2",
    "PHASES",
    "FreeGaitConfig",
    "FreeGaitPlanner",
    "GaitAction",
    "Phase",
    "PostureConfig",
    "PostureOptimizer",
    "PostureQP",
    "PostureResult",
    "SwingConfig",
    "TripodPlanner",
    "available_posture_solvers",
    "build_posture_qp",
    "choose_phase",
    "compare_with_paper",
    "energy_stability_margin",
    "has_room",
    "phase_index",
    "plane_basis",
    "redundancy",
    "solve_posture",
    "static_stability_margin",
    "support_margins",
    "support_polygon",
    "swing_path",
]
