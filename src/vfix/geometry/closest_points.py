"""Exact closest-point primitives between points, segments and triangles (numba kernels).

These are the building blocks of the traversal of Tang, Cao and Pan (2013), section
"Minimum distance calculation between the surgical instrument and all virtual fixtures":
the distance from the instrument axis :math:`PQ` to a triangle :math:`ABC` is the smallest
of :math:`d(PQ, AB)`, :math:`d(PQ, BC)`, :math:`d(PQ, CA)` (Figures 6-7),
:math:`d(P, ABC)`, :math:`d(Q, ABC)` (Figure 8), or zero when :math:`PQ` crosses the face.

Points are passed as 3-tuples of float64 [m] (numba keeps them in registers, so the
kernels allocate nothing). Every function returns the *squared* distance [m^2] so callers
compare without square roots, the parameters of the witness points, and for triangles the
closest feature in local numbering:

=========  ===========================================
``0``      face interior
``1 2 3``  edge ``(a, b)``, ``(b, c)``, ``(c, a)``
``4 5 6``  vertex ``a``, ``b``, ``c``
=========  ===========================================

All functions are ``@njit(cache=True)`` and can be called from Python for tests.
"""

from __future__ import annotations

import math

from numba import njit

#: Squared length [m^2] below which a segment or edge is treated as a point (1e-15 m).
ZERO_LENGTH2 = 1e-30

#: Triangle-local feature codes (see the module docstring).
TRI_FACE = 0
TRI_EDGE_AB, TRI_EDGE_BC, TRI_EDGE_CA = 1, 2, 3
TRI_VERTEX_A, TRI_VERTEX_B, TRI_VERTEX_C = 4, 5, 6


@njit(cache=True)
def _sub(u, v):
    return (u[0] - v[0], u[1] - v[1], u[2] - v[2])


@njit(cache=True)
def _dot(u, v):
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


@njit(cache=True)
def _cross(u, v):
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


@njit(cache=True)
def _lerp(a, t, d):
    """A + t d."""
    return (a[0] + t * d[0], a[1] + t * d[1], a[2] + t * d[2])


@njit(cache=True)
def _point_to_line_d2(p, a, t, d):
    """Squared distance [m^2] from ``p`` to the point :math:`a + t d`."""
    r = _sub(p, _lerp(a, t, d))
    return _dot(r, r)


@njit(cache=True)
def _clamp01(x):
    # Written so that NaN (0/0 of a degenerate input) maps to 0, never propagates.
    if x > 0.0:
        return x if x < 1.0 else 1.0
    return 0.0


@njit(cache=True)
def point_segment(p, a, b):
    r"""Closest point of segment :math:`a + t (b - a)`, :math:`t \in [0, 1]`, to ``p``.

    .. math:: t^* = \operatorname{clamp}\left(\frac{(p - a) \cdot (b - a)}
              {\lVert b - a \rVert^2}, 0, 1\right)

    Args:
        p: The query point [m], 3-tuple.
        a: Segment start [m], 3-tuple.
        b: Segment end [m], 3-tuple; ``a == b`` (zero length) is allowed.

    Returns:
        ``(d2, t)``: squared distance [m^2] and the segment parameter of the witness.
    """
    d = _sub(b, a)
    dd = _dot(d, d)
    t = 0.0 if dd <= ZERO_LENGTH2 else _clamp01(_dot(_sub(p, a), d) / dd)
    return _point_to_line_d2(p, a, t, d), t


