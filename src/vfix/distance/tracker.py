"""Closest-feature tracking (the paper's acceleration, Figure 9), certified every cycle.

Per (segment, fixture) pair the tracker remembers the feature of the fixture that held the
closest point in the previous cycle and only searches the triangles around it:

* a face: that face;
* an edge: its two faces;
* a vertex: the faces around it.

The local answer :math:`(p, x)` (axis point, fixture point) is then *certified*: with the
outward normal :math:`n = (p - x) / \\lVert p - x \\rVert` (the face normal on a face),
the plane :math:`n \\cdot y = n \\cdot x` separates the fixture from the segment iff every
vertex :math:`w` adjacent to a vertex of the new closest feature satisfies
:math:`n \\cdot w \\le n \\cdot x + \\varepsilon`. A vertex with no higher neighbour
maximises a linear function over a convex polytope (the polytope lies in the cone of its
edges), so the check proves :math:`\\max_P n \\cdot y = n \\cdot x`, and since :math:`p`
is the closest point of the segment to :math:`x`, the segment lies beyond the plane:
:math:`d(S, P) \\ge n \\cdot (p - x) = \\lVert p - x \\rVert`. The answer is exact.

When the certificate fails, on contact or penetration, on the first call and after the
fixture set changed, the pair falls back to the full search of ``brute.py`` (counted).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from vfix.distance.brute import (
    CONTACT_D2,
    EDGE,
    FACE,
    PENETRATING,
    VERTEX,
    global_feature,
    separated_normal,
    solve_pair,
    triangle_distance,
    write_separated,
)

#: Certificate slack [m]: a neighbour may rise this far above the separating plane
#: (round-off of the witness and normal); far below the 1e-9 m agreement of backends.
CERT_EPS = 1e-12
#: State type of a pair that must be searched in full next time.
UNKNOWN = -1


@njit(cache=True)
def _certified(n, x, gtype, g, V, tri, edges, vn_ptr, vn_idx):
    """True iff no neighbour of the feature's vertices is above the plane (n, x)."""
    hx = n[0] * x[0] + n[1] * x[1] + n[2] * x[2] + CERT_EPS
    count = 3 if gtype == FACE else (2 if gtype == EDGE else 1)
    for j in range(count):
        if gtype == FACE:
            v = tri[g, j]
        elif gtype == EDGE:
            v = edges[g, j]
        else:
            v = g
        for k in range(vn_ptr[v], vn_ptr[v + 1]):
            w = vn_idx[k]
            if n[0] * V[w, 0] + n[1] * V[w, 1] + n[2] * V[w, 2] > hx:
                return False
    return True


@njit(cache=True)
def _local_best(a, b, t, g, V, tri, nrm, edge_faces, vf_ptr, vf_idx):
    """Closest candidate triangle around feature (t, g): (d2, s, x, face, local feature)."""
    if t == FACE:
        d2, s, x, feat = triangle_distance(a, b, g, V, tri, nrm)
        return d2, s, x, g, feat
    if t == EDGE:
        lo, hi = 0, 2
    else:
        lo, hi = vf_ptr[g], vf_ptr[g + 1]
    best = math.inf
    bs = 0.0
    bx = (0.0, 0.0, 0.0)
    bf = -1
    bfeat = 0
    for k in range(lo, hi):
        f = edge_faces[g, k] if t == EDGE else vf_idx[k]
        d2, s, x, feat = triangle_distance(a, b, f, V, tri, nrm)
        if d2 < best:
            best, bs, bx, bf, bfeat = d2, s, x, f, feat
    return best, bs, bx, bf, bfeat


@njit(cache=True)
def tracker_kernel(seg, radii, geo, out, st_type, st_index):
    """Track all (S, M) pairs; ``st_type``/``st_index`` (global) are read and updated.

    Returns:
        The number of pairs that fell back to the full search in this call.
    """
    V, tri, nrm, off, edges, edge_faces, face_edges, vf_ptr, vf_idx = geo[:9]
    vn_ptr, vn_idx = geo[9], geo[10]
    n_fix = geo[11].shape[0] - 1
    fallbacks = 0
    for i in range(seg.shape[0]):
        a = (seg[i, 0, 0], seg[i, 0, 1], seg[i, 0, 2])
        b = (seg[i, 1, 0], seg[i, 1, 1], seg[i, 1, 2])
        r = radii[i]
        for m in range(n_fix):
            t = st_type[i, m]
            if t == FACE or t == EDGE or t == VERTEX:
                d2, s, x, f, feat = _local_best(
                    a, b, t, st_index[i, m], V, tri, nrm, edge_faces, vf_ptr, vf_idx
                )
                if d2 > CONTACT_D2:
                    gtype, g = global_feature(f, feat, tri, face_edges)
                    n = separated_normal(a, b, s, x, d2, gtype, g, nrm)
                    # n points capsule -> fixture; the certificate uses the outward -n.
                    if _certified((-n[0], -n[1], -n[2]), x, gtype, g, V, tri, edges, vn_ptr, vn_idx):
                        write_separated(i, m, a, b, r, d2, s, x, gtype, g, n, out)
                        st_type[i, m] = gtype
                        st_index[i, m] = g
                        continue
            fallbacks += 1
            gtype, g = solve_pair(i, m, a, b, r, geo, out)
            st_type[i, m] = gtype if gtype != PENETRATING else UNKNOWN
            st_index[i, m] = g
    return fallbacks


def empty_state(n_seg: int, n_fix: int) -> tuple[np.ndarray, np.ndarray]:
    """Tracker state (type int8, global index int64), all pairs unknown (full search)."""
    return np.full((n_seg, n_fix), UNKNOWN, dtype=np.int8), np.zeros((n_seg, n_fix), np.int64)
