"""The robot model: geometry, URDF, Pinocchio model, forward and inverse kinematics, limits, and
leg odometry (the body's pose from the measured joints)."""

from hexplan.model.geometry import (
    JOINT_NAMES,
    LEG_NAMES,
    BodyPose,
    BodyPoses,
    HexapodGeometry,
    LegGeometry,
    rotation_from_rpy,
    rpy_from_rotation,
)
from hexplan.model.hexapod import NOMINAL_BODY_HEIGHT, Hexapod, IKSolution
from hexplan.model.kinematics import ReachStatus
from hexplan.model.odometry import LegOdometry
from hexplan.model.urdf import LegChain, discover_legs, write_urdf

__all__ = [
    "JOINT_NAMES",
    "LEG_NAMES",
    "NOMINAL_BODY_HEIGHT",
    "BodyPose",
    "BodyPoses",
    "Hexapod",
    "HexapodGeometry",
    "IKSolution",
    "LegChain",
    "LegGeometry",
    "LegOdometry",
    "ReachStatus",
    "discover_legs",
    "rotation_from_rpy",
    "rpy_from_rotation",
    "write_urdf",
]
