r"""Broad phase: pairs provably farther than a cull distance skip the exact query.

With tens of convex pieces per organ most (capsule, piece) pairs are far apart, and the
exact tracker's cost grows with their number. Each fixture gets a bounding sphere
(centre :math:`c_m`, its hull's centroid, and radius :math:`R_m = \max_v |v - c_m|`,
recomputed when fixtures move); for a capsule with axis :math:`[a, b]` and radius
:math:`r`, 1-Lipschitz distances give the lower bound

.. math:: d_{sm} \ge \ell_{sm} = \operatorname{dist}(c_m, [a, b]) - R_m - r .

A pair with :math:`\ell_{sm} > D` (the cull distance) is not measured: its result is
:math:`\ell_{sm}` (a lower bound, never larger than the truth), the axis point nearest
the centre, the normal toward the centre, and feature type ``CULLED`` (4); its tracker
state is reset, so the pair is searched in full when it comes back within :math:`D`.
Consumers must treat a culled pair as "farther than :math:`D`": the QP filter's dampers
give it no row (``QPFilterParams.broad_phase_m``).
"""

from __future__ import annotations

import math

from numba import njit

from vfix.geometry.closest_points import point_segment

#: Feature type of a pair the broad phase did not measure.
CULLED = 4


@njit(cache=True)
def bounding_spheres(X, G, spheres):  # pragma: no cover  (compiled)
    """Write each fixture's (centroid, radius) [m] into ``spheres`` (M, 4)."""
    last = G.shape[0] - 1
    M, r0, V, F, E = G[last, 0], G[last, 1], G[last, 2], G[last, 3], G[last, 4]
    for m in range(M):
        c = V + F + E + m
        radius2 = 0.0
        for v in range(G[r0 + m, 0], G[r0 + m, 1]):
            d2 = 0.0
            for k in range(3):
                d2 += (X[v, k] - X[c, k]) ** 2
            radius2 = max(radius2, d2)
        for k in range(3):
            spheres[m, k] = X[c, k]
        spheres[m, 3] = math.sqrt(radius2)


@njit(cache=True)
def cull_pairs(seg, radii, spheres, cull_m, fout, ftype, iout, live):  # pragma: no cover
    """Mark in ``live`` (S, M) the pairs whose lower bound is within ``cull_m`` [m]; write
    the culled pairs' results (module docstring). Returns the number of live pairs.
    """
    count = 0
    for i in range(seg.shape[0]):
        a = (seg[i, 0, 0], seg[i, 0, 1], seg[i, 0, 2])
        b = (seg[i, 1, 0], seg[i, 1, 1], seg[i, 1, 2])
        for m in range(spheres.shape[0]):
            c = (spheres[m, 0], spheres[m, 1], spheres[m, 2])
            d2, s = point_segment(c, a, b)
            d = math.sqrt(d2)
            bound = d - spheres[m, 3] - radii[i]
            if bound <= cull_m or d == 0.0:
                live[i, m] = True
                count += 1
                continue
            live[i, m] = False
            fout[i, m, 0] = bound
            for k in range(3):
                p = a[k] + s * (b[k] - a[k])
                n = (c[k] - p) / d
                fout[i, m, 1 + k] = p
                fout[i, m, 4 + k] = p + n * (bound + radii[i])
                fout[i, m, 7 + k] = n
            ftype[i, m] = CULLED
            iout[i, m, 0] = -1
            iout[i, m, 1] = -1  # the tracker's UNKNOWN: a full search when it is live again
            iout[i, m, 2] = 0
    return count