@njit(cache=True)
def segment_segment(p0, p1, q0, q1):
    r"""Closest points of segments :math:`p(s) = p_0 + s d_1` and :math:`q(t) = q_0 + t d_2`.

    Minimises the convex quadratic :math:`\lVert p(s) - q(t) \rVert^2` over
    :math:`[0, 1]^2`: the common perpendicular of the lines (Figure 6),
    :math:`s = ((q_0 - p_0) \times d_2) \cdot n / \lVert n \rVert^2` with
    :math:`n = d_1 \times d_2`, clamped, then :math:`t` re-optimised for that :math:`s`
    and :math:`s` for a clamped :math:`t` (the endpoint cases of Figure 7). Exact for
    zero-length segments (point-segment) and for parallel segments (:math:`n = 0`: any
    :math:`s` is optimal before the re-optimisation, take 0).

    Returns:
        ``(d2, s, t)``: squared distance [m^2] and both segment parameters in [0, 1].
    """
    d1 = _sub(p1, p0)
    d2 = _sub(q1, q0)
    r = _sub(p0, q0)
    a = _dot(d1, d1)
    e = _dot(d2, d2)
    f = _dot(d2, r)
    if a <= ZERO_LENGTH2 and e <= ZERO_LENGTH2:
        s = 0.0
        t = 0.0
    elif a <= ZERO_LENGTH2:
        s = 0.0
        t = _clamp01(f / e)
    else:
        c = _dot(d1, r)
        if e <= ZERO_LENGTH2:
            t = 0.0
            s = _clamp01(-c / a)
        else:
            b = _dot(d1, d2)
            # Stationary point of the lines from cross products, not (b f - c e) /
            # (a e - b^2): that difference of near-equal products loses all digits for
            # near-parallel segments (|d1 x d2|^2 = a e - b^2 without the cancellation).
            n = _cross(d1, d2)
            nn = _dot(n, n)
            s = _clamp01(_dot(_cross(_sub(q0, p0), d2), n) / nn) if nn > 0.0 else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = _clamp01(-c / a)
            elif t > 1.0:
                t = 1.0
                s = _clamp01((b - c) / a)
    w = _sub(_lerp(p0, s, d1), _lerp(q0, t, d2))
    return _dot(w, w), s, t


@njit(cache=True)
def point_triangle(p, a, b, c):
    """Closest point of triangle :math:`abc` to ``p`` by Voronoi regions (Figure 8).

    The witness is :math:`x = u a + v b + w c` with barycentric :math:`u + v + w = 1`.
    Regions are tested vertex, edge, face in turn, so the face is only reported when the
    foot of the perpendicular is strictly inside. A zero-area triangle falls back to the
    three edges.

    Returns:
        ``(d2, u, v, w, feature)``: squared distance [m^2], barycentrics, and the local
        feature code (0 face, 1-3 edges ab/bc/ca, 4-6 vertices a/b/c).
    """
    ab = _sub(b, a)
    ac = _sub(c, a)
    ap = _sub(p, a)
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    if d1 <= 0.0 and d2 <= 0.0:
        return _dot(ap, ap), 1.0, 0.0, 0.0, TRI_VERTEX_A
    bp = _sub(p, b)
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    if d3 >= 0.0 and d4 <= d3:
        return _dot(bp, bp), 0.0, 1.0, 0.0, TRI_VERTEX_B
    cp = _sub(p, c)
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    if d6 >= 0.0 and d5 <= d6:
        return _dot(cp, cp), 0.0, 0.0, 1.0, TRI_VERTEX_C
    # Ericson tests vertex C after edge AB; the two regions never meet in a triangle of
    # non-zero area, so testing the three vertices first returns the same feature.
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0 and d1 - d3 > 0.0:
        v = d1 / (d1 - d3)
        return _point_to_line_d2(p, a, v, ab), 1.0 - v, v, 0.0, TRI_EDGE_AB
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0 and d2 - d6 > 0.0:
        w = d2 / (d2 - d6)
        return _point_to_line_d2(p, a, w, ac), 1.0 - w, 0.0, w, TRI_EDGE_CA
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0 and (d4 - d3) + (d5 - d6) > 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return _point_to_line_d2(p, b, w, _sub(c, b)), 0.0, 1.0 - w, w, TRI_EDGE_BC
    denom = va + vb + vc
    if denom > 0.0:
        v = vb / denom
        w = vc / denom
        r = _sub(ap, (v * ab[0] + w * ac[0], v * ab[1] + w * ac[1], v * ab[2] + w * ac[2]))
        return _dot(r, r), 1.0 - v - w, v, w, TRI_FACE
    # Zero-area triangle (collinear vertices): the closest point is on an edge.
    e_ab, t_ab = point_segment(p, a, b)
    e_bc, t_bc = point_segment(p, b, c)
    e_ca, t_ca = point_segment(p, c, a)
    if e_ab <= e_bc and e_ab <= e_ca:
        return e_ab, 1.0 - t_ab, t_ab, 0.0, TRI_EDGE_AB
    if e_bc <= e_ca:
        return e_bc, 0.0, 1.0 - t_bc, t_bc, TRI_EDGE_BC
    return e_ca, t_ca, 0.0, 1.0 - t_ca, TRI_EDGE_CA


@njit(cache=True)
def _edge_feature(t, edge_code, vertex_start, vertex_end):
    if t <= 0.0:
        return vertex_start
    if t >= 1.0:
        return vertex_end
    return edge_code


