"""coverage(): fraction of the organ surface inside the fixture, worst miss, warning."""

from __future__ import annotations

import dataclasses
import itertools
import logging

import numpy as np
import pytest

from vfix.errors import InvalidInputError
from vfix.fixtures import CoverageReport, Fixture, coverage
from vfix.geometry import Box, ConvexHull, ConvexMesh, Sphere, rotation_from_quaternion

SIGNS = np.array(list(itertools.product([-1.0, 1.0], repeat=3)))
R = rotation_from_quaternion([0.8, 0.2, 0.4, -0.1])
ORGAN = Box([0.04, 0.03, 0.02], center_in_base=[0.3, 0.1, -0.05], R_base_shape=R)


def _marks_at_corners(organ: Box, seed: int = 0) -> np.ndarray:
    """Marks touched near each organ corner (the surgeon's key positions)."""
    rng = np.random.default_rng(seed)
    corners = organ.to_base(SIGNS * organ.half_extents)
    return np.vstack([c + rng.normal(scale=5e-4, size=(6, 3)) for c in corners])


def test_fixture_marked_at_the_corners_covers_the_organ(caplog):
    fx = Fixture.from_points(_marks_at_corners(ORGAN), merge_radius=0.005, name="box")
    with caplog.at_level(logging.WARNING, logger="vfix"):
        report = coverage(fx, ORGAN, n_samples=1500, seed=1)
    # 1500 surface samples and the box's 8 corners (which make the check exact).
    assert report == CoverageReport(fraction_inside=1.0, n_samples=1500 + 8, worst_outside_m=0.0)
    assert report.complete
    assert not caplog.records


def test_the_corners_make_the_box_check_exact():
    """A hull that misses one corner of the box by 1 mm is caught, however few surface
    samples fall there: the corner itself is tested."""
    corners = ORGAN.to_base(SIGNS * ORGAN.half_extents)
    centre = ORGAN.center_in_base
    short = corners.copy()
    short[0] += 0.001 * (centre - short[0]) / np.linalg.norm(centre - short[0])
    hull = ConvexHull.from_points(short)
    report = coverage(hull, ORGAN, n_samples=1, seed=0)
    assert not report.complete
    assert report.worst_outside_m == pytest.approx(0.001, rel=0.05)


def test_partial_coverage_reports_and_warns(caplog):
    half = Box([0.02, 0.03, 0.02], center_in_base=ORGAN.to_base([0.02, 0, 0]), R_base_shape=R)
    fx = Fixture.from_points(
        _marks_at_corners(half), merge_radius=0.005, inflation=1.1, name="half"
    )
    with caplog.at_level(logging.WARNING, logger="vfix"):
        report = coverage(fx, ORGAN, n_samples=2000)
    # The inflated half box spans x in [-0.002, 0.042] of the organ's [-0.04, 0.04]: about
    # half the surface is inside and the far face is 0.038 m out.
    assert 0.45 < report.fraction_inside < 0.6
    assert report.worst_outside_m == pytest.approx(0.038, abs=2e-3)
    assert not report.complete
    (record,) = caplog.records
    assert record.name == "vfix" and "half" in record.getMessage()


def test_worst_outside_for_a_sphere_around_a_cube():
    cube = ConvexHull.from_points(0.05 * SIGNS)
    ball = Sphere(0.07)  # pokes out of each face, hides behind the corners (0.0866 m)
    report = coverage(cube, ball, n_samples=4000, seed=3)
    exact = 0.07 - 0.05  # at the face centres
    assert 0.0 < report.fraction_inside < 0.5
    assert 0.95 * exact < report.worst_outside_m <= exact + 1e-12
    assert report.n_samples == 4000


def test_polyhedral_organs_test_their_corners_too():
    corners = ORGAN.to_base(SIGNS * ORGAN.half_extents)
    dented = corners.copy()
    dented[0] = corners[0] + 1e-4 * (ORGAN.center_in_base - corners[0])  # corner 0 left out
    hull = ConvexHull.from_points(dented)
    report = coverage(hull, ORGAN, n_samples=500)
    assert not report.complete and report.worst_outside_m > 0
    mesh = ConvexMesh(ORGAN.to_shape(corners), center_in_base=ORGAN.center_in_base, R_base_shape=R)
    assert not coverage(hull, mesh, n_samples=500).complete
    assert coverage(ConvexHull.from_points(corners).inflated(1.001), mesh, 500).complete


def test_same_seed_same_report_and_frozen():
    fx = Fixture.from_points(_marks_at_corners(ORGAN), merge_radius=0.005, inflation=1.0, name="b")
    a = coverage(fx, Sphere(0.035, center_in_base=ORGAN.center_in_base), seed=4)
    assert a == coverage(fx, Sphere(0.035, center_in_base=ORGAN.center_in_base), seed=4)
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.n_samples = 1


def test_bad_arguments_raise():
    hull = ConvexHull.from_points(SIGNS)
    for args in [("hull", ORGAN), (hull, "box"), (hull, ORGAN, 0), (hull, ORGAN, 10, 1.5)]:
        with pytest.raises(InvalidInputError):
            coverage(*args)
