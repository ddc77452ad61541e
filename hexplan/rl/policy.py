"""Trained gait policies: load the shipped one for a terrain kind and use it.

``load_policy(kind)`` reads ``hexplan/rl/policies/<kind>/``: one checkpoint (weights + config
JSON, written by :func:`hexplan.rl.train.train_policy`) or an ensemble of several, trained with
different seeds (``ensemble.json`` naming the member checkpoints' subdirectories, written by
:func:`hexplan.rl.train.train_ensemble`); ``make policies`` reproduces them. A :class:`GaitPolicy`
acts on environment observations (``act(obs, info)``) and plans on foothold grids like the
classical planners (``plan(grids, feet, body, check=...)``), so the quasi-static simulator's
``walk`` and the GaitPlanner drive it the same way.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from hexplan._parallel import one_torch_thread
from hexplan.errors import InvalidInputError
from hexplan.model.geometry import BodyPose
from hexplan.phase.action import GaitAction
from hexplan.phase.phases import Phase
from hexplan.rl.dqn import TracedScores
from hexplan.rl.env import (
    N_PHASES,
    RISER_HEIGHT,
    RISER_RADIUS,
    ObservationLayout,
    RefusalMemory,
    _grid_riser_cells,
    action_mask,
    action_to_gait,
    active_branches,
    gait_observation,
)
from hexplan.rl.inference import CompiledScores, Ranking
from hexplan.rl.networks import GaitQEnsemble, GaitQNetwork
from hexplan.sim.quasistatic import FALL_MARGIN
from hexplan.sim.scenarios import SCENARIO_KINDS
from hexplan.terrain.foothold import FootholdGrids
from hexplan.terrain.surface import Terrain

__all__ = [
    "ENSEMBLE_FILE",
    "GaitPolicy",
    "load_policy",
    "member_dirs",
    "policy_path",
    "shipped_policies",
]

#: The file that makes a policy directory an ensemble: ``{"kind": ..., "members": [subdirs]}``.
ENSEMBLE_FILE = "ensemble.json"


def policy_path(kind: str) -> Path:
    """Where the shipped policy for ``kind`` lives."""
    if kind not in SCENARIO_KINDS:
        raise InvalidInputError(f"unknown terrain kind {kind!r}; expected one of {SCENARIO_KINDS}")
    return Path(str(resources.files("hexplan.rl") / "policies" / kind))


def _is_policy(path: Path) -> bool:
    return (path / "weights.pt").is_file() or (path / ENSEMBLE_FILE).is_file()


def shipped_policies() -> list[str]:
    """The terrain kinds that have a shipped policy."""
    return [k for k in SCENARIO_KINDS if _is_policy(policy_path(k))]


def member_dirs(path: str | Path) -> list[Path]:
    """The checkpoint directories of the policy in ``path``: an ensemble's members, as its
    ``ensemble.json`` names them, else ``path`` itself."""
    p = Path(path)
    spec_file = p / ENSEMBLE_FILE
    if not spec_file.is_file():
        return [p]
    try:
        spec = json.loads(spec_file.read_text())
    except json.JSONDecodeError as exc:
        raise InvalidInputError(f"{str(spec_file)!r} is not valid JSON: {exc}") from exc
    names = spec.get("members") if isinstance(spec, dict) else None
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise InvalidInputError(
            f'{str(spec_file)!r} must hold a non-empty list of member directories under "members"'
        )
    return [p / n for n in names]


def _load_network(p: Path) -> tuple[GaitQNetwork, dict[str, Any]]:
    """One gait-network checkpoint directory: the network and its metadata."""
    if not (p / "weights.pt").is_file() or not (p / "config.json").is_file():
        raise InvalidInputError(
            f"{str(p)!r} is not a gait policy checkpoint (weights.pt + config.json, "
            f"or {ENSEMBLE_FILE} naming member checkpoints)"
        )
    meta: dict[str, Any] = json.loads((p / "config.json").read_text())
    cfg = meta.get("config", {})
    if cfg.get("network") != "gait":
        raise InvalidInputError(
            f"{str(p)!r} holds a {cfg.get('network')!r} network, not a gait policy"
        )
    lay = ObservationLayout()
    net = GaitQNetwork(lay.legs, lay.cells, lay.tau_size, N_PHASES, int(cfg["width"]))
    net.load_state_dict(torch.load(p / "weights.pt", weights_only=True))
    return net, meta


class GaitPolicy:
    """A greedy gait policy over a :class:`~hexplan.rl.networks.GaitQNetwork`.

    Args:
        network: The trained network, or an ensemble of several (their mean Q-values).
        kind: The terrain kind it was trained on.
        meta: The checkpoint's metadata (config, steps, seed; an ensemble's: ``kind``, its
            first member's ``config``, ``members``, each member's own, and ``seeds``).
    """

    def __init__(
        self,
        network: GaitQNetwork | GaitQEnsemble,
        kind: str = "",
        meta: dict[str, Any] | None = None,
    ):
        self.network = network.eval()
        self.kind = kind
        self.meta = dict(meta or {})
        self.layout = ObservationLayout()
        self._sizes = [int(b) for b in self.layout.branches]
        probe = np.zeros((N_PHASES, 7), dtype=np.int64)
        probe[:, 0] = np.arange(N_PHASES)
        self._table = torch.as_tensor(active_branches(probe))
        self.target_x: float | None = None
        self.last_phase: Phase | None = None
        self.required_margin = FALL_MARGIN  # as the training environment's mask [m]
        #: The ground :meth:`plan` plans on, if known: its cells at a riser's base are left
        #: out of the mask (``riser_radius`` [m], as :class:`~hexplan.rl.env.GaitEnvConfig`;
        #: 0 turns it off). :meth:`act` takes the mask from the environment instead.
        self.terrain: Terrain | None = None
        self.riser_radius = RISER_RADIUS
        self.riser_height = RISER_HEIGHT
        #: On that ground, the cells whose candidate stands at an edge are left out too:
        #: where the ground within ``edge_radius`` [m] departs from a plane by more than
        #: ``edge_tolerance`` [m] (:meth:`TerrainBatch.edge_cells
        #: <hexplan.terrain.batch.TerrainBatch.edge_cells>`; inf, the default, turns it off:
        #: the training environment's mask has no such rule).
        self.edge_radius = 0.03
        self.edge_tolerance = math.inf
        #: A swing foot's cells whose candidate lies more than ``lane`` [m] across the
        #: heading from its grid's centre are left out too (inf, the default, turns it
        #: off): the planner's steering back to its path (:attr:`GaitPlannerConfig.steer_lane
        #: <hexplan.planner.GaitPlannerConfig.steer_lane>`) moves the grids and keeps the
        #: policy's feet near their centres, where the policy's own choice across the heading
        #: (which its reward does not weigh) would walk it off the path.
        self.lane = math.inf
        self._refusals = RefusalMemory(self.layout)  # act()'s memory of refused steps
        self._scores = TracedScores(self._sizes, self._table)  # the greedy choice's
        self._swing = self._table[:, 1:].numpy()
        self._compiled = CompiledScores(self._swing)  # and its compiled pass

    @classmethod
    def load(cls, path: str | Path, kind: str = "") -> GaitPolicy:
        """A policy from a checkpoint directory (``weights.pt`` + ``config.json``), or an
        ensemble's (``ensemble.json`` naming its members' subdirectories)."""
        p = Path(path)
        if not (p / ENSEMBLE_FILE).is_file():
            net, meta = _load_network(p)
            return cls(net, kind or str(meta.get("kind", "")), meta)
        loaded = [_load_network(d) for d in member_dirs(p)]
        meta = {  # each run's own figures stay in its member's metadata
            "kind": loaded[0][1].get("kind", ""),
            "config": loaded[0][1].get("config", {}),
            "members": [m for _, m in loaded],
            "seeds": [m.get("seed") for _, m in loaded],
        }
        return cls(GaitQEnsemble([n for n, _ in loaded]), kind or str(meta["kind"]), meta)

    # ------------------------------------------------------------------ acting
    def q_values(self, obs: Any) -> list[NDArray[np.float64]]:
        """Each branch's Q-values for one observation (phase first, then each leg's cells).

        The network runs on one torch thread, as in training and validation: its round-off
        would otherwise depend on the process's thread count (the Q-values differed on each of
        200 observations, 1 thread against 2), and with it a near tie between two actions."""
        with torch.inference_mode(), one_torch_thread():
            x = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(1, -1))
            return [q[0].numpy().astype(np.float64) for q in self.network(x)]

    def _ranking(self, obs: Any, mask: NDArray[np.bool_]) -> Ranking:
        """The network's ranking of the allowed phases (by the joint Q of each with its
        best cells) and each leg's best allowed cell.

        It is read from the network's compiled pass (:class:`~hexplan.rl.inference.
        CompiledScores`, 0.1-0.25 ms) as far as that ranking is clear, and beyond (a near
        tie) from torch, through a trace of the network (:class:`~hexplan.rl.dqn.
        TracedScores`: the same bits as the network called from Python, in about half the
        time) on one torch thread, as :meth:`q_values`: either way the network's own."""
        x = np.asarray(obs, dtype=np.float32).reshape(-1)
        allowed = np.asarray(mask, dtype=bool).reshape(-1)

        def exact() -> tuple[list[int], list[int]]:
            return self._ranked_by_torch(x, allowed)

        ranking = self._compiled.rank(self.network, x, allowed, exact)
        if ranking is None:  # weights the compiled pass cannot read: torch's ranking
            phases, cells = exact()
            return Ranking(
                phases, cells, len(phases), np.ones(len(cells), bool), self._swing, exact
            )
        return ranking

    def _ranked(self, obs: Any, mask: NDArray[np.bool_]) -> tuple[list[int], list[int]]:
        """The whole of :meth:`_ranking`: the allowed phases best first, each leg's best
        allowed cell."""
        return self._ranking(obs, mask).full()

    def _ranked_by_torch(
        self, obs: NDArray[np.float32], mask: NDArray[np.bool_]
    ) -> tuple[list[int], list[int]]:
        """:meth:`_ranked` from the traced network's scores."""
        whole = torch.as_tensor(mask)[None]
        with torch.inference_mode(), one_torch_thread():
            x = torch.as_tensor(obs.reshape(1, -1))
            scores, best = self._scores(self.network, x, whole)
        sc = scores[0].numpy()
        order = np.argsort(-sc, kind="stable")
        phases: list[int] = order[np.isfinite(sc[order])].tolist()
        cells: list[int] = best[0].tolist()
        return phases, cells

    def warm(self) -> GaitPolicy:
        """Trace the network now (some 30-80 ms) and load the compiled pass, rather than at
        the first choice; the :class:`~hexplan.planner.GaitPlanner` does so as it loads a
        policy. Returns self."""
        obs = np.zeros(self.layout.size, dtype=np.float32)
        mask = np.ones(sum(self._sizes), dtype=bool)
        self._ranked_by_torch(obs, mask)
        if self._compiled.usable(self.network):
            self._compiled.scores(self.network, obs, mask)
        return self

    def act(self, obs: Any, info: dict[str, Any]) -> NDArray[np.int64]:
        """The greedy environment action, honouring ``info["action_mask"]``.

        A step the environment refused is not repeated (:class:`~hexplan.rl.env.RefusalMemory`:
        after an out-of-reach refusal the cells that step gave its swing legs are left out
        while the observation stays the same). Without this a greedy policy takes the refused
        step again at every step until the episode's budget runs out. The memory is the policy
        object's: give each environment a policy of its own.
        """
        x = np.asarray(obs, dtype=np.float32)
        ranking = self._ranking(x, self._refusals.mask(x, info))
        if not len(ranking):
            raise InvalidInputError('info["action_mask"] allows no phase')
        action = np.array(ranking.action(0, every_leg=True), dtype=np.int64)
        self._refusals.chose(x, action)
        return action

    def reset(self, target_x: float | None = None, terrain: Terrain | None = None) -> None:
        """Start a walk toward ``target_x`` [m] (ahead along x), on ``terrain`` if known
        (:attr:`terrain`)."""
        self.target_x = target_x
        self.terrain = terrain
        self.last_phase = None

    def plan(
        self,
        grids: FootholdGrids,
        feet: Any,
        body: BodyPose,
        *,
        check: Callable[[GaitAction], bool] | None = None,
    ) -> GaitAction | None:
        """The policy's action on these grids. With ``check`` (e.g. the simulator's dry-run
        step), the phases are tried best first with their greedy cells and the first that
        passes is taken; None when none passes."""
        f = np.asarray(feet, dtype=float)
        tx = self.target_x if self.target_x is not None else float(body.position[0]) + 1.0
        target = np.array([tx, body.position[1], body.position[2]])
        obs = np.clip(gait_observation(grids, body, f, self.last_phase, target), -10.0, 10.0)
        blocked = None
        if self.terrain is not None:
            blocked = _grid_riser_cells(self.terrain, grids, self.riser_radius, self.riser_height)
            if math.isfinite(self.edge_tolerance):
                edges = self.terrain.batch().edge_cells(
                    0, grids.M[None], grids.valid[None], self.edge_radius, self.edge_tolerance
                )[0]
                blocked = edges if blocked is None else blocked | edges
        if math.isfinite(self.lane):
            out = _off_lane(grids, self.lane)
            blocked = out if blocked is None else blocked | out
        mask = action_mask(grids, f, body, self.required_margin, blocked)
        ranking = self._ranking(obs, mask)
        for i in range(len(ranking) if check is not None else min(len(ranking), 1)):
            action = action_to_gait(ranking.action(i))
            if check is None or check(action):
                self.last_phase = action.phase
                return action
        return None


def _off_lane(grids: FootholdGrids, lane: float) -> NDArray[np.bool_]:
    """(6, n, n) the cells whose candidate lies more than ``lane`` [m] across the grids'
    heading from its leg's grid centre (cells without a candidate: False)."""
    cy, sy = math.cos(grids.yaw), math.sin(grids.yaw)
    dx = grids.M[:, 0] - grids.centers[:, 0, None, None]
    dy = grids.M[:, 1] - grids.centers[:, 1, None, None]
    out: NDArray[np.bool_] = grids.valid & (np.abs(cy * dy - sy * dx) > lane)
    return out


def load_policy(kind: str) -> GaitPolicy:
    """The shipped policy for a terrain kind (``"flat" "slope" "trench" "step_up"
    "step_down" "mixed"``)."""
    p = policy_path(kind)
    if not _is_policy(p):
        raise InvalidInputError(
            f"no shipped policy for {kind!r} (looked in {p}); train one with "
            f"`hexplan train --terrain {kind}` or `make policies`"
        )
    return GaitPolicy.load(p, kind)
