"""A robot description vfix cannot model is refused when the model is built, naming the
joint, frame, capsule or key and the fix; one it can model but whose URDF carries
meshes MuJoCo cannot open is simulated without them.

Each case was accepted before and then failed silently or late (a fuzzer's findings):
a joint between the shaft base and the tip, or a shaft capsule short of the tip, let the
tip go 15 mm into an organ with every cycle OK; a joint's name as a frame reached MuJoCo
as a bare KeyError; a ``<collision>`` mesh stopped the scene compiling; a joint without
``<limit>`` was named only on urdfdom's stderr; a misspelt robot.toml key was ignored.
Variants are ``tests/data/own_arm`` edited in ``tmp_path`` (each edit checked to apply).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from vfix.control import make_controller
from vfix.errors import RobotModelError, SimulationError
from vfix.fixtures import FixtureSet
from vfix.robot import RobotDescription, RobotModel

DATA = Path(__file__).parent / "data" / "own_arm"
HOME = "home_q_rad = [0.0, 0.3, 1.2, -1.5, 0.0, 0.0]"
HOME_7 = HOME.replace("0.0]", "0.0, 0.0]")
TIP_JOINT = """  <joint name="f2" type="fixed">
    <parent link="sb"/>
    <child link="tip"/>
    <origin xyz="0 0 -0.35"/>
  </joint>"""
J6_LIMIT = '<limit lower="-3" upper="3" velocity="3" effort="20"/>'
SHAFT_TO = "to_m = [0.0, 0.0, -0.35]"
LINKS = "['base', 'l1', 'l2', 'l3', 'l4', 'l5', 'l6', 'sb', 'tip']"
_INERTIAL = (
    '<inertial><mass value="0.01"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" '
    'izz="1e-5"/></inertial>'
)


def _edited(tmp: Path, urdf_edits=(), toml_edits=()) -> Path:
    """The own arm's URDF and ``robot.toml`` in ``tmp``, edited (each replacement checked
    to apply); returns the ``robot.toml`` path.
    """
    for name, edits in (("six.urdf", urdf_edits), ("robot.toml", toml_edits)):
        text = (DATA / name).read_text()
        for old, new in edits:
            assert old in text, old
            text = text.replace(old, new)
        (tmp / name).write_text(text)
    return tmp / "robot.toml"


def _instrument_joint(kind: str) -> str:
    """The tip link behind a joint ``w`` on the shaft: an EndoWrist-like revolute wrist
    10 mm before the tip, or a prismatic telescoping shaft.
    """
    if kind == "revolute":
        w = ('<origin xyz="0 0 -0.34"/><axis xyz="1 0 0"/>'
             '<limit lower="-1.2" upper="1.2" velocity="3" effort="1"/>')  # fmt: skip
        rest = "-0.01"
    else:
        w = ('<origin xyz="0 0 -0.30"/><axis xyz="0 0 -1"/>'
             '<limit lower="0.0" upper="0.1" velocity="0.2" effort="1"/>')  # fmt: skip
        rest = "-0.05"
    return (
        f'  <link name="jaw">{_INERTIAL}</link>\n'
        f'  <joint name="w" type="{kind}"><parent link="sb"/><child link="jaw"/>{w}</joint>\n'
        f'  <joint name="f2" type="fixed"><parent link="jaw"/><child link="tip"/>'
        f'<origin xyz="0 0 {rest}"/></joint>'
    )


# --- 1. a rigid instrument --------------------------------------------------------------
@pytest.mark.parametrize("kind", ["revolute", "prismatic"])
def test_a_joint_between_the_shaft_base_and_the_tip_is_refused_naming_it(tmp_path, kind):
    """A wrist let the QP take the shaft 3.6 mm off the trocar, a telescoping joint the tip
    15 mm into a protected box, every cycle OK: the shaft capsule is rigid in the shaft
    base frame and the RCM and insertion rows hold the tip fixed on its axis.
    """
    path = _edited(tmp_path, [(TIP_JOINT, _instrument_joint(kind))], [(HOME, HOME_7)])
    with pytest.raises(RobotModelError) as info:
        RobotModel.from_toml(path)
    message = str(info.value)
    assert "joint(s) ['w'] move the tip frame 'tip' relative to the shaft base frame 'sb'" in (
        message
    )
    assert "rigid straight instrument" in message
    assert "wristed instrument" in message and "joints after the tip are allowed" in message


def test_a_wrist_after_the_tip_is_allowed_and_the_shaft_rows_follow_the_shaft_base(tmp_path):
    """The tip at the wrist centre, the wrist beyond it: a valid instrument. The RCM's
    support mask is the shaft base frame's (the joints before it), not the wrist's.
    """
    wrist = (
        f'{TIP_JOINT}\n  <link name="jaw">{_INERTIAL}</link>\n'
        '  <joint name="w" type="revolute"><parent link="tip"/><child link="jaw"/>'
        '<axis xyz="1 0 0"/><limit lower="-1.2" upper="1.2" velocity="3" effort="1"/></joint>'
    )
    robot = RobotModel.from_toml(_edited(tmp_path, [(TIP_JOINT, wrist)], [(HOME, HOME_7)]))
    assert robot.nq == 7 and robot.tip_along_shaft_m == pytest.approx(-0.35)
    support = robot.kernel_args[1][3]
    np.testing.assert_array_equal(support, [1, 1, 1, 1, 1, 1, 0])


# --- 2. the shaft capsule spans the shaft -----------------------------------------------
@pytest.mark.parametrize(
    ("edit", "given"),
    [
        ((SHAFT_TO, "to_m = [0.0, 0.0, -0.20]"), "to_m = [0.0, 0.0, -0.2]"),  # 150 mm short
        ((SHAFT_TO, "to_m = [0.0, 0.0, 0.35]"), "to_m = [0.0, 0.0, 0.35]"),  # the wrong way
        ((SHAFT_TO, "to_m = [0.002, 0.0, -0.35]"), "to_m = [0.002, 0.0, -0.35]"),  # off axis
        (("from_m = [0.0, 0.0, 0.0]\nto_m = [0.0, 0.0, -0.35]",
          "from_m = [0.0, 0.0, -0.35]\nto_m = [0.0, 0.0, 0.0]"), "to_m = [0.0, 0.0, 0.0]"),
    ],
)  # fmt: skip
def test_a_shaft_capsule_that_does_not_span_the_shaft_is_refused(tmp_path, edit, given):
    """A shaft capsule ending at -0.20 with the tip at -0.35, or pointing away from the
    tip: the tip went 15 mm into a protected box, status OK, the judge counting nothing.
    """
    with pytest.raises(RobotModelError) as info:
        RobotModel.from_toml(_edited(tmp_path, toml_edits=[edit]))
    message = str(info.value)
    assert "capsule 'shaft' has from_m = " in message and given in message
    assert "from the origin of the shaft base frame 'sb' to the tip frame 'tip'" in message
    assert "set from_m = [0.0, 0.0, 0.0], to_m = [0.0, 0.0, -0.35]" in message


def test_a_shaft_capsule_on_a_frame_rigid_with_the_shaft_is_checked_in_that_frame(tmp_path):
    on_tip = ('frame = "sb"\nfrom_m = [0.0, 0.0, 0.0]\nto_m = [0.0, 0.0, -0.35]',
              'frame = "tip"\nfrom_m = [0.0, 0.0, 0.35]\nto_m = [0.0, 0.0, 0.0]')  # fmt: skip
    robot = RobotModel.from_toml(_edited(tmp_path, toml_edits=[on_tip]))
    robot.update(robot.home_q)
    a, b = robot.capsule_segments()[robot.shaft_index]
    _, origin = robot.shaft_pose()
    np.testing.assert_allclose(a, origin, atol=1e-12)
    np.testing.assert_allclose(b, robot.tip_position(), atol=1e-12)
    moving = (on_tip[0], on_tip[0].replace('"sb"', '"l5"'))  # joint j6 turns sb about l5's z
    with pytest.raises(RobotModelError, match=r"on frame 'l5', which joint\(s\) \['j6'\] move"):
        RobotModel.from_toml(_edited(tmp_path, toml_edits=[moving]))


# --- 3. frames are links ----------------------------------------------------------------
@pytest.mark.parametrize(
    ("edit", "what"),
    [
        (('tip_frame = "tip"', 'tip_frame = "f2"'), "tip_frame 'f2'"),
        (('shaft_base_frame = "sb"', 'shaft_base_frame = "f1"'), "shaft_base_frame 'f1'"),
        (('frame = "l3"', 'frame = "j3"'), "capsule 'fore': frame 'j3'"),
    ],
)
def test_a_joints_name_as_a_frame_is_refused_listing_the_links(tmp_path, edit, what):
    """A joint's frame is a Pinocchio frame but no MuJoCo body: the scene raised a bare
    KeyError, or "'NoneType' object has no attribute 'add_geom'".
    """
    with pytest.raises(RobotModelError) as info:
        RobotModel.from_toml(_edited(tmp_path, toml_edits=[edit]))
    message = str(info.value)
    assert f"six.urdf: {what} is not a link of the URDF but a joint's; its child link" in message
    assert message.endswith(f"name one of {LINKS}")  # links only, no joint names


def test_the_scene_refuses_a_frame_that_is_not_a_link_with_a_simulation_error(tmp_path):
    """The scene takes a description, not a model: it names the frame too."""
    from vfix.sim.scene import Scene, SceneConfig

    path = _edited(tmp_path, toml_edits=[('tip_frame = "tip"', 'tip_frame = "f2"')])
    description = RobotDescription.from_toml(path)
    config = SceneConfig(organs=(), trocar_in_base=description.trocar_in_base)
    with pytest.raises(
        SimulationError, match=rf"tip_frame 'f2' is not a link .*{re.escape(LINKS)}"
    ):
        Scene(description, config)


# --- 4. a URDF's own meshes -------------------------------------------------------------
def test_a_urdf_with_collision_and_visual_meshes_that_cannot_be_opened_is_simulated(tmp_path):
    """vfix collides its own capsules; MuJoCo was handed the URDF's ``package://``
    meshes and refused to compile the scene ("Error opening file 'package:/six/...'").
    """
    from vfix.scenarios import load_scenario
    from vfix.sim.episode_scene import scene_config
    from vfix.sim.scene import Scene

    meshes = "".join(
        f'<{tag}><geometry><mesh filename="package://six/meshes/{name}"/></geometry></{tag}>'
        for tag, name in (("visual", "l2.dae"), ("collision", "l2.stl"), ("collision", "l3.stl"))
    )
    _edited(tmp_path, [('<link name="l2">', f'<link name="l2">{meshes}')])
    (tmp_path / "scene.toml").write_text((DATA / "scene.toml").read_text())
    plain = load_scenario(DATA / "scene.toml")
    scenario = load_scenario(tmp_path / "scene.toml")
    scenes = [Scene(s.robot, scene_config(s, ())) for s in (plain, scenario)]
    # The same bodies, masses and geoms as the URDF without meshes: the capsules only.
    np.testing.assert_array_equal(scenes[0].model.body_mass, scenes[1].model.body_mass)
    assert scenes[0].model.ngeom == scenes[1].model.ngeom
    robot = RobotModel(scenario.robot)
    scenes[1].set_q(robot.home_q)
    # placo opened them too (its ValueError escaped the controller's ControllerError).
    placo = make_controller("placo", robot, FixtureSet([]), scenario.robot.trocar_in_base)
    assert np.all(np.isfinite(placo.step(robot.home_q, np.zeros(3), 1e-3).qdot))


# --- 5. a movable joint's limit ---------------------------------------------------------
@pytest.mark.parametrize(
    ("limit", "what"),
    [
        ("", "revolute joint 'j6' has no <limit>"),
        ('<limit lower="-3" upper="3" effort="20"/>', r"a <limit> without \['velocity'\]"),
        ('<limit velocity="3" effort="20"/>', r"a <limit> without \['lower', 'upper'\]"),
    ],
)
def test_a_movable_joint_without_a_full_limit_is_refused_naming_it(tmp_path, limit, what):
    """urdfdom refused a missing limit or velocity as "does not contain a valid URDF
    model", naming the joint only on stderr; a missing lower and upper it takes as 0, a
    joint locked at 0.
    """
    path = _edited(tmp_path, [(J6_LIMIT, limit)])
    with pytest.raises(RobotModelError, match=rf"six\.urdf: .*{what}; .*give it <limit lower="):
        RobotModel.from_toml(path)


# --- 6. robot.toml's keys ---------------------------------------------------------------
@pytest.mark.parametrize(
    ("edit", "where", "key"),
    [
        (("home_q_rad =", "home_q ="), "robot.toml:", "home_q"),
        (('urdf = "six.urdf"', 'urdf = "six.urdf"\ncolor = "red"'), "robot.toml:", "color"),
        (("radius_m = 0.004", "radius_m = 0.004\nrgba = [1, 0, 0, 1]"),
         "robot.toml: capsules[2] ('shaft'):", "rgba"),
    ],
)  # fmt: skip
def test_an_unknown_key_in_robot_toml_is_refused_listing_the_keys(tmp_path, edit, where, key):
    path = _edited(tmp_path, toml_edits=[edit])
    with pytest.raises(RobotModelError) as info:
        RobotDescription.from_toml(path)
    message = str(info.value)
    assert f"{where} unknown key {key!r}; the keys here are [" in message
    assert ("'home_q_rad'" if where == "robot.toml:" else "'radius_m'") in message