@njit(cache=True)
def segment_triangle(p0, p1, a, b, c, n):
    r"""Closest points of segment :math:`p_0 p_1` and triangle :math:`abc` (unit normal ``n``).

    The five candidates of the paper plus the crossing case:

    * With plane heights :math:`h_i = n \cdot (p_i - a)` of opposite signs, the crossing
      point :math:`p_0 + \frac{h_0}{h_0 - h_1} (p_1 - p_0)` inside the triangle gives 0.
    * :math:`d(p_i, abc)` (Figure 8): when the foot :math:`p_i - h_i n` is inside the
      triangle it is :math:`|h_i|`; otherwise it is a point-edge distance, never smaller
      than the segment-edge candidate below, so only the inside case is evaluated.
    * :math:`d(p_0 p_1, ab)`, :math:`d(p_0 p_1, bc)`, :math:`d(p_0 p_1, ca)`
      (:func:`segment_segment`).

    "Inside" uses the edge-plane tests :math:`(p - v_k) \cdot (n \times e_k) \ge 0`
    (signed by the triangle's orientation); a zero-area triangle has no inside and is
    covered by its edges. Ties keep the first candidate, so the face is preferred.

    Args:
        p0: Segment start [m], 3-tuple.
        p1: Segment end [m], 3-tuple (may coincide with ``p0``).
        a: First triangle vertex [m], 3-tuple.
        b: Second triangle vertex [m], 3-tuple.
        c: Third triangle vertex [m], 3-tuple.
        n: Unit normal of the triangle's plane (either side; only its line matters).

    Returns:
        ``(d2, s, x, feature)``: squared distance [m^2], the segment parameter of the
        witness :math:`p_0 + s (p_1 - p_0)`, the witness ``x`` on the triangle (3-tuple)
        and its local feature code.
    """
    ab, bc, ca = _sub(b, a), _sub(c, b), _sub(a, c)
    nab, nbc, nca = _cross(n, ab), _cross(n, bc), _cross(n, ca)  # edge normals in the plane
    o = _dot(nab, _sub(c, a))  # 2 * signed area; 0 for a zero-area triangle
    best = math.inf
    bs = 0.0
    x = a
    feat = TRI_FACE
    if o != 0.0:
        sg = 1.0 if o > 0.0 else -1.0
        pa0 = _sub(p0, a)
        pa1 = _sub(p1, a)
        h0 = _dot(n, pa0)
        h1 = _dot(n, pa1)
        u0 = sg * _dot(pa0, nab)
        v0 = sg * _dot(_sub(p0, b), nbc)
        w0 = sg * _dot(_sub(p0, c), nca)
        u1 = sg * _dot(pa1, nab)
        v1 = sg * _dot(_sub(p1, b), nbc)
        w1 = sg * _dot(_sub(p1, c), nca)
        if (h0 <= 0.0 <= h1 or h1 <= 0.0 <= h0) and h0 != h1:
            s = h0 / (h0 - h1)
            if (
                u0 + s * (u1 - u0) >= 0.0
                and v0 + s * (v1 - v0) >= 0.0
                and w0 + s * (w1 - w0) >= 0.0
            ):
                return 0.0, s, _lerp(p0, s, _sub(p1, p0)), TRI_FACE
        if u0 >= 0.0 and v0 >= 0.0 and w0 >= 0.0:
            best = h0 * h0
            x = _lerp(p0, -h0, n)
        if u1 >= 0.0 and v1 >= 0.0 and w1 >= 0.0 and h1 * h1 < best:
            best = h1 * h1
            bs = 1.0
            x = _lerp(p1, -h1, n)
    ee, se, te = segment_segment(p0, p1, a, b)
    if ee < best:
        best, bs, x = ee, se, _lerp(a, te, ab)
        feat = _edge_feature(te, TRI_EDGE_AB, TRI_VERTEX_A, TRI_VERTEX_B)
    ee, se, te = segment_segment(p0, p1, b, c)
    if ee < best:
        best, bs, x = ee, se, _lerp(b, te, bc)
        feat = _edge_feature(te, TRI_EDGE_BC, TRI_VERTEX_B, TRI_VERTEX_C)
    ee, se, te = segment_segment(p0, p1, c, a)
    if ee < best:
        best, bs, x = ee, se, _lerp(c, te, ca)
        feat = _edge_feature(te, TRI_EDGE_CA, TRI_VERTEX_C, TRI_VERTEX_A)
    return best, bs, x, feat
