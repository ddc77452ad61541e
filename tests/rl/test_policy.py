"""The shipped policies: one per terrain kind, loadable, acting within the mask, planning."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexplan.errors import InvalidInputError
from hexplan.model import Hexapod
from hexplan.phase.phases import PHASES
from hexplan.rl import HexapodGaitEnv, load_policy, shipped_policies
from hexplan.rl.policy import GaitPolicy
from hexplan.sim import QuasiStaticConfig, QuasiStaticSimulator
from hexplan.sim.quasistatic import FALL_MARGIN
from hexplan.sim.scenarios import SCENARIO_KINDS, sample_scenario


def test_every_kind_has_a_small_shipped_policy() -> None:
    assert shipped_policies() == list(SCENARIO_KINDS)
    from hexplan.rl.policy import policy_path

    files = [f for k in SCENARIO_KINDS for f in policy_path(k).rglob("*") if f.is_file()]
    assert sum(f.stat().st_size for f in files) < 5_000_000  # a few MB in all


@pytest.mark.parametrize("kind", SCENARIO_KINDS)
def test_each_shipped_policy_holds_its_kinds_training_seeds(kind: str) -> None:
    """An ensemble of one network per seed where TRAIN_SEEDS gives several (the ones
    ``make policies`` trains), one network of seed 0 elsewhere."""
    from hexplan.rl.networks import GaitQEnsemble, GaitQNetwork
    from hexplan.rl.train import train_seeds

    policy = load_policy(kind)
    seeds = train_seeds(kind)
    if len(seeds) == 1:
        assert isinstance(policy.network, GaitQNetwork) and policy.meta["seed"] == seeds[0]
    else:
        assert isinstance(policy.network, GaitQEnsemble)
        assert len(policy.network.networks) == len(seeds)
        assert policy.meta["seeds"] == list(seeds)
        assert [m["kind"] for m in policy.meta["members"]] == [kind] * len(seeds)


@pytest.mark.parametrize("kind", SCENARIO_KINDS)
def test_shipped_policy_acts_within_the_mask(kind: str) -> None:
    policy = load_policy(kind)
    assert policy.kind == kind and policy.meta["config"]["network"] == "gait"
    env = HexapodGaitEnv(kind)
    obs, info = env.reset(seed=123)
    for _ in range(5):
        a = policy.act(obs, info)
        m = info["action_mask"]
        assert m[a[0]] and all(m[40 + 100 * leg + a[1 + leg]] for leg in range(6))
        obs, _, term, trunc, info = env.step(a)
        if term or trunc:
            break


def _cells(a: np.ndarray) -> dict[int, int]:
    """The swing legs' cells of an environment action."""
    return {leg: int(a[1 + leg]) for leg in PHASES[int(a[0])].swing_legs}


def test_act_does_not_repeat_a_refused_step() -> None:
    policy = load_policy("flat")
    env = HexapodGaitEnv("flat")
    obs, info = env.reset(seed=3)
    first = policy.act(obs, info)
    assert _cells(first)  # a step that swings legs
    refused = {**info, "outcome": "out_of_reach"}  # the observation as it was: a refusal
    banned: set[tuple[int, int]] = set(_cells(first).items())
    for _ in range(3):  # each refusal in the same observation leaves out more cells
        a = policy.act(obs, refused)
        m = info["action_mask"]
        assert m[a[0]] and all(m[40 + 100 * leg + a[1 + leg]] for leg in range(6))
        assert not banned & set(_cells(a).items())
        banned |= set(_cells(a).items())
    # forgotten at any other step, and at a refusal in another observation
    assert np.array_equal(policy.act(obs, {**info, "outcome": "ok"}), first)
    policy.act(obs, refused)
    assert np.array_equal(
        policy.act(obs + 1e-3, refused), load_policy("flat").act(obs + 1e-3, info)
    )


def test_act_forgets_refusals_that_would_leave_no_phase() -> None:
    policy = load_policy("flat")
    env = HexapodGaitEnv("flat")
    obs, info = env.reset(seed=3)
    a = policy.act(obs, info)
    only = np.zeros_like(info["action_mask"])  # one phase, one cell per leg: no alternative
    only[a[0]] = True
    for leg in range(6):
        only[40 + 100 * leg + a[1 + leg]] = True
    narrow = {**info, "action_mask": only}
    assert np.array_equal(policy.act(obs, narrow), a)
    assert np.array_equal(policy.act(obs, {**narrow, "outcome": "out_of_reach"}), a)
    with pytest.raises(InvalidInputError, match="allows no phase"):
        policy.act(obs, {**info, "action_mask": np.zeros_like(only)})


