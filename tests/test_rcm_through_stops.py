"""The shaft stays in the trocar whatever stops the QP filter: bad input at speed, a huge
roll rate, a start off the trocar. Kinematic loop (the joints integrate the command
exactly), the RCM measured independently: the trocar's distance to the shaft's axis.

Each of these cases moved the shaft 4-43 mm off the trocar before the stops were the
braking QP (RCM first) and the speed governor limited the request, and three of them
ended in a stop held to the end (the RCM equality out of reach).
"""

from __future__ import annotations

import numpy as np
import pytest

from vfix.control import ControlStatus, make_controller
from vfix.control.placo_controller import PlacoController
from vfix.control.speed_governor import SpeedGovernor
from vfix.distance import DistanceEngine
from vfix.fixtures import Fixture, FixtureSet
from vfix.robot import RobotModel

DT = 1e-3


def lateral_rcm_error_m(robot: RobotModel, q: np.ndarray) -> float:
    robot.update(q)
    a, b = robot.capsule_segments()[robot.capsule_names.index("shaft")]
    u = (b - a) / np.linalg.norm(b - a)
    w = robot.description.trocar_in_base - a
    return float(np.linalg.norm(w - (w @ u) * u))


def run(robot, controller, q, command, steps):
    """(worst RCM error [m], statuses, outputs) of ``steps`` cycles of ``command(k)``."""
    worst, outs = 0.0, []
    for k in range(steps):
        v, roll = command(k)
        out = controller.step(q, v, DT, roll)
        q = q + out.qdot * DT
        worst = max(worst, lateral_rcm_error_m(robot, q))
        outs.append((out, lateral_rcm_error_m(robot, q)))
    return worst, outs


@pytest.mark.parametrize("name", ["qp", "qp-haptic"])
def test_a_stop_on_bad_input_at_speed_keeps_the_shaft_in_the_trocar(robot, name) -> None:
    """0.5 m/s sideways, then 400 cycles of NaN (INVALID_INPUT, a stop), then at rest: the
    blind stop (the previous command scaled down in joint space) dragged the shaft 4.2 mm.
    """
    controller = make_controller(name, robot, FixtureSet([]), robot.description.trocar_in_base)
    side = np.array([0.3, 0.4, 0.0])

    def command(k):
        if 600 <= k < 1000:
            return np.full(3, np.nan), 0.0
        return (side if k < 600 else np.zeros(3)), 0.0

    worst, outs = run(robot, controller, robot.home_q.copy(), command, 1500)
    assert worst <= 0.2e-3
    stops = [(o, e) for o, e in outs[600:1000]]
    assert all(o.status is ControlStatus.INVALID_INPUT for o, _ in stops)
    braking = [(o, e) for o, e in stops if o.qdot.any()]  # then at rest: zero commands
    assert len(braking) > 100 and all("RCM kept" in o.diagnostics.message for o, _ in braking)
    # the stop's diagnostics say where the shaft is (they said 0 and inf)
    assert all(abs(o.diagnostics.rcm_error_m - e) < 1e-4 for o, e in braking[1:])
    assert outs[-1][0].status in (ControlStatus.OK, ControlStatus.CONSTRAINED)


def test_every_stop_reports_the_pose_it_stops_at(robot) -> None:
    """At 0.3 m/s toward a box, a fault inside ``step``, then bad input at rest: each stop's
    RCM error and distance are those of the arm where it is, judged by coal and the shaft's
    axis. The fault's stop was planned one cycle ahead of the measured arm (0.3 mm nearer
    the box than it was), and a stop at rest said 0 and inf.
    """
    box = Fixture.from_points(
        np.array([[x, y, z] for x in (0.40, 0.50) for y in (-0.05, 0.05) for z in (0.0, 0.10)]),
        merge_radius=1e-4, inflation=1.0, name="below",
    )  # fmt: skip
    fixtures = FixtureSet([box])
    controller = make_controller("qp", robot, fixtures, robot.description.trocar_in_base)
    coal = DistanceEngine(fixtures, backend="coal")

    def assert_reports_the_pose(out, q) -> None:
        assert out.status.is_safe_fallback and out.diagnostics.message
        robot.update(q)
        d = coal.query(robot.capsule_segments(), robot.capsule_radii).distance.min()
        assert abs(out.diagnostics.min_distance_m - d) < 1e-6
        assert abs(out.diagnostics.rcm_error_m - lateral_rcm_error_m(robot, q)) < 1e-7

    down, q = np.array([0.0, 0.0, -0.3]), robot.home_q.copy()
    _, outs = run(robot, controller, q, lambda k: (down, 0.0), 30)
    q = robot.home_q + DT * np.sum([o.qdot for o, _ in outs], axis=0)
    good_step = controller._step

    def planted_fault(*args):
        good_step(*args)
        raise RuntimeError("planted fault")

    controller._step = planted_fault
    out = controller.step(q, down, DT)
    assert "internal error" in out.diagnostics.message and out.qdot.any()
    assert_reports_the_pose(out, q)
    controller._step = good_step
    for _ in range(200):  # to rest
        q = q + out.qdot * DT
        out = controller.step(q, np.full(3, np.nan), DT)
    assert not out.qdot.any()
    assert_reports_the_pose(out, q)


