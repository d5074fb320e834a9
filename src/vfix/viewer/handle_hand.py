"""The viewer's draggable handle as the surgeon's hand (the tip goal of live teleoperation)."""

from __future__ import annotations

import numpy as np


class HandleHand:
    r"""The viewer's handle as the surgeon's hand, in position mode: the commanded tip
    velocity is :math:`v = \mathrm{clip}(k_t (g - p_{tip}), v_{max})` toward the handle's
    position :math:`g` [m] (the scenario's ``tracking_gain_per_s`` and ``max_speed_m_s``).
    The handle is held by a person, not simulated: the master force is shown, not applied.
    """

    def __init__(self, goal_m: np.ndarray, gain_per_s: float, max_speed_m_s: float) -> None:
        self.goal_m = np.array(goal_m, dtype=float)
        self.gain_per_s, self.max_speed_m_s = float(gain_per_s), float(max_speed_m_s)

    def command(self, t: float, p_tip: np.ndarray) -> np.ndarray:
        """Commanded tip velocity [m/s] (3,) toward the handle."""
        v = self.gain_per_s * (self.goal_m - p_tip)
        speed = float(np.sqrt(v @ v))
        return v * (self.max_speed_m_s / speed) if speed > self.max_speed_m_s else v

    def step(self, t: float, force_n: np.ndarray, dt: float) -> None:
        """Nothing to integrate: the person holding the handle is the dynamics."""

    def tip_reference(self, t: float) -> np.ndarray:
        """The handle's position [m]."""
        return self.goal_m
