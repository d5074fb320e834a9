r"""Compiled cost and answer check of the QP filter (see :mod:`vfix.control.qp_filter`);
the rows are in :mod:`vfix.control.constraints`.

Each function does in one call what would otherwise be tens of numpy calls of ~1 µs.
The math is in each docstring; ``tests/test_qp_filter.py`` checks the rows against
finite differences and the solution against the KKT optimum.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vfix.control.constraints.braking import discrete_gain

#: The QPFilterParams fields of :func:`assemble_cost`'s ``weights``, in order.
COST_WEIGHTS = (
    "tracking_weight", "roll_weight", "rcm_weight", "rcm_gain_per_s", "damping",
    "posture_weight", "posture_gain_per_s", "tip_filter_time_s",
)  # fmt: skip


@njit(cache=True)
def assemble_cost(jacobians, targets, weights, H, g):  # pragma: no cover  (compiled)
    r"""Hessian and gradient of the filter's cost (the module docstring of qp_filter).

    .. math::

        H = (w_t + w_f) J_v^T J_v + w_\rho \, \ell \ell^T + w_r J_r^T J_r
            + (\lambda + w_p) I, \\
        g = -w_t J_v^T v^* - w_f J_v^T J_v \dot q_{prev} - w_\rho \rho^* \ell
            + w_r K J_r^T r - w_p k_p (q_{home} - q)

    with :math:`\ell = z^T J_\omega` the roll row, :math:`J_r` the lateral RCM rows and
    :math:`w_f = w_t \tau / \Delta t` the tip filter's weight: the two tip terms
    :math:`w_t \|J_v \dot q - v^*\|^2 + w_f \|J_v (\dot q - \dot q_{prev})\|^2` are
    minimised by :math:`J_v \dot q = (\Delta t\, v^* + \tau J_v \dot q_{prev}) /
    (\Delta t + \tau)`, the discrete first-order low-pass of time constant :math:`\tau`.

    Args:
        jacobians: (J_v (3,n), roll row (n,), J_r (2,n)).
        targets: (v* (3,) [m/s], rho* [rad/s], r (2,) [m], q (n,), q_home (n,) [rad],
            qdot_prev (n,) [rad/s], dt [s]); the gains act as
            :func:`~vfix.control.constraints.braking.discrete_gain`.
        weights: (w_t, w_rho, w_r, K, lambda, w_p, k_p, tau [s]) (:data:`COST_WEIGHTS`
            order).
        H: (n,n) Hessian, written (both triangles).
        g: (n,) gradient, written.
    """
    J_tip_v, roll_row, J_rcm2 = jacobians
    v_des, roll_rate, r2, q, q_home, qdot_prev, dt = targets
    w_track, w_roll, w_rcm = weights[0], weights[1], weights[2]
    k_rcm, k_post = discrete_gain(weights[3], dt), discrete_gain(weights[6], dt)
    damping, w_post = weights[4], weights[5]
    w_filter = w_track * weights[7] / dt
    n = q.size
    v_prev = np.zeros(3)  # the tip's velocity under the previous command
    for a in range(3):
        for j in range(n):
            v_prev[a] += J_tip_v[a, j] * qdot_prev[j]
    for i in range(n):
        for j in range(i, n):
            h = w_roll * roll_row[i] * roll_row[j]
            for a in range(3):
                h += (w_track + w_filter) * J_tip_v[a, i] * J_tip_v[a, j]
            for a in range(2):
                h += w_rcm * J_rcm2[a, i] * J_rcm2[a, j]
            H[i, j] = h
            H[j, i] = h
        H[i, i] += damping + w_post
        gi = -w_roll * roll_rate * roll_row[i] - w_post * k_post * (q_home[i] - q[i])
        for a in range(3):
            gi -= J_tip_v[a, i] * (w_track * v_des[a] + w_filter * v_prev[a])
        for a in range(2):
            gi += w_rcm * k_rcm * J_rcm2[a, i] * r2[a]
        g[i] = gi


@njit(cache=True)
def check_and_clip(x, M, lo, hi, n_rows, tolerance):  # pragma: no cover  (compiled)
    r"""Largest violation of the stacked constraints :math:`lo \le [I; M] x \le hi`
    over the box and the first ``n_rows`` rows of M (inf if x is not finite); within
    ``tolerance``, ``x`` is then clipped into the box in place (a solver's tolerance must
    not leak past the rate limit).
    """
    n = x.size
    worst = 0.0
    for j in range(n):
        if not np.isfinite(x[j]):
            return np.inf
        worst = max(worst, x[j] - hi[j], lo[j] - x[j])
    for i in range(n_rows):
        c = 0.0
        for j in range(n):
            c += M[i, j] * x[j]
        worst = max(worst, c - hi[n + i], lo[n + i] - c)
    if worst <= tolerance:
        for j in range(n):
            x[j] = min(max(x[j], lo[j]), hi[j])
    return worst


def warm_up() -> None:
    """Compile (or load from the cache) the cost and check kernels."""
    n = 2
    e = np.zeros(n)
    assemble_cost(
        (np.zeros((3, n)), e, np.zeros((2, n))), (np.zeros(3), 0.0, np.zeros(2), e, e, e, 1e-3),
        np.ones(len(COST_WEIGHTS)), np.zeros((n, n)), np.zeros(n),
    )  # fmt: skip
    check_and_clip(e, np.zeros((1, n)), np.zeros(n + 1), np.zeros(n + 1), 1, 1e-6)
