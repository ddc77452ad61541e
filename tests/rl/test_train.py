"""Training runs: files written, reproducible from the seed, convergence rule, policy reload."""

from __future__ import annotations

import csv
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from hexplan.errors import InvalidInputError
from hexplan.rl import GaitPolicy, HexapodGaitEnv
from hexplan.rl.env import RISER_RADIUS, GaitEnvConfig
from hexplan.rl.networks import GaitQEnsemble
from hexplan.rl.train import (
    GAIT_DQN,
    TRAIN_ENV,
    TRAIN_SEEDS,
    VALIDATION_EPISODES,
    TrainingResult,
    clear_policy,
    converged_at,
    main,
    train_ensemble,
    train_env,
    train_policy,
    training_table,
)

TINY = replace(GAIT_DQN, learning_starts=40, batch_size=8, buffer_size=500, train_freq=2)


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    out = tmp_path_factory.mktemp("train") / "flat"
    agent, result = train_policy("flat", steps=150, seed=3, out=out, config=TINY, progress=False)
    return out, (agent, result)


def test_a_run_writes_checkpoint_log_and_figure(run: tuple[Path, object]) -> None:
    out, (_, result) = run  # type: ignore[misc]
    for name in ("weights.pt", "config.json", "training.csv", "training.png"):
        assert (out / name).is_file(), name
    meta = json.loads((out / "config.json").read_text())
    assert meta["kind"] == "flat" and meta["config"]["network"] == "gait"
    rows = list(csv.DictReader(open(out / "training.csv")))
    assert len(rows) == result.episodes >= 1
    assert {"episode", "return", "min_margin", "success", "outcome"} <= set(rows[0])
    assert result.steps == 150 and int(rows[-1]["end_step"]) <= 150
    # one validation at the end of so short a run: (step, successes, robust successes)
    ((step, wins, robust),) = result.validation
    assert step == 150 and 0 <= robust <= wins <= VALIDATION_EPISODES and result.best_step == 150
    assert meta["validation"] == [[step, wins, robust]]


def test_the_training_table_names_each_runs_seed(run: tuple[Path, object]) -> None:
    out, (_, result) = run  # type: ignore[misc]
    header, _, row = training_table(out.parent).splitlines()
    assert header.split(" | ")[:4] == ["| terrain", "started from", "seed", "steps"]
    assert row.startswith(f"| flat | scratch | 3 | 150 | {result.episodes} | ")


def test_validation_counts_robust_walks_at_the_planners_accept_margin() -> None:
    from hexplan.planner import GaitPlannerConfig
    from hexplan.rl.train import VALIDATION_RESERVE

    assert GaitPlannerConfig().accept_margin == VALIDATION_RESERVE


def _same_weights(a_dir: Path, b_dir: Path) -> None:
    a = torch.load(a_dir / "weights.pt", weights_only=True)
    b = torch.load(b_dir / "weights.pt", weights_only=True)
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)
    assert (a_dir / "training.csv").read_text() == (b_dir / "training.csv").read_text()


def test_same_seed_same_weights(run: tuple[Path, object], tmp_path: Path) -> None:
    out, _ = run
    train_policy("flat", steps=150, seed=3, out=tmp_path / "again", config=TINY, progress=False)
    assert json.loads((tmp_path / "again" / "config.json").read_text())["seed"] == 3
    _same_weights(out, tmp_path / "again")


def test_an_ensemble_run_trains_a_member_per_seed(run: tuple[Path, object], tmp_path: Path) -> None:
    out, _ = run
    ens = tmp_path / "flat"
    ens.mkdir()
    (ens / "weights.pt").write_bytes(b"an older single policy")  # replaced by the ensemble
    (ens / "notes.txt").write_text("kept")
    results = train_ensemble("flat", ens, seeds=(3, 4), steps=150, config=TINY, progress=False)
    assert [r.out for r in results] == [ens / "seed3", ens / "seed4"]
    assert json.loads((ens / "ensemble.json").read_text()) == {
        "kind": "flat",
        "members": ["seed3", "seed4"],
    }
    assert not (ens / "weights.pt").exists() and (ens / "notes.txt").read_text() == "kept"
    assert not (ens / ".training").exists()
    _same_weights(out, ens / "seed3")  # each member is the plain run of its seed
    policy = GaitPolicy.load(ens)
    assert isinstance(policy.network, GaitQEnsemble) and len(policy.network.networks) == 2
    assert policy.kind == "flat" and policy.meta["seeds"] == [3, 4]
    assert "seed" not in policy.meta  # a run's own figures are its member's
    assert policy.meta["config"]["network"] == "gait"
    rows = training_table(tmp_path).splitlines()[2:]  # a row per member
    assert [r.split(" | ")[2] for r in rows] == ["3", "4"]
    with pytest.raises(InvalidInputError, match="distinct seeds"):
        train_ensemble("flat", ens, seeds=(1, 1), steps=10)
    with pytest.raises(InvalidInputError, match="is an ensemble"):
        train_policy("slope", steps=10, init=ens)
    clear_policy(ens)
    assert sorted(p.name for p in ens.iterdir()) == ["notes.txt"]