@pytest.mark.parametrize("name", ["qp", "apf"])
@pytest.mark.parametrize(("dt", "max_rcm_m"), [(0.05, 0.5e-3), (0.1, 2e-3)])
def test_a_slow_loop_keeps_the_shaft_in_the_trocar(robot, name, dt, max_rcm_m) -> None:
    """A 20 or 10 Hz loop, the operator sweeping at 0.15 m/s: the RCM's correction
    (50/s) overshot by K dt - 1 a cycle and the shaft went 10-60 mm off the trocar with
    status OK (qp; apf 17-39 mm); the gain now acts as at most 1/dt. What remains is one
    cycle's curvature (the rows are linear in a step of 7-15 mm at the tip), corrected
    the next cycle.
    """
    controller = make_controller(name, robot, FixtureSet([]), robot.description.trocar_in_base)
    q, worst = robot.home_q.copy(), 0.0
    q[0] += 2e-5  # 0.01 mm off the trocar
    controller.reset(q)
    for k in range(round(2.0 / dt)):
        v = np.array([0.15 * np.sign(np.sin(5 * k * dt)), 0.1, -0.05])
        off_m = lateral_rcm_error_m(robot, q)
        out = controller.step(q, v, dt)
        if off_m > 1e-3:  # said, not hidden (the qp's rcm_fallback_max_m, apf's report limit)
            assert out.status is ControlStatus.RECOVERING
            assert f"{off_m * 1e3:.2f} mm off the trocar" in out.diagnostics.message
        else:
            assert not out.status.is_fallback, out.diagnostics.message
        q = q + out.qdot * dt
        worst = max(worst, lateral_rcm_error_m(robot, q))
    assert worst <= max_rcm_m


def trocar_along_shaft_m(robot: RobotModel, q: np.ndarray) -> tuple[float, float]:
    """(the trocar's distance along the shaft from its base [m], the shaft's length [m])."""
    robot.update(q)
    _, base = robot.shaft_pose()
    axis = robot.tip_position() - base
    length = float(np.linalg.norm(axis))
    return float((robot.description.trocar_in_base - base) @ axis) / length, length


@pytest.mark.parametrize("direction", [1.0, -1.0])  # out, in
def test_the_instrument_is_neither_pulled_out_nor_pushed_through(robot, direction) -> None:
    """An operator pulling the instrument out at 0.1 m/s (or pushing it in) for 6 s: the
    RCM rows held the trocar on the shaft's axis line only, and the tip came 40 mm out of
    the body (the trocar 51 mm behind the shaft's base) with status OK. Now the trocar
    stays the insertion margin (10 mm) from both ends of the shaft.
    """
    controller = make_controller("qp", robot, FixtureSet([]), robot.description.trocar_in_base)
    margin = 0.01  # QPFilterParams.insertion_margin_m, checked last (it is new)
    q, along = robot.home_q.copy(), []
    for _ in range(6000):
        robot.update(q)
        out_of_the_body = -robot.tip_rotation()[:, 2]  # toward the shaft's base
        out = controller.step(q, direction * 0.1 * out_of_the_body, DT)
        assert not out.status.is_fallback, out.diagnostics.message
        q = q + out.qdot * DT
        along.append(trocar_along_shaft_m(robot, q))
    s, length = np.array(along).T
    assert s.min() >= margin - 1e-4 and s.max() <= length.min() - margin + 1e-4
    assert (s.max() if direction > 0 else length[-1] - s.min()) > length[-1] - 2 * margin
    assert lateral_rcm_error_m(robot, q) < 1e-4
    assert controller.params.insertion_margin_m == margin


