"""The one error hierarchy of vfix.

Every error the library raises is a :class:`VfixError`. Errors about bad values are also
``ValueError`` (and lookups of unknown names also ``KeyError``) so callers that already
catch the built-in types keep working. Messages say what was wrong and how to fix it.
"""

from __future__ import annotations


class VfixError(Exception):
    """Base class of every error raised by vfix."""


class InvalidInputError(VfixError, ValueError):
    """An argument has the wrong shape, type, or a non-finite or out-of-range value."""


class FixtureError(VfixError):
    """Base class of errors about virtual fixtures and fixture sets."""


class DegenerateHullError(FixtureError, ValueError):
    """The points do not span a 3-D convex hull (too few, coplanar or collinear)."""


class MarkingError(FixtureError, ValueError):
    """Marking left too few marks for a hull, or marks that do not cover their organ."""


class DuplicateFixtureError(FixtureError, ValueError):
    """A fixture with this name is already in the set."""


class UnknownFixtureError(FixtureError, KeyError):
    """No fixture with this name is in the set."""

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0]) if self.args else ""


class FixtureOnArmError(FixtureError, ValueError):
    """A fixture built while the arm is there would contain part of it."""


class FixtureFileError(FixtureError, ValueError):
    """A fixture file is missing, corrupt, truncated, or of an unknown version."""


class MeshError(VfixError, ValueError):
    """An organ mesh cannot be used: base class of the mesh input errors below."""


class MeshFileError(MeshError):
    """A mesh file is missing, unreadable, or of a format trimesh cannot read."""


class MeshNotWatertightError(MeshError):
    """A mesh has holes, open edges or inconsistent winding: it encloses no volume."""


class DegenerateMeshError(MeshError):
    """A mesh has NaN/inf vertices, too few faces, or (almost) zero volume."""


class RobotModelError(VfixError, ValueError):
    """A robot description (URDF, frames, capsules) is missing or inconsistent."""


class UnknownBackendError(VfixError, ValueError):
    """A backend, solver or controller name is not one of the known names."""


class BackendNotInstalledError(VfixError, ImportError):
    """An optional backend was asked for but its package is not installed."""


class DistanceError(VfixError):
    """A distance backend failed on a query."""


class ControllerError(VfixError):
    """A controller could not be built or could not produce a command."""


class ScenarioError(VfixError, ValueError):
    """A scenario file is malformed: names the key and what was expected."""


class SimulationError(VfixError):
    """The MuJoCo scene could not be built or stepped."""


class InvalidStartError(SimulationError):
    """The task would start from a state no result can be valid from: an arm capsule
    inside a protected organ or a fixture, the shaft off the trocar, a joint beyond its
    limits. Names the pair or joint and the numbers.
    """


class WorkerLostError(VfixError):
    """A task's worker process died more often than the pool retries it."""


class ViewerError(VfixError):
    """The browser viewer cannot run (viser missing, a run directory incomplete), or a
    page action failed with an error that is not a :class:`VfixError` (wrapped, typed).
    """


__all__ = [
    "BackendNotInstalledError",
    "ControllerError",
    "DegenerateHullError",
    "DegenerateMeshError",
    "DistanceError",
    "DuplicateFixtureError",
    "FixtureError",
    "FixtureFileError",
    "FixtureOnArmError",
    "InvalidInputError",
    "InvalidStartError",
    "MarkingError",
    "MeshError",
    "MeshFileError",
    "MeshNotWatertightError",
    "RobotModelError",
    "ScenarioError",
    "SimulationError",
    "UnknownBackendError",
    "UnknownFixtureError",
    "VfixError",
    "ViewerError",
    "WorkerLostError",
]
