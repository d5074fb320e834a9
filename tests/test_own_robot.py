"""A user's own arm: a 6-DOF URDF written without any MuJoCo tags (``tests/data/own_arm``),
its ``robot.toml`` and a scenario beside it, run end to end through MuJoCo."""

from __future__ import annotations

from pathlib import Path

import pytest

from vfix.control import CONTROLLER_NAMES
from vfix.scenarios import load_scenario
from vfix.sim import compute_metrics, run_episode

SCENE = Path(__file__).parent / "data" / "own_arm" / "scene.toml"


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SCENE)


def test_the_scene_keeps_every_capsule_and_tool_frame_of_a_plain_urdf(scenario):
    from vfix.sim.episode_scene import scene_config
    from vfix.sim.scene import Scene

    scene = Scene(scenario.robot, scene_config(scenario, ()))
    assert scene.capsule_names == ("upper", "fore", "shaft")
    assert len(set(scene.capsule_geom_ids.tolist())) == 3
    assert scene.model.body("tip").id > 0 and scene.model.body("sb").id > 0


@pytest.mark.parametrize("controller", CONTROLLER_NAMES)
def test_a_users_six_dof_arm_runs_end_to_end(scenario, controller):
    m = compute_metrics(run_episode(scenario, controller))
    assert m.rate_limit_violations in (0, None)
    if controller == "qp":
        assert m.judge_collisions == 0 and m.max_fixture_penetration_m == 0.0
        assert m.goal_reached and m.max_rcm_error_m < 1e-4
        assert m.fallback_cycles == 0
