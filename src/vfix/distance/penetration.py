r"""Penetration depth of a segment in a convex polytope (separating-axis / EPA depth).

When the instrument axis :math:`S = [a, b]` intersects the fixture :math:`P`, the
translational penetration depth is the distance from the origin to the boundary of the
Minkowski difference :math:`P \ominus S = P + (-S)` (what EPA computes):

.. math:: \delta = \min_{\lVert n \rVert = 1} h_P(n) - \min(n \cdot a, n \cdot b),
          \qquad h_P(n) = \max_{v \in P} n \cdot v .

Every direction gives an upper bound (the supporting plane of :math:`P \ominus S` in
direction :math:`n` is at distance :math:`h(n)` from the origin), and the minimum is
attained at a facet normal of :math:`P \ominus S`: a face normal of :math:`P`, or
:math:`\pm (b - a) \times e` for an edge :math:`e` of :math:`P`, oriented outward (away
from the centroid). So the minimum over those candidates is exact. Translating the
segment by :math:`\delta n` makes it touch :math:`P`; the capsule's signed distance is
:math:`-\delta - r`.
"""

from __future__ import annotations

import math

from numba import njit

from vfix.geometry.closest_points import _cross, _dot, _sub, segment_segment

#: Edge axes with :math:`\\sin^2` of the segment-edge angle below this are skipped: the
#: facet they span degenerates and the adjacent face normals already bound it.
PARALLEL_SIN2 = 1e-20
#: Slack of the normal-cone test (sine); an axis this close to the cone has
#: :math:`h_P(n) - n \cdot v_e` below ``CONE_TOL`` times the hull size.
CONE_TOL = 1e-12
#: Plane-height difference [m] under which both endpoints count as equally deep.
TIE_HEIGHT = 1e-12


@njit(cache=True)
def segment_depth(a, b, m, V, nrm, off, edges, edge_faces, face_ptr, edge_ptr):
    r"""Penetration depth of segment ``[a, b]`` in fixture ``m`` and its escape direction.

    An edge axis :math:`n = \pm (b - a) \times e` is a facet normal of
    :math:`P \ominus S` only if it lies in the normal cone of the edge, the wedge between
    its two face normals :math:`n_1, n_2`; then the edge supports :math:`P` in direction
    :math:`n` and :math:`h_P(n) = n \cdot v_e` needs no search. Other edge axes are
    skipped (they only give upper bounds), as are axes nearly parallel to the edge.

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
    for e in range(edge_ptr[m], edge_ptr[m + 1]):
        i0 = edges[e, 0]
        v0 = (V[i0, 0], V[i0, 1], V[i0, 2])
        i1 = edges[e, 1]
        ev = (V[i1, 0] - v0[0], V[i1, 1] - v0[1], V[i1, 2] - v0[2])
        x = _cross(d, ev)
        xx = _dot(x, x)
        if xx <= PARALLEL_SIN2 * dd * _dot(ev, ev) or xx == 0.0:
            continue
        f1 = edge_faces[e, 0]
        f2 = edge_faces[e, 1]
        n1 = (nrm[f1, 0], nrm[f1, 1], nrm[f1, 2])
        n2 = (nrm[f2, 0], nrm[f2, 1], nrm[f2, 2])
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
        depth = _dot(n, v0) - min(_dot(n, a), _dot(n, b))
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
