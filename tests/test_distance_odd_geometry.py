"""Backends on geometry where rounding decides: a shaft starting on a box's side, a
capsule axis a hair from an edge, a shaft a microradian from vertical. Found by a fuzzer
against an independent reference (qhull's hull of the Minkowski difference); each test
failed on the code before its fix.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.spatial

from vfix.distance import DistanceEngine
from vfix.errors import DegenerateHullError, DistanceError
from vfix.fixtures import Fixture, FixtureSet
from vfix.geometry.convex_hull import ConvexHull


def _rotated_box_set(offset) -> tuple[ConvexHull, FixtureSet]:
    cube = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float) * 0.05
    rotation, _ = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))
    hull = ConvexHull.from_points(cube @ rotation.T + offset)
    return hull, FixtureSet([Fixture("box", hull, hull.vertices.copy())])


def test_a_shaft_that_starts_on_a_face_and_goes_in_is_inside_for_the_tracker() -> None:
    """The tracker's culled search skipped a face with both endpoints 'strictly behind' it:
    rounding put a point on a box's side 1e-16 behind one of its two coplanar triangles
    and in front of the other, so the entry face was skipped, and 8-12 % of these shafts,
    2 cm deep, were reported up to 3.5 cm outside."""
    rng = np.random.default_rng(1)
    for offset in ([0.0, 0.0, 0.0], [10.0, -10.0, 10.0]):
        hull, fixtures = _rotated_box_set(np.array(offset))
        brute = DistanceEngine(fixtures, "brute")
        for _ in range(400):
            f = rng.integers(len(hull.triangles))
            a = rng.dirichlet([1, 1, 1]) @ hull.vertices[hull.triangles[f]]
            segment = np.array([[a, a - hull.normals[f] * 0.02]])
            tracked = DistanceEngine(fixtures, "tracker").query(segment, np.zeros(1))
            expected = brute.query(segment, np.zeros(1)).distance[0, 0]
            assert expected < 0.0
            assert abs(tracked.distance[0, 0] - expected) <= 1e-9


def test_coals_failure_value_is_an_error_not_a_distance() -> None:
    """Near an edge and parallel to it, coal returns -DBL_MAX with NaN witnesses; it was
    passed on as a distance of -1.8e308 m."""
    rng = np.random.default_rng(4)
    x = rng.normal(size=(80, 3))
    hull = ConvexHull.from_points(x / np.linalg.norm(x, axis=1)[:, None] * 0.045)
    fixtures = FixtureSet([Fixture("ball", hull, hull.vertices.copy())])
    coal = DistanceEngine(fixtures, "coal")
    edges = hull.edges.tolist()
    failures = 0
    for _ in range(300):
        e = hull.edges[rng.integers(len(hull.edges))]
        u, v = hull.vertices[e]
        normal = hull.normals[hull.edge_faces[edges.index(e.tolist())]].sum(0)
        p = u + rng.uniform(0.2, 0.8) * (v - u) + normal / np.linalg.norm(normal) * 1e-12
        segment = np.array([[p, p + (v - u) * rng.uniform(0.5, 2)]])
        try:
            result = coal.query(segment, np.array([0.01]))
        except DistanceError as e:
            assert "brute" in str(e)
            failures += 1
            continue
        assert -0.011 < result.distance[0, 0] <= 0.0
        assert np.all(np.isfinite(result.normal))
    assert failures > 0  # the case still reaches coal's failure


def test_coal_places_a_shaft_a_microradian_from_vertical_where_it_is() -> None:
    """A capsule within 1.4e-6 rad of -z was snapped to exactly -z: 6.5e-7 m off on a 1 m
    shaft."""
    _, fixtures = _rotated_box_set(np.zeros(3))
    coal, brute = DistanceEngine(fixtures, "coal"), DistanceEngine(fixtures, "brute")
    top = np.array([0.12, 0.025, 1.05])
    for tilt in (0.0, 1e-7, 1e-6, 1.3e-6, 1.5e-6, 1e-5):
        u = np.array([np.sin(tilt), 0.0, -np.cos(tilt)])
        segment = np.array([[top, top + u]])
        d_coal = coal.query(segment, np.zeros(1)).distance[0, 0]
        d_brute = brute.query(segment, np.zeros(1)).distance[0, 0]
        assert abs(d_coal - d_brute) <= 1e-9, tilt


def _margin_cones(rng: np.random.Generator, trials: int):
    """Fixtures of pointed mark sets (a 5 cm cone of 4-13 marks) with a 0.1-10 mm margin:
    their offset hulls have corners 1e-11 m apart and zero-area sliver triangles."""
    for _ in range(trials):
        k, e = int(rng.integers(3, 13)), 10 ** rng.uniform(-2, 0)
        t = np.linspace(0, 2 * np.pi, k, endpoint=False)
        cone = np.vstack([[[0.0, 0.0, 1.0]], np.stack([e * np.cos(t), e * np.sin(t), 0 * t], 1)])
        rotation, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        marks = cone * 0.05 @ rotation.T + [0.4, 0.1, 0.05]
        margin = 10 ** rng.uniform(-4, -2)
        try:
            yield Fixture.from_points(
                marks, merge_radius=1e-6, inflation=1.15, margin=margin, name="cone"
            )
        except DegenerateHullError:
            continue


def test_the_tracker_does_not_keep_a_vertex_past_a_near_duplicate_corner() -> None:
    """A margin hull of a pointed mark set has corners 1e-11 m apart; the tracker's
    certificate let a neighbour rise 1e-12 m (round-off) and so kept a vertex that a
    1e-11 m edge led away from: 19.5 mm farther than the closest one."""
    rng = np.random.default_rng(0)
    checked = 0
    for fixture in _margin_cones(rng, 120):
        h = fixture.hull
        lengths = np.linalg.norm(h.vertices[h.edges[:, 0]] - h.vertices[h.edges[:, 1]], axis=1)
        fixtures = FixtureSet([fixture])
        brute = DistanceEngine(fixtures, "brute")
        for w in np.unique(h.edges[lengths < 1e-9]):
            faces = h.vertex_face_idx[h.vertex_face_ptr[w] : h.vertex_face_ptr[w + 1]]
            out = h.normals[faces].mean(0)
            out /= np.linalg.norm(out)
            for _ in range(10):
                tracker = DistanceEngine(fixtures, "tracker")
                tracker.query(np.array([[h.vertices[w] + 0.03 * out] * 2]), np.zeros(1))
                d = out + rng.normal(size=3) * 0.5
                nxt = np.array([[h.vertices[w] + 0.03 * d / np.linalg.norm(d)] * 2])
                expected = brute.query(nxt, np.zeros(1)).distance[0, 0]
                assert abs(tracker.query(nxt, np.zeros(1)).distance[0, 0] - expected) <= 1e-9
                checked += 1
    assert checked > 500  # the case still has its near-duplicate corners


def _depth_reference(vertices: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Signed axis distance of a penetrating segment: minus the origin's distance to the
    boundary of the Minkowski difference conv({v - a} U {v - b}) (qhull)."""
    facets = scipy.spatial.ConvexHull(np.vstack([vertices - a, vertices - b])).equations
    return float(facets[:, 3].max())  # n.x + d <= 0 inside: the origin's nearest facet


