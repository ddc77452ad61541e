"""The demos' common runner: a terrain, the GaitPlanner, pybullet physics, a figure and a GIF.

``examples/slope_demo.py``, ``ravine_demo.py``, ``steps_demo.py`` and ``course_demo.py`` each
pick a terrain and call :func:`run_demo`; so does ``hexplan validate`` (without pictures).
"""

from __future__ import annotations

import math
import sys
import time
from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hexplan.errors import InvalidInputError
from hexplan.model.geometry import BodyPose
from hexplan.model.hexapod import Hexapod
from hexplan.planner import Episode, GaitPlanner, GaitPlannerConfig, PlannerName, StepPlan
from hexplan.sim.pybullet_world import PyBulletBackend, PyBulletConfig, PyBulletWorld
from hexplan.terrain.elevation import MAPPING_LIDAR, ElevationMap
from hexplan.terrain.lidar import PointCloud
from hexplan.terrain.surface import Terrain
from hexplan.warm import start as start_warm
from hexplan.warm import stop as stop_warm

__all__ = ["DemoResult", "plot_episode", "run_demo"]


@dataclass(slots=True)
class DemoResult:
    """A demo run: the episode and what it wrote."""

    episode: Episode
    summary: dict[str, Any]
    figure: Path | None
    animation: Path | None
    #: The map the planner planned on at the end (``mapped`` runs; None otherwise)
    planned_on: Terrain | None = None


def _writable(out: str | Path) -> Path:
    """The folder ``out``, made if need be and written to once; a clear error if it cannot be."""
    d = Path(out)
    try:
        d.mkdir(parents=True, exist_ok=True)
        probe = d / ".hexplan-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise InvalidInputError(
            f"cannot write the demo's figure and animation to {str(d)!r}: {e.strerror or e}"
        ) from e
    return d


def run_demo(
    name: str,
    terrain: Terrain,
    target_x: float,
    *,
    planner: PlannerName = "learned",
    out: str | Path | None = "out",
    gui: bool = False,
    seed: int = 0,
    animation: bool = True,
    max_steps: int = 150,
    progress: bool = True,
    warm: bool = False,
    mapped: bool = False,
    steer: float | None = None,
) -> DemoResult:
    """Walk ``terrain`` in pybullet until the body passes ``target_x`` [m].

    Writes ``out/NAME.png`` (body height, pitch and margin over distance; phases; footholds
    over the terrain profile) and ``out/NAME.gif`` (the pybullet camera, one frame per gait
    step) unless ``out`` is None; returns the episode and a JSON-ready summary. With
    ``warm``, a first run on a fresh install compiles the planner's kernels on a second core
    while this one perceives (:mod:`hexplan.warm`). With ``mapped``, the planner is not
    given ``terrain``: it plans each step on the map its own scans have built
    (:class:`~hexplan.terrain.ElevationMap`, scanned by
    :data:`~hexplan.terrain.MAPPING_LIDAR`), while pybullet walks the robot on ``terrain``.
    ``steer`` [m] (0: off; None: the planner's default) steers the walk back to its path, the
    line along x through the start (:attr:`GaitPlannerConfig.steer_shift
    <hexplan.planner.GaitPlannerConfig.steer_shift>`).
    """
    d = None if out is None else _writable(out)  # before the walk, not after it
    robot = Hexapod()
    t_wall = time.time()
    helper = start_warm() if warm else None
    world = PyBulletWorld(robot, terrain, PyBulletConfig(gui=gui))
    try:
        world.send(robot.neutral_configuration())
        world.step(0.5)  # settle on the feet
        config = GaitPlannerConfig(planner=planner, steer_shift=steer)
        emap = scan = None
        if mapped:
            emap = ElevationMap.over(terrain)
            config = replace(config, lidar=MAPPING_LIDAR)
            gp = GaitPlanner(robot, emap.to_terrain(), config, seed=seed)

            def scan(body: BodyPose) -> PointCloud:  # the sensor sees the true ground
                return gp.lidar.scan(terrain, body)

        else:
            gp = GaitPlanner(robot, terrain, config, seed=seed)
        frames: list[np.ndarray] = []
        if animation and out is not None:
            frames.append(world.render(360, 240))

        def on_step(k: int, plan: StepPlan, ep: Episode) -> None:
            if animation and out is not None:
                frames.append(world.render(360, 240))
            if progress and k % 5 == 0:
                b = ep.body[-1]
                print(
                    f"[{name}] step {k:3d}  x = {b.position[0]:5.2f} m  "
                    f"pitch {math.degrees(b.rpy[1]):6.1f}°  margin {plan.margin * 1e3:5.1f} mm  "
                    f"{plan.chosen_by}",
                    file=sys.stderr,
                    flush=True,
                )

        ep = gp.run(
            PyBulletBackend(world),
            world.observe,
            target_x,
            max_steps=max_steps,
            on_step=on_step,
            fell=world.fallen,
            pose=world.body_pose,
            scan=scan,
            elevation=emap,
        )
    finally:
        world.close()
        stop_warm(helper)
    wall = time.time() - t_wall
    sim_time = ep.t[-1] if ep.t else 0.0
    fig_path = gif_path = None
    if d is not None:
        fig_path = d / f"{name}.png"
        title = f"hexplan {name}: {planner} planner{', mapped' * mapped}, pybullet"
        plot_episode(ep, terrain, fig_path, title, planned_on=gp.terrain if mapped else None)
        if animation and frames:
            from PIL import Image

            gif_path = d / f"{name}.gif"
            imgs = [Image.fromarray(f) for f in frames]
            imgs[0].save(gif_path, save_all=True, append_images=imgs[1:], duration=120, loop=0)
    chosen = Counter(who for _, who in ep.phases)
    summary = {
        "success": ep.success,
        "terrain": name,
        "planner": planner,
        "mapped": mapped,
        "distance_m": round(ep.distance, 3),
        "time_s": round(sim_time, 2),
        "steps": len(ep.phases),
        "min_margin": round(ep.min_margin, 4) if ep.margin else None,
        "max_tilt_deg": round(math.degrees(ep.max_tilt), 1),
        "max_off_path_m": round(ep.max_off_path, 3),
        "real_time_factor": round(sim_time / max(wall, 1e-9), 1),
        "chosen_by": dict(chosen),
        "policy_refused": dict(ep.refusals),
        "reason": ep.reason,
        "figure": str(fig_path) if fig_path else None,
        "animation": str(gif_path) if gif_path else None,
        "wall_time_s": round(wall, 1),
    }
    return DemoResult(ep, summary, fig_path, gif_path, gp.terrain if mapped else None)


