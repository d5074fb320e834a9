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
from vfix.fixtures import FixtureSet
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


def test_a_roll_of_1000_rad_s_keeps_the_shaft_in_the_trocar(robot) -> None:
    """The tip held still and a roll of 1000 rad/s asked for: 39 mm, then stopped to the end."""
    controller = make_controller("qp", robot, FixtureSet([]), robot.description.trocar_in_base)
    worst, outs = run(robot, controller, robot.home_q.copy(), lambda k: (np.zeros(3), 1e3), 2000)
    assert worst <= 0.2e-3
    assert not any(o.status.is_fallback for o, _ in outs)


@pytest.mark.parametrize("offset_mm", [1.5, 3.0])
def test_a_start_off_the_trocar_comes_back_to_it(robot, offset_mm) -> None:
    """At rest 1.5-3 mm off the trocar (beyond what the RCM equality reaches in a cycle):
    every cycle was a stop, forever (the soft RCM refused anything predicted beyond 1 mm).
    A soft-RCM answer that brings the shaft closer is taken, and reported."""
    q = robot.home_q.copy()
    lo, hi = 0.0, 0.05  # joint 1's offset that puts the shaft offset_mm off (bisection)
    for _ in range(60):
        mid = (lo + hi) / 2
        q[0] = robot.home_q[0] + mid
        lo, hi = (mid, hi) if lateral_rcm_error_m(robot, q) < offset_mm * 1e-3 else (lo, mid)
    q[0] = robot.home_q[0] + hi
    controller = make_controller("qp", robot, FixtureSet([]), robot.description.trocar_in_base)
    controller.reset(q)
    _, outs = run(robot, controller, q, lambda k: (np.zeros(3), 0.0), 1000)
    relaxed = [o for o, _ in outs if o.status is ControlStatus.RCM_RELAXED]
    assert relaxed and all("RCM softened" in o.diagnostics.message for o in relaxed)
    assert not any(o.status.is_safe_fallback for o, _ in outs)
    assert outs[-1][1] < 1e-6
    assert outs[-1][0].status is ControlStatus.OK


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


def test_placo_reports_its_dropped_band_and_stops_before_the_shaft_leaves(robot) -> None:
    """placo's RCM_RELAXED had no message, and nothing bounded the RCM error after it."""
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
    relaxed = [e for o, e in outs if o.status is ControlStatus.RCM_RELAXED]
    assert all(e <= 1.1e-3 for e in relaxed)
