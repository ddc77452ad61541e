"""Gait phases, stability margins, posture optimization (next: redundancy, swing paths)."""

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
from hexplan.phase.stability import (
    energy_stability_margin,
    plane_basis,
    static_stability_margin,
    support_polygon,
)

__all__ = [
    "GAITS",
    "PAPER_TABLE_2",
    "PHASES",
    "Phase",
    "PostureConfig",
    "PostureOptimizer",
    "PostureQP",
    "PostureResult",
    "available_posture_solvers",
    "build_posture_qp",
    "compare_with_paper",
    "energy_stability_margin",
    "phase_index",
    "plane_basis",
    "solve_posture",
    "static_stability_margin",
    "support_polygon",
]
