r"""The roll about the shaft below the tip, for :class:`~vfix.control.qp_filter.QPFilter`.

With the tip held still and joint 7 at its limit margin, joints 1-6 supply the roll, and
the tip drifted 7-37 mm along the shaft with status ``OK``. Two causes, both corrected
here, only while a roll is asked and after it until its null-space motion has died out
(:data:`SETTLED_MPS`): an episode that never rolls is solved bit for bit as without this
module.

1. The tip filter :math:`w_f \|J(q_k)(\dot q - \dot q_{prev})\|^2` takes
   :math:`J(q_k)\dot q_{prev}` for the previous tip velocity: the previous command at
   the wrong pose. A fast null-space motion (the roll by joints 1-6) moves the tip by
   :math:`(J(q_k) - J(q_{k-1}))\dot q_{prev}`, and the filter then kept that drift. The
   correction uses :math:`J(q_{k-1})` (the governor's copy of the previous command's).
2. The roll's term traded tip error for roll, and after a release the posture's pull
   home (joint 7 back from its margin) did the same: 8 mm in 12 s. Two stages: the first
   without the roll's and the posture's terms, the second with the full cost and the tip
   held within ``TIP_TOLERANCE_MPS`` of the first's: they take what the tip leaves them.
"""

from __future__ import annotations

import numpy as np

from vfix.control.constraints import discrete_gain
from vfix.control.qp_backends import StackedQP

#: The roll's stage may move the tip by at most this [m/s] per axis from the first stage.
TIP_TOLERANCE_MPS = 1e-6
#: A roll this far [rad/s] from the governed one, with a joint on its bound, is not
#: delivered: the cycle is ``CONSTRAINED``, the joint named in the conflicting rows.
ROLL_TOLERANCE_RAD_S = 1e-2
#: After a roll: both corrections run until the two previous tip velocities differ by at
#: most this [m/s] per axis (the null-space motion has died out).
SETTLED_MPS = 1e-9
_BINDING_RAD_S = 1e-9  # a command this close to a box bound is on it


class RollStage:
    """The two corrections of the module docstring for one filter's buffers.

    Args:
        robot: The filter's kinematic model (its tip rows at this cycle's pose).
        tip_jacobian: The previous command's tip Jacobian (the governor's copy).
        qdot_prev: The filter's previous command [rad/s], read each call.
        home: The posture term's home [rad] (nq,).
        params: The filter's :class:`~vfix.control.qp_params.QPFilterParams`.
    """

    def __init__(self, robot, tip_jacobian, qdot_prev, home, params) -> None:
        self._robot, self._J_prev, self._qdot_prev = robot, tip_jacobian, qdot_prev
        self._home = home
        self._w_roll, self._w_track = params.roll_weight, params.tracking_weight
        self._tau = params.tip_filter_time_s
        self._w_post, self._k_post = params.posture_weight, params.posture_gain_per_s
        #: The governed roll rate [rad/s] of the last assembled cycle (set by the filter).
        self.rate = 0.0
        self._latched = False  # a roll was asked and its null-space motion goes on
        self._cost: tuple[np.ndarray, np.ndarray] | None = None
        self._dropped = False

    def reset(self) -> None:
        """Forget the last roll (a new episode)."""
        self._latched = False

    def before(self, qp: StackedQP, q: np.ndarray, dt: float) -> bool:
        """Correct ``qp``'s cost (this cycle's, at pose ``q``) before its solve; True if it
        is now the first stage (the roll's and the posture's terms out: :meth:`after`
        must follow). False, ``qp`` untouched, if no roll was asked since the last settle.
        """
        roll = self.rate
        if roll == 0.0 and not self._latched:  # never rolled, or settled: untouched
            return False
        J = self._robot.tip_linear_jacobian
        drift = (J - self._J_prev) @ self._qdot_prev
        if roll == 0.0 and np.abs(drift).max() <= SETTLED_MPS:
            self._latched = False
            return False
        self._latched = True
        w_f = self._w_track * self._tau / dt
        if w_f > 0.0:  # g's -w_f J^T J qdot_prev becomes -w_f J^T J_prev qdot_prev
            qp.g += w_f * (J.T @ drift)
        # The first stage: neither the roll's term nor the posture's (the pull home that
        # goes on after a release, joint 7 back from its margin: it bought 8 mm in 12 s).
        self._cost = qp.H.copy(), qp.g.copy()
        ell = self._robot.tip_roll_row
        qp.g += (self._w_roll * roll) * ell
        qp.H -= self._w_roll * np.outer(ell, ell)
        qp.H[np.diag_indices_from(qp.H)] -= self._w_post
        qp.g += (self._w_post * discrete_gain(self._k_post, dt)) * (self._home - q)
        return True

    def after(self, qp: StackedQP, x1: np.ndarray | None, solve) -> np.ndarray | None:
        """The roll's stage from the first stage's answer ``x1`` (``solve``: the filter's
        checked solve): ``x1`` if it fails (the roll gives way). ``qp`` gets its full cost
        back, for the fallbacks if ``x1`` is None.
        """
        H, g = self._cost
        self._dropped = False
        if x1 is not None:
            n, e, k = qp.n, qp.n_eq, qp.n_in
            J = self._robot.tip_linear_jacobian
            v1, eps = J @ x1, TIP_TOLERANCE_MPS
            second = StackedQP(  # the tip's 3 rows before the comfort rows: those stay last
                H, g, np.concatenate([qp.M[:e], J, qp.M[e : e + k]]),
                np.concatenate([qp.lo[: n + e], v1 - eps, qp.lo[n + e : n + e + k]]),
                np.concatenate([qp.hi[: n + e], v1 + eps, qp.hi[n + e : n + e + k]]),
                e, k + 3, qp.n_soft,
            )  # fmt: skip
            x2 = solve(second)[0]
            self._dropped = x2 is None
            x1 = x1 if x2 is None else x2
        np.copyto(qp.H, H)
        np.copyto(qp.g, g)
        return x1

    def shortfall(self, qp: StackedQP, x: np.ndarray) -> tuple[str, ...]:
        """The box rows ``x`` is on if its roll is ``ROLL_TOLERANCE_RAD_S`` short of the
        governed one (``roll`` if the roll's stage failed); () if delivered or none asked.
        A shortfall with no joint on a bound is the cost's own trade (damping): no limit.
        """
        rolled = float(self._robot.tip_roll_row @ x)
        if self.rate == 0.0 or abs(rolled - self.rate) <= ROLL_TOLERANCE_RAD_S:
            return ()  # a cycle without a roll asked keeps the filter's own status
        n = qp.n
        on = (x - qp.lo[:n] <= _BINDING_RAD_S) | (qp.hi[:n] - x <= _BINDING_RAD_S)
        names = tuple(f"joint_box[{j + 1}]" for j in np.flatnonzero(on))
        return names + (("roll",) if self._dropped else ())
