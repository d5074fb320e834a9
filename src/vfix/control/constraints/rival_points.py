r"""Where a capsule's closest point to a fixture can jump to: its *rivals* (the math and
why: "Rivals" in :mod:`vfix.control.constraints.fixture_damper`; the rows:
:mod:`vfix.control.constraints.damper_rows`).

Along the capsule's axis :math:`a + t u` the distance of the axis points to a convex
fixture is convex in :math:`t`, so the minimum can jump only within its flat part: from
the witness toward each end of the axis (within the fixture's extent along it), the rival
is the farthest point where the distance still grows by at most :data:`RIVAL_SLOPE` per
metre, found by :data:`RIVAL_BISECTIONS` bisection steps over exact point distances.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vfix.distance.brute import full_search
from vfix.distance.penetration import _support

#: A rival is where the distance along the capsule's axis starts to grow by more than
#: this [m/m]: a face tilted by less than ~11 deg against the axis counts as flat.
RIVAL_SLOPE = 0.2
#: Bisection steps for a rival: 2^-10 of the fixture's extent along the axis.
RIVAL_BISECTIONS = 10


@njit(cache=True)
def _axis_slope(a, u, t, sigma, m, X, G):  # pragma: no cover  (compiled)
    """How fast the distance of the axis point ``a + t u`` to fixture ``m`` grows along
    ``sigma * u`` (-1..1; 1 if the point is inside or on the fixture).
    """
    p = (a[0] + t * u[0], a[1] + t * u[1], a[2] + t * u[2])
    d2, _, x, _, _, height = full_search(p, p, m, X, G, True, np.inf)
    dist = np.sqrt(d2)
    if height < 0.0 or dist <= 0.0:
        return 1.0
    return -sigma * ((x[0] - p[0]) * u[0] + (x[1] - p[1]) * u[1] + (x[2] - p[2]) * u[2]) / dist


@njit(cache=True)
def rival_point(segment, witness, radius, m, X, G, end):  # pragma: no cover  (compiled)
    """The rival of the axis ``segment`` [m] (2, 3) with closest point ``witness`` [m] to
    packed fixture ``m``, toward the segment's end ``b`` (``end`` 0) or ``a`` (1).

    Returns:
        (found, its axis point p [m], the fixture's closest point x [m], the distance
        across the axis [m] (at most the point's), the unit normal across the axis);
        found is False where there is none: the flat part ends within ``radius`` of the
        witness, the point is inside the fixture, or the normal runs along the axis.
    """
    zero = np.zeros(3)
    a, b = segment[0], segment[1]
    u = b - a
    length = np.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    if length <= 0.0:
        return False, zero, zero, 0.0, zero
    u = u / length
    t_star = u[0] * (witness[0] - a[0]) + u[1] * (witness[1] - a[1]) + u[2] * (witness[2] - a[2])
    ua = u[0] * a[0] + u[1] * a[1] + u[2] * a[2]
    sigma = 1.0 if end == 0 else -1.0
    # The flat part ends within the fixture's extent along the axis (its support).
    if end == 0:
        far = min(length, _support(u, m, X, G) - ua)
    else:
        far = max(0.0, -_support(-u, m, X, G) - ua)
    near = t_star
    if sigma * (far - near) <= radius:
        return False, zero, zero, 0.0, zero
    if _axis_slope(a, u, far, sigma, m, X, G) > RIVAL_SLOPE:
        for _ in range(RIVAL_BISECTIONS):
            mid = 0.5 * (near + far)
            if _axis_slope(a, u, mid, sigma, m, X, G) > RIVAL_SLOPE:
                far = mid
            else:
                near = mid
    t = near if near != t_star else far
    if abs(t - t_star) <= radius:  # the witness itself: its closest-point row
        return False, zero, zero, 0.0, zero
    p = a + t * u
    d2, _, x, _, _, height = full_search(
        (p[0], p[1], p[2]), (p[0], p[1], p[2]), m, X, G, True, np.inf
    )
    dist = np.sqrt(d2)
    if height < 0.0 or dist <= 0.0:  # inside: the closest-point row recovers it
        return False, zero, zero, 0.0, zero
    # Across the axis only: the flat part's end stays where it is when the shaft slides
    # along its axis (an axial part let the insertion "brake" the rival's point).
    n = np.array((x[0] - p[0], x[1] - p[1], x[2] - p[2])) / dist
    n -= (n[0] * u[0] + n[1] * u[1] + n[2] * u[2]) * u
    lateral = np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    if lateral < 1e-6:
        return False, zero, zero, 0.0, zero
    x_arr = np.array((x[0], x[1], x[2]))
    return True, p, x_arr, dist * lateral, n / lateral
