"""Closest-point primitives against an exact rational reference (fractions.Fraction).

The reference minimises the same convex quadratics by enumerating every candidate (the
interior stationary point and each boundary piece) in exact arithmetic, so round-off in
the numba kernels is the only difference allowed. Cases: random, exactly parallel,
collinear, zero-length, touching, crossing and very long segments.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vfix.geometry.closest_points import (
    TRI_EDGE_AB,
    TRI_FACE,
    TRI_VERTEX_A,
    point_segment,
    point_triangle,
    segment_segment,
    segment_triangle,
)

N_CASES = 600  # per generator and primitive


def F(p):
    return tuple(Fraction(float(x)) for x in p)


def sub(u, v):
    return tuple(a - b for a, b in zip(u, v, strict=True))


def dot(u, v):
    return sum(a * b for a, b in zip(u, v, strict=True))


def cross(u, v):
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def lerp(a, t, d):
    return tuple(x + t * y for x, y in zip(a, d, strict=True))


def clamp(x):
    return min(max(x, Fraction(0)), Fraction(1))


def ref_point_segment(p, a, b):
    d = sub(b, a)
    dd = dot(d, d)
    t = clamp(dot(sub(p, a), d) / dd) if dd else Fraction(0)
    r = sub(p, lerp(a, t, d))
    return dot(r, r)


def ref_segment_segment(p0, p1, q0, q1):
    """min over [0,1]^2 of |p(s) - q(t)|^2: stationary point if inside, else the 4 edges."""
    d1, d2 = sub(p1, p0), sub(q1, q0)
    r = sub(p0, q0)
    a, b, e = dot(d1, d1), dot(d1, d2), dot(d2, d2)
    c, f = dot(d1, r), dot(d2, r)
    cands = [ref_point_segment(p0, q0, q1), ref_point_segment(p1, q0, q1)]
    cands += [ref_point_segment(q0, p0, p1), ref_point_segment(q1, p0, p1)]
    det = a * e - b * b
    if det:
        s = (b * f - c * e) / det
        t = (a * f - b * c) / det
        if 0 <= s <= 1 and 0 <= t <= 1:
            w = sub(lerp(p0, s, d1), lerp(q0, t, d2))
            cands.append(dot(w, w))
    return min(cands)


def ref_point_triangle(p, a, b, c):
    ab, ac, ap = sub(b, a), sub(c, a), sub(p, a)
    m00, m01, m11 = dot(ab, ab), dot(ab, ac), dot(ac, ac)
    det = m00 * m11 - m01 * m01
    cands = [ref_point_segment(p, a, b), ref_point_segment(p, b, c), ref_point_segment(p, c, a)]
    if det:
        r0, r1 = dot(ap, ab), dot(ap, ac)
        v = (m11 * r0 - m01 * r1) / det
        w = (m00 * r1 - m01 * r0) / det
        if v >= 0 and w >= 0 and v + w <= 1:
            x = tuple(a[k] + v * ab[k] + w * ac[k] for k in range(3))
            q = sub(p, x)
            cands.append(dot(q, q))
    return min(cands)


def ref_crosses(p0, p1, a, b, c):
    n = cross(sub(b, a), sub(c, a))
    if not dot(n, n):
        return False
    h0, h1 = dot(n, sub(p0, a)), dot(n, sub(p1, a))
    if h0 == h1 or (h0 > 0 and h1 > 0) or (h0 < 0 and h1 < 0):
        return False
    y = lerp(p0, h0 / (h0 - h1), sub(p1, p0))
    signs = [dot(cross(sub(v1, v0), sub(y, v0)), n) for v0, v1 in ((a, b), (b, c), (c, a))]
    return all(s >= 0 for s in signs)


def ref_segment_triangle(p0, p1, a, b, c):
    if ref_crosses(p0, p1, a, b, c):
        return Fraction(0)
    cands = [ref_point_triangle(p0, a, b, c), ref_point_triangle(p1, a, b, c)]
    cands += [ref_segment_segment(p0, p1, u, v) for u, v in ((a, b), (b, c), (c, a))]
    return min(cands)


def unit_normal(a, b, c):
    n = np.cross(np.subtract(b, a), np.subtract(c, a))
    return tuple(n / np.linalg.norm(n))


def t3(x):
    return tuple(float(v) for v in x)


def segment_pairs(rng: np.random.Generator, kind: str):
    """(p0, p1, q0, q1) of one adversarial kind, as 3-tuples of floats."""
    p0, p1, q0, q1 = rng.uniform(-1, 1, size=(4, 3))
    if kind == "parallel":  # dyadic factors keep the directions exactly parallel
        q1 = q0 + rng.choice([-2.0, -1.0, -0.5, 0.5, 1.0, 2.0, 4.0]) * (p1 - p0)
    elif kind == "collinear":
        d = p1 - p0
        q0 = p0 + rng.choice([-1.0, -0.5, 0.25, 0.75, 1.5]) * d
        q1 = q0 + rng.choice([-1.0, 0.5, 2.0]) * d
    elif kind == "zero_length":
        which = rng.integers(3)
        if which in (0, 2):
            p1 = p0.copy()
        if which in (1, 2):
            q1 = q0.copy()
    elif kind == "touching":
        q0 = p0 + rng.choice([0.0, 0.5, 1.0]) * (p1 - p0)
    elif kind == "long":
        p0, p1 = p0 * 1e3, p1 * 1e3
    elif kind == "tiny":
        q1 = q0 + 1e-9 * (q1 - q0)
    return t3(p0), t3(p1), t3(q0), t3(q1)


KINDS = ["random", "parallel", "collinear", "zero_length", "touching", "long", "tiny"]


def _scale(*pts):
    return 1.0 + max(max(abs(x) for x in p) for p in pts)


@pytest.mark.parametrize("kind", KINDS)
def test_segment_segment_matches_exact_reference(kind: str) -> None:
    rng = np.random.default_rng(KINDS.index(kind))
    for _ in range(N_CASES):
        p0, p1, q0, q1 = segment_pairs(rng, kind)
        d2, s, t = segment_segment(p0, p1, q0, q1)
        ref = float(ref_segment_segment(F(p0), F(p1), F(q0), F(q1))) ** 0.5
        tol = 1e-12 * _scale(p0, p1, q0, q1)
        assert abs(d2**0.5 - ref) <= tol, (kind, p0, p1, q0, q1, d2**0.5, ref)
        assert 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0
        w = np.array(p0) + s * np.subtract(p1, p0) - np.array(q0) - t * np.subtract(q1, q0)
        assert abs(np.linalg.norm(w) - d2**0.5) <= tol  # the witnesses realise the distance


def test_point_segment_matches_exact_reference() -> None:
    rng = np.random.default_rng(1)
    for k in range(N_CASES):
        p, a, b = (t3(x) for x in rng.uniform(-1, 1, size=(3, 3)))
        if k % 5 == 0:
            b = a  # zero length
        d2, t = point_segment(p, a, b)
        ref = float(ref_point_segment(F(p), F(a), F(b))) ** 0.5
        assert abs(d2**0.5 - ref) <= 1e-13
        assert 0.0 <= t <= 1.0


def triangle_cases(rng: np.random.Generator, kind: str):
    a, b, c = rng.uniform(-1, 1, size=(3, 3))
    p0, p1 = rng.uniform(-1.5, 1.5, size=(2, 3))
    n = np.cross(b - a, c - a)
    if kind == "in_plane":  # segment lying in the triangle's plane
        e1, e2 = b - a, c - a
        p0 = a + rng.uniform(-1, 2) * e1 + rng.uniform(-1, 2) * e2
        p1 = a + rng.uniform(-1, 2) * e1 + rng.uniform(-1, 2) * e2
    elif kind == "parallel_to_face":
        off = rng.uniform(0.01, 0.5) * n / np.linalg.norm(n)
        p0 = a + rng.uniform(0, 0.5) * (b - a) + rng.uniform(0, 0.5) * (c - a) + off
        p1 = p0 + rng.uniform(-1, 1) * (b - a)
    elif kind == "parallel_to_edge":
        p0 = a + rng.normal(size=3) * 0.3
        p1 = p0 + rng.choice([0.5, 1.0, 2.0]) * (c - b)
    elif kind == "vertex":
        p0 = a + rng.uniform(0, 0.3) * rng.normal(size=3)
    elif kind == "crossing":
        x = a + 0.3 * (b - a) + 0.3 * (c - a)
        p0, p1 = x + n * rng.uniform(0.1, 1), x - n * rng.uniform(0.1, 1)
    elif kind == "zero_length":
        p1 = p0.copy()
    elif kind == "long":
        d = rng.normal(size=3)
        p0, p1 = p0 - 1e3 * d, p0 + 1e3 * d
    return t3(p0), t3(p1), t3(a), t3(b), t3(c)


TRI_KINDS = [
    "random",
    "in_plane",
    "parallel_to_face",
    "parallel_to_edge",
    "vertex",
    "crossing",
    "zero_length",
    "long",
]


@pytest.mark.parametrize("kind", TRI_KINDS)
def test_segment_triangle_matches_exact_reference(kind: str) -> None:
    rng = np.random.default_rng(100 + TRI_KINDS.index(kind))
    for _ in range(N_CASES // 2):
        p0, p1, a, b, c = triangle_cases(rng, kind)
        d2, s, x, feat = segment_triangle(p0, p1, a, b, c, unit_normal(a, b, c))
        ref = float(ref_segment_triangle(F(p0), F(p1), F(a), F(b), F(c))) ** 0.5
        tol = 1e-12 * _scale(p0, p1, a, b, c)
        assert abs(d2**0.5 - ref) <= tol, (kind, p0, p1, a, b, c, d2**0.5, ref)
        p = np.array(p0) + s * np.subtract(p1, p0)
        assert abs(np.linalg.norm(p - np.array(x)) - d2**0.5) <= tol
        _assert_on_feature(np.array(x), np.array([a, b, c]), feat, tol)
        if kind == "crossing":
            assert d2 == 0.0 and feat == TRI_FACE


def _assert_on_feature(x, tri, feat: int, tol: float) -> None:
    """The witness lies on the triangle, on the feature the code names."""
    if feat >= TRI_VERTEX_A:
        assert np.linalg.norm(x - tri[feat - TRI_VERTEX_A]) <= tol
        return
    if feat >= TRI_EDGE_AB:
        u, v = tri[feat - 1], tri[feat % 3]
        d2, t = point_segment(tuple(x), tuple(u), tuple(v))
        assert d2**0.5 <= tol and 0.0 <= t <= 1.0
        return
    d2 = float(ref_point_triangle(F(x), F(tri[0]), F(tri[1]), F(tri[2])))
    assert d2**0.5 <= tol


def test_point_triangle_regions_and_reference() -> None:
    rng = np.random.default_rng(7)
    seen = set()
    for _ in range(N_CASES):
        p, a, b, c = (t3(v) for v in rng.uniform(-1, 1, size=(4, 3)))
        d2, u, v, w, feat = point_triangle(p, a, b, c)
        seen.add(feat)
        ref = float(ref_point_triangle(F(p), F(a), F(b), F(c))) ** 0.5
        assert abs(d2**0.5 - ref) <= 1e-12
        assert abs(u + v + w - 1.0) <= 1e-12 and min(u, v, w) >= -1e-12
        x = u * np.array(a) + v * np.array(b) + w * np.array(c)
        assert abs(np.linalg.norm(np.array(p) - x) - d2**0.5) <= 1e-12
        _assert_on_feature(x, np.array([a, b, c]), feat, 1e-12)
    assert seen == set(range(7))  # every Voronoi region was exercised


def test_degenerate_triangle_falls_back_to_edges() -> None:
    a, b, c = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (2.0, 0.0, 0.0)  # collinear
    d2, *_ = point_triangle((0.5, 1.0, 0.0), a, b, c)
    assert d2 == pytest.approx(1.0)
    d2, _, _, feat = segment_triangle((0.5, 1.0, -1.0), (0.5, 1.0, 1.0), a, b, c, (0.0, 0.0, 1.0))
    assert d2 == pytest.approx(1.0) and feat != TRI_FACE


coord = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
point = st.tuples(coord, coord, coord)


@settings(max_examples=300, deadline=None)
@given(point, point, point, point)
def test_segment_segment_hypothesis(p0, p1, q0, q1) -> None:
    d2, _, _ = segment_segment(p0, p1, q0, q1)
    ref = float(ref_segment_segment(F(p0), F(p1), F(q0), F(q1))) ** 0.5
    assert abs(d2**0.5 - ref) <= 1e-12


@settings(max_examples=300, deadline=None)
@given(point, point, point, point, point)
def test_segment_triangle_hypothesis(p0, p1, a, b, c) -> None:
    n = np.cross(np.subtract(b, a), np.subtract(c, a))
    if np.linalg.norm(n) < 1e-6:
        return  # nearly degenerate triangles: no trustworthy unit normal to pass in
    d2, _, _, _ = segment_triangle(p0, p1, a, b, c, unit_normal(a, b, c))
    ref = float(ref_segment_triangle(F(p0), F(p1), F(a), F(b), F(c))) ** 0.5
    assert abs(d2**0.5 - ref) <= 1e-12
