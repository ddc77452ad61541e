"""Greedy evaluation of the learned policies beside the classical planner and the tripod gait.

Planners: ``learned`` — the shipped policy alone, greedy, one action per step in the
environment (:meth:`~hexplan.rl.policy.GaitPolicy.act`: after a refused step, which leaves
the robot where it was, it leaves the refused cells out rather than repeat the step), in
the environment :data:`EVAL_ENV` (the action mask also leaves out the cells at a riser's
base);
``learned+check`` — the same policy as the GaitPlanner uses it: its
phases tried best first (each with its greedy cells) against the simulator's dry-run step
(reach, margin, collision), the first that passes taken (§2.3's feasibility step), on the
same mask;
``classical`` — :class:`~hexplan.phase.FreeGaitPlanner`; ``tripod`` — the plain tripod gait.

Every planner walks the same randomized terrains, drawn from seeds training never uses
(``EVAL_SEED`` onward, each scenario from its own seed), in the quasi-static simulator with
the same step budget as the environment. Success: the target reached, the stability margin
above zero throughout, no collision. ``hexplan evaluate`` (or ``python -m
hexplan.rl.evaluate``) writes the table as Markdown.
"""

from __future__ import annotations

import argparse
import functools
import re
import sys
import time
from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from hexplan._parallel import run_all
from hexplan._validation import one_or_more_of, positive_int
from hexplan.errors import InvalidInputError
from hexplan.model.hexapod import Hexapod
from hexplan.phase.free_gait import FreeGaitPlanner
from hexplan.phase.tripod import TripodPlanner
from hexplan.pinned import note_if_unpinned
from hexplan.rl.env import RISER_RADIUS, GaitEnvConfig, HexapodGaitEnv
from hexplan.rl.policy import GaitPolicy, load_policy
from hexplan.sim.quasistatic import QuasiStaticSimulator, StepPlanner
from hexplan.sim.scenarios import SCENARIO_KINDS, Scenario, sample_scenario

__all__ = [
    "EVAL_ENV",
    "EVAL_SEED",
    "EpisodeResult",
    "evaluate",
    "markdown_table",
    "run_learned",
    "run_planner",
]

EVAL_SEED = 1_000_000
#: The environment the policies walk in here: the training one's, with the action mask less
#: the cells at a riser's base (:data:`~hexplan.rl.env.RISER_RADIUS`); ``learned+check``
#: gives its policy the terrain for the same mask.
EVAL_ENV = GaitEnvConfig(riser_radius=RISER_RADIUS)
PLANNERS = ("learned", "learned+check", "classical", "tripod")


@dataclass(frozen=True, slots=True)
class EpisodeResult:
    """One walk: success, least stability margin [m], gait steps, how it ended."""

    planner: str
    kind: str
    seed: int
    parameter: float
    success: bool
    min_margin: float
    steps: int
    outcome: str
    reason: str = ""


def run_learned(policy: GaitPolicy, scenario: Scenario, env: HexapodGaitEnv) -> EpisodeResult:
    """The policy, greedy, for one episode of the environment on ``scenario``."""
    seed = scenario.seed or 0
    obs, info = env.reset(seed=seed, options={"scenario": scenario})
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(policy.act(obs, info))
        done = term or trunc
    return EpisodeResult(
        "learned",
        scenario.kind,
        seed,
        scenario.parameter,
        bool(info["success"]),
        float(info["min_margin"]),
        int(info["steps"]),
        "truncated" if trunc and not term else str(info["outcome"]),
        str(info.get("reason", "")),
    )


def run_planner(
    name: str,
    robot: Hexapod,
    scenario: Scenario,
    config: GaitEnvConfig | None = None,
    policy: GaitPolicy | None = None,
) -> EpisodeResult:
    """The classical ``FreeGaitPlanner`` (``"classical"``), the plain ``"tripod"`` gait, or
    a policy with the simulator's check (``"learned+check"``, give ``policy``) walking
    ``scenario`` in the quasi-static simulator."""
    cfg = config or GaitEnvConfig()
    sim = QuasiStaticSimulator(
        robot, scenario.terrain, replace(cfg.sim, target_x=scenario.target_x)
    )
    planner: StepPlanner
    if name == "learned+check":
        if policy is None:
            raise InvalidInputError('"learned+check" needs the policy')
        policy.reset(target_x=scenario.target_x, terrain=scenario.terrain)
        planner = policy
    elif name == "classical":
        planner = FreeGaitPlanner(robot)
    elif name == "tripod":
        planner = TripodPlanner()
    else:
        raise InvalidInputError(f"unknown planner {name!r}; expected one of {PLANNERS}")
    seed = scenario.seed or 0
    walk = sim.walk(
        planner,
        sim.reset(0.0),
        np.random.default_rng(seed),
        max_steps=cfg.step_budget(scenario.target_x),
    )
    ok = walk.success and walk.min_margin > 0.0
    outcome = walk.outcome.value if walk.outcome.failed or walk.success else "truncated"
    return EpisodeResult(
        name,
        scenario.kind,
        seed,
        scenario.parameter,
        ok,
        walk.min_margin,
        len(walk.results),
        outcome,
        walk.reason,
    )


@functools.cache
def _robot() -> Hexapod:
    return Hexapod()


