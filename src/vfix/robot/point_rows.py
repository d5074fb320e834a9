r"""Compiled rows :math:`n^T J_p`: how fast points fixed to the arm move along directions.

With the joint Jacobians in Pinocchio's WORLD convention (the spatial velocity of each
joint at the base origin, :math:`J = [J_v; J_\omega]`), a point :math:`p` fixed to a
link moves at :math:`\dot p = (J_v + J_\omega \times p)\dot q`, so

.. math:: n^T J_p = \left(n^T J_v + (p \times n)^T J_\omega\right) \odot s

where :math:`s` masks the joints that do not move the link. One compiled call serves
every row of a cycle (a numpy expression per row costs ~1 µs per call here).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def normal_velocity_rows(J_world, support, owner, points, normals, out):  # pragma: no cover
    """Write rows :math:`n_k^T J_{p_k}` into ``out`` (K, n).

    Args:
        J_world: (6, n) joint Jacobians, WORLD convention.
        support: (L, n) 0/1 mask of the joints that move each link.
        owner: (K,) link (row of ``support``) of each point.
        points: (K, 3) points in the base frame [m].
        normals: (K, 3) directions (unit for distance rates).
        out: (K, n) output rows [m/s per rad/s].
    """
    n = J_world.shape[1]
    for k in range(points.shape[0]):
        px, py, pz = points[k, 0], points[k, 1], points[k, 2]
        nx, ny, nz = normals[k, 0], normals[k, 1], normals[k, 2]
        cx, cy, cz = py * nz - pz * ny, pz * nx - px * nz, px * ny - py * nx
        for j in range(n):
            v = nx * J_world[0, j] + ny * J_world[1, j] + nz * J_world[2, j]
            v += cx * J_world[3, j] + cy * J_world[4, j] + cz * J_world[5, j]
            out[k, j] = v * support[owner[k], j]
    return out


@njit(cache=True)
def capsule_axes(H, slot, p_from, p_to, out):  # pragma: no cover
    """Capsule axis end points in the base frame: ``out[k] = H[slot[k]] @ [p_from[k],
    p_to[k]]`` with ``H`` (F,4,4) frame placements and ``p_*`` (S,3) in the frames [m].
    """
    for k in range(slot.size):
        T = H[slot[k]]
        for a in range(3):
            out[k, 0, a] = (
                T[a, 0] * p_from[k, 0] + T[a, 1] * p_from[k, 1] + T[a, 2] * p_from[k, 2] + T[a, 3]
            )
            out[k, 1, a] = (
                T[a, 0] * p_to[k, 0] + T[a, 1] * p_to[k, 1] + T[a, 2] * p_to[k, 2] + T[a, 3]
            )
    return out


@njit(cache=True, inline="always")
def _point_column(J_world, j, px, py, pz):  # pragma: no cover
    r"""Column ``j`` of a point's Jacobian, :math:`v_j + \omega_j \times p` [m/s per rad/s]."""
    w0, w1, w2 = J_world[3, j], J_world[4, j], J_world[5, j]
    return (
        J_world[0, j] + w1 * pz - w2 * py,
        J_world[1, j] + w2 * px - w0 * pz,
        J_world[2, j] + w0 * py - w1 * px,
    )


@njit(cache=True)
def tip_rows(H_tip, J_world, support, linear, roll):  # pragma: no cover
    r"""The tip's linear Jacobian ``linear`` (3, n) [m/s per rad/s], :math:`J_v + J_\omega
    \times p` masked by ``support`` (n,), and its roll row ``roll`` (n,), :math:`z^T
    J_\omega` (the rate about the shaft axis, column 2 of the tip rotation), from the tip
    placement ``H_tip`` (4,4).
    """
    px, py, pz = H_tip[0, 3], H_tip[1, 3], H_tip[2, 3]
    for j in range(J_world.shape[1]):
        vx, vy, vz = _point_column(J_world, j, px, py, pz)
        linear[0, j], linear[1, j], linear[2, j] = vx * support[j], vy * support[j], vz * support[j]
        roll[j] = (
            H_tip[0, 2] * J_world[3, j] + H_tip[1, 2] * J_world[4, j] + H_tip[2, 2] * J_world[5, j]
        )


@njit(cache=True)
def point_velocity(J_world, support, p, qdot):  # pragma: no cover
    r"""Velocity [m/s] of the point ``p`` (3,) fixed to the link with joint mask
    ``support`` (n,) under ``qdot`` (n,): :math:`\sum_j s_j (v_j + \omega_j \times p)\,
    \dot q_j`.
    """
    out = np.zeros(3)
    for j in range(qdot.size):
        if support[j] == 0.0:
            continue
        vx, vy, vz = _point_column(J_world, j, p[0], p[1], p[2])
        out[0] += vx * qdot[j]
        out[1] += vy * qdot[j]
        out[2] += vz * qdot[j]
    return out


_IDENTITY = np.eye(3)
_ZERO3 = np.zeros(3, dtype=np.int64)


def warm_up() -> None:
    """Compile (or load from cache) before the first control cycle."""
    normal_velocity_rows(
        np.zeros((6, 2)), np.ones((1, 2)), _ZERO3, np.zeros((3, 3)), _IDENTITY, np.zeros((3, 2))
    )
    capsule_axes(
        np.zeros((1, 4, 4)), np.zeros(1, np.int64), np.zeros((1, 3)), np.zeros((1, 3)),
        np.zeros((1, 2, 3)),
    )  # fmt: skip
    tip_rows(np.eye(4), np.zeros((6, 2)), np.ones(2), np.zeros((3, 2)), np.zeros(2))
