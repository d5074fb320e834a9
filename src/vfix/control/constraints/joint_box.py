r"""Joint box: velocity limits, brake-aware position limits and the rate limit, as bounds.

For joint :math:`j` with position gap :math:`g^+ = q_{max} - \mu_j - q` to the upper
limit (less the margin :math:`\mu_j`), and :math:`g^-` likewise below, the nominal
interval is

.. math::

    \underline v = \min\big(0, \max(-v_{max},\, -k g^-,\, -\bar v(g^-))\big), \qquad
    \overline v = \max\big(0, \min(v_{max},\, k g^+,\, \bar v(g^+))\big)

with the position damper gain :math:`k` and the viability bound :math:`\bar v` of
:mod:`~vfix.control.constraints.braking` at the rate limit :math:`a`: the joint can
always stop before :math:`q_{max} - \mu`. A joint inside a margin (a start there) may
stay, not go deeper: the box never demands motion. Pushing it out as a hard bound
fought the RCM equality when the operator was at rest: a home pose on a joint limit
levered the shaft 1.9 mm off the trocar, and every cycle after was a stop. The rate limit
:math:`|\dot q - \dot q_{prev}| \le a\Delta t` is never dropped: the bounds are the
nominal interval *projected* onto the rate interval,

.. math::

    lb = \mathrm{clip}(\underline v, \dot q_{prev} - a\Delta t, \dot q_{prev} + a\Delta t),
    \quad ub = \mathrm{clip}(\overline v, \dots),

which keeps :math:`lb \le ub` (clipping is monotone) and every command within the rate
limit, by construction. Where the nominal interval lies outside the rate interval (the
arm moves toward a limit faster than it may), the box is the one value nearest to it:
the joint brakes at :math:`a`.

The margin is :math:`\mu_j = \min(\mu, (q_{max} - q_{min}) / 4)`: a joint narrower than
:math:`2\mu` would otherwise be beyond both margins at once and be driven toward one of
them with the operator at rest; a locked joint (:math:`q_{min} = q_{max}`) has no margin
and is held.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vfix.control.breach_text import joint_beyond_text
from vfix.control.constraints.braking import braking_speed, discrete_gain


@njit(cache=True)
def joint_box_bounds(q, limits, qdot_prev, gains, dt, lb, ub):  # pragma: no cover
    """Write ``lb``, ``ub`` (nq,) [rad/s].

    Args:
        q: (nq,) joints [rad].
        limits: (4, nq) rows q_lower, q_upper [rad], v_max [rad/s], margin [rad].
        qdot_prev: (nq,) previous command [rad/s].
        gains: (position damper gain [1/s], rate limit [rad/s^2]).
        dt: Period [s].
        lb: (nq,) lower bounds, written [rad/s].
        ub: (nq,) upper bounds, written [rad/s].
    """
    k, accel = discrete_gain(gains[0], dt), gains[1]
    step = accel * dt
    for j in range(q.size):
        margin = limits[3, j]
        gap_hi = limits[1, j] - margin - q[j]
        gap_lo = q[j] - limits[0, j] - margin
        v = limits[2, j]
        hi = max(min(v, k * gap_hi, braking_speed(gap_hi, accel, dt)), 0.0)
        lo = min(max(-v, -k * gap_lo, -braking_speed(gap_lo, accel, dt)), 0.0)
        lo_rate, hi_rate = qdot_prev[j] - step, qdot_prev[j] + step
        lb[j] = min(max(lo, lo_rate), hi_rate)
        ub[j] = min(max(hi, lo_rate), hi_rate)


@njit(cache=True)
def farthest_beyond(q, x, dt, limits):  # pragma: no cover  (compiled)
    """The joint whose next position ``q + x dt`` is farthest beyond its limits, and by
    how much [rad] (-1, 0.0 if none is).
    """
    worst, excess = -1, 0.0
    for j in range(q.size):
        q_next = q[j] + x[j] * dt
        beyond = max(limits[0, j] - q_next, q_next - limits[1, j])
        if beyond > excess:
            worst, excess = j, beyond
    return worst, excess


class JointBox:
    r"""The joint box of the QP filter (see the module docstring). Writes ``lb``/``ub``.

    Args:
        q_lower, q_upper: Position limits [rad], (nq,).
        v_max: Velocity limits [rad/s], (nq,).
        margin_rad: :math:`\mu`, where the position damper stops [rad] (at most a quarter
            of a joint's range).
        gain_per_s: :math:`k` [1/s].
        max_accel_rad_s2: :math:`a`, the rate limit [rad/s^2].
    """

    def __init__(self, q_lower, q_upper, v_max, *, margin_rad, gain_per_s, max_accel_rad_s2):
        lower, upper = np.asarray(q_lower, dtype=float), np.asarray(q_upper, dtype=float)
        margin = np.minimum(float(margin_rad), (upper - lower) / 4.0)
        self._limits = np.ascontiguousarray(np.vstack([lower, upper, v_max, margin]), dtype=float)
        self._gains = np.array([gain_per_s, max_accel_rad_s2], dtype=float)
        self.max_accel_rad_s2 = float(max_accel_rad_s2)

    def write(self, q: np.ndarray, qdot_prev: np.ndarray, dt: float, lb, ub) -> None:
        """Bounds for this cycle into ``lb``, ``ub`` (nq,) [rad/s]."""
        joint_box_bounds(q, self._limits, qdot_prev, self._gains, dt, lb, ub)

    def kernel_args(self, lb, ub) -> tuple:
        """The ``box`` of :func:`~vfix.control.qp_cycle.fixed_part`, writing ``lb``, ``ub``."""
        return self._limits, self._gains, lb, ub

    def breach_message(self, q: np.ndarray, x: np.ndarray, dt: float) -> str:
        """Empty unless the command ``x`` [rad/s] takes a joint from ``q`` [rad] beyond its
        limits in ``dt`` [s]: moving faster toward it than the rate limit can stop in
        time (a start there), or a start beyond it within the input tolerance.
        """
        j, excess = farthest_beyond(q, x, dt, self._limits)
        if j < 0:
            return ""
        beyond = joint_beyond_text(j, excess, self._limits)
        return f"{beyond} after this command: braking at the rate limit, never driven deeper"

    @staticmethod
    def labels(nq: int) -> tuple[str, ...]:
        """Names of the box rows, joint order."""
        return tuple(f"joint_box[{j + 1}]" for j in range(nq))


def warm_up() -> None:
    """Compile (or load from the cache) before the first control cycle."""
    e = np.zeros(2)
    joint_box_bounds(e, np.ones((4, 2)), e, np.ones(2), 1e-3, e.copy(), e.copy())
    farthest_beyond(e, e, 1e-3, np.ones((4, 2)))
