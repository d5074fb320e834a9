r"""Compiled pieces of the QP filter's cycle (see :mod:`vfix.control.qp_filter`).

Each function does in one call what would otherwise be tens of numpy calls of ~1 µs.
The math is in each docstring; ``tests/test_qp_filter.py`` checks the rows against
finite differences and the solution against the KKT optimum.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vfix.robot.point_rows import normal_velocity_rows

KIND_CLOSEST = 0  # the pair's closest points this cycle
KIND_PLANE = 1  # a supporting plane kept after the closest feature switched


@njit(cache=True)
def select_distance_rows(  # pragma: no cover  (compiled)
    distance, p_seg, normal, p_fix, ftype, fidx, segments, radii,
    state_f, state_n, state_off, mem_count, mem_n, mem_off,
    d_act, d_safe, xi, memory_cycles, max_rows,
    J_world, support, caps, C, u, out_s, out_m, out_kind,
):  # fmt: skip
    r"""Fill distance rows :math:`n^T J_p \dot q \le \xi (d - d_s) / (d_i - d_s)`.

    Every (capsule s, fixture m) pair with :math:`d < d_i` gives a row at its closest
    points. When a pair's closest feature differs from last cycle's, last cycle's
    supporting plane :math:`\{x: n^T x = c\}` (the fixture lies beyond it, so its plane
    distance :math:`c - n^T e - r \le d` for the capsule end :math:`e` nearest to it is a
    safe lower bound) is kept as a second row for ``memory_cycles`` cycles, while its
    plane distance exceeds :math:`d_s`. At most ``max_rows`` rows, the closest first.

    State arrays (S, M) carry last cycle's feature ``state_f`` (-1: none), normal and
    plane offset, and the plane memory; they are updated in place.

    Returns:
        (number of rows written, smallest distance of any pair [m]).
    """
    S, M = distance.shape
    n_cand = 0
    cand_d = np.empty(2 * S * M)
    cand_s = np.empty(2 * S * M, np.int64)
    cand_m = np.empty(2 * S * M, np.int64)
    cand_kind = np.empty(2 * S * M, np.int64)
    cand_p = np.empty((2 * S * M, 3))
    cand_n = np.empty((2 * S * M, 3))
    d_min = np.inf
    for s in range(S):
        for m in range(M):
            d = distance[s, m]
            d_min = min(d_min, d)
            feature = ftype[s, m] * 1_000_000 + fidx[s, m]
            active = d < d_act
            if not active:
                mem_count[s, m] = 0
            elif state_f[s, m] >= 0 and feature != state_f[s, m]:
                mem_count[s, m] = memory_cycles
                mem_n[s, m] = state_n[s, m]
                mem_off[s, m] = state_off[s, m]
            state_f[s, m] = feature
            state_n[s, m] = normal[s, m]
            state_off[s, m] = (
                normal[s, m, 0] * p_fix[s, m, 0]
                + normal[s, m, 1] * p_fix[s, m, 1]
                + normal[s, m, 2] * p_fix[s, m, 2]
            )
            if active:
                cand_d[n_cand], cand_s[n_cand], cand_m[n_cand] = d, s, m
                cand_kind[n_cand] = KIND_CLOSEST
                cand_p[n_cand] = p_seg[s, m]
                cand_n[n_cand] = normal[s, m]
                n_cand += 1
            if mem_count[s, m] > 0:
                mem_count[s, m] -= 1
                nm = mem_n[s, m]
                a, b = segments[s, 0], segments[s, 1]
                da = nm[0] * a[0] + nm[1] * a[1] + nm[2] * a[2]
                db = nm[0] * b[0] + nm[1] * b[1] + nm[2] * b[2]
                end = b if db > da else a
                d_plane = mem_off[s, m] - max(da, db) - radii[s]
                if d_plane > d_safe:  # an expired plane must never push the arm
                    cand_d[n_cand], cand_s[n_cand], cand_m[n_cand] = d_plane, s, m
                    cand_kind[n_cand] = KIND_PLANE
                    cand_p[n_cand] = end
                    cand_n[n_cand] = nm
                    n_cand += 1
    order = np.argsort(cand_d[:n_cand])[:max_rows]
    k = order.size
    for i in range(k):
        c = order[i]
        out_s[i], out_m[i], out_kind[i] = cand_s[c], cand_m[c], cand_kind[c]
        u[i] = xi * (cand_d[c] - d_safe) / (d_act - d_safe)
    owner = caps[out_s[:k]]
    normal_velocity_rows(J_world, support, owner, cand_p[order], cand_n[order], C[:k])
    return k, d_min


@njit(cache=True)
def assemble_cost(  # pragma: no cover  (compiled)
    J_tip_v, roll_row, J_rcm2, r2, v_des, roll_rate, q, q_home,
    w_track, w_roll, w_rcm, k_rcm, damping, w_post, k_post, H, g,
):  # fmt: skip
    r"""Hessian and gradient of the filter's cost (the module docstring of qp_filter):

    .. math::

        H = w_t J_v^T J_v + w_\rho \, \ell \ell^T + w_r J_r^T J_r + (\lambda + w_p) I, \\
        g = -w_t J_v^T v^* - w_\rho \rho^* \ell + w_r K J_r^T r - w_p k_p (q_{home} - q)

    with :math:`\ell = z^T J_\omega` the roll row and :math:`J_r` the lateral RCM rows.
    """
    n = q.size
    for i in range(n):
        for j in range(i, n):
            h = w_roll * roll_row[i] * roll_row[j]
            for a in range(3):
                h += w_track * J_tip_v[a, i] * J_tip_v[a, j]
            for a in range(2):
                h += w_rcm * J_rcm2[a, i] * J_rcm2[a, j]
            H[i, j] = h
            H[j, i] = h
        H[i, i] += damping + w_post
        gi = -w_roll * roll_rate * roll_row[i] - w_post * k_post * (q_home[i] - q[i])
        for a in range(3):
            gi -= w_track * J_tip_v[a, i] * v_des[a]
        for a in range(2):
            gi += w_rcm * k_rcm * J_rcm2[a, i] * r2[a]
        g[i] = gi


@njit(cache=True)
def joint_bounds(  # pragma: no cover  (compiled)
    q, q_lower, q_upper, v_max, qdot_prev, margin, k_limit, max_step,
    base_lb, base_ub, lb, ub,
):  # fmt: skip
    r"""Box bounds on :math:`\dot q`: velocity limits, a position damper
    :math:`k (q_{min} + \mu - q) \le \dot q \le k (q_{max} - \mu - q)`, and the rate
    limit :math:`|\dot q - \dot q_{prev}| \le a\,dt` (dropped per joint where it cannot
    be met together with the others). ``base_*`` receive the bounds without the rate
    limit.
    """
    for j in range(q.size):
        lo = min((q_lower[j] + margin - q[j]) * k_limit, v_max[j])
        hi = max((q_upper[j] - margin - q[j]) * k_limit, -v_max[j])
        base_lb[j] = max(-v_max[j], lo)
        base_ub[j] = min(v_max[j], hi)
        lb[j] = max(base_lb[j], qdot_prev[j] - max_step)
        ub[j] = min(base_ub[j], qdot_prev[j] + max_step)
        if lb[j] > ub[j]:
            lb[j], ub[j] = base_lb[j], base_ub[j]


@njit(cache=True)
def max_violation(x, C, lower, u, lb, ub, A, b, n_rows):  # pragma: no cover  (compiled)
    """Largest violation of :math:`l \\le Cx \\le u`, :math:`lb \\le x \\le ub`, :math:`Ax = b`
    over the first ``n_rows`` rows of C (inf if x is not finite)."""
    worst = 0.0
    for j in range(x.size):
        if not np.isfinite(x[j]):
            return np.inf
        worst = max(worst, x[j] - ub[j], lb[j] - x[j])
    for i in range(n_rows):
        c = 0.0
        for j in range(x.size):
            c += C[i, j] * x[j]
        worst = max(worst, c - u[i], lower[i] - c)
    for i in range(A.shape[0]):
        c = -b[i]
        for j in range(x.size):
            c += A[i, j] * x[j]
        worst = max(worst, abs(c))
    return worst


def _frozen_view(shape: tuple[int, ...], dtype=np.float64) -> np.ndarray:
    """A read-only, non-contiguous array: the layout of the distance engine's results."""
    base = np.zeros((*shape[:-1], 2 * shape[-1]), dtype=dtype)[..., ::2]
    base.setflags(write=False)
    return base


