r"""Penetration depth of a segment in a convex polytope (separating-axis / EPA depth).

When the instrument axis :math:`S = [a, b]` intersects the fixture :math:`P`, the
translational penetration depth is the distance from the origin to the boundary of the
Minkowski difference :math:`P \ominus S = P + (-S)` (what EPA computes):

.. math:: \delta = \min_{\lVert n \rVert = 1} h_P(n) - \min(n \cdot a, n \cdot b),
          \qquad h_P(n) = \max_{v \in P} n \cdot v .

Every direction gives an upper bound (the supporting plane of :math:`P \ominus S` in
direction :math:`n` is at distance :math:`h(n)` from the origin), and the minimum is
attained at a facet normal of :math:`P \ominus S`: a face normal of :math:`P`, or
:math:`\pm (b - a) \times e` for an edge :math:`e` of :math:`P`, oriented outward (into
the edge's normal cone). So the minimum over those candidates is exact. Translating the
segment by :math:`\delta n` makes it touch :math:`P`; the capsule's signed distance is
:math:`-\delta - r`.
"""

from __future__ import annotations

import math

from numba import njit

from vfix.distance.packed_fixtures import fixture_row, point
from vfix.geometry.closest_points import _cross, _dot, _sub, segment_segment

#: Edge axes with :math:`\sin^2` of the segment-edge angle below this are skipped: the
#: facet they span degenerates and the adjacent face normals already bound it.
PARALLEL_SIN2 = 1e-20
#: Slack of the normal-cone test (sine); an axis this close to the cone has
#: :math:`h_P(n) - n \cdot v_e` below ``CONE_TOL`` times the hull size.
CONE_TOL = 1e-12
#: Plane-height difference [m] under which both endpoints count as equally deep.
TIE_HEIGHT = 1e-12
#: How far [m] a vertex may stand out beyond an edge's supporting plane (round-off) and
#: the edge still count as supporting the hull.
SUPPORT_TOL = 1e-9


@njit(cache=True)
def _support(n, m, X, G):
    r""":math:`h_P(n) = \max_v n \cdot v` over fixture ``m``'s vertices [m]."""
    row = fixture_row(G, m)
    h = -math.inf
    for v in range(G[row, 0], G[row, 1]):
        h = max(h, n[0] * X[v, 0] + n[1] * X[v, 1] + n[2] * X[v, 2])
    return h


@njit(cache=True)
def segment_depth(a, b, m, X, G):
    r"""Penetration depth of segment ``[a, b]`` in fixture ``m`` and its escape direction.

    An edge axis :math:`n = \pm (b - a) \times e` is a facet normal of
    :math:`P \ominus S` only if it lies in the normal cone of the edge, the wedge between
    its two face normals :math:`n_1, n_2`; then the edge supports :math:`P` in direction
    :math:`n` and :math:`h_P(n) = n \cdot v_e`. Other edge axes are skipped (they only
    give upper bounds), as are axes nearly parallel to the edge. The support is checked
    over the vertices all the same: a zero-area sliver triangle carries a neighbour's
    normal (:meth:`~vfix.geometry.convex_hull.ConvexHull.from_mesh`), the cone test
    trusted it, and an edge that supports nothing gave a depth too small, even negative:
    a penetrating shaft was reported 18.7 mm outside.

    Returns:
        ``(depth, n_out, s, face)``: the depth [m] (negative if the segment is in fact
        separated along the best axis), the unit outward escape direction ``n_out``
        (3-tuple), the segment parameter of the deepest point (a face axis picks the
        deeper endpoint, on a tie the middle of the part inside; an edge axis the point
        closest to the edge) and the face ID of the axis, or -1 for an edge axis.
    """
    d = _sub(b, a)
    dd = _dot(d, d)
    best = math.inf
    bn = (0.0, 0.0, 1.0)
    bface = -1
    bedge = -1
    row = fixture_row(G, m)
    for f in range(G[row, 2], G[row, 3]):
        n = point(X, f)
        depth = X[f, 3] - min(_dot(n, a), _dot(n, b))
        if depth < best:
            best, bn, bface = depth, n, f
    for e in range(G[row, 4], G[row, 5]):
        v0 = point(X, G[e, 0])
        ev = _sub(point(X, G[e, 1]), v0)
        x = _cross(d, ev)
        xx = _dot(x, x)
        if xx <= PARALLEL_SIN2 * dd * _dot(ev, ev) or xx == 0.0:
            continue
        n1 = point(X, G[e, 2])
        n2 = point(X, G[e, 3])
        c = _cross(n1, n2)
        cc = math.sqrt(_dot(c, c))
        if cc <= CONE_TOL:  # flat edge between coplanar faces: the face axis covers it
            continue
        inv = 1.0 / math.sqrt(xx)
        n = (x[0] * inv, x[1] * inv, x[2] * inv)
        if _dot(n, n1) + _dot(n, n2) < 0.0:  # the wedge (< pi) holds at most one of +-n
            n = (-n[0], -n[1], -n[2])
        if _dot(_cross(n1, n), c) < -CONE_TOL * cc or _dot(_cross(n, n2), c) < -CONE_TOL * cc:
            continue
        h = _dot(n, v0)
        if _support(n, m, X, G) > h + SUPPORT_TOL:
            continue  # the cone test trusted a sliver's copied normal: no support here
        depth = h - min(_dot(n, a), _dot(n, b))
        if depth < best:
            best, bn, bface, bedge = depth, n, -1, e
    if bedge >= 0:
        _, s, _ = segment_segment(a, b, point(X, G[bedge, 0]), point(X, G[bedge, 1]))
    else:
        hd = _dot(bn, d)
        s = _inside_middle(a, d, m, X, G) if abs(hd) <= TIE_HEIGHT else (1.0 if hd < 0.0 else 0.0)
    return best, bn, s, bface


@njit(cache=True)
def _inside_middle(a, d, m, X, G):
    r"""Middle of the segment's part inside fixture ``m`` (parameter in [0, 1]; 0.5 if
    round-off leaves no part): every point of a segment parallel to the escape face is
    equally deep, and the segment's own middle was 450 mm outside a box for a shaft
    running out of it along a face.
    """
    lo, hi = 0.0, 1.0
    row = fixture_row(G, m)
    for f in range(G[row, 2], G[row, 3]):
        n = point(X, f)
        over, rate = _dot(n, a) - X[f, 3], _dot(n, d)  # height above the plane at s = 0, 1/ds
        if rate > 0.0:
            hi = min(hi, -over / rate)
        elif rate < 0.0:
            lo = max(lo, -over / rate)
    return 0.5 * (lo + hi) if lo <= hi else 0.5


@njit(cache=True)
def most_aligned_face(n_out, m, X, G):
    """Face ID of fixture ``m`` whose outward normal is closest to ``n_out``."""
    row = fixture_row(G, m)
    best = -math.inf
    bf = G[row, 2]
    for f in range(G[row, 2], G[row, 3]):
        c = X[f, 0] * n_out[0] + X[f, 1] * n_out[1] + X[f, 2] * n_out[2]
        if c > best:
            best, bf = c, f
    return bf
