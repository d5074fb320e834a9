"""make_controller: every name builds the controller it documents, errors name the options."""

from __future__ import annotations

import numpy as np
import pytest

import vfix.control as control
from vfix.control import (
    CONTROLLER_NAMES,
    APFController,
    APFParams,
    ControlOutput,
    PlacoController,
    PlacoParams,
    QPFilter,
    QPFilterParams,
    controller_summary,
    make_controller,
)
from vfix.errors import InvalidInputError, UnknownBackendError
from vfix.fixtures import FixtureSet


@pytest.fixture(scope="module")
def fixtures(ball_near_tip) -> FixtureSet:
    return ball_near_tip([0.03, 0.0, 0.0], 0.015, n=30, seed=0, inflation=1.0, name="a")


def _make(name, robot, fixtures, **kw):
    return make_controller(name, robot, fixtures, robot.description.trocar_in_base, **kw)


def test_names_are_the_documented_ones():
    expected = {"qp", "qp-tip", "qp-haptic", "apf", "apf-guided", "placo"}
    assert set(CONTROLLER_NAMES) == expected
    assert list(CONTROLLER_NAMES) == sorted(CONTROLLER_NAMES)
    assert all(controller_summary(n) for n in CONTROLLER_NAMES)


def test_every_name_builds_the_right_controller(robot, fixtures):
    built = {n: _make(n, robot, fixtures) for n in CONTROLLER_NAMES}
    assert isinstance(built["qp"], QPFilter) and built["qp"].params.capsules is None
    assert built["qp-tip"].params.capsules == ("shaft",)
    assert built["qp-haptic"].params.haptic is True
    assert isinstance(built["apf"], APFController) and built["apf"].params.mode == "repulsive"
    assert built["apf-guided"].params.mode == "repulsive+guiding"
    assert isinstance(built["placo"], PlacoController)
    for name, ctrl in built.items():
        assert ctrl.name == name
        out = ctrl.step(robot.home_q, np.array([0.01, 0.0, 0.0]), 1e-3)
        assert isinstance(out, ControlOutput)
        assert out.qdot.shape == (robot.nq,) and out.force.shape == (3,)
        assert np.all(np.isfinite(out.qdot)) and np.all(np.isfinite(out.force))
        assert not out.status.is_safe_fallback, (name, out.diagnostics.message)


def test_unknown_name_lists_the_names(robot, fixtures):
    with pytest.raises(UnknownBackendError) as info:
        _make("mpc", robot, fixtures)
    assert all(n in str(info.value) for n in CONTROLLER_NAMES)
    assert isinstance(info.value, ValueError)
    with pytest.raises(UnknownBackendError):
        controller_summary(["qp"])  # unhashable: still the library's error


def test_overrides_reach_params_and_constructor(robot, fixtures):
    ctrl = _make("qp-tip", robot, fixtures, safety_distance_m=0.002, solver="daqp")
    assert ctrl.params.safety_distance_m == 0.002 and ctrl.params.capsules == ("shaft",)
    assert ctrl.solver == "daqp"
    apf = _make("apf-guided", robot, fixtures, threshold_m=0.05, distance_backend="brute")
    assert apf.params.threshold_m == 0.05 and apf.params.mode == "repulsive+guiding"
    base = QPFilterParams(damper_speed_mps=0.1)
    assert _make("qp", robot, fixtures, params=base).params is base
    assert (
        _make("apf", robot, fixtures, params=APFParams(threshold_m=0.03)).params.threshold_m == 0.03
    )


def test_bad_overrides_are_reported(robot, fixtures):
    with pytest.raises(InvalidInputError, match="no option"):
        _make("apf", robot, fixtures, not_an_option=1)
    with pytest.raises(InvalidInputError):
        _make("apf", robot, fixtures, threshold_m=-1.0)
    with pytest.raises(UnknownBackendError):
        _make("qp", robot, fixtures, solver="not-a-solver")


def test_all_exports_exist():
    for name in control.__all__:
        assert hasattr(control, name), name
    for name in ("Controller", "ControlOutput", "ControlStatus", "ControlDiagnostics"):
        assert name in control.__all__


@pytest.mark.parametrize("cls", [QPFilter, APFController, PlacoController])
def test_a_controller_built_directly_rejects_other_params(robot, fixtures, cls):
    # Before the check, APF and QP raised AttributeError on a field the other lacks, and
    # placo ran with QPFilterParams' capsules and a default of its own for the rest.
    for params in (QPFilterParams(), APFParams(), PlacoParams(), {"safety_distance_m": 0.002}):
        if isinstance(params, cls.params_type):
            continue
        expected = f"params must be a {cls.params_type.__name__}"
        with pytest.raises(InvalidInputError, match=expected):
            cls(robot, fixtures, robot.description.trocar_in_base, params=params)
    default = cls(robot, fixtures, robot.description.trocar_in_base)
    assert isinstance(default.params, cls.params_type)


def test_reset_rejects_a_bad_q(robot, fixtures):
    ctrl = _make("qp", robot, fixtures)
    for q in ("q", np.zeros(3), np.full(robot.nq, np.nan)):
        with pytest.raises(InvalidInputError, match="joint angles"):
            ctrl.reset(q)
    ctrl.reset(robot.home_q)


@pytest.mark.parametrize("name", ["qp", "apf", "placo"])
def test_reset_refuses_joints_beyond_their_limits_and_changes_nothing(robot, fixtures, name):
    # Every step from such a start is an INVALID_INPUT stop: the run cannot be valid, so
    # the reset says so at once. Within the tolerance (encoder noise) it is accepted.
    ctrl = _make(name, robot, fixtures)
    ctrl.reset(robot.home_q, np.full(robot.nq, 0.01))
    tolerance = ctrl.joint_limit_tolerance_rad
    for j in (0, robot.nq - 1):
        beyond = robot.home_q.copy()
        beyond[j] = robot.q_upper[j] + 2 * tolerance
        with pytest.raises(InvalidInputError, match=f"joint {j + 1} at .* outside its limits"):
            ctrl.reset(beyond, np.zeros(robot.nq))
        assert np.all(ctrl.qdot_prev == 0.01)
        within = robot.home_q.copy()
        within[j] = robot.q_lower[j] - 0.5 * tolerance
        ctrl.reset(within)
        ctrl.reset(robot.home_q, np.full(robot.nq, 0.01))
