"""Simulation and planning benchmarks: pybullet against real time (DESIGN.md: ≥ 10× real time
for validation), one 240 Hz physics step, and the GaitPlanner's cycle (≤ 1 ms, from a point cloud):
at one state, part by part, and over every cycle of a course walk."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from _harness import dump, per_call_us, report

from hexplan.model import BodyPose, Hexapod
from hexplan.model.backend import MockBackend
from hexplan.planner import Episode, GaitPlanner, GaitPlannerConfig
from hexplan.sim import RobotState
from hexplan.sim.pybullet_world import PyBulletBackend, PyBulletWorld
from hexplan.terrain import Terrain


def main() -> None:
    robot = Hexapod()
    terrain = Terrain.trench(0.08, depth=0.2, start=0.6)
    world = PyBulletWorld(robot, terrain)
    q = robot.neutral_configuration()
    world.send(q)
    step_us = per_call_us(world.client.stepSimulation, repeat=3)
    report("pybullet: one 240 Hz step, 18-DOF on a heightfield", step_us, 330, "µs")
    # the whole closed loop, walking: planning, control, physics, observation. The best of
    # three walks (as the other figures take the best of their repeats: this machine's speed
    # drifts by tens of per cent within a minute), with the physics steps' share timed apart:
    # the closed loop's ceiling is physics alone
    for planner in ("tripod", "classical"):
        best = (0.0, 0.0)
        for _ in range(3):
            world.close()
            world = PyBulletWorld(robot, terrain)
            world.send(q)
            world.step(0.3)
            physics = [0.0]
            raw_step = world._step_simulation

            def timed_step(
                raw_step: Callable[[], object] = raw_step, physics: list[float] = physics
            ) -> None:
                t = time.perf_counter()
                raw_step()
                physics[0] += time.perf_counter() - t

            world._step_simulation = timed_step  # type: ignore[method-assign]
            gp = GaitPlanner(robot, terrain, GaitPlannerConfig(planner=planner))  # type: ignore[arg-type]
            t0 = time.perf_counter()
            ep = gp.run(
                PyBulletBackend(world),
                world.observe,
                0.9,
                max_steps=40,
                fell=world.fallen,
                pose=world.body_pose,
            )
            wall = time.perf_counter() - t0
            best = max(best, (ep.t[-1] / wall, ep.t[-1] / physics[0]))
        report(
            f"closed-loop walk in pybullet ({planner}), x real time",
            best[0],
            10,
            "×",
            higher_is_better=True,
        )
        print(f"{'  its physics steps alone':<52} {best[1]:>12,.2f} ×", flush=True)
    world.close()
    # one planning cycle on flat ground and on the slope. DESIGN.md's cycle (features + grids
    # + policy + feasibility + QP + IK) starts from a point cloud: the lidar's scan is the
    # sensor's time (here simulated ray casting), timed apart, and with the cycle too
    sim_planner = GaitPlanner(robot, Terrain.flat(), GaitPlannerConfig(planner="tripod"))
    state = sim_planner.sim.reset(0.0)
    st = RobotState(state.body, state.feet, state.q, 0)
    # the same measured state every call: the stall-window rule (a policy planning forward
    # while the body stays in place) would hand the repeated cycle to the fallbacks
    learned = GaitPlanner(
        robot, Terrain.slope(0.3, start=0.3), GaitPlannerConfig(planner="learned", stall_window=0)
    )
    for _ in range(4):  # recognize the slope first
        learned.perceive(st.body)
    learned._kind = lambda body: "slope"  # type: ignore[method-assign]
    for name, gp in (("tripod", sim_planner), ("learned policy", learned)):
        cloud = gp.lidar.scan(gp.terrain, st.body)
        report(
            f"planning cycle from a point cloud ({name})",
            per_call_us(lambda gp=gp, cloud=cloud: gp.plan_step(st, cloud), repeat=3) / 1e3,
            1,
            "ms",
        )
        print(
            f"{'  with the simulated lidar scan':<52} "
            f"{per_call_us(lambda gp=gp: gp.plan_step(st), repeat=3) / 1e3:>12,.2f} ms",
            flush=True,
        )
        if gp is learned:
            _torch_share(learned, st, cloud)
    print(
        f"{'  of which: lidar scan (slope)':<52} {per_call_us(lambda: learned.lidar.scan(learned.terrain, st.body), repeat=3) / 1e3:>12,.2f} ms"
    )
    grids = sim_planner.sim.grids(st, np.random.default_rng(0))
    step = sim_planner.tripod.plan(grids, st.feet, st.body)
    assert step is not None and not sim_planner.sim.step(st, step, grids).outcome.failed
    us = per_call_us(lambda: sim_planner.sim.step(st, step, grids), repeat=3)
    print(f"{'  of which: one dry-run step (feasibility)':<52} {us / 1e3:>12,.2f} ms")
    # where the slope policy's cycle goes (its parts, one at a time)
    cloud = learned.lidar.scan(learned.terrain, st.body)
    g = learned.sim.grids(st, np.random.default_rng(0))
    pol = learned.policy("slope")
    action = pol.plan(g, st.feet, st.body)
    assert action is not None
    res = learned.sim.step(st, action, g, tolerate="start")
    parts = {
        "feature update (8 scans pooled)": lambda: learned.perceive(st.body, cloud),
        "foothold grids": lambda: learned.sim.grids(st, np.random.default_rng(0)),
        "policy: observation, mask, network": lambda: pol.plan(g, st.feet, st.body),
        "dry-run step": lambda: learned.sim.step(st, action, g, tolerate="start"),
        "the learned planner's rules (edge, trench, lift)": lambda: learned._guard(action, res),
        "joint trajectory": lambda: learned._trajectory(st, action, res, "learned:slope"),
    }
    print("the slope policy's cycle, part by part:")
    for name, fn in parts.items():
        print(f"{'  ' + name:<52} {per_call_us(fn, repeat=3) / 1e3:>12,.2f} ms", flush=True)
    walked_cycles(robot)
    dump()


def _torch_share(gp: GaitPlanner, st: RobotState, cloud: object, n: int = 300) -> None:
    """Where the policy's choice was a near tie (two compared scores within the compiled
    pass's margin), torch decides it (hexplan.rl.inference): how many of ``n`` cycles at
    this state that took (each cycle's foothold grids are drawn anew), and the cycles with
    and without it, each cycle timed alone."""
    asked = _count_torch(gp)
    alone, with_torch = [], []
    for _ in range(n):
        before = asked[0]
        t = time.perf_counter()
        gp.plan_step(st, cloud)  # type: ignore[arg-type]
        (with_torch if asked[0] > before else alone).append(time.perf_counter() - t)
    share = f"{len(with_torch)} of {n} cycles"
    if with_torch:
        share += f" ({np.median(with_torch) * 1e3:.2f} ms)"
    print(f"{'  torch decided a near tie in':<52} {share}")
    if alone:
        print(f"{'  the compiled pass alone: median':<52} {np.median(alone) * 1e3:>12,.2f} ms")


def _count_torch(gp: GaitPlanner) -> list[int]:
    """A counter of the loaded policies' torch rankings (their near ties), from now on."""
    asked = [0]
    for pol in gp._policies.values():
        raw = pol._ranked_by_torch

        def counted(*args: object, raw: Callable[..., object] = raw) -> object:
            asked[0] += 1
            return raw(*args)

        pol._ranked_by_torch = counted
    return asked


WALKS = 3  # timed walks per planner: each cycle's figure is its best of them


def walked_cycles(robot: Hexapod) -> None:
    """The cycle as a walk meets it: every plan_step of the course demo's walk (a 15° slope,
    a trench, a step up and down) with the body and feet where each plan ends (perfect
    tracking, no physics), its lidar scan taken before the clock starts. One state's cycle,
    above, misses what the features cost: the recognizer's departures on a slope, the dry
    runs of refused steps and of the fallbacks.

    The walk is deterministic, so it is walked :data:`WALKS` times and each cycle timed at
    its best of them, as the other figures take the best of their repeats (this machine's
    speed drifts by tens of per cent within a minute; one walk's median is printed beside
    it). The median is the budget's figure; the 90th percentile and the slowest say how far
    it spreads, and where the time went."""
    terrain = Terrain.demo_course()
    for planner in ("tripod", "classical", "learned"):
        _timed_walk(robot, terrain, planner)  # once untimed: every kernel compiled or loaded
        walks = [_timed_walk(robot, terrain, planner) for _ in range(WALKS)]
        ep = walks[0][1]
        if len({len(ms) for ms, _ in walks}) != 1:
            raise RuntimeError("the course walks took different cycles: not deterministic")
        first = walks[0][0]
        ms = np.min([m for m, _ in walks], axis=0)  # each cycle's (and part's) best
        report(
            f"planning cycle over a course walk ({planner}), median",
            float(np.median(ms[:, 0])),
            1,
            "ms",
        )
        slow = ms[ms[:, 0] >= np.percentile(ms[:, 0], 90)]
        lines = {
            f"  each cycle's best of {WALKS} walks; one walk's median": (
                f"{np.median(first[:, 0]):>12,.2f} ms"
            ),
            f"  {len(ms)} cycles ({'crossed' if ep.success else ep.reason}): 90th percentile": (
                f"{np.percentile(ms[:, 0], 90):>12,.2f} ms   (slowest {ms[:, 0].max():.1f} ms)"
            ),
            "  perception, median": f"{np.median(ms[:, 1]):>12,.2f} ms",
            "  the slowest tenth: perception, dry runs, all": (
                f"{slow[:, 1].mean():>12,.2f} ms + {slow[:, 2].mean():.2f} ms of "
                f"{slow[:, 0].mean():.2f} ms"
            ),
        }
        if planner == "learned":
            lines["  torch decided a near tie in"] = f"{int(first[:, 3].sum())} of {len(ms)} cycles"
        for name, value in lines.items():
            print(f"{name:<52} {value}", flush=True)


def _timed_walk(robot: Hexapod, terrain: Terrain, planner: str) -> tuple[np.ndarray, Episode]:
    """(cycles, 4) each plan_step's time, and its perception's and dry runs' [ms], and 1
    where torch decided a near tie of the policy's, of one perfectly tracked walk over
    ``terrain`` to x = 3.2 m; and the episode."""
    gp = GaitPlanner(robot, terrain, GaitPlannerConfig(planner=planner))  # type: ignore[arg-type]
    if planner == "learned":
        for kind in ("slope", "trench", "step_up", "step_down"):
            gp.policy(kind)  # loaded and traced before the walk, as a long walk has them
    asked = _count_torch(gp)
    start = gp.sim.reset(0.0)
    spent = {"perception": 0.0, "dry runs": 0.0}
    cycles: list[tuple[float, float, float, float]] = []

    def timed(obj: object, name: str, key: str) -> None:
        raw = getattr(obj, name)

        def run(*args: object, **kw: object) -> object:
            t = time.perf_counter()
            try:
                return raw(*args, **kw)
            finally:
                spent[key] += time.perf_counter() - t

        setattr(obj, name, run)

    timed(gp, "perceive", "perception")
    timed(gp.sim, "step", "dry runs")
    plan_step = gp.plan_step

    def cycle(state: RobotState, cloud: object = None) -> object:
        scan = gp.lidar.scan(gp.terrain, state.body)
        for k in spent:
            spent[k] = 0.0
        before = asked[0]
        t = time.perf_counter()
        plan = plan_step(state, scan)
        dt = time.perf_counter() - t
        # (the last column: whether torch decided a near tie, in thousandths as the rest)
        cycles.append((dt, spent["perception"], spent["dry runs"], float(asked[0] > before) / 1e3))
        return plan

    gp.plan_step = cycle  # type: ignore[assignment,method-assign]

    def observe() -> tuple[BodyPose, np.ndarray]:
        p = gp.last_plan
        return (start.body, start.feet) if p is None else (p.body[-1], p.feet[-1])

    mock = MockBackend(robot.lower, robot.upper, robot.neutral_configuration())
    ep = gp.run(mock, observe, 3.2, max_steps=250)
    return np.array(cycles) * 1e3, ep


if __name__ == "__main__":
    main()
