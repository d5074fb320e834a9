r"""The exact distance from points outside a convex hull to its surface (compiled).

For each point :math:`x` and each triangle :math:`(a, b, c)` with normal
:math:`n = (b - a) \times (c - a)`: the projection's barycentric weights
:math:`v = (x - a) \cdot \frac{(c - a) \times n}{|n|^2}`,
:math:`w = (x - a) \cdot \frac{n \times (b - a)}{|n|^2}`; inside the triangle
(:math:`v, w \ge 0`, :math:`v + w \le 1`) the squared distance is
:math:`((x - a) \cdot n)^2 / |n|^2`, and always at most the squared distance to each
edge's closest point :math:`p_0 + \mathrm{clip}(t, 0, 1)\, e`. The smallest over all
triangles is the answer.

It is the arithmetic of the numpy version it replaced (the same products and divisions,
each dot product summed in ``np.einsum``'s order, :func:`~vfix._numpy_dot.einsum_dot3`),
so every fixture built from marks, and every episode record that follows from one, stays
what it was to the bit; ``tests/test_convex_hull.py`` checks the equality against that
numpy version. Compiled, it
needs no (points x faces x 3) temporaries: set-up that measures thousands of points
(marking, reach, coverage) was spending most of its time allocating them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vfix._numpy_dot import einsum_dot3 as dot


@njit(cache=True, inline="always")
def _cross(a0, a1, a2, b0, b1, b2):  # pragma: no cover  (compiled)
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True)
def _face_terms(V, T):  # pragma: no cover  (compiled)
    """Per triangle, (F, 23): corner a, n, |n|^2 (1 when zero), whether |n|^2 > 0, the
    barycentric rows (c - a) x n / |n|^2 and n x (b - a) / |n|^2, the edges b - a,
    c - b and a - c.
    """
    F = T.shape[0]
    out = np.empty((F, 23))
    for f in range(F):
        i, j, k = T[f, 0], T[f, 1], T[f, 2]
        a0, a1, a2 = V[i, 0], V[i, 1], V[i, 2]
        b0, b1, b2 = V[j, 0], V[j, 1], V[j, 2]
        c0, c1, c2 = V[k, 0], V[k, 1], V[k, 2]
        ab0, ab1, ab2 = b0 - a0, b1 - a1, b2 - a2
        ac0, ac1, ac2 = c0 - a0, c1 - a1, c2 - a2
        bc0, bc1, bc2 = c0 - b0, c1 - b1, c2 - b2
        n0, n1, n2 = _cross(ab0, ab1, ab2, ac0, ac1, ac2)
        nn = dot(n0, n1, n2, n0, n1, n2)
        good = nn > 0.0
        if not good:
            nn = 1.0
        v0, v1, v2 = _cross(ac0, ac1, ac2, n0, n1, n2)
        w0, w1, w2 = _cross(n0, n1, n2, ab0, ab1, ab2)
        row = (
            a0, a1, a2, n0, n1, n2, nn, 1.0 if good else 0.0,
            v0 / nn, v1 / nn, v2 / nn, w0 / nn, w1 / nn, w2 / nn,
            ab0, ab1, ab2, bc0, bc1, bc2, -ac0, -ac1, -ac2,
        )  # fmt: skip
        for m in range(23):
            out[f, m] = row[m]
    return out


@njit(cache=True, inline="always")
def _edge_sq(x0, x1, x2, p0, p1, p2, e0, e1, e2):  # pragma: no cover  (compiled)
    q0, q1, q2 = x0 - p0, x1 - p1, x2 - p2
    ee = dot(e0, e1, e2, e0, e1, e2)
    t = dot(q0, q1, q2, e0, e1, e2) / (ee if ee > 0.0 else 1.0)
    t = min(max(t, 0.0), 1.0)
    r0, r1, r2 = q0 - t * e0, q1 - t * e1, q2 - t * e2
    return dot(r0, r1, r2, r0, r1, r2)


@njit(cache=True)
def min_sq_distance(X, V, T):  # pragma: no cover  (compiled)
    """Squared distance from each point of ``X`` (P, 3) [m] to its closest triangle of the
    mesh (``V`` (N, 3) [m], ``T`` (F, 3) corner indices), (P,) [m^2].
    """
    terms = _face_terms(V, T)
    out = np.empty(X.shape[0])
    for p in range(X.shape[0]):
        x0, x1, x2 = X[p, 0], X[p, 1], X[p, 2]
        best = np.inf
        for f in range(T.shape[0]):
            g = terms[f]
            ap0, ap1, ap2 = x0 - g[0], x1 - g[1], x2 - g[2]
            v = dot(ap0, ap1, ap2, g[8], g[9], g[10])
            w = dot(ap0, ap1, ap2, g[11], g[12], g[13])
            d = np.inf
            if g[7] > 0.0 and v >= 0.0 and w >= 0.0 and v + w <= 1.0:
                h = dot(ap0, ap1, ap2, g[3], g[4], g[5])
                d = h * h / g[6]
            # The edges from a, from b and from c, in the numpy version's order.
            d = min(d, _edge_sq(x0, x1, x2, g[0], g[1], g[2], g[14], g[15], g[16]))
            i = T[f, 1]
            d = min(d, _edge_sq(x0, x1, x2, V[i, 0], V[i, 1], V[i, 2], g[17], g[18], g[19]))
            i = T[f, 2]
            d = min(d, _edge_sq(x0, x1, x2, V[i, 0], V[i, 1], V[i, 2], g[20], g[21], g[22]))
            best = min(best, d)
        out[p] = best
    return out