@functools.cache
def _learner(kind: str) -> tuple[GaitPolicy, HexapodGaitEnv]:
    """The shipped policy of ``kind`` and an environment for it, loaded once per process."""
    return load_policy(kind), HexapodGaitEnv(kind, config=EVAL_ENV, robot=_robot())


def _terrain(kind: str, seed: int, planners: tuple[str, ...]) -> list[EpisodeResult]:
    """Every planner on the scenario of ``kind`` drawn from ``seed``."""
    learned = any(p.startswith("learned") for p in planners)
    policy, env = _learner(kind) if learned else (None, None)
    sc = sample_scenario(kind, seed)
    out = []
    for name in planners:
        if name == "learned":
            assert policy is not None and env is not None
            out.append(run_learned(policy, sc, env))
        else:
            out.append(run_planner(name, _robot(), sc, policy=policy))
    return out


def evaluate(
    kinds: tuple[str, ...] = SCENARIO_KINDS,
    episodes: int = 100,
    seed: int = EVAL_SEED,
    planners: tuple[str, ...] = PLANNERS,
    progress: bool = True,
    *,
    jobs: int = 1,
) -> list[EpisodeResult]:
    """Every planner on ``episodes`` scenarios per kind (scenario k from seed ``seed + k``),
    in ``jobs`` processes (every episode is seeded on its own: the same results for any
    ``jobs``). Unknown kinds or planners, none of either, and fewer than one episode are
    refused before any episode."""
    one_or_more_of("planners", planners, PLANNERS)
    one_or_more_of("terrain kinds", kinds, SCENARIO_KINDS)
    episodes = positive_int("episodes", episodes)
    tasks = [(kind, seed + k, planners) for kind in kinds for k in range(episodes)]
    _learner.cache_clear()  # the policies as they are on disk now (workers start empty)
    t0 = time.time()
    finished: Counter[str] = Counter()

    def report(i: int, _: list[EpisodeResult]) -> None:
        kind = tasks[i][0]
        finished[kind] += 1
        if progress and finished[kind] % max(episodes // 5, 1) == 0:
            print(
                f"[evaluate] {kind}: {finished[kind]}/{episodes} terrains, "
                f"{time.time() - t0:.0f} s",
                file=sys.stderr,
                flush=True,
            )

    return [r for rs in run_all(_terrain, tasks, jobs, report) for r in rs]


def _why(reason: str) -> str:
    """A failure's reason without its place and step count, so that like ones count together."""
    return re.sub(r"step limit \(\d+\)", "step limit", reason.split(" at ")[0])[:70]


def markdown_table(results: list[EpisodeResult]) -> str:
    """Success rate and least margins per terrain kind and planner, then the failure reasons."""
    kinds = list(dict.fromkeys(r.kind for r in results))
    names = list(dict.fromkeys(r.planner for r in results))
    lines = [
        "| terrain | planner | success | min margin, worst run | min margin, median run | steps, median |",
        "|---|---|---|---|---|---|",
    ]
    for kind in kinds:
        for name in names:
            rs = [r for r in results if r.kind == kind and r.planner == name]
            if not rs:
                continue
            ok = sum(r.success for r in rs)
            m = np.array([r.min_margin for r in rs], dtype=float)
            m = m[np.isfinite(m)]
            worst = f"{m.min() * 1e3:.1f} mm" if len(m) else "–"
            median = f"{np.median(m) * 1e3:.1f} mm" if len(m) else "–"
            lines.append(
                f"| {kind} | {name} | {ok}/{len(rs)} = {100 * ok / len(rs):.0f}% | {worst} | "
                f"{median} | {int(np.median([r.steps for r in rs]))} |"
            )
    fails = Counter(
        (r.kind, r.planner, r.outcome, _why(r.reason)) for r in results if not r.success
    )
    if fails:
        lines += ["", "Failures (terrain, planner: count × how it ended):", ""]
        for (kind, name, outcome, why), n in sorted(fails.items(), key=lambda kv: -kv[1]):
            lines.append(f"- {kind}, {name}: {n} × {outcome}" + (f" ({why})" if why else ""))
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="hexplan evaluate",
        description="Greedy evaluation of the shipped policies beside the classical and tripod planners.",
    )
    ap.add_argument("--terrain", choices=SCENARIO_KINDS, action="append")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=EVAL_SEED)
    ap.add_argument("--planner", choices=PLANNERS, action="append")
    ap.add_argument("--out", default=None, help="write the Markdown table here")
    ap.add_argument("--jobs", type=int, default=1, help="episodes in parallel processes")
    args = ap.parse_args(argv)
    kinds = tuple(args.terrain or SCENARIO_KINDS)
    planners = tuple(args.planner or PLANNERS)
    if any(p.startswith("learned") for p in planners):
        note_if_unpinned("hexplan evaluate", "the policies' walks (make evaluate pins them)")
    t0 = time.time()
    res = evaluate(kinds, args.episodes, args.seed, planners, jobs=args.jobs)
    table = markdown_table(res)
    head = (
        f"Quasi-static simulator, {args.episodes} terrains per kind from seeds "
        f"{args.seed}–{args.seed + args.episodes - 1} (not used in training), every planner "
        f"on the same terrains; {time.time() - t0:.0f} s in {args.jobs} process(es).\n\n"
    )
    print(table)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text("# Gait policy evaluation\n\n" + head + table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
