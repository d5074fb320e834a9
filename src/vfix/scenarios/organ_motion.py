r"""How an organ moves: breathing, a pulse, or a recorded trajectory.

Every motion is the organ's rigid displacement from the pose its scenario gives (the
*rest* pose, end of exhale), as a :class:`~vfix.fixtures.FixtureMotion`: a point
:math:`x` of the organ at rest is at :math:`R(t)(x - c) + c + D(t)` at time :math:`t`,
with :math:`c` the rotation's pivot. A fixture built from marks made at rest moves the
same way.

**Breathing** (``kind = "breathing"``): the asymmetric profile of Lujan et al. (Med.
Phys. 1999), the organ lingers at exhale and passes through inhale quickly,

.. math::

    s(t) = \sin^{2n}(\pi f t + \varphi), \qquad D(t) = A\, s(t)\, \hat u, \qquad
    \theta(t) = \theta_{max}\, s(t)

along the unit direction :math:`\hat u` (amplitude :math:`A`, frequency :math:`f`,
phase :math:`\varphi`, :math:`n` = ``profile_power``, 2 or 3 for breathing), rotating
by :math:`\theta(t)` about ``axis`` through ``pivot_m``. **Pulse** (``kind = "pulse"``):
the same with :math:`n = 1` (a raised sine), small and fast (a vessel at ~1.2 Hz).
(Lujan's :math:`z_0 - b\cos^{2n}`, shifted half a period so that the organ is at rest at
:math:`t = 0`.) The twist is exact: :math:`\dot s = 2n \pi f \sin^{2n-1}(x) \cos(x)`,
:math:`\omega = \dot\theta \hat a`, and the velocity of the frame point :math:`t =
c - R c + D` is :math:`v = \dot D - \omega \times (R c)`.

**Trajectory** (``kind = "trajectory"``): samples (time [s], position [m], unit quaternion
w, x, y, z) of the displacement, linearly interpolated (positions) and slerped
(rotations), held at the ends; the twist is the sample interval's constant velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from vfix._numbers import check_numbers
from vfix.errors import ScenarioError
from vfix.fixtures import AT_REST, FixtureMotion
from vfix.scenarios.bounds import MAX_OFFSET_M, MAX_PHASE_RAD, MAX_POSITION_M, check_range

MOTION_KINDS = ("breathing", "pulse", "trajectory")
#: A trajectory step's rotation angle [rad] from which its axis is read off the relative
#: quaternion: :math:`R - R^T` is :math:`2 \sin\theta` times it, so its direction error
#: is about 1e-16 / (pi - angle) rad; below this the older reading (kept, so that the
#: motions of existing trajectories keep their bits) is exact to 1e-13 rad.
_NEAR_HALF_TURN_RAD = math.pi - 1e-3


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` [rad] about the unit ``axis`` (Rodrigues)."""
    K = _skew(axis)
    return _rotation(K, K @ K, angle)


def _rotation(K: np.ndarray, KK: np.ndarray, angle: float) -> np.ndarray:
    """:func:`_rodrigues` of ``angle`` [rad] for the axis's ``K`` and ``K @ K``."""
    return _rodrigues(K, KK, math.sin(angle), 1.0 - math.cos(angle))


def _skew(axis: np.ndarray) -> np.ndarray:
    r""":math:`[a]_\times`, the cross-product matrix of the 3-vector ``axis``."""
    x, y, z = axis
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


@njit(cache=True)
def _rodrigues(K, KK, sin_angle, one_minus_cos):  # pragma: no cover  (compiled)
    r""":math:`I + \sin\theta\, K + (1 - \cos\theta) K^2`, each entry summed in numpy's
    order (so the same bits as the three-array expression); compiled because a breathing
    organ's rotation is built every cycle.
    """
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = ((1.0 if i == j else 0.0) + sin_angle * K[i, j]) + one_minus_cos * KK[i, j]
    return out


def _unit(v, what: str) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    norm = float(np.linalg.norm(v)) if v.shape == (3,) else 0.0
    if not (norm > 0 and np.all(np.isfinite(v))):
        raise ScenarioError(f"organ motion: {what} must be 3 finite numbers, not all 0")
    # Already unit (as written back by the writer): kept, so files round-trip exactly.
    return v if abs(norm - 1.0) < 1e-12 else v / norm


