r"""The fixed part of the QP filter's cycle in one compiled call.

Every cycle the filter needs the arm's kinematics at :math:`q`, the RCM error and its
Jacobian, the cost (:func:`~vfix.control.qp_kernels.assemble_cost`), the two RCM rows
(:class:`~vfix.control.constraints.RCMEquality` or ``RCMBand``), the command the RCM
equality forces (:attr:`~vfix.control.constraints.Cycle.qdot_base`) and the joint box
(:class:`~vfix.control.constraints.JointBox`). Their sizes never change, so
:func:`fixed_part` runs them all, the families' own compiled rows in their order; only
the fixture dampers, whose rows come and go, stay a call of their own. The six calls it
replaced cost 16,000 instructions more a step (``vfix bench instructions``: 351,913 ->
335,614). Its buffers are bound once (:func:`vfix._bound_kernel.bind_kernel`): passed one
by one, its 39 arrays cost 6.7 µs a call to unpack, more than its work.

Every position gain (the RCM's drift correction, the joint box's damper, the posture
pull) acts as :func:`~vfix.control.constraints.braking.discrete_gain`: a slow loop
turned the correction into an oscillation that grew by :math:`|1 - k\Delta t|` a cycle.
"""

from __future__ import annotations

from numba import njit

from vfix.control.constraints.braking import discrete_gain
from vfix.control.constraints.joint_box import joint_box_bounds
from vfix.control.constraints.rcm import band_rows, equality_rows
from vfix.control.constraints.reach import rcm_corrected
from vfix.control.qp_kernels import assemble_cost
from vfix.robot.model import update_kinematics
from vfix.robot.rcm import rcm_kernel


@njit(cache=True)
def fixed_part(bound, q, v_des, roll_rate, dt):  # pragma: no cover  (compiled)
    """One cycle's kinematics, RCM error, cost, RCM rows and joint box, written in place.

    Args:
        bound: :class:`~vfix._bound_kernel.BoundArgs` of (robot, rcm, cost, rcm_rows, box,
            qdot_prev, qdot_base), below.
        q: (n,) measured joints [rad], finite (the controller checked them).
        v_des: (3,) desired tip velocity [m/s].
        roll_rate: Desired rotation rate about the shaft [rad/s].
        dt: Period [s].

    Bound:
        robot: :attr:`vfix.robot.RobotModel.kernel_args` and the trocar [m] (3,).
        rcm: (r (3,) [m], J_r (3,n)), written; rows 0:2 are the lateral ones.
        cost: (weights (:data:`~vfix.control.qp_kernels.COST_WEIGHTS`), q_home (n,)
            [rad], H (n,n), g (n,)), H and g written.
        rcm_rows: The RCM family's ``kernel_args``: (equality (bool), K [1/s], band [m],
            decel_per_m [1/s^2], rows (2,n), lower (2,), upper (2,)), the last three
            written.
        box: :meth:`JointBox.kernel_args <vfix.control.constraints.JointBox.kernel_args>`:
            (limits (3,n), gains (3,), lb (n,), ub (n,)), lb and ub written.
        qdot_prev: (n,) the previous command [rad/s].
        qdot_base: (n,) written: ``qdot_prev`` corrected onto the RCM equality rows (the
            command itself in band mode).
    """
    robot, rcm, cost, rcm_rows, box, qdot_prev, qdot_base = bound.args
    kinematics, shaft, trocar = robot
    update_kinematics(q, *kinematics)
    r, J_r = rcm
    rcm_kernel(*shaft, trocar, r, J_r)
    r2, J_r2 = r[:2], J_r[:2]
    weights, q_home, H, g = cost
    tip = kinematics[2]
    assemble_cost(
        (tip[2], tip[3], J_r2), (v_des, roll_rate, r2, q, q_home, qdot_prev, dt), weights, H, g
    )
    equality, K, band, decel_per_m, rows, lower, upper = rcm_rows
    K = discrete_gain(K, dt)
    if equality:
        equality_rows(J_r2, r2, K, rows, lower, upper)
        rcm_corrected(J_r2, lower, qdot_prev, qdot_base)
    else:
        band_rows(J_r2, r2, band, K, qdot_prev, decel_per_m, dt, rows, lower, upper)
        qdot_base[:] = qdot_prev
    limits, gains, lb, ub = box
    joint_box_bounds(q, limits, qdot_prev, gains, dt, lb, ub)