def warm_up() -> None:
    """Compile (or load from the cache) every kernel before the first control cycle, for
    both contiguous-writable and read-only strided results (numba specialises on both)."""
    n, S, M = 2, 1, 1
    for z3, d in (
        (np.zeros((S, M, 3)), np.ones((S, M))),
        (_frozen_view((S, M, 3)), _frozen_view((S, M))),
    ):
        i2 = np.zeros((S, M), np.int64)
        select_distance_rows(
            d, z3, z3, z3, i2, i2, np.zeros((S, 2, 3)), np.ones(S),
            np.full((S, M), -1, np.int64), np.zeros((S, M, 3)), np.zeros((S, M)),
            i2.copy(), np.zeros((S, M, 3)), np.zeros((S, M)),
            0.5, 0.0, 1.0, 1, 1, np.zeros((6, n)), np.ones((S, n)), np.zeros(S, np.int64),
            np.zeros((1, n)), np.zeros(1), np.zeros(1, np.int64), np.zeros(1, np.int64),
            np.zeros(1, np.int64),
        )  # fmt: skip
    e = np.zeros(n)
    assemble_cost(
        np.zeros((3, n)), e, np.zeros((2, n)), np.zeros(2), np.zeros(3), 0.0, e, e,
        1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, np.zeros((n, n)), np.zeros(n),
    )  # fmt: skip
    joint_bounds(e, e - 1, e + 1, e + 1, e, 0.0, 1.0, 1.0, e.copy(), e.copy(), e.copy(), e.copy())
    max_violation(
        e, np.zeros((1, n)), np.zeros(1), np.zeros(1), e, e, np.zeros((0, n)), np.zeros(0), 1
    )
