"""vfix: customizable virtual fixtures for minimally invasive surgical robots."""

from vfix.errors import (
    InvalidInputError,
    RobotModelError,
    VfixError,
)
from vfix.robot import CapsuleSpec, RobotDescription, RobotModel

__version__ = "0.1.0"

__all__ = [
    "CapsuleSpec",
    "InvalidInputError",
    "RobotDescription",
    "RobotModel",
    "RobotModelError",
    "VfixError",
    "__version__",
]
