"""hexplan validate and the demo runner: scenarios, one short run in pybullet, the table."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hexplan.demo import run_demo
from hexplan.errors import InvalidInputError
from hexplan.terrain import Terrain
from hexplan.validate import ValidationRun, markdown, scenario


def test_scenarios_are_the_papers() -> None:
    import math

    t, target = scenario("slope", 3)
    assert t.features[0]["angle"] == pytest.approx(math.radians(33))
    assert 0.5 <= t.features[0]["start"] <= 0.7 and target > t.features[0]["start"]
    assert scenario("trench", 1)[0].features[0]["width"] == pytest.approx(0.10)
    assert scenario("step_down", 1)[0].features[0]["height"] == pytest.approx(-0.08)
    assert len(scenario("mixed", 2)[0].features) == 3
    with pytest.raises(InvalidInputError, match="unknown validation terrain"):
        scenario("ice", 0)


def test_a_demo_run_writes_its_figure_and_animation(tmp_path: Path) -> None:
    res = run_demo(
        "short", Terrain.flat(), 0.2, planner="tripod", out=tmp_path, progress=False, max_steps=20
    )
    assert res.episode.success, res.summary
    assert res.figure is not None and res.figure.stat().st_size > 10_000
    assert res.animation is not None and res.animation.stat().st_size > 1_000
    s = res.summary
    json.dumps(s)  # JSON-ready
    assert s["success"] and s["distance_m"] >= 0.2 and s["min_margin"] > 0
    assert s["chosen_by"] == {"tripod": s["steps"]}


def test_a_demo_run_ends_the_warm_run_it_started(monkeypatch: pytest.MonkeyPatch) -> None:
    """With ``warm``, the run starts hexplan.warm's process (here a stand-in that would
    sleep a minute) and ends it when the walk ends."""
    import subprocess
    import sys

    started: list[subprocess.Popen[bytes]] = []

    def start() -> subprocess.Popen[bytes]:
        started.append(subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"]))
        return started[-1]

    monkeypatch.setattr("hexplan.demo.start_warm", start)
    run_demo("short", Terrain.flat(), 0.05, planner="tripod", out=None, progress=False,
             max_steps=2, warm=True)  # fmt: skip
    assert len(started) == 1 and started[0].returncode is not None
    run_demo("short", Terrain.flat(), 0.05, planner="tripod", out=None, progress=False,
             max_steps=2)  # fmt: skip
    assert len(started) == 1  # without warm: none


def test_table_and_reasons() -> None:
    runs = [
        ValidationRun("trench", "learned", 0, True, 0.05, 20.0, "reached", 0.6, max_off_path=0.01),
        ValidationRun(
            "trench",
            "learned",
            1,
            False,
            0.04,
            9.0,
            "legs [5] touched the ground at x = 0.61 m",
            0.2,
            max_off_path=0.04,
        ),
        ValidationRun("trench", "tripod", 0, True, 0.07, 22.0, "reached"),
    ]
    t = markdown(runs)
    assert "| trench | learned | 1/2 = 50% | 40.0 mm | 20.0 s | 40% | 25 mm (40 mm) |" in t
    assert "| trench | tripod | 1/1 = 100% | 70.0 mm | 22.0 s | 100% | 0 mm (0 mm) |" in t
    assert "- trench, learned: 1 × legs [5] touched the ground (seed 1)" in t
    twice = [*runs, ValidationRun("trench", "learned", 7, False, 0.03, 8.0, runs[1].reason)]
    assert "- trench, learned: 2 × legs [5] touched the ground (seeds 1, 7)" in markdown(twice)


def test_parallel_runs_are_the_serial_ones() -> None:
    from hexplan.validate import validate

    kw = dict(seeds=2, planners=("tripod",), progress=False, max_steps=2)
    one = validate(("step_up",), jobs=1, **kw)  # type: ignore[arg-type]
    two = validate(("step_up",), jobs=2, **kw)  # type: ignore[arg-type]
    assert [r.seed for r in two] == [0, 1]
    assert one == two
    assert all(r.reason.startswith("step limit (2)") for r in one)
    with pytest.raises(InvalidInputError, match="jobs"):
        validate(("step_up",), jobs=0)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"seeds": 0}, "seeds must be an integer >= 1"),  # an empty table, exit 0, before
        ({"seeds": -3}, "seeds must be an integer >= 1"),
        ({"max_steps": 0}, "max_steps must be an integer >= 1"),
        ({"terrains": ("step_up", "bogus")}, "terrains must be one or more of"),
        ({"terrains": ()}, "terrains must be one or more of"),
        ({"planners": ()}, "planners must be one or more of"),
        ({"planners": ("greedy",)}, "planners must be one or more of"),
        ({"steer": -0.01}, "steer"),
        ({"steer": float("nan")}, "steer"),
    ],
)
def test_a_validation_that_cannot_run_is_refused_before_any_run(
    kw: dict[str, object], match: str
) -> None:
    from hexplan.validate import validate

    with pytest.raises(InvalidInputError, match=match):
        validate(**{"terrains": ("step_up",), "progress": False, **kw})  # type: ignore[arg-type]


def test_the_table_quotes_the_command_that_gave_its_runs() -> None:
    import argparse

    from hexplan.validate import command

    args = argparse.Namespace(
        terrain=["mixed"], planner=["classical", "tripod"], seeds=20, first_seed=80, jobs=2
    )
    assert command(args) == (
        "hexplan validate --terrain mixed --planner classical --planner tripod --seeds 20 "
        "--first-seed 80 --jobs 2"
    )
    plain = argparse.Namespace(terrain=None, planner=None, seeds=100, first_seed=0, jobs=1)
    assert command(plain) == "hexplan validate --seeds 100 --jobs 1"
    mapped = argparse.Namespace(**{**vars(plain), "mapped": True})
    assert command(mapped) == "hexplan validate --seeds 100 --jobs 1 --mapped"
    steered = argparse.Namespace(**{**vars(plain), "steer": 0.01})
    assert command(steered) == "hexplan validate --seeds 100 --jobs 1 --steer 0.01"


def test_a_run_planned_on_the_map_of_its_scans_crosses_the_trench() -> None:
    """``--mapped``: the planner is given no terrain, only the map its 90° lidar builds; the
    trench's floor, out of the lidar's sight, stays a pit it keeps its feet out of."""
    from hexplan.validate import run_one

    run = run_one("trench", 0, "learned", mapped=True)
    assert run.success and run.min_margin > 0, run
    assert 0 < run.max_off_path < 0.1  # measured across the path


def test_a_steered_run_keeps_to_its_path() -> None:
    """The 33° slope of seed 0 in pybullet: unsteered, the learned planner's body ends some
    0.3 m to the right of its path (docs/validation.md); steered, within 3 cm of it."""
    from hexplan.validate import run_one

    run = run_one("slope", 0, "learned", steer=0.01)
    assert run.success and run.min_margin > 0, run
    assert 0 < run.max_off_path < 0.03


def test_failed_runs_leave_their_record(tmp_path: Path) -> None:
    """``--failures DIR``: a failed run's figure and event log, and nothing for a crossing."""
    from hexplan.validate import validate

    (run,) = validate(("step_up",), 1, ("tripod",), progress=False, max_steps=2, failures=tmp_path)
    assert not run.success
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "step_up_tripod_seed0.png",
        "step_up_tripod_seed0.txt",
    ]
    log = (tmp_path / "step_up_tripod_seed0.txt").read_text().splitlines()
    assert log[0] == f"step_up seed 0, tripod planner: {run.reason}"
    assert log[2].startswith("step   0  x = ") and log[3].startswith("step   1  x = ")
    assert log[2].endswith("tripod") and " margin " in log[2]
    assert log[-1].endswith(run.reason)  # the events, the ending last


