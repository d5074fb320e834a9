"""What a scenario says about its simulated surgeon: the hand's parameters and its goals
(the hand itself, the dynamics, is :class:`vfix.sim.operator.Operator`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vfix._numbers import check_numbers, finite_vector
from vfix.errors import InvalidInputError
from vfix.scenarios.bounds import (
    MAX_GOAL_TIME_S,
    MAX_HAND_NOISE_N,
    MAX_MOTION_SCALE,
    MAX_OPERATOR_SPEED_M_S,
    MAX_TRACKING_GAIN_PER_S,
    MAX_TREMOR_FREQUENCY_HZ,
    MAX_TREMOR_M,
    range_text,
    within,
)

MODES = ("position", "velocity")
#: Upper bounds of :class:`OperatorParams` fields (:mod:`vfix.scenarios.bounds`): field,
#: largest value, unit. Finite huge values ran and reported numbers (a 1e300 m tremor).
_LIMITS = (
    ("motion_scale", MAX_MOTION_SCALE, ""),
    ("tracking_gain_per_s", MAX_TRACKING_GAIN_PER_S, "1/s"),
    ("max_speed_m_s", MAX_OPERATOR_SPEED_M_S, "m/s"),
    ("tremor_frequency_hz", MAX_TREMOR_FREQUENCY_HZ, "Hz"),
    ("tremor_amplitude_m", MAX_TREMOR_M, "m"),
    ("noise_force_n", MAX_HAND_NOISE_N, "N"),
)


@dataclass(frozen=True)
class Goal:
    """Where the surgeon wants the tip, and when.

    Attributes:
        position_m: Tip goal in the base frame [m], (3,).
        t_s: Time at which the intent set point arrives there [s] (task clock), at most
            1e5 (``bounds.MAX_GOAL_TIME_S``); after the task's end the set point stops
            short of it (a shortened run is the first part of the task).
    """

    position_m: np.ndarray
    t_s: float

    def __post_init__(self) -> None:
        p = finite_vector(self.position_m, "goal position_m")
        if not within(self.t_s, 0.0, MAX_GOAL_TIME_S):  # NaN, inf and bool too
            expected = range_text(0.0, MAX_GOAL_TIME_S, unit="s")
            raise InvalidInputError(f"goal t_s must be {expected}, got {self.t_s!r}")
        p.setflags(write=False)
        object.__setattr__(self, "position_m", p)
        object.__setattr__(self, "t_s", float(self.t_s))


@dataclass(frozen=True)
class OperatorParams:
    """Hand and teleoperation parameters.

    Attributes:
        mass_kg: Hand (plus master handle) mass [kg].
        damping_ns_per_m: Hand damping [N s/m].
        stiffness_n_per_m: Intent spring toward the set point [N/m].
        motion_scale: Tip displacement per hand displacement (sigma), at most 10.
        tracking_gain_per_s: Position-mode gain k_t [1/s], at most 1000.
        max_speed_m_s: Clamp of the commanded tip speed [m/s], at most 10.
        force_gain: Haptic force on the hand per newton the controller renders.
        tremor_amplitude_m: Tremor amplitude on the tip reference [m] (0: none), <= 0.01.
        tremor_frequency_hz: Tremor frequency [Hz], at most 100.
        noise_force_n: Standard deviation of white force noise on the hand [N], <= 100.
        mode: ``"position"`` or ``"velocity"`` (see the module docstring).
    """

    mass_kg: float = 0.5
    damping_ns_per_m: float = 8.0
    stiffness_n_per_m: float = 60.0
    motion_scale: float = 1.0
    tracking_gain_per_s: float = 10.0
    max_speed_m_s: float = 0.15
    force_gain: float = 1.0
    tremor_amplitude_m: float = 0.0
    tremor_frequency_hz: float = 10.0
    noise_force_n: float = 0.0
    mode: str = "position"

    def __post_init__(self) -> None:
        positive_fields = ("mass_kg", "stiffness_n_per_m", "motion_scale", "tracking_gain_per_s",
                           "max_speed_m_s", "tremor_frequency_hz")  # fmt: skip
        check_numbers(
            self,
            "operator",
            positive=positive_fields,
            non_negative=("damping_ns_per_m", "force_gain", "tremor_amplitude_m", "noise_force_n"),
        )
        for name, hi, unit in _LIMITS:
            positive = name in positive_fields
            if not within(getattr(self, name), 0.0, hi, lo_open=positive):
                expected = range_text(0.0, hi, lo_open=positive, unit=unit)
                raise InvalidInputError(
                    f"operator.{name} must be {expected}, got {getattr(self, name)!r}"
                )
        if self.mode not in MODES:
            raise InvalidInputError(f"operator mode must be one of {MODES}, got {self.mode!r}")


def hand_step_margin(params: OperatorParams, dt_s: float) -> float:
    r"""How far inside its stability region the hand's integration is at period ``dt_s``
    [s]: :math:`4m - (k\,dt^2 + 2b\,dt)` [kg], > 0 when stable.

    The hand (:func:`vfix.sim.operator._hand_step`) takes semi-implicit Euler steps,
    :math:`v' = v + dt\,(k(s - x) - b v)/m`, :math:`x' = x + dt\,v'`. With
    :math:`a = k\,dt^2/m` and :math:`c = b\,dt/m` the free response of
    :math:`(x, dt\,v)` is the matrix :math:`[[1 - a, 1 - c], [-a, 1 - c]]`, trace
    :math:`2 - a - c`, determinant :math:`1 - c`. By Jury's test no eigenvalue is
    outside the unit circle iff :math:`|1 - c| \le 1` and :math:`|2 - a - c| < 2 - c`,
    that is (for :math:`a > 0`, :math:`c \ge 0`) the one condition

    .. math::

        k\,dt^2 + 2\,b\,dt < 4\,m

    (undamped, :math:`b = 0`: :math:`dt < 2/\omega`, a bounded oscillation). Outside it
    the hand's state grows geometrically and the tip reference is inf/NaN within the run.
    """
    p = params
    return 4.0 * p.mass_kg - (p.stiffness_n_per_m * dt_s**2 + 2.0 * p.damping_ns_per_m * dt_s)
