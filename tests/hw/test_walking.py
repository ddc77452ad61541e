"""The planner walking on emulated servos (hexplan.hw.walk): paced, within the rate limit,
the body's pose from leg odometry; sat down and released however the walk ends."""

from __future__ import annotations

import numpy as np
import pytest

from hexplan.errors import ServoError
from hexplan.hw import (
    Calibration,
    DriverConfig,
    HexapodDriver,
    Instruction,
    ServoBus,
    ServoBusEmulator,
    walk,
)
from hexplan.hw.walking import ramp
from hexplan.model import BodyPose, Hexapod
from hexplan.planner import GaitPlannerConfig
from hexplan.terrain import MAPPING_LIDAR, ElevationMap, Lidar, PointCloud, Terrain

ROBOT = Hexapod()
CAL = Calibration.default(ROBOT.lower, ROBOT.upper)


def test_the_planner_walks_on_the_servos() -> None:
    seen: list[float] = []
    tilts: list[int] = []  # an IMU on level ground, read at every update

    def imu() -> tuple[float, float]:
        tilts.append(1)
        return 0.0, 0.0

    with ServoBusEmulator(ids=CAL.ids) as emu, ServoBus(emu.port) as bus:
        done = walk(
            bus, CAL, planner="tripod", distance=0.06, max_steps=4, robot=ROBOT,
            on_step=lambda n, plan, x: seen.append(x), imu=imu,
        )  # fmt: skip
        settled = emu.settle()  # the release is a broadcast: no reply to wait on
        writes = emu.packets(Instruction.SYNC_WRITE)
        torque = emu.torque_enabled()
    assert done.success and done.episode.reason == "reached", done.summary()
    assert done.distance >= 0.06 and len(seen) == len(done.episode.phases) <= 4
    assert np.all(np.diff(seen) > 0)  # forward every step, by the odometry
    assert len(tilts) >= len(seen)
    assert done.odometry_vs_plan < 0.002 and done.joint_lag < 0.05 and done.stand_error < 0.01
    assert done.wall_time >= 0.6 * len(seen)  # paced: each step's 0.6 s at least
    assert len(writes) >= 30 * len(seen)  # every target went out
    assert settled and not any(torque.values())  # sat down and released
    s = done.summary()
    assert s["success"] and s["steps"] == len(seen) and s["driver_fault"] == ""


def test_a_walk_on_the_map_of_its_scans_drives_the_servos() -> None:
    """``walk(..., scan=f, elevation=emap)``: each step planned on the map the robot's scans
    build (here the simulated 90° lidar over flat ground at the odometry's pose), which the
    caller holds after the walk; rehearsed on a map of its own first, so that nothing the
    map needs is first imported or run once the watchdog is armed."""
    ground = Terrain.flat()
    emap = ElevationMap.over(ground)
    lidar = Lidar(MAPPING_LIDAR, seed=0)
    poses: list[BodyPose] = []

    def scan(body: BodyPose) -> PointCloud:
        poses.append(body)
        return lidar.scan(ground, body)

    with ServoBusEmulator(ids=CAL.ids) as emu, ServoBus(emu.port) as bus:
        done = walk(
            bus, CAL, robot=ROBOT, distance=0.05, max_steps=4, scan=scan, elevation=emap,
            config=GaitPlannerConfig(planner="tripod", lidar=MAPPING_LIDAR),
        )  # fmt: skip
        assert emu.settle() and not any(emu.torque_enabled().values())
    assert done.success, done.summary()
    assert emap.scans == len(poses) == len(done.episode.phases)
    seen = emap.known & np.isfinite(emap.heights)
    assert seen.sum() > 1000 and np.abs(emap.heights[seen]).max() < 0.02


def test_a_servo_that_stops_answering_mid_walk_sits_the_robot_down() -> None:
    """A servo falls silent after the first step: the walk raises the bus's error, and the
    robot is sat down and its torque released all the same."""
    with ServoBusEmulator(ids=CAL.ids) as emu, ServoBus(emu.port, timeout=0.01) as bus:

        def fail(n: int, plan: object, x: float) -> None:
            emu.inject(5, no_reply=True)

        with pytest.raises(ServoError):
            walk(
                bus, CAL, planner="tripod", distance=0.2, max_steps=6, robot=ROBOT,
                driver_config=DriverConfig(watchdog_timeout=0.5), on_step=fail,
            )  # fmt: skip
        settled = emu.settle()
        torque = emu.torque_enabled()
    assert settled and not any(torque.values()), torque


@pytest.mark.parametrize(
    "bad",
    [
        {"distance": -0.1},
        {"distance": float("nan")},
        {"max_steps": 0},
        {"max_steps": 2.5},
        {"imu": lambda: (float("nan"), 0.0)},
        {"imu": lambda: (0.0,)},
        {"elevation": ElevationMap.over(Terrain.flat())},  # no scans to build it
        {"elevation": ElevationMap(), "scan": lambda body: None},  # not the terrain's grid
        {"elevation": Terrain.flat(), "scan": lambda body: None},
    ],
)
def test_bad_input_is_refused_before_the_robot_moves(bad: dict[str, object]) -> None:
    """A NaN distance walked to the step limit (0.39 m) and a negative one took a step; now
    each is refused with a clear error before a single packet goes out."""
    with ServoBusEmulator(ids=CAL.ids) as emu, ServoBus(emu.port) as bus:
        with pytest.raises(ValueError, match=r"distance|max_steps|IMU|scan=|ElevationMap"):
            walk(bus, CAL, **{"planner": "tripod", "distance": 0.05, "robot": ROBOT, **bad})  # type: ignore[arg-type]
        assert emu.settle()
        assert emu.packets() == []


def test_ramp_refuses_a_goal_or_time_it_cannot_use() -> None:
    with ServoBusEmulator(ids=CAL.ids) as emu, ServoBus(emu.port) as bus:
        driver = HexapodDriver(bus, CAL, DriverConfig(watchdog_timeout=10.0))
        driver.start()
        try:
            q = ROBOT.neutral_configuration()
            with pytest.raises(ValueError, match="goal must be finite"):
                ramp(driver, np.where(np.eye(6, 3) > 0, np.nan, q), seconds=1.0)
            with pytest.raises(ValueError, match="seconds must be finite"):
                ramp(driver, q, seconds=float("nan"))
            assert driver.status.nan_commands == 0  # nothing was sent
        finally:
            driver.close()