def test_a_policy_that_repeated_a_refused_step_now_walks_on() -> None:
    """Flat ground from seed 3,000,002: taking its greedy step again after each refusal, the
    flat policy was refused 21 times and ran out of steps; it now crosses."""
    policy = load_policy("flat")
    env = HexapodGaitEnv("flat")
    sc = sample_scenario("flat", 3_000_002)
    obs, info = env.reset(seed=sc.seed, options={"scenario": sc})
    refusals, done = 0, False
    while not done:
        obs, _, term, trunc, info = env.step(policy.act(obs, info))
        refusals += info["outcome"] == "out_of_reach"
        done = term or trunc
    assert info["success"] and refusals >= 1


def test_the_trench_policy_walks_trenches_with_the_simulators_check() -> None:
    """Eight trenches the policy never saw: most crossed, the margin above zero on every one
    crossed (the evaluation in docs/policy_evaluation.md has the rate over 50)."""
    robot = Hexapod()
    policy = load_policy("trench")
    crossed = 0
    for k in range(8):
        sc = sample_scenario("trench", 2_000_000 + k)
        sim = QuasiStaticSimulator(
            robot, sc.terrain, QuasiStaticConfig(target_x=sc.target_x, required_margin=FALL_MARGIN)
        )
        policy.reset(target_x=sc.target_x)
        walk = sim.walk(policy, sim.reset(0.0), np.random.default_rng(0), max_steps=80)
        if walk.success:
            crossed += 1
            assert walk.min_margin > 0.0
    assert crossed >= 6


def test_missing_and_bad_policies(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match="unknown terrain kind 'sand'"):
        load_policy("sand")
    with pytest.raises(InvalidInputError, match="not a gait policy checkpoint"):
        GaitPolicy.load(tmp_path)
    (tmp_path / "weights.pt").write_bytes(b"")
    (tmp_path / "config.json").write_text('{"config": {"network": "mlp"}}')
    with pytest.raises(InvalidInputError, match="not a gait policy"):
        GaitPolicy.load(tmp_path)
    ens = tmp_path / "ensemble"
    ens.mkdir()
    for text, match in (
        ("{", "not valid JSON"),
        ('{"members": []}', "non-empty list of member directories"),
        ('["seed0"]', "non-empty list of member directories"),
        ('{"members": ["seed0"]}', "not a gait policy checkpoint"),  # no such member
    ):
        (ens / "ensemble.json").write_text(text)
        with pytest.raises(InvalidInputError, match=match):
            GaitPolicy.load(ens)


def test_the_policy_computes_the_same_on_any_torch_thread_count() -> None:
    """Its network runs on one torch thread whatever the process has set (training and
    validation ran on one): the Q-values, and so the greedy actions, do not depend on it."""
    import torch

    pol = load_policy("slope")
    env = HexapodGaitEnv("slope", seed=3)
    obs, _ = env.reset(seed=3)
    before = torch.get_num_threads()
    try:
        out = []
        for threads in (2, 1):
            torch.set_num_threads(threads)
            out.append(pol.q_values(obs))
            assert torch.get_num_threads() == threads  # left as the caller set it
    finally:
        torch.set_num_threads(before)
    for a, b in zip(*out, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("kind", ["slope", "step_up"])  # one network, an ensemble of three
def test_the_traced_scores_are_the_networks_to_the_bit(kind: str) -> None:
    """The greedy choice runs on a trace of the network and the joint scores: on every
    observation of two greedy walks its scores and cells are the eager module's, bit for
    bit (the same kernels, the convolutions on ATen's path), and the trace is the one kept."""
    import torch

    from hexplan.rl.dqn import _JointScores
    from hexplan.rl.networks import aten_convolutions

    pol = load_policy(kind)
    eager = _JointScores(pol.network, pol._sizes, pol._table)
    env = HexapodGaitEnv(kind, seed=5)
    seen = 0
    for seed in (5, 6):
        obs, info = env.reset(seed=seed)
        for _ in range(15):
            x = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(1, -1))
            m = torch.as_tensor(info["action_mask"])[None]
            with torch.inference_mode():
                with aten_convolutions():
                    want = eager(x, m)
                got = pol._scores(pol.network, x, m)
            assert pol._scores.traced
            for a, b in zip(want, got, strict=True):
                assert torch.equal(a, b)
            seen += 1
            obs, _, term, trunc, info = env.step(pol.act(obs, info))
            if term or trunc:
                break
    assert seen >= 20


