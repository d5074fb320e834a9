"""vfix: customizable virtual fixtures for minimally invasive surgical robots.

Data flow: marked points -> :class:`Fixture` (merged key points, inflated convex hull) ->
:class:`FixtureSet` -> :class:`DistanceEngine` (capsules of the arm vs fixtures) ->
a controller (:class:`APFController`, :class:`QPFilter`, :class:`PlacoController`) ->
joint velocities and a master force; :func:`run_episode` closes the loop in MuJoCo.
"""

from vfix import errors
from vfix.control import (
    CONTROLLER_NAMES,
    APFController,
    APFParams,
    ControlDiagnostics,
    Controller,
    ControlOutput,
    ControlStatus,
    PlacoController,
    PlacoParams,
    QPFilter,
    QPFilterParams,
    make_controller,
)
from vfix.distance import ClosestPairs, DistanceEngine
from vfix.errors import (
    DegenerateHullError,
    DuplicateFixtureError,
    FixtureError,
    FixtureFileError,
    InvalidInputError,
    NoSolutionFound,
    RobotModelError,
    ScenarioError,
    SimulationError,
    UnknownBackendError,
    UnknownFixtureError,
    VfixError,
)
from vfix.fixtures import CoverageReport, Fixture, FixtureSet, coverage, merge_points
from vfix.fixtures.marking import MarkedPoints, simulate_marking
from vfix.geometry import Box, Capsule, ConvexHull, ConvexMesh, Ellipsoid, Sphere
from vfix.robot import (
    CapsuleSpec,
    RobotDescription,
    RobotModel,
    panda_lap_description,
    solve_tip_ik,
)
from vfix.scenarios import load_scenario, shipped_scenarios
from vfix.sim import compute_metrics, run_episode

__version__ = "0.1.0"

__all__ = [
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
    "DistanceEngine",
    "DuplicateFixtureError",
    "Ellipsoid",
    "Fixture",
    "FixtureError",
    "FixtureFileError",
    "FixtureSet",
    "InvalidInputError",
    "MarkedPoints",
    "NoSolutionFound",
    "PlacoController",
    "PlacoParams",
    "QPFilter",
    "QPFilterParams",
    "RobotDescription",
    "RobotModel",
    "RobotModelError",
    "ScenarioError",
    "SimulationError",
    "Sphere",
    "UnknownBackendError",
    "UnknownFixtureError",
    "VfixError",
    "__version__",
    "compute_metrics",
    "coverage",
    "errors",
    "load_scenario",
    "make_controller",
    "merge_points",
    "panda_lap_description",
    "run_episode",
    "shipped_scenarios",
    "simulate_marking",
    "solve_tip_ik",
]
