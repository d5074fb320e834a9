r"""Remote centre of motion (RCM): the shaft must pass through the trocar.

With the shaft frame's z axis along the shaft, origin :math:`p`, rotation :math:`R`, and
the trocar :math:`t`, all in the base frame:

.. math::

    r = R^T (t - p), \qquad
    J_r = R^T \left( [t - p]_\times J_\omega - J_v \right)

:math:`r_{0:2}` is the lateral error (zero when the shaft passes through the trocar),
:math:`r_2` the insertion depth of the trocar along the shaft, and :math:`J_r` maps
joint velocities to :math:`\dot r` (verified against finite differences in the tests).
"""

from __future__ import annotations

import numpy as np


def rcm_error_and_jacobian(
    R_base_shaft: np.ndarray,
    p_shaft_in_base: np.ndarray,
    J_shaft: np.ndarray,
    trocar_in_base: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """RCM error r (3,) [m] in the shaft frame and its Jacobian (3, nq).

    Args:
        R_base_shaft: Shaft frame orientation in the base frame, (3,3).
        p_shaft_in_base: Shaft frame origin in the base frame [m], (3,).
        J_shaft: (6, nq) LOCAL_WORLD_ALIGNED Jacobian of the shaft frame.
        trocar_in_base: Trocar point in the base frame [m], (3,).
    """
    d = trocar_in_base - p_shaft_in_base
    r = R_base_shaft.T @ d
    Jv, Jw = J_shaft[:3], J_shaft[3:]
    # [d]x Jw, written out (cheaper than building the skew matrix).
    dx = np.stack(
        [d[1] * Jw[2] - d[2] * Jw[1], d[2] * Jw[0] - d[0] * Jw[2], d[0] * Jw[1] - d[1] * Jw[0]]
    )
    return r, R_base_shaft.T @ (dx - Jv)