def test_the_cli_trains_each_kinds_seeds(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``hexplan train`` trains the kind's TRAIN_SEEDS: one network for one seed, an ensemble
    for several; ``--seed`` overrides them. Each in its kind's TRAIN_ENV."""
    import hexplan.rl.train as train

    calls: list[tuple[str, tuple[int, ...]]] = []
    envs: list[tuple[str, float]] = []
    done = TrainingResult("flat", 1, 1, 0.0, None, None, None)

    def one(
        kind: str, *, seed: int, env_config: GaitEnvConfig, **_: object
    ) -> tuple[None, TrainingResult]:
        calls.append((kind, (seed,)))
        envs.append((kind, env_config.riser_radius))
        return None, done

    def many(
        kind: str, out: Path, *, seeds: tuple[int, ...], env_config: GaitEnvConfig, **_: object
    ) -> list[TrainingResult]:
        calls.append((kind, seeds))
        envs.append((kind, env_config.riser_radius))
        return [done] * len(seeds)

    monkeypatch.setattr(train, "train_policy", one)
    monkeypatch.setattr(train, "train_ensemble", many)
    monkeypatch.setitem(TRAIN_SEEDS, "slope", (5, 6))
    args = ["--out", str(tmp_path), "--scratch"]
    main(["--terrain", "flat", "--terrain", "slope", "--terrain", "step_up", *args])
    main(["--terrain", "flat", "--seed", "3", "4", *args])
    main(["--terrain", "step_up", "--seed", "7", *args])
    assert calls == [
        ("flat", (0,)),
        ("slope", (5, 6)),
        ("step_up", TRAIN_SEEDS["step_up"]),
        ("flat", (3, 4)),
        ("step_up", (7,)),
    ]
    main(["--terrain", "mixed", "--terrain", "step_down", *args])
    # the mixed course and the step down learn with the riser rule they walk with, the
    # others with the plain mask
    ruled = [("mixed", RISER_RADIUS), ("step_down", RISER_RADIUS)]
    assert envs == [(k, 0.0) for k, _ in calls[:-2]] + ruled
    assert calls[-1] == ("step_down", (0, 1, 2))  # an ensemble of three
    assert train_env("mixed") is TRAIN_ENV["mixed"] and train_env("slope") == GaitEnvConfig()


def test_the_policy_reloads_to_the_agents_greedy_actions(run: tuple[Path, object]) -> None:
    out, (agent, _) = run  # type: ignore[misc]
    policy = GaitPolicy.load(out)
    env = HexapodGaitEnv("trench")
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        np.testing.assert_array_equal(policy.act(obs, info), agent.predict(obs, info))
    assert env.grids is not None and env.state is not None
    plan = policy.plan(env.grids, env.state.feet, env.state.body)
    assert plan is not None  # (an untrained policy may well choose to stand: phase 000000)


def test_convergence_rule() -> None:
    assert converged_at([-1.0] * 30 + [2.0] * 60, [True] * 90) == 36  # 7 of 20 good: mean > 0
    assert converged_at([2.0] * 50, [True] * 50) == 19  # from the first full window
    assert converged_at([2.0] * 50 + [-5.0] * 30, [True] * 80) is None  # not good at the end
    assert converged_at([2.0] * 60, [False] * 60) is None  # positive reward but falls
    assert converged_at([1.0] * 5, [True] * 5) is None  # too short to tell


def test_bad_requests(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match="unknown terrain kind"):
        train_policy("moon", steps=10)
    with pytest.raises(InvalidInputError, match="steps must be >= 1"):
        train_policy("flat", steps=0)
    with pytest.raises(SystemExit):
        main([])  # neither --terrain nor --all


@pytest.mark.slow
def test_make_policies_repeats_the_shipped_flat_policy(tmp_path: Path) -> None:
    """``make policies``'s flat run, pinned (hexplan.pinned) as the Makefile runs it, gives
    the shipped ``training.csv`` and ``weights.pt`` byte for byte (the versions in
    constraints.txt; any x86-64 machine with AVX2). About 4 minutes."""
    import subprocess
    import sys

    from hexplan.rl.policy import policy_path

    train = [sys.executable, "-m", "hexplan.rl.train", "--terrain", "flat", "--out", str(tmp_path)]
    subprocess.run(
        [sys.executable, "-m", "hexplan.pinned", *train],
        check=True,
        capture_output=True,
    )
    shipped = policy_path("flat")
    fresh = list(csv.DictReader(open(tmp_path / "flat" / "training.csv")))
    for k, (a, b) in enumerate(
        zip(fresh, csv.DictReader(open(shipped / "training.csv")), strict=True)
    ):
        assert a == b, f"episode {k} differs from the shipped training.csv"
    assert (tmp_path / "flat" / "weights.pt").read_bytes() == (shipped / "weights.pt").read_bytes()


def test_an_unpinned_training_run_says_so(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import hexplan.rl.train as train
    from hexplan.pinned import PINNED_ENVIRONMENT

    def stop(*_: object, **__: object) -> None:
        raise KeyboardInterrupt  # no training wanted, only the note before it

    monkeypatch.setattr(train, "train_policy", stop)
    monkeypatch.delenv("MKL_CBWR", raising=False)
    with pytest.raises(KeyboardInterrupt):
        main(["--terrain", "flat", "--out", "unused"])
    assert "MKL_CBWR" in capsys.readouterr().err
    for k, v in PINNED_ENVIRONMENT.items():
        monkeypatch.setenv(k, v)
    with pytest.raises(KeyboardInterrupt):
        main(["--terrain", "flat", "--out", "unused"])
    assert "not pinned" not in capsys.readouterr().err
