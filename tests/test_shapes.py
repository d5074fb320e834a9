"""Organ shapes: exact distances against independent references, sampling, validation."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from vfix.errors import DegenerateHullError, InvalidInputError
from vfix.geometry import (
    Box,
    Capsule,
    ConvexHull,
    ConvexMesh,
    Ellipsoid,
    Sphere,
    quaternion_from_rotation,
    rotation_from_quaternion,
)

R = rotation_from_quaternion([0.9, 0.1, -0.3, 0.2])
C = np.array([0.3, -0.1, 0.2])
SIGNS = np.array(list(itertools.product([-1.0, 1.0], repeat=3)))


def _shapes():
    rng = np.random.default_rng(0)
    return [
        Box([0.08, 0.05, 0.02], center_in_base=C, R_base_shape=R),
        Sphere(0.05, center_in_base=C),
        Ellipsoid([0.08, 0.05, 0.03], center_in_base=C, R_base_shape=R),
        Capsule(0.02, 0.05, center_in_base=C, R_base_shape=R),
        ConvexMesh(rng.normal(size=(30, 3)) * 0.05, center_in_base=C, R_base_shape=R),
    ]


def _queries(n=300, seed=1):
    return C + np.random.default_rng(seed).uniform(-0.15, 0.15, size=(n, 3))


@pytest.mark.parametrize("shape", _shapes(), ids=lambda s: type(s).__name__)
def test_surface_samples_are_on_the_surface_and_seeded(shape):
    p = shape.sample_surface(500, np.random.default_rng(5))
    assert p.shape == (500, 3)
    assert np.all(np.abs(shape.signed_distance(p)) < 1e-12)
    assert np.array_equal(p, shape.sample_surface(500, np.random.default_rng(5)))
    assert shape.contains(shape.center_in_base)
    assert not shape.contains(shape.center_in_base + [1.0, 0.0, 0.0])


@pytest.mark.parametrize("shape", _shapes(), ids=lambda s: type(s).__name__)
def test_signed_distance_matches_surface_sampling(shape):
    """Brute force: |sd| <= distance to the nearest of many surface samples, and close to it."""
    s = shape.sample_surface(20000, np.random.default_rng(2))
    x = _queries(100)
    sd = shape.signed_distance(x)
    brute = np.linalg.norm(x[:, None] - s[None], axis=2).min(axis=1)
    if isinstance(shape, Ellipsoid):  # documented approximation: only the sign is exact
        k = shape.to_shape(x) / shape.radii
        assert np.array_equal(sd <= 0, np.einsum("ij,ij->i", k, k) <= 1)
        assert np.all(np.abs(np.abs(sd) - brute) < 0.5 * brute + 3e-3)
    else:
        assert np.all(np.abs(sd) <= brute + 1e-12)
        assert np.all(brute - np.abs(sd) < 4e-3)


@pytest.mark.parametrize("shape", _shapes(), ids=lambda s: type(s).__name__)
def test_bounding_radius_holds_the_shape_tightly(shape):
    samples = shape.sample_surface(5000, np.random.default_rng(1))
    reach = np.linalg.norm(samples - shape.center_in_base, axis=1)
    assert reach.max() <= shape.bounding_radius + 1e-12
    assert reach.max() >= 0.9 * shape.bounding_radius  # tight, not just a bound


def test_box_equals_the_hull_of_its_corners():
    box = _shapes()[0]
    mesh = ConvexHull.from_points(box.to_base(SIGNS * box.half_extents))
    x = _queries()
    assert np.allclose(box.signed_distance(x), mesh.signed_distance(x), atol=1e-12)


def test_sphere_capsule_closed_forms():
    x = _queries()
    sphere = Sphere(0.05, center_in_base=C)
    assert np.allclose(sphere.signed_distance(x), np.linalg.norm(x - C, axis=1) - 0.05)
    cap = Capsule(0.02, 0.05, center_in_base=C, R_base_shape=R)
    a, b = C - 0.05 * R[:, 2], C + 0.05 * R[:, 2]
    t = np.clip((x - a) @ (b - a) / np.dot(b - a, b - a), 0, 1)
    ref = np.linalg.norm(x - (a + t[:, None] * (b - a)), axis=1) - 0.02
    assert np.allclose(cap.signed_distance(x), ref, atol=1e-15)
    ball = Ellipsoid([0.05] * 3, center_in_base=C)
    assert np.allclose(ball.signed_distance(x), sphere.signed_distance(x), atol=1e-15)
    assert ball.signed_distance(C) == pytest.approx(-0.05)


def test_sampling_is_roughly_uniform_in_area():
    rng = np.random.default_rng(4)
    box = Box([0.3, 0.2, 0.1])
    p = box.to_shape(box.sample_surface(20000, rng))
    on_x = np.isclose(np.abs(p[:, 0]), 0.3)
    assert np.mean(on_x) == pytest.approx(0.2 * 0.1 / (0.2 * 0.1 + 0.3 * 0.1 + 0.3 * 0.2), abs=0.02)
    cap = Capsule(0.1, 0.2)
    q = cap.sample_surface(20000, rng)
    side = np.abs(q[:, 2]) < 0.2
    assert np.mean(side) == pytest.approx(0.4 / (0.4 + 0.2), abs=0.02)
    ell = Ellipsoid([0.3, 0.1, 0.1])
    e = ell.sample_surface(20000, rng)
    # The caps |x| > 0.27 hold little area; a plain sphere mapping would over-sample them.
    mesh = ConvexMesh(ell.sample_surface(3000, np.random.default_rng(9)))
    tri = mesh.hull.vertices[mesh.hull.triangles]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1) / 2
    cap_area = area[np.abs(tri.mean(axis=1)[:, 0]) > 0.27].sum() / area.sum()
    assert np.mean(np.abs(e[:, 0]) > 0.27) == pytest.approx(cap_area, abs=0.02)


def test_rotation_from_quaternion():
    assert np.allclose(rotation_from_quaternion([1, 0, 0, 0]), np.eye(3))
    Rz = rotation_from_quaternion([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    assert np.allclose(Rz @ [1, 0, 0], [0, 1, 0])
    assert np.allclose(rotation_from_quaternion([2, 0, 0, 0]), np.eye(3))
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-15)
    with pytest.raises(InvalidInputError):
        rotation_from_quaternion([0, 0, 0, 0])
    with pytest.raises(InvalidInputError):
        rotation_from_quaternion([1, 0, 0])


@pytest.mark.parametrize(
    "make",
    [
        lambda: Box([0.1, 0.0, 0.1]),
        lambda: Box([0.1, -0.1, 0.1]),
        lambda: Box([0.1, 0.1]),
        lambda: Box([0.1, np.nan, 0.1]),
        lambda: Sphere(0.0),
        lambda: Sphere(-1.0),
        lambda: Sphere(np.inf),
        lambda: Ellipsoid([0.1, 0.1, 0.0]),
        lambda: Capsule(0.0, 0.1),
        lambda: Capsule(0.1, -0.1),
        lambda: Sphere(0.1, center_in_base=[0, 0]),
        lambda: Sphere(0.1, center_in_base=[0, np.nan, 0]),
        lambda: Sphere(0.1, R_base_shape=np.diag([1.0, 1.0, -1.0])),  # reflection
        lambda: Sphere(0.1, R_base_shape=1.01 * np.eye(3)),
        lambda: Sphere(0.1, R_base_shape=np.eye(2)),
        lambda: ConvexMesh(np.ones((5, 2))),
        lambda: ConvexMesh([[np.nan, 0, 0]] * 5),
    ],
)
def test_invalid_construction_raises(make):
    with pytest.raises(InvalidInputError):
        make()


def test_flat_mesh_and_bad_sampling_arguments():
    with pytest.raises(DegenerateHullError):
        ConvexMesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    s = Sphere(0.1)
    for n, rng in [(0, np.random.default_rng()), (1.5, np.random.default_rng()), (True, None)]:
        with pytest.raises(InvalidInputError):
            s.sample_surface(n, rng)
    with pytest.raises(InvalidInputError):
        s.sample_surface(10, 0)
    with pytest.raises(InvalidInputError):
        s.signed_distance([[0.0, np.nan, 0.0]])


def test_shapes_are_frozen_and_copy_their_inputs():
    h = np.array([0.1, 0.2, 0.3])
    box = Box(h)
    h[0] = 5.0
    assert box.half_extents[0] == 0.1
    with pytest.raises(dataclasses.FrozenInstanceError):
        box.half_extents = h
    with pytest.raises(ValueError):
        box.half_extents[0] = 1.0
    mesh = ConvexMesh(np.vstack([SIGNS, [[0.0, 0.0, 0.0]]]))
    assert len(mesh.vertices) == 8  # interior vertex dropped


def test_quaternion_from_rotation_inverts_rotation_from_quaternion():
    import mujoco

    rng = np.random.default_rng(5)
    qs = rng.normal(size=(500, 4))
    qs = np.vstack([qs, np.eye(4), -np.eye(4), [[0.0, 1, 1, 0], [1e-9, 0, 0, 1]]])
    for q in qs:
        q = q / np.linalg.norm(q)
        q = -q if q[0] < 0 else q
        R = rotation_from_quaternion(q)
        back = quaternion_from_rotation(R)
        assert np.allclose(rotation_from_quaternion(back), R, atol=1e-12)
        ref = np.zeros(4)  # MuJoCo's own conversion as the independent check
        mujoco.mju_mat2Quat(ref, R.ravel())
        ref = -ref if ref[0] < 0 else ref
        if abs(q[0]) > 1e-6:  # away from w = 0 the sign convention makes it unique
            assert np.allclose(back, ref, atol=1e-9)
