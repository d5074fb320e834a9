r"""The force law of Tang, Cao, Pan (2013): repulsive potential and assistive guiding
force on the instrument's closest point :math:`P_1`, and their equivalents at the tip.

Notation (paper, Figure 11): the instrument is the segment :math:`QP` from the fulcrum
:math:`Q` at the trocar to the tip :math:`P`; :math:`P_1` is its point closest to a
fixture, :math:`S` the closest point on the fixture, :math:`D = \vec{P_1 S}`,
:math:`d = |D|` and :math:`\hat n = D / d`. With the distance threshold :math:`d_{th}`:

.. math::

    E_P = \tfrac12 \lambda \left(\frac1d - \frac1{d_{th}}\right)^2, \qquad
    F_r = -\nabla_{P_1} E_P
        = -\lambda \left(\frac1d - \frac1{d_{th}}\right) \frac{1}{d^2}\, \hat n

for :math:`d \le d_{th}` (both zero beyond): :math:`F_r` pushes :math:`P_1` away from
the fixture (:math:`\nabla_{P_1} d = -\hat n`). **Sign reading:** the paper prints
:math:`F_r = \nabla E_P = -\lambda (1/d - 1/d_{th})\, \nabla D / d^2`. Read literally,
with :math:`\nabla D` the gradient of :math:`d` at :math:`P_1`, i.e. :math:`-\hat n`, that
force points toward the fixture. We implement :math:`F_r = -\nabla_{P_1} E_P`, which
repels: the printed formula with :math:`\nabla D` read as the unit vector
:math:`\hat n = D/d`.

Which :math:`d`: these functions take any distance. :class:`~vfix.control.apf.APFController`
passes the distance to the shaft's surface (the shaft queried as a capsule of its radius
:math:`r`, 4 mm on the shipped arm), not the paper's distance from the instrument "as a
line segment": its :math:`d` is :math:`|P_1 S| - r`, so :math:`d_{th}` acts from
:math:`d_{th} + r` off the axis.

Guiding force. With :math:`\omega = V_{P_1} \times D`,
:math:`\omega \times (-D) = d^2 V_{P_1\perp}` where
:math:`V_{P_1\perp} = V_{P_1} - (V_{P_1}\cdot\hat n)\hat n`, so

.. math::

    F_g = \gamma \left(\frac1d - \frac1{d_{th}}\right) \frac{1}{d^3}\,
          \omega \times (-D)
        = \gamma \left(\frac1d - \frac1{d_{th}}\right) \frac{1}{d}\, V_{P_1\perp}

of magnitude :math:`\gamma (1/d - 1/d_{th}) |V_{P_1\perp}| / d`, perpendicular to
:math:`D` and zero when :math:`V_{P_1} \parallel D`. **Sign reading:** the paper prints a
leading minus in front of :math:`\gamma`; with :math:`\gamma > 0` that force would
*oppose* the tangential motion, while the text and Figure 11 say the force "can guide
the surgical instrument to bypass the virtual fixture ... and move towards its original
goal", i.e. it helps the tangential motion. We implement the text: :math:`F_g` points
along :math:`\omega \times (-D)`, the tangential part of the motion.

Lever mapping (paper): :math:`k = |PQ| / |P_1 Q| \ge 1`, :math:`V_{P_1} = V_{tip}/k`, the
forces felt at the tip are :math:`F/k`. (This treats the instrument as a lever pivoting
at :math:`Q`; the insertion component of the velocity is scaled the same way.)

Guards: :math:`d` is clamped to ``min_distance_m`` (and a penetration, :math:`d \le 0`,
is treated as :math:`d =` ``min_distance_m`` with the same direction :math:`\hat n`), and
:math:`|P_1 Q|` to ``min_lever_arm_m``, so no result is ever NaN or infinite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from vfix._numpy_dot import dot3
from vfix.errors import InvalidInputError

MIN_DISTANCE_M = 1e-4
"""Default clamp of :math:`|D|` [m]: the force law is singular at contact."""

MIN_LEVER_ARM_M = 1e-3
"""Default clamp of :math:`|P_1 Q|` [m]: :math:`k` is infinite when :math:`P_1 = Q`."""


@dataclass(frozen=True)
class APFForces:
    """Forces of one (instrument, fixture) pair.

    Attributes:
        repulsive: :math:`F_r` on :math:`P_1` [N], base frame, (3,).
        guiding: :math:`F_g` on :math:`P_1` [N], base frame, (3,).
        at_tip: :math:`(F_r + F_g)/k`, the force felt at the tip [N], (3,).
        k: Lever ratio :math:`|PQ| / |P_1 Q|` (>= 1).
        distance: The distance :math:`|D|` as measured [m] (before clamping).
    """

    repulsive: np.ndarray
    guiding: np.ndarray
    at_tip: np.ndarray
    k: float
    distance: float


def _check_law(gain: float, threshold_m: float, min_distance_m: float) -> None:
    if not (math.isfinite(gain) and gain >= 0.0):
        raise InvalidInputError(f"force gain must be a finite number >= 0, got {gain!r}")
    if not (math.isfinite(threshold_m) and threshold_m > 0.0):
        raise InvalidInputError(f"d_threshold must be a finite number > 0 [m], got {threshold_m!r}")
    if not (math.isfinite(min_distance_m) and 0.0 < min_distance_m < threshold_m):
        raise InvalidInputError(
            f"min_distance_m must be in (0, d_threshold={threshold_m}) [m], got {min_distance_m!r}"
        )


def _shape(distance_m: float, threshold_m: float, min_distance_m: float) -> tuple[float, float]:
    """(clamped d, 1/d - 1/d_th), the common factor of both forces (0 beyond d_th)."""
    if math.isnan(distance_m):
        raise InvalidInputError("distance_m is NaN")
    d = max(float(distance_m), min_distance_m)
    return d, max(1.0 / d - 1.0 / threshold_m, 0.0)


def repulsive_potential(
    distance_m: float, *, gain: float, threshold_m: float, min_distance_m: float = MIN_DISTANCE_M
) -> float:
    r""":math:`E_P = \tfrac12\lambda(1/d - 1/d_{th})^2` [J] for :math:`d \le d_{th}`, else 0.

    Args:
        distance_m: :math:`d = |D|` [m]; clamped below to ``min_distance_m``.
        gain: :math:`\lambda \ge 0` [N·m³].
        threshold_m: :math:`d_{th} > 0` [m].
        min_distance_m: Clamp of :math:`d` [m].
    """
    _check_law(gain, threshold_m, min_distance_m)
    _, s = _shape(distance_m, threshold_m, min_distance_m)
    return 0.5 * gain * s * s


def repulsive_force(
    distance_m: float,
    unit_normal: np.ndarray,
    *,
    gain: float,
    threshold_m: float,
    min_distance_m: float = MIN_DISTANCE_M,
) -> np.ndarray:
    r""":math:`F_r = -\lambda (1/d - 1/d_{th})\, \hat n / d^2` [N], (3,).

    Args:
        distance_m: :math:`d` [m] (clamped below to ``min_distance_m``).
        unit_normal: :math:`\hat n`, unit vector from :math:`P_1` toward the fixture, (3,).
        gain: :math:`\lambda \ge 0` [N·m³].
        threshold_m: :math:`d_{th} > 0` [m].
        min_distance_m: Clamp of :math:`d` [m].
    """
    _check_law(gain, threshold_m, min_distance_m)
    d, s = _shape(distance_m, threshold_m, min_distance_m)
    return (-gain * s / (d * d)) * np.asarray(unit_normal, dtype=float)


def guiding_force(
    distance_m: float,
    unit_normal: np.ndarray,
    v_p1: np.ndarray,
    *,
    gain: float,
    threshold_m: float,
    min_distance_m: float = MIN_DISTANCE_M,
) -> np.ndarray:
    r""":math:`F_g = \gamma (1/d - 1/d_{th})\, \omega\times(-D) / d^3
    = \gamma (1/d - 1/d_{th})\, V_{P_1\perp} / d` [N], (3,).

    Computed in the second (equal) form: no cross products, exact perpendicularity.

    Args:
        distance_m: :math:`d` [m] (clamped below to ``min_distance_m``).
        unit_normal: :math:`\hat n` from :math:`P_1` toward the fixture, (3,).
        v_p1: :math:`V_{P_1}`, velocity of the closest point [m/s], (3,).
        gain: :math:`\gamma \ge 0` [N·m·s].
        threshold_m: :math:`d_{th} > 0` [m].
        min_distance_m: Clamp of :math:`d` [m].
    """
    _check_law(gain, threshold_m, min_distance_m)
    d, s = _shape(distance_m, threshold_m, min_distance_m)
    n = np.asarray(unit_normal, dtype=float)
    v = np.asarray(v_p1, dtype=float)
    v_perp = v - (v @ n) * n
    return (gain * s / d) * v_perp


def lever_ratio(
    p_tip: np.ndarray,
    p_fulcrum: np.ndarray,
    p1: np.ndarray,
    *,
    min_lever_arm_m: float = MIN_LEVER_ARM_M,
) -> float:
    r""":math:`k = |PQ| / \max(|P_1 Q|, a_{min})`, at least 1.

    Args:
        p_tip: :math:`P`, the tip [m], (3,).
        p_fulcrum: :math:`Q`, the shaft point at the trocar [m], (3,).
        p1: :math:`P_1`, the closest point, on the segment :math:`QP` [m], (3,).
        min_lever_arm_m: :math:`a_{min} > 0` [m].
    """
    if not (math.isfinite(min_lever_arm_m) and min_lever_arm_m > 0.0):
        raise InvalidInputError(f"min_lever_arm_m must be > 0 [m], got {min_lever_arm_m!r}")
    p, q, p1 = (np.asarray(x, dtype=float) for x in (p_tip, p_fulcrum, p1))
    return _lever_ratio(p, q, p1, min_lever_arm_m)


@njit(cache=True)
def _lever_ratio(p, q, p1, min_arm):  # pragma: no cover  (compiled)
    """:func:`lever_ratio` on float arrays, numpy's arithmetic to the bit
    (:mod:`vfix._numpy_dot`; the clamps as Python's ``max``).
    """
    pq0, pq1, pq2 = p[0] - q[0], p[1] - q[1], p[2] - q[2]
    a0, a1, a2 = p1[0] - q[0], p1[1] - q[1], p1[2] - q[2]
    arm = math.sqrt(dot3(a0, a1, a2, a0, a1, a2))
    if min_arm > arm:
        arm = min_arm
    k = math.sqrt(dot3(pq0, pq1, pq2, pq0, pq1, pq2)) / arm
    return k if k > 1.0 else 1.0


@njit(cache=True)
def pair_forces_into(distance_m, n, p1, p_tip, p_fulcrum, v_tip, lam, gamma, threshold_m,
                     min_distance_m, min_arm_m, out):  # fmt: skip  # pragma: no cover
    """:func:`apf_forces` on validated float arrays, compiled for the control loop (the
    controller validates its parameters once): ``out`` (3, 3) = (repulsive, guiding,
    at_tip) [N]; returns :math:`k`. numpy's arithmetic to the bit (:mod:`vfix._numpy_dot`).
    """
    k = _lever_ratio(p_tip, p_fulcrum, p1, min_arm_m)
    d = distance_m if not min_distance_m > distance_m else min_distance_m
    s = 1.0 / d - 1.0 / threshold_m
    if s < 0.0:  # 0 at and beyond d_th
        s = 0.0
    c_r = -lam * s / (d * d)
    guided = gamma > 0.0 and s > 0.0
    c_g = gamma * s / d
    v0, v1, v2 = v_tip[0] / k, v_tip[1] / k, v_tip[2] / k  # V_P1
    along = dot3(v0, v1, v2, n[0], n[1], n[2])
    for a, v_a in enumerate((v0, v1, v2)):
        out[0, a] = c_r * n[a]
        out[1, a] = c_g * (v_a - along * n[a]) if guided else 0.0
        out[2, a] = (out[0, a] + out[1, a]) / k
    return k


def apf_forces(
    distance_m: float,
    unit_normal: np.ndarray,
    p1: np.ndarray,
    p_tip: np.ndarray,
    p_fulcrum: np.ndarray,
    v_tip: np.ndarray,
    *,
    repulsive_gain: float,
    guiding_gain: float,
    threshold_m: float,
    min_distance_m: float = MIN_DISTANCE_M,
    min_lever_arm_m: float = MIN_LEVER_ARM_M,
) -> APFForces:
    r"""Both forces on :math:`P_1` and their sum at the tip, :math:`(F_r + F_g)/k`.

    Args:
        distance_m: :math:`d = |P_1 S|` [m].
        unit_normal: :math:`\hat n = D/d`, from :math:`P_1` toward the fixture, (3,).
        p1: :math:`P_1` on the instrument axis [m], (3,).
        p_tip: :math:`P` [m], (3,).
        p_fulcrum: :math:`Q` [m], (3,).
        v_tip: :math:`V_{toolend}` [m/s], (3,); :math:`V_{P_1} = V_{tip}/k`.
        repulsive_gain: :math:`\lambda \ge 0` [N·m³].
        guiding_gain: :math:`\gamma \ge 0` [N·m·s]; 0 gives the repulsive-only law.
        threshold_m: :math:`d_{th} > 0` [m].
        min_distance_m: Clamp of :math:`d` [m].
        min_lever_arm_m: Clamp of :math:`|P_1 Q|` [m].
    """
    _check_law(repulsive_gain, threshold_m, min_distance_m)
    _check_law(guiding_gain, threshold_m, min_distance_m)
    if not (math.isfinite(min_lever_arm_m) and min_lever_arm_m > 0.0):
        raise InvalidInputError(f"min_lever_arm_m must be > 0 [m], got {min_lever_arm_m!r}")
    if math.isnan(distance_m):
        raise InvalidInputError("distance_m is NaN")
    p1, p_tip, p_fulcrum, n, v = (
        np.asarray(x, dtype=float) for x in (p1, p_tip, p_fulcrum, unit_normal, v_tip)
    )
    out = np.empty((3, 3))
    k = pair_forces_into(
        float(distance_m), n, p1, p_tip, p_fulcrum, v, repulsive_gain, guiding_gain,
        threshold_m, min_distance_m, min_lever_arm_m, out,
    )  # fmt: skip
    return APFForces(out[0], out[1], out[2], k, float(distance_m))
