"""The base controller's compiled checks of a cycle's input and output: one call each
instead of ~6 numpy calls.
"""

from __future__ import annotations

import numpy as np
from numba import njit

VALID, NOT_FINITE, OUT_OF_RANGE = 0, 1, 2


@njit(cache=True)
def input_check(bound, q, v_des, dt, roll_rate):  # pragma: no cover  (compiled)
    """``NOT_FINITE`` for NaN/inf anywhere or ``dt <= 0``, ``OUT_OF_RANGE`` for a joint
    outside ``[lower, upper]`` (``bound.args``), else ``VALID``: one call instead of ~6
    numpy calls.
    """
    lower, upper = bound.args
    if not (np.isfinite(dt) and dt > 0.0 and np.isfinite(roll_rate)):
        return NOT_FINITE
    for a in range(v_des.size):
        if not np.isfinite(v_des[a]):
            return NOT_FINITE
    for j in range(q.size):
        if not np.isfinite(q[j]):
            return NOT_FINITE
    for j in range(q.size):
        if not (lower[j] <= q[j] <= upper[j]):
            return OUT_OF_RANGE
    return VALID


@njit(cache=True)
def all_finite(a, b):  # pragma: no cover  (compiled)
    """No NaN or inf in ``a`` nor ``b``."""
    for x in a:
        if not np.isfinite(x):
            return False
    for x in b:  # noqa: SIM110  (numba compiles loops, not generators)
        if not np.isfinite(x):
            return False
    return True
