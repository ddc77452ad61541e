"""The one typed layer over Pinocchio: a fixed-base leg model, its FK, Jacobians and numerical IK."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from hexplan._validation import FloatArray, StatusArray
from hexplan.errors import URDFError
from hexplan.model.kinematics import ReachStatus
from hexplan.model.urdf import LegChain

__all__ = ["PinocchioLegModel"]


class PinocchioLegModel:
    """Pinocchio model of the robot with the body as fixed root, indexed by (leg, joint)."""

    def __init__(self, model: Any, legs: list[LegChain]) -> None:
        self.model = model
        self.data = model.createData()
        idx_q = np.zeros((6, 3), dtype=np.intp)
        idx_v = np.zeros((6, 3), dtype=np.intp)
        joint_ids = np.zeros((6, 3), dtype=np.intp)
        for i, leg in enumerate(legs):
            for j, name in enumerate(leg.joints):
                if not model.existJointName(name):
                    raise URDFError(f"joint {name!r} is missing from the Pinocchio model")
                jid = model.getJointId(name)
                joint = model.joints[jid]
                if joint.nq != 1:
                    raise URDFError(f"joint {name!r} has {joint.nq} coordinates; expected 1")
                idx_q[i, j], idx_v[i, j], joint_ids[i, j] = joint.idx_q, joint.idx_v, jid
        self.idx_q, self.idx_v, self.joint_ids = idx_q, idx_v, joint_ids
        self.foot_ids = []
        for leg in legs:
            if not model.existFrame(leg.foot):
                raise URDFError(f"foot frame {leg.foot!r} is missing from the Pinocchio model")
            self.foot_ids.append(model.getFrameId(leg.foot))
        self.lower = np.asarray(model.lowerPositionLimit)[idx_q]
        self.upper = np.asarray(model.upperPositionLimit)[idx_q]
        self._q = pin.neutral(model)

    @classmethod
    def from_xml(cls, urdf_text: str, legs: list[LegChain]) -> PinocchioLegModel:
        try:
            model = pin.buildModelFromXML(urdf_text)
        except (RuntimeError, ValueError) as e:
            raise URDFError(f"Pinocchio could not build a model from the URDF: {e}") from e
        return cls(model, legs)

    def full_q(self, q: FloatArray) -> FloatArray:
        qf: FloatArray = self._q.copy()
        qf[self.idx_q] = q
        return qf

    def foot_positions(self, q: FloatArray) -> FloatArray:
        """(6, 3) joint angles [rad] → (6, 3) feet in the body frame [m]."""
        pin.framesForwardKinematics(self.model, self.data, self.full_q(q))
        return np.array([self.data.oMf[f].translation for f in self.foot_ids])

    def joint_origins(self, q: FloatArray) -> FloatArray:
        """(6, 3) joint angles → (6, 4, 3): coxa, femur, tibia joint origins and foot [m]."""
        pin.framesForwardKinematics(self.model, self.data, self.full_q(q))
        out = np.empty((6, 4, 3))
        for i in range(6):
            for j in range(3):
                out[i, j] = self.data.oMi[int(self.joint_ids[i, j])].translation
            out[i, 3] = self.data.oMf[self.foot_ids[i]].translation
        return out

    def jacobians(self, q: FloatArray) -> FloatArray:
        """(6, 3) joint angles → (6, 3, 3) d foot (body frame) / d (coxa, femur, tibia)."""
        qf = self.full_q(q)
        pin.computeJointJacobians(self.model, self.data, qf)
        pin.updateFramePlacements(self.model, self.data)
        out = np.empty((6, 3, 3))
        for i, fid in enumerate(self.foot_ids):
            J = pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)
            out[i] = J[:3, self.idx_v[i]]
        return out

    def inverse(
        self,
        feet: FloatArray,
        q_init: FloatArray,
        *,
        max_iterations: int = 200,
        tolerance: float = 1e-7,  # [m]
        damping: float = 1e-4,  # [m] damped least squares λ
    ) -> tuple[FloatArray, StatusArray]:
        """Damped least squares per leg, iterates clamped to the joint limits.

        Returns (q (6, 3) within limits, status (6,)); a leg whose foot error stays above
        ``tolerance`` is NOT_CONVERGED.
        """
        q = np.clip(q_init, self.lower, self.upper)
        lam2 = damping**2
        eye = np.eye(3)
        for _ in range(max_iterations):
            err = feet - self.foot_positions(q)
            if np.all(np.linalg.norm(err, axis=1) < tolerance):
                break
            J = self.jacobians(q)
            JJt = J @ np.swapaxes(J, 1, 2) + lam2 * eye
            dq = np.einsum("lji,lj->li", J, np.linalg.solve(JJt, err[..., None])[..., 0])
            q = np.clip(q + dq, self.lower, self.upper)
        err = np.linalg.norm(feet - self.foot_positions(q), axis=1)
        status = np.where(err < 10 * tolerance, ReachStatus.REACHABLE, ReachStatus.NOT_CONVERGED)
        return q, status.astype(np.int8)
