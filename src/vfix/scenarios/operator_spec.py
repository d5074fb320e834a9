"""What a scenario says about its simulated surgeon: the hand's parameters and its goals
(the hand itself, the dynamics, is :class:`vfix.sim.operator.Operator`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vfix._numbers import check_numbers, finite_vector, is_real
from vfix.errors import InvalidInputError

MODES = ("position", "velocity")


@dataclass(frozen=True)
class Goal:
    """Where the surgeon wants the tip, and when.

    Attributes:
        position_m: Tip goal in the base frame [m], (3,).
        t_s: Time at which the intent set point arrives there [s] (task clock).
    """

    position_m: np.ndarray
    t_s: float

    def __post_init__(self) -> None:
        p = finite_vector(self.position_m, "goal position_m")
        if not (is_real(self.t_s) and np.isfinite(self.t_s) and self.t_s >= 0):
            raise InvalidInputError(f"goal t_s must be >= 0 [s], got {self.t_s!r}")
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
        motion_scale: Tip displacement per hand displacement (sigma).
        tracking_gain_per_s: Position-mode gain k_t [1/s].
        max_speed_m_s: Clamp of the commanded tip speed [m/s].
        force_gain: Haptic force on the hand per newton the controller renders.
        tremor_amplitude_m: Tremor amplitude on the tip reference [m] (0: none).
        tremor_frequency_hz: Tremor frequency [Hz].
        noise_force_n: Standard deviation of white force noise on the hand [N].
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
        positive = ("mass_kg", "stiffness_n_per_m", "motion_scale", "tracking_gain_per_s")
        check_numbers(
            self,
            "operator",
            positive=(*positive, "max_speed_m_s", "tremor_frequency_hz"),
            non_negative=("damping_ns_per_m", "force_gain", "tremor_amplitude_m", "noise_force_n"),
        )
        if self.mode not in MODES:
            raise InvalidInputError(f"operator mode must be one of {MODES}, got {self.mode!r}")