def plot_episode(
    ep: Episode,
    terrain: Terrain,
    path: str | Path,
    title: str,
    *,
    planned_on: Terrain | None = None,
) -> None:
    """Body height with footholds over the terrain profile, pitch, margin and phases;
    ``planned_on``: the map the planner planned on, drawn over the true profile (its shadows,
    deeper than a foot reaches, cut off at the figure's floor)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.array([b.position[0] for b in ep.body])
    z = np.array([b.position[2] for b in ep.body])
    pitch = np.degrees([b.rpy[1] for b in ep.body])
    fig, ax = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    lo, hi = (x.min() - 0.3, x.max() + 0.4) if len(x) else (-0.3, 1.0)
    xs = np.linspace(lo, hi, 400)
    ground = terrain.height_at(xs, np.zeros_like(xs), outside="nan")
    ax[0].plot(xs, ground, color="0.4", label="terrain (y = 0)")
    if ep.footholds:
        f = np.concatenate(ep.footholds)
        ax[0].scatter(f[:, 0], f[:, 2], s=5, color="C1", label="footholds")
    ax[0].plot(x, z, color="C0", label="body")
    if planned_on is not None:
        floor, top = ax[0].get_ylim()
        mapped = planned_on.height_at(xs, np.zeros_like(xs), outside="nan")
        ax[0].plot(xs, mapped, color="C4", ls="--", lw=1, label="the planner's map (y = 0)")
        ax[0].set_ylim(floor, top)
    ax[0].set_ylabel("height [m]")
    ax[0].legend(loc="upper left", fontsize=8)
    ax[1].plot(x, pitch, color="C2")
    ax[1].set_ylabel("body pitch [°]\n(negative: nose up)")
    if ep.margin:
        ax[2].plot(x[1 : len(ep.margin) + 1], np.array(ep.margin) * 1e3, color="C3")
    ax[2].axhline(0, color="k", lw=0.8)
    ax[2].set_ylabel("planned static\nmargin [mm]")
    if ep.phases:
        swing = np.array([[c == "1" for c in bits] for bits, _ in ep.phases]).T
        step_x = np.append(x[ep.step_index], x[-1])
        ax[3].pcolormesh(step_x, np.arange(7) - 0.5, swing, cmap="Greys", shading="flat")
    ax[3].set_yticks(range(6), ["FR", "MR", "RR", "RL", "ML", "FL"])
    ax[3].invert_yaxis()
    ax[3].set_ylabel("swing (black)")
    ax[3].set_xlabel("body x [m]")
    fig.suptitle(f"{title} — {ep.reason}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
