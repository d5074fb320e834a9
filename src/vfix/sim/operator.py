r"""A simulated surgeon's hand on the master device.

The hand is a point mass with damping, pulled by the surgeon's intent, a spring toward a
set point that moves along minimum-jerk segments through the goals, and pushed by the
haptic force the controller renders (``ControlOutput.force``):

.. math::

    m \ddot x_h = k (s(t) - x_h) - b \dot x_h + g_f F + n(t)

All positions are in the robot base frame; the hand's position is mapped to a tip reference
with motion scaling, :math:`x_{ref} = p_0 + \sigma x_h`, and the commanded tip velocity is

.. math::

    v_{des} = \mathrm{clip}(k_t (x_{ref} + a(t) - p_{tip}), v_{max})   \quad (position mode)

    v_{des} = \mathrm{clip}(\sigma \dot x_h, v_{max})  \quad (velocity mode)

with :math:`a(t)` an optional tremor sinusoid (8-12 Hz in humans). The paper's shaky motion
under a purely repulsive force comes from the hand's inertia alone: the force bounces the
hand back, the intent spring pulls it in again. Everything random comes from ``seed``.
"""

from __future__ import annotations

import itertools
import math
from typing import Protocol

import numpy as np
from numba import njit

from vfix._bound_kernel import BoundKernels, bind_kernel, kernel_vector
from vfix._numbers import finite_vector
from vfix._numpy_dot import dot3
from vfix.errors import InvalidInputError
from vfix.scenarios.operator_spec import Goal, OperatorParams

__all__ = ["Goal", "Hand", "Operator", "OperatorParams"]  # the specs live with the scenario schema


_NO_NOISE = np.zeros(3)


@njit(cache=True)
def _hand_step(bound, k, s, force_n, noise, dt):  # pragma: no cover  (compiled)
    r"""One semi-implicit Euler step of the hand (module docstring) toward the set point
    :math:`w_k + (w_{k+1} - w_k)\,s` on segment ``k`` of the waypoints, ``x`` and ``v``
    in place. ``bound.args`` = (waypoints, x, v, (k, b, g_f, m)). Stable for
    :math:`k\,dt^2 / m \ll 1`.
    """
    waypoints, x, v, gains = bound.args
    stiffness, damping, force_gain, mass = gains
    for a in range(3):
        start = waypoints[k, a]
        set_point = start + (waypoints[k + 1, a] - start) * s
        f = stiffness * (set_point - x[a]) - damping * v[a]
        f += force_gain * force_n[a]
        f += noise[a]
        v[a] += f * (dt / mass)
        x[a] += v[a] * dt


@njit(cache=True)
def _reference_into(bound, tremor, out):  # pragma: no cover  (compiled)
    r"""``out`` = the tip reference :math:`p_0 + \sigma x` (+ the tremor vector times
    ``tremor``, its sine, when the hand trembles). ``bound.args`` = (p0, x, v, tremor_dir,
    (position_mode, trembles, motion_scale, tracking_gain, max_speed)).
    """
    p0, x, _, tremor_dir, (_, trembles, scale, _, _) = bound.args
    for a in range(3):
        out[a] = p0[a] + scale * x[a]
        if trembles:
            out[a] = out[a] + tremor_dir[a] * tremor


@njit(cache=True)
def _command_into(bound, tremor, p_tip, out):  # pragma: no cover  (compiled)
    """``out`` = the commanded tip velocity [m/s] (module docstring); numpy's dot product
    for the speed (:mod:`vfix._numpy_dot`). ``bound.args`` as :func:`_reference_into`'s.
    """
    _, _, v, _, (position_mode, _, scale, gain, max_speed) = bound.args
    if position_mode:
        _reference_into(bound, tremor, out)
        for a in range(3):
            out[a] = gain * (out[a] - p_tip[a])
    else:
        for a in range(3):
            out[a] = scale * v[a]
    speed = math.sqrt(dot3(out[0], out[1], out[2], out[0], out[1], out[2]))
    if speed > max_speed:
        factor = max_speed / speed
        for a in range(3):
            out[a] = out[a] * factor


def _min_jerk(tau: float) -> float:
    tau = min(max(tau, 0.0), 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)


class Hand(Protocol):
    """What drives the tip goal: the scripted :class:`~vfix.sim.operator.Operator`, or a
    live one (the viewer's handle). Called once per cycle: :meth:`command`, then
    :meth:`step`.
    """

    def command(self, t: float, p_tip: np.ndarray) -> np.ndarray:
        """Commanded tip velocity [m/s] (3,) for the measured tip ``p_tip`` [m] at ``t`` [s]."""

    def step(self, t: float, force_n: np.ndarray, dt: float) -> None:
        """Advance by ``dt`` [s] under the master force ``force_n`` [N] (3,)."""

    def tip_reference(self, t: float) -> np.ndarray:
        """Where the hand asks the tip to be at ``t`` [s] [m], (3,)."""


