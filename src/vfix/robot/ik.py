r"""Tip-position inverse kinematics with the shaft held through the trocar.

Damped least squares on the stacked task (tip position, RCM lateral error):

.. math::

    \Delta q = J^T (J J^T + \mu I)^{-1} e, \quad
    J = \begin{bmatrix} J_{tip,v} \\ J_{r,0:2} \end{bmatrix}, \quad
    e = \begin{bmatrix} p^* - p_{tip} \\ -r_{0:2} \end{bmatrix}

clamped to the joint limits after every step; a joint at a limit that the step would
push further out is held there (its column of :math:`J` dropped) and the step solved again
without it. Used for simulated marking and to find home configurations; not in the
control loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vfix._numbers import finite_vector, is_real
from vfix.errors import InvalidInputError
from vfix.robot.model import RobotModel


@dataclass(frozen=True)
class IKResult:
    """Outcome of :func:`solve_tip_ik`.

    Attributes:
        q: Joint configuration [rad], (nq,).
        tip_error: Distance from the tip to the goal [m].
        rcm_error: Lateral distance of the shaft from the trocar [m].
        converged: Both errors below the tolerance.
    """

    q: np.ndarray
    tip_error: float
    rcm_error: float
    converged: bool


def solve_tip_ik(
    robot: RobotModel,
    p_tip_goal_in_base: np.ndarray,
    trocar_in_base: np.ndarray,
    q_start: np.ndarray,
    *,
    tolerance_m: float = 1e-9,
    max_iterations: int = 200,
    damping: float = 1e-8,
) -> IKResult:
    """Move the tip to ``p_tip_goal_in_base`` [m] with the shaft through the trocar.

    Raises:
        InvalidInputError: ``robot`` is not a RobotModel, a point is not 3 finite numbers,
            ``q_start`` not nq finite joint angles, ``tolerance_m`` or ``damping`` not a
            finite number > 0, or ``max_iterations`` not an integer >= 0.
    """
    if not isinstance(robot, RobotModel):
        raise InvalidInputError(f"solve_tip_ik: robot must be a RobotModel, got {robot!r}")
    goal = finite_vector(p_tip_goal_in_base, "solve_tip_ik: p_tip_goal_in_base")
    trocar = finite_vector(trocar_in_base, "solve_tip_ik: trocar_in_base")
    for name, value in (("tolerance_m", tolerance_m), ("damping", damping)):
        # Undamped (0), J J^T is singular at a singular configuration: solve would fail.
        if not (is_real(value) and math.isfinite(value) and value > 0):
            raise InvalidInputError(
                f"solve_tip_ik: {name} must be a finite number > 0, got {value!r}"
            )
    if isinstance(max_iterations, bool) or not (
        isinstance(max_iterations, int | np.integer) and max_iterations >= 0
    ):
        raise InvalidInputError(
            f"solve_tip_ik: max_iterations must be an integer >= 0, got {max_iterations!r}"
        )
    q = robot.check_q(q_start).copy()
    tip_err = rcm_err = np.inf
    damped = damping * np.eye(5)
    for _ in range(max_iterations):
        robot.update(q)
        r, J_r = robot.rcm(trocar)
        e = np.concatenate([goal - robot.tip_position(), -r[:2]])
        tip, lateral = e[:3], e[3:]
        tip_err, rcm_err = math.sqrt(tip @ tip), math.sqrt(lateral @ lateral)  # np.linalg.norm
        if tip_err < tolerance_m and rcm_err < tolerance_m:
            break
        J = np.vstack([robot.tip_linear_jacobian, J_r[:2]])
        while True:
            dq = J.T @ np.linalg.solve(J @ J.T + damped, e)
            # A joint at a limit that the step pushes further out would be clamped back
            # while the others moved as if it had not been: the step stalls (a prismatic
            # insertion axis, cheap per metre, saturates first). Such a joint is held
            # (its column dropped) and the step found again without it.
            out = ((q >= robot.q_upper) & (dq > 0)) | ((q <= robot.q_lower) & (dq < 0))
            if not out.any():
                break
            J[:, out] = 0.0
        q = np.clip(q + dq, robot.q_lower, robot.q_upper)
    return IKResult(q, tip_err, rcm_err, bool(tip_err < tolerance_m and rcm_err < tolerance_m))