def test_the_trace_follows_the_networks_weights_and_falls_back_without_torchscript(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Weights loaded into the network after the trace are the trace's too; a new network
    object is traced again; where ``torch.jit.trace`` fails, the module runs from Python
    with the same choices."""
    import torch

    env = HexapodGaitEnv("slope", seed=7)
    obs, info = env.reset(seed=7)
    mask = info["action_mask"]
    pol, other = load_policy("slope"), load_policy("flat")
    want_slope, want_other = pol._ranked(obs, mask), other._ranked(obs, mask)
    assert want_slope != want_other  # two networks that choose differently here
    pol.network.load_state_dict(other.network.state_dict())
    assert pol._ranked(obs, mask) == want_other
    pol.network = load_policy("slope").network
    assert pol._ranked(obs, mask) == want_slope

    def no_trace(*args: object, **kwargs: object) -> None:
        raise RuntimeError("TorchScript is not available")

    warm = load_policy("slope").warm()  # traced before its first choice
    assert warm._scores.traced and warm._ranked(obs, mask) == want_slope
    monkeypatch.setattr(torch.jit, "trace", no_trace)
    fresh = load_policy("slope")
    assert fresh._ranked(obs, mask) == want_slope
    assert not fresh._scores.traced


def test_the_riser_rule_keeps_the_step_up_policys_feet_off_risers_bases() -> None:
    """Three step ups the step-up policy alone collided on with the plain mask (a lower leg
    against the riser): with the riser rule of the evaluation's environment it crosses
    them, and no foot it sets down stands at a riser's base."""
    from hexplan.rl.env import GaitEnvConfig, action_to_gait, riser_cells
    from hexplan.rl.evaluate import EVAL_ENV

    policy = load_policy("step_up")
    for seed in (1_000_001, 1_000_012, 1_000_016):
        sc = sample_scenario("step_up", seed)
        ends = []
        for config in (GaitEnvConfig(), EVAL_ENV):
            env = HexapodGaitEnv(sc, config=config)
            obs, info = env.reset(seed=seed)
            done = False
            while not done:
                assert env.grids is not None and env.state is not None and env.sim is not None
                blocked = riser_cells(
                    env.sim.terrain.batch(), 0, env.grids.M[None], env.grids.valid[None]
                )[0]  # fmt: skip
                action = policy.act(obs, info)
                if config is EVAL_ENV:
                    for leg, cell in enumerate(action_to_gait(action).cells):
                        kept = env.grids.valid[leg] & ~blocked[leg]
                        assert cell is None or not blocked[leg][cell] or not kept.any()
                obs, _, term, trunc, info = env.step(action)
                done = term or trunc
            ends.append((info["success"], info["outcome"]))
        assert ends[0] == (False, "collided") and ends[1][0], (seed, ends)


def test_plan_on_a_known_terrain_leaves_out_its_risers_bases() -> None:
    robot = Hexapod()
    policy = load_policy("step_up")
    sc = sample_scenario("step_up", 1_000_001)
    sim = QuasiStaticSimulator(
        robot, sc.terrain, QuasiStaticConfig(target_x=sc.target_x, required_margin=FALL_MARGIN)
    )
    policy.reset(target_x=sc.target_x, terrain=sc.terrain)
    assert policy.terrain is sc.terrain
    walk = sim.walk(policy, sim.reset(0.0), np.random.default_rng(0), max_steps=80)
    assert walk.success and walk.min_margin > 0.0
    # every swing foot of the walk landed off the riser's base (the grids' own candidates)
    for res in walk.results:
        feet = res.state.feet
        at = sc.terrain.riser_bases(feet[:, 0], feet[:, 1])
        assert not at.any()
    policy.reset(target_x=sc.target_x)
    assert policy.terrain is None


@settings(max_examples=25, deadline=None)
@given(
    x=st.floats(0.0, 1.0),
    y=st.floats(-0.3, 0.3),
    yaw=st.floats(-math.pi, math.pi),
    lane=st.floats(0.001, 0.1),
)
def test_the_lane_leaves_out_the_cells_across_the_heading(
    x: float, y: float, yaw: float, lane: float
) -> None:
    """A cell is off the lane when its candidate lies more than ``lane`` across the grids'
    heading from its grid's centre (each cell's own rotation into the heading); with the
    lane, the slope policy's swing feet stay in it (or its leg had no cell there)."""
    from hexplan.model import BodyPose
    from hexplan.rl.policy import _off_lane
    from hexplan.terrain import Terrain
    from hexplan.terrain.foothold import FootholdGridBuilder

    robot = Hexapod()
    terrain = Terrain.slope(math.radians(20), start=0.3)
    body = BodyPose(position=np.array([x, y, 0.1 + 0.3 * x]), rpy=np.array([0.0, -0.3, yaw]))
    grids = FootholdGridBuilder(robot).from_terrain(terrain, body, np.random.default_rng(0))
    off = _off_lane(grids, lane)
    n = grids.cells
    for leg in range(6):
        c = grids.centers[leg]
        for i in range(n):
            for j in range(n):
                d = grids.M[leg, :2, i, j] - c[:2]
                across = -math.sin(grids.yaw) * d[0] + math.cos(grids.yaw) * d[1]
                want = bool(grids.valid[leg, i, j]) and abs(across) > lane
                assert off[leg, i, j] == want or abs(abs(across) - lane) < 1e-12
    policy = load_policy("slope")
    policy.lane = lane
    s0 = QuasiStaticSimulator(robot, terrain).reset(0.0)
    feet = robot.foot_positions(s0.q, body)
    action = policy.plan(grids, feet, body)
    if action is not None:
        for leg, cell in enumerate(action.cells):
            kept = grids.valid[leg] & ~off[leg]
            assert cell is None or not off[leg][cell] or not kept.any()
