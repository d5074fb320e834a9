r"""Remote centre of motion (RCM): the shaft must pass through the trocar.

With the shaft frame's z axis along the shaft, origin :math:`p`, rotation :math:`R`, and
the trocar :math:`t`, all in the base frame:

.. math::

    r = R^T (t - p), \qquad
    J_r = R^T \left( [t - p]_\times J_\omega - J_v \right)

:math:`r_{0:2}` is the lateral error (zero when the shaft passes through the trocar),
:math:`r_2` the insertion depth of the trocar along the shaft, and :math:`J_r` maps
joint velocities to :math:`\dot r` (verified against finite differences in the tests).
Here :math:`J_v` is the shaft origin's velocity Jacobian (LOCAL_WORLD_ALIGNED). In
Pinocchio's WORLD convention, where column j is :math:`(v_j, \omega_j)` at the base
origin and :math:`J_v = v + \omega \times p`, this simplifies to
:math:`J_{r,j} = R^T (t \times \omega_j - v_j)`, which is what is computed.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vfix._numpy_dot import dot3


@njit(cache=True)
def rcm_kernel(R, p, J_world, support, trocar, r_out, J_out):  # pragma: no cover
    """RCM error ``r_out`` (3,) [m] and Jacobian ``J_out`` (3, n) from WORLD-convention
    joint Jacobians ``J_world`` (6, n); ``support`` (n,) masks joints that do not move
    the shaft.
    """
    d0, d1, d2 = trocar[0] - p[0], trocar[1] - p[1], trocar[2] - p[2]
    for a in range(3):
        r_out[a] = R[0, a] * d0 + R[1, a] * d1 + R[2, a] * d2
    t0, t1, t2 = trocar[0], trocar[1], trocar[2]
    for j in range(J_world.shape[1]):
        w0, w1, w2 = J_world[3, j], J_world[4, j], J_world[5, j]
        c0 = t1 * w2 - t2 * w1 - J_world[0, j]
        c1 = t2 * w0 - t0 * w2 - J_world[1, j]
        c2 = t0 * w1 - t1 * w0 - J_world[2, j]
        for a in range(3):
            J_out[a, j] = (R[0, a] * c0 + R[1, a] * c1 + R[2, a] * c2) * support[j]


def rcm_error_and_jacobian(
    R_base_shaft: np.ndarray,
    p_shaft_in_base: np.ndarray,
    J_shaft: np.ndarray,
    trocar_in_base: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """RCM error r (3,) [m] in the shaft frame and its Jacobian (3, nq).

    Args:
        R_base_shaft: Shaft frame orientation in the base frame, (3,3).
        p_shaft_in_base: Shaft frame origin in the base frame [m], (3,).
        J_shaft: (6, nq) LOCAL_WORLD_ALIGNED Jacobian of the shaft frame.
        trocar_in_base: Trocar point in the base frame [m], (3,).
    """
    R = np.ascontiguousarray(R_base_shaft, dtype=float)
    p = np.ascontiguousarray(p_shaft_in_base, dtype=float)
    J = np.asarray(J_shaft, dtype=float)
    # LOCAL_WORLD_ALIGNED -> WORLD: v_world = v_p - w x p.
    J_world = np.vstack([J[:3] - np.cross(J[3:].T, p).T, J[3:]])
    r, J_r = np.empty(3), np.empty((3, J.shape[1]))
    rcm_kernel(R, p, J_world, np.ones(J.shape[1]), np.asarray(trocar_in_base, float), r, J_r)
    return r, J_r


@njit(cache=True)
def shaft_inside_into(axis, trocar, out):  # pragma: no cover  (compiled)
    r"""``out`` (2, 3) = the shaft ``axis`` (2, 3) [m] from its point nearest the
    ``trocar`` to its end: :math:`(a + \mathrm{clip}(u, 0, 1)(b - a),\ b)` with
    :math:`u = (t - a) \cdot (b - a) / |b - a|^2`, numpy's arithmetic to the bit
    (:mod:`vfix._numpy_dot`; the clamp as Python's ``min(max(u, 0), 1)``).
    """
    a, b = axis[0], axis[1]
    d0, d1, d2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    u = dot3(trocar[0] - a[0], trocar[1] - a[1], trocar[2] - a[2], d0, d1, d2)
    u = u / dot3(d0, d1, d2, d0, d1, d2)
    if u < 0.0:
        u = 0.0
    if u > 1.0:
        u = 1.0
    out[0, 0], out[0, 1], out[0, 2] = a[0] + u * d0, a[1] + u * d1, a[2] + u * d2
    out[1, 0], out[1, 1], out[1, 2] = b[0], b[1], b[2]
