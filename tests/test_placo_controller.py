"""PlacoController: same URDF as vfix, capsules placed right, RCM band and fixtures held in
closed loop (judged by vfix's own kinematics and brute-force distances, not by placo)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from vfix.control import ControlStatus, PlacoController, PlacoParams
from vfix.distance import DistanceEngine
from vfix.errors import InvalidInputError
from vfix.fixtures import Fixture, FixtureSet

DT = 1e-3


def _ball(centre, radius, name, n=40, seed=0) -> Fixture:
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    points = np.asarray(centre) + radius * u
    return Fixture.from_points(points, merge_radius=1e-5, inflation=1.0, name=name)


def _controller(robot, fixtures, **params) -> PlacoController:
    trocar = robot.description.trocar_in_base
    return PlacoController(robot, fixtures, trocar, params=PlacoParams(**params))


def test_placo_loads_the_same_urdf_and_kinematics(robot):
    ctrl = _controller(robot, FixtureSet())
    pr = ctrl.placo_robot
    assert pr.model.nq == robot.nq + 7
    assert list(pr.model.names)[2:] == list(robot.model.names)[1:]
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        robot.update(q)
        pr.state.q[7:] = q
        pr.update_kinematics()
        tip = pr.get_T_world_frame(robot.description.tip_frame)[:3, 3]
        np.testing.assert_allclose(tip, robot.tip_position(), atol=1e-12)


def test_capsules_in_placo_match_the_robot_capsules(robot):
    ctrl = _controller(robot, FixtureSet())
    pr, q = ctrl.placo_robot, robot.home_q + 0.1
    robot.update(q)
    q_full = pr.state.q.copy()
    q_full[7:] = q
    data, gdata = pr.model.createData(), pin.GeometryData(pr.collision_model)
    pin.updateGeometryPlacements(pr.model, data, pr.collision_model, gdata, q_full)
    for k, name in enumerate(robot.capsule_names):
        gid = pr.collision_model.getGeometryId(f"capsule_{name}")
        M = gdata.oMg[gid]
        a, b = robot.capsule_segments()[k]
        np.testing.assert_allclose(M.translation, (a + b) / 2, atol=1e-12)
        length = np.linalg.norm(b - a)
        np.testing.assert_allclose(abs(M.rotation[:, 2] @ (b - a)), length, atol=1e-12)
        geom = pr.collision_model.geometryObjects[gid].geometry
        assert geom.radius == pytest.approx(robot.capsule_radii[k])
        assert 2 * geom.halfLength == pytest.approx(length)


def test_free_motion_tracks_the_command_and_holds_the_rcm_band(robot):
    ctrl = _controller(robot, FixtureSet())
    q, trocar = robot.home_q.copy(), robot.description.trocar_in_base
    robot.update(q)
    start, v, worst = robot.tip_position(), np.array([0.02, 0.03, -0.01]), 0.0
    for _ in range(500):
        out = ctrl.step(q, v, DT, roll_rate=0.2)
        assert out.status is ControlStatus.OK
        assert np.all(np.abs(out.qdot) <= robot.v_max + 1e-9)
        q = q + out.qdot * DT
        robot.update(q)
        worst = max(worst, float(np.linalg.norm(robot.rcm(trocar)[0][:2])))
    assert worst < np.sqrt(2) * ctrl.params.rcm_band_m + 1e-6  # a box band per axis
    np.testing.assert_allclose(robot.tip_position() - start, v * 0.5, atol=5e-4)


def test_fixture_is_never_crossed_in_closed_loop(robot):
    robot.update(robot.home_q)
    wall = _ball(robot.tip_position() + [0.04, 0.0, 0.0], 0.02, "wall")
    fixtures = FixtureSet([wall])
    ctrl = _controller(robot, fixtures, safety_distance_m=0.002)
    judge = DistanceEngine(fixtures, backend="brute")  # exhaustive, no coal
    q = robot.home_q.copy()
    closest, constrained = np.inf, 0
    for _ in range(1500):  # 1.5 s at 3 cm/s toward it: 4.5 cm, more than the gap
        out = ctrl.step(q, np.array([0.03, 0.0, 0.0]), DT)
        assert np.all(np.isfinite(out.qdot))
        constrained += out.status is ControlStatus.CONSTRAINED
        q = q + out.qdot * DT
        robot.update(q)
        d = judge.query(robot.capsule_segments(), robot.capsule_radii).distance
        closest = min(closest, float(d.min()))
    assert constrained > 0
    assert 0.002 - 1e-4 < closest < 0.004  # held at the margin, not stopped far away


def test_live_fixture_changes_reach_the_collision_model(robot):
    fixtures = FixtureSet()
    ctrl = _controller(robot, fixtures)
    n_caps = len(robot.capsule_names)
    ctrl.step(robot.home_q, np.zeros(3), DT)
    assert ctrl.placo_robot.collision_model.ngeoms == n_caps
    robot.update(robot.home_q)
    fixtures.add(_ball(robot.tip_position() + [0.03, 0.0, 0.0], 0.015, "a"))
    out = ctrl.step(robot.home_q, np.zeros(3), DT)
    cm = ctrl.placo_robot.collision_model
    assert cm.ngeoms == n_caps + 1 and len(cm.collisionPairs) == n_caps
    assert np.isfinite(out.diagnostics.min_distance_m)
    fixtures.remove("a")
    out = ctrl.step(robot.home_q, np.zeros(3), DT)
    assert ctrl.placo_robot.collision_model.ngeoms == n_caps
    assert out.diagnostics.min_distance_m == np.inf


def test_infeasible_start_and_bad_input_never_raise(robot):
    robot.update(robot.home_q)
    inside = _ball(robot.tip_position(), 0.03, "around_tip")  # the tip starts inside
    ctrl = _controller(robot, FixtureSet([inside]))
    out = ctrl.step(robot.home_q, np.array([0.05, 0.0, 0.0]), DT)
    assert np.all(np.isfinite(out.qdot)) and np.all(np.isfinite(out.force))
    # no command keeps the tip out of the ball it starts in: a stop, reported as infeasible
    assert out.status is ControlStatus.HOLD_INFEASIBLE and "infeasible" in out.diagnostics.message
    bad = ctrl.step(robot.home_q, np.array([np.nan, 0.0, 0.0]), DT)
    assert bad.status is ControlStatus.INVALID_INPUT and not bad.qdot.any()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"rcm_band_m": 0.0},
        {"tracking_weight": -1.0},
        {"roll_weight": -1.0},
        {"safety_distance_m": 0.05},  # above the activation distance
        {"activation_distance_m": float("inf")},
    ],
)
def test_params_are_validated(kwargs):
    with pytest.raises(InvalidInputError):
        PlacoParams(**kwargs)


def test_unknown_capsule_is_rejected(robot):
    with pytest.raises(InvalidInputError, match="unknown capsules"):
        _controller(robot, FixtureSet(), capsules=("wing",))
