"""The roll about the shaft is below the tip: with the tip held still, a roll the arm
cannot give (joint 7 at its limit margin) neither moves the tip nor passes for ``OK``.

Joints 1-6 used to supply the roll once joint 7 stopped, and the tip drifted 7-37 mm
along the shaft with status ``OK`` (see :mod:`vfix.control.roll_stage`).
"""

from __future__ import annotations

import numpy as np
import pytest

from vfix.control import ControlStatus, make_controller
from vfix.fixtures import FixtureSet
from vfix.robot import RobotModel, panda_lap_description

ROLL_RAD_S, DT, SECONDS = 3.0, 1e-3, 2.5
MAX_TIP_MOTION_M = 2e-3
DELIVERED_RAD_S = 1e-2  # a roll this close to the one asked is delivered


@pytest.mark.parametrize("name", ["qp", "qp-tip"])
def test_a_roll_never_moves_a_held_tip(robot, name) -> None:
    meter = RobotModel(panda_lap_description())  # our own frames, not the controller's
    ctrl = make_controller(name, robot, FixtureSet(), robot.description.trocar_in_base)
    q = robot.home_q.copy()
    ctrl.reset(q)
    meter.update(q)
    tip0, moved, undelivered, passed_ok = meter.tip_position().copy(), 0.0, 0, []
    for k in range(int(SECONDS / DT)):
        out = ctrl.step(q, np.zeros(3), DT, ROLL_RAD_S)
        meter.update(q)
        rolled = float(meter.tip_roll_row @ out.qdot)
        assert out.status in (ControlStatus.OK, ControlStatus.CONSTRAINED), out.diagnostics
        assert out.diagnostics.message == ""  # a normal cycle carries no message
        if abs(rolled - ROLL_RAD_S) > DELIVERED_RAD_S:
            undelivered += 1
            if out.status is ControlStatus.OK:
                passed_ok.append((k, rolled))
        q = q + out.qdot * DT
        meter.update(q)
        moved = max(moved, float(np.linalg.norm(meter.tip_position() - tip0)))
    assert undelivered > 1000  # joint 7 reaches its margin: the roll stops
    assert moved < MAX_TIP_MOTION_M, f"the held tip moved {moved * 1e3:.2f} mm"
    assert not passed_ok, f"{len(passed_ok)} cycles OK with the roll not delivered: {passed_ok[:3]}"
    assert "joint_box[7]" in out.diagnostics.conflicting_rows  # the binding joint, named
