"""Every cycle the QP filter sends a joint past its position limit is reported: a start
moving toward a limit faster than the rate limit can stop it in time, or a start beyond
it within the input tolerance, both ran with status OK and no message.
"""

from __future__ import annotations

import numpy as np
import pytest

from vfix.control import ControlStatus, QPFilterParams, make_controller
from vfix.errors import InvalidInputError
from vfix.fixtures import FixtureSet

DT_S = 1e-3


def _run(robot, q, qdot, roll_rate_rad_s: float, n: int):
    ctrl = make_controller("qp", robot, FixtureSet([]), robot.description.trocar_in_base)
    ctrl.reset(q, qdot)
    for _ in range(n):
        out = ctrl.step(q, np.zeros(3), DT_S, roll_rate_rad_s)
        q_next = q + out.qdot * DT_S
        yield out, float(max(q_next[6] - robot.q_upper[6], 0.0))
        q = q_next


@pytest.mark.parametrize("gap_rad", [0.2, 0.1])
def test_a_joint_driven_past_its_limit_is_reported_on_every_such_cycle(robot, gap_rad):
    # Joint 7 at its velocity limit, closer to its limit than the rate limit can stop it
    # (0.227 rad at 15 rad/s^2): physically lost, but never reported OK.
    q, qdot = robot.home_q.copy(), np.zeros(robot.nq)
    q[6], qdot[6] = robot.q_upper[6] - gap_rad, robot.v_max[6]
    beyond_cycles = 0
    for out, beyond in _run(robot, q, qdot, 0.0, 400):
        if beyond > 0.0:
            beyond_cycles += 1
            assert out.status is not ControlStatus.OK
            assert out.status is not ControlStatus.CONSTRAINED
            if out.status is ControlStatus.RECOVERING:
                assert f"joint 7 is {beyond:.4f} rad beyond its limits" in out.diagnostics.message
    assert beyond_cycles > 10


def test_a_start_beyond_a_limit_within_the_tolerance_is_reported(robot):
    q = robot.home_q.copy()
    q[6] = robot.q_upper[6] + 0.005  # within the 0.01 rad input tolerance
    outs = list(_run(robot, q, None, 5.0, 50))  # rolling into the limit
    for out, beyond in outs:
        assert beyond > 0.0
        assert out.status is ControlStatus.RECOVERING
        assert "joint 7 is" in out.diagnostics.message
        assert "never driven deeper" in out.diagnostics.message
    assert outs[-1][1] <= 0.005 + 1e-12


def test_an_rcm_band_wider_than_the_fallbacks_bound_is_refused():
    # A 50 mm band ran 96 mm off the trocar, reported "moving it back" every cycle.
    with pytest.raises(InvalidInputError, match="rcm_band_m"):
        QPFilterParams(rcm_mode="band", rcm_band_m=0.05)
    with pytest.raises(InvalidInputError, match="rcm_band_m"):
        QPFilterParams(rcm_mode="band", rcm_band_m=0.8e-3)  # corner 1.13 mm > 1 mm
    QPFilterParams(rcm_mode="band", rcm_band_m=0.8e-3, rcm_fallback_max_m=2e-3)
    QPFilterParams(rcm_band_m=0.05)  # no band in the equality mode
