"""The tracker along continuous trajectories: equal to brute at every step, fallbacks counted.

Trajectories move, turn and stretch segments smoothly (1 kHz-like steps) around random
hulls of 4 to 500 faces, through contact and penetration and back out; some jump to
test the certificate (a stale feature must never be returned).
"""

from __future__ import annotations

import numpy as np
import pytest

from vfix.distance import DistanceEngine, FeatureType
from vfix.distance.brute import empty_outputs
from vfix.distance.tracker import TrackerBackend
from vfix.fixtures import Fixture, FixtureSet
from vfix.geometry.convex_hull import ConvexHull

STEPS = 250


def hull_on_sphere(rng: np.random.Generator, n_points: int, center, radius: float):
    x = rng.normal(size=(n_points, 3))
    x /= np.linalg.norm(x, axis=1)[:, None]
    return ConvexHull.from_points(np.asarray(center) + radius * x * rng.uniform(0.6, 1.0, 3))


def fixtures_for(rng: np.random.Generator, sizes: list[int]) -> FixtureSet:
    hulls = [hull_on_sphere(rng, n, (0.08 * m, 0.02 * m, 0.0), 0.03) for m, n in enumerate(sizes)]
    return FixtureSet([Fixture(f"f{m}", h, h.vertices.copy()) for m, h in enumerate(hulls)])


def trajectory(rng: np.random.Generator, n_seg: int, steps: int, speed: float, jump_every=0):
    """(steps, n_seg, 2, 3): smooth rotation, translation and length change per segment."""
    c0 = rng.normal(size=(n_seg, 3)) * 0.06 + [0.08, 0.02, 0.0]
    u0 = rng.normal(size=(n_seg, 3))
    w = rng.normal(size=(n_seg, 3)) * 2.0  # angular velocity [rad/s]
    v = rng.normal(size=(n_seg, 3)) * speed  # [m/s]
    length = rng.uniform(0.0, 0.15, n_seg)
    length[0] = 0.0  # one zero-length "segment" (a point / sphere)
    out = np.empty((steps, n_seg, 2, 3))
    for k in range(steps):
        t = k * 1e-3
        c = c0 + 0.05 * np.sin(v * t / 0.05)
        if jump_every and k % jump_every == jump_every - 1:
            c0 = c0 + rng.normal(size=c0.shape) * 0.03  # teleport: certificates must fail
        ang = w * t
        u = u0 + np.stack([np.sin(ang[:, 0]), np.cos(ang[:, 1]), np.sin(ang[:, 2])], 1)
        u /= np.linalg.norm(u, axis=1)[:, None]
        half = (length * (1.0 + 0.3 * np.sin(5 * t)))[:, None] / 2
        out[k, :, 0], out[k, :, 1] = c - half * u, c + half * u
    return out


def radial_approach(center, steps: int) -> np.ndarray:
    """(steps, 2, 3): an instrument pointing at ``center``, its tip sliding over the hull."""
    t = np.arange(steps) * 1e-3
    d = np.stack([np.cos(3 * t), np.sin(3 * t), 0.3 + 0.2 * np.sin(7 * t)], 1)
    d /= np.linalg.norm(d, axis=1)[:, None]
    tip = np.asarray(center) + (0.036 + 0.004 * np.sin(11 * t))[:, None] * d
    return np.stack([tip, tip + 0.1 * d], axis=1)


def run(fixtures, segs, radii):
    """Tracker and brute results at every step (copies), and the tracker engine."""
    trk = DistanceEngine(fixtures, "tracker")
    brt = DistanceEngine(fixtures, "brute")
    steps = [(trk.query(s, radii).copy(), brt.query(s, radii).copy()) for s in segs]
    return steps, trk


def assert_equal_to_brute(steps, radii) -> None:
    for k, (t, b) in enumerate(steps):
        pen = b.feature_type == FeatureType.PENETRATING
        assert ((t.feature_type == FeatureType.PENETRATING) == pen).all(), k
        np.testing.assert_allclose(t.distance, b.distance, atol=1e-12, rtol=0, err_msg=str(k))
        far = ~pen & (b.distance + radii[:, None] > 1e-6)
        np.testing.assert_allclose(t.normal[far], b.normal[far], atol=1e-9, err_msg=str(k))
        np.testing.assert_allclose(t.normal[pen], b.normal[pen], atol=0, err_msg=str(k))
        q = t.point_on_segment + (t.distance + radii[:, None])[..., None] * t.normal
        np.testing.assert_allclose(q, t.point_on_fixture, atol=1e-12)


