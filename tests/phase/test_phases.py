"""The phase table by rule, its comparison with the paper's Table 2, named gaits."""

from __future__ import annotations

import pytest

from hexplan.errors import InvalidInputError
from hexplan.phase import GAITS, PAPER_TABLE_2, PHASES, Phase, compare_with_paper, phase_index


def test_forty_phases_with_three_or_more_supports_none_one_sided() -> None:
    assert len(PHASES) == 40 == len({p.bits for p in PHASES})
    assert all(len(p.support_legs) >= 3 and not p.one_sided for p in PHASES)
    assert Phase.from_bits("000000") in PHASES  # all six standing
    assert all(phase_index(p) == i for i, p in enumerate(PHASES))


def test_comparison_with_table_2_matches_the_paper_reading() -> None:
    assert len(PAPER_TABLE_2) == 40
    diff = compare_with_paper()
    assert diff["duplicates"] == ["001000"]  # rows 30 and 33
    assert diff["missing_from_paper"] == ["000101", "001011"]
    assert diff["in_paper_not_derived"] == ["000111"]  # its supports are legs 1-3: one side
    assert diff["one_sided_in_paper"] == ["000111"]
    assert "111000" not in PAPER_TABLE_2 and not any(p.bits == "111000" for p in PHASES)


def test_phase_bits_follow_the_paper() -> None:
    p = Phase.from_bits("101010")  # legs 1, 3, 5 swing: a tripod
    assert p.swing_legs == (0, 2, 4) and p.support_legs == (1, 3, 5)
    assert p == GAITS["tripod"][0]
    assert str(p) == "Phase(101010: swing front_right, rear_right, middle_left)"


def test_named_gaits_are_in_the_table() -> None:
    for name, seq in GAITS.items():
        assert all(p in PHASES for p in seq), name
        swung = sorted(leg for p in seq for leg in p.swing_legs)
        assert swung == list(range(6)), name  # each leg swings once a cycle
    assert [len(p.swing_legs) for p in GAITS["wave"]] == [1] * 6


def test_bad_phases() -> None:
    with pytest.raises(InvalidInputError, match="at least three support legs, got 2"):
        Phase.from_bits("111100")
    with pytest.raises(InvalidInputError, match="six characters of 0/1"):
        Phase.from_bits("10101")
    with pytest.raises(InvalidInputError, match="supports are one-sided"):
        phase_index(Phase.from_bits("000111"))
    with pytest.raises(InvalidInputError, match=r"leg indices must be 0\.\.5"):
        Phase.swinging(6)
