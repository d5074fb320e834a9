"""A user's own arm: a 6-DOF URDF written without any MuJoCo tags (``tests/data/own_arm``),
its ``robot.toml`` and a scenario beside it, run end to end through MuJoCo."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vfix.control import CONTROLLER_NAMES, ControlStatus, make_controller
from vfix.errors import RobotModelError
from vfix.fixtures import FixtureSet
from vfix.robot import RobotDescription, RobotModel, solve_tip_ik
from vfix.scenarios import load_scenario
from vfix.sim import compute_metrics, run_episode

DATA = Path(__file__).parent / "data" / "own_arm"
SCENE = DATA / "scene.toml"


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


def _runs_end_to_end(scenario, controller: str) -> None:
    """Every controller within its rate limit; the QP filter also safe, on target, exact
    at the trocar and without a fallback.
    """
    m = compute_metrics(run_episode(scenario, controller))
    assert m.rate_limit_violations in (0, None)
    if controller == "qp":
        assert m.judge_collisions == 0 and m.max_fixture_penetration_m == 0.0
        assert m.goal_reached and m.max_rcm_error_m < 1e-4
        assert m.fallback_cycles == 0


@pytest.mark.parametrize("controller", CONTROLLER_NAMES)
def test_a_users_six_dof_arm_runs_end_to_end(scenario, controller):
    _runs_end_to_end(scenario, controller)


_FIXED_SHAFT = """  <joint name="f1" type="fixed">
    <parent link="l6"/>
    <child link="sb"/>
    <origin xyz="0 0 0"/>
  </joint>"""
_INSERTION = """  <joint name="j7" type="prismatic">
    <parent link="l6"/>
    <child link="sb"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.05" upper="0.05" velocity="0.2" effort="50"/>
  </joint>"""


def _edited(tmp: Path, urdf_edit: tuple[str, str], toml_edit: tuple[str, str] | None) -> Path:
    """The own arm's three files in ``tmp``, its URDF and ``robot.toml`` edited (each
    replacement checked to apply); returns the scene's path.
    """
    for name, edit in (("six.urdf", urdf_edit), ("robot.toml", toml_edit), ("scene.toml", None)):
        text = (DATA / name).read_text()
        if edit is not None:
            assert edit[0] in text
            text = text.replace(*edit)
        (tmp / name).write_text(text)
    return tmp / "scene.toml"


@pytest.fixture(scope="module")
def insertion_scene(tmp_path_factory) -> Path:
    """The own arm with a prismatic insertion axis (+-5 cm) before the shaft: 7 joints."""
    home = "home_q_rad = [0.0, 0.3, 1.2, -1.5, 0.0, 0.0"
    return _edited(tmp_path_factory.mktemp("insertion"), (_FIXED_SHAFT, _INSERTION),
                   (home + "]", home + ", 0.0]"))  # fmt: skip


def test_ik_reaches_through_a_prismatic_insertion_axis_at_its_limit(insertion_scene) -> None:
    """The arm with an insertion axis reaches every goal the 6-DOF arm reaches. The axis
    is cheap per metre, so damped least squares drives it to its limit first; clamped
    there, the step used to stall 0.4-7.5 mm short of goals 5-6 cm below the home tip.
    """
    six = RobotModel(RobotDescription.from_toml(DATA / "robot.toml"))
    seven = RobotModel(RobotDescription.from_toml(insertion_scene.parent / "robot.toml"))
    assert seven.nq == 7
    trocar = six.description.trocar_in_base
    rng = np.random.default_rng(3)
    at_limit = 0
    offsets = rng.uniform([-0.03, -0.03, -0.04], [0.03, 0.03, 0.0], (8, 3))
    for goal in np.array([0.283, 0.0, 0.03]) + np.vstack([np.zeros(3), offsets]):
        assert solve_tip_ik(six, goal, trocar, six.home_q, tolerance_m=1e-7).converged
        ik = solve_tip_ik(seven, goal, trocar, seven.home_q, tolerance_m=1e-7)
        assert ik.converged, (goal, ik.tip_error)
        at_limit += ik.q[6] in (seven.q_lower[6], seven.q_upper[6])
    assert at_limit  # the case that stalled occurs: the insertion axis ends on its limit


@pytest.mark.parametrize("controller", ["qp", "apf"])
def test_an_arm_with_a_prismatic_insertion_axis_marks_and_runs(insertion_scene, controller):
    _runs_end_to_end(insertion_scene, controller)


def test_a_continuous_joint_is_refused_naming_it(tmp_path) -> None:
    revolute = '<joint name="j6" type="revolute">'
    scene = _edited(tmp_path, (revolute, revolute.replace("revolute", "continuous")), None)
    with pytest.raises(RobotModelError, match=r"joints 'j6' .*make it revolute"):
        RobotModel(RobotDescription.from_toml(scene.parent / "robot.toml"))


@pytest.mark.parametrize("limit", ["lower", "upper"])
def test_a_home_pose_on_a_joint_limit_is_held_still_in_the_trocar(tmp_path, limit) -> None:
    """Joint 3 at home (1.2 rad) exactly on its limit, the operator at rest: the joint
    box demanded that the joint leave its margin, against the RCM equality, and the
    filter itself levered the shaft 1.9 mm off the trocar, then stopped every cycle.
    """
    old = '<child link="l3"/>\n    <origin xyz="0 0 0.4"/>\n    <axis xyz="0 1 0"/>\n'
    old += '    <limit lower="-2.8" upper="2.8"'
    new = old.replace(f'{limit}="{"-" if limit == "lower" else ""}2.8"', f'{limit}="1.2"')
    scene = _edited(tmp_path, (old, new), None)
    robot = RobotModel(RobotDescription.from_toml(scene.parent / "robot.toml"))
    assert getattr(robot, f"q_{limit}")[2] == robot.home_q[2]
    controller = make_controller("qp", robot, FixtureSet([]), robot.description.trocar_in_base)
    q = robot.home_q.copy()
    for _ in range(1000):
        out = controller.step(q, np.zeros(3), 1e-3)
        assert out.status is ControlStatus.OK, out.diagnostics.message
        q = q + out.qdot * 1e-3
    assert np.abs(q - robot.home_q).max() < 1e-5  # the RCM's drift correction: 3e-7 rad
    robot.update(q)
    r, _ = robot.rcm(robot.description.trocar_in_base)
    assert np.hypot(r[0], r[1]) < 1e-6


def test_a_tip_frame_off_the_shaft_axis_is_refused_naming_both_frames(tmp_path) -> None:
    """A tip 10 mm beside the shaft base frame's z axis was accepted: the filter holds
    that axis through the trocar, and the shaft to the tip ran 6-13 mm off it, status OK.
    """
    tip = '<child link="tip"/>\n    <origin xyz="0 0 -0.35"/>'
    scene = _edited(tmp_path, (tip, tip.replace('"0 0 -0.35"', '"0.01 0 -0.35"')), None)
    with pytest.raises(RobotModelError, match=r"'tip' is 10.000 mm off the z axis .* 'sb'"):
        RobotModel(RobotDescription.from_toml(scene.parent / "robot.toml"))
