"""Fixture.from_points: marks -> key points -> hull -> inflated hull; validation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from vfix.errors import DegenerateHullError, InvalidInputError
from vfix.fixtures import Fixture, merge_points
from vfix.geometry import ConvexHull

CENTRES = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.03, 0.03, 0.08], [0.05, 0.05, -0.04]])


def _marks(n_positions: int = 5, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.vstack([c + rng.normal(scale=0.001, size=(12, 3)) for c in CENTRES[:n_positions]])


def test_from_points_runs_the_paper_pipeline():
    marks = _marks()
    fx = Fixture.from_points(marks, merge_radius=0.01, inflation=1.2, name="stomach")
    keys = merge_points(marks, 0.01)
    assert np.array_equal(fx.key_points, keys)
    base = ConvexHull.from_points(keys)
    assert fx.hull.volume == pytest.approx(1.2**3 * base.volume, rel=1e-12)
    assert np.all(fx.signed_distance(keys) < 0)  # strictly inside the inflated hull
    assert np.all(fx.contains(base.vertices))
    assert np.array_equal(fx.vertices, fx.hull.vertices)
    assert np.array_equal(fx.triangles, fx.hull.triangles)
    assert (fx.name, fx.inflation, fx.margin) == ("stomach", 1.2, 0.0)


def test_margin_is_a_clearance_around_the_inflated_hull():
    """The margin's promise, measured independently: points of the inflated hull's surface
    pushed out along its face normals by less than the margin are inside the fixture, and
    the fixture's surface is exactly ``margin`` away from the inflated hull at its faces."""
    marks = _marks()
    plain = Fixture.from_points(marks, merge_radius=0.01, inflation=1.1, name="a")
    wide = Fixture.from_points(marks, merge_radius=0.01, inflation=1.1, margin=0.005, name="a")
    assert wide.hull.volume > plain.hull.volume
    tri = plain.vertices[plain.triangles]
    face_centres = tri.mean(axis=1)
    pushed = face_centres + 0.005 * plain.hull.normals
    assert np.all(np.abs(wide.signed_distance(pushed)) < 1e-9)  # on the moved planes
    assert np.all(wide.signed_distance(face_centres + 0.0049 * plain.hull.normals) < 0)
    assert np.all(wide.signed_distance(plain.vertices) <= -0.005 + 1e-9)


def test_too_few_key_points_says_how_many_and_what_to_do():
    with pytest.raises(DegenerateHullError, match=r"3 key point\(s\).*lower merge_radius"):
        Fixture.from_points(_marks(3), merge_radius=0.01, name="liver")
    with pytest.raises(DegenerateHullError, match=r"1 key point\(s\)"):
        Fixture.from_points(_marks(), merge_radius=1.0, name="liver")


def test_coplanar_key_points_raise():
    marks = _marks(3)
    flat = np.vstack([marks, [[0.1, 0.1, 0.0]]])
    flat[:, 2] = 0.0
    with pytest.raises(DegenerateHullError, match="liver"):
        Fixture.from_points(flat, merge_radius=0.01, name="liver")


@pytest.mark.parametrize(
    "kwargs, error",
    [
        ({"name": ""}, InvalidInputError),
        ({"name": "  "}, InvalidInputError),
        ({"name": None}, InvalidInputError),
        ({"name": 3}, InvalidInputError),
        ({"name": "a", "inflation": 0.9}, InvalidInputError),
        ({"name": "a", "inflation": np.nan}, InvalidInputError),
        ({"name": "a", "margin": -0.001}, InvalidInputError),
        ({"name": "a", "merge_radius": 0.0}, InvalidInputError),
        ({"name": "a", "merge_radius": np.nan}, InvalidInputError),
    ],
)
def test_bad_arguments_raise(kwargs, error):
    kwargs = {"merge_radius": 0.01, **kwargs}
    with pytest.raises(error):
        Fixture.from_points(_marks(), **kwargs)


def test_bad_points_raise():
    with pytest.raises(InvalidInputError):
        Fixture.from_points(np.ones((10, 2)), merge_radius=0.01, name="a")
    marks = _marks()
    marks[3, 1] = np.nan
    with pytest.raises(InvalidInputError):
        Fixture.from_points(marks, merge_radius=0.01, name="a")


def test_direct_construction_is_validated_and_frozen():
    fx = Fixture.from_points(_marks(), merge_radius=0.01, name="a")
    with pytest.raises(InvalidInputError):
        Fixture("a", "not a hull", fx.key_points)
    with pytest.raises(InvalidInputError):
        Fixture("a", fx.hull, np.ones((3, 2)))
    with pytest.raises(InvalidInputError):
        Fixture("a", fx.hull, fx.key_points, inflation=True)
    with pytest.raises(InvalidInputError):
        Fixture("a", fx.hull, fx.key_points, margin="0")
    with pytest.raises(dataclasses.FrozenInstanceError):
        fx.name = "b"
    with pytest.raises(ValueError):
        fx.key_points[0, 0] = 1.0
