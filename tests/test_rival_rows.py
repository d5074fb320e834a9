"""A box beside the trocar, spanning both sides of it: where the shaft pivots past parallel
to its face, the closest point jumps from one end of the face to the other
(:mod:`vfix.control.constraints.rival_points`). Under a roll the shaft went 1.04 mm
inside the safety distance, into the box, while the filter said "moving it out".

The judge here is exact and the library's own distances play no part: the distance of the
shaft's axis to an axis-aligned box is a convex function of the axis parameter, minimised
by golden-section search on clipped point distances.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vfix.control import ControlStatus, QPFilter
from vfix.control.qp_filter import BREACH_TOLERANCE_M
from vfix.fixtures import Fixture, FixtureSet

DT = 1e-3
GAP_M = 0.0015  # from the shaft's surface to the box at the home pose


def _segment_box_distance(a, b, lo, hi) -> float:
    def at(t: float) -> float:
        p = a + t * (b - a)
        return float(np.linalg.norm(p - np.clip(p, lo, hi)))

    left, right, ratio = 0.0, 1.0, (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(80):
        m1, m2 = right - ratio * (right - left), left + ratio * (right - left)
        if at(m1) <= at(m2):
            right = m2
        else:
            left = m1
    return min(at(0.0), at(1.0), at(0.5 * (left + right)))


@pytest.mark.parametrize("side", [1.0, -1.0])
@pytest.mark.parametrize("roll", [lambda t: 3.0 * np.sign(np.sin(9 * t)), lambda t: 3.0])
def test_a_rolling_shaft_pivoting_beside_a_box_at_the_trocar_keeps_its_distance(
    robot, side, roll
) -> None:
    trocar = robot.description.trocar_in_base
    radius = float(robot.capsule_radii[robot.shaft_index])
    x0 = trocar[0] + side * (radius + GAP_M)  # the shaft passes through the trocar
    xs = sorted((x0, x0 + side * 0.02))
    lo = np.array([xs[0], -0.02, trocar[2] - 0.02])
    hi = np.array([xs[1], 0.02, trocar[2] + 0.02])
    corners = [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    fixture = Fixture.from_points(np.array(corners), merge_radius=1e-4, inflation=1.0, name="wall")
    controller = QPFilter(robot, FixtureSet([fixture]), trocar)
    d_s = controller.params.safety_distance_m
    q = robot.home_q.copy()
    controller.reset(q)
    worst, statuses = math.inf, set()
    for k in range(1400):
        t = k * DT
        v = np.array([0.2 * np.sign(np.sin(3 * t)), 0.1 * np.sin(5 * t), 0.05 * np.sin(2 * t)])
        out = controller.step(q, v, DT, roll(t))
        statuses.add(out.status)
        q = q + out.qdot * DT
        robot.update(q)
        a, b = robot.capsule_segments()[robot.shaft_index]
        worst = min(worst, _segment_box_distance(a, b, lo, hi) - radius)
    assert statuses <= {ControlStatus.OK, ControlStatus.CONSTRAINED}, statuses
    assert worst >= d_s - BREACH_TOLERANCE_M, worst
