"""Checks that a description's frames and shaft capsule are what vfix models: links, and
a rigid, straight instrument.

vfix holds the shaft base frame's z axis through the trocar, keeps the trocar between
that frame's origin and the tip along it (``InsertionLimits``, from
:attr:`~vfix.robot.RobotModel.tip_along_shaft_m`), and measures the instrument's
collisions with the capsule named ``shaft``, rigid in its frame, whose end it takes as
the tip. Each of these was accepted when untrue, and then broke silently:

- a movable joint between the shaft base and the tip (a wrist, a telescoping shaft): the
  QP filter steered it, and the shaft left the trocar by 3.6 mm or the tip went 15 mm
  into an organ, every cycle status OK;
- a shaft capsule ending 150 mm short of the tip, or pointing away from it: the tip went
  15 mm into a protected box, the judge counting no collision;
- a joint's name as a frame (a Pinocchio frame, but no MuJoCo body): the scene failed
  with a bare ``KeyError`` or "'NoneType' object has no attribute 'add_geom'".

Each is refused when a :class:`~vfix.robot.RobotModel` is built, naming the frame,
joint or capsule and the fix.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vfix.errors import RobotModelError
from vfix.robot.capsule import SHAFT_CAPSULE_NAME
from vfix.robot.description import RobotDescription
from vfix.robot.urdf_checks import check_tip_on_shaft_axis

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)  # pinocchio's hppfcl notice
    import pinocchio as pin

#: How far the shaft capsule's ends may lie from the shaft base and the tip [m]
#: (rounding of a URDF and a robot.toml written by hand to the micrometre).
SHAFT_CAPSULE_TOLERANCE_M = 1e-6


@dataclass(frozen=True)
class InstrumentFrames:
    """The Pinocchio frame ids of a checked description (:func:`instrument_frames`).

    Attributes:
        tip, shaft_base: The tip's and the shaft base's link frames.
        capsules: Each capsule's link frame, in ``description.capsules`` order.
        tip_along_shaft_m: The tip's coordinate on the shaft base frame's z axis [m].
    """

    tip: int
    shaft_base: int
    capsules: tuple[int, ...]
    tip_along_shaft_m: float


def instrument_frames(model: Any, description: RobotDescription, q: np.ndarray) -> InstrumentFrames:
    """Check every frame ``description`` names against its Pinocchio ``model`` at ``q``
    [rad] (any ``q``: what is checked is rigid): each a link, the tip fixed on the shaft
    base frame's z axis, the shaft capsule from that frame's origin to the tip.

    Raises:
        RobotModelError: Naming the description, the frame, joint or capsule and the fix.
    """
    urdf = description.urdf_path
    tip = link_frame_id(model, description.tip_frame, "tip_frame", urdf)
    shaft = link_frame_id(model, description.shaft_base_frame, "shaft_base_frame", urdf)
    capsules = tuple(
        link_frame_id(model, c.frame, f"capsule {c.name!r}: frame", urdf)
        for c in description.capsules
    )
    joints = joints_between(model, shaft, tip)
    if joints:
        raise RobotModelError(
            f"robot description {description.name!r}: joint(s) {joints} move the tip frame "
            f"{description.tip_frame!r} relative to the shaft base frame "
            f"{description.shaft_base_frame!r}; vfix models a rigid straight instrument "
            "(the shaft capsule is fixed in the shaft base frame, and the trocar and "
            "insertion limits hold the tip fixed on that frame's z axis), so it would "
            "steer them with the shaft off the trocar. For a wristed instrument, name as "
            "tip_frame a link at the shaft's end (the wrist centre), fixed to the shaft "
            "base, and end the shaft capsule there; joints after the tip are allowed"
        )
    along = check_tip_on_shaft_axis(model, description, q)
    index = [c.name for c in description.capsules].index(SHAFT_CAPSULE_NAME)
    _check_shaft_capsule(model, description, q, shaft, tip, capsules[index])
    return InstrumentFrames(tip, shaft, capsules, along)


def link_frame_id(model: Any, name: str, what: str, urdf_path: Path) -> int:
    """The id of the link (body) frame ``name`` of ``model``, or RobotModelError naming
    ``what`` and the links. Only links: the MuJoCo scene's bodies are the URDF's links,
    and a joint's frame (valid in Pinocchio) is none of them.
    """
    body = pin.FrameType.BODY
    if model.existFrame(name, body):
        return int(model.getFrameId(name, body))
    links = [f.name for f in model.frames if f.type == body]
    hint = ""
    if model.existFrame(name):  # a joint's (or a fixed joint's) frame: name its child link
        joint = model.getFrameId(name)
        children = [f.name for f in model.frames if f.type == body and f.parentFrame == joint]
        hint = " but a joint's" + (f"; its child link is {children[0]!r}" if children else "")
    raise RobotModelError(
        f"{urdf_path}: {what} {name!r} is not a link of the URDF{hint}; vfix places the "
        f"tip, the shaft base and the capsules on links: name one of {links}"
    )


def joints_between(model: Any, frame_a: int, frame_b: int) -> list[str]:
    """Names of the joints that move frame ``frame_b`` relative to ``frame_a`` (those
    that move exactly one of them), from the root outwards; empty when they are rigid.
    """
    a, b = (set(model.supports[model.frames[f].parentJoint]) for f in (frame_a, frame_b))
    return [str(model.names[j]) for j in sorted(a ^ b)]


def _check_shaft_capsule(
    model: Any, description: RobotDescription, q: np.ndarray, shaft: int, tip: int, frame: int
) -> None:
    """Refuse a shaft capsule not rigid with the shaft base, or whose segment is not the
    shaft base frame's origin to the tip (within :data:`SHAFT_CAPSULE_TOLERANCE_M`).
    """
    capsule = next(c for c in description.capsules if c.name == SHAFT_CAPSULE_NAME)
    where = f"robot description {description.name!r}: capsule {SHAFT_CAPSULE_NAME!r}"
    joints = joints_between(model, shaft, frame)
    if joints:
        raise RobotModelError(
            f"{where} is on frame {capsule.frame!r}, which joint(s) {joints} move relative "
            f"to the shaft base frame {description.shaft_base_frame!r}; the shaft is rigid: "
            f"put its capsule on {description.shaft_base_frame!r} (or a link fixed to it)"
        )
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    placement = data.oMf[frame]
    # The shaft base frame's origin and the tip's, in the capsule's frame.
    expected = [
        placement.rotation.T @ (data.oMf[f].translation - placement.translation)
        for f in (shaft, tip)
    ]
    given = (capsule.p_from_in_frame, capsule.p_to_in_frame)
    off = max(float(np.linalg.norm(g - e)) for g, e in zip(given, expected, strict=True))
    if off > SHAFT_CAPSULE_TOLERANCE_M:
        raise RobotModelError(
            f"{where} has from_m = {_rounded(given[0])}, to_m = {_rounded(given[1])} in frame "
            f"{capsule.frame!r}; it must run along the instrument from the origin of the "
            f"shaft base frame {description.shaft_base_frame!r} to the tip frame "
            f"{description.tip_frame!r} (vfix measures the instrument's collisions with it "
            f"and takes its end as the tip): set from_m = {_rounded(expected[0])}, to_m = "
            f"{_rounded(expected[1])} (an end is {off * 1e3:.3f} mm off)"
        )


def _rounded(v: np.ndarray) -> list[float]:
    """``v`` [m] to the micrometre's rounding, as robot.toml would write it (no -0.0)."""
    return [round(float(x), 9) + 0.0 for x in v]


__all__ = [
    "SHAFT_CAPSULE_TOLERANCE_M",
    "InstrumentFrames",
    "instrument_frames",
    "joints_between",
    "link_frame_id",
]
