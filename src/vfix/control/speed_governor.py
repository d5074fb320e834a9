r"""The speed governor: the operator's tip velocity, limited so that no joint is driven to
its velocity limit, where the RCM would have no room left.

The RCM equality :math:`J_r \dot q = -K r` must hold while the arm moves, and its rows
turn with the arm: keeping the shaft in the trocar asks each cycle for a change of
:math:`\dot q` of order :math:`\|\dot q\|^2` (the null space of :math:`J_r` turning).
A joint at its velocity limit can give that change in one direction only, and the rate
limit bounds it in the other; an operator asking for 1-1000 m/s drove joints 1, 2 and 5
to their limits and the RCM equality became infeasible, the stop that followed levered
the shaft 13-43 mm off the trocar (the tests' sliding operator). So, with
:math:`s = \max_j |\dot q_{prev,j}| / \dot q_{max,j}` the previous command's speed ratio
and :math:`\beta` = ``speed_headroom``, the tip velocity the QP tracks is

.. math::

    v^* = v_{op} \min\Big(1, \frac{c}{\|v_{op}\|}\Big), \qquad
    c = \|J_{tip}\dot q_{prev}\| \frac{1 - s}{s - \beta} \quad (s > \beta),

no limit for :math:`s \le \beta`. The roll rate :math:`\rho` is limited the same way
(its cap the previous command's roll rate times the same factor); one scale, the
smaller, serves both. :math:`c` falls continuously from unbounded at :math:`s = \beta`
through the previous tip speed at :math:`s = (1 + \beta)/2` to 0 at the limit, so the
arm settles near :math:`(1 + \beta)/2` of its fastest joint's limit, and the rest is the
RCM's (and the dampers'). A governor of the request, not a constraint: nothing in the
QP changes, and below :math:`\beta` it is not there at all. Not a guarantee either: a
motion that turns the RCM's null space faster still needs more than the headroom; the
stop then keeps the shaft in the trocar as well as the rate limit allows
(:mod:`vfix.control.qp_filter`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from vfix._bound_kernel import bind_kernel

#: Requests beyond these [m/s, rad/s] are first scaled down to them: no arm follows
#: them, and from about 1e10 m/s the QP's cost lost the precision its rows need (an RCM
#: relaxed, then a stop blamed on the solver).
MAX_REQUEST_MPS, MAX_ROLL_RAD_S = 1e6, 1e6


@njit(cache=True)
def governed_scale(bound, v_des, roll_rate):  # pragma: no cover  (compiled)
    """The factor (<= 1) the governor applies to ``v_des`` and ``roll_rate``."""
    qdot_prev, v_max, J_tip, roll_row, beta = bound.args
    norm = math.sqrt(v_des[0] * v_des[0] + v_des[1] * v_des[1] + v_des[2] * v_des[2])
    scale = 1.0
    if norm > MAX_REQUEST_MPS:  # the squares overflow from 1.3e154 m/s: scaled first
        big = max(abs(v_des[0]), abs(v_des[1]), abs(v_des[2]))
        norm = big * math.sqrt(
            (v_des[0] / big) ** 2 + (v_des[1] / big) ** 2 + (v_des[2] / big) ** 2
        )
        scale = MAX_REQUEST_MPS / norm
    if abs(roll_rate) > MAX_ROLL_RAD_S:
        scale = min(scale, MAX_ROLL_RAD_S / abs(roll_rate))
    speed = 0.0
    for j in range(qdot_prev.size):
        speed = max(speed, abs(qdot_prev[j]) / v_max[j])
    if speed <= beta:
        return scale
    tip2 = 0.0
    for i in range(3):
        v = 0.0
        for j in range(qdot_prev.size):
            v += J_tip[i, j] * qdot_prev[j]
        tip2 += v * v
    roll = 0.0
    for j in range(qdot_prev.size):
        roll += roll_row[j] * qdot_prev[j]
    share = max(1.0 - speed, 0.0) / (speed - beta)
    cap = math.sqrt(tip2) * share
    if norm > cap:
        scale = min(scale, cap / norm)
    cap = abs(roll) * share
    if abs(roll_rate) > cap:
        scale = min(scale, cap / abs(roll_rate))
    return scale


@njit(cache=True)
def _copy_rows(bound):  # pragma: no cover  (compiled)
    """Copy the robot's tip Jacobian and roll row into the governor's own."""
    J_tip, roll_row, J_copy, roll_copy = bound.args
    J_copy[:] = J_tip
    roll_copy[:] = roll_row


class SpeedGovernor:
    r""":math:`v^*` of the module docstring for one filter's buffers.

    Args:
        qdot_prev: The filter's previous command [rad/s] (nq,), read each call.
        v_max: Joint velocity limits [rad/s] (nq,).
        tip_jacobian: The robot's tip linear Jacobian (3, nq), copied by :meth:`remember`.
        roll_row: The robot's tip roll row (nq,), copied with it.
        headroom: :math:`\beta \in (0, 1]`; 1 turns the governor off.

    The governor reads its own copies, taken when the filter's command is final (the
    previous command's tip velocity is :math:`J_{tip}\dot q_{prev}` at the pose it was
    computed for): it read the robot's arrays themselves, and anyone's ``robot.update``
    between two cycles (a display, a second controller on the same model) changed the
    next command, by up to 0.35 rad/s.
    """

    def __init__(
        self,
        qdot_prev: np.ndarray,
        v_max: np.ndarray,
        tip_jacobian: np.ndarray,
        roll_row: np.ndarray,
        headroom: float,
    ) -> None:
        self._copies = tip_jacobian.copy(), roll_row.copy()
        self._remember = bind_kernel(_copy_rows, (tip_jacobian, roll_row, *self._copies))
        self._scale = bind_kernel(
            governed_scale,
            (qdot_prev, v_max, *self._copies, float(headroom)),
            np.zeros(3),
            0.0,
        )
        #: The last call limited the request.
        self.active = False

    @property
    def tip_jacobian(self) -> np.ndarray:
        """(3, nq) the tip's linear Jacobian of the last :meth:`remember` (read-only)."""
        return self._copies[0]

    def remember(self) -> None:
        """Copy the robot's tip Jacobian and roll row of its last update."""
        self._remember()

    def target(self, v_des: np.ndarray, roll_rate: float) -> tuple[np.ndarray, float]:
        """The tip velocity [m/s] (3,) and roll rate [rad/s] to track for the operator's
        ``v_des`` and ``roll_rate``: those themselves unless limited.
        """
        scale = self._scale(v_des, roll_rate)
        self.active = scale < 1.0
        return (v_des * scale, roll_rate * scale) if self.active else (v_des, roll_rate)
