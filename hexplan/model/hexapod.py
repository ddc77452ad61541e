"""The Hexapod: one URDF as the source of truth, Pinocchio as reference, analytic kinematics on top."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from hexplan._validation import FloatArray, as_batch_array, as_float_array, finite_scalar
from hexplan.errors import InvalidInputError, URDFError
from hexplan.model._pinocchio import PinocchioLegModel
from hexplan.model.geometry import LEG_NAMES, BodyPose, HexapodGeometry, LegGeometry
from hexplan.model.kinematics import LegKinematics, ReachStatus
from hexplan.model.urdf import LegChain, discover_legs, read_urdf_text, write_urdf

__all__ = ["NOMINAL_BODY_HEIGHT", "Hexapod", "IKSolution"]

NOMINAL_BODY_HEIGHT = 0.12  # [m] body centre above the ground when standing

_FIT_TOLERANCE = 1e-9  # [m] analytic FK must match Pinocchio this well to be used


@dataclass(frozen=True, slots=True, eq=False)
class IKSolution:
    """Inverse kinematics result (fresh arrays, owned by the caller); batch dimensions allowed.

    Attributes:
        q: (..., 6, 3) joint angles [rad], always within the joint limits (clamped for legs
            whose target is unreachable).
        reachable: (..., 6) whether each leg reaches its target within the limits.
        status: (..., 6) :class:`ReachStatus` codes saying why not.
        solver: ``"analytic"`` or ``"numerical"`` (Pinocchio damped least squares).
    """

    q: FloatArray
    reachable: NDArray[np.bool_]
    status: NDArray[np.int8]
    solver: Literal["analytic", "numerical"]

    @property
    def all_reachable(self) -> bool:
        return bool(np.all(self.reachable))

    @property
    def reasons(self) -> tuple[str, ...]:
        """Per leg (single configuration only): ``"reachable"`` or the reason it is not."""
        if self.status.ndim != 1:
            raise InvalidInputError("IKSolution.reasons is defined for one configuration")
        return tuple(ReachStatus(int(s)).name.lower() for s in self.status)


def _solution(q: FloatArray, status: NDArray[np.int8], solver: Any) -> IKSolution:
    # A result: its arrays are fresh and belong to the caller, so they stay writable.
    return IKSolution(q, status == 0, status, solver)


class Hexapod:
    """A six-legged robot: geometry, URDF, Pinocchio model and kinematics.

    ``Hexapod(geometry)`` writes a URDF from the geometry and builds the Pinocchio model from
    that same text; ``Hexapod.from_urdf(path)`` reads any hexapod URDF. Legs whose shape is the
    simple coxa-femur-tibia chain of DESIGN.md use closed-form kinematics; other legs use
    Pinocchio (forward kinematics, Jacobians, damped-least-squares IK).
    """

    geometry: HexapodGeometry
    analytic: bool
    legs: tuple[LegChain, ...]

    def __init__(self, geometry: HexapodGeometry | None = None, *, name: str = "hexapod") -> None:
        geometry = HexapodGeometry.default() if geometry is None else geometry
        if not isinstance(geometry, HexapodGeometry):
            raise InvalidInputError(
                f"Hexapod(geometry) takes a HexapodGeometry, got {type(geometry).__name__}"
            )
        text = write_urdf(geometry, name)
        _, legs = discover_legs(text)
        self._setup(text, geometry, legs, analytic=True)

    def _setup(
        self, text: str, geometry: HexapodGeometry, legs: list[LegChain], *, analytic: bool
    ) -> None:
        self._urdf = text
        self.geometry = geometry
        self.legs = tuple(legs)
        self._pin = PinocchioLegModel.from_xml(text, legs)
        self._kin = LegKinematics.from_geometry(geometry)
        self.analytic = analytic
        lower, upper = self._pin.lower.copy(), self._pin.upper.copy()
        lower.setflags(write=False)
        upper.setflags(write=False)
        self._lower, self._upper = lower, upper
        self._neutral: dict[float, FloatArray] = {}  # neutral configurations by height [m]

    @classmethod
    def from_urdf(
        cls, path: str | Path, *, foot_frames: tuple[str, ...] | list[str] | None = None
    ) -> Hexapod:
        """Load any URDF with six legs of three revolute joints each.

        Leg order is found from the coxa joint positions (front right first, clockwise seen
        from above, as DESIGN.md numbers them); foot frames are the legs' leaf links unless
        ``foot_frames`` names them. Raises URDFError when the file is not such a hexapod.
        """
        text = read_urdf_text(path)
        return cls.from_urdf_string(text, foot_frames=foot_frames)

    @classmethod
    def from_urdf_string(
        cls, text: str, *, foot_frames: tuple[str, ...] | list[str] | None = None
    ) -> Hexapod:
        """As :meth:`from_urdf`, from URDF text."""
        _, legs = discover_legs(text, foot_frames)
        pmodel = PinocchioLegModel.from_xml(text, legs)
        bad = [
            leg.joints[j]
            for i, leg in enumerate(legs)
            for j in range(3)
            if not pmodel.lower[i, j] < pmodel.upper[i, j]
        ]
        if bad:
            raise URDFError(f"joints {bad} need <limit lower=... upper=...> with lower < upper")
        zero = np.zeros((6, 3))
        origins = pmodel.joint_origins(zero)
        angles = np.arctan2(origins[:, 0, 1], origins[:, 0, 0])
        order = np.argsort(np.mod(-angles, 2 * math.pi), kind="stable")
        legs = [legs[int(i)] for i in order]
        pmodel = PinocchioLegModel(pmodel.model, legs)
        geometry = _fit_geometry(pmodel)
        self = cls.__new__(cls)
        self._setup(text, geometry, legs, analytic=False)
        rng = np.random.default_rng(0)
        qs = rng.uniform(pmodel.lower, pmodel.upper, size=(20, 6, 3))
        analytic = all(
            np.max(np.abs(self._kin.foot_positions(q) - pmodel.foot_positions(q))) < _FIT_TOLERANCE
            for q in qs
        )
        self.analytic = analytic
        return self

    # ------------------------------------------------------------------ properties
    @property
    def model(self) -> Any:
        """The ``pinocchio.Model`` (fixed base: the body is the root)."""
        return self._pin.model

    def urdf(self) -> str:
        """The URDF text the Pinocchio model was built from (loads in pybullet too)."""
        return self._urdf

    @property
    def lower(self) -> FloatArray:
        """(6, 3) lower joint limits [rad]."""
        return self._lower

    @property
    def upper(self) -> FloatArray:
        """(6, 3) upper joint limits [rad]."""
        return self._upper

    @property
    def leg_names(self) -> tuple[str, ...]:
        return LEG_NAMES

    # ------------------------------------------------------------------ forward kinematics
    def foot_positions_in_body(self, q: Any) -> FloatArray:
        """(6, 3) joint angles [rad] → (6, 3) foot centres in the body frame [m]."""
        if self.analytic:
            return self._kin.foot_positions(_six_by_three("q", q), name="q")
        return self._pin.foot_positions(as_float_array("q", q, (6, 3)))

    def foot_positions(self, q: Any, body: BodyPose | None = None) -> FloatArray:
        """(6, 3) joint angles [rad] → (6, 3) foot centres in the world frame [m]."""
        feet = self.foot_positions_in_body(q)
        if body is None:
            return feet
        return body.points_to_world(feet)

    def joint_positions_in_body(self, q: Any) -> FloatArray:
        """(6, 3) joint angles → (6, 4, 3): coxa, femur, tibia joint origins and foot [m]."""
        if self.analytic:
            return self._kin.joint_positions(_six_by_three("q", q), name="q")
        return self._pin.joint_origins(as_float_array("q", q, (6, 3)))

    def joint_positions_in_world(self, q: Any, body: BodyPose) -> FloatArray:
        """(6, 3) joint angles → (6, 4, 3) joint origins and feet in the world with the body
        at ``body`` [m]: ``body.points_to_world(joint_positions_in_body(q))``'s numbers, in
        one compiled pass for the analytic model."""
        if not self.analytic:
            return body.points_to_world(self.joint_positions_in_body(q))
        return self._kin.joint_positions_in_world(
            _six_by_three("q", q), body.rotation, body.position, name="q"
        )

    def joint_positions_batch(self, q: Any) -> FloatArray:
        """(N, 6, 3) joint angles → (N, 6, 4, 3) joint origins and feet in the body frame [m]."""
        qa = as_float_array("q", q, (None, 6, 3))
        if self.analytic:
            return self._kin.joint_positions_batch(qa)
        return np.array([self._pin.joint_origins(qi) for qi in qa]).reshape((-1, 6, 4, 3))

    def foot_positions_batch(self, q: Any) -> FloatArray:
        """(N, 6, 3) joint angles [rad] → (N, 6, 3) feet in the body frame [m], vectorized."""
        qa = as_float_array("q", q, (None, 6, 3))
        if self.analytic:
            return self._kin.foot_positions_batch(qa)
        return np.array([self._pin.foot_positions(qi) for qi in qa]).reshape(qa.shape)

    def reference_foot_positions_in_body(self, q: Any) -> FloatArray:
        """Pinocchio's forward kinematics, the reference the analytic model is tested against."""
        return self._pin.foot_positions(as_float_array("q", q, (6, 3)))

    def foot_jacobians(self, q: Any) -> FloatArray:
        """(6, 3) joint angles → (6, 3, 3): d foot (body frame) / d (coxa, femur, tibia) per leg."""
        qa = as_float_array("q", q, (6, 3))
        return self._kin.jacobians(qa) if self.analytic else self._pin.jacobians(qa)

    def reference_foot_jacobians(self, q: Any) -> FloatArray:
        """Pinocchio's frame Jacobians (LOCAL_WORLD_ALIGNED translation rows), per leg."""
        return self._pin.jacobians(as_float_array("q", q, (6, 3)))

    # ------------------------------------------------------------------ inverse kinematics
    def inverse_kinematics_in_body(self, feet: Any, *, q_init: Any = None) -> IKSolution:
        """(6, 3) foot targets in the body frame [m] → :class:`IKSolution`.

        ``q_init`` (6, 3) seeds the numerical solver (used only when the legs are not analytic).
        """
        if self.analytic:
            q, status = self._kin.inverse(_six_by_three("feet", feet), name="feet")
            return _solution(q, status, "analytic")
        fa = as_float_array("feet", feet, (6, 3))
        q0 = (
            self.neutral_configuration()
            if q_init is None
            else as_float_array("q_init", q_init, (6, 3))
        )
        q, status = self._pin.inverse(fa, q0)
        return _solution(q, status, "numerical")

    def inverse_kinematics(
        self, feet: Any, body: BodyPose | None = None, *, q_init: Any = None
    ) -> IKSolution:
        """(6, 3) foot targets in the world frame [m], body pose → :class:`IKSolution`."""
        if body is None:
            return self.inverse_kinematics_in_body(feet, q_init=q_init)
        fa = as_float_array("feet", feet, (6, 3))
        return self.inverse_kinematics_in_body(body.points_to_body(fa), q_init=q_init)

    def inverse_kinematics_batch(self, feet: Any) -> IKSolution:
        """(N, 6, 3) foot targets in the body frame [m] → IKSolution with (N, 6, 3) q."""
        fa = as_float_array("feet", feet, (None, 6, 3))
        if self.analytic:
            q, status = self._kin.inverse_batch(fa)
            return _solution(q, status, "analytic")
        sols = [self.inverse_kinematics_in_body(f) for f in fa]
        q = np.array([s.q for s in sols]).reshape(fa.shape)
        st = np.array([s.status for s in sols], dtype=np.int8).reshape(fa.shape[:2])
        return _solution(q, st, "numerical")

    def is_reachable(self, feet: Any, body: BodyPose | None = None) -> NDArray[np.bool_]:
        """(6,) whether each leg reaches its (world-frame) target within its joint limits."""
        return self.inverse_kinematics(feet, body).reachable

    # ------------------------------------------------------------------ limits
    def within_limits(self, q: Any) -> NDArray[np.bool_]:
        """(..., 6, 3) joint angles → (..., 6, 3) bool, True where within limits."""
        qa, batched = as_batch_array("q", q, (6, 3))
        ok = (qa >= self._lower) & (qa <= self._upper)
        return ok if batched else ok[0]

    def clamped_inverse_batch(self, feet: Any) -> FloatArray:
        """(N, 6, 3) foot targets in the body frame [m] → (N, 6, 3) joint angles within the
        limits: :meth:`clamp_to_limits` of :meth:`inverse_kinematics_batch`'s ``q`` (one
        compiled pass for closed-form legs)."""
        fa = as_float_array("feet", feet, (None, 6, 3))
        if self.analytic:
            return self._kin.inverse_clamped(fa, self._lower, self._upper)
        return self.clamp_to_limits(self.inverse_kinematics_batch(fa).q)

    def clamp_to_limits(self, q: Any) -> FloatArray:
        """Joint angles clipped into their limits [rad]."""
        qa, batched = as_batch_array("q", q, (6, 3))
        out = np.clip(qa, self._lower, self._upper)
        return out if batched else out[0]

    # ------------------------------------------------------------------ stances, workspace
    def neutral_feet_in_body(
        self, height: float = NOMINAL_BODY_HEIGHT, reach: float | None = None
    ) -> FloatArray:
        """(6, 3) nominal foot positions in the body frame, on flat ground ``height`` below.

        Each foot lies along its leg's mount yaw, ``reach`` [m] from the coxa axis
        (default: coxa + femur).
        """
        h = finite_scalar("height", height, positive=True)
        out = np.empty((6, 3))
        for i, leg in enumerate(self.geometry.legs):
            r = (
                leg.coxa + leg.femur
                if reach is None
                else finite_scalar("reach", reach, positive=True)
            )
            m = leg.mount_position
            out[i] = (
                m[0] + r * math.cos(leg.mount_yaw),
                m[1] + r * math.sin(leg.mount_yaw),
                -h,
            )
        out.setflags(write=False)
        return out

    def neutral_configuration(self, height: float = NOMINAL_BODY_HEIGHT) -> FloatArray:
        """(6, 3) joint angles of the neutral stance at ``height`` [m]; raises if unreachable.

        Computed once per height (a numerical IK for non-analytic legs); a fresh copy each call.
        """
        feet = self.neutral_feet_in_body(height)
        key = float(height)
        if key in self._neutral:
            return self._neutral[key].copy()
        if not self.analytic:
            q0 = np.clip(np.zeros((6, 3)), self._lower, self._upper)
            q, status = self._pin.inverse(feet, q0)
            sol = _solution(q, status, "numerical")
        else:
            sol = self.inverse_kinematics_in_body(feet)
        if not sol.all_reachable:
            raise InvalidInputError(
                f"no neutral stance at height {height} m: legs {np.flatnonzero(~sol.reachable)} "
                f"are {[sol.reasons[i] for i in np.flatnonzero(~sol.reachable)]}"
            )
        self._neutral[key] = sol.q.copy()
        return sol.q

    def sample_workspace(
        self, leg: int, n: int, rng: np.random.Generator | int | None = None
    ) -> FloatArray:
        """(n, 3) foot positions in the body frame reachable by ``leg``: FK of uniform joints."""
        if not 0 <= int(leg) < 6:
            raise InvalidInputError(f"leg must be an index 0..5, got {leg}")
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        q = np.broadcast_to(self.neutral_configuration(), (n, 6, 3)).copy()
        q[:, leg] = gen.uniform(self._lower[leg], self._upper[leg], size=(n, 3))
        return self.foot_positions_batch(q)[:, leg]


