"""Gait phases, stability margins (and, next, redundancy, posture optimization, swing paths)."""

from hexplan.phase.phases import (
    GAITS,
    PAPER_TABLE_2,
    PHASES,
    Phase,
    compare_with_paper,
    phase_index,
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
    "compare_with_paper",
    "energy_stability_margin",
    "phase_index",
    "plane_basis",
    "static_stability_margin",
    "support_polygon",
]
