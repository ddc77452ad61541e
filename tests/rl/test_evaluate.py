"""The evaluation: the same scenarios for every planner, the table, and its failure list."""

from __future__ import annotations

import pytest

from hexplan.errors import InvalidInputError
from hexplan.model import Hexapod
from hexplan.rl.evaluate import EpisodeResult, evaluate, markdown_table, run_planner
from hexplan.sim.scenarios import sample_scenario


def test_baselines_walk_the_same_flat_scenario() -> None:
    robot = Hexapod()
    sc = sample_scenario("flat", 1_000_000)
    for name in ("classical", "tripod"):
        r = run_planner(name, robot, sc)
        assert r.success and r.min_margin > 0.0 and r.outcome == "reached", r
        assert r.seed == 1_000_000 and r.kind == "flat"
    with pytest.raises(InvalidInputError, match="unknown planner 'greedy'"):
        run_planner("greedy", robot, sc)
    with pytest.raises(InvalidInputError, match="needs the policy"):
        run_planner("learned+check", robot, sc)


def test_table_counts_and_lists_failures() -> None:
    rs = [
        EpisodeResult("learned", "trench", 1, 0.05, True, 0.05, 30, "reached"),
        EpisodeResult("learned", "trench", 2, 0.09, False, 0.04, 12, "collided", "legs [5] at x"),
        EpisodeResult("tripod", "trench", 1, 0.05, True, 0.07, 28, "reached"),
    ]
    t = markdown_table(rs)
    assert "| trench | learned | 1/2 = 50% | 40.0 mm | 45.0 mm | 21 |" in t
    assert "| trench | tripod | 1/1 = 100% | 70.0 mm | 70.0 mm | 28 |" in t
    assert "- trench, learned: 1 × collided (legs [5])" in t
    rs += [
        EpisodeResult(
            "tripod", "trench", k, 0.05, False, 0.07, 50 + k, "truncated", f"step limit ({50 + k})"
        )
        for k in range(2)
    ]
    assert "- trench, tripod: 2 × truncated (step limit)" in markdown_table(rs)


def test_evaluation_in_processes_gives_the_same_episodes() -> None:
    kw = {"kinds": ("flat",), "episodes": 2, "planners": ("learned", "tripod"), "progress": False}
    one = evaluate(**kw)  # type: ignore[arg-type]
    two = evaluate(**kw, jobs=2)  # type: ignore[arg-type]
    assert [(r.planner, r.seed) for r in one] == [
        ("learned", 1_000_000),
        ("tripod", 1_000_000),
        ("learned", 1_000_001),
        ("tripod", 1_000_001),
    ]
    assert one == two
    with pytest.raises(InvalidInputError, match="jobs must be >= 1"):
        evaluate(("flat",), 1, jobs=0)
    with pytest.raises(InvalidInputError, match="planners must be one or more of"):
        evaluate(("flat",), 1, planners=("greedy",))
    with pytest.raises(InvalidInputError, match="planners must be one or more of"):
        evaluate(("flat",), 1, planners=())
    for episodes in (0, -2, 1.5):
        with pytest.raises(InvalidInputError, match="episodes must be an integer >= 1"):
            evaluate(("flat",), episodes)  # type: ignore[arg-type]
    for kinds in ((), ("flat", "moon")):
        with pytest.raises(InvalidInputError, match="terrain kinds must be one or more of"):
            evaluate(kinds, 1)
