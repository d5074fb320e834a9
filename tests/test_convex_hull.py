"""ConvexHull: containment, orientation, adjacency, exact distances, inflation, validation."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import quadprog
import scipy.spatial

from vfix.errors import DegenerateHullError, InvalidInputError
from vfix.geometry import ConvexHull

CUBE = np.array(list(itertools.product([0.0, 1.0], repeat=3)))


def _clouds() -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    clouds = [rng.normal(size=(n, 3)) * rng.uniform(0.01, 0.2, 3) for n in (4, 9, 30, 120)]
    clouds.append(np.round(rng.uniform(-1, 1, size=(60, 3)), 1))  # many coplanar facets
    g = np.linspace(0.0, 1.0, 5)  # points on the faces of a cube: merged coplanar facets
    grid = np.array([p for p in itertools.product(g, g, g) if np.isin(p, [0.0, 1.0]).any()])
    clouds.append(grid + rng.normal(scale=1e-14, size=grid.shape))
    clouds.append(CUBE + 5.0)
    return clouds


CLOUDS = _clouds()


def _qp_distance(hull: ConvexHull, x: np.ndarray) -> float:
    """Independent reference: Euclidean projection onto {y : N y <= o} by quadprog."""
    y = quadprog.solve_qp(np.eye(3), x, -hull.normals.T, -hull.offsets)[0]
    return float(np.linalg.norm(y - x))


@pytest.mark.parametrize("points", CLOUDS)
def test_hull_contains_every_input_point_and_keeps_only_vertices(points):
    hull = ConvexHull.from_points(points)
    diag = np.linalg.norm(np.ptp(points, axis=0))
    assert np.all(hull.contains(points, tol=1e-12 * diag))
    qh = scipy.spatial.ConvexHull(points)
    assert len(hull.vertices) == len(qh.vertices)
    assert np.array_equal(hull.vertices, points[qh.vertices])


def test_plane_distance_of_many_points_is_each_points_own():
    """Many points at once go through in blocks (all at once, 1e5 key points of a dense
    marking asked numpy for 149 GB), with the answer of all at once."""
    rng = np.random.default_rng(3)
    sphere = rng.normal(size=(3000, 3))
    hull = ConvexHull.from_points(sphere / np.linalg.norm(sphere, axis=1)[:, None])
    points = rng.normal(size=(2 * (1 << 22) // len(hull.offsets) + 7, 3))
    at_once = (points @ hull.normals.T - hull.offsets).max(axis=1)
    assert np.array_equal(hull.plane_distance(points), at_once)


def test_interior_points_are_dropped():
    hull = ConvexHull.from_points(np.vstack([CUBE, [[0.5, 0.5, 0.5], [0.5, 0.5, 0.0]]]))
    assert len(hull.vertices) == 8
    assert hull.volume == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize("points", CLOUDS)
def test_triangles_face_outward_and_planes_match(points):
    hull = ConvexHull.from_points(points)
    a, b, c = (hull.vertices[hull.triangles[:, k]] for k in range(3))
    cross = np.cross(b - a, c - a)
    area2 = np.linalg.norm(cross, axis=1)
    big = area2 > 1e-9 * area2.max()
    assert np.all(np.einsum("ij,ij->i", cross, a - hull.centroid)[big] > 0)
    assert np.allclose(hull.normals[big], cross[big] / area2[big, None], atol=1e-12)
    assert np.allclose(np.linalg.norm(hull.normals, axis=1), 1.0, atol=1e-14)
    assert np.allclose(np.einsum("ij,ij->i", hull.normals, a), hull.offsets, atol=1e-12)
    assert np.all(hull.plane_distance(hull.centroid) < 0)
    assert hull.volume == pytest.approx(scipy.spatial.ConvexHull(points).volume, rel=1e-9)


@pytest.mark.parametrize("points", CLOUDS)
def test_adjacency_is_consistent(points):
    hull = ConvexHull.from_points(points)
    V, E, F = len(hull.vertices), len(hull.edges), len(hull.triangles)
    assert V - E + F == 2
    assert np.all(hull.edges[:, 0] < hull.edges[:, 1])
    assert len({tuple(e) for e in hull.edges.tolist()}) == E
    assert np.bincount(hull.edge_faces.ravel(), minlength=F).tolist() == [3] * F
    for e, (f0, f1) in zip(hull.edges.tolist(), hull.edge_faces.tolist(), strict=True):
        t0, t1 = hull.triangles[f0].tolist(), hull.triangles[f1].tolist()
        assert (e[0], e[1]) in {(t0[k], t0[(k + 1) % 3]) for k in range(3)}  # walks i -> j
        assert (e[1], e[0]) in {(t1[k], t1[(k + 1) % 3]) for k in range(3)}  # walks j -> i
    for f, t in enumerate(hull.triangles.tolist()):
        for k in range(3):
            edge = sorted((t[k], t[(k + 1) % 3]))
            assert hull.edges[hull.face_edges[f, k]].tolist() == edge
    for ptr, idx in (
        (hull.vertex_face_ptr, hull.vertex_face_idx),
        (hull.vertex_neighbor_ptr, hull.vertex_neighbor_idx),
    ):
        assert len(ptr) == V + 1 and ptr[0] == 0 and ptr[-1] == len(idx)
        assert np.all(np.diff(ptr) >= 3)
    for v in range(V):
        faces = hull.vertex_face_idx[hull.vertex_face_ptr[v] : hull.vertex_face_ptr[v + 1]]
        assert faces.tolist() == np.flatnonzero((hull.triangles == v).any(axis=1)).tolist()
        nbrs = hull.vertex_neighbor_idx[
            hull.vertex_neighbor_ptr[v] : hull.vertex_neighbor_ptr[v + 1]
        ]
        expected = sorted(set(hull.edges[(hull.edges == v).any(axis=1)].ravel().tolist()) - {v})
        assert nbrs.tolist() == expected


def test_signed_distance_on_a_cube_is_exact():
    hull = ConvexHull.from_points(CUBE)
    x = np.array(
        [[2.0, 0.5, 0.5], [2.0, 2.0, 0.5], [2.0, 2.0, 2.0], [0.5, 0.5, 0.5], [0.1, 0.5, 0.5]]
    )
    expected = [1.0, np.sqrt(2.0), np.sqrt(3.0), -0.5, -0.1]
    assert np.allclose(hull.signed_distance(x), expected, atol=1e-15)
    assert hull.signed_distance(x[0]).shape == ()


@pytest.mark.parametrize("points", CLOUDS[:5])
def test_signed_distance_matches_qp_projection_and_surface_sampling(points):
    hull = ConvexHull.from_points(points)
    rng = np.random.default_rng(3)
    scale = np.ptp(points, axis=0)
    x = hull.centroid + rng.uniform(-1.5, 1.5, size=(200, 3)) * scale
    sd = hull.signed_distance(x)
    outside = sd > 0
    assert 20 < outside.sum() < 200
    ref = np.array([_qp_distance(hull, p) for p in x[outside]])
    assert np.allclose(sd[outside], ref, atol=1e-9 * scale.max())
    # Brute force: dense samples of the surface give an upper bound close to the distance.
    tri = hull.vertices[hull.triangles]
    u, v = rng.uniform(size=(2, 4000))
    u, v = np.where(u + v > 1, 1 - u, u), np.where(u + v > 1, 1 - v, v)
    f = rng.integers(len(tri), size=4000)
    s = tri[f, 0] + u[:, None] * (tri[f, 1] - tri[f, 0]) + v[:, None] * (tri[f, 2] - tri[f, 0])
    s = np.vstack([s, hull.vertices])
    brute = np.linalg.norm(x[:, None] - s[None], axis=2).min(axis=1)
    assert np.all(np.abs(sd) <= brute + 1e-12)
    assert np.all(brute - np.abs(sd) < 0.1 * np.linalg.norm(scale))


def _numpy_min_sq_distance(x: np.ndarray, hull: ConvexHull) -> np.ndarray:
    """The numpy formula the compiled distance replaced: the reference for its bits."""
    tri = hull.vertices[hull.triangles]
    a, ab, ac = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    n = np.cross(ab, ac)
    nn = np.einsum("ij,ij->i", n, n)
    good = nn > 0.0
    nn = np.where(good, nn, 1.0)
    ap = x[:, None, :] - a
    v = np.einsum("pfk,fk->pf", ap, np.cross(ac, n) / nn[:, None])
    w = np.einsum("pfk,fk->pf", ap, np.cross(n, ab) / nn[:, None])
    inside = good & (v >= 0.0) & (w >= 0.0) & (v + w <= 1.0)
    best = np.where(inside, np.einsum("pfk,fk->pf", ap, n) ** 2 / nn, np.inf)
    for p0, e in ((tri[:, 0], ab), (tri[:, 1], tri[:, 2] - tri[:, 1]), (tri[:, 2], -ac)):
        q = x[:, None, :] - p0
        ee = np.einsum("ij,ij->i", e, e)
        t = np.clip(np.einsum("pfk,fk->pf", q, e) / np.where(ee > 0, ee, 1.0), 0.0, 1.0)
        r = q - t[..., None] * e
        best = np.minimum(best, np.einsum("pfk,pfk->pf", r, r))
    return best.min(axis=1)


def test_signed_distance_outside_is_the_numpy_formula_to_the_bit():
    """Fixtures built from marks, and the episodes on them, keep their bits only if the
    compiled distance is the numpy one's arithmetic: equal, not close."""
    rng = np.random.default_rng(5)
    compared = 0
    for points in [*CLOUDS, *(rng.normal(size=(30, 3)) * 10.0**k for k in range(-3, 2))]:
        hull = ConvexHull.from_points(points)
        scale = np.ptp(points, axis=0)
        x = hull.centroid + rng.uniform(-2.0, 2.0, size=(400, 3)) * scale
        outside = x[hull.plane_distance(x) > 0.0]
        compared += len(outside)
        expected = np.sqrt(_numpy_min_sq_distance(outside, hull))
        np.testing.assert_array_equal(hull.signed_distance(outside), expected)
    assert compared > 2000