@pytest.mark.parametrize("case", ["reversing, seed 0", "reversing, seed 3", "pull, then NaN"])
def test_a_fast_pull_keeps_the_insertion_limit(robot, case) -> None:
    """1000 m/s along the shaft: reversing with a lateral slide, or out and then NaN (from
    cycle 260 every cycle a stop). The insertion row braked from the rate alone at its
    full budget, and the trocar went 8-22 mm past its limit (the tip 12 mm out of the
    body); the stop left the row out (the tip 6.6 mm out).
    """
    seed = 3 if case.endswith("3") else 0
    rng = np.random.default_rng(seed)
    f_rev, phase, up = 0.7, 0.0, np.array([0.0, 0.0, 1.0])
    if seed:
        f_rev, phase, up = rng.uniform(0.3, 2.0), rng.uniform(0, 6.28), rng.normal(size=3)
    controller = make_controller("qp", robot, FixtureSet([]), robot.description.trocar_in_base)
    q, ends = robot.home_q.copy(), []
    for k in range(3000 if case.startswith("reversing") else 1500):
        robot.update(q)
        z, t = robot.tip_rotation()[:, 2], k * DT
        x = np.cross(z, up) / np.linalg.norm(np.cross(z, up))
        v = 1e3 * (
            z * np.sign(np.sin(2 * np.pi * f_rev * t + phase)) + 0.5 * x * np.sign(np.cos(5 * t))
        )
        if case == "pull, then NaN":
            v = -1e3 * z if k < 260 else np.full(3, np.nan)
        q = q + controller.step(q, v, DT).qdot * DT
        s, length = trocar_along_shaft_m(robot, q)
        ends.append(min(s, length - s))
    assert min(ends) >= 0.01 - 1e-4
    assert lateral_rcm_error_m(robot, q) < 1e-4


def test_a_roll_of_1000_rad_s_keeps_the_shaft_in_the_trocar(robot) -> None:
    """The tip held still and a roll of 1000 rad/s asked for: 39 mm, then stopped to the end."""
    controller = make_controller("qp", robot, FixtureSet([]), robot.description.trocar_in_base)
    worst, outs = run(robot, controller, robot.home_q.copy(), lambda k: (np.zeros(3), 1e3), 2000)
    assert worst <= 0.2e-3
    assert not any(o.status.is_fallback for o, _ in outs)


def _off_trocar(robot: RobotModel, offset_m: float) -> np.ndarray:
    """The home pose with joint 1 turned until the shaft is ``offset_m`` off (bisection)."""
    q, lo, hi = robot.home_q.copy(), 0.0, 0.2
    for _ in range(60):
        mid = (lo + hi) / 2
        q[0] = robot.home_q[0] + mid
        lo, hi = (mid, hi) if lateral_rcm_error_m(robot, q) < offset_m else (lo, mid)
    q[0] = robot.home_q[0] + hi
    return q


@pytest.mark.parametrize("offset_mm", [1.5, 3.0])
def test_a_start_off_the_trocar_comes_back_to_it(robot, offset_mm) -> None:
    """At rest 1.5-3 mm off the trocar (beyond what the RCM equality reaches in a cycle):
    every cycle was a stop, forever (the soft RCM refused anything predicted beyond 1 mm).
    A soft-RCM answer that brings the shaft closer is taken, and reported."""
    q = _off_trocar(robot, offset_mm * 1e-3)
    controller = make_controller("qp", robot, FixtureSet([]), robot.description.trocar_in_base)
    controller.reset(q)
    _, outs = run(robot, controller, q, lambda k: (np.zeros(3), 0.0), 1000)
    relaxed = [o for o, _ in outs if o.status is ControlStatus.RCM_RELAXED]
    assert relaxed and all("RCM softened" in o.diagnostics.message for o in relaxed)
    assert not any(o.status.is_safe_fallback for o, _ in outs)
    assert outs[-1][1] < 1e-6
    assert outs[-1][0].status is ControlStatus.OK


@pytest.mark.parametrize("rcm_mode", ["equality", "band"])
@pytest.mark.parametrize("offset_mm", [2.0, 10.0])
def test_every_cycle_with_the_shaft_off_the_trocar_says_so(robot, rcm_mode, offset_mm) -> None:
    """Coming back from 2-10 mm off the trocar, the cycles after the first few relaxed
    ones were status OK with no message while the shaft was still up to 6.9 mm off (the
    band never left OK)."""
    q = _off_trocar(robot, offset_mm * 1e-3)
    trocar = robot.description.trocar_in_base
    controller = make_controller("qp", robot, FixtureSet([]), trocar, rcm_mode=rcm_mode)
    controller.reset(q)
    for k in range(600):
        error = lateral_rcm_error_m(robot, q)
        out = controller.step(q, np.zeros(3), DT)
        if error > controller.params.rcm_fallback_max_m:
            assert out.status.is_fallback, (k, error, out.status)
            assert f"{error * 1e3:.2f} mm off the trocar" in out.diagnostics.message
        q = q + out.qdot * DT
    band = controller.params.rcm_band_m * np.sqrt(2) if rcm_mode == "band" else 0.0
    assert lateral_rcm_error_m(robot, q) < band + 1e-4  # the band: within it on each axis


