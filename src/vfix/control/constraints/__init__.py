r"""The QP filter's constraint families, one class each, stacked by
:class:`~vfix.control.qp_filter.QPFilter`.

The families and their rows:

================================  ==========================================================
family                            rows
================================  ==========================================================
:class:`FixtureDamper`            brake-aware velocity dampers, every capsule x fixture pair,
                                  with the anti-chatter supporting-plane memory
:class:`RCMEquality`              the shaft through the trocar, :math:`J_r \dot q = -K r`
:class:`RCMBand`                  the same as a band :math:`|r + \tau J_r \dot q| \le b`
:class:`InsertionLimits`          the trocar on the shaft: neither the tip pulled out
                                  through it nor the shaft's base pushed in
:class:`JointBox`                 velocity limits, brake-aware position limits and the rate
                                  limit, as box bounds (never dropped)
================================  ==========================================================

:mod:`~vfix.control.constraints.braking` holds the viability bound they share and the
controlled stop; :mod:`~vfix.control.constraints.reach` the deceleration budget of a row
inside the RCM's null space. A new family is one :class:`ConstraintFamily` subclass plus
its place in the filter's stack.
"""

from vfix.control.constraints import braking, insertion, joint_box, rcm, reach
from vfix.control.constraints.base import ConstraintFamily, Cycle
from vfix.control.constraints.braking import (
    braked_upper,
    braking_speed,
    discrete_gain,
    stop_command,
)
from vfix.control.constraints.fixture_damper import FixtureDamper
from vfix.control.constraints.insertion import InsertionLimits
from vfix.control.constraints.joint_box import JointBox
from vfix.control.constraints.rcm import RCMBand, RCMEquality


def warm_up() -> None:
    """Compile (or load from the cache) every family's kernels."""
    for module in (braking, insertion, joint_box, rcm, reach):
        module.warm_up()


__all__ = [
    "ConstraintFamily",
    "Cycle",
    "FixtureDamper",
    "InsertionLimits",
    "JointBox",
    "RCMBand",
    "RCMEquality",
    "braked_upper",
    "braking_speed",
    "discrete_gain",
    "stop_command",
    "warm_up",
]