@pytest.mark.parametrize("factor, margin", [(1.15, 0.0), (1.1, 0.002), (1.0, 0.01), (1.2, 0.05)])
def test_inflated_hull_strictly_contains_the_hull(factor, margin):
    points = CLOUDS[2]
    hull = ConvexHull.from_points(points)
    big = hull.inflated(factor, margin)
    assert np.all(big.signed_distance(hull.vertices) < 0)
    assert np.all(big.signed_distance(points) < 0)
    assert big.volume > hull.volume
    if margin == 0.0:
        assert big.volume == pytest.approx(factor**3 * hull.volume, rel=1e-12)
        assert np.allclose(big.centroid, hull.centroid, atol=1e-15)
    else:
        assert_offset_by(big, hull.inflated(factor), margin)


def assert_offset_by(big: ConvexHull, inner: ConvexHull, margin: float) -> None:
    """``big`` is ``inner`` with every face plane moved out by ``margin`` [m]: each plane
    of ``inner`` appears in ``big`` moved by exactly ``margin``, and the exact Euclidean
    distance from ``big``'s surface (dense samples, vertices, edge midpoints) to ``inner``
    is never below ``margin`` and reaches it."""
    planes = np.column_stack([big.normals, big.offsets])
    for n, o in zip(inner.normals, inner.offsets, strict=True):
        gap = np.abs(planes - np.append(n, o + margin)).max(axis=1)
        assert gap.min() < 1e-9, "a face plane was not moved by exactly the margin"
    rng = np.random.default_rng(7)
    tri = big.vertices[big.triangles]
    u, v = rng.uniform(size=(2, 5000))
    u, v = np.where(u + v > 1, 1 - u, u), np.where(u + v > 1, 1 - v, v)
    f = rng.integers(len(tri), size=5000)
    surface = (
        tri[f, 0] + u[:, None] * (tri[f, 1] - tri[f, 0]) + v[:, None] * (tri[f, 2] - tri[f, 0])
    )
    edges = big.vertices[big.edges].mean(axis=1)
    clearance = inner.signed_distance(np.vstack([surface, big.vertices, edges]))
    assert clearance.min() >= margin - 1e-9
    assert clearance.min() <= margin + 1e-6


