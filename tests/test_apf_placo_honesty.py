"""apf and placo report what they do: a dt below placo's round-off, a joint beyond its
limit, the shaft off the trocar or inside a fixture added live, a reset, absurd speeds."""

from __future__ import annotations

import numpy as np
import pytest

from vfix.control import ControlStatus, make_controller
from vfix.fixtures import Fixture, FixtureSet

DT = 1e-3


def _box(lo, hi, name: str) -> Fixture:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    pts = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    return Fixture.from_points(pts, merge_radius=1e-6, inflation=1.0, name=name)


def _far() -> FixtureSet:
    return FixtureSet([_box([0.8, 0.5, 0.0], [0.9, 0.6, 0.1], "far")])


def _near() -> FixtureSet:
    # a face parallel to the shaft at the home pose (a tie of P1, see APFController)
    return FixtureSet([_box([0.46, -0.02, 0.09], [0.5, 0.02, 0.16], "box")])


def _trocar(robot) -> np.ndarray:
    return robot.description.trocar_in_base


def _off_trocar(robot, dq1: float) -> np.ndarray:
    q = robot.home_q.copy()
    q[0] += dq1
    return q


def test_placo_refuses_a_dt_below_its_round_off_and_names_it(robot):
    c = make_controller("placo", robot, _near(), _trocar(robot))
    out = c.step(robot.home_q, np.array([0.0, 0.02, 0.0]), 1e-13)
    assert out.status is ControlStatus.INVALID_INPUT
    assert "1e-13" in out.diagnostics.message and "1e-08" in out.diagnostics.message
    assert not out.qdot.any()  # from rest: nothing moves
    ok = c.step(robot.home_q, np.array([0.0, 0.02, 0.0]), 1e-3)
    assert not ok.status.is_fallback


def test_placo_holds_its_command_to_the_velocity_limits_by_one_factor(robot):
    # 0.9 mm off the trocar: placo corrects it in one cycle, at its velocity limits
    c = make_controller("placo", robot, _far(), _trocar(robot))
    out = c.step(_off_trocar(robot, 0.002), np.zeros(3), DT)
    assert np.all(np.abs(out.qdot) <= robot.v_max)
    assert "scaled to the velocity limits" in out.diagnostics.message
    assert out.status is ControlStatus.CONSTRAINED


@pytest.mark.parametrize("v", [(0.0, -0.03, 0.0), (0.0, 0.0, 0.0)])
def test_apf_steers_a_joint_beyond_its_limit_back_and_says_so(robot, v):
    c = make_controller("apf", robot, _far(), _trocar(robot))
    q = robot.home_q.copy()
    q[6] = robot.q_upper[6] + 0.005  # inside joint_limit_tolerance_rad
    first = c.step(q, np.array(v), DT)
    assert first.status is ControlStatus.RECOVERING
    assert "joint 7" in first.diagnostics.message
    q = q + first.qdot * DT
    for _ in range(199):
        out = c.step(q, np.array(v), DT)
        if "scaled to joint limits" in out.diagnostics.message:
            assert out.status is not ControlStatus.OK  # the joint box changed the command
        q = q + out.qdot * DT
    assert q[6] <= robot.q_upper[6]


def test_apf_reports_a_command_scaled_down_by_the_joint_box(robot):
    c = make_controller("apf", robot, _far(), _trocar(robot))
    q = robot.home_q.copy()
    q[6] = robot.q_upper[6]
    out = c.step(q, np.array([0.0, -0.03, 0.0]), DT)
    assert "x0.000" in out.diagnostics.message and "x-0.000" not in out.diagnostics.message
    assert out.status is ControlStatus.CONSTRAINED


@pytest.mark.parametrize("name", ["apf", "apf-guided"])
def test_apf_reports_the_shaft_off_the_trocar(robot, name):
    c = make_controller(name, robot, _far(), _trocar(robot))
    out = c.step(_off_trocar(robot, 0.01), np.zeros(3), DT)
    assert out.status is ControlStatus.RECOVERING  # as the qp's: moved back, not relaxed
    assert "4.50 mm off the trocar: moving it back" in out.diagnostics.message
    assert out.diagnostics.rcm_error_m == pytest.approx(4.5e-3, abs=1e-5)


def test_placo_says_why_it_holds_and_recovers_the_shaft(robot):
    c = make_controller("placo", robot, _far(), _trocar(robot))
    q = _off_trocar(robot, 0.01)
    first = c.step(q, np.zeros(3), DT)
    assert first.diagnostics.rcm_error_m == pytest.approx(4.5e-3, abs=1e-5)
    assert "4.50 mm off the trocar" in first.diagnostics.message
    assert first.status is ControlStatus.RCM_RELAXED
    q = q + first.qdot * DT
    for _ in range(99):
        out = c.step(q, np.zeros(3), DT)
        q = q + out.qdot * DT
    assert not out.status.is_fallback
    assert out.diagnostics.rcm_error_m < 1e-4


def test_apf_reset_repeats_a_fresh_controller_to_the_bit(robot):
    fresh = make_controller("apf", robot, _near(), _trocar(robot))
    expected = fresh.step(robot.home_q, np.zeros(3), DT)
    c = make_controller("apf", robot, _near(), _trocar(robot))
    q = robot.home_q.copy()
    for _ in range(300):  # the tip 3 cm down along the face, then back home
        q = q + c.step(q, np.array([0.0, 0.0, -0.1]), DT).qdot * DT
    c.reset(robot.home_q)
    again = c.step(robot.home_q, np.zeros(3), DT)
    assert np.array_equal(again.force, expected.force)
    assert np.array_equal(again.qdot, expected.qdot)


@pytest.mark.parametrize("name", ["apf", "apf-guided", "placo"])
@pytest.mark.parametrize("where", ["trocar", "shaft"])
def test_a_fixture_added_onto_the_trocar_or_the_shaft_is_named(robot, name, where):
    fixtures = FixtureSet([])
    c = make_controller(name, robot, fixtures, _trocar(robot))
    c.step(robot.home_q, np.zeros(3), DT)
    t = _trocar(robot)
    lo, hi = (t - 0.01, t + 0.01) if where == "trocar" else ([0.44, -0.01, 0.15], [0.46, 0.01, 0.2])
    fixtures.add(_box(lo, hi, "wall"))
    out = c.step(robot.home_q, np.array([0.0, 0.01, 0.0]), DT)
    assert out.status.is_fallback
    assert "inside fixture 'wall'" in out.diagnostics.message
    assert ("contains the trocar" in out.diagnostics.message) == (where == "trocar")
    assert out.diagnostics.min_distance_m < 0.0


@pytest.mark.parametrize("speed", [1e160, 1e200, 1e300])
def test_apf_force_survives_absurd_operator_speeds(robot, speed):
    c = make_controller("apf-guided", robot, _near(), _trocar(robot))
    out = c.step(robot.home_q, np.array([0.0, speed, 0.0]), DT)
    assert np.linalg.norm(out.force) == pytest.approx(c.params.max_force_n, rel=1e-12)


def test_apf_saturated_force_never_exceeds_max_force(robot):
    c = make_controller("apf-guided", robot, _near(), _trocar(robot))
    rng = np.random.default_rng(3)
    worst = 0.0
    for v in rng.normal(size=(300, 3)) * 10.0 ** rng.uniform(1, 4, size=(300, 1)):
        c.reset(robot.home_q)
        worst = max(worst, float(np.linalg.norm(c.step(robot.home_q, v, DT).force)))
    assert worst <= c.params.max_force_n
