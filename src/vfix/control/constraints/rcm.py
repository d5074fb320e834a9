r"""The remote centre of motion as rows: an equality, or a band.

With the lateral RCM error :math:`r_{0:2}` [m] and its Jacobian :math:`J_{r,0:2}`
(:mod:`vfix.robot.rcm`), and the drift-correction gain :math:`K` [1/s]:

* :class:`RCMEquality`: :math:`J_{r,0:2}\dot q = -K r_{0:2}`, the error decays as
  :math:`e^{-Kt}`;
* :class:`RCMBand`: :math:`|r_{0:2} + \tau J_{r,0:2}\dot q| \le b` per axis with
  :math:`\tau = 1/K`: the error predicted :math:`\tau` ahead stays in the band. Its bounds
  are reachable from the previous command (:func:`~vfix.control.constraints.braking.
  braked_upper` on both sides).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vfix.control.constraints.base import ConstraintFamily, Cycle
from vfix.control.constraints.braking import braked_upper, discrete_gain

_LABELS = ("rcm_x", "rcm_y")
_BAND_LABELS = ("rcm_band_x", "rcm_band_y")


class RCMEquality(ConstraintFamily):
    r""":math:`J_{r,0:2}\dot q = -K r_{0:2}` (two rows of :math:`A\dot q = b`).

    Args:
        gain_per_s: :math:`K` [1/s].
    """

    capacity = 2

    def __init__(self, gain_per_s: float) -> None:
        self.gain_per_s = float(gain_per_s)

    def write(self, cycle: Cycle, rows, lower, upper) -> int:
        """Write the two lateral RCM equality rows (lower = upper = -K r); returns 2."""
        K = discrete_gain(self.gain_per_s, cycle.dt)
        equality_rows(cycle.J_r2, cycle.r2, K, rows, lower, upper)
        return 2

    def labels(self, count: int) -> tuple[str, ...]:
        """``rcm_x``, ``rcm_y`` (the first ``count``)."""
        return _LABELS[:count]

    def kernel_args(self, rows, lower, upper) -> tuple:
        """The ``rcm_rows`` of :func:`~vfix.control.qp_cycle.fixed_part` for this slice."""
        return True, self.gain_per_s, 0.0, 0.0, rows, lower, upper


@njit(cache=True)
def equality_rows(J_r2, r2, K, rows, lower, upper):  # pragma: no cover  (compiled)
    """Rows ``J_r2`` (2, n) with lower = upper = :math:`-K r_2` (:class:`RCMEquality`)."""
    for a in range(2):
        rows[a] = J_r2[a]
        lower[a] = upper[a] = -K * r2[a]


@njit(cache=True)
def band_rows(
    J_r2, r2, band, K, qdot_prev, decel_per_m, dt, rows, lower, upper
):  # pragma: no cover
    """Rows ``J_r2`` (2, n) with the band's bounds, reachable from ``qdot_prev`` at
    ``decel_per_m`` per metre of each row's norm (:class:`RCMBand`).
    """
    for a in range(2):
        rate, norm = 0.0, 0.0
        for j in range(qdot_prev.size):
            rows[a, j] = J_r2[a, j]
            rate += J_r2[a, j] * qdot_prev[j]
            norm += J_r2[a, j] * J_r2[a, j]
        decel = decel_per_m * np.sqrt(norm)
        upper[a] = braked_upper((band - r2[a]) * K, np.inf, rate, decel, decel, dt)
        lower[a] = -braked_upper((band + r2[a]) * K, np.inf, -rate, decel, decel, dt)


class RCMBand(ConstraintFamily):
    r""":math:`-b - r \le \tau J_r \dot q \le b - r` per lateral axis (two inequality rows).

    Args:
        gain_per_s: :math:`K = 1/\tau` [1/s].
        band_m: :math:`b`, half-width per axis [m].
        decel_per_m: Deceleration budget of a row per metre of its Jacobian's norm
            [1/s^2] (the filter's :math:`\beta a`).
    """

    capacity = 2

    def __init__(self, gain_per_s: float, band_m: float, decel_per_m: float) -> None:
        self.gain_per_s, self.band_m = float(gain_per_s), float(band_m)
        self.decel_per_m = float(decel_per_m)

    def write(self, cycle: Cycle, rows, lower, upper) -> int:
        """Write the two lateral band rows, bounds reachable from the previous command;
        returns 2.
        """
        K = discrete_gain(self.gain_per_s, cycle.dt)
        band_rows(
            cycle.J_r2, cycle.r2, self.band_m, K, cycle.qdot_prev, self.decel_per_m, cycle.dt,
            rows, lower, upper,
        )  # fmt: skip
        return 2

    def labels(self, count: int) -> tuple[str, ...]:
        """``rcm_band_x``, ``rcm_band_y`` (the first ``count``)."""
        return _BAND_LABELS[:count]

    def kernel_args(self, rows, lower, upper) -> tuple:
        """The ``rcm_rows`` of :func:`~vfix.control.qp_cycle.fixed_part` for this slice."""
        return False, self.gain_per_s, self.band_m, self.decel_per_m, rows, lower, upper


def warm_up() -> None:
    """Compile (or load from the cache) before the first control cycle."""
    z = np.zeros((2, 2))
    equality_rows(z, np.zeros(2), 1.0, z.copy(), np.zeros(2), np.zeros(2))
    band_rows(z, np.zeros(2), 1e-3, 1.0, np.zeros(2), 1.0, 1e-3, z.copy(), np.zeros(2), np.zeros(2))