def test_inflated_identity_and_bad_arguments():
    hull = ConvexHull.from_points(CUBE)
    assert hull.inflated(1.0, 0.0) is hull
    for factor, margin in [(0.99, 0.0), (1.1, -1e-3), (np.nan, 0.0), (1.1, np.inf), (np.inf, 0)]:
        with pytest.raises(InvalidInputError):
            hull.inflated(factor, margin)


@pytest.mark.parametrize(
    "points",
    [
        np.zeros((0, 3)),
        CUBE[:3],
        np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0.3, 0.2, 0]], float),
        np.outer(np.arange(6.0), [1.0, 2.0, 3.0]),
        np.vstack([CUBE[:4], [[np.nan, 0, 0]]]),
        np.vstack([CUBE, [[np.inf, 0, 0]]]),
        np.ones((5, 2)),
        np.ones(12),
        [["a", "b", "c"]] * 4,
        np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 1e-12]], float),  # nearly flat
    ],
)
def test_degenerate_inputs_raise(points):
    with pytest.raises(DegenerateHullError, match=r"\S"):
        ConvexHull.from_points(points)


def test_qhull_error_is_chained_and_says_what_to_do():
    flat = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    with pytest.raises(DegenerateHullError, match="mark points") as info:
        ConvexHull.from_points(flat)
    assert isinstance(info.value.__cause__, scipy.spatial.QhullError)


def test_arrays_are_read_only():
    hull = ConvexHull.from_points(CUBE)
    with pytest.raises(ValueError):
        hull.vertices[0, 0] = 9.0
    with pytest.raises(ValueError):
        hull.offsets[0] = 9.0


def test_from_mesh_rebuilds_bit_equal_and_rejects_bad_meshes():
    hull = ConvexHull.from_points(CLOUDS[3])
    again = ConvexHull.from_mesh(hull.vertices.copy(), hull.triangles.copy())
    for name in hull.__dataclass_fields__:
        assert np.array_equal(getattr(hull, name), getattr(again, name)), name
    t = hull.triangles.copy()
    bad = {
        "flipped": np.vstack([t[:1, ::-1], t[1:]]),
        "open": t[1:],
        "out of range": np.vstack([t[:-1], [[0, 1, len(hull.vertices)]]]),
        "floats": t.astype(float),
    }
    for tri in bad.values():
        with pytest.raises(DegenerateHullError):
            ConvexHull.from_mesh(hull.vertices, tri)
    dent = hull.vertices.copy()
    dent[0] = 0.9 * dent[0] + 0.1 * hull.centroid  # pull one vertex in: no longer convex
    with pytest.raises(DegenerateHullError):
        ConvexHull.from_mesh(dent, t)
    with pytest.raises(InvalidInputError):
        hull.signed_distance([[np.nan, 0.0, 0.0]])
