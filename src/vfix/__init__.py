"""vfix: customizable virtual fixtures for minimally invasive surgical robots.

Data flow: marked points -> :class:`Fixture` (merged key points, inflated convex hull) ->
:class:`FixtureSet` -> :class:`DistanceEngine` (capsules of the arm vs fixtures) ->
a controller (:class:`APFController`, :class:`QPFilter`, :class:`PlacoController`) ->
joint velocities and a master force; :func:`run_episode` closes the loop in MuJoCo.

``import vfix`` is light: each name below loads its subpackage on first use (PEP 562),
so fixtures, distances and the robot model never pull in MuJoCo, placo or matplotlib.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from typing import Any

from vfix import errors
from vfix._kernel_cache import refresh_kernel_cache
from vfix.errors import *  # noqa: F403  (the error hierarchy, vfix.errors.__all__)

__version__ = "0.1.0"

# Offscreen rendering on machines without a display: MuJoCo reads this when it is first
# imported, which may be before vfix.sim is (a user's script, a test).
os.environ.setdefault("MUJOCO_GL", "egl")

# Before any compiled kernel loads: none may run code cached from older sources.
refresh_kernel_cache(Path(__file__).parent)

#: Public name -> the module that defines it, imported when the name is first used.
_LAZY = {
    name: module
    for module, names in {
        "vfix.control": "CONTROLLER_NAMES APFController APFParams ControlDiagnostics Controller "
        "ControlOutput ControlStatus PlacoController PlacoParams QPFilter QPFilterParams "
        "make_controller",
        "vfix.distance": "ClosestPairs DistanceEngine",
        "vfix.fixtures": "CoverageReport Fixture FixtureGroup FixtureMotion FixtureSet "
        "ProtectionReport coverage from_mesh merge_points protection_report",
        "vfix.fixtures.marking": "MarkedPoints simulate_marking",
        "vfix.geometry": "Box Capsule ConvexHull ConvexMesh Ellipsoid Sphere TriangleMesh",
        "vfix.robot": "CapsuleSpec RobotDescription RobotModel panda_lap_description solve_tip_ik",
        "vfix.scenarios": "load_scenario shipped_scenarios",
        "vfix.sim": "compute_metrics run_episode",
    }.items()
    for name in names.split()
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'vfix' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = sorted(  # constants first, then by name
    ["__version__", "errors", *errors.__all__, *_LAZY],
    key=lambda n: (not n.isupper(), n),
)
