"""The pybullet world: terrain placement, standing, servo limits, the JointBackend, rendering."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest

from hexplan.errors import InvalidInputError
from hexplan.model import Hexapod
from hexplan.model.backend import JointBackend
from hexplan.sim.pybullet_world import PyBulletBackend, PyBulletConfig, PyBulletWorld
from hexplan.terrain import Terrain


@pytest.fixture(scope="module")
def robot() -> Hexapod:
    return Hexapod()


def test_the_heightfield_is_the_terrain(robot: Hexapod) -> None:
    terrain = Terrain.step(0.06, start=0.3)
    with PyBulletWorld(robot, terrain) as w:
        xs = np.array([-0.5, 0.1, 0.29, 0.35, 1.0, 2.5])
        ys = np.array([0.0, 0.2, -0.3, 0.05, 0.0, -0.1])
        rays = w.client.rayTestBatch(
            [[x, y, 1.0] for x, y in zip(xs, ys, strict=True)],
            [[x, y, -1.0] for x, y in zip(xs, ys, strict=True)],
        )
        hit = np.array([r[3][2] for r in rays])
        np.testing.assert_allclose(hit, terrain.height_at(xs, ys), atol=2e-3)


def test_stands_still_on_flat_ground_and_on_a_slope(robot: Hexapod) -> None:
    for terrain in (Terrain.flat(), Terrain.slope(math.radians(15), start=-0.5)):
        with PyBulletWorld(robot, terrain) as w:
            for _ in range(75):  # 1.5 s
                w.send(robot.neutral_configuration())
                w.step()
            b = w.body_pose()
            assert w.foot_contacts().all() and not w.leg_contacts().any() and not w.body_contact()
            feet = w.foot_positions()
            gap = feet[:, 2] - terrain.height_at(feet[:, 0], feet[:, 1])
            np.testing.assert_allclose(gap, robot.geometry.legs[0].foot_radius, atol=4e-3)
            assert abs(b.rpy[0]) < 0.03 and np.hypot(*b.position[:2]) < 0.08
            np.testing.assert_allclose(w.joint_angles(), robot.neutral_configuration(), atol=0.05)


def test_targets_are_clamped_nan_holds_and_speed_is_limited(robot: Hexapod) -> None:
    cfg = PyBulletConfig()
    with PyBulletWorld(robot, Terrain.flat(), cfg) as w:
        q0 = w.joint_angles()
        goal = robot.neutral_configuration().copy()
        goal[0, 0] = 10.0  # far past the coxa's limit
        goal[1, :] = np.nan  # hold this leg
        w.send(goal)
        assert w._targets[0, 0] == pytest.approx(robot.upper[0, 0])
        np.testing.assert_allclose(w._targets[1], robot.neutral_configuration()[1])
        w.step(0.1)
        moved = abs(w.joint_angles()[0, 0] - q0[0, 0])
        assert moved <= cfg.servo.speed * 0.1 * 1.1 + 0.02  # no faster than the servo
        with pytest.raises(InvalidInputError):
            w.send(np.zeros((6, 2)))
        for bad in (-0.1, float("nan"), float("inf")):  # -0.1 stepped once, NaN a ValueError
            with pytest.raises(InvalidInputError, match="seconds must be"):
                w.step(bad)


def test_the_motors_are_set_while_the_set_point_moves_and_held_after(robot: Hexapod) -> None:
    with PyBulletWorld(robot, Terrain.flat()) as w:
        sent: list[list[float]] = []
        raw = w._set_motors

        def record(*args: object, **kw: list[float]) -> None:
            sent.append(list(kw["targetPositions"]))
            raw(*args, **kw)

        w._set_motors = record
        goal = robot.neutral_configuration().copy()
        goal[0, 1] += 0.2  # several physics steps away at the servo's speed
        w.send(goal)
        w.step(0.2)  # 48 physics steps: the set-point gets there and stays
        step = w.config.servo.speed * w.config.time_step
        moves = [b[1] - a[1] for a, b in itertools.pairwise(sent)]
        assert 1 < len(sent) < 48
        assert all(0 < m <= step + 1e-12 for m in moves)
        np.testing.assert_allclose(sent[-1], goal.ravel(), atol=1e-12)  # the goal reached
        n = len(sent)
        w.step(0.1)
        assert len(sent) == n  # held: the motors keep the targets they have
        w.send(robot.neutral_configuration())
        w.step(0.05)
        assert len(sent) > n and sent[-1][1] < goal[0, 1]  # a new goal moves them again


def test_backend_protocol_and_render(robot: Hexapod) -> None:
    world = PyBulletWorld(robot, Terrain.flat())
    backend = PyBulletBackend(world)
    assert isinstance(backend, JointBackend)
    t0 = backend.read().timestamp
    backend.send(robot.neutral_configuration())
    state = backend.read()
    assert state.q.shape == (6, 3)
    cfg = world.config
    period = round(cfg.control_period / cfg.time_step) * cfg.time_step  # whole physics steps
    assert state.timestamp == pytest.approx(t0 + period, abs=1e-9)  # simulated time
    img = world.render(64, 48)
    assert img.shape == (48, 64, 3) and img.dtype == np.uint8 and img.std() > 1.0
    backend.close()


def test_bad_config() -> None:
    with pytest.raises(InvalidInputError, match="control_period"):
        PyBulletConfig(time_step=0.01, control_period=0.001)


class _NearMiss:
    """The world's client with an extra contact point on each of ``links`` (a link index or
    several), ``gap`` apart, at (0.1, 0.1, 0) m: far from every foot."""

    def __init__(self, client: Any, body: int, links: int | list[int], gap: float) -> None:
        self._client, self._body, self._gap = client, body, gap
        self._links = [links] if isinstance(links, int) else links

    def __getattr__(self, name: str) -> Any:
        return getattr(self._client, name)

    def getContactPoints(self, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        pts = tuple(self._client.getContactPoints(*args, **kwargs))
        if "linkIndexA" in kwargs:
            return pts
        fake = [
            (0, self._body, args[1], link, -1, (0.1, 0.1, 0.0), (0.1, 0.1, 0.0))
            for link in self._links
        ]
        return (*pts, *((*f, (0.0, 0.0, 1.0), self._gap, 0.0) for f in fake))


def test_a_contact_point_short_of_touching_is_not_a_touch(robot: Hexapod) -> None:
    with PyBulletWorld(robot, Terrain.flat()) as w:
        w.send(robot.neutral_configuration())
        w.step(0.3)
        real = w.client
        coxa = int(w.joint_ids[2, 0])
        w.client = _NearMiss(real, w.body_id, coxa, 0.0015)  # 1.5 mm apart, no force
        assert not w.leg_contacts().any() and w.fallen() == ""
        w.client = _NearMiss(real, w.body_id, coxa, -1e-4)  # into the ground
        assert w.leg_contacts().tolist() == [False, False, True, False, False, False]
        assert w.fallen() == "legs [2] touched the ground (2: coxa)"
        links = [int(w.joint_ids[5, 1]), int(w.joint_ids[0, 2]), int(w.joint_ids[5, 0])]
        w.client = _NearMiss(real, w.body_id, links, -1e-4)
        assert w.fallen() == "legs [0, 5] touched the ground (0: tibia; 5: coxa, femur)"
        w.client = real
    loose = PyBulletConfig(touch_distance=0.002)
    with PyBulletWorld(robot, Terrain.flat(), loose) as w:
        w.client = _NearMiss(w.client, w.body_id, int(w.joint_ids[2, 0]), 0.0015)
        assert w.leg_contacts()[2]
    with pytest.raises(InvalidInputError, match="touch_distance"):
        PyBulletConfig(touch_distance=math.nan)
