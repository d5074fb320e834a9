"""Shared fixtures of the test suite."""

from __future__ import annotations

import os

# Offscreen rendering without a display: MuJoCo reads this when it is first imported,
# which a test module may do before anything of vfix.
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from vfix.fixtures import Fixture, FixtureSet
from vfix.robot import RobotModel, panda_lap_description


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    """The shipped arm (one per test module: tests move it with ``update``)."""
    return RobotModel(panda_lap_description())


@pytest.fixture(scope="module")
def ball_near_tip(robot: RobotModel):
    """``make(offset_m, radius_m, *, n, seed, inflation, name)``: a set of one fixture,
    ``n`` random points on a ball of ``radius_m`` [m] about the home tip + ``offset_m``
    [m] (base frame), merged at 10 µm.
    """

    def make(offset_m, radius_m: float, *, n: int, seed: int, inflation: float, name: str):
        robot.update(robot.home_q)
        u = np.random.default_rng(seed).normal(size=(n, 3))
        u /= np.linalg.norm(u, axis=1)[:, None]
        points = robot.tip_position() + offset_m + radius_m * u
        fixture = Fixture.from_points(points, merge_radius=1e-5, inflation=inflation, name=name)
        return FixtureSet([fixture])

    return make
