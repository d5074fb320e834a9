r"""Stale operator commands: hold the arm when the master stops talking.

On a real console the master device and the control loop run apart: the master writes
its latest command (tip velocity, roll rate) whenever it has one, the 1 kHz loop reads
it. If the master thread stalls, its link drops or its clock stops, the last command must
not be replayed forever. :class:`CommandWatchdog` wraps any
:class:`~vfix.control.Controller`:

* :meth:`CommandWatchdog.command` stores a command with its time stamp;
* :meth:`CommandWatchdog.step` runs the controller on the latest command while its age
  :math:`a = t_{now} - t_{cmd}` satisfies :math:`0 \le a \le` ``timeout_s``; otherwise
  (no command yet, too old, stamped in the future, or a NaN time) it returns the
  controller's controlled stop (:meth:`~vfix.control.Controller.hold`: the last command
  decelerated to rest, zero force) with status ``HOLD`` and a message giving the age.

When fresh commands return, the controller goes on from the stop's last command, so its
own rate limit ramps the motion up again instead of resuming the stale velocity.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from vfix.control.controller import Controller, ControlOutput
from vfix.errors import InvalidInputError


class CommandWatchdog:
    """A controller that holds when the operator's command is stale.

    Args:
        controller: The controller to guard.
        timeout_s: Oldest accepted command [s], > 0 (a few master periods; default 50 ms).
        clock: Monotonic clock [s] used when no time is passed to :meth:`command` or
            :meth:`step` (pass one clock, e.g. the simulation's, for both).

    Attributes:
        stale_cycles: Number of steps that held because of a stale or missing command.

    Raises:
        InvalidInputError: ``controller`` is not a Controller, or a bad timeout.
    """

    def __init__(
        self,
        controller: Controller,
        *,
        timeout_s: float = 0.05,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not isinstance(controller, Controller):
            raise InvalidInputError(
                f"controller must be a vfix Controller, got {type(controller).__name__}"
            )
        ok = isinstance(timeout_s, int | float) and not isinstance(timeout_s, bool)
        if not (ok and math.isfinite(timeout_s) and timeout_s > 0):
            raise InvalidInputError(f"timeout_s must be a finite number > 0 [s], got {timeout_s!r}")
        if not callable(clock):
            raise InvalidInputError(f"clock must be callable, got {clock!r}")
        self.controller = controller
        self.timeout_s = float(timeout_s)
        self.clock = clock
        self.stale_cycles = 0
        self._v_des: np.ndarray | None = None
        self._roll_rate = 0.0
        self._t_command = -math.inf

    def command(
        self, v_des: np.ndarray, roll_rate: float = 0.0, *, t_s: float | None = None
    ) -> None:
        """Store the operator's latest command (validated by the controller at the step).

        Args:
            v_des: Desired tip velocity [m/s], (3,).
            roll_rate: Desired roll rate about the shaft [rad/s].
            t_s: When it was issued [s] on the watchdog's clock; None: now.
        """
        self._v_des = v_des
        self._roll_rate = roll_rate
        self._t_command = self.clock() if t_s is None else t_s

    def step(self, q: np.ndarray, dt: float, *, now_s: float | None = None) -> ControlOutput:
        """One cycle on the latest command, or a hold if it is stale.

        Args:
            q: Measured joints [rad], (nq,).
            dt: Cycle period [s].
            now_s: The current time [s] on the watchdog's clock; None: ``clock()``.

        Returns:
            The controller's output, or its controlled stop (``HOLD``) naming the
            command's age.
        """
        now = self.clock() if now_s is None else now_s
        try:
            age = float(now) - float(self._t_command)
        except (TypeError, ValueError):
            age = math.nan
        if self._v_des is not None and 0.0 <= age <= self.timeout_s:  # False for NaN
            return self.controller.step(q, self._v_des, dt, self._roll_rate)
        self.stale_cycles += 1
        if self._v_des is None:
            message = "no operator command yet: holding"
        elif age < 0.0:
            message = f"operator command stamped {-age * 1e3:.1f} ms in the future: holding"
        else:  # too old, or a NaN time
            message = (
                f"operator command stale (age {age * 1e3:.1f} ms > timeout "
                f"{self.timeout_s * 1e3:.1f} ms): holding"
            )
        return self.controller.hold(message, dt)
