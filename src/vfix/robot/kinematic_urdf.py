"""A URDF's kinematics and inertials without its geometry, for the libraries that load it.

vfix's collision geometry is the description's capsules (``robot.toml``); a URDF's
``<collision>`` and ``<visual>`` meshes are never used. Most robot descriptions carry
them as ``package://`` paths, ASCII STL or ``.dae`` files, which MuJoCo cannot open: the
scene of such a URDF failed to compile ("Error opening file 'package:/six/meshes/l2.stl'")
though nothing in it needed the meshes. A loader given :func:`kinematic_urdf`'s text (the
MuJoCo scene, :func:`vfix.sim.scene_spec.robot_spec`) never opens them.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from vfix.errors import RobotModelError

#: The elements of a ``<link>`` that :func:`kinematic_urdf` drops.
GEOMETRY_TAGS = ("collision", "visual")


def kinematic_urdf(urdf_path: str | Path) -> str:
    """The text of the URDF ``urdf_path`` without the :data:`GEOMETRY_TAGS` of its links
    (links, joints, limits, inertials and any ``<mujoco>`` tag kept as they are).

    Raises:
        RobotModelError: The file cannot be read as XML (named).
    """
    try:
        root = ET.parse(urdf_path).getroot()
    except (OSError, ET.ParseError) as e:
        raise RobotModelError(f"could not read URDF {urdf_path} as XML: {e}") from e
    for link in root.findall("link"):
        for element in [child for child in link if child.tag in GEOMETRY_TAGS]:
            link.remove(element)
    return ET.tostring(root, encoding="unicode")


__all__ = ["GEOMETRY_TAGS", "kinematic_urdf"]
