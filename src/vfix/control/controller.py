"""The one interface every motion-constraint controller offers.

A controller is built from the robot, the :class:`~vfix.fixtures.FixtureSet` and the
trocar (RCM) point. Each cycle :meth:`Controller.step` takes the measured joints and the
operator's command and returns joint velocities, the force for the master device, a
status and diagnostics. ``step`` never raises and never returns NaN: bad input or an
internal failure ends in a documented safe state, reported in the status.

Safe states. Every hold is a *controlled stop* (IEC 60204-1 category 2): the previous
command, scaled down by at most ``stop_decel_rad_s2 * dt`` per joint and cycle, to rest
(:func:`~vfix.control.constraints.braking.stop_command`), never a dead stop from speed:

==============================  ===================  ========================================
fault                           status               what happens
==============================  ===================  ========================================
NaN/inf, wrong shape, dt <= 0   ``INVALID_INPUT``    stop this cycle
joints beyond their limits by   ``INVALID_INPUT``    stop (an implausible measurement or an
> ``joint_limit_tolerance_rad``                      arm moved by hand: jog it back, nothing
                                                     moves it automatically); inside the
                                                     tolerance the limit dampers steer it back
exception inside the controller ``HOLD``             stop, then :meth:`reset` (restart from
                                                     the stop's command)
non-finite command computed     ``HOLD``             stop, then :meth:`reset`
QP infeasible                   ``COMFORT_RELAXED``  the QP filter's own fallbacks: without
                                / ``RCM_RELAXED`` /  its comfort rows; the RCM as a heavy
                                ``HOLD_INFEASIBLE``  cost within the rate limit; else stop,
                                                     naming the rows
QP solver did not converge      ``HOLD_SOLVER``      stop (iterations are bounded)
a capsule inside a fixture's     ``RECOVERING``       the QP filter's command, which moves it
safety distance (a fixture                           out within the rate limit; the message
added onto the arm), the shaft                       names the pair, or the distance to the
off the trocar by more than                          trocar
``rcm_fallback_max_m``
step slower than ``budget_s``   unchanged            the (late but valid) command is used and
                                                     ``diagnostics.overrun`` set; after
                                                     ``max_consecutive_overruns`` in a row:
                                                     ``HOLD`` and :meth:`reset`
stale operator command          ``HOLD``             :class:`~vfix.control.watchdog.CommandWatchdog`
==============================  ===================  ========================================

Why a single late command is used rather than dropped: it satisfies every constraint for
the state it was computed from, whereas an unplanned stop on a timing hiccup is itself a
jerk on the arm; a loop that stays late no longer tracks the state it constrains, so it
stops. After a reset the controller's rate limit (if it has one) starts from the command
it last sent, or from the measured velocity passed to :meth:`Controller.reset`.
"""

from __future__ import annotations

import dataclasses
import time
from abc import ABC, abstractmethod

import numpy as np

from vfix._bound_kernel import bind_kernel, caller_array
from vfix._log import logger
from vfix._numbers import finite_vector, is_count, is_finite_real
from vfix.control.constraints.braking import stop_command
from vfix.control.control_output import ControlDiagnostics, ControlOutput, ControlStatus
from vfix.control.step_input import NOT_FINITE, OUT_OF_RANGE, all_finite, input_check
from vfix.errors import ControllerError, InvalidInputError
from vfix.fixtures import FixtureSet
from vfix.robot import RobotModel

#: Default tolerance on the measured joints beyond their limits [rad] (encoder noise, a
#: servo overshoot); farther out the measurement is rejected.
JOINT_LIMIT_TOLERANCE_RAD = 0.01
#: Default deceleration of a controlled stop [rad/s^2] (the QP filter uses its own rate
#: limit, 15 by default): within the Panda's published 7.5-20 rad/s^2.
STOP_DECEL_RAD_S2 = 15.0
#: Period assumed for a stop when the cycle's own ``dt`` is invalid [s].
_DEFAULT_DT_S = 1e-3


_REAL = (int, float, np.integer, np.floating)  # a str or None period is no number


def checked_params(params: object | None, params_type: type, controller: str) -> object:
    """``params``, or ``params_type()`` for None.

    Raises:
        InvalidInputError: ``params`` is another type (another controller's parameters
            would be read field by field and fail, or run with the wrong values).
    """
    if params is None:
        return params_type()
    if not isinstance(params, params_type):
        raise InvalidInputError(
            f"controller {controller!r}: params must be a {params_type.__name__}, got "
            f"{type(params).__name__}; build one with {params_type.__name__}(...) or pass "
            "its fields to make_controller"
        )
    return params