@dataclass(frozen=True)
class OrganMotionDef:
    r"""An organ's motion (module docstring).

    Attributes:
        kind: One of :data:`MOTION_KINDS`.
        direction: Unit direction of the displacement (breathing, pulse), base frame.
        amplitude_m: Peak displacement :math:`A` [m], in [0, 1] (``bounds.MAX_OFFSET_M``).
        frequency_hz: :math:`f` [Hz] (breathing 0.2-0.3, a pulse ~1.2).
        phase_rad: :math:`\varphi` [rad] (0: at rest at t = 0), within :math:`\pm 2\pi`.
        profile_power: :math:`n` of the profile (breathing 2-3; a pulse is 1).
        axis: Unit rotation axis; ``angle_rad`` :math:`\theta_{max}` [rad] (0: none).
        pivot_m: The rotation's pivot [m], base frame, coordinates within +-100 m.
        samples: (N, 8) rows (t, x, y, z, qw, qx, qy, qz) of a trajectory, times
            increasing, positions (displacements) within +-1 m.
        latency_s: Delay of the pose the controller receives (a tracking system's) [s].
        noise_m: Standard deviation of the position noise on that pose [m], <= 1.

    Raises:
        ScenarioError: A value out of range (named).
    """

    kind: str
    direction: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 1.0)
    amplitude_m: float = 0.0
    frequency_hz: float = 0.25
    phase_rad: float = 0.0
    profile_power: int = 2
    axis: tuple[float, float, float] | np.ndarray = (1.0, 0.0, 0.0)
    angle_rad: float = 0.0
    pivot_m: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0)
    samples: np.ndarray | None = None
    latency_s: float = 0.0
    noise_m: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in MOTION_KINDS:
            raise ScenarioError(
                f"organ motion: kind must be one of {MOTION_KINDS}, got {self.kind!r}"
            )
        object.__setattr__(self, "direction", _unit(self.direction, "direction"))
        object.__setattr__(self, "axis", _unit(self.axis, "axis"))
        pivot = np.asarray(self.pivot_m, dtype=float)
        if pivot.shape != (3,) or not np.all(np.abs(pivot) <= MAX_POSITION_M):  # NaN too
            raise ScenarioError(
                f"organ motion: pivot_m must be 3 numbers in [-{MAX_POSITION_M:g}, "
                f"{MAX_POSITION_M:g}] [m], got {self.pivot_m!r}"
            )
        object.__setattr__(self, "pivot_m", pivot)
        non_negative = ("amplitude_m", "latency_s", "noise_m")
        check_numbers(self, "organ motion", non_negative=non_negative, error=ScenarioError)
        # Bounded displacements: 1e300 m runs, with NaN distances (2 * 1e300 overflows).
        for name in ("amplitude_m", "noise_m"):
            check_range(getattr(self, name), f"organ motion: {name}", 0.0, MAX_OFFSET_M, unit="m")
        check_range(self.phase_rad, "organ motion: phase_rad", -MAX_PHASE_RAD, MAX_PHASE_RAD)
        if not (isinstance(self.frequency_hz, int | float) and 0 < self.frequency_hz <= 50):
            raise ScenarioError(
                f"organ motion: frequency_hz must be in (0, 50], got {self.frequency_hz!r}"
            )
        if self.kind == "pulse":
            object.__setattr__(self, "profile_power", 1)
        if not (isinstance(self.profile_power, int) and 1 <= self.profile_power <= 5):
            raise ScenarioError(
                f"organ motion: profile_power must be an int in [1, 5], got {self.profile_power!r}"
            )
        if not (math.isfinite(self.angle_rad) and abs(self.angle_rad) <= math.pi / 4):
            raise ScenarioError(
                f"organ motion: angle_rad must be within +-pi/4, got {self.angle_rad!r}"
            )
        if self.kind == "trajectory":
            self._check_samples()
        K = _skew(self.axis)  # the breathing rotation's fixed axis: K^2 once, not each cycle
        object.__setattr__(self, "_K", K)
        object.__setattr__(self, "_KK", K @ K)

    def _check_samples(self) -> None:
        s = None if self.samples is None else np.asarray(self.samples, dtype=float)
        if s is None or s.ndim != 2 or s.shape[1] != 8 or len(s) < 2 or not np.all(np.isfinite(s)):
            raise ScenarioError(
                "organ motion: a trajectory needs >= 2 finite rows (t, x, y, z, qw, qx, qy, qz)"
            )
        if np.any(np.diff(s[:, 0]) <= 0):
            raise ScenarioError("organ motion: trajectory times must increase")
        if not np.all(np.abs(s[:, 1:4]) <= MAX_OFFSET_M):
            raise ScenarioError(
                f"organ motion: samples: the positions (x, y, z) must be in [-{MAX_OFFSET_M:g}, "
                f"{MAX_OFFSET_M:g}] [m] (a displacement from rest), got up to "
                f"{np.abs(s[:, 1:4]).max():g}"
            )
        norms = np.linalg.norm(s[:, 4:], axis=1)
        if np.any(np.abs(norms - 1.0) > 1e-6):
            raise ScenarioError("organ motion: trajectory quaternions must be unit (w, x, y, z)")
        object.__setattr__(self, "samples", s)

    @property
    def reach_m(self) -> float:
        """Upper bound of how far any point within 1 m of the pivot moves [m]."""
        if self.kind == "trajectory":
            q = self.samples[:, 4:]
            angle = 2 * np.arccos(np.clip(np.abs(q[:, 0]), 0, 1)).max()
            return float(np.linalg.norm(self.samples[:, 1:4], axis=1).max() + angle)
        return self.amplitude_m + abs(self.angle_rad)

    def motion_at(self, t: float) -> FixtureMotion:
        """The displacement from rest and its twist at time ``t`` [s]."""
        if self.kind == "trajectory":
            return self._trajectory_at(t)
        n, w = self.profile_power, math.pi * self.frequency_hz
        x = w * t + self.phase_rad
        c, s_ = math.cos(x), math.sin(x)
        s = s_ ** (2 * n)
        s_dot = 2 * n * w * s_ ** (2 * n - 1) * c
        R = _rotation(self._K, self._KK, self.angle_rad * s)
        D, D_dot = self.amplitude_m * s * self.direction, self.amplitude_m * s_dot * self.direction
        omega = self.angle_rad * s_dot * self.axis
        Rc = R @ self.pivot_m
        if self.amplitude_m == 0.0 and self.angle_rad == 0.0:
            return AT_REST
        return FixtureMotion(R, self.pivot_m - Rc + D, D_dot - _cross(omega, Rc), omega)

    def _trajectory_at(self, t: float) -> FixtureMotion:
        s = self.samples
        if t <= s[0, 0] or t >= s[-1, 0]:
            row = s[0] if t <= s[0, 0] else s[-1]
            return FixtureMotion(_quat_matrix(row[4:]), row[1:4])
        k = int(np.searchsorted(s[:, 0], t, side="right")) - 1
        a, b = s[k], s[k + 1]
        span = b[0] - a[0]
        u = (t - a[0]) / span
        qa, qb = a[4:], b[4:] if a[4:] @ b[4:] >= 0 else -b[4:]
        angle = 2 * math.acos(min(1.0, abs(float(qa @ qb))))
        if angle < _NEAR_HALF_TURN_RAD:
            rel = _quat_matrix(qb) @ _quat_matrix(qa).T  # a to b, in the base frame
            axis = _rotation_axis(rel)
        else:  # R - R^T (sin angle) vanishes at a half turn: the quaternion's does not
            axis = _relative_quat_axis(qa, qb)
        R = axis_angle(axis, u * angle) @ _quat_matrix(qa)
        p = a[1:4] + u * (b[1:4] - a[1:4])
        omega = axis * angle / span
        # the frame point t is the displacement itself here (no pivot)
        return FixtureMotion(R, p, (b[1:4] - a[1:4]) / span, omega)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross(a, b)`` of two 3-vectors, the same products and differences in the same
    order (so the same bits), without its ~25 µs of axis handling.
    """
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _relative_quat_axis(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    r"""Unit axis of the rotation from ``qa`` to ``qb`` (w, x, y, z; :math:`q_a \cdot q_b
    \ge 0`) in the base frame: the vector part of :math:`q_b q_a^*`, of norm
    :math:`\sin(\theta/2)`, about 1 near a half turn (so exact to rounding there).
    """
    wa, va = qa[0], -qa[1:]
    wb, vb = qb[0], qb[1:]
    v = wb * va + wa * vb + np.cross(vb, va)
    return v / np.linalg.norm(v)


def _rotation_axis(R: np.ndarray) -> np.ndarray:
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    norm = np.linalg.norm(v)
    return v / norm if norm > 1e-12 else np.array([1.0, 0.0, 0.0])
