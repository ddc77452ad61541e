"""A pybullet world built from a Terrain and the robot's URDF, and the JointBackend that drives it.

The terrain becomes a heightfield collision shape with the terrain's own samples (pybullet
centres a heightfield on its origin and its height range on zero, so the body is placed to put
sample (i, j) at ``terrain.origin + (i, j)·resolution``); the robot is loaded from
``robot.urdf()``, standing on its feet. Joints run under position control limited to the
servos' torque and speed (:class:`ServoLimits`, Feetech STS3215 figures by default). DIRECT
mode by default (no display), GUI when asked. :meth:`PyBulletWorld.render` takes a picture
with pybullet's software renderer.

``PyBulletBackend`` implements :class:`~hexplan.model.backend.JointBackend`: ``send`` holds the
targets for one control period of physics steps, ``read`` returns the measured joints.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexplan._validation import FloatArray, as_float_array, check_numbers, finite_scalar
from hexplan.errors import InvalidInputError
from hexplan.model.backend import JointState
from hexplan.model.geometry import BodyPose, rpy_from_rows
from hexplan.model.hexapod import Hexapod
from hexplan.terrain.collision import LINKS, default_foot_exclusion
from hexplan.terrain.surface import Terrain

__all__ = ["PyBulletBackend", "PyBulletConfig", "PyBulletWorld", "ServoLimits"]


@dataclass(frozen=True, slots=True)
class ServoLimits:
    """What one joint's servo can do (Feetech STS3215 at 7.4 V).

    Attributes:
        torque: Largest torque [N·m] (stall: 19.5 kg·cm).
        speed: Largest speed [rad/s] (0.222 s per 60°, no load).
    """

    torque: float = 1.9
    speed: float = 4.7

    def __post_init__(self) -> None:
        check_numbers(self, positive=("torque", "speed"))


@dataclass(frozen=True, slots=True)
class PyBulletConfig:
    """Physics settings.

    Attributes:
        time_step: Physics step [s].
        control_period: How long one ``send`` holds its targets [s] (the servo driver's 50 Hz).
        servo: Torque and speed limits of every joint.
        position_gain: pybullet's position-control gain (0–1).
        friction: Lateral friction of feet and ground.
        gui: Open pybullet's window (needs a display).
        solver_iterations: Constraint-solver iterations per step.
        touch_distance: A contact point counts as a touch when its two surfaces are at most
            this far apart [m] (negative: into each other). pybullet also reports the points
            of a contact manifold that are up to its contact-breaking threshold (20 mm)
            apart and carry no force: a tibia passing 1.5 mm from a step's edge is not on
            the ground.
    """

    time_step: float = 1.0 / 240.0
    control_period: float = 0.02
    servo: ServoLimits = field(default_factory=ServoLimits)
    position_gain: float = 0.4
    friction: float = 0.9
    gui: bool = False
    solver_iterations: int = 20
    touch_distance: float = 0.0

    def __post_init__(self) -> None:
        check_numbers(
            self, positive=("position_gain",), nonneg=("friction",), counts=("solver_iterations",)
        )
        if not math.isfinite(self.touch_distance):
            raise InvalidInputError(
                f"PyBulletConfig.touch_distance must be finite, got {self.touch_distance}"
            )
        if not (self.time_step > 0 and self.control_period >= self.time_step):
            raise InvalidInputError(
                "PyBulletConfig needs time_step > 0 and control_period >= time_step "
                f"(got {self.time_step}, {self.control_period})"
            )


class PyBulletWorld:
    """A terrain and the robot in one pybullet client.

    Args:
        robot: The robot (its URDF and joint limits).
        terrain: The ground.
        config: Physics settings.
        body: Where the body starts (default: standing at the origin, feet on the ground).
        q: Joint angles to start with (default: the neutral stance for ``body``'s height).
    """

    def __init__(
        self,
        robot: Hexapod,
        terrain: Terrain,
        config: PyBulletConfig | None = None,
        *,
        body: BodyPose | None = None,
        q: Any = None,
    ) -> None:
        import pybullet as pb
        from pybullet_utils import bullet_client

        self.robot = robot
        self.terrain = terrain
        self.config = cfg = config or PyBulletConfig()
        self.pb = pb
        self.client = bullet_client.BulletClient(connection_mode=pb.GUI if cfg.gui else pb.DIRECT)
        c = self.client
        c.setGravity(0.0, 0.0, -9.81)
        c.setTimeStep(cfg.time_step)
        c.setPhysicsEngineParameter(numSolverIterations=cfg.solver_iterations)
        self.ground = self._ground(terrain)
        if q is None:
            q = robot.neutral_configuration()
        self.q0 = robot.clamp_to_limits(as_float_array("q", q, (6, 3)))
        if body is None:
            body = self._standing_pose(self.q0)
        self._dir = tempfile.TemporaryDirectory(prefix="hexplan-urdf-")
        path = Path(self._dir.name) / "hexapod.urdf"
        path.write_text(robot.urdf())
        self.body_id = c.loadURDF(
            str(path),
            basePosition=body.position.tolist(),
            baseOrientation=c.getQuaternionFromEuler(body.rpy.tolist()),
            flags=pb.URDF_USE_INERTIA_FROM_FILE,
        )
        names: dict[str, int] = {}
        links: dict[str, int] = {}
        for j in range(c.getNumJoints(self.body_id)):
            info = c.getJointInfo(self.body_id, j)
            names[info[1].decode()] = j
            links[info[12].decode()] = j
        self.joint_ids = np.array([[names[n] for n in leg.joints] for leg in robot.legs])
        self.foot_links = [links[leg.foot] for leg in robot.legs]
        self._tip = default_foot_exclusion(robot) + max(g.foot_radius for g in robot.geometry.legs)
        # every leg link: (its leg, which link: 0 coxa, 1 femur, 2 tibia, 3 the foot)
        self._link_of = {
            int(j): (i, k)
            for i in range(6)
            for k, j in enumerate((*self.joint_ids[i], self.foot_links[i]))
        }
        for j in range(-1, c.getNumJoints(self.body_id)):
            c.changeDynamics(self.body_id, j, lateralFriction=cfg.friction)
            color = [0.15, 0.25, 0.45, 1.0] if j < 0 else [0.95, 0.55, 0.15, 1.0]
            c.changeVisualShape(self.body_id, j, rgbaColor=color)
        for i in range(6):
            for k in range(3):
                jid = int(self.joint_ids[i, k])
                c.resetJointState(self.body_id, jid, float(self.q0[i, k]))
        self.time = 0.0
        self._joint_list = [int(j) for j in self.joint_ids.ravel()]
        self._targets = self.q0.copy()  # the goal sent
        # the goal and where the servos' speed-limited profile is now, as lists of the 18
        # joints: the physics loop steps them with Python floats, not numpy calls on 18 numbers
        self._goal: list[float] = self._targets.ravel().tolist()
        self._setpoint: list[float] = list(self._goal)
        self._commanded = False  # whether pybullet's motors have been given the set-point
        # the calls made every physics step or control period, bound once (the client
        # wrapper builds a partial per attribute access)
        self._step_simulation = self.client.stepSimulation
        self._set_motors = self.client.setJointMotorControlArray
        self._base_pose = self.client.getBasePositionAndOrientation
        self._matrix = self.client.getMatrixFromQuaternion
        self._forces = [self.config.servo.torque] * 18  # the motor settings, as lists, once
        self._gains = [self.config.position_gain] * 18
        self.send(self.q0)

    # ------------------------------------------------------------------ set-up
    def _ground(self, terrain: Terrain) -> int:
        c, pb = self.client, self.pb
        h = np.asarray(terrain.heights, dtype=float)
        nx, ny = h.shape
        res = terrain.resolution
        shape = c.createCollisionShape(
            pb.GEOM_HEIGHTFIELD,
            meshScale=[res, res, 1.0],
            heightfieldData=h.T.ravel().tolist(),  # x runs fastest
            numHeightfieldRows=nx,
            numHeightfieldColumns=ny,
        )
        centre = [
            terrain.origin[0] + (nx - 1) * res / 2,
            terrain.origin[1] + (ny - 1) * res / 2,
            (float(h.max()) + float(h.min())) / 2,
        ]
        gid = c.createMultiBody(0, shape, basePosition=centre)
        c.changeDynamics(gid, -1, lateralFriction=self.config.friction)
        c.changeVisualShape(gid, -1, rgbaColor=[0.75, 0.7, 0.6, 1.0])
        return int(gid)

    def _standing_pose(self, q: FloatArray) -> BodyPose:
        """The body over the origin with the feet of ``q`` just touching the ground."""
        feet = self.robot.foot_positions_in_body(q)
        r = max(leg.foot_radius for leg in self.robot.geometry.legs)
        ground = self.terrain.height_at(feet[:, 0], feet[:, 1])
        z = float(np.max(ground - feet[:, 2])) + r + 0.002
        return BodyPose(position=(0.0, 0.0, z), rpy=(0.0, 0.0, 0.0))

    # ------------------------------------------------------------------ control
    def send(self, q: Any) -> None:
        """Joint targets (6, 3) [rad], clamped to the joint limits; NaN joints hold. The servos
        move toward them at most at ``servo.speed`` with at most ``servo.torque``."""
        qa = as_float_array("q", q, (6, 3), finite=False)
        qa = np.where(np.isfinite(qa), qa, self._targets)
        self._targets = self.robot.clamp_to_limits(qa)
        self._goal = self._targets.ravel().tolist()

    def _command(self, dt: float) -> None:
        """Move the position set-point toward the goal at the servo speed (a servo's profile)
        and hand it to pybullet's motors (one call for the 18 joints), while it moves: once it
        has reached the goal the motors keep their targets until the next ``send``."""
        step = self.config.servo.speed * dt
        # each joint's move clipped to ±step, in Python floats: numpy's
        # minimum(maximum(move, -step), step) to the bit (the goal has no NaN)
        setpoint = [
            s + (step if (d := g - s) > step else -step if d < -step else d)
            for s, g in zip(self._setpoint, self._goal, strict=True)
        ]
        if setpoint == self._setpoint and self._commanded:
            # the servos have reached the goal: pybullet's motors hold the targets they have
            # (setting the same ones again changes nothing), so the call is skipped
            return
        self._setpoint = setpoint
        self._commanded = True
        self._set_motors(
            self.body_id,
            self._joint_list,
            self.pb.POSITION_CONTROL,
            targetPositions=self._setpoint,
            forces=self._forces,
            positionGains=self._gains,
        )

    def step(self, seconds: float | None = None) -> None:
        """Advance physics by ``seconds`` (>= 0, at least one time step; one control period by
        default)."""
        dt = self.config.time_step
        if seconds is not None:
            seconds = finite_scalar("seconds", seconds, nonneg=True)
        n = max(1, round((self.config.control_period if seconds is None else seconds) / dt))
        for _ in range(n):
            self._command(dt)
            self._step_simulation()
        self.time += n * dt

    def joint_angles(self) -> FloatArray:
        states = self.client.getJointStates(self.body_id, self.joint_ids.ravel().tolist())
        return np.array([s[0] for s in states]).reshape(6, 3)

    def joint_torques(self) -> FloatArray:
        states = self.client.getJointStates(self.body_id, self.joint_ids.ravel().tolist())
        return np.array([s[3] for s in states]).reshape(6, 3)

    def body_pose(self) -> BodyPose:
        pos, quat = self._base_pose(self.body_id)
        return BodyPose.from_numbers(pos, self._rpy(quat))

    def _rpy(self, quat: Any) -> tuple[float, float, float]:
        """Roll, pitch, yaw [rad] of a pybullet quaternion (its row-major matrix's
        :func:`~hexplan.model.geometry.rpy_from_rotation`)."""
        m = self._matrix(quat)
        return rpy_from_rows(m[0], m[1], m[3], m[4], m[6], m[7], m[8])

    def foot_positions(self) -> FloatArray:
        """(6, 3) foot centres in the world [m], as pybullet has them."""
        return np.array(
            [
                self.client.getLinkState(self.body_id, link, computeForwardKinematics=True)[4]
                for link in self.foot_links
            ]
        )

    def foot_contacts(self) -> NDArray[np.bool_]:
        """(6,) whether each foot touches the ground (a contact point at most
        ``touch_distance`` apart)."""
        return np.array([len(self._touches(linkIndexA=link)) > 0 for link in self.foot_links])

    def leg_contacts(self) -> NDArray[np.bool_]:
        """(6,) whether a leg touches the ground other than with its foot: the tip of the
        tibia within the collision checks' foot exclusion counts as the foot (as in
        :class:`~hexplan.terrain.LegTerrainCollision`)."""
        return self._contacts()[1]

    def body_contact(self) -> bool:
        """Whether the body itself touches the ground."""
        return self._contacts()[0]

    def _touches(self, **query: int) -> list[Any]:
        """The robot's contact points with the ground that touch (at most
        ``touch_distance`` apart; the manifold's nearer-than-breaking points carry no force)."""
        d = self.config.touch_distance
        return [
            pt
            for pt in self.client.getContactPoints(self.body_id, self.ground, **query)
            if pt[8] <= d
        ]

    def _leg_touches(self) -> tuple[bool, set[tuple[int, int]]]:
        """(the body touches the ground, every (leg, link) touching it other than a foot:
        link 0 the coxa, 1 the femur, 2 the tibia), from one contact query."""
        touches: set[tuple[int, int]] = set()
        body = False
        foot_pos = None
        for pt in self._touches():
            link = int(pt[3])
            if link < 0:
                body = True
                continue
            leg, k = self._link_of[link]
            if k == 3:
                continue
            if k == 2:  # the tibia: near the foot is the foot
                foot_pos = self.foot_positions() if foot_pos is None else foot_pos
                if np.linalg.norm(np.asarray(pt[5]) - foot_pos[leg]) <= self._tip:
                    continue
            touches.add((leg, k))
        return body, touches

    def _contacts(self) -> tuple[bool, NDArray[np.bool_]]:
        """(the body touches the ground, (6,) legs touching other than with their feet)."""
        body, touches = self._leg_touches()
        out = np.zeros(6, dtype=bool)
        for leg, _ in touches:
            out[leg] = True
        return body, out

    def observe(self) -> tuple[BodyPose, FloatArray]:
        """(body pose, (6, 3) feet in the world): what the planner plans from."""
        return self.body_pose(), self.foot_positions()

    def fallen(self, max_tilt: float = 0.8) -> str:
        """Why the robot has failed, or '': the body on the ground, a leg other than its foot
        on the ground (which legs, and each one's links: ``"legs [0, 5] touched the ground
        (0: tibia; 5: coxa, femur)"``), or the body tilted past ``max_tilt`` [rad]."""
        body, touches = self._leg_touches()
        if body:
            return "the body touched the ground"
        if touches:
            links: dict[int, list[str]] = {}
            for leg, k in sorted(touches):
                links.setdefault(leg, []).append(LINKS[k])
            which = "; ".join(f"{leg}: {', '.join(names)}" for leg, names in links.items())
            return f"legs {list(links)} touched the ground ({which})"
        rpy = self._rpy(self._base_pose(self.body_id)[1])
        if max(abs(rpy[0]), abs(rpy[1])) > max_tilt:
            return f"the body tilted to {np.degrees(max(abs(rpy[0]), abs(rpy[1]))):.0f}°"
        return ""

    def render(
        self, width: int = 480, height: int = 320, *, distance: float = 0.9, yaw: float = 50.0
    ) -> NDArray[np.uint8]:
        """(height, width, 3) RGB picture looking at the body (software renderer)."""
        target = self.body_pose().position
        view = self.client.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=target.tolist(),
            distance=distance,
            yaw=yaw,
            pitch=-25.0,
            roll=0.0,
            upAxisIndex=2,
        )
        proj = self.client.computeProjectionMatrixFOV(
            fov=60.0, aspect=width / height, nearVal=0.02, farVal=5.0
        )
        img = self.client.getCameraImage(
            width, height, view, proj, renderer=self.pb.ER_TINY_RENDERER
        )
        rgba = np.asarray(img[2], dtype=np.uint8).reshape(height, width, 4)
        return rgba[:, :, :3].copy()

    def close(self) -> None:
        try:
            self.client.disconnect()
        except Exception:  # already gone
            pass
        self._dir.cleanup()

    def __enter__(self) -> PyBulletWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class PyBulletBackend:
    """A :class:`~hexplan.model.backend.JointBackend` over a :class:`PyBulletWorld`:
    ``send`` holds the targets for one control period of physics (rounded to whole physics
    steps); ``read``'s timestamp is the simulated time [s]."""

    def __init__(self, world: PyBulletWorld) -> None:
        self.world = world

    def send(self, q: Any) -> None:
        self.world.send(q)
        self.world.step()

    def read(self) -> JointState:
        return JointState(self.world.joint_angles(), self.world.time)

    def close(self) -> None:
        self.world.close()
