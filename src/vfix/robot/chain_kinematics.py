r"""Forward kinematics and joint Jacobians of a serial chain in one compiled call.

Pinocchio builds the model (URDF, fixed joints merged, frames) and stays the reference;
reading its results back costs ~1 µs per frame placement in Python (8 µs of a 16 µs
update for the nine frames vfix reads), so the control cycle evaluates the same model
here, from constants copied out of it once.

For joint :math:`i` with parent :math:`\lambda(i)`, constant placement
:math:`{}^{\lambda(i)}M_i^0` and axis :math:`a_i` (in the joint frame),

.. math::

    {}^0M_i = {}^0M_{\lambda(i)}\; {}^{\lambda(i)}M_i^0\; X_i(q_i), \qquad
    X_i = \begin{cases} (\exp([a_i]_\times q_i),\, 0) & \text{revolute} \\
    (I,\, a_i q_i) & \text{prismatic} \end{cases}

and the WORLD-convention Jacobian column (spatial velocity at the base origin, as
``pinocchio.computeJointJacobians``): :math:`\omega = R_i a_i`, :math:`v = p_i \times
\omega` (revolute), or :math:`\omega = 0`, :math:`v = R_i a_i` (prismatic). A frame's
placement is :math:`{}^0M_f = {}^0M_{j(f)}\, {}^{j(f)}M_f`. ``tests/test_robot_model.py``
checks every placement and column against Pinocchio on random configurations.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vfix.errors import RobotModelError

#: Joint kinds the compiled chain evaluates (every one-degree-of-freedom URDF joint).
_REVOLUTE = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}
_PRISMATIC = {"JointModelPX": 0, "JointModelPY": 1, "JointModelPZ": 2}


@njit(cache=True)
def _compose(A, B, out):  # pragma: no cover  (compiled)
    """``out = A @ B`` for placements (4,4) with the last row (0, 0, 0, 1); ``@`` would
    call BLAS and allocate, at ~1 µs a product here.
    """
    for r in range(3):
        for c in range(4):
            out[r, c] = A[r, 0] * B[0, c] + A[r, 1] * B[1, c] + A[r, 2] * B[2, c]
        out[r, 3] += A[r, 3]
    out[3, 0] = out[3, 1] = out[3, 2] = 0.0
    out[3, 3] = 1.0


@njit(cache=True)
def chain_update(q, chain, frames, oMi, H, J_world):  # pragma: no cover  (compiled)
    """Joint placements ``oMi`` (N+1,4,4), frame placements ``H`` (F,4,4) and the WORLD
    joint Jacobians ``J_world`` (6, n) at ``q`` [rad or m].

    Args:
        q: (nq,) configuration [rad or m], indexed by each joint's velocity index.
        chain: (parent (N+1,) int64, placement (N+1,4,4), prismatic (N+1,) bool, axis
            (N+1,3), velocity index (N+1,) int64); entry 0 is the universe.
        frames: (parent joint (F,) int64, placement in that joint (F,4,4)).
        oMi: (N+1,4,4) joint placements in the base frame, written for joints 1..N
            (entry 0, the universe, must hold the identity).
        H: (F,4,4) frame placements in the base frame, written.
        J_world: (6, n) WORLD joint Jacobians, rows (v [m/s], omega [rad/s]) per unit
            joint velocity, written.
    """
    parent, placement, prismatic, axis, idx_v = chain
    frame_joint, frame_placement = frames
    X, T = np.eye(4), np.empty((4, 4))
    for i in range(1, parent.size):
        qi = q[idx_v[i]]
        ax, ay, az = axis[i, 0], axis[i, 1], axis[i, 2]
        if prismatic[i]:
            X[:3, :3] = np.eye(3)
            X[0, 3], X[1, 3], X[2, 3] = ax * qi, ay * qi, az * qi
        else:  # Rodrigues: I + sin K + (1 - cos) K^2 for the unit axis
            s, c = np.sin(qi), np.cos(qi)
            t = 1.0 - c
            X[0, 0], X[0, 1], X[0, 2] = c + t * ax * ax, t * ax * ay - s * az, t * ax * az + s * ay
            X[1, 0], X[1, 1], X[1, 2] = t * ax * ay + s * az, c + t * ay * ay, t * ay * az - s * ax
            X[2, 0], X[2, 1], X[2, 2] = t * ax * az - s * ay, t * ay * az + s * ax, c + t * az * az
            X[0, 3] = X[1, 3] = X[2, 3] = 0.0
        _compose(oMi[parent[i]], placement[i], T)
        _compose(T, X, oMi[i])
        R = oMi[i]
        w0 = R[0, 0] * ax + R[0, 1] * ay + R[0, 2] * az
        w1 = R[1, 0] * ax + R[1, 1] * ay + R[1, 2] * az
        w2 = R[2, 0] * ax + R[2, 1] * ay + R[2, 2] * az
        j = idx_v[i]
        if prismatic[i]:
            J_world[0, j], J_world[1, j], J_world[2, j] = w0, w1, w2
            J_world[3, j] = J_world[4, j] = J_world[5, j] = 0.0
        else:
            px, py, pz = R[0, 3], R[1, 3], R[2, 3]
            J_world[0, j] = py * w2 - pz * w1
            J_world[1, j] = pz * w0 - px * w2
            J_world[2, j] = px * w1 - py * w0
            J_world[3, j], J_world[4, j], J_world[5, j] = w0, w1, w2
    for f in range(frame_joint.size):
        _compose(oMi[frame_joint[f]], frame_placement[f], H[f])


class ChainKinematics:
    """The constants of a Pinocchio model's chain and frames, and the joint placements'
    buffer, as :func:`chain_update` takes them; build with :meth:`from_model`.
    """

    def __init__(self, chain: tuple, frames: tuple) -> None:
        self.chain, self.frames = chain, frames
        self.oMi = np.zeros((chain[0].size, 4, 4))
        self.oMi[0] = np.eye(4)

    @classmethod
    def from_model(cls, model, frame_ids: tuple[int, ...]) -> ChainKinematics:
        """Raises RobotModelError for a joint that is neither revolute nor prismatic."""
        n = model.njoints
        parent = np.array(model.parents, dtype=np.int64)
        placement = np.array([model.jointPlacements[i].homogeneous for i in range(n)])
        prismatic = np.zeros(n, dtype=np.bool_)
        axis, idx_v = np.zeros((n, 3)), np.zeros(n, dtype=np.int64)
        for i in range(1, n):
            joint = model.joints[i]
            kind = joint.shortname()
            if kind in _REVOLUTE or kind in _PRISMATIC:
                axis[i, (_REVOLUTE | _PRISMATIC)[kind]] = 1.0
            elif kind in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
                axis[i] = np.asarray(joint.extract().axis, dtype=float)
            else:
                raise RobotModelError(
                    f"joint {model.names[i]!r} is a {kind}: vfix evaluates revolute and "
                    "prismatic joints only"
                )
            prismatic[i] = kind in _PRISMATIC or kind == "JointModelPrismaticUnaligned"
            idx_v[i] = joint.idx_v
        frame_joint = np.array([model.frames[f].parentJoint for f in frame_ids], dtype=np.int64)
        frame_placement = np.array([model.frames[f].placement.homogeneous for f in frame_ids])
        return cls((parent, placement, prismatic, axis, idx_v), (frame_joint, frame_placement))
