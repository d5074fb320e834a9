"""Bad input to vfix.geometry gets an InvalidInputError / DegenerateHullError that names
the argument and what was wrong with it; a number is one number, however it is spelled.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vfix.errors import DegenerateHullError, InvalidInputError
from vfix.geometry import ConvexHull, quaternion_from_rotation, rotation_from_quaternion

CUBE = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * 0.02


@pytest.mark.parametrize(
    "R",
    [
        np.full((3, 3), np.nan),
        np.diag([1.0, np.inf, 1.0]),
        np.eye(2),
        np.eye(3).ravel(),
        "eye",
        np.eye(3, dtype=complex),
        np.eye(3, dtype=bool),
    ],
    ids=["nan", "inf", "2x2", "flat", "str", "complex", "bool"],
)
def test_quaternion_from_rotation_refuses_what_is_no_finite_real_3x3(R):
    with pytest.raises(InvalidInputError, match=r"^R "):
        quaternion_from_rotation(R)


@pytest.mark.parametrize(
    "R",
    [
        np.diag([1.0, 1.0, -1.0]),  # a mirror: the old code returned the identity
        -np.eye(3),
        np.zeros((3, 3)),
        2.0 * np.eye(3),
        np.eye(3) + [[0, 1e-3, 0], [0, 0, 0], [0, 0, 0]],  # a shear
    ],
    ids=["reflection", "point-reflection", "zeros", "scaled", "sheared"],
)
def test_quaternion_from_rotation_refuses_matrices_that_are_no_rotation(R):
    with pytest.raises(InvalidInputError, match="R must be a rotation matrix"):
        quaternion_from_rotation(R)


def test_quaternion_from_rotation_tolerates_float32_rounding_but_not_a_mirror():
    for R in Rotation.random(50, random_state=3).as_matrix():
        q = quaternion_from_rotation(R.astype(np.float32))
        assert abs(np.linalg.norm(q) - 1.0) < 1e-12 and q[0] >= 0.0
        assert np.abs(rotation_from_quaternion(q) - R).max() < 1e-6
        assert np.array_equal(quaternion_from_rotation(R.tolist()), quaternion_from_rotation(R))
        with pytest.raises(InvalidInputError, match=r"det = -1\.000, must be \+1"):
            quaternion_from_rotation((R @ np.diag([1.0, 1.0, -1.0])).astype(np.float32))


def test_from_mesh_says_which_triangle_indexes_a_missing_vertex():
    hull = ConvexHull.from_points(CUBE)
    t = hull.triangles.copy()
    for bad, value in ((len(t) - 1, len(hull.vertices)), (2, -1)):
        tri = t.copy()
        tri[bad, 1] = value
        expected = rf"triangle {bad} is \[{tri[bad, 0]}, {value}, {tri[bad, 2]}\]"
        with pytest.raises(DegenerateHullError, match=rf"0\.\.7, but {expected}.*out of range"):
            ConvexHull.from_mesh(hull.vertices, tri)
    with pytest.raises(DegenerateHullError, match="needs >= 4 triangles, got 3"):
        ConvexHull.from_mesh(hull.vertices, t[:3])


@pytest.mark.parametrize(
    "factor, margin, named",
    [
        (0.9, 0.0, "inflation"),
        (np.nan, 0.0, "inflation"),
        (np.array([1.1]), 0.0, "inflation"),
        (np.ones((1, 1)), 0.0, "inflation"),
        (True, 0.0, "inflation"),
        (np.bool_(True), 0.0, "inflation"),
        (1.1, -1e-3, "margin"),
        (1.1, 11.0, "margin"),
        (1.1, np.array([1e-3]), "margin"),
    ],
)
def test_inflated_names_the_bad_argument(factor, margin, named):
    hull = ConvexHull.from_points(CUBE)
    with pytest.raises(InvalidInputError, match=rf"^{named} must"):
        hull.inflated(factor, margin)


def test_inflated_takes_a_number_however_spelled_but_not_an_array_of_one():
    hull = ConvexHull.from_points(CUBE)
    want = hull.inflated(1.1, 1e-3)
    for factor, margin in [
        (np.float64(1.1), np.float64(1e-3)),
        (np.array(1.1), np.array(1e-3)),
    ]:
        got = hull.inflated(factor, margin)
        assert np.array_equal(got.vertices, want.vertices)
        assert np.array_equal(got.triangles, want.triangles)
    for factor, margin in [(np.array([1.1]), 1e-3), (1.1, np.array([1e-3]))]:
        with pytest.raises(InvalidInputError, match="must be a real number, got array"):
            hull.inflated(factor, margin)


def test_a_quaternion_whose_square_norm_overflows_is_still_its_rotation():
    # (1e300, 1e300, 0, 0) normalised by an overflowed norm became the identity.
    expected = rotation_from_quaternion([1.0, 1.0, 0.0, 0.0])  # 90 deg about x
    for scale in (1e300, 1e200, 1e160):
        got = rotation_from_quaternion([scale, scale, 0.0, 0.0])
        np.testing.assert_allclose(got, expected, atol=1e-15)
    np.testing.assert_allclose(expected @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], atol=1e-15)
