"""Shared fixtures of the test suite."""

from __future__ import annotations

import os

# Offscreen rendering without a display: MuJoCo reads this when it is first imported,
# which a test module may do before anything of vfix.
os.environ.setdefault("MUJOCO_GL", "egl")

import pytest

from vfix.robot import RobotModel, panda_lap_description


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    """The shipped arm (one per test module: tests move it with ``update``)."""
    return RobotModel(panda_lap_description())
