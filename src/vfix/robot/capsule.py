"""Collision capsules attached to robot frames."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vfix._numbers import finite_vector, is_real
from vfix.errors import RobotModelError

SHAFT_CAPSULE_NAME = "shaft"


@dataclass(frozen=True)
class CapsuleSpec:
    """A capsule rigidly attached to a robot frame.

    Attributes:
        name: Unique capsule name (``"shaft"`` marks the instrument shaft).
        frame: Name of the URDF link/frame the capsule moves with.
        p_from_in_frame: Axis start point in the frame [m], shape (3,).
        p_to_in_frame: Axis end point in the frame [m], shape (3,).
        radius: Capsule radius [m], > 0.
    """

    name: str
    frame: str
    p_from_in_frame: np.ndarray
    p_to_in_frame: np.ndarray
    radius: float

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name):
            raise RobotModelError(f"a capsule name must be a non-empty string, got {self.name!r}")
        if not (isinstance(self.frame, str) and self.frame):
            raise RobotModelError(
                f"capsule {self.name!r}: frame must be the name of a URDF link or frame "
                f"(a non-empty string), got {self.frame!r}"
            )
        for label in ("p_from_in_frame", "p_to_in_frame"):
            what = f"capsule {self.name!r}: {label}"
            value = finite_vector(getattr(self, label), what, error=RobotModelError)
            value.setflags(write=False)
            object.__setattr__(self, label, value)
        if not (is_real(self.radius) and np.isfinite(self.radius) and self.radius > 0.0):
            raise RobotModelError(
                f"capsule {self.name!r}: radius must be a positive number of metres, "
                f"got {self.radius!r}"
            )
