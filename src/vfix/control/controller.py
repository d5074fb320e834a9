"""The one interface every motion-constraint controller offers.

A controller is built from the robot, the :class:`~vfix.fixtures.FixtureSet` and the
trocar (RCM) point. Each cycle :meth:`Controller.step` takes the measured joints and the
operator's command and returns joint velocities, the force for the master device, a
status and diagnostics. ``step`` never raises and never returns NaN: bad input or an
internal failure ends in a documented safe state (hold: zero joint velocity), reported in
the status.
"""

from __future__ import annotations

import enum
import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from vfix._log import logger
from vfix.errors import InvalidInputError
from vfix.fixtures import FixtureSet
from vfix.robot import RobotModel


class ControlStatus(enum.Enum):
    """What the controller did this cycle."""

    OK = "ok"  # command followed, no constraint active
    CONSTRAINED = "constrained"  # command modified by active constraints
    RCM_RELAXED = "rcm_relaxed"  # QP infeasible; fixtures kept, RCM band dropped
    HOLD = "hold"  # safe state: zero joint velocity (see diagnostics.message)
    INVALID_INPUT = "invalid_input"  # NaN/inf, wrong shape or dt <= 0: hold

    @property
    def is_safe_fallback(self) -> bool:
        return self in (ControlStatus.HOLD, ControlStatus.INVALID_INPUT)


@dataclass(frozen=True)
class ControlDiagnostics:
    """Per-cycle diagnostics.

    Attributes:
        active_constraints: Number of fixture-distance rows in the problem.
        min_distance_m: Smallest capsule-fixture distance this cycle [m] (inf if none).
        rcm_error_m: Lateral distance of the shaft from the trocar [m].
        solve_time_us: Wall time of the step [µs].
        conflicting_rows: Labels of rows that made the problem infeasible.
        message: Human-readable reason for a fallback, else "".
    """

    active_constraints: int = 0
    min_distance_m: float = float("inf")
    rcm_error_m: float = 0.0
    solve_time_us: float = 0.0
    conflicting_rows: tuple[str, ...] = ()
    message: str = ""


@dataclass(frozen=True)
class ControlOutput:
    """The result of one control cycle.

    Attributes:
        qdot: Joint velocities to command [rad/s], (nq,), always finite.
        force: Force to render on the master [N], base frame, (3,), always finite.
        status: What happened.
        diagnostics: Details.
    """

    qdot: np.ndarray
    force: np.ndarray
    status: ControlStatus
    diagnostics: ControlDiagnostics = field(default_factory=ControlDiagnostics)


class Controller(ABC):
    """Base class: validation and the never-raise guarantee around :meth:`_step`.

    Args:
        robot: The arm's kinematic model.
        fixtures: The live fixture set (changes are picked up on the next step).
        trocar_in_base: Trocar (RCM) point in the base frame [m], (3,).
    """

    name: str = "controller"

    def __init__(self, robot: RobotModel, fixtures: FixtureSet, trocar_in_base: np.ndarray) -> None:
        trocar = np.asarray(trocar_in_base, dtype=float)
        if trocar.shape != (3,) or not np.all(np.isfinite(trocar)):
            raise InvalidInputError(f"trocar_in_base must be 3 finite numbers [m], got {trocar!r}")
        if not isinstance(fixtures, FixtureSet):
            raise InvalidInputError(f"fixtures must be a FixtureSet, got {type(fixtures).__name__}")
        self.robot = robot
        self.fixtures = fixtures
        self.trocar_in_base = trocar
        self._zero_q = np.zeros(robot.nq)
        self._zero_f = np.zeros(3)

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
            The command; on bad input or internal failure a zero-velocity hold.
        """
        t0 = time.perf_counter_ns()
        try:
            q = np.asarray(q, dtype=float)
            v_des = np.asarray(v_des, dtype=float)
            # One finiteness test for everything: NaN/inf propagate through the sums.
            valid = (
                q.shape == (self.robot.nq,)
                and v_des.shape == (3,)
                and math.isfinite(float(q @ q) + float(v_des @ v_des) + dt + roll_rate)
                and dt > 0.0
            )
        except (TypeError, ValueError):  # strings, None, ragged lists
            valid = False
        if not valid:
            return self._hold(ControlStatus.INVALID_INPUT, "non-finite or mis-shaped input", t0)
        try:
            out = self._step(q, v_des, float(dt), float(roll_rate), t0)
        except Exception as e:  # the control loop must never see an exception
            logger.exception("%s: step failed, holding", self.name)
            return self._hold(ControlStatus.HOLD, f"internal error: {e}", t0)
        if not math.isfinite(float(out.qdot @ out.qdot) + float(out.force @ out.force)):
            return self._hold(ControlStatus.HOLD, "non-finite command computed", t0)
        return out

    def reset(self, q: np.ndarray) -> None:  # noqa: B027  (optional hook)
        """Forget per-episode state (warm starts, filters) before starting at ``q``."""

    @abstractmethod
    def _step(
        self, q: np.ndarray, v_des: np.ndarray, dt: float, roll_rate: float, t0: int
    ) -> ControlOutput:
        """The controller's cycle on validated input; may raise (caught by ``step``)."""

    def _hold(
        self, status: ControlStatus, message: str, t0: int, conflicting: tuple[str, ...] = ()
    ) -> ControlOutput:
        diagnostics = ControlDiagnostics(
            solve_time_us=(time.perf_counter_ns() - t0) / 1e3,
            conflicting_rows=conflicting,
            message=message,
        )
        return ControlOutput(self._zero_q.copy(), self._zero_f.copy(), status, diagnostics)
