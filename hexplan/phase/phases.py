"""Gait phases (paper §2.3.1, eq. 16): the 40-phase table derived by rule, and named gaits.

A phase is six bits, one per leg in hexplan's order, 1 = swing (the paper's leg k is hexplan's
index k − 1). The table is every pattern with at least three supports (42 of them) less the two
whose three supports stand on one side of the body, where the support polygon is a line:
40 phases. The paper's Table 2 lists 40 rows but is not this set — see :data:`PAPER_TABLE_2`
and :func:`compare_with_paper`.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product

from hexplan.errors import InvalidInputError
from hexplan.model.geometry import LEG_NAMES

__all__ = [
    "GAITS",
    "PAPER_TABLE_2",
    "PHASES",
    "Phase",
    "compare_with_paper",
    "phase_index",
]

RIGHT = frozenset({0, 1, 2})  # front-right, middle-right, rear-right
LEFT = frozenset({3, 4, 5})


@dataclass(frozen=True, slots=True)
class Phase:
    """Which legs swing.

    Attributes:
        swing: Six booleans, leg order of :data:`~hexplan.model.LEG_NAMES`; True = swing.
    """

    swing: tuple[bool, bool, bool, bool, bool, bool]

    def __post_init__(self) -> None:
        s = tuple(bool(b) for b in self.swing)
        if len(s) != 6:
            raise InvalidInputError(f"Phase.swing needs six booleans, got {len(s)}")
        if sum(not b for b in s) < 3:
            raise InvalidInputError(
                f"a phase needs at least three support legs, got {sum(not b for b in s)} ({self.bits_of(s)})"
            )
        object.__setattr__(self, "swing", s)

    @staticmethod
    def bits_of(swing: tuple[bool, ...]) -> str:
        return "".join("1" if b else "0" for b in swing)

    @classmethod
    def from_bits(cls, bits: str) -> Phase:
        """From the paper's string, leg 1 first: ``"101010"`` swings legs 1, 3 and 5."""
        if len(bits) != 6 or set(bits) - {"0", "1"}:
            raise InvalidInputError(f"phase bits must be six characters of 0/1, got {bits!r}")
        return cls(tuple(c == "1" for c in bits))  # type: ignore[arg-type]

    @classmethod
    def swinging(cls, *legs: int) -> Phase:
        """The phase in which exactly ``legs`` (indices 0–5) swing."""
        if any(not 0 <= leg < 6 for leg in legs):
            raise InvalidInputError(f"leg indices must be 0..5, got {legs}")
        return cls(tuple(i in legs for i in range(6)))  # type: ignore[arg-type]

    @property
    def bits(self) -> str:
        """The paper's 6-bit string, leg 1 first (eq. 16)."""
        return self.bits_of(self.swing)

    @property
    def support(self) -> tuple[bool, ...]:
        return _legs_of(self.swing)[0]

    @property
    def swing_legs(self) -> tuple[int, ...]:
        return _legs_of(self.swing)[1]

    @property
    def support_legs(self) -> tuple[int, ...]:
        return _legs_of(self.swing)[2]

    @property
    def one_sided(self) -> bool:
        """All supports on one side of the body: their polygon is a line."""
        sup = set(self.support_legs)
        return sup <= RIGHT or sup <= LEFT

    def __str__(self) -> str:
        names = ", ".join(LEG_NAMES[i] for i in self.swing_legs) or "none"
        return f"Phase({self.bits}: swing {names})"


# each swing pattern's (support, swing legs, support legs), made once: the planners read them
# many times a cycle
_LEGS: dict[tuple[bool, ...], tuple[tuple[bool, ...], tuple[int, ...], tuple[int, ...]]] = {}


def _legs_of(
    swing: tuple[bool, ...],
) -> tuple[tuple[bool, ...], tuple[int, ...], tuple[int, ...]]:
    legs = _LEGS.get(swing)
    if legs is None:
        legs = _LEGS[swing] = (
            tuple(not b for b in swing),
            tuple(i for i, b in enumerate(swing) if b),
            tuple(i for i, b in enumerate(swing) if not b),
        )
    return legs


def _derive() -> tuple[Phase, ...]:
    out = []
    for bits in product((False, True), repeat=6):
        if sum(not b for b in bits) >= 3:
            p = Phase(bits)  # type: ignore[arg-type]
            if not p.one_sided:
                out.append(p)
    # order: more swing legs first, then by the paper's bit string, descending (as Table 2)
    return tuple(sorted(out, key=lambda p: (-len(p.swing_legs), [-int(c) for c in p.bits])))


#: The 40 phases, derived by rule.
PHASES: tuple[Phase, ...] = _derive()

_INDEX = {p.bits: i for i, p in enumerate(PHASES)}


def phase_index(phase: Phase) -> int:
    """Position of ``phase`` in :data:`PHASES` (the action index of the learned policy)."""
    try:
        return _INDEX[phase.bits]
    except KeyError:
        raise InvalidInputError(
            f"{phase} is not in the phase table (its supports are one-sided)"
        ) from None


#: The paper's Table 2 as printed, rows 1–40 (leg 1 first; 1 = swing).
PAPER_TABLE_2: tuple[str, ...] = (
    "110100",
    "110010",
    "110001",
    "110000",
    "101100",
    "101010",
    "101001",
    "101000",
    "100110",
    "100101",
    "100100",
    "100011",
    "100010",
    "100001",
    "100000",
    "011100",
    "011010",
    "011001",
    "011000",
    "010110",
    "010101",
    "010100",
    "010011",
    "010010",
    "010001",
    "010000",
    "001110",
    "001101",
    "001100",
    "001000",
    "001010",
    "001001",
    "001000",
    "000110",
    "000111",
    "000100",
    "000011",
    "000010",
    "000001",
    "000000",
)


def compare_with_paper() -> dict[str, list[str]]:
    """How the derived table differs from Table 2: its duplicates, its one-sided row, and the
    valid patterns it lacks (all lists of bit strings)."""
    seen: set[str] = set()
    duplicates = []
    for row in PAPER_TABLE_2:
        if row in seen:
            duplicates.append(row)
        seen.add(row)
    derived = {p.bits for p in PHASES}
    return {
        "duplicates": duplicates,
        "one_sided_in_paper": sorted(b for b in seen if Phase.from_bits(b).one_sided),
        "missing_from_paper": sorted(derived - seen),
        "in_paper_not_derived": sorted(seen - derived),
    }


#: Named gaits as cyclic phase sequences (indices: 0 FR, 1 MR, 2 RR, 3 RL, 4 ML, 5 FL).
GAITS: dict[str, tuple[Phase, ...]] = {
    # the paper's two tripods: legs 1, 3, 5 and 2, 4, 6
    "tripod": (Phase.swinging(0, 2, 4), Phase.swinging(1, 3, 5)),
    # two legs at a time, four supports: the opposite pairs
    "tetrapod": (Phase.swinging(0, 3), Phase.swinging(1, 4), Phase.swinging(2, 5)),
    # one leg from each side per phase, each side a rear-to-front wave, the sides offset
    "ripple": (Phase.swinging(2, 5), Phase.swinging(1, 3), Phase.swinging(0, 4)),
    # one leg at a time (pentapod), rear to front on the right, then on the left
    "wave": tuple(Phase.swinging(i) for i in (2, 1, 0, 3, 4, 5)),
}
