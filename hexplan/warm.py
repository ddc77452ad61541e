"""A first run's kernels compiled on the second core (``run_demo(..., warm=True)``).

A fresh install compiles its kernels (numba) at their first call, one after another, in the
process that first calls them: some 85-90 s of the slope demo's first run on a 2-core
machine, with the other core idle. :func:`start` launches a process that compiles, beside
it, the kernels such a run needs later (in :func:`warm`'s order: the policy network's pass,
the recognizer's passes, the learned planner's observation and masks, the classical planner
with the posture optimizer) and writes them into numba's cache, where the first run finds
them when it gets there; the kernels it needs at once (the foothold grids', the dry runs',
the trajectories') it compiles itself. The slope demo's first run went from 87-94 s to 56-60 s
on this machine (docs/validation.md). Later runs find the kernels cached and start nothing.

Two processes that compile one kernel at once each take as long as one: the order is what
keeps the warm run ahead. numba writes each cache file atomically, but two processes saving
two signatures of one kernel at once could leave its index naming one's code for the
other's signature (numba issue 10128): :mod:`hexplan._jit` has the index written one
process at a time.

    python -m hexplan.warm                  # compile them now, in this process
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
from dataclasses import replace
from typing import Any

import numpy as np

__all__ = ["needed", "start", "stop", "warm"]

#: Steps each planner plans (each step compiles what its tries reach).
STEPS = 6


def _kernels() -> tuple[Any, ...]:
    """Kernels of each of :func:`warm`'s stages (the network's pass, the recognizer's last,
    the posture optimizer's): where all are cached, a warm run would find its work done."""
    from hexplan.phase.posture import _apply_steps
    from hexplan.rl.inference import _scores
    from hexplan.terrain.features import _drop_pass

    return (_scores, _drop_pass, _apply_steps)


def needed() -> bool:
    """Whether a warm run would help: two or more cores, and the planner's kernels not all in
    numba's cache."""
    from hexplan._jit import is_cached

    return _cores() >= 2 and not all(is_cached(k) for k in _kernels())


def _cores() -> int:
    """The cores this process may run on (its affinity, where the OS says)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def warm(steps: int = STEPS) -> None:
    """Compile the planning cycle's kernels in this process, in the order that keeps ahead
    of a first run beside it: the policy network's pass (a walk loads its first policy some
    ten steps in), the recognizer's passes (lidar scans along the slope, up to its top: a
    first run needs them once it sees the slope), the learned planner's (the
    slope policy's observation and masks, the redundancy rule), the classical planner's with
    the posture optimizer in every dry run (a first run needs it late, where a margin runs
    thin), and last an ensemble's network pass (the trench and step policies are ensembles
    of three, the slope policy one network). Each planner plans ``steps`` steps from the
    slope's foot, each from the state its last step reached, as
    :meth:`~hexplan.planner.GaitPlanner.run` plans from a back-end's measurements, with an
    empty scan (the recognizer's kernels are the scans' own stage). The first run's own
    first kernels, the foothold grids', the dry runs' and the trajectories', are not here:
    it needs them at once, and two processes compiling one kernel take as long as one."""
    from hexplan._parallel import one_torch_thread
    from hexplan.errors import InvalidInputError
    from hexplan.model.backend import MockBackend
    from hexplan.model.geometry import BodyPose
    from hexplan.model.hexapod import Hexapod
    from hexplan.planner import GaitPlanner, GaitPlannerConfig, PlannerName
    from hexplan.rl.policy import load_policy
    from hexplan.sim.quasistatic import QuasiStaticConfig, RobotState
    from hexplan.terrain import PointCloud, Terrain, TerrainKind

    robot = Hexapod()
    slope = Terrain.slope(math.radians(33), start=0.6, length=1.2)
    nothing = PointCloud(np.zeros((0, 3)))

    def walk(name: PlannerName, sim: QuasiStaticConfig | None = None) -> None:
        config = GaitPlannerConfig(planner=name)
        gp = GaitPlanner(robot, slope, config if sim is None else replace(config, sim=sim))
        gp.seen = [(TerrainKind.SLOPE, 0.6, 0.6)]  # as if the lidar had seen the slope
        state = gp.sim.reset(0.45)
        backend = MockBackend(robot.lower, robot.upper, state.q)
        body, feet = state.body, np.array(state.feet)
        for n in range(steps):
            # the measured state as a back-end gives it (a fresh pose, writable arrays)
            body = BodyPose.from_numbers(tuple(body.position), tuple(body.rpy))
            plan = gp.plan_step(RobotState(body, feet, backend.read().q, n), nothing)
            if plan is None:
                return
            for q in plan.q:
                backend.send(q)
            body, feet = plan.body[-1], np.array(plan.feet[-1])

    def perceive() -> None:  # the slope's scans reach every pass (a trench's or a step's
        gp = GaitPlanner(robot, slope)  # compiled nothing more)
        for x in np.arange(0.0, 2.0, 0.08):
            try:
                body = gp.sim.reset(float(x)).body
            except InvalidInputError:  # no standing there (a foot over an edge)
                continue
            gp.perceive(body)

    with one_torch_thread():
        load_policy("slope").warm()  # the network's pass
        perceive()
        walk("learned")
        walk("classical", replace(GaitPlannerConfig().sim, posture="always"))
        load_policy("trench").warm()  # an ensemble's pass (the trench and step policies')


def start() -> subprocess.Popen[bytes] | None:
    """Start :func:`warm` in a process of its own where it would help (:func:`needed`), and
    return it; None otherwise, or where it cannot be started (the caller's run goes on, and
    compiles alone). It writes nothing but numba's cache, prints nothing, and ends
    when it is done or when this process ends; :func:`stop` ends it sooner."""
    if not needed():
        return None
    try:
        return subprocess.Popen(
            [sys.executable, "-m", "hexplan.warm", "--parent", str(os.getpid())],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    except OSError:  # no interpreter to start (an embedded Python): the run compiles alone
        return None


def stop(process: subprocess.Popen[bytes] | None) -> None:
    """End a warm run :func:`start` started (what it cached stays cached)."""
    if process is not None and process.poll() is None:
        process.terminate()
        process.wait()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--parent", type=int, help="end when this process does")
    ap.add_argument("--steps", type=int, default=STEPS, help="steps each planner plans")
    args = ap.parse_args(argv)
    if args.parent is not None:
        from hexplan._parallel import _exit_with

        _exit_with(args.parent)
    warm(args.steps)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
