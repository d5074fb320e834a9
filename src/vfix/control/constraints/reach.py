r"""How fast the rate limit lets a row's rate change while the shaft keeps pivoting about
the trocar: the deceleration budget of the fixture dampers.

For a row :math:`r` (the rate :math:`r\dot q` of a point along a direction) and the
null-space projector :math:`N = I - J_r^T (J_r J_r^T)^{-1} J_r` of the lateral RCM rows
:math:`J_r`, the change :math:`\Delta\dot q = -s\, N r^T` leaves the RCM rows' rate
unchanged; scaled so its largest joint moves by :math:`\beta a\Delta t`
(:math:`s = \beta a\Delta t / \|rN\|_\infty`), it lowers the row's rate by
:math:`\beta a\Delta t\, \|rN\|_2^2 / \|rN\|_\infty`: the *reach*
:math:`\rho = \beta a \|rN\|_2^2 / \|rN\|_\infty` [m/s^2] (first order: the Jacobians
change little within a cycle).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def rcm_null_projector(J_r2, out):  # pragma: no cover  (compiled)
    """:math:`N = I - J^T (J J^T)^{-1} J` for the (2, n) lateral RCM rows (identity where
    they are singular), into ``out`` (n, n).
    """
    n = J_r2.shape[1]
    a, b, c = J_r2[0] @ J_r2[0], J_r2[0] @ J_r2[1], J_r2[1] @ J_r2[1]
    det = a * c - b * b
    for i in range(n):
        for j in range(n):
            out[i, j] = 1.0 if i == j else 0.0
    if det <= 1e-12 * max(a * c, 1e-30):
        return out
    ia, ib, ic = c / det, -b / det, a / det
    for i in range(n):
        for j in range(n):
            x0, x1 = J_r2[0, i], J_r2[1, i]
            y0, y1 = J_r2[0, j], J_r2[1, j]
            out[i, j] -= x0 * (ia * y0 + ib * y1) + x1 * (ib * y0 + ic * y1)
    return out


@njit(cache=True)
def null_space_reach(row, N, beta_a):  # pragma: no cover  (compiled)
    r"""How fast [m/s^2] a change of the command inside the RCM's null space, at most
    ``beta_a`` per joint, can lower the rate ``row @ qdot``: along :math:`\Delta \dot q
    \propto -N r^T` scaled to :math:`\beta a` on its largest joint, the rate falls at
    :math:`\beta a \|r N\|_2^2 / \|r N\|_\infty`.
    """
    n = row.size
    sq, peak = 0.0, 0.0
    for j in range(n):
        v = 0.0
        for i in range(n):
            v += row[i] * N[i, j]
        sq += v * v
        peak = max(peak, abs(v))
    return beta_a * sq / peak if peak > 0.0 else 0.0


@njit(cache=True)
def rate_limit_drop(row, N, max_step, qdot_base, qdot_prev):  # pragma: no cover  (compiled)
    r"""How much [m/s] one cycle can lower the rate ``row @ qdot`` from ``qdot_base`` along
    :math:`-N r^T` (the RCM rows' rate unchanged) with every joint within ``max_step``
    :math:`= a\Delta t` of ``qdot_prev`` (the whole rate limit, less what the RCM
    correction :math:`\dot q_{base} - \dot q_{prev}` already used): the step
    :math:`s = \min_j (a\Delta t + \operatorname{sign}(w_j)\,\delta_j) / |w_j|` along
    :math:`w = N r^T`, :math:`\delta = \dot q_{base} - \dot q_{prev}`, lowers it by
    :math:`s \|w\|_2^2`.
    """
    n = row.size
    sq, step = 0.0, np.inf
    for j in range(n):
        w = 0.0
        for i in range(n):
            w += row[i] * N[i, j]
        sq += w * w
        if w != 0.0:
            delta = qdot_base[j] - qdot_prev[j]
            step = min(step, (max_step + (delta if w > 0.0 else -delta)) / abs(w))
    if step == np.inf or step <= 0.0:
        return 0.0
    return step * sq


@njit(cache=True)
def rcm_corrected(J_r2, target, qdot_prev, out):  # pragma: no cover  (compiled)
    r""":math:`\dot q_{prev} + J^T (J J^T)^{-1} (b - J \dot q_{prev})`: the least change of
    the last command that meets the RCM rows :math:`J\dot q = b` (the command itself
    where they are singular), into ``out``.
    """
    a, b, c = J_r2[0] @ J_r2[0], J_r2[0] @ J_r2[1], J_r2[1] @ J_r2[1]
    det = a * c - b * b
    out[:] = qdot_prev
    if det <= 1e-12 * max(a * c, 1e-30):
        return out
    e0 = target[0] - J_r2[0] @ qdot_prev
    e1 = target[1] - J_r2[1] @ qdot_prev
    y0, y1 = (c * e0 - b * e1) / det, (a * e1 - b * e0) / det
    for j in range(out.size):
        out[j] += J_r2[0, j] * y0 + J_r2[1, j] * y1
    return out


def warm_up() -> None:
    """Compile (or load from the cache) before the first control cycle."""
    N = rcm_null_projector(np.eye(2, 3), np.zeros((3, 3)))
    null_space_reach(np.ones(3), N, 1.0)
    rate_limit_drop(np.ones(3), N, 0.1, np.zeros(3), np.zeros(3))
    rcm_corrected(np.eye(2, 3), np.zeros(2), np.zeros(3), np.zeros(3))
