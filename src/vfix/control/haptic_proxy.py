r"""What the master feels in QP mode: a proxy spring on the motion the filter removed.

The filter changes the tip velocity from the operator's :math:`v^*` to
:math:`J\dot q`; the difference accumulates into a leaky offset :math:`e` between where
the hand asks the tip to be and where it is, and the master renders a spring on it:

.. math::

    \dot e = J\dot q - v_f - e/\tau, \qquad |e| \le e_{max}, \qquad F = K e

so the operator feels the fixture as a wall (the leak :math:`\tau` lets go of a hand that
stops pushing; the clamp bounds the force at :math:`K e_{max}`). :math:`v_f` is
:math:`v^*` through the filter's own first-order low-pass of time constant
:math:`\tau_f` (``QPFilterParams.tip_filter_time_s``) *without* the constraints,
:math:`v_{f,k} = (dt\,v^*_k + \tau_f v_{f,k-1}) / (dt + \tau_f)`, started from the tip's
velocity at a reset or a stop: in free motion :math:`J\dot q = v_f` and the filter's lag
pulls nothing; against a wall :math:`v_f \to v^*` and :math:`e` grows with all of it.
(Low-passing from the previous *constrained* command instead, as before, reached 3.6 %
of :math:`v^*` at a wall: 0.18 N where the law gives 4 N.)
"""

from __future__ import annotations

import math

import numpy as np


class HapticProxy:
    r"""The proxy spring (module docstring).

    Args:
        stiffness_n_per_m: :math:`K` [N/m].
        leak_time_s: :math:`\tau` [s].
        max_offset_m: :math:`e_{max}` [m].
        filter_time_s: :math:`\tau_f` [s] (0: no low-pass, :math:`v_f = v^*`).
    """

    def __init__(
        self,
        stiffness_n_per_m: float,
        leak_time_s: float,
        max_offset_m: float,
        filter_time_s: float,
    ) -> None:
        self.stiffness_n_per_m = float(stiffness_n_per_m)
        self.leak_time_s = float(leak_time_s)
        self.max_offset_m = float(max_offset_m)
        self.filter_time_s = float(filter_time_s)
        self.offset_m = np.zeros(3)
        self._v_filtered = np.zeros(3)
        self._started = False  # v_f starts from the tip's velocity on the next cycle

    def reset(self) -> None:
        """Release the spring; :math:`v_f` starts again from the tip's velocity."""
        self.offset_m[:] = 0.0
        self._started = False

    def release(self) -> np.ndarray:
        """The force of a stop [N]: none, and the spring released (kept through a stop,
        the offset pushed 2.25 N on the first cycle after it, where the leak alone would
        have let go of it long before).
        """
        self.reset()
        return np.zeros(3)

    def force(
        self, v_tip_mps: np.ndarray, v_des_mps: np.ndarray, v_tip_prev_mps: np.ndarray, dt: float
    ) -> np.ndarray:
        r"""Advance the offset by one cycle of ``dt`` [s] and return the force [N], (3,).

        Args:
            v_tip_mps: The command's tip velocity :math:`J\dot q` [m/s].
            v_des_mps: The operator's :math:`v^*` [m/s].
            v_tip_prev_mps: The previous command's tip velocity [m/s]: where
                :math:`v_f` starts after a reset or a stop.
            dt: The cycle [s].
        """
        v_f, tau = self._v_filtered, self.filter_time_s
        if not self._started:
            np.copyto(v_f, v_tip_prev_mps)
            self._started = True
        v_f *= tau / (dt + tau)
        v_f += dt / (dt + tau) * v_des_mps
        e = self.offset_m
        e += (v_tip_mps - v_f) * dt
        e *= math.exp(-dt / self.leak_time_s)
        norm = float(np.linalg.norm(e))
        if not math.isfinite(norm):  # |v*| ~1e150: the square overflows, not the offset
            e /= np.abs(e).max()
            norm = float(np.linalg.norm(e))
        if norm > self.max_offset_m:
            e *= self.max_offset_m / norm
        return self.stiffness_n_per_m * e
