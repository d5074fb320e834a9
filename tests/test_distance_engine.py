"""DistanceEngine: the three backends agree, gradients, live fixture changes, bad inputs.

References: brute (the paper's traversal), coal (GJK/EPA) and, independently,
``ConvexHull.signed_distance`` of the reported axis point (numpy, written separately).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from vfix.bench import run_distance_bench
from vfix.distance import BACKENDS, ClosestPairs, DistanceEngine, FeatureType
from vfix.errors import InvalidInputError, UnknownBackendError
from vfix.fixtures import Fixture, FixtureSet
from vfix.geometry.convex_hull import ConvexHull

SEP_TOL_M = 1e-9  # separated pairs: backends agree to this [m]
PEN_TOL_M = 1e-6  # penetrating pairs: depth vs coal's EPA [m]


def random_hull(rng: np.random.Generator, kind: str, n: int, center=(0.0, 0.0, 0.0)):
    """Hulls of every shape: round (all points on the hull), blobs, flat boxes, grids."""
    if kind == "sphere":  # n points on an ellipsoid: 2 n - 4 faces
        x = rng.normal(size=(n, 3))
        pts = x / np.linalg.norm(x, axis=1)[:, None] * rng.uniform(0.02, 0.06, size=3)
    elif kind == "blob":
        pts = rng.normal(size=(n, 3)) * rng.uniform(0.005, 0.05, size=3)
    elif kind == "box":  # coplanar faces split in two triangles
        pts = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
        pts = (pts - 0.5) * rng.uniform(0.01, 0.08, size=3)
    else:  # grid: many coplanar points on each face (zero-area triangles possible)
        g = np.linspace(-1, 1, 4)
        pts = np.array([[i, j, k] for i in g for j in g for k in g]) * 0.03
    return ConvexHull.from_points(pts + np.asarray(center))


HULL_KINDS = [("sphere", 4), ("sphere", 12), ("sphere", 52), ("sphere", 252), ("blob", 30),
              ("blob", 200), ("box", 8), ("grid", 64)]  # fmt: skip


def fixture(name: str, hull: ConvexHull) -> Fixture:
    return Fixture(name, hull, hull.vertices.copy())


def segments_of_every_kind(rng: np.random.Generator, hull: ConvexHull, n: int):
    """(n, 2, 3) segments around ``hull``: random, parallel to a face or an edge, touching
    a vertex, zero length, very long; radii (n,) including 0."""
    c = hull.centroid
    size = float(np.ptp(hull.vertices, axis=0).max())
    segs = np.empty((n, 2, 3))
    for i in range(n):
        kind = i % 6
        if kind == 0:  # random
            p = c + rng.normal(size=3) * size
            segs[i] = p, p + rng.normal(size=3) * size
        elif kind == 1:  # parallel to a face, above it
            f = rng.integers(len(hull.triangles))
            a, b, _ = hull.vertices[hull.triangles[f]]
            p = (
                hull.vertices[hull.triangles[f]].mean(axis=0)
                + hull.normals[f] * rng.uniform(-0.2, 0.5) * size
            )
            segs[i] = p, p + (b - a) * rng.uniform(0.2, 3)
        elif kind == 2:  # parallel to an edge
            e = hull.edges[rng.integers(len(hull.edges))]
            u, v = hull.vertices[e]
            p = (u + v) / 2 + (u + v - 2 * c) * rng.uniform(0.0, 1.5)
            segs[i] = p, p + (v - u) * rng.uniform(-2, 2)
        elif kind == 3:  # an endpoint on (or near) a vertex
            v = hull.vertices[rng.integers(len(hull.vertices))]
            p = v + (v - c) * rng.choice([0.0, 1e-9, 0.1])
            segs[i] = p, p + rng.normal(size=3) * size
        elif kind == 4:  # zero length
            p = c + rng.normal(size=3) * size
            segs[i] = p, p
        else:  # very long
            p = c + rng.normal(size=3) * size
            d = rng.normal(size=3)
            segs[i] = p - 10.0 * d, p + 10.0 * d
    radii = rng.uniform(0.0, 0.3 * size, size=n)
    radii[::7] = 0.0
    return segs, radii


def query_all(fixtures: FixtureSet, segs: np.ndarray, radii: np.ndarray):
    return {b: DistanceEngine(fixtures, b).query(segs, radii).copy() for b in BACKENDS}


def check_witnesses(res: ClosestPairs, segs: np.ndarray, radii: np.ndarray, hulls) -> None:
    """q = p + (d + r) n, |n| = 1, p on the axis, q on the hull surface (separated)."""
    d_axis = res.distance + radii[:, None]
    q = res.point_on_segment + d_axis[..., None] * res.normal
    np.testing.assert_allclose(q, res.point_on_fixture, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(res.normal, axis=-1), 1.0, atol=1e-12)
    a, b = segs[:, None, 0], segs[:, None, 1]
    t = np.einsum("smk,smk->sm", res.point_on_segment - a, b - a)
    dd = np.einsum("smk,smk->sm", b - a, b - a)
    off = (
        res.point_on_segment
        - a
        - np.where(dd > 0, t / np.where(dd > 0, dd, 1), 0)[..., None] * (b - a)
    )
    assert np.abs(off).max() <= 1e-9  # on the axis line ...
    assert (t >= -1e-9 * (1 + dd)).all() and (t <= dd * (1 + 1e-9) + 1e-12).all()  # ... in it
    for m, hull in enumerate(hulls):
        sep = res.feature_type[:, m] != FeatureType.PENETRATING
        sd = hull.signed_distance(res.point_on_fixture[sep, m])
        assert np.abs(sd).max(initial=0.0) <= 1e-9
        # independent check: the axis point's own distance to the hull is d + r
        sd_axis = hull.signed_distance(res.point_on_segment[sep, m])
        np.testing.assert_allclose(sd_axis, d_axis[sep, m], atol=1e-9)


@pytest.mark.parametrize(("kind", "n"), HULL_KINDS)
def test_backends_agree_on_hulls_of_4_to_500_faces(kind: str, n: int) -> None:
    rng = np.random.default_rng(HULL_KINDS.index((kind, n)))
    hulls = [random_hull(rng, kind, n, center=(0.1 * m, 0.0, 0.0)) for m in range(2)]
    fixtures = FixtureSet([fixture(f"h{m}", h) for m, h in enumerate(hulls)])
    segs, radii = segments_of_every_kind(rng, hulls[0], 300)
    res = query_all(fixtures, segs, radii)
    ref = res["brute"]
    pen = ref.feature_type == FeatureType.PENETRATING
    assert 0 < pen.sum() < pen.size  # both regimes are exercised
    for b in ("tracker", "coal"):
        assert ((res[b].feature_type == FeatureType.PENETRATING) == pen).all(), b
        err = np.abs(res[b].distance - ref.distance)
        assert err[~pen].max() <= SEP_TOL_M, (b, err[~pen].max())
        # the normal is unique when separated, but at contact distances (1e-11 m) the
        # witnesses' round-off (1e-17 m) already tilts it by 1e-6: compare above 1 µm
        far = ~pen & (ref.distance + radii[:, None] > 1e-6)
        atol = 1e-9 if b == "tracker" else 1e-6
        np.testing.assert_allclose(res[b].normal[far], ref.normal[far], atol=atol, err_msg=b)
    # penetrating: same sign, depth within 1e-6 m of coal's EPA
    assert (ref.distance[pen] + radii[np.nonzero(pen)[0]] <= 1e-12).all()
    assert np.abs(res["coal"].distance[pen] - ref.distance[pen]).max() <= PEN_TOL_M
    assert (res["tracker"].distance[pen] == ref.distance[pen]).all()
    for b in BACKENDS:
        check_witnesses(res[b], segs, radii, hulls)
    assert res["tracker"].fixture_names == ("h0", "h1")


def test_gradient_is_minus_normal_by_finite_differences() -> None:
    rng = np.random.default_rng(11)
    hull = random_hull(rng, "sphere", 52)
    fixtures = FixtureSet([fixture("h", hull)])
    segs, radii = segments_of_every_kind(rng, hull, 240)
    h = 1e-7
    for backend in BACKENDS:
        eng = DistanceEngine(fixtures, backend)
        base = eng.query(segs, radii).copy()
        sep = base.feature_type[:, 0] != FeatureType.PENETRATING
        d_axis = base.distance[:, 0] + radii
        fd = np.empty((len(segs), 3))
        fd_p, fd_m = np.empty_like(fd), np.empty_like(fd)
        for k in range(3):
            e = np.zeros(3)
            e[k] = h
            d_plus = eng.query(segs + e, radii).distance[:, 0].copy()
            d_minus = eng.query(segs - e, radii).distance[:, 0].copy()
            fd[:, k] = (d_plus - d_minus) / (2 * h)
            fd_p[:, k] = (d_plus - base.distance[:, 0]) / h
            fd_m[:, k] = (base.distance[:, 0] - d_minus) / h
        grad = -base.normal[:, 0]
        ok = sep & (d_axis > 1e-4)  # central differences need |h| << distance
        assert ok.sum() > 100
        np.testing.assert_allclose(fd[ok], grad[ok], atol=2e-5, err_msg=backend)
        if backend != "coal":  # exact SAT depth: piecewise linear, -normal on one side
            pen = ~sep & (d_axis < -1e-6)  # at exact contact (a vertex) no gradient exists
            one_side = np.minimum(
                np.abs(fd_p[pen] - grad[pen]).max(axis=1), np.abs(fd_m[pen] - grad[pen]).max(axis=1)
            )
            assert pen.sum() > 20 and (one_side <= 1e-6).all()


def test_fixture_add_remove_replace_is_picked_up() -> None:
    rng = np.random.default_rng(3)
    h0, h1, h2 = (random_hull(rng, "sphere", 30, center=(0.1 * m, 0, 0)) for m in range(3))
    fixtures = FixtureSet([fixture("a", h0)])
    segs, radii = segments_of_every_kind(rng, h1, 24)
    engines = {b: DistanceEngine(fixtures, b) for b in BACKENDS}

    def check(names):
        fresh = query_all(fixtures, segs, radii)["brute"]
        for b, eng in engines.items():
            res = eng.query(segs, radii)
            assert res.fixture_names == names and res.distance.shape == (24, len(names))
            np.testing.assert_allclose(res.distance, fresh.distance, atol=SEP_TOL_M, err_msg=b)
        assert engines["tracker"].last_fallback_count == 24 * len(names)  # all re-searched

    check(("a",))
    fixtures.add(fixture("b", h1))
    check(("a", "b"))
    fixtures.replace(fixture("a", h2))
    check(("a", "b"))
    fixtures.remove("b")
    check(("a",))
    fixtures.remove("a")
    for eng in engines.values():
        assert eng.query(segs, radii).distance.shape == (24, 0)


def test_results_are_read_only_views_and_copy_is_independent() -> None:
    rng = np.random.default_rng(4)
    fixtures = FixtureSet([fixture("a", random_hull(rng, "blob", 20))])
    eng = DistanceEngine(fixtures, "tracker")
    segs, radii = segments_of_every_kind(rng, fixtures.get("a").hull, 6)
    res = eng.query(segs, radii)
    kept = res.copy()
    with pytest.raises(ValueError):
        res.distance[0, 0] = 1.0
    eng.query(segs + 1.0, radii)
    assert not np.array_equal(res.distance, kept.distance)  # views follow the engine
    assert res.feature_type.dtype == np.int8 and res.feature_index.dtype == np.int64
    assert eng.query(segs[:2], radii[:2]).distance.shape == (2, 1)  # S may change
    d, idx = kept.min_per_segment()
    assert d.shape == (6,) and (idx == 0).all()


def test_engine_options_numpy_scalars_pass_and_absurd_values_are_refused() -> None:
    # n_segments of -1 or 1e12 reached numpy (ValueError, MemoryError); numpy scalars of
    # valid values were refused as "no number".
    fixtures = FixtureSet([fixture("a", random_hull(np.random.default_rng(5), "blob", 20))])
    for good in (np.int64(3), 3.0):
        assert DistanceEngine(fixtures, n_segments=good).query(
            np.zeros((3, 2, 3)), np.full(3, 0.01)
        ).distance.shape == (3, 1)
    for good in (np.float32(0.1), np.int64(1)):
        assert DistanceEngine(fixtures, cull_distance_m=good).cull_distance_m == float(good)
    for bad in (-1, 0, 10**12, 2.5, np.nan, True, "3"):
        with pytest.raises(InvalidInputError, match="n_segments"):
            DistanceEngine(fixtures, n_segments=bad)


def test_bad_inputs_raise_typed_errors() -> None:
    rng = np.random.default_rng(5)
    fixtures = FixtureSet([fixture("a", random_hull(rng, "blob", 20))])
    with pytest.raises(UnknownBackendError) as err:
        DistanceEngine(fixtures, "gjk")
    assert all(name in str(err.value) for name in BACKENDS)
    with pytest.raises(InvalidInputError):
        DistanceEngine([fixture("a", random_hull(rng, "blob", 20))], "brute")
    segs = np.zeros((2, 2, 3))
    for backend in BACKENDS:
        eng = DistanceEngine(fixtures, backend)
        bad = [
            (np.zeros((2, 3)), np.zeros(2)),
            (np.zeros((2, 2, 2)), np.zeros(2)),
            (segs, np.zeros(3)),
            (segs, np.array([0.1, -0.1])),
            (segs, np.array([0.1, np.nan])),
            (np.where(np.eye(3)[None, :2] > 0, np.inf, 0.0), np.zeros(2)),
            (np.full((2, 2, 3), np.nan), np.zeros(2)),
            ("segments", np.zeros(2)),
        ]
        for s, r in bad:
            with pytest.raises(InvalidInputError) as err:
                eng.query(s, r)
            # The message says which argument was wrong.
            assert "segments" in str(err.value) or "radii" in str(err.value), err.value
        # int, list and non-contiguous inputs are converted, not rejected
        res = eng.query(np.zeros((1, 2, 3), dtype=int).tolist(), [0])
        assert res.distance.shape == (1, 1)
        res = eng.query(np.zeros((2, 3, 2)).transpose(0, 2, 1), np.zeros(2))
        assert res.distance.shape == (2, 1)


def test_bench_quick_smoke(tmp_path) -> None:
    path = tmp_path / "bench" / "distance.json"
    out = run_distance_bench(str(path), quick=True)
    data = json.loads(path.read_text())
    for key in ("tracker_speedup_vs_brute_100", "tracker_vs_coal_batch", "whole_arm_median_us",
                "agreement_max_abs_m", "whole_arm_coal_batch_median_us",
                "single_500_brute_p99_us"):  # fmt: skip
        assert key in data and np.isfinite(data[key]) and data[key] == out[key]
    assert data["agreement_max_abs_m"] <= SEP_TOL_M


def _history_case():
    """300 capsules around a 60-point hull: the tracker's witnesses of some depend, by
    1 ulp, on the query before (two equally close features).
    """
    rng, c = np.random.default_rng(3), np.array([0.5, 0.0, 0.05])
    points = np.random.default_rng(1).normal(size=(60, 3)) * 0.02 + c
    fixtures = FixtureSet([Fixture.from_points(points, name="f", merge_radius=0.001)])
    queries = []
    for _ in range(300):
        a = c + rng.normal(size=3) * 0.03
        queries.append((np.array([[a, a + rng.normal(size=3) * 0.05]]), [rng.uniform(1e-3, 1e-2)]))
    return fixtures, queries


def _answer(pairs: ClosestPairs) -> np.ndarray:
    fields = (pairs.distance, pairs.point_on_segment, pairs.point_on_fixture, pairs.normal)
    return np.concatenate([f.ravel() for f in fields])


@pytest.mark.parametrize("backend", sorted(BACKENDS))
def test_forget_tracking_makes_an_answer_independent_of_the_queries_before(backend):
    # A controller's reset forgets the tracked features this way (FixtureDamper.reset):
    # its next cycles are a new controller's, to the bit.
    fixtures, queries = _history_case()
    engine, fresh = DistanceEngine(fixtures, backend), DistanceEngine(fixtures, backend)
    differ = 0
    for (segment, radius), (before, before_radius) in zip(queries, queries[::-1], strict=True):
        engine.query(before, before_radius)
        tracked = _answer(engine.query(segment, radius))
        engine.query(before, before_radius)
        engine.forget_tracking()
        fresh.forget_tracking()
        forgot = _answer(engine.query(segment, radius))
        assert np.array_equal(forgot, _answer(fresh.query(segment, radius)))
        differ += not np.array_equal(tracked, forgot)
    assert (differ > 0) == (backend == "tracker")  # the history mattered (1 of 300 here)
