"""``hexplan validate``: the planners in pybullet physics over many seeds per terrain.

Terrains are the paper's experiments (§3) — the 33° slope, the 100 mm trench, the 80 mm step up
and step down — and the mixed course; each seed moves the feature's start (0.5–0.7 m ahead: the lidar
recognizes a feature reliably from about 0.3 m on, after a few scans)
and seeds the lidar noise and the foothold sampling (the mixed course is drawn anew per seed).
For every planner (learned, classical, tripod) and run: success (the target reached with the
margin above zero throughout and no fall or ground contact of the body or a leg), the least
planned margin, the time to cross, and, when it failed, why (from the episode record). The
table is written as Markdown.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hexplan._parallel import run_all
from hexplan._validation import finite_scalar, one_or_more_of, positive_int
from hexplan.demo import plot_episode, run_demo
from hexplan.errors import InvalidInputError
from hexplan.pinned import note_if_unpinned
from hexplan.planner import Episode, PlannerName
from hexplan.sim.scenarios import ScenarioLimits, sample_scenario
from hexplan.terrain.surface import Terrain

__all__ = ["VALIDATION_TERRAINS", "ValidationRun", "main", "run_one", "scenario", "validate"]

VALIDATION_TERRAINS = ("slope", "trench", "step_up", "step_down", "mixed")
PLANNERS: tuple[PlannerName, ...] = ("learned", "classical", "tripod")
MAX_STEPS = 250  # gait steps per run (the classical planner needs about 40 per metre)


@dataclass(frozen=True, slots=True)
class ValidationRun:
    terrain: str
    planner: str
    seed: int
    success: bool
    min_margin: float
    time_s: float
    reason: str
    #: Share of the gait steps the planner's own choice took (for ``learned``: the policy's
    #: steps; the rest were the tripod gait off features and the fallbacks).
    own_steps: float = 1.0
    #: Why the policy's steps were refused, with counts (learned planner).
    refusals: dict[str, int] = field(default_factory=dict)
    #: The body's largest distance across the path (the line along x through the start)
    #: [m], over the walk (:attr:`Episode.max_off_path <hexplan.planner.Episode.max_off_path>`).
    max_off_path: float = 0.0


def scenario(kind: str, seed: int) -> tuple[Terrain, float]:
    """(terrain, target x) of a validation run."""
    start = float(np.random.default_rng(seed).uniform(0.5, 0.7))
    if kind == "slope":
        return Terrain.slope(math.radians(33), start=start, length=1.2), start + 0.8
    if kind == "trench":
        return Terrain.trench(0.10, depth=0.2, start=start), start + 0.6
    if kind in ("step_up", "step_down"):
        return Terrain.step(0.08 if kind == "step_up" else -0.08, start=start), start + 0.5
    if kind == "mixed":
        sc = sample_scenario("mixed", seed, ScenarioLimits(start=(0.5, 0.7)))
        return sc.terrain, sc.target_x
    raise InvalidInputError(
        f"unknown validation terrain {kind!r}; expected one of {VALIDATION_TERRAINS}"
    )


def run_one(
    kind: str,
    seed: int,
    planner: PlannerName,
    max_steps: int = MAX_STEPS,
    failures: str | Path | None = None,
    mapped: bool = False,
    steer: float | None = None,
) -> ValidationRun:
    """One validation run: ``planner`` on ``kind``'s terrain of ``seed``, in pybullet (with
    ``mapped``, planned on the map of its own scans, not given the terrain:
    :func:`~hexplan.demo.run_demo`; ``steer``: its steering back to the path [m], 0: off,
    None: the planner's default). When it fails and ``failures`` names a folder, its
    episode record goes there:
    ``KIND_PLANNER_seedN.png`` (the demo's figure) and ``KIND_PLANNER_seedN.txt`` (every
    event with its time: who chose each step, tolerated legs, the ending)."""
    terrain, target = scenario(kind, seed)
    res = run_demo(
        kind,
        terrain,
        target,
        planner=planner,
        out=None,
        seed=seed,
        progress=False,
        max_steps=max_steps,
        mapped=mapped,
        steer=steer,
    )
    ep = res.episode
    if failures is not None and not ep.success:
        d = Path(failures)
        d.mkdir(parents=True, exist_ok=True)
        stem = d / f"{kind}_{planner}{'_mapped' * mapped}_seed{seed}"
        # the figure adds how it ended
        title = f"{kind} seed {seed}, {planner} planner{', mapped' * mapped}"
        plot_episode(ep, terrain, stem.with_suffix(".png"), title, planned_on=res.planned_on)
        stem.with_suffix(".txt").write_text(f"{title}: {ep.reason}\n\n{episode_log(ep)}")
    who = [w for _, w in ep.phases]
    own = sum(w.startswith(planner) for w in who) / len(who) if who else 0.0
    return ValidationRun(
        kind,
        planner,
        seed,
        ep.success,
        ep.min_margin,
        res.summary["time_s"],
        ep.reason,
        own,
        dict(ep.refusals),
        ep.max_off_path,
    )


def episode_log(ep: Episode) -> str:
    """An episode record as text: every gait step (where the body began it, its phase, who
    chose it, its planned margin), then every event with its time."""
    lines = []
    for k, ((bits, who), i) in enumerate(zip(ep.phases, ep.step_index, strict=True)):
        margin = f"{ep.margin[i] * 1e3:6.1f} mm" if i < len(ep.margin) else "   –"
        x = ep.body[i].position[0]
        lines.append(f"step {k:3d}  x = {x:6.3f} m  {bits}  margin {margin}  {who}")
    lines.append("")
    lines += [f"{t:8.2f} s  {text}" for t, text in ep.events]
    if ep.refusals:
        refused = ", ".join(f"{n} × {why}" for why, n in ep.refusals.most_common())
        lines += ["", f"the policy's steps refused: {refused}"]
    return "\n".join(lines) + "\n"


def validate(
    terrains: tuple[str, ...] = VALIDATION_TERRAINS,
    seeds: int = 20,
    planners: tuple[PlannerName, ...] = PLANNERS,
    first_seed: int = 0,
    progress: bool = True,
    *,
    jobs: int = 1,
    max_steps: int = MAX_STEPS,
    failures: str | Path | None = None,
    mapped: bool = False,
    steer: float | None = None,
) -> list[ValidationRun]:
    """Every planner on every terrain for ``seeds`` seeds, in pybullet (DIRECT), in ``jobs``
    processes (each run is independent and seeded: the same runs for any ``jobs``); the
    failed runs' records into the folder ``failures``; with ``mapped``, each planned on the
    map of its own scans, and with ``steer`` steered back to the path (:func:`run_one`).
    Unknown terrains or
    planners, none of either, and fewer than one seed are refused before any run."""
    seeds = positive_int("seeds", seeds)
    max_steps = positive_int("max_steps", max_steps)
    if steer is not None:
        steer = finite_scalar("steer (the steering's shift per step) [m]", steer, nonneg=True)
    one_or_more_of("terrains", terrains, VALIDATION_TERRAINS)
    one_or_more_of("planners", planners, PLANNERS)
    tasks = [
        (kind, s, name, max_steps, failures, mapped, steer)
        for kind in terrains
        for s in range(first_seed, first_seed + seeds)
        for name in planners
    ]
    t0 = time.time()
    finished = [0]

    def report(_: int, run: ValidationRun) -> None:
        finished[0] += 1
        if progress:
            print(
                f"[validate] {finished[0]}/{len(tasks)} {run.terrain} seed {run.seed} "
                f"{run.planner}: {run.reason} ({time.time() - t0:.0f} s)",
                file=sys.stderr,
                flush=True,
            )

    return run_all(run_one, tasks, jobs, report)


def markdown(runs: list[ValidationRun]) -> str:
    """The table, then why runs failed."""
    lines = [
        "| terrain | planner | success | min margin, worst run | time to cross, median "
        "| steps the planner chose | off the path, median (worst) |",
        "|---|---|---|---|---|---|---|",
    ]
    for kind in dict.fromkeys(r.terrain for r in runs):
        for name in dict.fromkeys(r.planner for r in runs):
            rs = [r for r in runs if r.terrain == kind and r.planner == name]
            if not rs:
                continue
            ok = [r for r in rs if r.success]
            m = [r.min_margin for r in rs if math.isfinite(r.min_margin)]
            worst = f"{min(m) * 1e3:.1f} mm" if m else "–"
            t = f"{np.median([r.time_s for r in ok]):.1f} s" if ok else "–"
            own = 100 * float(np.mean([r.own_steps for r in rs]))
            d = [r.max_off_path for r in rs]
            lines.append(
                f"| {kind} | {name} | {len(ok)}/{len(rs)} = {100 * len(ok) / len(rs):.0f}% "
                f"| {worst} | {t} | {own:.0f}% "
                f"| {np.median(d) * 1e3:.0f} mm ({max(d) * 1e3:.0f} mm) |"
            )
    fails: dict[tuple[str, str, str], list[int]] = {}
    for r in runs:
        if not r.success:
            fails.setdefault((r.terrain, r.planner, r.reason.split(" at x")[0]), []).append(r.seed)
    if fails:
        lines += ["", "Why runs failed (and on which seeds):", ""]
        for (kind, name, why), seeds in sorted(fails.items(), key=lambda kv: -len(kv[1])):
            which = ", ".join(str(s) for s in sorted(seeds))
            lines.append(
                f"- {kind}, {name}: {len(seeds)} × {why} (seed{'s' * (len(seeds) > 1)} {which})"
            )
    refused: dict[tuple[str, str], Counter[str]] = {}
    for r in runs:
        if r.refusals:
            refused.setdefault((r.terrain, r.planner), Counter()).update(r.refusals)
    if refused:
        lines += ["", "Why the policy's steps were refused (all runs, counts):", ""]
        for (kind, name), c in refused.items():
            text = ", ".join(f"{n} × {why}" for why, n in c.most_common())
            lines.append(f"- {kind}, {name}: {text}")
    return "\n".join(lines) + "\n"


def command(args: argparse.Namespace) -> str:
    """The ``hexplan validate`` command line that gives the runs of ``args`` (what a table's
    heading quotes: every option that picks the runs, in the parser's order)."""
    words = ["hexplan validate"]
    words += [f"--terrain {t}" for t in args.terrain or ()]
    words += [f"--planner {p}" for p in args.planner or ()]
    words.append(f"--seeds {args.seeds}")
    if args.first_seed:
        words.append(f"--first-seed {args.first_seed}")
    words.append(f"--jobs {args.jobs}")
    if getattr(args, "mapped", False):
        words.append("--mapped")
    if getattr(args, "steer", None) is not None:
        words.append(f"--steer {args.steer:g}")
    return " ".join(words)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="hexplan validate",
        description="The learned, classical and tripod planners in pybullet over many seeds.",
    )
    ap.add_argument("--terrain", choices=VALIDATION_TERRAINS, action="append")
    ap.add_argument("--planner", choices=PLANNERS, action="append")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="write the Markdown table here")
    ap.add_argument("--jobs", type=int, default=1, help="runs in parallel processes")
    ap.add_argument(
        "--failures",
        default=None,
        help="write each failed run's figure and event log into this folder",
    )
    ap.add_argument(
        "--mapped",
        action="store_true",
        help="plan on the map the robot's own scans build (a 90° lidar), not the terrain",
    )
    ap.add_argument(
        "--steer",
        type=float,
        default=None,
        metavar="M",
        help="steer back to the path, moving the grids at most M metres a step; 0: off "
        "(GaitPlannerConfig.steer_shift; default: 0.01 for the learned planner, off for "
        "the others)",
    )
    args = ap.parse_args(argv)
    if "learned" in (args.planner or PLANNERS):
        note_if_unpinned("hexplan validate", "the learned planner's runs")
    t0 = time.time()
    runs = validate(
        tuple(args.terrain or VALIDATION_TERRAINS),
        args.seeds,
        tuple(args.planner or PLANNERS),
        args.first_seed,
        jobs=args.jobs,
        failures=args.failures,
        mapped=args.mapped,
        steer=args.steer,
    )
    table = markdown(runs)
    wall = time.time() - t0
    sim = sum(r.time_s for r in runs)
    print(table)
    print(f"{len(runs)} runs in {wall:.0f} s: {sim / wall:.1f}× real time", file=sys.stderr)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(
            f"# Validation in pybullet{', planned on the map of the scans' * args.mapped}\n\n"
            f"`{command(args)}`: {len(runs)} runs in "
            f"{wall:.0f} s, {sim / wall:.1f}× real time over all runs.\n\n" + table
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
