"""Randomized scenarios: every kind, parameter ranges, seeds, targets past the features."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexplan.errors import InvalidInputError
from hexplan.sim.scenarios import SCENARIO_KINDS, ScenarioLimits, sample_scenario


@pytest.mark.parametrize("kind", SCENARIO_KINDS)
def test_every_kind_within_the_papers_ranges(kind: str) -> None:
    lim = ScenarioLimits()
    rng = np.random.default_rng(0)
    for _ in range(25):
        sc = sample_scenario(kind, rng)
        assert sc.kind == kind
        assert lim.start[0] - 0.01 <= sc.start <= lim.start[1] + 0.01
        assert sc.target_x > sc.start and sc.terrain.contains(sc.target_x + 0.3, 0.0)
        if kind == "slope":
            assert math.radians(5) <= sc.parameter <= math.radians(33)
            z = sc.terrain.height_at(sc.target_x, 0.0)
            assert z == pytest.approx(
                math.tan(sc.parameter) * (sc.target_x - sc.features[0]["start"]), abs=0.01
            )
        elif kind == "trench":
            assert 0.04 - 0.01 <= sc.parameter <= 0.10 + 0.01
            assert sc.terrain.height_at(sc.start + sc.parameter / 2, 0.0) < -0.09
        elif kind in ("step_up", "step_down"):
            assert 0.02 <= abs(sc.parameter) <= 0.08
            assert (sc.parameter > 0) == (kind == "step_up")
            assert sc.terrain.height_at(sc.target_x, 0.0) == pytest.approx(sc.parameter)
        elif kind == "mixed":
            kinds = sorted(f["kind"].replace("_up", "").replace("_down", "") for f in sc.features)
            assert kinds == ["slope", "step", "trench"]
            assert sc.target_x > max(f["start"] for f in sc.features)


def test_a_seed_gives_the_same_scenario() -> None:
    a, b = sample_scenario("mixed", 42), sample_scenario("mixed", 42)
    assert a.seed == 42 and a.features == b.features
    np.testing.assert_array_equal(a.terrain.heights, b.terrain.heights)
    assert sample_scenario("mixed", 43).features != a.features


def test_unknown_kind() -> None:
    with pytest.raises(InvalidInputError, match="unknown terrain kind 'ice'"):
        sample_scenario("ice", 0)
