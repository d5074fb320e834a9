"""The QP filter's solver settings do what they say: ``solver_eps_abs`` reaches the
qpsolvers backends that take a tolerance, proxsuite's ``reset`` starts cold, and an RCM
report limit below what a message can show is refused.
"""

from __future__ import annotations

import numpy as np
import pytest

from vfix.control import ControlStatus, QPFilter, QPFilterParams
from vfix.errors import InvalidInputError
from vfix.fixtures import Fixture, FixtureSet

DT = 1e-3


def _below_box() -> FixtureSet:
    lo, hi = (0.40, -0.05, 0.0), (0.50, 0.05, 0.105)
    corners = [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    return FixtureSet(
        [Fixture.from_points(np.array(corners), merge_radius=1e-4, inflation=1.0, name="below")]
    )


def _push(robot, controller: QPFilter, n: int, sign: float = 1.0):
    """Commands and statuses of ``n`` cycles of a push down into the box and a sweep."""
    q = robot.home_q.copy()
    controller.reset(q)
    commands, statuses = [], []
    for k in range(n):
        t = k * DT
        v = np.array([0.05 * np.sin(3 * t), sign * 0.15 * np.sign(np.sin(5 * t)), -0.1])
        out = controller.step(q, v, DT)
        commands.append(out.qdot.copy())
        statuses.append(out.status)
        q = q + out.qdot * DT
    return np.array(commands), statuses


def test_solver_eps_abs_reaches_proxqp_through_qpsolvers(robot) -> None:
    """proxqp's own default tolerance broke rows by 7e-6 > the filter's 1e-6 acceptance:
    33 controlled stops and 21 other fallbacks in these 800 cycles."""
    trocar = robot.description.trocar_in_base
    tight = QPFilter(robot, _below_box(), trocar, solver="proxqp")
    commands, statuses = _push(robot, tight, 800)
    assert set(statuses) <= {ControlStatus.OK, ControlStatus.CONSTRAINED}, set(statuses)
    loose = QPFilter(robot, _below_box(), trocar, solver="proxqp",
                     params=QPFilterParams(solver_eps_abs=1e-3))  # fmt: skip
    assert not np.array_equal(_push(robot, loose, 50)[0], commands[:50])


def test_proxsuite_reset_starts_cold(robot) -> None:
    """After an episode and a reset, the first commands equal a fresh controller's to
    the bit (they were 1.5e-8 rad/s apart: the previous episode's last answer stayed the
    initial guess). Later cycles may part in the last bit (memory placement)."""
    trocar = robot.description.trocar_in_base
    used = QPFilter(robot, _below_box(), trocar, solver="proxsuite")
    _push(robot, used, 300, sign=-1.0)
    after_reset = _push(robot, used, 2)[0]
    fresh = _push(robot, QPFilter(robot, _below_box(), trocar, solver="proxsuite"), 2)[0]
    assert np.array_equal(after_reset, fresh)


@pytest.mark.parametrize("limit_m", [1e-12, 9.99e-8])
def test_an_rcm_report_limit_below_a_tenth_of_a_micrometre_is_refused(limit_m) -> None:
    with pytest.raises(InvalidInputError, match=r"rcm_fallback_max_m must be >= 1e-07 m"):
        QPFilterParams(rcm_fallback_max_m=limit_m)
    QPFilterParams(rcm_fallback_max_m=1e-7)
