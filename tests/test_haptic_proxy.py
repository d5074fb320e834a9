"""The master force of ``qp-haptic`` against its documented law
(:mod:`vfix.control.haptic_proxy`), integrated here from the controller's own commands.

Before the fix the spring's reference was the low-pass started from the previous
*constrained* command: against a wall it fell to 3.6 % of the operator's velocity, and a
steady push felt 0.18 N where the law gives 4 N.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vfix.control import ControlStatus, make_controller
from vfix.fixtures import Fixture, FixtureSet

DT = 1e-3
PUSH = np.array([0.05, 0.0, 0.0])  # 5 cm/s toward the box face beside the shaft


def _box(lo, hi) -> Fixture:
    corners = [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    return Fixture.from_points(np.array(corners), merge_radius=1e-6, inflation=1.0, name="box")


def _controller(robot, fixtures):
    trocar = robot.description.trocar_in_base
    c = make_controller("qp-haptic", robot, FixtureSet(fixtures), trocar)
    c.reset(robot.home_q)
    return c


def _law(robot, controller, v_des_of_cycle, n_cycles):
    """(library forces, the law's forces) over ``n_cycles`` from the home pose at rest."""
    p = controller.params
    K, tau, e_max = p.haptic_stiffness_n_per_m, p.haptic_leak_time_s, p.haptic_max_offset_m
    tau_f = 1.0 / (2.0 * math.pi * p.tip_filter_hz)
    q, e, v_f = robot.home_q.copy(), np.zeros(3), np.zeros(3)
    library, law = [], []
    for k in range(n_cycles):
        v_des = v_des_of_cycle(k)
        out = controller.step(q, v_des, DT)
        assert out.status in (ControlStatus.OK, ControlStatus.CONSTRAINED), out.diagnostics
        robot.update(q)
        J = robot.tip_jacobian()[:3]
        v_f = (DT * v_des + tau_f * v_f) / (DT + tau_f)
        e = (e + (J @ out.qdot - v_f) * DT) * math.exp(-DT / tau)
        e *= min(1.0, e_max / np.linalg.norm(e)) if e.any() else 1.0
        library.append(out.force.copy())
        law.append(K * e)
        q = q + out.qdot * DT
    return np.array(library), np.array(law)


def test_a_steady_push_into_a_wall_feels_the_documented_spring(robot) -> None:
    c = _controller(robot, [_box([0.46, -0.02, 0.09], [0.50, 0.02, 0.16])])
    library, law = _law(robot, c, lambda k: PUSH, 1500)
    p = c.params
    assert np.abs(library - law).max() < 1e-6 * p.haptic_stiffness_n_per_m
    ceiling = p.haptic_stiffness_n_per_m * p.haptic_max_offset_m  # 4 N
    assert np.linalg.norm(library[-1]) == pytest.approx(ceiling, rel=1e-9)
    assert library[-1][0] < 0.0  # back against the push


def test_free_motion_feels_nothing_of_the_filters_lag(robot) -> None:
    """Start, reverse, stop, with no fixture: the tip lags the hand by the low-pass
    (tau_f ~27 ms, 1.3 mm at 5 cm/s: 0.27 N at 200 N/m if it were rendered)."""
    c = _controller(robot, [])

    def hand(k: int) -> np.ndarray:
        return PUSH if k < 300 else (-PUSH if k < 600 else np.zeros(3))

    library, law = _law(robot, c, hand, 800)
    assert np.abs(library - law).max() < 1e-6 * c.params.haptic_stiffness_n_per_m
    assert np.linalg.norm(library, axis=1).max() < 0.1


def test_an_absurd_operator_speed_still_feels_the_wall(robot) -> None:
    """|v*| = 1e200 m/s: the offset's square overflowed and the clamp made the force 0."""
    c = _controller(robot, [_box([0.46, -0.02, 0.09], [0.50, 0.02, 0.16])])
    with np.errstate(over="ignore"):  # the overflow is the point of the case
        out = c.step(robot.home_q, np.array([1e200, 0.0, 0.0]), DT)
    ceiling = c.params.haptic_stiffness_n_per_m * c.params.haptic_max_offset_m
    assert np.all(np.isfinite(out.force))
    assert np.linalg.norm(out.force) == pytest.approx(ceiling, rel=1e-9)
