r"""The instrument's insertion through the trocar, kept on the shaft.

The RCM rows hold the trocar on the shaft's axis line, not on the shaft itself: an
operator pulling the instrument out took its tip 40 mm out through the trocar, and one
pushing it in took the trocar past the shaft's base, both with status OK. With
:math:`s = r_2`, the trocar's coordinate along the shaft axis in the shaft base frame
(:mod:`vfix.robot.rcm`; the shaft runs from :math:`s = 0` at that frame to
:math:`s_{tip}` at the tip), and the margin :math:`m`, one two-sided row keeps

.. math::

    s_{lo} = \min(0, s_{tip}) + m \;\le\; s \;\le\; \max(0, s_{tip}) - m = s_{hi}

as a brake-aware damper on :math:`\dot s = J_{r,2}\dot q`, with the gaps
:math:`g_{hi} = s_{hi} - s`, :math:`g_{lo} = s - s_{lo}`, the upper bound (the lower one
likewise, mirrored)

.. math::

    u_k = \max\big(\min(K g_{hi}, \bar v_{\alpha/2}(g_{hi})),\;
    \min(u_{k-1}, \dot s_{ref}) - \alpha\Delta t\big)

:math:`K = \min(k, 1/\Delta t)`
(:func:`~vfix.control.constraints.braking.discrete_gain`); :math:`\bar v_{\alpha/2}` the
viability bound (:mod:`~vfix.control.constraints.braking`) at half the row's
deceleration :math:`\alpha = \beta a \|J_{r,2}\|_2` (the RCM band's budget), as the
fixture dampers plan theirs: the row's budget changes with the arm's pose;
:math:`\dot s_{ref} = \max(J_{r,2}\dot q_{base}, J_{r,2}\dot q_{prev})`, the larger of
the previous command's rate corrected onto the RCM rows
(:class:`~vfix.control.constraints.Cycle`) and its own (the lower bound takes the
smaller). The bound is never more than one cycle of :math:`\alpha` below that rate, so
it is reachable within the rate limit from either (from the base alone, at rest with the
shaft 14 mm off the trocar and the trocar beyond a limit, every fallback was infeasible
and the filter stayed stopped), and
it goes on from its own last value :math:`u_{k-1}` (:meth:`InsertionLimits.advance`): a
row turning with a sliding arm adds rate of its own, and braked from the rate alone, at
the full budget, a 1.5-1000 m/s pull took the trocar 3.7-22 mm past its limit. Beyond a
limit (a start there) the row moves the trocar back onto the shaft.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from vfix._bound_kernel import bind_kernel
from vfix.control.constraints.base import ConstraintFamily, Cycle
from vfix.control.constraints.braking import braked_upper, braking_speed, discrete_gain
from vfix.errors import InvalidInputError

#: Beyond a limit by more than this [m], the cycle is ``RECOVERING`` (a discrete step
#: may overshoot the damped approach by microns).
OVERSHOOT_TOLERANCE_M = 1e-4


@njit(cache=True)
def insertion_row(bound, dt):  # pragma: no cover  (compiled)
    """Write the row :math:`J_{r,2}` and its two bounds (module docstring) for period ``dt``
    [s]; returns how far inside its limits the trocar is [m] (negative: beyond one).

    ``bound.args`` = (J_r (3, n), r (3,), limits (s_lo, s_hi) [m], (k [1/s], beta a
    [1/s^2]), last (2,) the bounds of the previous command's cycle (-inf, inf: none),
    bounds (2,) written, row (1, n), lower (1,), upper (1,) written, qdot_base (n,),
    qdot_prev (n,)).
    """
    J_r, r, limits, gains, last, bounds, row, lower, upper, qdot_base, qdot_prev = bound.args
    rate, rate_prev, norm = 0.0, 0.0, 0.0
    for j in range(qdot_base.size):
        row[0, j] = J_r[2, j]
        rate += J_r[2, j] * qdot_base[j]
        rate_prev += J_r[2, j] * qdot_prev[j]
        norm += J_r[2, j] * J_r[2, j]
    K, decel = discrete_gain(gains[0], dt), gains[1] * math.sqrt(norm)
    g_lo, g_hi = r[2] - limits[0], limits[1] - r[2]
    lo = min(K * g_lo, braking_speed(g_lo, 0.5 * decel, dt))
    hi = min(K * g_hi, braking_speed(g_hi, 0.5 * decel, dt))
    low, high = min(rate, rate_prev), max(rate, rate_prev)
    bounds[0] = lower[0] = -braked_upper(lo, -last[0], -low, decel, decel, dt)
    bounds[1] = upper[0] = braked_upper(hi, last[1], high, decel, decel, dt)
    return min(g_lo, g_hi)


class InsertionLimits(ConstraintFamily):
    r""":math:`s_{lo} \le s \le s_{hi}`, the trocar on the shaft (one inequality row).

    Args:
        rcm: The filter's (r (3,) [m], J_r (3, n)) buffers, written each cycle before
            the families write (:func:`~vfix.control.qp_cycle.fixed_part`).
        tip_s_m: :math:`s_{tip}`, the tip's coordinate along the shaft axis [m].
        margin_m: :math:`m` [m], > 0.
        gain_per_s: :math:`k` [1/s].
        decel_per_m: :math:`\beta a` [1/s^2].

    Attributes:
        inside_m: How far inside its limits the trocar was at the last write [m]
            (negative: beyond one).
        active: The last write found the trocar within ``margin_m`` of a limit (the
            cycle's status is then ``CONSTRAINED``).

    Raises:
        InvalidInputError: The shaft is not longer than three times the margin (the trocar
            would have less than a margin to move along it).
    """

    capacity = 1

    def __init__(self, rcm, tip_s_m, margin_m, gain_per_s, decel_per_m) -> None:
        self._r, self._J_r = rcm
        lo, hi = min(0.0, tip_s_m) + margin_m, max(0.0, tip_s_m) - margin_m
        if not hi - lo > margin_m:  # a margin-wide band at least
            raise InvalidInputError(
                f"the shaft is {abs(tip_s_m) * 1e3:.1f} mm long, not longer than three times "
                f"insertion_margin_m = {margin_m * 1e3:.1f} mm: lower the margin"
            )
        self.limits_m = np.array([lo, hi])
        self._gains = np.array([gain_per_s, decel_per_m], dtype=float)
        self._zone = min(margin_m, (hi - lo) / 4)  # "active": near a limit, or a short shaft
        self._bounds, self._last = np.zeros(2), np.array([-np.inf, np.inf])
        self._rows = self._kernel = self._kernel_qdot_base = None
        self.inside_m, self.active = np.inf, False

    def write(self, cycle: Cycle, rows, lower, upper) -> int:
        """Write the insertion row and its brake-aware bounds; returns 1."""
        if rows is not self._rows or cycle.qdot_base is not self._kernel_qdot_base:
            # Bound to the filter's slices once (per problem size): passed each cycle,
            # the ten arrays cost 8 µs of argument handling, more than the row itself.
            self._rows, self._kernel_qdot_base = rows, cycle.qdot_base
            bound = self._J_r, self._r, self.limits_m, self._gains, self._last, self._bounds
            self._kernel = bind_kernel(
                insertion_row, (*bound, rows, lower, upper, cycle.qdot_base, cycle.qdot_prev), 1e-3
            )
        self.inside_m = inside = self._kernel(cycle.dt)
        self.active = inside < self._zone
        return 1

    def labels(self, count: int) -> tuple[str, ...]:
        """``insertion`` (if ``count``)."""
        return ("insertion",)[:count]

    def advance(self) -> None:
        """Keep the last write's bounds: the next cycle's braking profile goes on from them."""
        np.copyto(self._last, self._bounds)

    def reset(self) -> None:
        """Forget the bounds (no profile to go on from)."""
        self._last[:] = -np.inf, np.inf

    def breach_message(self) -> str:
        """Empty unless the trocar of the last write is beyond a limit by more than
        :data:`OVERSHOOT_TOLERANCE_M`; else where it is and what the row does.
        """
        beyond = -self.inside_m
        if beyond <= OVERSHOOT_TOLERANCE_M:
            return ""
        lo, hi = self.limits_m
        return (
            f"the trocar is {beyond * 1e3:.2f} mm beyond the shaft's insertion limits "
            f"[{lo * 1e3:.1f}, {hi * 1e3:.1f}] mm from its base: moving it back"
        )


def warm_up() -> None:
    """Compile (or load from the cache) before the first control cycle."""
    J, two = np.zeros((3, 2)), np.array([-1.0, 1.0])
    args = J, np.zeros(3), two, two + 2.0, two * np.inf, np.zeros(2), np.zeros((1, 2))
    rows = np.zeros(1), np.zeros(1), np.zeros(2), np.zeros(2)  # lower, upper, two rates
    bind_kernel(insertion_row, (*args, *rows), 1e-3)(1e-3)
