"""A fixture from the points marked live, refused where the arm already is."""

from __future__ import annotations

import numpy as np

from vfix.distance import DistanceEngine
from vfix.errors import FixtureOnArmError
from vfix.fixtures import Fixture, FixtureSet
from vfix.robot import RobotModel


def fixture_from_marks(
    marks: list[np.ndarray],
    name: str,
    *,
    merge_radius_m: float,
    inflation: float,
    fk: RobotModel,
    q: np.ndarray,
) -> Fixture:
    """The fixture of ``marks`` (merged, hulled, inflated), checked against the arm at
    ``q`` [rad] (``fk`` is updated there).

    Raises:
        DegenerateHullError: The marks span no hull.
        FixtureOnArmError: A capsule of the arm is inside it: the controller could only
            push the arm out, and what the surgeon marked is around the tip, not on it.
    """
    fixture = Fixture.from_points(
        np.array(marks).reshape(-1, 3), merge_radius=merge_radius_m, inflation=inflation,
        name=name,
    )  # fmt: skip
    fk.update(q)
    d = (
        DistanceEngine(FixtureSet([fixture]), "coal")
        .query(fk.capsule_segments(), fk.capsule_radii)
        .distance[:, 0]
    )
    s = int(np.argmin(d))
    if d[s] <= 0.0:
        raise FixtureOnArmError(
            f"fixture {name!r} would contain the {fk.description.capsules[s].name} "
            f"({-d[s] * 1e3:.1f} mm inside): move the instrument out of the marked region "
            "and close it again (the marks are kept)"
        )
    return fixture
