r"""Braking: how fast a row may approach its bound and still stop, and the controlled stop.

A row with gap :math:`g \ge 0` to its bound (a distance above :math:`d_s`, a joint
angle below its limit) and a rate :math:`v` toward it is *viable* under a deceleration
budget :math:`\alpha` if the arm can still stop before the gap closes. In discrete time
(period :math:`\Delta t`): executing :math:`v` for one cycle closes :math:`v\Delta t`,
braking afterwards at :math:`\alpha` closes
:math:`\Delta t \sum_{i \ge 1} \max(0, v - i\alpha\Delta t) \le v^2 / (2\alpha)`, so

.. math::

    v\Delta t + \frac{v^2}{2\alpha} \le g
    \iff v \le \bar v(g) = -\alpha\Delta t + \sqrt{\alpha^2\Delta t^2 + 2\alpha g},

the discrete-time bound of Del Prete (RA-L 2018) written for any row (pink's
``AccelerationLimit`` and Flacco et al. 2015 use its continuous form
:math:`\sqrt{2\alpha g}`). :math:`\bar v(g) = 0` for :math:`g \le 0`.

A row whose rate already exceeds its bound (it entered the problem while the arm moved
fast, or its normal turned) cannot be brought below it in one cycle within the rate limit;
its bound follows a braking profile instead (:func:`braked_upper`):

.. math::

    u_k = \max\big(u_{nominal},\; \min(u_{k-1}, v_{prev}) - \alpha\Delta t,\;
    v_{prev} - \beta a\Delta t \|r\|_1\big)

with :math:`v_{prev} = r_k \dot q_{prev}` the previous command's rate on this cycle's row
:math:`r_k`. The middle term lowers the bound by :math:`\alpha\Delta t` per cycle from
*its own last value*, not only from the rate: a row that turns with the arm (a swinging
link) adds approach speed of its own, and braking from the rate alone decelerated a link
at 0.6 instead of 1.5 m/s^2 in a stress episode. The last term keeps the bound reachable
within the share :math:`\beta` of the rate limit :math:`a` (one joint-space step of
:math:`\beta a\Delta t` per joint changes the rate by up to
:math:`\beta a\Delta t\|r\|_1`). The viability bound makes the braking end before the
gap closes.

The controlled stop (IEC 60204-1 category 2): the previous command, scaled down so that
no joint changes by more than :math:`a\Delta t` per cycle, to rest (:func:`stop_command`).
It keeps the direction in joint space, so the instrument decelerates along the path it
was on and rows that the previous command respected are approached ever slower; the RCM
rows hold only to first order: the straight line in joint space is a curve at the trocar,
and from 1 m/s it levered the shaft 1-5 mm off it. It is the blind stop, for a controller
with nothing better; the QP filter stops with a braking QP that keeps the RCM first
(:mod:`vfix.control.qp_filter`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def discrete_gain(gain_per_s: float, dt: float) -> float:  # pragma: no cover
    r"""A position gain :math:`k` [1/s] as a cycle of ``dt`` [s] > 0 may apply it,
    :math:`\min(k, 1/\Delta t)`: one cycle corrects an error :math:`e` by
    :math:`k\Delta t\, e`, so :math:`k\Delta t > 1` overshoots and :math:`> 2` diverges
    (the RCM's 50/s at 0.04 s: the shaft 10-60 mm off the trocar with status OK). At 1 kHz
    every gain here is untouched.
    """
    return min(gain_per_s, 1.0 / dt)


@njit(cache=True)
def braking_speed(gap: float, decel: float, dt: float) -> float:  # pragma: no cover
    r"""Largest rate toward a bound ``gap`` away [m or rad] that still stops in time at
    ``decel`` [m/s^2 or rad/s^2] with period ``dt`` [s]: :math:`\bar v(g)` above.
    """
    if gap <= 0.0:
        return 0.0
    a_dt = decel * dt
    return -a_dt + math.sqrt(a_dt * a_dt + 2.0 * decel * gap)


@njit(cache=True)
def braked_upper(u_nominal, u_last, rate_prev, decel, reach, dt):  # pragma: no cover
    r"""The braking profile's bound (module docstring): ``u_last`` is the row's bound last
    cycle (inf if it had none), ``decel`` :math:`\alpha`, ``reach``
    :math:`\beta a \|r\|_1` [m/s^2].
    """
    return max(u_nominal, min(u_last, rate_prev) - decel * dt, rate_prev - reach * dt)


@njit(cache=True)
def stop_command(
    qdot_prev: np.ndarray, max_step: float, out: np.ndarray
) -> np.ndarray:  # pragma: no cover
    r"""The controlled stop's next command: :math:`s\,\dot q_{prev}` with
    :math:`s = \max(0, 1 - a\Delta t / \|\dot q_{prev}\|_\infty)` (``max_step`` is
    :math:`a\Delta t` [rad/s]); zero once the largest joint rate is within one step.
    """
    peak = 0.0
    for j in range(qdot_prev.size):
        peak = max(peak, abs(qdot_prev[j]))
    s = 0.0 if peak <= max_step else 1.0 - max_step / peak
    for j in range(qdot_prev.size):
        out[j] = s * qdot_prev[j]
    return out


def warm_up() -> None:
    """Compile (or load from the cache) before the first control cycle."""
    braking_speed(0.01, 1.0, 1e-3)
    discrete_gain(1.0, 1e-3)
    braked_upper(0.0, np.inf, 0.1, 1.0, 2.0, 1e-3)
    stop_command(np.ones(2), 0.1, np.zeros(2))
