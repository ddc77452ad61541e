"""How far the network's compiled pass lies from torch (hexplan.rl.inference), against its margin.

    .venv/bin/python -m hexplan.pinned .venv/bin/python benchmarks/compiled_pass.py [SEEDS] [RANDOM]

For each shipped policy, the observations of greedy walks in its environment (SEEDS episodes,
default 20, seeds 1000 on, 40 steps at most) and, for three of them, RANDOM random
observations (default 600, drawn as the tests draw them): the largest difference between the
compiled pass and torch of a joint score, and of the differences the ranking compares (each
leg's six best cells against each other, and the ten best phases each against the next).
The margin (1e-4) is the least of those differences for the compiled ranking to stand.
"""

from __future__ import annotations

import sys

import numpy as np
import torch

from hexplan._jit import kernel
from hexplan.rl import HexapodGaitEnv, load_policy
from hexplan.rl.inference import MARGIN, _images, _member
from hexplan.rl.policy import GaitPolicy, one_torch_thread


@kernel
def _branches(obs, members, L, n, hidden, width, phases, out0, cells):  # type: ignore[no-untyped-def]
    """The compiled pass's branch values (the members' mean): phases (phases,), cells (L, n²)."""
    nn = n * n
    cols = np.empty((81, L * nn), dtype=np.float32)
    _images(obs, L, n, cols)
    tau = obs[L * 4 * nn :].copy()
    one = np.empty((L, nn), dtype=np.float32)
    out0[:] = 0.0
    cells[:] = 0.0
    for w in members:
        _member(cols, tau, w, L, n, hidden, width, phases, out0, one)
        cells += one
    M = len(members)
    out0 /= np.float32(M)
    cells /= np.float32(M)


def worst(
    pol: GaitPolicy, states: list[tuple[np.ndarray, np.ndarray]]
) -> tuple[float, float, float]:
    """The largest differences from torch: of compared cells, of consecutive phases, of a
    joint score."""
    p = pol._compiled._for(pol.network)
    assert p is not None
    phases = pol._swing.shape[0]
    cell = phase = score = 0.0
    for obs, mask in states:
        x = np.asarray(obs, np.float32).ravel()
        m = np.asarray(mask, bool).ravel()
        out0 = np.empty(phases, np.float32)
        cells = np.empty((p.legs, p.cells**2), np.float32)
        _branches(x, p.members, p.legs, p.cells, p.hidden, p.width, phases, out0, cells)
        q = pol.q_values(x)  # torch's branches
        nn = p.cells**2
        for leg in range(p.legs):
            idx = np.flatnonzero(m[phases + leg * nn : phases + (leg + 1) * nn])
            if len(idx) < 2:
                continue
            top = idx[np.argsort(-q[1 + leg][idx], kind="stable")[:6]]
            c, t = cells[leg, top].astype(float), q[1 + leg][top]
            cell = max(cell, float(np.abs((c[:, None] - c) - (t[:, None] - t)).max()))
        got = pol._compiled.scores(pol.network, x, m)[0]
        with torch.inference_mode(), one_torch_thread():
            want = pol._scores(pol.network, torch.as_tensor(x[None]), torch.as_tensor(m)[None])[0]
        want = want[0].numpy().astype(float)
        fin = np.isfinite(want)
        if fin.sum() >= 2:
            order = np.flatnonzero(fin)[np.argsort(-want[fin], kind="stable")][:10]
            phase = max(phase, float(np.abs(np.diff(got[order]) - np.diff(want[order])).max()))
            score = max(score, float(np.abs(got[fin] - want[fin]).max()))
    return cell, phase, score


def greedy(kind: str, seeds: int) -> tuple[GaitPolicy, list[tuple[np.ndarray, np.ndarray]]]:
    pol = load_policy(kind)
    env = HexapodGaitEnv(kind, seed=1000)
    states = []
    for s in range(1000, 1000 + seeds):
        obs, info = env.reset(seed=s)
        for _ in range(40):
            states.append((np.asarray(obs, np.float32).copy(), info["action_mask"].copy()))
            obs, _, term, trunc, info = env.step(pol.act(obs, info))
            if term or trunc:
                break
    return pol, states


def random_states(pol: GaitPolicy, n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    L = pol.layout
    out = []
    for _ in range(n):
        obs = np.clip(rng.standard_normal(L.size) * 0.2, -10, 10).astype(np.float32)
        obs[L.grid_size : L.grid_size + L.valid_size] = rng.random(L.valid_size) > 0.2
        out.append((obs, rng.random(sum(L.branches)) > 0.3))
    return out


def main() -> None:
    seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    n_random = int(sys.argv[2]) if len(sys.argv) > 2 else 600
    print(f"margin {MARGIN:.0e}; the largest differences from torch:")
    print(
        f"{'states':<28} {'n':>5} {'cells compared':>15} {'phases compared':>16} {'a joint score':>14}"
    )
    rows = [(f"greedy walks, {kind}", *greedy(kind, seeds)) for kind in
            ("slope", "trench", "step_up", "step_down", "mixed", "flat")]  # fmt: skip
    for kind in ("slope", "step_up", "trench"):
        pol = load_policy(kind)
        rows.append((f"random, {kind}", pol, random_states(pol, n_random, 7)))
    top = np.zeros(3)
    for name, pol, states in rows:
        w = worst(pol, states)
        top = np.maximum(top, w)
        print(f"{name:<28} {len(states):>5} {w[0]:>15.2e} {w[1]:>16.2e} {w[2]:>14.2e}", flush=True)
    print(
        f"{'all':<28} {sum(len(s) for _, _, s in rows):>5} {top[0]:>15.2e} {top[1]:>16.2e} {top[2]:>14.2e}"
    )
    print(f"the margin over the largest compared difference: {MARGIN / max(top[0], top[1]):.0f}×")


if __name__ == "__main__":
    main()