@pytest.mark.parametrize(
    ("sizes", "speed", "seed"),
    [([20, 4], 0.05, 0), ([100, 100, 100], 0.05, 1), ([500], 0.1, 2), ([12, 52, 252], 0.3, 3)],
)
def test_tracker_equals_brute_along_smooth_trajectories(sizes, speed, seed) -> None:
    rng = np.random.default_rng(seed)
    fixtures = fixtures_for(rng, sizes)
    segs = trajectory(rng, 6, STEPS, speed)
    segs[:, 1] = radial_approach(fixtures.get("f0").hull.centroid, STEPS)
    radii = rng.uniform(0.0, 0.01, 6)
    steps, trk = run(fixtures, segs, radii)
    assert_equal_to_brute(steps, radii)
    pairs = 6 * len(sizes)
    assert trk.fallback_count >= pairs  # the first query searches every pair in full
    assert trk.fallback_count < 0.2 * STEPS * pairs  # ... and tracking does the rest
    kinds = {int(x) for t, _ in steps for x in np.unique(t.feature_type)}
    assert {FeatureType.FACE, FeatureType.EDGE, FeatureType.VERTEX} <= kinds


def test_tracker_through_penetration_and_jumps_stays_exact() -> None:
    rng = np.random.default_rng(7)
    fixtures = fixtures_for(rng, [52, 100])
    segs = trajectory(rng, 8, STEPS, 0.5, jump_every=25)
    radii = rng.uniform(0.0, 0.02, 8)
    steps, _ = run(fixtures, segs, radii)
    assert_equal_to_brute(steps, radii)
    pen_steps = sum(bool((b.feature_type == FeatureType.PENETRATING).any()) for _, b in steps)
    assert pen_steps > 10  # the trajectory really goes through the fixtures


def test_fallbacks_are_counted_per_query_and_in_total() -> None:
    rng = np.random.default_rng(8)
    fixtures = fixtures_for(rng, [52, 52])
    segs = trajectory(rng, 4, 60, 0.05)
    radii = np.full(4, 0.002)
    eng = DistanceEngine(fixtures, "tracker")
    per_query = []
    for s in segs:
        eng.query(s, radii)
        per_query.append(eng.last_fallback_count)
    assert per_query[0] == 8  # first call: every pair
    assert sum(per_query) == eng.fallback_count
    eng.query(segs[-1] + 0.2, radii)  # a jump: the old features are not certified
    assert eng.last_fallback_count > 0
    fixtures.add(Fixture("extra", fixtures.get("f0").hull, np.zeros((4, 3))))
    eng.query(segs[-1], radii)
    assert eng.last_fallback_count == 12  # new version: all pairs searched in full again
    eng.query(segs[-1], radii)
    assert eng.last_fallback_count == 0  # static: every tracked feature certified


def test_stale_state_is_certified_not_trusted() -> None:
    """A deliberately wrong remembered feature must be rejected by the certificate."""
    rng = np.random.default_rng(9)
    fixtures = fixtures_for(rng, [100])
    eng = DistanceEngine(fixtures, "brute")
    backend = TrackerBackend(eng.packed)
    segs = trajectory(rng, 30, 1, 0.0)[0]
    radii = np.zeros(30)
    ref = eng.query(segs, radii)
    G = eng.packed.G
    _, _, f0, f1, e0, e1 = G[G[-1, 1]]  # the fixture's face and edge ID ranges
    for kind, lo, hi in ((FeatureType.FACE, f0, f1), (FeatureType.EDGE, e0, e1)):
        fout, ftype, iout = empty_outputs(30, 1)
        iout[:, 0, 1] = kind
        iout[:, 0, 2] = rng.integers(lo, hi, size=30)  # random, mostly wrong features
        fallbacks = backend.bind(fout, ftype, iout)(segs, radii)
        assert fallbacks > 0
        np.testing.assert_allclose(fout[:, :, 0], ref.distance, atol=1e-12, rtol=0)


def test_remembered_face_does_not_hide_a_segment_inside() -> None:
    """Axis inside the hull behind a remembered face: must be reported penetrating."""
    rng = np.random.default_rng(10)
    fixtures = fixtures_for(rng, [100])
    hull = fixtures.get("f0").hull
    eng = DistanceEngine(fixtures, "brute")
    backend = TrackerBackend(eng.packed)
    c = hull.centroid
    segs = np.stack([c + rng.normal(size=(40, 3)) * 1e-3, c + rng.normal(size=(40, 3)) * 1e-3], 1)
    radii = np.zeros(40)
    ref = eng.query(segs, radii)
    assert (ref.feature_type == FeatureType.PENETRATING).all()
    G = eng.packed.G
    _, _, f0, f1, _, _ = G[G[-1, 1]]
    for face in range(f0, f1):
        fout, ftype, iout = empty_outputs(40, 1)
        iout[:, 0, 1], iout[:, 0, 2] = FeatureType.FACE, face
        backend.bind(fout, ftype, iout)(segs, radii)
        assert (ftype == FeatureType.PENETRATING).all()
        np.testing.assert_allclose(fout[:, :, 0], ref.distance, atol=1e-12, rtol=0)