def _six_by_three(name: str, value: Any) -> FloatArray:
    """A (6, 3) float64 array for the compiled scalar kinematics, cheaply on the hot path: a
    float64 ndarray of that shape as it is (the compiled passes test that it is finite), any
    other value through :func:`as_float_array`'s checks, with a message naming the argument."""
    if type(value) is np.ndarray and value.shape == (6, 3) and value.dtype == np.float64:
        return value
    return as_float_array(name, value, (6, 3))


def _fit_geometry(pmodel: PinocchioLegModel) -> HexapodGeometry:
    """The coxa-femur-tibia geometry closest to a Pinocchio model, read at q = 0."""
    o = pmodel.joint_origins(np.zeros((6, 3)))
    legs = []
    for i in range(6):
        c, f, t = (float(np.linalg.norm(o[i, j + 1] - o[i, j])) for j in range(3))
        d = o[i, 3] - o[i, 0]
        yaw = math.atan2(d[1], d[0])
        lengths = [max(v, 1e-6) for v in (c, f, t)]
        legs.append(
            LegGeometry(
                mount_position=tuple(o[i, 0]),
                mount_yaw=yaw,
                coxa=lengths[0],
                femur=lengths[1],
                tibia=lengths[2],
                lower=tuple(pmodel.lower[i]),
                upper=tuple(pmodel.upper[i]),
            )
        )
    mounts = o[:, 0]
    size = np.ptp(mounts, axis=0)
    return HexapodGeometry(
        legs=tuple(legs),
        body_length=max(float(size[0]), 0.05),
        body_width=max(float(size[1]), 0.05),
    )
