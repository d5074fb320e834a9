r"""What the master feels in QP mode: a proxy spring on the motion the filter removed.

The filter changes the tip velocity from the operator's :math:`v^*` to
:math:`J\dot q`; the difference accumulates into a leaky offset :math:`e` between where
the hand asks the tip to be and where it is, and the master renders a spring on it:

.. math::

    \dot e = J\dot q - v^* - e/\tau, \qquad |e| \le e_{max}, \qquad F = K e

so the operator feels the fixture as a wall (the leak :math:`\tau` lets go of a hand that
stops pushing; the clamp bounds the force at :math:`K e_{max}`).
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
    """

    def __init__(self, stiffness_n_per_m: float, leak_time_s: float, max_offset_m: float) -> None:
        self.stiffness_n_per_m = float(stiffness_n_per_m)
        self.leak_time_s = float(leak_time_s)
        self.max_offset_m = float(max_offset_m)
        self.offset_m = np.zeros(3)

    def reset(self) -> None:
        """Release the spring."""
        self.offset_m[:] = 0.0

    def release(self) -> np.ndarray:
        """The force of a stop [N]: none, and the spring released (kept through a stop,
        the offset pushed 2.25 N on the first cycle after it, where the leak alone would
        have let go of it long before).
        """
        self.reset()
        return np.zeros(3)

    def force(self, v_tip_mps: np.ndarray, v_des_mps: np.ndarray, dt: float) -> np.ndarray:
        """Advance the offset by one cycle of ``dt`` [s] and return the force [N], (3,)."""
        e = self.offset_m
        e += (v_tip_mps - v_des_mps) * dt
        e *= math.exp(-dt / self.leak_time_s)
        norm = float(np.linalg.norm(e))
        if norm > self.max_offset_m:
            e *= self.max_offset_m / norm
        return self.stiffness_n_per_m * e
