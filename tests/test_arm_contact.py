"""The contact test of marking: its test points and its bounding-sphere filter change
nothing but its speed (vfix.fixtures.arm_contact)."""

from __future__ import annotations

import numpy as np
import pytest

from vfix.errors import InvalidInputError
from vfix.fixtures.arm_contact import AXIS_STEP_M, TIP_CONTACT_M, arm_contact, axis_points
from vfix.stress.random_scene import SHAPES
from vfix.stress.random_scene import _random_shape as random_shape


def _configurations(robot, n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    span = robot.q_upper - robot.q_lower
    return [robot.q_lower + rng.uniform(0.05, 0.95, robot.nq) * span for _ in range(n)]


def test_axis_points_are_each_capsules_linspace_to_the_bit(robot):
    for q in _configurations(robot, 50, seed=1):
        robot.update(q)
        points, capsule, exempt = axis_points(robot)
        for k, (a, b) in enumerate(robot.capsule_segments()):
            length = float(np.linalg.norm(b - a))
            u = np.linspace(0.0, 1.0, max(2, int(np.ceil(length / AXIS_STEP_M)) + 1))
            np.testing.assert_array_equal(points[capsule == k], a + u[:, None] * (b - a))
            tip = (k == robot.shaft_index) & (u * length > length - TIP_CONTACT_M)
            np.testing.assert_array_equal(exempt[capsule == k], tip)


def _numpy_contact(robot, organs, marked) -> str | None:
    """The numpy contact test the compiled filter replaced: only the points within an
    organ's bounding sphere plus their radius are measured (an ellipsoid's approximate
    distance would find touches beyond it)."""
    points, capsule, exempt = axis_points(robot)
    radius = robot.capsule_radii[capsule]
    for name, organ in organs.items():
        reach = organ.bounding_radius + radius
        touching = np.sum((points - organ.center_in_base) ** 2, axis=1) <= reach**2
        touching[touching] = organ.signed_distance(points[touching]) <= radius[touching]
        if name == marked:
            touching &= ~exempt
        if touching.any():
            return f"{robot.capsule_names[capsule[np.argmax(touching)]]} touches {name}"
    return None


def test_arm_contact_is_the_numpy_test(robot):
    """Organs of every shape around the arm's own test points, some touching it and some
    not: the same first contact as the numpy test."""
    rng = np.random.default_rng(2)
    found = {True: 0, False: 0}

    for q in _configurations(robot, 60, seed=3):
        robot.update(q)
        points = axis_points(robot)[0]
        organs = {}
        for i, kind in enumerate(SHAPES):  # the stress generator's, within ~12 cm of the arm
            centre = points[rng.integers(len(points))] + rng.normal(size=3) * 0.12
            organs[f"{kind}{i}"] = random_shape(rng, kind, centre)
        marked = str(rng.choice(list(organs)))
        expected = _numpy_contact(robot, organs, marked)
        assert arm_contact(robot, organs, marked) == expected
        found[expected is None] += 1
    assert found[True] >= 10 and found[False] >= 10  # both outcomes were tested


def test_an_organ_centre_that_is_not_a_3_vector_is_refused(robot):
    class Flat:  # a user's shape with a 2-D centre: the compiled filter must not read it
        center_in_base = np.zeros(2)
        bounding_radius = 0.01

        def signed_distance(self, points):
            return np.ones(len(points))

    robot.update(robot.home_q)
    with pytest.raises(InvalidInputError, match="3-vector"):
        arm_contact(robot, {"flat": Flat()})
