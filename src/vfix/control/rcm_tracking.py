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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vfix.errors import InvalidInputError
from vfix.robot import RobotModel


@dataclass(frozen=True)
class RCMTrackingParams:
    """Gains of :func:`rcm_tracking_qdot`.

    Attributes:
        rcm_gain_per_s: :math:`K`, correction rate of the lateral RCM error [1/s], > 0.
        rcm_weight: :math:`w_r`, weight of the RCM rows (> 0).
        roll_weight: :math:`w_\\rho`, weight of the roll row (>= 0; 0 drops the row).
        damping: :math:`\\mu`, DLS damping (>= 0) [(m/s)^2 scale].
        joint_limit_margin_rad: :math:`m`, stop this far from a position limit [rad].
        joint_limit_gain_per_s: :math:`g`, position-limit damper gain [1/s], > 0.
    """

    rcm_gain_per_s: float = 50.0
    rcm_weight: float = 10.0
    roll_weight: float = 0.1
    damping: float = 1e-6
    joint_limit_margin_rad: float = 0.02
    joint_limit_gain_per_s: float = 20.0

    def __post_init__(self) -> None:
        positive = ("rcm_gain_per_s", "rcm_weight", "joint_limit_gain_per_s")
        for name in (*positive, "roll_weight", "damping", "joint_limit_margin_rad"):
            value = getattr(self, name)
            ok = isinstance(value, int | float) and math.isfinite(value)
            if not (ok and (value > 0 if name in positive else value >= 0)):
                sign = "> 0" if name in positive else ">= 0"
                raise InvalidInputError(
                    f"RCMTrackingParams.{name} must be a finite number {sign}, got {value!r}"
                )


@dataclass(frozen=True)
class RCMTrackingResult:
    """Outcome of :func:`rcm_tracking_qdot`.

    Attributes:
        qdot: Joint velocities [rad/s], (nq,), within the limits.
        rcm_error_m: :math:`|r_{0:2}|`, lateral distance of the shaft from the trocar [m].
        scale: The common factor :math:`s` applied for the limits (1: none needed).
    """

    qdot: np.ndarray
    rcm_error_m: float
    scale: float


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
    called it at ``q``; the APF controller already has, for its distance query).

    Args:
        robot: Kinematic model, updated at ``q``.
        q: Joint positions [rad], (nq,) (for the position-limit dampers).
        trocar_in_base: Trocar point [m], (3,).
        v_tip_in_base: Desired tip velocity [m/s], (3,).
        roll_rate: Desired rotation rate about the shaft [rad/s].
        params: Gains; defaults to ``RCMTrackingParams()``.
    """
    p = params or _DEFAULT
    J_tip = robot.tip_jacobian()
    r, J_r = robot.rcm(trocar_in_base)
    n_rows = 6 if p.roll_weight > 0.0 else 5
    # Filled in place: vstack/concatenate cost a few µs each in the 1 kHz loop.
    J, e = np.empty((n_rows, robot.nq)), np.empty(n_rows)
    J[:3], e[:3] = J_tip[:3], v_tip_in_base
    np.multiply(J_r[:2], p.rcm_weight, out=J[3:5])
    np.multiply(r[:2], -p.rcm_weight * p.rcm_gain_per_s, out=e[3:5])
    if n_rows == 6:
        z_shaft = robot.tip_rotation()[:, 2]
        np.matmul(z_shaft, J_tip[3:], out=J[5])
        J[5] *= p.roll_weight
        e[5] = p.roll_weight * roll_rate
    JJt = J @ J.T
    JJt.flat[:: n_rows + 1] += p.damping
    qdot = J.T @ np.linalg.solve(JJt, e)
    scale = _limit_scale(robot, q, qdot, p)
    if scale < 1.0:
        qdot *= scale
    return RCMTrackingResult(qdot, float(math.hypot(r[0], r[1])), scale)


def _limit_scale(robot: RobotModel, q: np.ndarray, qdot: np.ndarray, p: RCMTrackingParams) -> float:
    """Largest s in [0, 1] with lo <= s qdot <= hi; the box always contains 0."""
    g, m = p.joint_limit_gain_per_s, p.joint_limit_margin_rad
    hi = np.clip(g * (robot.q_upper - m - q), 0.0, robot.v_max)
    lo = np.clip(g * (robot.q_lower + m - q), -robot.v_max, 0.0)
    if np.all(qdot <= hi) and np.all(qdot >= lo):  # the usual case, no division
        return 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(qdot > 0, hi / qdot, np.where(qdot < 0, lo / qdot, np.inf))
    return float(min(1.0, ratio.min()))


_DEFAULT = RCMTrackingParams()
