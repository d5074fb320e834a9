"""Penetration depth of a segment in a convex polytope (separating-axis / EPA depth).

When the instrument axis :math:`S = [a, b]` intersects the fixture :math:`P`, the
translational penetration depth is the distance from the origin to the boundary of the
Minkowski difference :math:`P \\ominus S = P + (-S)` (what EPA computes):

.. math:: \\delta = \\min_{\\lVert n \\rVert = 1} h_P(n) - \\min(n \\cdot a, n \\cdot b),
          \\qquad h_P(n) = \\max_{v \\in P} n \\cdot v .

Every direction gives an upper bound (the supporting plane of :math:`P \\ominus S` in
direction :math:`n` is at distance :math:`h(n)` from the origin), and the minimum is
attained at a facet normal of :math:`P \\ominus S`: a face normal of :math:`P`, or
:math:`\\pm (b - a) \\times e` for an edge :math:`e` of :math:`P`, oriented outward (away
from the centroid). So the minimum over those candidates is exact. Translating the
segment by :math:`\\delta n` makes it touch :math:`P`; the capsule's signed distance is
:math:`-\\delta - r`.
"""

from __future__ import annotations

import math

from numba import njit

from vfix.geometry.closest_points import _cross, _dot, _sub, segment_segment

#: Edge axes with :math:`\\sin^2` of the segment-edge angle below this are skipped: the
#: facet they span degenerates and the adjacent face normals already bound it.
PARALLEL_SIN2 = 1e-20
#: Plane-height difference [m] under which both endpoints count as equally deep.
TIE_HEIGHT = 1e-12


@njit(cache=True)
def support_value(n, v0, V, vn_ptr, vn_idx):
    """:math:`h_P(n) = \\max_v n \\cdot v` by steepest ascent over the vertex graph.

    A vertex none of whose neighbours is higher is a global maximum on a convex polytope
    (the polytope lies in the cone of its edges), so the climb is exact.

    Args:
        n: Direction (3-tuple). v0: Global start vertex. V, vn_ptr, vn_idx: Packed arrays.

    Returns:
        ``(h, v)``: the support value [m] and a maximising global vertex.
    """
    v = v0
    hv = n[0] * V[v, 0] + n[1] * V[v, 1] + n[2] * V[v, 2]
    while True:
        best = v
        for k in range(vn_ptr[v], vn_ptr[v + 1]):
            w = vn_idx[k]
            hw = n[0] * V[w, 0] + n[1] * V[w, 1] + n[2] * V[w, 2]
            if hw > hv:
                hv = hw
                best = w
        if best == v:
            return hv, v
        v = best


@njit(cache=True)
def segment_depth(a, b, m, V, nrm, off, edges, vn_ptr, vn_idx, face_ptr, edge_ptr, centroids):
    """Penetration depth of segment ``[a, b]`` in fixture ``m`` and its escape direction.

    Returns:
        ``(depth, n_out, s, face)``: the depth [m] (negative if the segment is in fact
        separated along the best axis), the unit outward escape direction ``n_out``
        (3-tuple), the segment parameter of the deepest point (a face axis picks the
        deeper endpoint, the midpoint on a tie; an edge axis the point closest to the
        edge) and the global face of the axis, or -1 for an edge axis.
    """
    d = _sub(b, a)
    dd = _dot(d, d)
    best = math.inf
    bn = (0.0, 0.0, 1.0)
    bface = -1
    bedge = -1
    for f in range(face_ptr[m], face_ptr[m + 1]):
        n = (nrm[f, 0], nrm[f, 1], nrm[f, 2])
        depth = off[f] - min(_dot(n, a), _dot(n, b))
        if depth < best:
            best, bn, bface = depth, n, f
    c = (centroids[m, 0], centroids[m, 1], centroids[m, 2])
    for e in range(edge_ptr[m], edge_ptr[m + 1]):
        i0 = edges[e, 0]
        v0 = (V[i0, 0], V[i0, 1], V[i0, 2])
        i1 = edges[e, 1]
        ev = (V[i1, 0] - v0[0], V[i1, 1] - v0[1], V[i1, 2] - v0[2])
        x = _cross(d, ev)
        xx = _dot(x, x)
        if xx <= PARALLEL_SIN2 * dd * _dot(ev, ev) or xx == 0.0:
            continue
        inv = 1.0 / math.sqrt(xx)
        n = (x[0] * inv, x[1] * inv, x[2] * inv)
        if _dot(n, _sub(v0, c)) < 0.0:  # the facet normal points away from the interior
            n = (-n[0], -n[1], -n[2])
        h, _ = support_value(n, i0, V, vn_ptr, vn_idx)
        depth = h - min(_dot(n, a), _dot(n, b))
        if depth < best:
            best, bn, bface, bedge = depth, n, -1, e
    if bedge >= 0:
        i0 = edges[bedge, 0]
        i1 = edges[bedge, 1]
        _, s, _ = segment_segment(
            a, b, (V[i0, 0], V[i0, 1], V[i0, 2]), (V[i1, 0], V[i1, 1], V[i1, 2])
        )
    else:
        hd = _dot(bn, d)
        s = 0.5 if abs(hd) <= TIE_HEIGHT else (1.0 if hd < 0.0 else 0.0)
    return best, bn, s, bface


@njit(cache=True)
def most_aligned_face(n_out, m, nrm, face_ptr):
    """Global face of fixture ``m`` whose outward normal is closest to ``n_out``."""
    best = -math.inf
    bf = face_ptr[m]
    for f in range(face_ptr[m], face_ptr[m + 1]):
        c = nrm[f, 0] * n_out[0] + nrm[f, 1] * n_out[1] + nrm[f, 2] * n_out[2]
        if c > best:
            best, bf = c, f
    return bf
