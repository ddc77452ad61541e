"""The planner walking on the servos: rehearse, stand, walk with leg odometry, sit.

:func:`walk` is what ``hexplan hw walk`` and ``examples/hw_walk.py`` run: the walk rehearsed
first on a mock back-end (a fresh install's first plans compile the planner's kernels, far
longer than the driver's watchdog waits for a command; a warm run compiles the later ones
beside it), then the driver started, the robot ramped to the planner's standing pose, the walk
(``GaitPlanner.run``: the targets paced in wall time within the driver's rate limit, the
body's pose from :class:`~hexplan.model.LegOdometry`), and the robot sat down and released,
also when the walk fails or raises.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from hexplan._validation import FloatArray, as_float_array, finite_scalar, positive_int
from hexplan.hw.bus import ServoBus
from hexplan.hw.calibration import Calibration
from hexplan.hw.driver import DriverConfig, HexapodDriver

if TYPE_CHECKING:
    from hexplan.model import BodyPose, Hexapod
    from hexplan.planner import Episode, GaitPlannerConfig, PlannerName
    from hexplan.sim import RobotState
    from hexplan.terrain import ElevationMap, PointCloud, Terrain

__all__ = ["HardwareWalk", "ramp", "rehearse", "walk"]


@dataclass(frozen=True, slots=True)
class HardwareWalk:
    """How a walk on the servos went.

    Attributes:
        episode: The run's record (its ``success`` and ``reason``, phases, footholds, ...).
        distance: How far the body went along x by the odometry [m].
        odometry_vs_plan: The odometry's body from where the last plan ended it [m].
        stand_error: The largest joint error left by the ramp to the standing pose [rad].
        joint_lag: The measured joints from the last target, after the walk [rad].
        wall_time: The walk's wall time [s].
        fault: The driver's latched fault ('' where none).
    """

    episode: Episode
    distance: float
    odometry_vs_plan: float
    stand_error: float
    joint_lag: float
    wall_time: float
    fault: str

    @property
    def success(self) -> bool:
        """The walk reached its distance, and the driver did not fault."""
        return bool(self.episode.success) and not self.fault

    def summary(self) -> dict[str, Any]:
        """The figures as a JSON-ready dict (mm, rad, s)."""
        return {
            "success": self.success,
            "reason": self.episode.reason,
            "steps": len(self.episode.phases),
            "distance_m": round(self.distance, 4),
            "odometry_vs_plan_mm": round(self.odometry_vs_plan * 1e3, 2),
            "stand_error_rad": round(self.stand_error, 4),
            "joint_lag_rad": round(self.joint_lag, 4),
            "wall_time_s": round(self.wall_time, 2),
            "driver_fault": self.fault,
        }


def walk(
    bus: ServoBus,
    calibration: Calibration,
    *,
    planner: PlannerName = "learned",
    terrain: Terrain | None = None,
    distance: float = 0.2,
    max_steps: int = 12,
    robot: Hexapod | None = None,
    config: GaitPlannerConfig | None = None,
    driver_config: DriverConfig | None = None,
    on_step: Callable[[int, Any, float], None] | None = None,
    imu: Callable[[], Any] | None = None,
    scan: Callable[[BodyPose], PointCloud] | None = None,
    elevation: ElevationMap | None = None,
) -> HardwareWalk:
    """Walk ``distance`` [m] along x on the servos of ``bus``: rehearsed on a mock first,
    then stood up, walked (at most ``max_steps`` gait steps) and sat down. A distance that is
    not a positive number, a step budget below one, an IMU that reads no finite roll and
    pitch, or a map without scans to build it is refused before the robot moves.

    Args:
        bus: The open bus.
        calibration: Joint ↔ tick mapping and limits.
        planner: ``"learned"``, ``"classical"`` or ``"tripod"`` (where ``config`` is not given).
        terrain: The ground the planner plans on (its map); default flat.
        distance: How far to walk along x from the start [m] (> 0).
        max_steps: The most gait steps (>= 1); the walk ends there, reached or not.
        robot: The kinematic model (default :class:`~hexplan.model.Hexapod`'s).
        config: The planner's settings (default: ``GaitPlannerConfig(planner=planner)``).
        driver_config: The driver's safety settings (default: a 0.5 s watchdog).
        on_step: Called after each step with its index, its plan and the odometry's x [m].
        imu: Returns the body's roll and pitch [rad] now, where the robot has an IMU: they
            replace the odometry's own at every update (they do not drift).
        scan: Returns the robot's lidar cloud (body frame) at the odometry's pose, once a
            step; None: the simulated lidar scans ``terrain``.
        elevation: Plan on the map the scans build, not on ``terrain``
            (:meth:`GaitPlanner.run <hexplan.planner.GaitPlanner.run>`'s ``elevation``):
            needs ``scan`` and a map made :meth:`~hexplan.terrain.ElevationMap.over`
            ``terrain``; it holds the map after the walk. The rehearsal plans on ``terrain``.
    """
    from hexplan.model import Hexapod, LegOdometry
    from hexplan.planner import GaitPlanner, GaitPlannerConfig, check_elevation
    from hexplan.terrain import Terrain

    # bad input is refused before the robot moves
    distance = finite_scalar("distance", distance, positive=True)
    max_steps = positive_int("max_steps", max_steps)
    if imu is not None:
        as_float_array("the IMU's roll and pitch", imu(), (2,))
    robot = robot or Hexapod()
    terrain = terrain or Terrain.flat()
    config = config or GaitPlannerConfig(planner=planner)
    if elevation is not None:
        check_elevation(elevation, scan, terrain)  # here, not once the robot stands
    gp = GaitPlanner(robot, terrain if elevation is None else elevation.to_terrain(), config)
    start = gp.sim.reset(0.0)  # standing, over the origin
    rehearse(robot, terrain, config, start, distance, max_steps, mapped=elevation is not None)
    driver = HexapodDriver(bus, calibration, driver_config or DriverConfig(watchdog_timeout=0.5))
    driver.start()
    try:
        stand_error = ramp(driver, start.q, seconds=5.0)
        odo = LegOdometry(robot, start.body, driver.read().q)

        def stepped(n: int, plan: Any, _: Any) -> None:
            if on_step is not None:
                on_step(n, plan, float(odo.body.position[0]))

        t0 = time.monotonic()
        ep = gp.run(
            driver,
            odo.observer(driver, gp, imu=imu),
            distance,
            max_steps=max_steps,
            on_step=stepped,
            scan=scan,
            elevation=elevation,
        )
        wall = time.monotonic() - t0
        last = gp.last_plan
        lag = float(np.max(np.abs(driver.read().q - last.q[-1]))) if last is not None else 0.0
    finally:
        if driver.status.started:
            driver.sit()
        driver.close(release=True)
    planned = last.body[-1].position if last is not None else start.body.position
    return HardwareWalk(
        ep,
        float(odo.body.position[0]),
        float(np.linalg.norm(odo.body.position - planned)),
        stand_error,
        lag,
        wall,
        driver.status.fault,
    )


def rehearse(
    robot: Hexapod,
    terrain: Terrain,
    config: GaitPlannerConfig,
    start: RobotState,
    distance: float,
    max_steps: int,
    *,
    mapped: bool = False,
) -> Episode:
    """The same walk on a mock back-end that reaches every target at once, observed by leg
    odometry from the joints it reads back as the servos' are: every kernel the walk needs
    compiled or loaded, for the arrays the walk gives them (on a fresh install with a second
    core, a warm run compiles the later ones beside it). With ``mapped``, on the map of the
    simulated lidar's scans of ``terrain``, as the walk on the map of its scans: the map's
    first update imports and runs what the walk's would (scipy's image filters, a new
    terrain each step) before the watchdog is armed."""
    from hexplan import warm
    from hexplan.model import LegOdometry
    from hexplan.model.backend import MockBackend
    from hexplan.planner import GaitPlanner
    from hexplan.terrain import ElevationMap, Lidar

    emap = ElevationMap.over(terrain) if mapped else None
    rehearsal = GaitPlanner(robot, terrain if emap is None else emap.to_terrain(), config)
    lidar = None if emap is None else Lidar(config.lidar)
    helper = warm.start()
    try:
        mock = MockBackend(robot.lower, robot.upper, start.q)
        odometry = LegOdometry(robot, start.body, mock.read().q)
        observe = odometry.observer(mock, rehearsal)
        return rehearsal.run(
            mock,
            observe,
            distance,
            max_steps=max_steps,
            scan=None if lidar is None else (lambda body: lidar.scan(terrain, body)),
            elevation=emap,
        )
    finally:
        warm.stop(helper)


def ramp(driver: HexapodDriver, goal: FloatArray, seconds: float) -> float:
    """Command ``goal`` at 50 Hz (the driver's rate limit ramps it) until the joints are
    within 0.01 rad of it or ``seconds`` pass; the largest error left [rad]."""
    goal = as_float_array("goal", goal, (6, 3))
    end = time.monotonic() + finite_scalar("seconds", seconds, nonneg=True)
    error = np.inf
    while time.monotonic() < end and error > 0.01:
        driver.send(goal)
        time.sleep(0.02)
        error = float(np.max(np.abs(driver.read().q - goal)))
    return float(error)
