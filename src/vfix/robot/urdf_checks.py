"""Checks of a URDF and a home configuration that Pinocchio's parser lets through.

Pinocchio builds a model from a URDF no controller can use: no movable joint, a joint
whose lower limit is above its upper one, an ``<axis xyz="0 0 0"/>`` (a joint that moves
nothing: a different arm), a ``<mimic>`` tag (dropped: the mimicking joint becomes an
independent one). Each is refused here, once, when a :class:`~vfix.robot.RobotModel` is
built, naming the joint and what to change. A movable joint without ``<limit>`` it
refuses itself, naming the joint only on urdfdom's stderr ("does not contain a valid
URDF model"): :func:`check_urdf_xml` reads the XML first to name it.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from vfix.errors import RobotModelError
from vfix.robot.description import RobotDescription, joint_positions

#: How far the tip may lie off the shaft base frame's z axis [m] (rounding of a URDF).
TIP_OFF_AXIS_TOLERANCE_M = 1e-6


def coordinate_names(model: Any) -> list[str]:
    """The name of the joint of each coordinate of a Pinocchio ``model`` (nq == nv)."""
    names = [""] * model.nq
    for name, joint in zip(model.names[1:], model.joints[1:], strict=True):
        for k in range(joint.nq):
            names[joint.idx_q + k] = name
    return names


def check_joints(model: Any, urdf_path: Path) -> None:
    """Refuse a Pinocchio ``model`` of ``urdf_path`` with no movable joint, a zero axis,
    a lower limit above the upper one or a velocity limit <= 0.

    Raises:
        RobotModelError: Naming the URDF, the joint and the fix.
    """
    if model.nq == 0:
        raise RobotModelError(
            f"{urdf_path}: the URDF has no movable joint (all are fixed); vfix steers the "
            "instrument with revolute or prismatic joints: give the arm at least one, with "
            "limits"
        )
    for name, joint in zip(model.names[1:], model.joints[1:], strict=True):
        # Pinocchio keeps an unaligned axis as given, normalised unless its norm is 0 (or
        # underflows): such a joint moves nothing.
        axis = getattr(joint.extract(), "axis", None)
        if axis is not None and not abs(float(np.linalg.norm(axis)) - 1.0) < 1e-9:
            raise RobotModelError(
                f"{urdf_path}: joint {name!r} has axis {np.asarray(axis).tolist()}, which "
                'moves nothing; give its <axis xyz="..."/> a non-zero direction, e.g. '
                '"0 0 1"'
            )
    names = coordinate_names(model)
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    for i, name in enumerate(names):
        if not lower[i] <= upper[i]:
            raise RobotModelError(
                f"{urdf_path}: joint {name!r} has lower limit {lower[i]} above its upper "
                f"limit {upper[i]}; swap them in its <limit lower=... upper=...>"
            )
        if not model.velocityLimit[i] > 0:
            raise RobotModelError(
                f"{urdf_path}: joint {name!r} has velocity limit {model.velocityLimit[i]}; "
                "every joint needs a positive velocity limit in the URDF "
                "(<limit velocity=...> in rad/s, or m/s for a prismatic joint)"
            )


#: The ``<limit>`` attributes vfix needs of a revolute or prismatic joint: urdfdom
#: refuses a limit without ``velocity`` or ``effort``, and defaults a missing ``lower`` or
#: ``upper`` to 0 (a joint locked at 0 that the filter could never move).
LIMIT_ATTRIBUTES = ("lower", "upper", "velocity", "effort")


def check_urdf_xml(urdf_path: Path) -> None:
    """Refuse, before Pinocchio reads ``urdf_path``, a revolute or prismatic joint whose
    ``<limit>`` is missing or lacks one of :data:`LIMIT_ATTRIBUTES`, and a ``<mimic>``
    joint (Pinocchio drops the tag: the joint would be commanded on its own).

    Raises:
        RobotModelError: Naming the URDF, the joint and the fix.
    """
    try:
        root = ET.parse(urdf_path).getroot()
    except (OSError, ET.ParseError) as e:
        raise RobotModelError(f"could not read URDF {urdf_path} as XML: {e}") from e
    for joint in root.findall("joint"):  # not <transmission>'s <joint> children
        name, kind = joint.get("name"), joint.get("type")
        limit = joint.find("limit")
        if kind in ("revolute", "prismatic"):
            missing = [a for a in LIMIT_ATTRIBUTES if limit is None or limit.get(a) is None]
            if missing:
                units = "m, m/s and N" if kind == "prismatic" else "rad, rad/s and N m"
                what = "no <limit>" if limit is None else f"a <limit> without {missing}"
                raise RobotModelError(
                    f"{urdf_path}: {kind} joint {name!r} has {what}; vfix needs the range and "
                    f'speed of every movable joint: give it <limit lower="..." upper="..." '
                    f'velocity="..." effort="..."/> (in {units}; URDF requires the effort, '
                    "vfix does not use it)"
                )
        mimic = joint.find("mimic")
        if mimic is not None:
            raise RobotModelError(
                f"{urdf_path}: joint {name!r} mimics joint "
                f"{mimic.get('joint')!r}; vfix does not support coupled joints: remove the "
                "<mimic> tag (the joint is then commanded on its own) or make the joint "
                "fixed"
            )


def check_tip_on_shaft_axis(model: Any, description: RobotDescription, q: np.ndarray) -> float:
    """Refuse a tip frame off the shaft base frame's z axis at ``q`` [rad] (by more than
    :data:`TIP_OFF_AXIS_TOLERANCE_M`): the RCM holds that axis through the trocar, and a
    tip 10 mm beside it was accepted, its shaft then 6-13 mm off the trocar with status OK.
    A tip at the shaft base frame's origin (a shaft of no length) is refused too.

    Returns:
        The tip's coordinate along that axis [m] (the shaft's signed length).

    Raises:
        RobotModelError: Naming both frames, the offset and what to change.
    """
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    # The link frames (a joint may share a link's name; the scene's bodies are the links).
    shaft = data.oMf[model.getFrameId(description.shaft_base_frame, pin.FrameType.BODY)]
    tip = data.oMf[model.getFrameId(description.tip_frame, pin.FrameType.BODY)]
    x, y, z = shaft.rotation.T @ (tip.translation - shaft.translation)
    off = float(np.hypot(x, y))
    where = f"robot description {description.name!r}"
    if off > TIP_OFF_AXIS_TOLERANCE_M:
        raise RobotModelError(
            f"{where}: the tip frame "
            f"{description.tip_frame!r} is {off * 1e3:.3f} mm off the z axis of the shaft "
            f"base frame {description.shaft_base_frame!r}; the shaft runs along that axis "
            "through the trocar, so put the tip on it (the frames' origins in the URDF) or "
            "name frames on the shaft"
        )
    if not abs(z) > TIP_OFF_AXIS_TOLERANCE_M:  # no length: no axis, no insertion range
        raise RobotModelError(
            f"{where}: the tip frame {description.tip_frame!r} is at the origin of the "
            f"shaft base frame {description.shaft_base_frame!r} (the shaft has no length); "
            "name as shaft_base_frame a link at the shaft's proximal end, the tip at its "
            "distal end"
        )
    return float(z)


def check_home(home: object, model: Any, description: RobotDescription) -> None:
    """Refuse a ``home`` configuration of ``description`` that is not one finite position
    per coordinate of its Pinocchio ``model``, within the joint limits (a start no
    controller accepts).

    Raises:
        RobotModelError: Naming the description, the joint, the value and its limits.
    """
    where, urdf = f"robot description {description.name!r}", description.urdf_path
    q = joint_positions(home, f"{where}: home_q")
    names = coordinate_names(model)
    if q.shape != (model.nq,):
        raise RobotModelError(
            f"{where}: home_q has {q.size} values but the URDF {urdf} has {model.nq} "
            f"joints {names}; give one position per joint (home_q_rad in robot.toml)"
        )
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    for i, name in enumerate(names):
        if not lower[i] <= q[i] <= upper[i]:
            raise RobotModelError(
                f"{where}: home_q[{i}] = {q[i]} of joint {name!r} is outside its limits "
                f"[{lower[i]}, {upper[i]}] (URDF {urdf}); put the home configuration "
                "(home_q_rad in robot.toml) within the joint limits"
            )


__all__ = [
    "LIMIT_ATTRIBUTES",
    "check_home",
    "check_joints",
    "check_tip_on_shaft_axis",
    "check_urdf_xml",
    "coordinate_names",
]