@pytest.mark.parametrize("end", ["base", "tip"])
def test_a_start_off_the_trocar_and_beyond_an_insertion_limit_comes_back(robot, end) -> None:
    """At rest 14 mm off the trocar with the trocar 2 mm past an insertion limit, the
    insertion row's bound was planned from the RCM-corrected rate (0.13 m/s along the
    shaft) alone, unreachable from rest: every fallback was infeasible, and the filter
    stayed stopped with a zero command for good."""
    from scipy.optimize import least_squares

    controller = make_controller("qp", robot, FixtureSet([]), robot.description.trocar_in_base)
    lo, hi = controller.insertion.limits_m
    target = lo - 2e-3 if end == "base" else hi + 2e-3

    def residual(q):  # (lateral error - 14 mm, along-shaft coordinate - target)
        robot.update(q)
        r = robot.rcm(robot.description.trocar_in_base)[0]
        return [np.hypot(*r[:2]) - 14e-3, r[2] - target, *(1e-2 * (q - robot.home_q))]

    q = least_squares(residual, robot.home_q, xtol=1e-14, ftol=1e-14).x
    assert abs(residual(q)[0]) < 1e-3 and abs(residual(q)[1]) < 1e-3  # the case, near enough
    controller.reset(q)
    _, outs = run(robot, controller, q, lambda k: (np.zeros(3), 0.0), 1500)
    assert outs[-1][1] < 1e-5
    assert controller.insertion.inside_m > 0.0
    assert not any(o.status.is_safe_fallback for o, _ in outs[-100:])


def test_requests_beyond_any_arm_are_governed_not_blamed_on_the_solver(robot) -> None:
    """From about 1e10 m/s the QP's cost lost its rows' precision: an RCM relaxed, then a
    stop reported as the solver's; from 1.3e154 m/s the request's norm overflowed."""
    trocar = robot.description.trocar_in_base
    for v, roll in [(1e10, 0.0), (1e16, 0.0), (1.7e308, 0.0), (0.0, 1e155)]:
        controller = make_controller("qp", robot, FixtureSet([]), trocar)
        out = controller.step(robot.home_q, np.array([v, -v, v]), DT, roll)
        assert out.status is ControlStatus.CONSTRAINED, (v, roll, out.diagnostics.message)
        assert np.max(np.abs(out.qdot)) <= controller.rate_limit_rad_s2 * DT * (1 + 1e-9)


def test_the_governor_limits_the_request_as_its_formula_says(robot) -> None:
    """v* = v min(1, c/|v|), c = |J qdot_prev| (1 - s)/(s - beta), and the roll alike."""
    rng = np.random.default_rng(0)
    J, roll_row = rng.normal(size=(3, 7)), rng.normal(size=7)
    v_max, beta = np.full(7, 2.0), 0.7
    for _ in range(200):
        qdot = rng.uniform(-2.0, 2.0, size=7)
        v, roll = rng.normal(size=3) * 10.0 ** rng.uniform(-3, 3), rng.normal() * 10.0
        s = np.max(np.abs(qdot) / v_max)
        share = max(1.0 - s, 0.0) / (s - beta) if s > beta else np.inf
        expected = min(
            1.0,
            np.linalg.norm(J @ qdot) * share / np.linalg.norm(v),
            abs(roll_row @ qdot) * share / abs(roll),
        )
        governor = SpeedGovernor(qdot, v_max, J, roll_row, beta)
        v_star, roll_star = governor.target(v, roll)
        assert governor.active == (expected < 1.0)
        np.testing.assert_allclose(v_star, v * expected, rtol=1e-12, atol=0)
        assert roll_star == pytest.approx(roll * expected, rel=1e-12, abs=0)


def test_placo_reports_its_dropped_band_and_brings_the_shaft_back(robot) -> None:
    """placo's RCM_RELAXED had no message, and nothing bounded the RCM error after it;
    a blind stop (300 NaN cycles) that levers the shaft off the trocar then held it
    there for good: now every relaxed cycle is within the band or moves it back."""
    controller = make_controller("placo", robot, FixtureSet([]), robot.description.trocar_in_base)
    assert isinstance(controller, PlacoController)
    rng = np.random.default_rng(1)

    def command(k):
        if 600 <= k < 900:
            return np.full(3, np.nan), 0.0
        return rng.normal(size=3) * 3.0, 1e3

    _, outs = run(robot, controller, robot.home_q.copy(), command, 1500)
    fallbacks = [o for o, _ in outs if o.status.is_fallback]
    assert all(o.diagnostics.message for o in fallbacks)
    relaxed = [(o, e) for o, e in outs if o.status is ControlStatus.RCM_RELAXED]
    assert all(e <= 1.1e-3 or e < o.diagnostics.rcm_error_m for o, e in relaxed)
