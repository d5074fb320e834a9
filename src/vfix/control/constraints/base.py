r"""What every constraint family of the QP filter offers, and the cycle they are built for.

The filter's problem is stacked in one layout (see :mod:`vfix.control.qp_filter`):
box bounds :math:`lb \le \dot q \le ub`, equality rows :math:`A\dot q = b`, and
two-sided inequality rows :math:`l \le C\dot q \le u`. A family owns a fixed slice of
one of them, writes its rows there each cycle and names them. Writing is pure: a family
with memory (the fixture damper's supporting planes) writes its next state aside and
takes it only in :meth:`ConstraintFamily.advance`, called once the cycle's command is
final.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from vfix.robot import RobotModel


@dataclass
class Cycle:
    """The inputs of one cycle, shared by every family (one object, refilled each cycle).

    Attributes:
        robot: The kinematic model, updated at ``q``.
        q: Measured joints [rad], (nq,).
        qdot_prev: The previous command [rad/s], (nq,): the rate limit is centred on it.
        dt: Cycle period [s].
        trocar_in_base: Trocar point [m], (3,).
        r2: Lateral RCM error [m], (2,) (filled by the filter).
        J_r2: Its Jacobian, (2, nq).
        qdot_base: ``qdot_prev`` plus the least-norm change that meets this cycle's RCM
            equality rows [rad/s], (nq,) (``qdot_prev`` without them): where the
            command has to go anyway, the reference of the dampers' reachable bounds.
    """

    robot: RobotModel
    q: np.ndarray
    qdot_prev: np.ndarray
    dt: float
    trocar_in_base: np.ndarray
    r2: np.ndarray
    J_r2: np.ndarray
    qdot_base: np.ndarray


class ConstraintFamily(ABC):
    """One family of rows. ``capacity`` rows are reserved for it in its part of the
    problem; :meth:`write` fills the first ones and returns how many.
    """

    capacity: int = 0

    @abstractmethod
    def write(self, cycle: Cycle, rows: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> int:
        """Write this cycle's rows into ``rows`` (capacity, nq) and their bounds (capacity,),
        without changing the family's state. Returns the number of rows written.
        """

    @abstractmethod
    def labels(self, count: int) -> tuple[str, ...]:
        """Names of the first ``count`` rows of the last :meth:`write`."""

    def advance(self) -> None:  # noqa: B027  (a family without memory has nothing to take)
        """Take the state the last :meth:`write` computed (the command was sent)."""

    def reset(self) -> None:  # noqa: B027
        """Forget any state (a new episode, or a restart after a failure)."""