class Operator(BoundKernels):
    """The hand; call :meth:`command` then :meth:`step` once per cycle.

    Args:
        params: Hand parameters.
        goals: Goals in increasing time order (at least one).
        p_tip_start: Tip position when the task starts [m], (3,).
        seed: Seed of the tremor phase/direction and the force noise.
    """

    def __init__(
        self,
        params: OperatorParams,
        goals: tuple[Goal, ...] | list[Goal],
        p_tip_start: np.ndarray,
        *,
        seed: int,
    ) -> None:
        if not isinstance(params, OperatorParams):
            raise InvalidInputError(f"params must be OperatorParams, got {type(params).__name__}")
        goals = tuple(goals)
        if not goals or not all(isinstance(g, Goal) for g in goals):
            raise InvalidInputError(f"the operator needs at least one goal (Goals), got {goals!r}")
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise InvalidInputError(f"seed must be an int >= 0, got {seed!r}")
        times = [g.t_s for g in goals]
        if any(b < a for a, b in itertools.pairwise(times)):
            raise InvalidInputError(f"goal times must be non-decreasing [s], got {times}")
        self.params, self.goals = params, goals
        self.p0 = finite_vector(p_tip_start, "p_tip_start")
        # Set points in hand coordinates: the hand displacement that puts the tip at a goal.
        self._waypoints = np.array(
            [np.zeros(3)] + [(g.position_m - self.p0) / params.motion_scale for g in goals]
        )
        self._times = np.array([0.0, *times])
        rng = np.random.default_rng(seed)
        direction = rng.normal(size=3)
        self._tremor_dir = direction / np.linalg.norm(direction) * params.tremor_amplitude_m
        self._tremor_phase = float(rng.uniform(0.0, 2 * np.pi))
        self._rng = rng
        self._omega = 2 * np.pi * params.tremor_frequency_hz
        self.x = np.zeros(3)  # hand position [m] (hand coordinates, base-frame axes)
        self.v = np.zeros(3)  # hand velocity [m/s]
        self._segment = 0
        self._bind()

    _bound_names = ("_step", "_reference", "_command")

    def _bind(self) -> None:
        # x and v change in place only: the compiled steps hold them.
        p = self.params
        gains = (p.stiffness_n_per_m, p.damping_ns_per_m, p.force_gain, p.mass_kg)
        self._step = bind_kernel(
            _hand_step, (self._waypoints, self.x, self.v, gains), 0, 0.0, self.x, self.x, 0.0
        )
        settings = (
            p.mode == "position", p.tremor_amplitude_m > 0.0, p.motion_scale,
            p.tracking_gain_per_s, p.max_speed_m_s,
        )  # fmt: skip
        hand = (self.p0, self.x, self.v, self._tremor_dir, settings)
        self._reference = bind_kernel(_reference_into, hand, 0.0, self.x)
        self._command = bind_kernel(_command_into, hand, 0.0, self.x, self.x)

    @property
    def final_goal(self) -> np.ndarray:
        """The last goal's tip position [m]."""
        return self.goals[-1].position_m

    def set_point(self, t: float) -> np.ndarray:
        """The intent set point at time ``t`` [s] in hand coordinates [m]."""
        k, s = self._segment_at(t)
        a, b = self._waypoints[k], self._waypoints[k + 1]
        return a + (b - a) * s

    def _segment_at(self, t: float) -> tuple[int, float]:
        """The waypoint segment of time ``t`` [s] and the minimum-jerk progress along it."""
        times = self._times
        while self._segment < len(times) - 2 and t >= times[self._segment + 1]:
            self._segment += 1
        k = self._segment
        span = times[k + 1] - times[k]
        return k, 1.0 if span <= 0.0 else _min_jerk((t - times[k]) / span)

    def _tremor(self, t: float) -> float:
        """The tremor's sine at ``t`` [s] (numpy's, as the records were made with)."""
        if self.params.tremor_amplitude_m > 0.0:
            return float(np.sin(self._omega * t + self._tremor_phase))
        return 0.0

    def tip_reference(self, t: float) -> np.ndarray:
        """Where the hand asks the tip to be at time ``t`` [s] [m], tremor included."""
        out = np.empty(3)
        self._reference(self._tremor(t), out)
        return out

    def command(self, t: float, p_tip: np.ndarray) -> np.ndarray:
        """Commanded tip velocity [m/s] (3,) for the measured tip ``p_tip`` [m] at ``t``."""
        out = np.empty(3)
        self._command(self._tremor(t), kernel_vector(p_tip, 3, "p_tip"), out)
        return out

    def step(self, t: float, force_n: np.ndarray, dt: float) -> None:
        """Advance the hand by ``dt`` [s] under the haptic force ``force_n`` [N] (3,)."""
        p = self.params
        noise = (
            self._rng.normal(scale=p.noise_force_n, size=3) if p.noise_force_n > 0.0 else _NO_NOISE
        )
        k, s = self._segment_at(t)
        self._step(k, s, kernel_vector(force_n, 3, "force_n"), noise, float(dt))
