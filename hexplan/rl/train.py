"""Training the gait policies: :func:`train_policy`, :func:`train_ensemble` and
``hexplan train --terrain KIND``.

One policy per terrain kind, as the paper switches models by terrain (§2.3.2): one network,
or, for the kinds :data:`TRAIN_SEEDS` gives several seeds, an ensemble of one network per seed
(their mean Q-values, :class:`~hexplan.rl.networks.GaitQEnsemble`). A run writes,
into its output directory: ``weights.pt`` + ``config.json`` (the checkpoint
:func:`hexplan.rl.policy.GaitPolicy.load` reads), ``training.csv`` (one row per episode:
return, length, minimum stability margin, success, how it ended, the terrain parameter) and
``training.png`` (reward and minimum stability margin against episode, as the paper's
figures). Runs are reproducible from the seed (torch on one thread, seeded everything).

An ensemble's directory holds one such run per seed (``seed0/``, ``seed1/``, …) and
``ensemble.json`` naming them. ``python -m hexplan.rl.train --all --out hexplan/rl/policies``
(``make policies``) rebuilds the shipped policies.
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import math
import shutil
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hexplan.errors import InvalidInputError
from hexplan.pinned import note_if_unpinned
from hexplan.rl.dqn import DQNAgent, DQNConfig, TrainingLog
from hexplan.rl.env import RISER_RADIUS, GaitEnvConfig, HexapodGaitEnv
from hexplan.rl.networks import aten_convolutions
from hexplan.rl.policy import ENSEMBLE_FILE, member_dirs
from hexplan.sim.scenarios import SCENARIO_KINDS, sample_scenario

__all__ = [
    "GAIT_DQN",
    "TRAIN_ENV",
    "TRAIN_SEEDS",
    "TRAIN_STEPS",
    "TrainingResult",
    "clear_policy",
    "converged_at",
    "plot_training",
    "train_ensemble",
    "train_env",
    "train_policy",
    "train_seeds",
]

#: The DQN settings the shipped policies are trained with.
GAIT_DQN = DQNConfig(
    network="gait",
    width=16,
    learning_rate=5e-4,
    buffer_size=30_000,
    batch_size=32,
    gamma=0.95,
    learning_starts=500,
    train_freq=4,
    target_update="hard",
    target_interval=1_000,
    exploration_initial=1.0,
    exploration_final=0.02,
    exploration_fraction=0.5,
    n_step=1,
)

#: Environment steps per terrain kind for the shipped policies.
TRAIN_STEPS: dict[str, int] = {
    "flat": 10_000,
    "slope": 16_000,
    "trench": 24_000,
    "step_up": 24_000,
    "step_down": 24_000,
    "mixed": 24_000,  # the hardest course: at 16,000 its best validation was 0 of 10
}

#: The seeds of each shipped policy: one network per seed, and several make an ensemble
#: (kinds not listed: one network, seed 0). DQN's greedy policy rides on the seed: the same
#: settings gave the step up 65-84 % alone on the evaluation terrains over seeds 0-3, the
#: trench 67-90 % and the mixed course 47-53 % over seeds 0-2 (the plain action mask). The mean
#: of three seeds' Q-values crossed 85, 95 and 83 % (docs/learning.md). The step down, trained
#: with the riser rule, has three too: its networks alone crossed 99, 99 and 100 %, their mean
#: 100 %. The kinds whose single network reached 100 % alone (flat ground, the slope) keep
#: one: an ensemble costs its size in training and in every greedy action.
TRAIN_SEEDS: dict[str, tuple[int, ...]] = {
    "trench": (0, 1, 2),
    "step_up": (0, 1, 2),
    "step_down": (0, 1, 2),
    "mixed": (0, 1, 2),
}


def train_seeds(kind: str) -> tuple[int, ...]:
    """The seeds ``make policies`` trains ``kind`` with (:data:`TRAIN_SEEDS`, else seed 0)."""
    return TRAIN_SEEDS.get(kind, (0,))


#: The environments ``make policies`` trains in, where not the default (the plain action
#: mask): the mixed course and the step down learn with the riser rule they walk with
#: (:attr:`~hexplan.rl.env.GaitEnvConfig.riser_radius`). It took the mixed course's single
#: networks from 47-53 % to 94-97 % alone on the evaluation terrains, and the step down from
#: 98 % (one network) to 100 % (three; docs/learning.md). The step up retrained with it
#: crossed 97 % against its plain-mask networks' 99 %, and keeps those. The other kinds'
#: networks were trained with the plain mask and walk with the rule.
TRAIN_ENV: dict[str, GaitEnvConfig] = {
    "step_down": GaitEnvConfig(riser_radius=RISER_RADIUS),
    "mixed": GaitEnvConfig(riser_radius=RISER_RADIUS),
}


def train_env(kind: str) -> GaitEnvConfig:
    """The environment ``make policies`` trains ``kind`` in (:data:`TRAIN_ENV`, else the
    default :class:`~hexplan.rl.env.GaitEnvConfig`)."""
    return TRAIN_ENV.get(kind, GaitEnvConfig())


#: Kinds whose training starts from the flat-ground policy's weights (transfer: the flat
#: policy already walks; the others learn their terrain from there, as the paper's per-terrain
#: models could). From scratch, the slope policy reached 0 of 10 validation walks in 12,000
#: steps while the plain tripod gait reaches all of them.
WARM_START: dict[str, str] = {
    "slope": "flat",
    "trench": "flat",
    "step_up": "flat",
    "step_down": "flat",
    "mixed": "flat",
}
WARM_EXPLORATION = 0.3  # ε starts here when training from another policy's weights

VALIDATION_SEED = 500_000  # validation scenarios: apart from training's stream and EVAL_SEED
#: Walks per validation, and how often one runs. Validation only reads the agent (greedy
#: actions on its own environment), so it does not change the training run, only which
#: checkpoint is kept. With 10 walks every 2,000 steps the kept step-up and mixed-course
#: checkpoints reached 4/10 and 2/10; one walk more or less is ±10 % there.
VALIDATION_EPISODES = 30
VALIDATION_INTERVAL = 1_000  # environment steps
#: A validation walk counts as robust when it keeps this margin throughout [m]: the
#: GaitPlanner's ``accept_margin``, below which it refuses the policy's step and a fallback walks.
VALIDATION_RESERVE = 0.03

WINDOW = 20  # episodes in the moving averages


@dataclass(frozen=True, slots=True)
class TrainingResult:
    """What a training run did.

    Attributes:
        kind: Terrain kind.
        steps: Environment steps taken.
        episodes: Episodes finished.
        wall_time: Seconds.
        converged_episode, converged_step: Where the moving averages became and stayed good
            (see :func:`converged_at`); None if they never did.
        out: The output directory, if one was written.
        best_step: The step whose weights were kept (the best greedy validation: the most
            robust walks, then the most successes, then the larger median least margin).
        validation: (step, successes, robust successes — least margin at least
            :data:`VALIDATION_RESERVE`) out of ``VALIDATION_EPISODES`` at each validation.
    """

    kind: str
    steps: int
    episodes: int
    wall_time: float
    converged_episode: int | None
    converged_step: int | None
    out: Path | None
    best_step: int = 0
    validation: tuple[tuple[int, int, int], ...] = ()


def _moving(x: np.ndarray, w: int = WINDOW) -> np.ndarray:
    c = np.cumsum(np.insert(np.asarray(x, dtype=float), 0, 0.0))
    k = np.arange(1, len(x) + 1)
    lo = np.maximum(k - w, 0)
    out: np.ndarray = (c[k] - c[lo]) / (k - lo)
    return out


def converged_at(
    returns: Any, margin_ok: Any, window: int = WINDOW, safe: float = 0.9
) -> int | None:
    """The first episode from which, to the end of training, the moving average (``window``
    episodes) of the return stays positive and the share of episodes whose stability margin
    stayed above zero stays at least ``safe``; None if that never holds."""
    r = _moving(np.asarray(returns, dtype=float), window)
    s = _moving(np.asarray(margin_ok, dtype=float), window)
    good = (r > 0) & (s >= safe)
    if len(good) < window or not good[-1]:
        return None
    bad = np.flatnonzero(~good)
    k = int(bad[-1]) + 1 if len(bad) else 0
    return max(k, window - 1)


def _rows(log: TrainingLog) -> list[dict[str, Any]]:
    rows = []
    for k, (ret, length, end, info) in enumerate(
        zip(log.returns, log.lengths, log.end_steps, log.infos, strict=True)
    ):
        m = float(info.get("min_margin", math.nan))
        rows.append(
            {
                "episode": k,
                "end_step": end,
                "return": round(ret, 5),
                "length": length,
                "min_margin": round(m, 6) if math.isfinite(m) else "",
                "success": int(bool(info.get("success", False))),
                "outcome": info.get("outcome", ""),
                "parameter": round(float(info.get("parameter", 0.0)), 5),
            }
        )
    return rows


def plot_training(rows: list[dict[str, Any]], path: str | Path, title: str) -> None:
    """Reward and minimum stability margin against episode (moving averages drawn over)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = np.array([r["episode"] for r in rows])
    ret = np.array([r["return"] for r in rows], dtype=float)
    mm = np.array([r["min_margin"] if r["min_margin"] != "" else np.nan for r in rows], float)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    a1.plot(ep, ret, color="0.75", lw=0.8, label="episode")
    a1.plot(ep, _moving(ret), color="C0", lw=2, label=f"moving average ({WINDOW})")
    a1.axhline(0, color="k", lw=0.5)
    a1.set_ylabel("reward")
    a1.legend(loc="lower right")
    a1.set_title(title)
    a2.plot(ep, mm * 1e3, color="0.75", lw=0.8)
    ok = np.isfinite(mm)
    if ok.any():
        a2.plot(ep[ok], _moving(mm[ok]) * 1e3, color="C1", lw=2)
    a2.axhline(0, color="k", lw=0.5)
    a2.set_ylabel("min stability margin [mm]")
    a2.set_xlabel("episode")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def train_policy(
    kind: str,
    *,
    steps: int | None = None,
    seed: int = 0,
    out: str | Path | None = None,
    config: DQNConfig | None = None,
    env_config: GaitEnvConfig | None = None,
    progress: bool = True,
    figure: str | Path | None = None,
    init: str | Path | None = None,
) -> tuple[DQNAgent, TrainingResult]:
    """Train a gait policy on ``kind`` terrain; write the run to ``out`` when given.

    Args:
        kind: Terrain kind.
        steps: Environment steps (default :data:`TRAIN_STEPS`).
        seed: Seeds torch, the terrains, exploration and replay.
        out: Directory for the checkpoint, CSV and PNG.
        config: DQN settings (default :data:`GAIT_DQN`).
        env_config: Environment settings.
        progress: Print a progress bar to stderr.
        figure: Where the training-curve PNG goes (default ``out/training.png``).
        init: A gait-policy checkpoint directory to start from (its weights; ε then starts
            at ``WARM_EXPLORATION``).
    """
    if kind not in SCENARIO_KINDS:
        raise InvalidInputError(f"unknown terrain kind {kind!r}; expected one of {SCENARIO_KINDS}")
    n = int(steps if steps is not None else TRAIN_STEPS[kind])
    if n < 1:
        raise InvalidInputError(f"steps must be >= 1, got {n}")
    torch.set_num_threads(1)  # reproducible, and faster for these small networks
    env = HexapodGaitEnv(kind, seed=seed, config=env_config)
    cfg = config or GAIT_DQN
    if init is not None:
        cfg = replace(cfg, exploration_initial=min(cfg.exploration_initial, WARM_EXPLORATION))
    agent = DQNAgent(env, cfg, seed=seed)
    if init is not None:
        from hexplan.rl.policy import GaitPolicy

        if (Path(init) / ENSEMBLE_FILE).is_file():
            raise InvalidInputError(
                f"init {str(init)!r} is an ensemble; start from one network's checkpoint "
                "(one of its member directories)"
            )
        start = GaitPolicy.load(init)
        agent.q.load_state_dict(start.network.state_dict())
        agent.q_target.load_state_dict(start.network.state_dict())
    # keep the weights that walk the validation terrains best: DQN's last iterate can be a
    # bad one (a run's greedy success swung between 0 and 12 of 20 from one setting to the next)
    val_env = HexapodGaitEnv(kind, config=env_config, robot=env.robot)
    scenarios = [
        sample_scenario(kind, VALIDATION_SEED + k, val_env.config.limits)
        for k in range(VALIDATION_EPISODES)
    ]
    history: list[tuple[int, int, int]] = []
    best: dict[str, Any] = {"score": (-1, -1, -math.inf), "state": None, "step": 0}
    next_check = [min(VALIDATION_INTERVAL, n)]

    def validate(step: int) -> None:
        wins, margins = 0, []
        for sc in scenarios:
            obs, info = val_env.reset(seed=0, options={"scenario": sc})
            done = False
            while not done:
                obs, _, term, trunc, info = val_env.step(agent.predict(obs, info))
                done = term or trunc
            wins += bool(info["success"])
            margins.append(float(info["min_margin"]) if info["success"] else -math.inf)
        # robust walks first: the GaitPlanner refuses a step that keeps less than its
        # accept_margin, so a policy that reaches the target at 4 mm in the quasi-static
        # simulator hands most steps to the fallbacks in pybullet (a slope policy kept at 8/10
        # walks with a 3.6 mm median lost 5 of 20 pybullet runs); then successes, then the
        # median least margin
        robust = sum(m >= VALIDATION_RESERVE for m in margins)
        total = float(np.median(margins))
        history.append((step, wins, robust))
        if progress:
            print(
                f"[train] {kind}: validation at {step} steps: {wins}/{len(scenarios)} reached, "
                f"{robust} keeping {VALIDATION_RESERVE * 1e3:.0f} mm"
                + (f", median least margin {total * 1e3:.1f} mm" if math.isfinite(total) else ""),
                file=sys.stderr,
                flush=True,
            )
        if (robust, wins, total) > best["score"]:
            best.update(
                score=(robust, wins, total), state=copy.deepcopy(agent.q.state_dict()), step=step
            )

    def on_episode(step: int, _: TrainingLog) -> None:
        if step >= next_check[0] and step >= agent.config.learning_starts:
            validate(step)
            next_check[0] += VALIDATION_INTERVAL

    with aten_convolutions():  # one code path on every machine (hexplan.pinned)
        log = agent.learn(n, progress=progress, callback=on_episode)
        validate(agent.steps)
    if best["state"] is not None:
        agent.q.load_state_dict(best["state"])
    rows = _rows(log)
    k = converged_at(
        [r["return"] for r in rows],
        [r["min_margin"] != "" and float(r["min_margin"]) > 0 for r in rows],
    )
    result = TrainingResult(
        kind,
        agent.steps,
        len(rows),
        log.wall_time,
        k,
        int(rows[k]["end_step"]) if k is not None else None,
        Path(out) if out is not None else None,
        int(best["step"]),
        tuple(history),
    )
    if out is not None:
        p = Path(out)
        agent.save(p)
        meta = json.loads((p / "config.json").read_text())
        meta.update(
            kind=kind,
            episodes=len(rows),
            wall_time_s=round(log.wall_time, 1),
            converged_episode=k,
            converged_step=result.converged_step,
            best_step=result.best_step,
            init=str(init) if init is not None else None,
            validation=[list(v) for v in history],
            torch=torch.__version__,
        )
        (p / "config.json").write_text(json.dumps(meta, indent=2))
        with open(p / "training.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["episode"])
            w.writeheader()
            w.writerows(rows)
    if rows and (out is not None or figure is not None):
        fig = Path(figure) if figure is not None else Path(out) / "training.png"  # type: ignore[arg-type]
        fig.parent.mkdir(parents=True, exist_ok=True)
        plot_training(rows, fig, f"Dueling-DQN gait learning: {kind}")
    return agent, result


def training_table(policies: str | Path) -> str:
    """Markdown: per shipped policy, its training run (from each ``config.json``); an
    ensemble's members a row each."""
    lines = [
        "| terrain | started from | seed | steps | episodes | converged (episode / step) | kept weights of step | their validation | wall time |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for kind in SCENARIO_KINDS:
        for d in member_dirs(Path(policies) / kind):
            f = d / "config.json"
            if not f.is_file():
                continue
            m = json.loads(f.read_text())
            kept = [v for v in m.get("validation", []) if v[0] == m.get("best_step")]
            best = (
                f"{kept[0][1]}/{VALIDATION_EPISODES}"
                + (f" ({kept[0][2]} robust)" if len(kept[0]) > 2 else "")
                if kept
                else "–"
            )
            conv = (
                f"{m['converged_episode']} / {m['converged_step']:,}"
                if m.get("converged_episode") is not None
                else "not within the run"
            )
            init = Path(m["init"]).name if m.get("init") else "scratch"
            lines.append(
                f"| {kind} | {init} | {m.get('seed', 0)} | {m['steps']:,} | {m['episodes']} | "
                f"{conv} | {m.get('best_step', 0):,} | {best} | {m['wall_time_s'] / 60:.1f} min |"
            )
    return "\n".join(lines) + "\n"


def clear_policy(path: str | Path, *, checkpoint: bool = True) -> None:
    """Remove the policy in ``path``: an ensemble's file and its member directories, and
    (``checkpoint``) one network's files, so that a policy written there is the only one.
    Other files stay."""
    p = Path(path)
    if (p / ENSEMBLE_FILE).is_file():
        for d in member_dirs(p):
            if d.parent == p and (d / "config.json").is_file():
                shutil.rmtree(d)
        (p / ENSEMBLE_FILE).unlink()
    if checkpoint:
        for name in ("weights.pt", "config.json", "training.csv", "training.png"):
            (p / name).unlink(missing_ok=True)


def train_ensemble(
    kind: str,
    out: str | Path,
    *,
    seeds: tuple[int, ...] | None = None,
    steps: int | None = None,
    config: DQNConfig | None = None,
    env_config: GaitEnvConfig | None = None,
    progress: bool = True,
    figures: str | Path | None = None,
    init: str | Path | None = None,
) -> list[TrainingResult]:
    """Train one network per seed into ``out/seed<k>/`` (:func:`train_policy`, the same
    settings) and write ``out/ensemble.json`` naming them: the policy
    :meth:`~hexplan.rl.policy.GaitPolicy.load` reads as the members' mean Q-values.

    Args:
        kind: Terrain kind.
        out: The ensemble's directory. A policy already there is replaced
            (:func:`clear_policy`) once every member is trained.
        seeds: One per member, distinct (default the kind's :data:`TRAIN_SEEDS`).
        figures: A directory for the training curves as ``KIND_seed<k>.png`` (default each
            member's ``training.png``).
        steps, config, env_config, progress, init: As :func:`train_policy`, for every member.
    """
    chosen = tuple(int(k) for k in (train_seeds(kind) if seeds is None else seeds))
    if not chosen or len(set(chosen)) != len(chosen):
        raise InvalidInputError(f"an ensemble needs one or more distinct seeds, got {chosen}")
    p = Path(out)
    staging = p / ".training"  # the members go here until all are done: a run stopped
    shutil.rmtree(staging, ignore_errors=True)  # midway leaves the policy there as it was
    results = []
    for seed in chosen:
        if progress:
            print(f"[train] {kind}: member seed {seed} of {chosen}", file=sys.stderr, flush=True)
        _, res = train_policy(
            kind,
            steps=steps,
            seed=seed,
            out=staging / f"seed{seed}",
            config=config,
            env_config=env_config,
            progress=progress,
            figure=Path(figures) / f"{kind}_seed{seed}.png" if figures is not None else None,
            init=init,
        )
        results.append(replace(res, out=p / f"seed{seed}"))
    clear_policy(p)
    for seed in chosen:
        (staging / f"seed{seed}").rename(p / f"seed{seed}")
    staging.rmdir()
    spec = {"kind": kind, "members": [f"seed{k}" for k in chosen]}
    (p / ENSEMBLE_FILE).write_text(json.dumps(spec, indent=2) + "\n")
    return results


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="hexplan train", description="Train a gait policy (Dueling-DQN) per terrain kind."
    )
    ap.add_argument("--terrain", choices=SCENARIO_KINDS, action="append")
    ap.add_argument("--all", action="store_true", help="every terrain kind")
    ap.add_argument("--steps", type=int, default=None, help="environment steps (default per kind)")
    ap.add_argument(
        "--seed",
        type=int,
        nargs="+",
        default=None,
        help="one seed trains one network, several an ensemble (default: the kind's TRAIN_SEEDS)",
    )
    ap.add_argument("--out", default="policies", help="directory; one subdirectory per kind")
    ap.add_argument("--figures", default=None, help="put the training curves here as KIND.png")
    ap.add_argument(
        "--scratch", action="store_true", help="do not start from the flat policy (WARM_START)"
    )
    ap.add_argument("--summary", metavar="DIR", help="print the training table of DIR's policies")
    args = ap.parse_args(argv)
    if args.summary:
        print(training_table(args.summary), end="")
        return 0
    kinds = list(SCENARIO_KINDS) if args.all else (args.terrain or [])
    if not kinds:
        ap.error("give --terrain KIND (repeatable) or --all")
    note_if_unpinned(
        "hexplan train", "the weights (make policies pins them, as the shipped ones were)"
    )
    for kind in kinds:
        print(f"[train] {kind}", file=sys.stderr, flush=True)
        t0 = time.time()
        warm = None if args.scratch else WARM_START.get(kind)
        init = Path(args.out) / warm if warm else None
        if init is not None and not (init / "weights.pt").is_file():
            ap.error(f"{kind} starts from the {warm} policy: train it first ({init} is missing)")
        seeds = tuple(args.seed) if args.seed else train_seeds(kind)
        out = Path(args.out) / kind
        if len(seeds) == 1:
            fig = Path(args.figures) / f"{kind}.png" if args.figures else None
            _, res = train_policy(
                kind,
                steps=args.steps,
                seed=seeds[0],
                out=out,
                figure=fig,
                init=init,
                env_config=train_env(kind),
            )
            clear_policy(out, checkpoint=False)  # an ensemble there before: now this one
            results = [res]
        else:
            results = train_ensemble(
                kind,
                out,
                seeds=seeds,
                steps=args.steps,
                figures=args.figures,
                init=init,
                env_config=train_env(kind),
            )
        for seed, res in zip(seeds, results, strict=True):
            print(
                json.dumps(
                    {
                        "kind": kind,
                        "seed": seed,
                        "steps": res.steps,
                        "best_step": res.best_step,
                        "validation": res.validation[-1] if res.validation else None,
                        "episodes": res.episodes,
                        "converged_episode": res.converged_episode,
                        "converged_step": res.converged_step,
                        "wall_time_s": round(res.wall_time, 1),
                    }
                ),
                flush=True,
            )
        print(f"[train] {kind}: {time.time() - t0:.0f} s", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
