r"""Closest-feature tracking (the paper's acceleration, Figure 9), certified every cycle.

Per (segment, fixture) pair the tracker remembers the feature of the fixture that held the
closest point in the previous cycle and only searches the triangles around it:

* a face: that face;
* an edge: its two faces;
* a vertex: the faces around it.

The local answer :math:`(p, x)` (axis point, fixture point) is then *certified*: with the
outward normal :math:`n = (p - x) / \lVert p - x \rVert` (the face normal on a face),
the plane :math:`n \cdot y = n \cdot x` separates the fixture from the segment iff every
vertex :math:`w` adjacent to a vertex of the new closest feature satisfies
:math:`n \cdot w \le n \cdot x + \varepsilon`. A vertex with no higher neighbour
maximises a linear function over a convex polytope (the polytope lies in the cone of its
edges), so the check proves :math:`\max_P n \cdot y = n \cdot x`, and since :math:`p`
is the closest point of the segment to :math:`x`, the segment lies beyond the plane:
:math:`d(S, P) \ge n \cdot (p - x) = \lVert p - x \rVert`. The answer is exact.

Before the triangles, the previous vertex or edge itself is tried and certified (the
common case costs one point-segment distance). When the certificate fails, on contact or
penetration, on the first call and after the fixture set changed, the pair falls back to
the full search of ``brute.py``, exactly culled and seeded with the local candidate
(counted in ``DistanceEngine.fallback_count``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from vfix._bound_kernel import bind_kernel
from vfix.distance.broad_phase import bounding_spheres, cull_pairs
from vfix.distance.brute import (
    CONTACT_D2,
    EDGE,
    FACE,
    PENETRATING,
    VERTEX,
    global_feature,
    inputs_ok,
    separated_normal,
    solve_pair,
    triangle_distance,
    write_separated,
)
from vfix.distance.packed_fixtures import PackedFixtures, n_fixtures, point
from vfix.geometry.closest_points import point_segment, segment_segment

#: Certificate slack [m]: a neighbour may rise this far above the separating plane
#: (round-off of the witness and normal); far below the 1e-9 m agreement of backends.
CERT_EPS = 1e-12
#: State type of a pair that must be searched in full next time.
UNKNOWN = -1
_EVERY_PAIR = np.zeros((0, 0), dtype=np.bool_)  # _track_pairs' mask for every pair


@njit(cache=True)
def _certified(n, x, gtype, g, X, G):
    """True iff no neighbour of the feature's vertices is above the plane (n, x).

    A neighbour may rise up to ``CERT_EPS`` above it (round-off), but one that rises at
    all is no proof of a maximum: a margin hull's near-duplicate corners (1e-11 m apart)
    rise less than that and lead on to vertices millimetres higher, and the tracker kept a
    vertex 19.5 mm farther than the closest one. Such a neighbour's own neighbours are
    checked too (:func:`_plateau_below`).
    """
    hx = n[0] * x[0] + n[1] * x[1] + n[2] * x[2]
    top = hx + CERT_EPS
    count = 3 if gtype == FACE else (2 if gtype == EDGE else 1)
    tied = False
    for j in range(count):
        v = g if gtype == VERTEX else G[g, j]  # a face's / an edge's vertices: columns 0-2
        for k in range(G[v, 2], G[v, 3]):
            w = G[k, 1]
            h = n[0] * X[w, 0] + n[1] * X[w, 1] + n[2] * X[w, 2]
            if h > top:
                return False
            tied |= h > hx
    if not tied:
        return True
    for j in range(count):
        if not _plateau_below(n, hx, top, g if gtype == VERTEX else G[g, j], X, G):
            return False
    return True


@njit(cache=True)
def _plateau_below(n, hx, top, v, X, G):
    """No vertex above height ``top`` along ``n`` among ``v``'s neighbours, and, followed
    on, among the neighbours of every vertex above ``hx`` (and below ``top``): on a convex
    hull a plateau's top is the hull's.
    """
    stack, seen = [v], {v}
    while stack:
        u = stack.pop()
        for k in range(G[u, 2], G[u, 3]):
            w = G[k, 1]
            h = n[0] * X[w, 0] + n[1] * X[w, 1] + n[2] * X[w, 2]
            if h > top:
                return False
            if h > hx and w not in seen:
                seen.add(w)
                stack.append(w)
    return True


@njit(cache=True)
def _local_best(a, b, t, g, X, G):
    """Closest candidate triangle around feature (t, g): (d2, s, x, face, local feature)."""
    if t == FACE:
        d2, s, x, feat = triangle_distance(a, b, g, X, G)
        return d2, s, x, g, feat
    lo, hi = (2, 4) if t == EDGE else (G[g, 0], G[g, 1])
    best = math.inf
    bs = 0.0
    bx = (0.0, 0.0, 0.0)
    bf = -1
    bfeat = 0
    for k in range(lo, hi):
        f = G[g, k] if t == EDGE else G[k, 0]  # an edge's faces, or a vertex's CSR rows
        d2, s, x, feat = triangle_distance(a, b, f, X, G)
        if d2 < best:
            best, bs, bx, bf, bfeat = d2, s, x, f, feat
    return best, bs, bx, bf, bfeat


@njit(cache=True)
def _feature_first(a, b, t, g, X, G):
    """Distance to the previous vertex or edge itself: (d2, s, x, type, ID)."""
    if t == VERTEX:
        x = point(X, g)
        d2, s = point_segment(x, a, b)
        return d2, s, x, VERTEX, g
    e0 = point(X, G[g, 0])
    e1 = point(X, G[g, 1])
    d2, s, te = segment_segment(a, b, e0, e1)
    x = (e0[0] + te * (e1[0] - e0[0]), e0[1] + te * (e1[1] - e0[1]), e0[2] + te * (e1[2] - e0[2]))
    if te <= 0.0:
        return d2, s, x, VERTEX, G[g, 0]
    if te >= 1.0:
        return d2, s, x, VERTEX, G[g, 1]
    return d2, s, x, EDGE, g


@njit(cache=True)
def _accept(i, m, a, b, r, d2, s, x, gtype, g, X, G, out):
    """Certify a separated candidate; write it and the new state if it holds."""
    if d2 <= CONTACT_D2:
        return False
    if gtype == FACE:  # the face normal certifies nothing if the axis is behind the face
        h = 0.0
        for k in range(3):
            h += X[g, k] * (a[k] + s * (b[k] - a[k]) - x[k])
        if h <= 0.0:
            return False
    n = separated_normal(a, b, s, x, gtype, g, X)  # capsule -> fixture; outward is -n
    if not _certified((-n[0], -n[1], -n[2]), x, gtype, g, X, G):
        return False
    write_separated(i, m, a, b, r, d2, s, x, gtype, g, n, G, out)
    out[2][i, m, 1] = gtype
    out[2][i, m, 2] = g
    return True


@njit(cache=True)
def tracker_kernel(bound, seg, radii):  # pragma: no cover  (compiled)
    """Track all (S, M) pairs; the state ``iout[..., 1:]`` (type, ID) is updated.

    Per pair, in order, each step certified before it is accepted: the previous vertex or
    edge itself; the triangles around the previous feature (Figure 9); the full search
    (culled exactly, seeded with the local candidate), which also handles penetration.
    ``bound`` (:class:`~vfix._bound_kernel.BoundArgs`) holds (X, G, fout, ftype, iout);
    these and the other arguments as :func:`~vfix.distance.brute.brute_kernel`.

    Returns:
        The number of pairs that fell back to the full search in this call, or -1
        (nothing computed) if an input is NaN/inf or a radius negative.
    """
    X, G, fout, ftype, iout = bound.args
    if not inputs_ok(seg, radii):
        return -1
    return _track_pairs(X, G, _EVERY_PAIR, (fout, ftype, iout), seg, radii)


@njit(cache=True)
def culled_tracker_kernel(bound, seg, radii):  # pragma: no cover  (compiled)
    """:func:`tracker_kernel` behind the broad phase (:mod:`vfix.distance.broad_phase`):
    the pairs farther than ``cull_m`` [m] are written as culled, the others (marked in
    ``live`` (S, M)) tracked; -1 (nothing computed) on NaN/inf or a negative radius.
    ``bound`` holds (X, G, spheres, cull_m, live, fout, ftype, iout).
    """
    X, G, spheres, cull_m, live, fout, ftype, iout = bound.args
    if not inputs_ok(seg, radii):
        return -1
    cull_pairs(seg, radii, spheres, cull_m, fout, ftype, iout, live)
    return _track_pairs(X, G, live, (fout, ftype, iout), seg, radii)


@njit(cache=True)
def _track_pairs(X, G, live, out, seg, radii):
    """Track the pairs ``live`` (S, M) marks, or every pair if it is empty; returns the
    number of full-search fallbacks.
    """
    every = live.size == 0
    fallbacks = 0
    for i in range(seg.shape[0]):
        a = (seg[i, 0, 0], seg[i, 0, 1], seg[i, 0, 2])
        b = (seg[i, 1, 0], seg[i, 1, 1], seg[i, 1, 2])
        for m in range(n_fixtures(G)):
            if every or live[i, m]:
                fallbacks += _track_pair(i, m, a, b, radii[i], X, G, out)
    return fallbacks


@njit(cache=True)
def _track_pair(i, m, a, b, r, X, G, out):
    """Track pair (i, m) (see :func:`tracker_kernel`); 1 if it fell back to the full search."""
    iout = out[2]
    t = iout[i, m, 1]
    g0 = iout[i, m, 2]
    best = math.inf
    s, x, f, feat = 0.0, a, -1, 0
    if t in (VERTEX, EDGE):
        d2, s1, x1, gtype, g = _feature_first(a, b, t, g0, X, G)
        if _accept(i, m, a, b, r, d2, s1, x1, gtype, g, X, G, out):
            return 0
    if t in (FACE, EDGE, VERTEX):
        best, s, x, f, feat = _local_best(a, b, t, g0, X, G)
        gtype, g = global_feature(f, feat, G)
        if _accept(i, m, a, b, r, best, s, x, gtype, g, X, G, out):
            return 0
        if best <= CONTACT_D2:
            best = math.inf  # contact: let the full search find the penetration
    gtype, g = solve_pair(i, m, a, b, r, X, G, out, True, best, s, x, f, feat)
    iout[i, m, 1] = gtype if gtype != PENETRATING else UNKNOWN
    iout[i, m, 2] = g
    return 1


class TrackerBackend:
    """Per-pair closest-feature tracking with certificates (see the module docstring).

    The state lives in the result buffers (``iout[..., 1:]``); fresh buffers, i.e. the
    first query, a new number of capsules or a changed fixture set, start from "unknown",
    so every pair is searched in full once.
    """

    name = "tracker"

    def __init__(self, packed: PackedFixtures) -> None:
        self.packed = packed
        self.spheres = np.zeros((packed.n_fixtures, 4))  # the broad phase's, see place()
        bounding_spheres(packed.X, packed.G, self.spheres)

    def bind(self, fout: np.ndarray, ftype: np.ndarray, iout: np.ndarray, cull_m=None):
        """``run(seg, radii) -> fallbacks`` writing into these buffers (-1 on bad input);
        with ``cull_m`` [m], pairs the broad phase proves farther are not measured.
        """
        X, G = self.packed.X, self.packed.G
        # seg and radii as the engine passes them: float64, flags.carray.
        example = np.zeros((fout.shape[0], 2, 3)), np.zeros(fout.shape[0])
        if cull_m is None:
            return bind_kernel(tracker_kernel, (X, G, fout, ftype, iout), *example)
        live = np.zeros(ftype.shape, dtype=np.bool_)
        return bind_kernel(
            culled_tracker_kernel,
            (X, G, self.spheres, float(cull_m), live, fout, ftype, iout),
            *example,
        )

    def place(self, rotations, translations) -> None:
        """Recompute the bounding spheres from the (already placed) packed geometry."""
        bounding_spheres(self.packed.X, self.packed.G, self.spheres)