def test_a_shaft_inside_a_hull_with_sliver_triangles_is_reported_inside() -> None:
    """Margin hulls of pointed mark sets have zero-area sliver triangles carrying a
    neighbour's normal; the depth's normal-cone test trusted them, and 19 of 445 shafts
    inside such hulls were reported outside, up to 18.7 mm."""
    rng = np.random.default_rng(0)
    hulls = shafts = 0
    for fixture in _margin_cones(rng, 200):
        V, T = fixture.hull.vertices, fixture.hull.triangles
        area2 = np.linalg.norm(np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]]), axis=1)
        if not (area2 <= 1e-12 * (np.ptp(V, 0) @ np.ptp(V, 0))).any():
            continue
        hulls += 1
        brute = DistanceEngine(FixtureSet([fixture]), "brute")
        for _ in range(100):
            p = V[rng.integers(len(V))] + rng.normal(size=3) * 0.01
            u = rng.normal(size=3)
            a, b = p - 0.1 * u / np.linalg.norm(u), p + 0.1 * u / np.linalg.norm(u)
            expected = _depth_reference(V, a, b)
            if expected >= 0.0:
                continue
            shafts += 1
            assert (
                abs(brute.query(np.array([[a, b]]), np.zeros(1)).distance[0, 0] - expected) <= 1e-9
            )
    assert hulls >= 5 and shafts > 100  # the case still has its slivers


def test_coals_answer_does_not_depend_on_the_queries_before_it() -> None:
    """pinocchio writes each answer's GJK direction and support hints back into its request
    as the next query's start (NaN after a degenerate one): after two or three other queries
    on one engine a penetration came out 9.1 mm shallower, a touching capsule 37 um clear.
    The cases (hulls and query sequences) are a fuzzer's, in ``data/coal_history_cases.npz``."""
    cases = np.load(Path(__file__).parent / "data" / "coal_history_cases.npz")
    for i in range(3):
        hull = ConvexHull.from_points(cases[f"V{i}"])
        fixtures = FixtureSet([Fixture("f", hull, hull.vertices.copy())])
        used = DistanceEngine(fixtures, "coal")
        brute = DistanceEngine(fixtures, "brute")
        for segment, radius in zip(cases[f"segments{i}"], cases[f"radii{i}"], strict=True):
            args = segment[None], np.array([radius])
            fresh = DistanceEngine(fixtures, "coal").query(*args).distance[0, 0]
            assert used.query(*args).distance[0, 0] == fresh
            assert abs(fresh - brute.query(*args).distance[0, 0]) < 1e-6  # coal: near contact


def test_a_shaft_along_a_face_has_its_witness_in_the_part_inside() -> None:
    """A shaft parallel to a box's top face, 0.1 mm below it, running from inside to 0.95 m
    out: the depth was right, but the witness was the segment's middle, 450 mm outside the
    box, and the damper took its row's Jacobian there."""
    box = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float) * 0.05
    hull = ConvexHull.from_points(box)
    fixtures = FixtureSet([Fixture("box", hull, hull.vertices.copy())])
    for z_m, x_end_m in ((0.05 - 1e-4, 1.0), (0.05, 0.3), (-0.05 + 1e-3, -0.7)):
        segment = np.array([[[0.0, 0.01, z_m], [x_end_m, 0.01, z_m]]])
        for backend in ("brute", "tracker"):
            q = DistanceEngine(fixtures, backend).query(segment, np.array([0.004]))
            depth = 0.05 - abs(z_m)
            assert abs(q.distance[0, 0] - (-depth - 0.004)) < 1e-12
            assert hull.signed_distance(q.point_on_segment[0, 0]) <= 1e-12
            assert abs(hull.signed_distance(q.point_on_fixture[0, 0])) < 1e-12