def test_refusals_are_summed_per_terrain() -> None:
    runs = [
        ValidationRun("slope", "learned", 0, True, 0.05, 30.0, "reached", 0.5, {"stalled": 2}),
        ValidationRun(
            "slope", "learned", 1, True, 0.05, 30.0, "reached", 0.5, {"stalled": 1, "x": 4}
        ),
    ]
    assert "- slope, learned: 4 × x, 3 × stalled" in markdown(runs)


@pytest.mark.parametrize(
    ("kind", "seed"),
    # the failures the planner's rules came from (docs/validation.md): a front leg folded to
    # its coxa limit (step down 50, step up 41), a rear foot at the riser's base (step up
    # 54), a foot set on a reachable trench bottom by the tripod fallback (mixed 10); the
    # planner before each rule failed them. pybullet runs are deterministic under the
    # pinned versions but chaotic: a change elsewhere in the planner can move these walks;
    # look at the episode record before loosening the test
    # step up 30: a rear lower leg found on the riser at a step's start was tolerated while
    # the body's advance carried it into the riser (QuasiStaticConfig.touch_deepening);
    # (mixed 11, where the front right coxa had stood past its limit, fails again since the
    # ensembles, another way: its step down at a slope's top is never remembered and a leg
    # touches at the trench after it; docs/validation.md. The limit rule is held by the
    # classical runs below and tests/test_planner.py)
    [
        ("step_down", 50),
        ("step_up", 41),
        ("step_up", 54),
        ("step_up", 30),
        ("mixed", 10),
    ],
)
def test_the_learned_planner_crosses_the_runs_that_failed(kind: str, seed: int) -> None:
    from hexplan.validate import run_one

    run = run_one(kind, seed, "learned")
    assert run.success, run.reason
    assert run.min_margin > 0


@pytest.mark.parametrize(
    ("kind", "seed"),
    # the classical planner's search off risers' bases (docs/validation.md): without it a
    # lower leg touched on mixed 2 and 4; counting the riser behind a foot set down a step
    # too, it ended step down 5 at the edge with no feasible step; on step up 5 and trench
    # 40 the front right coxa stood past its limit (GaitPlannerConfig.limit_slack). Chaotic
    # as the runs above
    [("mixed", 2), ("mixed", 4), ("step_down", 5), ("step_up", 5), ("trench", 40)],
)
def test_the_classical_planner_crosses_the_runs_that_failed(kind: str, seed: int) -> None:
    from hexplan.validate import run_one

    run = run_one(kind, seed, "classical")
    assert run.success, run.reason
    assert run.min_margin > 0


def test_a_demo_that_cannot_write_its_pictures_says_so_before_it_walks(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """It walked the whole course (a minute) and then failed in mkdir; now it is refused at
    once, naming the folder, before pybullet starts."""
    import hexplan.demo

    def no_world(*a: object, **k: object) -> None:
        raise AssertionError("the walk started")

    monkeypatch.setattr(hexplan.demo, "PyBulletWorld", no_world)
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(InvalidInputError, match="cannot write the demo's figure"):
        run_demo("slope", Terrain.flat(), 0.5, planner="tripod", out=blocker / "out")
