"""A controller's public state cannot drift from what its compiled kernels read, and its
inputs are real numbers: each case below once ran on silently (a fuzzer's findings).
"""

from __future__ import annotations

import copy
import dataclasses
import pickle

import numpy as np
import pytest

from vfix.control import CONTROLLER_NAMES, ControlStatus, QPFilterParams, make_controller
from vfix.errors import ControllerError, InvalidInputError
from vfix.fixtures import FixtureMotion, FixtureSet

V_SLIDE = np.array([0.0, 0.2, -0.2])  # m/s, toward the fixture below the tip


@pytest.fixture(scope="module")
def fixtures(ball_near_tip) -> FixtureSet:
    return ball_near_tip([0.0, 0.03, -0.02], 0.012, n=40, seed=3, inflation=1.1, name="f")


def _make(name, robot, fixtures, **kw):
    return make_controller(name, robot, fixtures, robot.description.trocar_in_base, **kw)


def _run(ctrl, robot, n: int, set_rate_at: int | None = None, how: str = "assign"):
    q, commands = robot.home_q.copy(), []
    ctrl.reset(q)
    for k in range(n):
        if k == set_rate_at:
            if how == "assign":
                ctrl.qdot_prev = np.zeros(robot.nq)
            else:
                ctrl.qdot_prev[:] = 0.0
        out = ctrl.step(q, V_SLIDE, 1e-3)
        commands.append(out.qdot.copy())
        q = q + out.qdot * 1e-3
    return np.array(commands)


@pytest.mark.parametrize("name", ["qp", "qp-tip"])
def test_assigning_qdot_prev_is_what_the_rate_limit_starts_from(robot, fixtures, name):
    # Assigning a new array left the filter's kernels on the old one: the next command
    # was 2x beyond the rate limit from the one the controller reported, with status OK.
    assigned = _run(_make(name, robot, fixtures), robot, 60, set_rate_at=40, how="assign")
    in_place = _run(_make(name, robot, fixtures), robot, 60, set_rate_at=40, how="in place")
    assert np.array_equal(assigned, in_place)
    step = QPFilterParams().max_joint_accel_rad_s2 * 1e-3
    assert np.max(np.abs(assigned[40])) <= step * (1 + 1e-9)  # from rest


def test_qdot_prev_assignment_is_checked(robot, fixtures):
    ctrl = _make("qp", robot, fixtures)
    before = ctrl.qdot_prev.copy()
    for bad in (np.zeros(3), [np.nan] * robot.nq, [True] * robot.nq, "fast"):
        with pytest.raises(InvalidInputError, match="finite joint velocities"):
            ctrl.qdot_prev = bad
        assert np.array_equal(ctrl.qdot_prev, before)
    ctrl.qdot_prev = 10 * robot.v_max  # held to the velocity limits, as reset does
    assert np.array_equal(ctrl.qdot_prev, robot.v_max)


@pytest.mark.parametrize("name", sorted(CONTROLLER_NAMES))
def test_params_are_fixed_once_built(robot, fixtures, name):
    # A new params object was silently ignored: c.params said 10 mm, it stopped at 1.6.
    ctrl = _make(name, robot, fixtures)
    params = ctrl.params
    with pytest.raises(InvalidInputError, match="params are fixed"):
        ctrl.params = dataclasses.replace(params)
    assert ctrl.params is params


def test_stop_deceleration_must_be_a_positive_number(robot, fixtures):
    ctrl = _make("apf", robot, fixtures)
    for bad in (np.nan, 0.0, -1.0, True, "15"):
        with pytest.raises(InvalidInputError, match="stop_decel_rad_s2"):
            ctrl.stop_decel_rad_s2 = bad
    ctrl.stop_decel_rad_s2 = np.int64(7)
    assert ctrl.stop_decel_rad_s2 == 7.0


def test_the_robots_limits_cannot_be_changed_under_built_controllers(robot):
    # qp and placo followed `robot.v_max *= 0.2`, apf kept its copy: 5x the new limit.
    for name in ("q_lower", "q_upper", "v_max", "capsule_radii", "home_q"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(robot, name)[0] = 0.0


@pytest.mark.parametrize("name", ["qp", "apf", "placo"])
def test_booleans_and_text_are_no_velocities(robot, fixtures, name):
    ctrl = _make(name, robot, fixtures)
    ctrl.reset(robot.home_q)
    q = robot.home_q
    cases = [
        (q, [True, False, False], 1e-3, 0.0),  # read as 1 m/s, status OK
        (q, V_SLIDE, 1e-3, True),  # read as 1 rad/s
        (q, ["0.1", "0", "0"], 1e-3, 0.0),
        (q.astype(bool), V_SLIDE, 1e-3, 0.0),
    ]
    for args in cases:
        assert ctrl.step(*args).status is ControlStatus.INVALID_INPUT
    assert ctrl.step(q, V_SLIDE.tolist(), 1e-3, 0).status is not ControlStatus.INVALID_INPUT


def test_points_that_are_not_real_numbers_are_refused(robot, fixtures):
    for trocar in ([True, False, True], ["0.45", "0", "0.3"], [0.4 + 1j, 0.0, 0.3]):
        with pytest.raises(InvalidInputError, match="trocar_in_base must be 3 finite"):
            make_controller("qp", robot, fixtures, trocar)
        with pytest.raises(InvalidInputError, match="trocar_in_base must be 3 finite"):
            robot.rcm(trocar)
    with pytest.raises(InvalidInputError, match="3 finite numbers"):
        FixtureMotion(translation_m=[0.01 + 5j, 0.0, 0.0])


def test_numpy_integers_are_numbers(robot, fixtures):
    ctrl = _make("qp", robot, fixtures, params=QPFilterParams(max_distance_rows=np.int64(5)))
    ctrl.set_joint_limit_tolerance(np.int64(0))
    ctrl.set_budget(np.int64(1), np.int64(3))
    assert (ctrl.joint_limit_tolerance_rad, ctrl.budget_s) == (0.0, 1.0)
    assert type(ctrl.max_consecutive_overruns) is int


def test_an_rcm_limit_in_micrometres_gets_a_message_with_the_distance(robot, fixtures):
    # A limit of 1e-7 m: every cycle RECOVERING with "the shaft is 0.00 mm off".
    ctrl = _make("qp", robot, fixtures, params=QPFilterParams(rcm_fallback_max_m=1e-7))
    q = robot.home_q.copy()
    q[0] += 1e-5  # a few µm off the trocar
    ctrl.reset(q)
    out = ctrl.step(q, np.zeros(3), 1e-3)
    off_mm = out.diagnostics.rcm_error_m * 1e3
    assert out.status is ControlStatus.RECOVERING
    assert 1e-4 < off_mm < 1e-2
    assert f"the shaft is {off_mm:.6f} mm off the trocar" in out.diagnostics.message


@pytest.mark.parametrize("name", sorted(CONTROLLER_NAMES))
def test_a_controller_refuses_to_be_copied_or_pickled(robot, fixtures, name):
    # copy.copy shared qdot_prev and the engine's buffers: stepping the copy changed the
    # original's next command by 0.014 rad/s; pickling failed with numba's TypeError.
    ctrl = _make(name, robot, fixtures)
    for copier in (copy.copy, copy.deepcopy, pickle.dumps):
        with pytest.raises(ControllerError, match="cannot be copied or pickled"):
            copier(ctrl)
