"""The paper's force law (against finite differences and the literal cross-product form)
and the APF controller in closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from vfix.control import (
    APFController,
    APFParams,
    ControlStatus,
    RCMTrackingParams,
    apf_forces,
    guiding_force,
    lever_ratio,
    rcm_tracking_qdot,
    repulsive_force,
    repulsive_potential,
)
from vfix.control.apf_forces import MIN_DISTANCE_M
from vfix.errors import InvalidInputError
from vfix.fixtures import Fixture, FixtureSet

LAM, GAMMA, D_TH = 5e-7, 2e-3, 0.02


def _ball(centre, radius, name, n=40, seed=0) -> Fixture:
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    return Fixture.from_points(
        np.asarray(centre) + radius * u, merge_radius=1e-5, inflation=1.0, name=name
    )


def _unit(v):
    return v / np.linalg.norm(v)


# --- force law ---------------------------------------------------------------------------
def test_repulsive_force_is_minus_gradient_of_potential():
    rng = np.random.default_rng(1)
    for _ in range(50):
        s = rng.normal(size=3)
        p1 = s + _unit(rng.normal(size=3)) * rng.uniform(0.002, 0.019)

        def energy(p, s=s):
            return repulsive_potential(np.linalg.norm(s - p), gain=LAM, threshold_m=D_TH)

        h = 1e-7
        grad = np.array([(energy(p1 + h * e) - energy(p1 - h * e)) / (2 * h) for e in np.eye(3)])
        d_vec = s - p1
        force = repulsive_force(np.linalg.norm(d_vec), _unit(d_vec), gain=LAM, threshold_m=D_TH)
        np.testing.assert_allclose(force, -grad, rtol=1e-5, atol=1e-9 * np.abs(grad).max())
        assert force @ d_vec < 0  # pushes P1 away from the fixture


def test_guiding_force_matches_literal_cross_product_form_with_the_text_sign():
    rng = np.random.default_rng(2)
    for _ in range(50):
        d_vec = _unit(rng.normal(size=3)) * rng.uniform(0.001, 0.019)
        v = rng.normal(size=3) * 0.05
        d = np.linalg.norm(d_vec)
        omega = np.cross(v, d_vec)
        literal = GAMMA * (1 / d - 1 / D_TH) / d**3 * np.cross(omega, -d_vec)
        force = guiding_force(d, d_vec / d, v, gain=GAMMA, threshold_m=D_TH)
        np.testing.assert_allclose(force, literal, rtol=1e-9, atol=1e-15)
        assert abs(force @ d_vec) <= 1e-12 * np.linalg.norm(force) * d  # perpendicular to D
        v_perp = v - (v @ d_vec) * d_vec / d**2
        assert force @ v_perp >= 0  # helps the tangential motion (the text, Figure 11)
        np.testing.assert_allclose(
            np.linalg.norm(force), GAMMA * (1 / d - 1 / D_TH) * np.linalg.norm(v_perp) / d
        )


def test_guiding_force_is_zero_for_velocity_along_d():
    n = _unit(np.array([0.3, -0.2, 0.9]))
    for speed in (-0.1, 0.02, 0.5):
        f = guiding_force(0.005, n, speed * n, gain=GAMMA, threshold_m=D_TH)
        assert np.linalg.norm(f) < 1e-12


@pytest.mark.parametrize("d", [D_TH, D_TH * 1.0001, 0.5, np.inf])
def test_forces_vanish_at_and_beyond_threshold(d):
    n, v = np.array([0.0, 0.0, 1.0]), np.array([0.1, 0.0, 0.0])
    assert repulsive_potential(d, gain=LAM, threshold_m=D_TH) == 0.0
    assert not repulsive_force(d, n, gain=LAM, threshold_m=D_TH).any()
    assert not guiding_force(d, n, v, gain=GAMMA, threshold_m=D_TH).any()
    assert np.linalg.norm(repulsive_force(D_TH * 0.999, n, gain=LAM, threshold_m=D_TH)) > 0


@pytest.mark.parametrize("d", [0.0, -0.01, 1e-12, MIN_DISTANCE_M / 2])
def test_contact_and_penetration_are_clamped_finite(d):
    n, v = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.1, 0.0])
    f_r = repulsive_force(d, n, gain=LAM, threshold_m=D_TH)
    f_g = guiding_force(d, n, v, gain=GAMMA, threshold_m=D_TH)
    clamped = repulsive_force(MIN_DISTANCE_M, n, gain=LAM, threshold_m=D_TH)
    assert np.all(np.isfinite(f_r)) and np.all(np.isfinite(f_g))
    np.testing.assert_array_equal(f_r, clamped)
    assert f_r[0] < 0  # still pushes out of the fixture
    with pytest.raises(InvalidInputError):
        repulsive_force(np.nan, n, gain=LAM, threshold_m=D_TH)


def test_lever_mapping_k_and_tip_equivalents():
    q, p = np.array([0.0, 0.0, 0.3]), np.array([0.0, 0.0, 0.1])
    assert lever_ratio(p, q, p) == 1.0  # closest point at the tip: k = 1
    assert lever_ratio(p, q, (p + q) / 2) == pytest.approx(2.0)
    assert lever_ratio(p, q, q + 0.25 * (p - q)) == pytest.approx(4.0)
    k_at_fulcrum = lever_ratio(p, q, q, min_lever_arm_m=1e-3)
    assert k_at_fulcrum == pytest.approx(0.2 / 1e-3)  # clamped, finite
    n, v_tip = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.08, 0.01])
    p1 = q + 0.5 * (p - q)
    out = apf_forces(
        0.006, n, p1, p, q, v_tip, repulsive_gain=LAM, guiding_gain=GAMMA, threshold_m=D_TH
    )
    assert out.k == pytest.approx(2.0)
    np.testing.assert_allclose(out.repulsive, repulsive_force(0.006, n, gain=LAM, threshold_m=D_TH))
    # V_P1 = V_tip / k
    np.testing.assert_allclose(
        out.guiding, guiding_force(0.006, n, v_tip / 2.0, gain=GAMMA, threshold_m=D_TH)
    )
    np.testing.assert_allclose(out.at_tip, (out.repulsive + out.guiding) / 2.0)
    assert out.distance == 0.006
    no_guide = apf_forces(
        0.006, n, p1, p, q, v_tip, repulsive_gain=LAM, guiding_gain=0.0, threshold_m=D_TH
    )
    assert not no_guide.guiding.any()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"threshold_m": 0.0},
        {"threshold_m": -0.01},
        {"repulsive_gain": -1.0},
        {"guiding_gain": -1e-3},
        {"admittance_gain": -0.1},
        {"max_force_n": 0.0},
        {"min_distance_m": 0.05},  # above the threshold
        {"mode": "attractive"},
        {"aggregation": "mean"},
        {"threshold_m": float("nan")},
    ],
)
def test_apf_params_are_validated(kwargs):
    with pytest.raises(InvalidInputError):
        APFParams(**kwargs)


@pytest.mark.parametrize(
    "kwargs", [{"rcm_gain_per_s": -1.0}, {"damping": -1e-6}, {"rcm_weight": 0.0}]
)
def test_tracking_params_are_validated(kwargs):
    with pytest.raises(InvalidInputError):
        RCMTrackingParams(**kwargs)


def test_law_functions_validate_their_arguments():
    n = np.array([1.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError):
        repulsive_force(0.01, n, gain=-1.0, threshold_m=D_TH)
    with pytest.raises(InvalidInputError):
        guiding_force(0.01, n, n, gain=GAMMA, threshold_m=0.0)


def test_tracking_follows_the_tip_velocity_and_scales_into_the_limits(robot):
    q, trocar = robot.home_q, robot.description.trocar_in_base
    robot.update(q)
    J_tip, (_, J_r) = robot.tip_jacobian(), robot.rcm(trocar)
    v = np.array([0.02, -0.01, 0.005])
    small = rcm_tracking_qdot(robot, q, trocar, v, roll_rate=0.1)
    assert small.scale == 1.0
    np.testing.assert_allclose(J_tip[:3] @ small.qdot, v, atol=1e-7)  # damping bias only
    np.testing.assert_allclose(robot.tip_rotation()[:, 2] @ J_tip[3:] @ small.qdot, 0.1, atol=1e-6)
    big = rcm_tracking_qdot(robot, q, trocar, 1000 * v)
    assert 0.0 < big.scale < 1.0
    assert np.all(np.abs(big.qdot) <= robot.v_max * (1 + 1e-12))
    assert np.max(np.abs(big.qdot) / robot.v_max) == pytest.approx(1.0)  # one joint at its limit
    v_big = J_tip[:3] @ big.qdot
    np.testing.assert_allclose(v_big / np.linalg.norm(v_big), v / np.linalg.norm(v), atol=1e-6)
    assert np.linalg.norm(J_r[:2] @ big.qdot) < 1e-6  # the shaft still pivots at the trocar


# --- controller --------------------------------------------------------------------------
def _controller(robot, fixtures, **params) -> APFController:
    return APFController(
        robot, fixtures, robot.description.trocar_in_base, params=APFParams(**params)
    )


def test_free_motion_tracks_command_and_holds_rcm(robot):
    ctrl = _controller(robot, FixtureSet())
    q, dt, trocar = robot.home_q.copy(), 1e-3, robot.description.trocar_in_base
    robot.update(q)
    p_start = robot.tip_position()
    v = np.array([0.03, -0.02, 0.01])
    worst = 0.0
    for _ in range(600):
        out = ctrl.step(q, v, dt)
        assert out.status is ControlStatus.OK and not out.force.any()
        q = q + out.qdot * dt
        robot.update(q)
        worst = max(worst, float(np.linalg.norm(robot.rcm(trocar)[0][:2])))
    assert worst < 1e-5  # RCM held [m]
    np.testing.assert_allclose(robot.tip_position() - p_start, v * 0.6, atol=2e-4)


def test_force_points_away_from_the_closest_fixture(robot):
    robot.update(robot.home_q)
    tip = robot.tip_position()
    near = _ball(tip + [0.025, 0.0, 0.0], 0.015, "near")  # surface ~6 mm from the shaft
    far = _ball(tip + [-0.2, 0.0, 0.0], 0.015, "far")
    ctrl = _controller(robot, FixtureSet([near, far]))
    out = ctrl.step(robot.home_q, np.zeros(3), 1e-3)
    assert out.status is ControlStatus.CONSTRAINED
    assert out.diagnostics.active_constraints == 1
    assert 0.0 < out.diagnostics.min_distance_m < D_TH
    assert out.force[0] < 0 and abs(out.force[0]) > 10 * np.abs(out.force[1:]).max()
    assert len(ctrl.last_forces) == 1 and ctrl.last_forces[0].k >= 1.0


def test_guided_mode_adds_a_tangential_force_and_sum_uses_every_fixture(robot):
    robot.update(robot.home_q)
    tip = robot.tip_position()
    fixtures = FixtureSet(
        [
            _ball(tip + [0.022, 0.0, 0.0], 0.012, "a"),
            _ball(tip + [-0.024, 0.0, 0.0], 0.012, "b", seed=1),
        ]
    )
    v = np.array([0.0, 0.05, 0.0])  # tangential to both
    rep = _controller(robot, fixtures).step(robot.home_q, v, 1e-3)
    guided_ctrl = _controller(robot, fixtures, mode="repulsive+guiding")
    guided = guided_ctrl.step(robot.home_q, v, 1e-3)
    (pair,) = guided_ctrl.last_forces
    extra = guided.force - rep.force  # the guiding force at the tip, F_g / k
    np.testing.assert_allclose(extra, pair.guiding / pair.k, rtol=1e-9, atol=1e-12)
    assert extra @ v > 0  # along the motion
    assert abs(extra @ pair.repulsive) < 1e-9 * np.linalg.norm(extra) * np.linalg.norm(
        pair.repulsive
    )
    summed = _controller(robot, fixtures, aggregation="sum")
    summed.step(robot.home_q, v, 1e-3)
    assert len(summed.last_forces) == 2


def test_step_never_returns_nan(robot):
    robot.update(robot.home_q)
    tip = robot.tip_position()
    touching = _ball(tip + [0.004, 0.0, 0.0], 0.01, "inside")  # the tip is inside it
    ctrl = _controller(
        robot, FixtureSet([touching]), mode="repulsive+guiding", admittance_gain=0.05
    )
    rng = np.random.default_rng(3)
    for _ in range(30):
        q = robot.home_q + rng.normal(scale=0.05, size=robot.nq)
        out = ctrl.step(q, rng.normal(scale=0.05, size=3), 1e-3, roll_rate=rng.normal())
        # The force law's own answer, not the base class's safety net (which would turn a
        # NaN into a hold): finite inside a fixture too.
        assert not out.status.is_safe_fallback, out.diagnostics.message
        assert np.all(np.isfinite(out.qdot)) and np.all(np.isfinite(out.force))
        assert np.all(np.abs(out.qdot) <= robot.v_max + 1e-12)
        assert np.linalg.norm(out.force) <= ctrl.params.max_force_n + 1e-9
    bad = ctrl.step(np.full(robot.nq, np.nan), np.zeros(3), 1e-3)
    # A controlled stop: the last command, decelerated by one step of the stop.
    assert bad.status is ControlStatus.INVALID_INPUT
    assert np.all(np.abs(bad.qdot - out.qdot) <= ctrl.stop_decel_rad_s2 * 1e-3 + 1e-12)
    assert np.all(np.abs(bad.qdot) <= np.abs(out.qdot)) and np.any(bad.qdot)


def test_admittance_keeps_the_slave_off_the_fixture(robot):
    robot.update(robot.home_q)
    tip = robot.tip_position()
    fixture = _ball(tip + [0.05, 0.0, 0.0], 0.02, "wall")
    ctrl = _controller(robot, FixtureSet([fixture]), admittance_gain=0.05)
    q, dt = robot.home_q.copy(), 1e-3
    distances = []
    for _ in range(2500):  # 2.5 s at 2 cm/s straight at it: 5 cm, more than the gap
        out = ctrl.step(q, np.array([0.02, 0.0, 0.0]), dt)
        q = q + out.qdot * dt
        distances.append(out.diagnostics.min_distance_m)
    assert min(distances) > 0.003
    assert distances[-1] < D_TH  # it did reach the field


def test_the_controllers_forces_are_the_laws_summed_and_saturated(robot):
    """Every pair's forces in the compiled cycle equal the public law's (`apf_forces` on
    the engine's own closest points), their tip sum is the master force, and a force above
    `max_force_n` keeps its direction; a fixture added beyond the first set's size is
    picked up (the cycle's buffers grow)."""
    robot.update(robot.home_q)
    tip = robot.tip_position()
    fixtures = FixtureSet([_ball(tip + [0.022, 0.0, 0.0], 0.012, "a")])
    v = np.array([0.0, 0.05, 0.01])
    ctrl = _controller(robot, fixtures, mode="repulsive+guiding", aggregation="sum")
    fixtures.add(_ball(tip + [-0.024, 0.004, 0.0], 0.012, "b", seed=1))
    fixtures.add(_ball(tip + [0.0, 0.021, 0.0], 0.01, "c", seed=2))
    f_tip, used, min_d = ctrl.forces(v)
    assert len(used) == 3
    segment = robot.shaft_inside_segment(robot.description.trocar_in_base)
    res = ctrl.engine.query(segment[None], robot.capsule_radii[[robot.shaft_index]])
    assert min_d == res.distance[0].min()
    for pair in used:
        m = int(np.flatnonzero(res.distance[0] == pair.distance)[0])
        law = apf_forces(
            pair.distance, res.normal[0, m], res.point_on_segment[0, m], segment[1], segment[0],
            v, repulsive_gain=LAM, guiding_gain=GAMMA, threshold_m=D_TH,
        )  # fmt: skip
        for part in ("repulsive", "guiding", "at_tip"):
            np.testing.assert_array_equal(getattr(pair, part), getattr(law, part))
        assert pair.k == law.k
    np.testing.assert_allclose(f_tip, sum(p.at_tip for p in used), rtol=1e-15, atol=0)
    weak = _controller(robot, fixtures, aggregation="sum", max_force_n=0.01)
    f_weak, used_weak, _ = weak.forces(v)
    unsaturated = sum(p.at_tip for p in used_weak)
    assert np.linalg.norm(unsaturated) > 0.01
    np.testing.assert_allclose(np.linalg.norm(f_weak), 0.01, rtol=1e-12)
    np.testing.assert_allclose(f_weak / 0.01, _unit(unsaturated), rtol=1e-12)


@pytest.mark.parametrize("bad", [[0.1, 0.2], np.zeros(4), "fast", None])
def test_compiled_steps_refuse_vectors_of_the_wrong_size(robot, bad):
    """The compiled hand, servo and tracker read exactly the sizes they expect and
    nothing checks after them: a wrong vector is an InvalidInputError, not a read past
    an array."""
    from vfix.control import RCMTracker
    from vfix.sim import Operator, OperatorParams, Scene, SceneConfig
    from vfix.sim.operator import Goal

    trocar, q = robot.description.trocar_in_base, robot.home_q
    robot.update(q)
    tracker = RCMTracker(robot)
    hand = Operator(OperatorParams(), (Goal(np.zeros(3), 1.0),), np.zeros(3), seed=0)
    scene = Scene(robot.description, SceneConfig(organs=(), trocar_in_base=trocar))
    for call in (
        lambda: tracker.qdot(q, trocar, bad),
        lambda: tracker.qdot(q, bad, np.zeros(3)),
        lambda: tracker.qdot(bad, trocar, np.zeros(3)),
        lambda: hand.command(0.0, bad),
        lambda: hand.step(0.0, bad, 1e-3),
        lambda: scene.end_cycle(bad, 1e-3),
    ):
        with pytest.raises(InvalidInputError):
            call()
