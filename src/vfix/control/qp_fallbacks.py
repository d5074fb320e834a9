r"""The QP filter's fallbacks (:mod:`vfix.control.qp_filter`), and the problems they solve.

Each of the filter's row families alone can be met within the rate limit (the box is
never empty; a damper row's bound is never below what braking at half the rate limit
reaches). Their intersection with the RCM equality can still be empty (two fixtures
pinching the shaft, a joint at its limit that the RCM needs); then, in order, and every
command still within the rate limit:

1. ``COMFORT_RELAXED``: without the damper's comfort rows (supporting planes, sliding
   speed), which never carry the safety claim. With daqp (the default) this stage never
   runs: the comfort rows are soft constraints of the one solve, violated at a heavy cost
   only where the hard rows leave no room;
2. ``RCM_RELAXED``: the RCM as a heavy cost term instead of an equality, fixtures and
   box hard, accepted while the predicted lateral error stays within
   ``rcm_fallback_max_m`` or shrinks (:func:`soft_rcm_problem`);
3. ``HOLD_INFEASIBLE`` (no solution) or ``HOLD_SOLVER`` (the solver did not converge in
   its bounded iterations, or its answer broke a row): a controlled stop that keeps the
   shaft in the trocar as well as the stop allows, naming the rows
   (:func:`braking_problem`); the blind stop of :mod:`vfix.control.controller`
   only if that fails too. Every other stop of the filter (bad input, a fault, the
   watchdog) is the same braking QP, at the arm's estimated position.

Both keep the box (the rate limit included) and the fixtures' safety rows hard, and put
the RCM :math:`J_r \dot q = -K r` into the cost:

* :func:`soft_rcm_problem` keeps the tracking cost beside it (``RCM_RELAXED``: the
  operator still moves the instrument);
* :func:`braking_problem` is the controlled stop: :math:`\min W\|J_r \dot q + K r\|^2 +
  \|\dot q\|^2` inside the *stop cone* of the previous command :math:`p`: every joint
  between 0 and :math:`p_j`, within :math:`a\Delta t` of it, and none faster than
  :math:`\|p\|_\infty - a\Delta t` (the blind stop's peak). So it is a category-2 stop
  as the blind one (each joint slows down, never reverses, rest as soon as the blind stop
  would be), and within that the joints slow down in the proportions that keep the shaft
  in the trocar: the blind stop keeps the direction in joint space, a curve at the
  trocar, and from 0.5 m/s it levered the shaft 4 mm off it.
"""

from __future__ import annotations

import numpy as np

from vfix.control.qp_backends import StackedQP

#: Weight of the RCM in the soft-RCM problem, against a tracking weight ~1.
SOFT_RCM_WEIGHT = 1e4
#: Weight of the RCM in the stop [s^2 per m^2 against rad^2/s^2]: the RCM first, then rest.
BRAKING_RCM_WEIGHT = 1e6


def _rcm_cost(J_r2: np.ndarray, r2: np.ndarray, gain_per_s: float, weight: float):
    r"""(H, g) of :math:`w \|J_r \dot q + K r\|^2` (up to a constant, halved)."""
    return weight * (J_r2.T @ J_r2), weight * gain_per_s * (J_r2.T @ r2)


def soft_rcm_problem(qp: StackedQP, J_r2, r2, gain_per_s: float) -> StackedQP:
    """The cycle's problem with its RCM rows moved into the cost (every inequality row,
    the soft ones soft).
    """
    n, e = qp.n, qp.n_eq
    rows = slice(n + e, n + e + qp.n_in)
    H, g = _rcm_cost(J_r2, r2, gain_per_s, SOFT_RCM_WEIGHT)
    return StackedQP(
        qp.H + H, qp.g + g, qp.M[e : e + qp.n_in].copy(),
        np.concatenate([qp.lo[:n], qp.lo[rows]]), np.concatenate([qp.hi[:n], qp.hi[rows]]),
        0, qp.n_in, qp.n_soft,
    )  # fmt: skip


def lateral_error_after_m(r2: np.ndarray, rate: np.ndarray, dt: float) -> float:
    r"""The lateral RCM error [m] predicted after ``dt`` [s] at ``rate`` = :math:`J_r \dot q`
    [m/s] from ``r2`` [m].
    """
    r_next = r2 + dt * rate
    return float(np.hypot(r_next[0], r_next[1]))


def soft_rcm_acceptable(x: np.ndarray, cycle, max_error_m: float) -> bool:
    r"""True if the soft-RCM answer ``x`` keeps the predicted lateral error
    :math:`|r + dt J_r \dot q|` within ``max_error_m`` [m] or makes it smaller than now
    (the shaft on its way back to the trocar): the RCM is never simply dropped (the shaft
    would lever the abdominal wall). ``cycle``: the filter's
    :class:`~vfix.control.constraints.Cycle`.
    """
    error = lateral_error_after_m(cycle.r2, cycle.J_r2 @ x, cycle.dt)
    return error <= max_error_m or error < float(np.hypot(cycle.r2[0], cycle.r2[1]))


def stop_cone(qdot_prev: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Bounds [rad/s] of the stop cone of ``qdot_prev`` for a step of ``step`` = a dt."""
    cap = max(float(np.max(np.abs(qdot_prev))) - step, 0.0)
    near = np.clip(qdot_prev, -cap, cap)  # the peak brought down to the blind stop's
    far = np.where(qdot_prev > 0.0, np.maximum(qdot_prev - step, 0.0), 0.0)
    far = np.where(qdot_prev < 0.0, np.minimum(qdot_prev + step, 0.0), far)
    return np.minimum(near, far), np.maximum(near, far)


def braking_problem(
    qp: StackedQP, J_r2, r2, gain_per_s: float, rows: slice, cone
) -> StackedQP | None:
    """The stop (module docstring) over the cycle's box intersected with ``cone`` (from
    :func:`stop_cone`) and the safety rows ``rows`` of ``qp.M`` (the insertion row and the
    dampers': a stop ignoring the insertion row pulled the tip 6.6 mm out of the body);
    None if that box is empty.
    """
    n = qp.n
    lo, hi = np.maximum(qp.lo[:n], cone[0]), np.minimum(qp.hi[:n], cone[1])
    if np.any(lo > hi):
        return None
    bounds = slice(n + rows.start, n + rows.stop)
    H, g = _rcm_cost(J_r2, r2, gain_per_s, BRAKING_RCM_WEIGHT)
    return StackedQP(
        H + np.eye(n), g, qp.M[rows].copy(),
        np.concatenate([lo, qp.lo[bounds]]), np.concatenate([hi, qp.hi[bounds]]),
        0, rows.stop - rows.start,
    )  # fmt: skip
