r"""Joint velocities that track a tip velocity while holding the remote centre of motion.

Damped least squares on the stacked, weighted rows (no fixture constraints: in the APF
scheme of Tang et al. (2013) the fixtures act through forces on the master):

.. math::

    J = \begin{bmatrix} J_{tip,v} \\ w_r J_{r,0:2} \\ w_\rho\, z^T J_\omega \end{bmatrix},
    \quad
    e = \begin{bmatrix} v^* \\ -w_r K r_{0:2} \\ w_\rho \rho^* \end{bmatrix},
    \quad
    \dot q = J^T (J J^T + \mu I)^{-1} e

with :math:`v^*` the tip velocity [m/s], :math:`r_{0:2}` the lateral RCM error [m] and
:math:`K` its drift-correction gain [1/s], :math:`z` the shaft axis and :math:`\rho^*`
the roll rate about it [rad/s]. The weights :math:`w_r > w_\rho` decide which rows give
way first where the damping :math:`\mu` matters (near singularities).

The result is then scaled by one factor :math:`s \in [0, 1]` so every joint respects
:math:`\underline{v}_i \le s\dot q_i \le \overline{v}_i`, the velocity limits tightened
near the position limits (:math:`\overline{v}_i = \min(v_{max,i},
g\,(q_{max,i} - m - q_i))`, likewise below). One common factor keeps the direction, so
the RCM rows stay consistent (clipping joints one by one would move the shaft off the
trocar).

A joint beyond its position limit (the controller accepts one within its input
tolerance) has the bound 0 toward its motion, and any share of the solve it took froze the
common factor at 0 for good: it is taken out of the solve and moves back on its damper,
:math:`\dot q_j = \max(g(q_{max,j} - m - q_j), \underline{v}_j)` (likewise below), the
other joints making up for its motion; the same factor :math:`s` scales it too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from vfix._bound_kernel import BoundKernels, bind_kernel, kernel_vector
from vfix.control.constraints.braking import discrete_gain
from vfix.errors import InvalidInputError
from vfix.robot import RobotModel
from vfix.robot.rcm import rcm_kernel


@dataclass(frozen=True)
class RCMTrackingParams:
    r"""Gains of :func:`rcm_tracking_qdot`.

    Attributes:
        rcm_gain_per_s: :math:`K`, correction rate of the lateral RCM error [1/s], > 0.
        rcm_weight: :math:`w_r`, weight of the RCM rows (> 0).
        roll_weight: :math:`w_\rho`, weight of the roll row (>= 0; 0 drops the row).
        damping: :math:`\mu`, DLS damping (>= 0) [(m/s)^2 scale].
        joint_limit_margin_rad: :math:`m`, stop this far from a position limit [rad].
        joint_limit_gain_per_s: :math:`g`, position-limit damper gain [1/s], > 0.
    """

    rcm_gain_per_s: float = 50.0
    rcm_weight: float = 10.0
    roll_weight: float = 0.1
    damping: float = 1e-8
    joint_limit_margin_rad: float = 0.02
    joint_limit_gain_per_s: float = 20.0

    def __post_init__(self) -> None:
        positive = ("rcm_gain_per_s", "rcm_weight", "joint_limit_gain_per_s")
        for name in (*positive, "roll_weight", "damping", "joint_limit_margin_rad"):
            value = getattr(self, name)
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            if not (
                ok and math.isfinite(value) and (value > 0 if name in positive else value >= 0)
            ):
                sign = "> 0" if name in positive else ">= 0"
                raise InvalidInputError(
                    f"RCMTrackingParams.{name} must be a finite number {sign}, got {value!r}"
                )


@dataclass(slots=True)
class RCMTrackingResult:
    """Outcome of :func:`rcm_tracking_qdot`.

    Not frozen: a frozen dataclass's ``__init__`` costs ~2 µs here, and the APF
    controller makes one every cycle (as it does a :class:`~vfix.control.ControlOutput`).

    Attributes:
        qdot: Joint velocities [rad/s], (nq,), within the limits.
        rcm_error_m: :math:`|r_{0:2}|`, lateral distance of the shaft from the trocar [m].
        scale: The common factor :math:`s` applied for the limits (1: none needed).
    """

    qdot: np.ndarray
    rcm_error_m: float
    scale: float


class RCMTracker(BoundKernels):
    """:func:`rcm_tracking_qdot` for the control loop: limits prepared once; the RCM
    error, the DLS solve and the limit scaling in one compiled call on the robot's own
    buffers (:func:`~vfix._bound_kernel.bind_kernel`; ~20 µs of small numpy calls and
    argument passing otherwise).

    Args:
        robot: Kinematic model.
        params: Gains; defaults to ``RCMTrackingParams()``.
    """

    def __init__(self, robot: RobotModel, params: RCMTrackingParams | None = None) -> None:
        p = self.params = params or RCMTrackingParams()
        self.robot = robot
        g, m = p.joint_limit_gain_per_s, p.joint_limit_margin_rad
        self._limits = (
            g * (robot.q_upper - m), g * (robot.q_lower + m), robot.v_max.astype(float),
            robot.q_upper.astype(float), robot.q_lower.astype(float),
        )  # fmt: skip
        self._r, self._J_r = np.empty(3), np.empty((3, robot.nq))
        self._bind()

    _bound_names = ("_kernel",)

    def _bind(self) -> None:
        p, robot = self.params, self.robot
        gains = (p.rcm_weight, p.rcm_gain_per_s, p.roll_weight, p.damping, p.joint_limit_gain_per_s)
        J_tip_v, R_tip, _, shaft = robot.tracking_args
        q = np.zeros(robot.nq)
        self._kernel = bind_kernel(
            _tracking_qdot, (shaft, J_tip_v, R_tip, self._r, self._J_r, self._limits, gains),
            np.zeros(3), np.zeros(3), 0.0, q, q, 0.0,
        )  # fmt: skip

    def qdot(
        self,
        q: np.ndarray,
        trocar_in_base: np.ndarray,
        v_tip_in_base: np.ndarray,
        roll_rate: float = 0.0,
        dt: float = 0.0,
    ) -> RCMTrackingResult:
        r"""Joint velocities on the kinematics of the last ``robot.update(q)``; see
        :func:`rcm_tracking_qdot`. A control period ``dt`` > 0 [s] caps the position gains
        :math:`K` and :math:`g` at :math:`1/\Delta t` (a larger one overshoots each cycle,
        and beyond :math:`2/\Delta t` the RCM correction diverges: 0.04 s for K = 50/s).
        """
        qdot = np.empty(self.robot.nq)
        scale = self._kernel(
            kernel_vector(trocar_in_base, 3, "trocar_in_base"),
            kernel_vector(v_tip_in_base, 3, "v_tip_in_base"), float(roll_rate),
            kernel_vector(q, self.robot.nq, "q"), qdot, float(dt),
        )  # fmt: skip
        return RCMTrackingResult(qdot, math.hypot(self._r[0], self._r[1]), scale)


@njit(cache=True)
def _tracking_qdot(bound, trocar, v, roll, q, out, dt):  # pragma: no cover  (compiled)
    """The RCM error and Jacobian (:func:`~vfix.robot.rcm.rcm_kernel`), then the rows,
    the damped least squares and the scaling into the limits; writes ``out`` and returns
    the scale (module docstring). ``bound.args`` = (rcm_kernel's arguments before the
    trocar, J_tip_v, R_tip, r, J_r, (hi0, lo0, vmax, q_hi, q_lo), (w_r, K, w_roll, mu, g));
    ``dt`` > 0 caps K and g at 1/dt (:meth:`RCMTracker.qdot`).
    """
    shaft, J_tip_v, R_tip, r, J_r, limits, (w_r, K, w_roll, mu, g) = bound.args
    hi0, lo0, vmax, q_hi, q_lo = limits
    c = 1.0  # the joint-limit damper's factor: g c = min(g, 1/dt)
    if dt > 0.0:
        K, c = discrete_gain(K, dt), discrete_gain(g, dt) / g
    R, p, J_world, support = shaft
    rcm_kernel(R, p, J_world, support, trocar, r, J_r)
    nq = J_tip_v.shape[1]
    n = 6 if w_roll > 0.0 else 5
    J, e = np.empty((n, nq)), np.empty(n)
    z0, z1, z2 = R_tip[0, 2], R_tip[1, 2], R_tip[2, 2]  # the shaft axis
    for j in range(nq):
        J[0, j], J[1, j], J[2, j] = J_tip_v[0, j], J_tip_v[1, j], J_tip_v[2, j]
        J[3, j], J[4, j] = w_r * J_r[0, j], w_r * J_r[1, j]
        if n == 6:  # the tip's angular rows are the shaft's, J_world[3:]
            J[5, j] = w_roll * (z0 * J_world[3, j] + z1 * J_world[4, j] + z2 * J_world[5, j])
    e[0], e[1], e[2] = v[0], v[1], v[2]
    e[3], e[4] = -w_r * K * r[0], -w_r * K * r[1]
    if n == 6:
        e[5] = w_roll * roll
    back = np.zeros(nq)
    for j in range(nq):
        if q[j] > q_hi[j] or q[j] < q_lo[j]:
            # A joint beyond its limit (within the input tolerance) would only freeze the
            # common scale at 0: it moves back on its damper, the others make up for it.
            lo, hi = _joint_box(hi0, lo0, vmax, g, c, q, j)
            back[j] = (
                max(c * (hi0[j] - g * q[j]), lo)
                if q[j] > q_hi[j]
                else min(c * (lo0[j] - g * q[j]), hi)
            )
            for i in range(n):
                e[i] -= J[i, j] * back[j]
                J[i, j] = 0.0
    A = J @ J.T
    for i in range(n):
        A[i, i] += mu
    y = np.linalg.solve(A, e)
    s = 1.0
    for j in range(nq):
        x = 0.0
        for i in range(n):
            x += J[i, j] * y[i]
        if back[j] != 0.0:
            x = back[j]
        out[j] = x
        lo, hi = _joint_box(hi0, lo0, vmax, g, c, q, j)  # it contains 0, so s >= 0
        if x > hi:
            s = min(s, hi / x)
        elif x < lo:
            s = min(s, lo / x)
    for j in range(nq):
        # x (lo / x) can land one ulp beyond lo: the bound itself is the command then.
        lo, hi = _joint_box(hi0, lo0, vmax, g, c, q, j)
        out[j] = min(max(out[j] * s, lo), hi)
    return s


@njit(cache=True)
def _joint_box(hi0, lo0, vmax, g, c, q, j):  # pragma: no cover  (compiled)
    """Joint ``j``'s velocity bounds (lo, hi) [rad/s]: ``v_max`` tightened near the
    position limits (module docstring), the damper's gain ``g`` scaled by ``c``.
    """
    hi = min(max(c * (hi0[j] - g * q[j]), 0.0), vmax[j])
    lo = max(min(c * (lo0[j] - g * q[j]), 0.0), -vmax[j])
    return lo, hi


def rcm_tracking_qdot(
    robot: RobotModel,
    q: np.ndarray,
    trocar_in_base: np.ndarray,
    v_tip_in_base: np.ndarray,
    roll_rate: float = 0.0,
    *,
    params: RCMTrackingParams | None = None,
) -> RCMTrackingResult:
    """Joint velocities for a tip velocity with the shaft held through the trocar.

    Reads the kinematics cached by the last ``robot.update(q)`` (the caller must have
    called it at ``q``). In a loop, keep one :class:`RCMTracker` instead.

    Args:
        robot: Kinematic model, updated at ``q``.
        q: Joint positions [rad], (nq,) (for the position-limit dampers).
        trocar_in_base: Trocar point [m], (3,).
        v_tip_in_base: Desired tip velocity [m/s], (3,).
        roll_rate: Desired rotation rate about the shaft [rad/s].
        params: Gains; defaults to ``RCMTrackingParams()``.
    """
    return RCMTracker(robot, params).qdot(q, trocar_in_base, v_tip_in_base, roll_rate)
