"""What one control cycle returns: the status, the diagnostics and the command.

Every controller's :meth:`~vfix.control.Controller.step` returns a :class:`ControlOutput`;
its :class:`ControlStatus` says whether the command is the controller's normal answer or
which fallback produced it, and :class:`ControlDiagnostics` why.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np


class ControlStatus(enum.Enum):
    """What the controller did this cycle."""

    OK = "ok"  # command followed, no constraint active
    CONSTRAINED = "constrained"  # command modified by active constraints
    RCM_RELAXED = "rcm_relaxed"  # QP infeasible; fixtures kept, RCM as a heavy cost
    HOLD = "hold"  # controlled stop: failure, overrun, stale command (diagnostics.message)
    INVALID_INPUT = "invalid_input"  # NaN/inf, wrong shape, dt <= 0, joints out of range
    HOLD_INFEASIBLE = "hold_infeasible"  # controlled stop: the QP had no solution
    HOLD_SOLVER = "hold_solver"  # controlled stop: the QP solver did not converge
    COMFORT_RELAXED = "comfort_relaxed"  # QP infeasible with its comfort rows, solved without
    RECOVERING = "recovering"  # inside a safety distance / off the trocar: moved back

    @property
    def is_safe_fallback(self) -> bool:
        """A controlled stop of any cause."""
        return self in _STOPS

    @property
    def is_fallback(self) -> bool:
        """Anything but the controller's normal answer (``OK`` / ``CONSTRAINED``)."""
        return self not in (ControlStatus.OK, ControlStatus.CONSTRAINED)


_STOPS = frozenset(
    (
        ControlStatus.HOLD,
        ControlStatus.INVALID_INPUT,
        ControlStatus.HOLD_INFEASIBLE,
        ControlStatus.HOLD_SOLVER,
    )
)


@dataclass(slots=True)
class ControlDiagnostics:
    """Per-cycle diagnostics.

    Not frozen, unlike vfix's other value objects: this and :class:`ControlOutput` are
    built every cycle, and a frozen dataclass's ``__init__`` (``object.__setattr__`` per
    field) cost 2-3 µs of a 60 µs step here, against 0.4 µs.

    Attributes:
        active_constraints: Number of fixture-distance rows in the problem.
        min_distance_m: Smallest capsule-fixture distance this cycle [m] (inf if none).
        rcm_error_m: Lateral distance of the shaft from the trocar [m].
        step_time_us: Wall time of the step [µs].
        conflicting_rows: Labels of rows that made the problem infeasible (on a cycle
            short of the roll asked: the joint bounds it is short on).
        message: Human-readable reason for a fallback, else "".
        overrun: The step took longer than the controller's ``budget_s``.
    """

    active_constraints: int = 0
    min_distance_m: float = float("inf")
    rcm_error_m: float = 0.0
    step_time_us: float = 0.0
    conflicting_rows: tuple[str, ...] = ()
    message: str = ""
    overrun: bool = False


@dataclass(slots=True)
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
