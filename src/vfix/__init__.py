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
from typing import Any

from vfix import errors
from vfix.errors import (
    DegenerateHullError,
    DegenerateMeshError,
    DuplicateFixtureError,
    FixtureError,
    FixtureFileError,
    InvalidInputError,
    InvalidStartError,
    MarkingError,
    MeshError,
    MeshFileError,
    MeshNotWatertightError,
    RobotModelError,
    ScenarioError,
    SimulationError,
    UnknownBackendError,
    UnknownFixtureError,
    VfixError,
)

__version__ = "0.1.0"

# Offscreen rendering on machines without a display: MuJoCo reads this when it is first
# imported, which may be before vfix.sim is (a user's script, a test).
os.environ.setdefault("MUJOCO_GL", "egl")

#: Public name -> the module that defines it, imported when the name is first used.
_LAZY = {
    **dict.fromkeys(
        (
            "CONTROLLER_NAMES",
            "APFController",
            "APFParams",
            "ControlDiagnostics",
            "Controller",
            "ControlOutput",
            "ControlStatus",
            "PlacoController",
            "PlacoParams",
            "QPFilter",
            "QPFilterParams",
            "make_controller",
        ),
        "vfix.control",
    ),
    **dict.fromkeys(("ClosestPairs", "DistanceEngine"), "vfix.distance"),
    **dict.fromkeys(
        (
            "CoverageReport",
            "Fixture",
            "FixtureGroup",
            "FixtureMotion",
            "FixtureSet",
            "ProtectionReport",
            "coverage",
            "from_mesh",
            "merge_points",
            "protection_report",
        ),
        "vfix.fixtures",
    ),
    **dict.fromkeys(("MarkedPoints", "simulate_marking"), "vfix.fixtures.marking"),
    **dict.fromkeys(
        ("Box", "Capsule", "ConvexHull", "ConvexMesh", "Ellipsoid", "Sphere", "TriangleMesh"),
        "vfix.geometry",
    ),
    **dict.fromkeys(
        ("CapsuleSpec", "RobotDescription", "RobotModel", "panda_lap_description", "solve_tip_ik"),
        "vfix.robot",
    ),
    **dict.fromkeys(("load_scenario", "shipped_scenarios"), "vfix.scenarios"),
    **dict.fromkeys(("compute_metrics", "run_episode"), "vfix.sim"),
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


__all__ = [  # constants first, then by name
    "CONTROLLER_NAMES",
    "APFController",
    "APFParams",
    "Box",
    "Capsule",
    "CapsuleSpec",
    "ClosestPairs",
    "ControlDiagnostics",
    "ControlOutput",
    "ControlStatus",
    "Controller",
    "ConvexHull",
    "ConvexMesh",
    "CoverageReport",
    "DegenerateHullError",
    "DegenerateMeshError",
    "DistanceEngine",
    "DuplicateFixtureError",
    "Ellipsoid",
    "Fixture",
    "FixtureError",
    "FixtureFileError",
    "FixtureGroup",
    "FixtureMotion",
    "FixtureSet",
    "InvalidInputError",
    "InvalidStartError",
    "MarkedPoints",
    "MarkingError",
    "MeshError",
    "MeshFileError",
    "MeshNotWatertightError",
    "PlacoController",
    "PlacoParams",
    "ProtectionReport",
    "QPFilter",
    "QPFilterParams",
    "RobotDescription",
    "RobotModel",
    "RobotModelError",
    "ScenarioError",
    "SimulationError",
    "Sphere",
    "TriangleMesh",
    "UnknownBackendError",
    "UnknownFixtureError",
    "VfixError",
    "__version__",
    "compute_metrics",
    "coverage",
    "errors",
    "from_mesh",
    "load_scenario",
    "make_controller",
    "merge_points",
    "panda_lap_description",
    "protection_report",
    "run_episode",
    "shipped_scenarios",
    "simulate_marking",
    "solve_tip_ik",
]