class Controller(ABC):
    r"""Base class: validation and the never-raise guarantee around :meth:`_step`.

    Args:
        robot: The arm's kinematic model.
        fixtures: The live fixture set (changes are picked up on the next step).
        trocar_in_base: Trocar (RCM) point in the base frame [m], (3,).
        params: The controller's parameters, a :attr:`params_type` (None: its defaults).

    Attributes:
        params: The parameters it runs with (fixed: its rows and kernels are built from
            them; a new set needs a new controller).
        joint_limit_tolerance_rad: Measured joints farther than this outside their limits
            [rad] are rejected (``INVALID_INPUT``); see :meth:`set_joint_limit_tolerance`.
        budget_s: Time budget of one step [s], or None (no check); see :meth:`set_budget`.
        max_consecutive_overruns: Overruns in a row after which the controller holds.
        overruns: Number of steps that exceeded ``budget_s`` since construction.
        stop_decel_rad_s2: Deceleration of a controlled stop [rad/s^2].
        rate_limit_rad_s2: The controller's own bound on
            :math:`|\dot q_k - \dot q_{k-1}| / dt` [rad/s^2], or None if it has none.
        qdot_prev: The last command :meth:`step` returned [rad/s], (nq,): the
            controller's own buffer, which its compiled kernels read; assigning to it
            copies in, checked as :meth:`reset`'s ``qdot``.
    """

    rate_limit_rad_s2: float | None = None

    name: str = "controller"
    #: The parameters' dataclass (each controller its own).
    params_type: type

    def __init__(
        self,
        robot: RobotModel,
        fixtures: FixtureSet,
        trocar_in_base: np.ndarray,
        params: object | None = None,
    ) -> None:
        self._params = checked_params(params, self.params_type, self.name)
        if not isinstance(robot, RobotModel):
            raise InvalidInputError(f"robot must be a RobotModel, got {type(robot).__name__}")
        trocar = finite_vector(trocar_in_base, "trocar_in_base")
        if not isinstance(fixtures, FixtureSet):
            raise InvalidInputError(f"fixtures must be a FixtureSet, got {type(fixtures).__name__}")
        around = [f.name for f in fixtures if f.contains(trocar[None])[0]]
        if around:
            raise InvalidInputError(
                f"fixture {around[0]!r} contains the trocar {trocar.tolist()} m: the instrument "
                "could never leave it; mark it again, or lower its inflation or margin"
            )
        self.robot = robot
        self.fixtures = fixtures
        self.trocar_in_base = trocar
        self._zero_f = np.zeros(3)
        self.budget_s: float | None = None
        self.max_consecutive_overruns = 3
        self.overruns = 0
        self._late = 0  # overruns in a row
        self._stop_decel_rad_s2 = STOP_DECEL_RAD_S2
        self._qdot_prev = np.zeros(robot.nq)
        self._dt = _DEFAULT_DT_S
        self.set_joint_limit_tolerance(JOINT_LIMIT_TOLERANCE_RAD)
        # Load the output check's compiled code now, not in the first cycle.
        all_finite(self._qdot_prev, self._zero_f)

    def __reduce_ex__(self, protocol: object) -> object:
        # pickle, copy.copy and copy.deepcopy all come here: a copy would share (or lose)
        # the buffers the compiled kernels are bound to, and step the original's memory.
        raise ControllerError(
            f"a {self.name!r} controller cannot be copied or pickled (its compiled kernels "
            "are bound to its own buffers): build one in each process with make_controller"
        )

    @property
    def params(self):
        """The parameters it runs with; assigning raises :class:`InvalidInputError`."""
        return self._params

    @params.setter
    def params(self, _: object) -> None:
        raise InvalidInputError(
            f"{self.name}: params are fixed when the controller is built (its rows and "
            "compiled kernels come from them): build a new one, make_controller(..., params=...)"
        )

    @property
    def qdot_prev(self) -> np.ndarray:
        """The last command [rad/s], (nq,); assigning copies in, checked as in :meth:`reset`."""
        return self._qdot_prev

    @qdot_prev.setter
    def qdot_prev(self, qdot: object) -> None:
        self._set_rate(qdot)

    @property
    def stop_decel_rad_s2(self) -> float:
        """Deceleration of a controlled stop [rad/s^2]; a finite number > 0."""
        return self._stop_decel_rad_s2

    @stop_decel_rad_s2.setter
    def stop_decel_rad_s2(self, decel: object) -> None:
        if not (is_finite_real(decel) and decel > 0):
            raise InvalidInputError(
                f"stop_decel_rad_s2 must be a finite number > 0 [rad/s^2], got {decel!r}"
            )
        self._stop_decel_rad_s2 = float(decel)

    def set_joint_limit_tolerance(self, tolerance_rad: float) -> None:
        """Accept measured joints up to ``tolerance_rad`` [rad] (>= 0) beyond their limits.

        Raises:
            InvalidInputError: Not a finite number >= 0.
        """
        if not (is_finite_real(tolerance_rad) and tolerance_rad >= 0):
            raise InvalidInputError(
                f"joint_limit_tolerance_rad must be >= 0 [rad], got {tolerance_rad!r}"
            )
        self.joint_limit_tolerance_rad = float(tolerance_rad)
        self._q_low = self.robot.q_lower - tolerance_rad
        self._q_high = self.robot.q_upper + tolerance_rad
        self._input_check = bind_kernel(
            input_check, (self._q_low, self._q_high), self._qdot_prev, self._zero_f, 1e-3, 0.0
        )

    def set_budget(self, budget_s: float | None, max_consecutive_overruns: int = 3) -> None:
        """Check every step against a time budget (see the module docstring).

        Args:
            budget_s: Budget of one step [s] (> 0), or None to stop checking.
            max_consecutive_overruns: Overruns in a row (>= 1) after which it holds.

        Raises:
            InvalidInputError: A budget that is not a finite number > 0, or a count < 1.
        """
        if budget_s is not None and (not is_finite_real(budget_s) or not budget_s > 0):
            raise InvalidInputError(f"budget_s must be a finite number > 0 [s], got {budget_s!r}")
        count = max_consecutive_overruns
        if not is_count(count) or count < 1:
            raise InvalidInputError(f"max_consecutive_overruns must be an int >= 1, got {count!r}")
        self.budget_s = None if budget_s is None else float(budget_s)
        self.max_consecutive_overruns = int(count)
        self._late = 0

    def step(
        self, q: np.ndarray, v_des: np.ndarray, dt: float, roll_rate: float = 0.0
    ) -> ControlOutput:
        """One control cycle.

        Args:
            q: Measured joint positions [rad], (nq,).
            v_des: Desired tip velocity in the base frame [m/s], (3,).
            dt: Cycle period [s], > 0.
            roll_rate: Desired rotation rate about the shaft [rad/s].

        Returns:
            The command; on bad input or internal failure a controlled stop.
        """
        out = self._checked_step(q, v_des, dt, roll_rate)
        np.copyto(self._qdot_prev, out.qdot)
        return out

    def _checked_step(self, q, v_des, dt, roll_rate) -> ControlOutput:
        t0 = time.perf_counter_ns()
        try:
            q, v_des = caller_array(q), caller_array(v_des)
            shaped = (
                q.shape == (self.robot.nq,)
                and v_des.shape == (3,)
                and isinstance(dt, _REAL)
                and isinstance(roll_rate, _REAL)
                and not isinstance(dt, bool)  # True is no period of 1 s, nor a rate of 1 rad/s
                and not isinstance(roll_rate, bool)
            )
            dt, roll_rate = float(dt), float(roll_rate)
        except (TypeError, ValueError):  # strings, None, ragged lists
            shaped = False
        check = self._input_check(q, v_des, dt, roll_rate) if shaped else NOT_FINITE
        if check == NOT_FINITE:
            return self._hold(ControlStatus.INVALID_INPUT, "non-finite or mis-shaped input", t0)
        self._dt = dt
        if check == OUT_OF_RANGE:
            return self._hold(ControlStatus.INVALID_INPUT, self._limit_message(q), t0)
        try:
            out = self._step(q, v_des, dt, roll_rate, t0)
        except Exception as e:  # the control loop must never see an exception
            logger.exception("%s: step failed, holding", self.name)
            return self._hold_and_reset(q, f"internal error: {e}", t0)
        if not all_finite(out.qdot, out.force):
            return self._hold_and_reset(q, "non-finite command computed", t0)
        if self.budget_s is not None:
            return self._check_budget(q, out, t0)
        return out

    def _check_budget(self, q: np.ndarray, out: ControlOutput, t0: int) -> ControlOutput:
        elapsed_s = (time.perf_counter_ns() - t0) / 1e9
        if elapsed_s <= self.budget_s:
            self._late = 0
            return out
        self.overruns += 1
        self._late += 1
        if self._late >= self.max_consecutive_overruns:
            message = (
                f"{self._late} steps in a row over the budget ({elapsed_s * 1e6:.0f} µs > "
                f"{self.budget_s * 1e6:.0f} µs): holding"
            )
            return _flag_overrun(self._hold_and_reset(q, message, t0))
        return _flag_overrun(out)

    def _limit_message(self, q: np.ndarray) -> str:
        j = next(j for j in range(q.size) if not self._q_low[j] <= q[j] <= self._q_high[j])
        return (
            f"joint {j + 1} at {q[j]:.4f} rad is outside its limits "
            f"[{self.robot.q_lower[j]:.4f}, {self.robot.q_upper[j]:.4f}] rad by more than "
            f"{self.joint_limit_tolerance_rad} rad: move it back into range"
        )

    def reset(self, q: np.ndarray, qdot: np.ndarray | None = None) -> None:
        """Forget per-episode state (warm starts, filters, memory) before starting at ``q``
        [rad]; the next command's rate limit starts from ``qdot`` [rad/s] (the measured
        joint velocity; None: at rest), held to the velocity limits: a command starting
        from beyond them would stay beyond them for as long as the rate limit takes to
        come back, and no command may leave them.

        Raises:
            InvalidInputError: ``q`` is not nq finite joint angles within the limits
                and :attr:`joint_limit_tolerance_rad` (every step would refuse it), or
                ``qdot`` not nq finite joint velocities. Nothing is changed.
        """
        q = self.robot.check_q(q)
        if not np.all((self._q_low <= q) & (q <= self._q_high)):
            raise InvalidInputError(self._limit_message(q))
        self._set_rate(np.zeros(self.robot.nq) if qdot is None else qdot)
        self._reset_state(q)

    def _set_rate(self, qdot: object) -> None:
        """Copy ``qdot`` [rad/s] into :attr:`qdot_prev`, held to the velocity limits."""
        raw = np.asarray(qdot)  # complex lost its imaginary part, True became 1 rad/s
        v = raw.astype(float) if raw.dtype.kind in "fiu" else np.full(1, np.nan)
        if v.shape != (self.robot.nq,) or not np.all(np.isfinite(v)):
            raise InvalidInputError(
                f"qdot must be {self.robot.nq} finite joint velocities [rad/s], got {qdot!r}"
            )
        np.clip(v, -self.robot.v_max, self.robot.v_max, out=self._qdot_prev)

    def _reset_state(self, q: np.ndarray) -> None:  # noqa: B027  (optional hook)
        """Subclasses forget their own per-episode state here."""

    def hold(self, message: str, dt: float | None = None) -> ControlOutput:
        """A controlled stop (status ``HOLD``): the last command decelerated by one cycle
        of ``dt`` [s] (None: the last valid period). For a supervisor such as
        :class:`~vfix.control.watchdog.CommandWatchdog`; the command is remembered as
        :attr:`qdot_prev`.
        """
        if dt is not None and is_finite_real(dt) and dt > 0:
            self._dt = float(dt)
        out = self._hold(ControlStatus.HOLD, message, time.perf_counter_ns())
        np.copyto(self._qdot_prev, out.qdot)
        return out

    @abstractmethod
    def _step(
        self, q: np.ndarray, v_des: np.ndarray, dt: float, roll_rate: float, t0: int
    ) -> ControlOutput:
        """The controller's cycle on validated input; may raise (caught by ``step``)."""

    def _hold_and_reset(self, q: np.ndarray, message: str, t0: int) -> ControlOutput:
        """Stop, and restart from the stop's command (the state that failed may be
        corrupt).
        """
        out = self._hold(ControlStatus.HOLD, message, t0, q_now=q)
        try:
            self.reset(q, out.qdot)
        except Exception:  # a failing reset must not escape either
            logger.exception("%s: reset after a failure failed", self.name)
        return out

    def _hold(
        self,
        status: ControlStatus,
        message: str,
        t0: int,
        conflicting: tuple[str, ...] = (),
        q_now: np.ndarray | None = None,
    ) -> ControlOutput:
        """The controlled stop's command for this cycle (module docstring); ``q_now``: the
        joints [rad] if this cycle measured them (a fault after valid input), for a
        controller that stops where the arm is. This one measures nothing: its diagnostics
        say 0 and inf.
        """
        qdot = stop_command(
            self._qdot_prev, self._stop_decel_rad_s2 * self._dt, np.empty(self.robot.nq)
        )
        if not np.all(np.isfinite(qdot)):  # a corrupt previous command: nothing to follow
            qdot[:] = 0.0
        diagnostics = ControlDiagnostics(
            step_time_us=(time.perf_counter_ns() - t0) / 1e3,
            conflicting_rows=conflicting,
            message=message,
        )
        return ControlOutput(qdot, self._zero_f.copy(), status, diagnostics)


def _flag_overrun(out: ControlOutput) -> ControlOutput:
    return dataclasses.replace(out, diagnostics=dataclasses.replace(out.diagnostics, overrun=True))
