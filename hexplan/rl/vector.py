"""HexapodGaitVectorEnv: N copies of :class:`~hexplan.rl.env.HexapodGaitEnv` stepped together.

Every sub-environment walks its own randomized terrain of one kind; one ``step`` is one gait
step of all N robots on the batched quasi-static simulator
(:class:`~hexplan.sim.batch.BatchQuasiStaticSimulator`), with the foothold grids, action masks
and observations computed for all N in numpy. Observation, action, reward and endings are the
single environment's (its module docstring); a sub-environment whose episode ends is reset in
the same step (gymnasium's ``SAME_STEP`` autoreset): the returned observation is the new
episode's first, and ``infos["final_obs"]`` holds the last one of the episode that ended
(``infos["_final_obs"]`` marks which, gymnasium's convention).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from numpy.typing import NDArray

from hexplan.errors import InvalidInputError
from hexplan.model.hexapod import Hexapod
from hexplan.rl.env import (
    _SWING,
    GRID_CELLS,
    GaitEnvConfig,
    ObservationLayout,
    action_masks,
    gait_observations,
    riser_cells,
)
from hexplan.sim.batch import OUTCOMES, BatchQuasiStaticSimulator, BatchState
from hexplan.sim.quasistatic import Outcome
from hexplan.sim.scenarios import SCENARIO_KINDS, Scenario, sample_scenario
from hexplan.terrain.foothold import FootholdGridBuilder

__all__ = ["HexapodGaitVectorEnv"]

_OK, _REACHED = OUTCOMES.index(Outcome.OK), OUTCOMES.index(Outcome.REACHED)
_FELL = OUTCOMES.index(Outcome.FELL)
_REACH = OUTCOMES.index(Outcome.OUT_OF_REACH)
_COLLIDED = OUTCOMES.index(Outcome.COLLIDED)


class HexapodGaitVectorEnv(gym.vector.VectorEnv[Any, Any, Any]):
    """N gait environments of one terrain kind, stepped as one batch.

    Args:
        num_envs: N.
        terrain: The terrain kind (``"flat" "slope" "trench" "step_up" "step_down" "mixed"``).
        seed: Seeds the terrains and the foothold sampling.
        config: As :class:`~hexplan.rl.env.HexapodGaitEnv`.
        robot: The robot (default geometry).
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP}  # noqa: RUF012

    def __init__(
        self,
        num_envs: int = 64,
        terrain: str = "slope",
        seed: int | None = None,
        config: GaitEnvConfig | None = None,
        robot: Hexapod | None = None,
    ) -> None:
        if terrain not in SCENARIO_KINDS:
            raise InvalidInputError(
                f"unknown terrain kind {terrain!r}; expected one of {SCENARIO_KINDS}"
            )
        if num_envs < 1:
            raise InvalidInputError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = int(num_envs)
        self.kind = terrain
        self.config = config or GaitEnvConfig()
        self.robot = robot or Hexapod()
        self.layout = ObservationLayout()
        self.grid_builder = FootholdGridBuilder(self.robot, height=self.config.sim.body_height)
        self.single_observation_space = gym.spaces.Box(
            -10.0, 10.0, shape=(self.layout.size,), dtype=np.float32
        )
        self.single_action_space = gym.spaces.MultiDiscrete(np.array(self.layout.branches))
        self.observation_space = gym.vector.utils.batch_space(
            self.single_observation_space, self.num_envs
        )
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self._rng = np.random.default_rng(seed)
        self._sim: BatchQuasiStaticSimulator | None = None
        self.scenarios: list[Scenario] = []
        self.state: BatchState | None = None

    # ------------------------------------------------------------------ gymnasium
    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        if isinstance(seed, list):
            raise InvalidInputError("HexapodGaitVectorEnv takes one seed for all sub-environments")
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        N = self.num_envs
        self.scenarios = [
            sample_scenario(self.kind, self._rng, self.config.limits) for _ in range(N)
        ]
        self._sim = BatchQuasiStaticSimulator(
            self.robot, [s.terrain for s in self.scenarios], self.config.sim
        )
        self.state = self._sim.reset(0.0)
        self._target = np.array([s.target_x for s in self.scenarios])
        self._max_steps = np.array([self.config.step_budget(t) for t in self._target])
        self._steps = np.zeros(N, dtype=np.int64)
        self._last = np.zeros((N, 6), dtype=bool)
        self._min_margin = np.full(N, math.inf)
        self._grids()
        return self._observe(), self._infos()

    def step(
        self, actions: Any
    ) -> tuple[
        NDArray[np.float32],
        NDArray[np.float64],
        NDArray[np.bool_],
        NDArray[np.bool_],
        dict[str, Any],
    ]:
        if self._sim is None or self.state is None:
            raise InvalidInputError("HexapodGaitVectorEnv.step called before reset")
        N = self.num_envs
        a = np.asarray(actions, dtype=np.int64).reshape(N, 7)
        if (a[:, 0] < 0).any() or (a[:, 0] >= len(_SWING)).any():
            raise InvalidInputError(f"phase indices must be in 0..{len(_SWING) - 1}")
        n = GRID_CELLS
        if (a[:, 1:] < 0).any() or (a[:, 1:] >= n * n).any():
            raise InvalidInputError(f"cell indices must be in 0..{n * n - 1}")
        swing = _SWING[a[:, 0]]  # (N, 6)
        i, j = np.divmod(a[:, 1:], n)
        rows, legs = np.arange(N)[:, None], np.arange(6)[None]
        cand = self._M[rows, legs, :, i, j]  # (N, 6, 3)
        ok = self._valid[rows, legs, i, j]
        cand[..., 2] += self._sim.foot_radius
        footholds = np.where((ok & swing)[..., None], cand, np.nan)
        res = self._sim.step(self.state, ~swing, footholds, target_x=self._target)
        w = self.config.reward
        out = res.outcome
        good = (out == _OK) | (out == _REACHED)
        reward = np.zeros(N)
        reward[good] += w.reach_bonus * swing[good].sum(axis=1) + w.progress * res.progress[good]
        moved = good & (res.progress >= w.margin_min_progress)
        reward[moved] += (
            w.margin_bonus * np.clip(res.margin[moved], 0.0, w.margin_cap) / w.margin_cap
        )
        reward[out == _FELL] += w.fall_penalty
        reward[out == _REACH] += w.reach_penalty
        reward[out == _COLLIDED] += w.collision_penalty
        reward[~good & (out != _FELL) & (out != _REACH) & (out != _COLLIDED)] += w.motion_penalty
        reward[out == _REACHED] += w.success_bonus
        counted = good | (out == _FELL)
        self._min_margin[counted] = np.minimum(self._min_margin[counted], res.margin[counted])
        self._steps += 1
        self.state = self.state.replace_rows(good, res.state)
        self._last[good] = swing[good]
        terminated = (res.failed & (out != _REACH)) | (out == _REACHED)
        truncated = ~terminated & (self._steps >= self._max_steps)
        done = terminated | truncated
        self._grids(good)
        obs = self._observe()
        ended = {
            "outcome": np.array([o.value for o in res.outcomes()]),
            "margin": res.margin,
            "progress": res.progress,
            "success": done & (out == _REACHED) & (self._min_margin > 0.0),
            "min_margin": self._min_margin.copy(),  # the episodes' own, before any reset
            "_final_obs": done,
        }
        if done.any():
            ended["final_obs"] = obs.copy()
            self._reset_rows(done)
            obs[done] = self._observe(done)  # the new episodes' first observations
        # the masks, positions and step counts after the resets (the others' are as they were)
        infos = {**self._infos(), **ended}
        return obs, reward, terminated, truncated, infos

    # ------------------------------------------------------------------ helpers
    def _reset_rows(self, rows: NDArray[np.bool_]) -> None:
        assert self._sim is not None and self.state is not None
        for k in np.flatnonzero(rows):
            sc = sample_scenario(self.kind, self._rng, self.config.limits)
            self.scenarios[k] = sc
            self._sim.replace_terrain(int(k), sc.terrain)
            self._target[k] = sc.target_x
            self._max_steps[k] = self.config.step_budget(sc.target_x)
        idx = np.flatnonzero(rows)
        self.state = self.state.put_rows(idx, self._sim.reset(0.0, env=idx))
        self._steps[rows] = 0
        self._last[rows] = False
        self._min_margin[rows] = math.inf
        self._grids(rows)

    def _grids(self, rows: NDArray[np.bool_] | None = None) -> None:
        """Foothold grids for the robots in ``rows`` (all by default)."""
        assert self._sim is not None and self.state is not None
        s = self.state
        idx = np.arange(self.num_envs) if rows is None else np.flatnonzero(rows)
        if rows is None:
            self._M = np.zeros((self.num_envs, 6, 3, GRID_CELLS, GRID_CELLS))
            self._valid = np.zeros((self.num_envs, 6, GRID_CELLS, GRID_CELLS), dtype=bool)
        if len(idx) == 0:
            return
        M, valid, _ = self.grid_builder.from_terrains(
            self._sim.terrains, s.position[idx], s.rpy[idx, 2], self._rng, env=idx
        )
        self._M[idx], self._valid[idx] = M, valid

    def _observe(self, rows: NDArray[np.bool_] | None = None) -> NDArray[np.float32]:
        """The observations of the robots in ``rows`` (all by default), each its own."""
        assert self.state is not None
        s = self.state
        k = slice(None) if rows is None else np.flatnonzero(rows)
        target = s.position[k].copy()
        target[:, 0] = self._target[k]
        obs = gait_observations(
            self._M[k], self._valid[k], s.position[k], s.rpy[k], s.feet[k], self._last[k], target
        )
        return np.clip(obs, -10.0, 10.0)

    def _infos(self) -> dict[str, Any]:
        assert self.state is not None and self._sim is not None
        s = self.state
        blocked = None
        if self.config.riser_radius > 0:
            blocked = riser_cells(
                self._sim.terrains,
                np.arange(self.num_envs),
                self._M,
                self._valid,
                self.config.riser_radius,
                self.config.riser_height,
            )
        return {
            "action_mask": action_masks(
                self._valid, s.feet, s.position, self.config.sim.required_margin, blocked
            ),
            "x": s.position[:, 0].copy(),
            "steps": self._steps.copy(),
        }
