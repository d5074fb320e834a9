"""Robot model: URDF -> Pinocchio, collision capsules, RCM geometry and Jacobian."""

from vfix.robot.capsule import SHAFT_CAPSULE_NAME, CapsuleSpec
from vfix.robot.description import RobotDescription, panda_lap_description
from vfix.robot.ik import IKResult, solve_tip_ik
from vfix.robot.model import RobotModel
from vfix.robot.rcm import rcm_error_and_jacobian

__all__ = [
    "SHAFT_CAPSULE_NAME",
    "CapsuleSpec",
    "IKResult",
    "RobotDescription",
    "RobotModel",
    "panda_lap_description",
    "rcm_error_and_jacobian",
    "solve_tip_ik",
]
