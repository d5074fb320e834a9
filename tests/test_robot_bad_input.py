"""Bad input to the robot layer raises a typed error that names what was wrong.

A robot file or URDF no controller can use is refused when it is loaded, naming the file,
the key or joint and the value (a :class:`RobotModelError`; a :class:`ScenarioError` naming
``robot.description`` when a scenario loads it), never later as a failed step or a
different arm; a wrong argument is a :class:`VfixError`, never a raw ``TypeError``,
``AttributeError``, ``LinAlgError`` or Boost ``ArgumentError``. Variants are the shipped
Panda's files edited in ``tmp_path`` (each edit checked to apply).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vfix.errors import InvalidInputError, RobotModelError, ScenarioError
from vfix.robot import CapsuleSpec, RobotDescription, RobotModel, solve_tip_ik
from vfix.scenarios import SCENARIO_DIR, load_scenario

PANDA = Path(__file__).parents[1] / "robots" / "panda_lap"
URDF = PANDA / "panda_lap.urdf"
HOME = "1.7344934203655855, 0.785]"
TROCAR = "trocar_in_base_m = [0.45, 0.0, 0.30]"
J7 = (
    '<joint name="panda_joint7" type="revolute"><parent link="panda_link6"/><child '
    'link="panda_link7"/><origin xyz="0.088 0.0 0.0" rpy="1.5707963267948966 0 0"/><axis '
    'xyz="0 0 1"/><limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12.0"/>'
)
SHAFT = CapsuleSpec("shaft", "shaft_base", [0, 0, 0], [0, 0, 0.4], 0.004)


def _edited(tmp: Path, urdf_edits=(), toml_edits=()) -> Path:
    """The shipped Panda's URDF and ``robot.toml`` in ``tmp``, edited (each replacement
    checked to apply); returns the ``robot.toml`` path.
    """
    for name, edits in (("panda_lap.urdf", urdf_edits), ("robot.toml", toml_edits)):
        text = (PANDA / name).read_text()
        for old, new in edits:
            assert old in text
            text = text.replace(old, new)
        (tmp / name).write_text(text)
    return tmp / "robot.toml"


@pytest.mark.parametrize(
    ("edit", "key", "value"),
    [
        ((HOME, "1.7344934203655855, nan]"), "home_q_rad", "nan"),
        ((HOME, '1.7344934203655855, "x"]'), "home_q_rad", "'x'"),
        (("home_q_rad = [0.0, -0.3483202635817878, 0.0, -2.0828136839473737, 0.0, "
          f"{HOME}", "home_q_rad = []"), "home_q_rad", r"\[\]"),
        ((TROCAR, "trocar_in_base_m = [0.45, 0.0]"), "trocar_in_base_m", r"\[0.45, 0.0\]"),
        ((TROCAR, "trocar_in_base_m = [0.45, nan, 0.30]"), "trocar_in_base_m", "nan"),
    ],
)  # fmt: skip
def test_bad_home_or_trocar_is_refused_when_the_file_loads(tmp_path, edit, key, value):
    path = _edited(tmp_path, toml_edits=[edit])
    with pytest.raises(RobotModelError, match=rf"robot\.toml: {key} must be .*got .*{value}"):
        RobotDescription.from_toml(path)
    # The same values given to the constructor are refused there too.
    field, bad = ("home_q", [0.0, np.nan]) if key == "home_q_rad" else ("trocar_in_base", [0.4])
    with pytest.raises(RobotModelError, match=rf"'x': {field} must be"):
        RobotDescription("x", URDF, "tool_tip", "shaft_base", (SHAFT,), **{field: np.array(bad)})


@pytest.mark.parametrize(
    ("urdf_edit", "toml_edit", "match"),
    [
        ((J7, J7.replace('lower="-2.8973" upper="2.8973"', 'lower="2.8973" upper="-2.8973"')),
         None, "joint 'panda_joint7' has lower limit 2.8973 above its upper limit -2.8973; swap"),
        ((J7, J7.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>')),
         None, r"joint 'panda_joint7' has axis \[0.0, 0.0, 0.0\], which moves nothing"),
        ((J7, J7.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 1e-200"/>')),
         None, "joint 'panda_joint7' has axis .* moves nothing"),
        ((J7, J7 + '<mimic joint="panda_joint6" multiplier="1" offset="0"/>'),
         None, "joint 'panda_joint7' mimics joint 'panda_joint6'; vfix does not support "
         "coupled joints: remove the <mimic> tag"),
        (('type="revolute"', 'type="fixed"'), (f"home_q_rad = [0.0, -0.3483202635817878, 0.0, "
         f"-2.0828136839473737, 0.0, {HOME}", ""), "no movable joint"),
        (None, (HOME, "1.7344934203655855, 5.0]"),
         r"home_q\[6\] = 5.0 of joint 'panda_joint7' is outside its limits \[-2.8973, 2.8973\]"),
        (None, (HOME, "1.7344934203655855]"), r"home_q has 6 values but the URDF .* has 7 joints"),
    ],
)  # fmt: skip
def test_joints_no_controller_can_use_are_refused_naming_the_joint(
    tmp_path, urdf_edit, toml_edit, match
):
    path = _edited(tmp_path, [urdf_edit] if urdf_edit else (), [toml_edit] if toml_edit else ())
    with pytest.raises(RobotModelError, match=match):
        RobotModel.from_toml(path)


@pytest.mark.parametrize(
    "build",
    [
        lambda: RobotModel(str(PANDA / "robot.toml")),
        lambda: RobotModel(None),
        lambda: RobotModel.from_toml(PANDA),
        lambda: RobotModel.from_toml(None),
        lambda: RobotModel.from_toml("bad\0name.toml"),
        lambda: RobotModel.from_urdf(URDF, tip_frame="tool_tip", shaft_base_frame="shaft_base",
                                     capsules=SHAFT),
        lambda: RobotModel.from_urdf(URDF, tip_frame="tool_tip", shaft_base_frame="shaft_base",
                                     capsules=None),
        lambda: RobotModel.from_urdf(None, tip_frame="tool_tip", shaft_base_frame="shaft_base",
                                     capsules=(SHAFT,)),
        lambda: RobotModel.from_urdf(URDF, tip_frame=None, shaft_base_frame="shaft_base",
                                     capsules=(SHAFT,)),
        lambda: CapsuleSpec("shaft", "shaft_base", [0, 0, 0], [0, 0, 0.4], "0.004"),
        lambda: CapsuleSpec("shaft", "shaft_base", [0, 0, 0], [0, 0, 0.4], None),
        lambda: CapsuleSpec("shaft", "shaft_base", [0, 0, 0], [0, 0, 0.4], [0.004]),
        lambda: CapsuleSpec("shaft", 7, [0, 0, 0], [0, 0, 0.4], 0.004),
        lambda: CapsuleSpec(None, "shaft_base", [0, 0, 0], [0, 0, 0.4], 0.004),
        lambda: RobotDescription("x", URDF, None, "shaft_base", (SHAFT,)),
        lambda: RobotDescription("x", URDF, "tool_tip", 3, (SHAFT,)),
        lambda: RobotDescription("x", URDF, "tool_tip", "shaft_base", ("shaft",)),
        lambda: RobotDescription("x", URDF, "tool_tip", "shaft_base", None),
        lambda: RobotDescription("x", None, "tool_tip", "shaft_base", (SHAFT,)),
    ],
)  # fmt: skip
def test_wrong_arguments_raise_a_robot_model_error(build):
    with pytest.raises(RobotModelError) as info:
        build()
    assert "must be" in str(info.value) or "takes" in str(info.value) or "read" in str(info.value)


def test_an_unreadable_robot_file_is_refused_naming_it(tmp_path):
    latin = tmp_path / "latin1.toml"
    latin.write_bytes('name = "bras_\xe9"\n'.encode("latin-1"))
    with pytest.raises(RobotModelError, match=r"cannot read robot description .*latin1\.toml"):
        RobotDescription.from_toml(latin)
    with pytest.raises(RobotModelError, match=r"did you mean .*robot\.toml"):
        RobotDescription.from_toml(PANDA)


@pytest.mark.parametrize("ref", ["robots", "", "latin1.toml", "no_trocar/robot.toml"])
def test_a_scenarios_bad_robot_description_is_a_scenario_error(tmp_path, ref):
    (tmp_path / "robots").mkdir()
    (tmp_path / "latin1.toml").write_bytes('name = "bras_\xe9"\n'.encode("latin-1"))
    # Mimics in its URDF, no trocar of its own: the scenario's trocar makes the loader
    # build the model (to find a home through it), which refuses the URDF.
    (tmp_path / "no_trocar").mkdir()
    _edited(tmp_path / "no_trocar", [(J7, J7 + '<mimic joint="panda_joint6"/>')],
            [(TROCAR, "")])  # fmt: skip
    scene = (SCENARIO_DIR / "paper_box.toml").read_text()
    old = 'description = "panda_lap"'
    assert old in scene
    new = f'description = "{ref}"\ntrocar_in_base_m = [0.45, 0.0, 0.30]'
    (tmp_path / "scene.toml").write_text(scene.replace(old, new))
    with pytest.raises(ScenarioError, match=r"scene\.toml: robot\.description: "):
        load_scenario(tmp_path / "scene.toml")


@pytest.fixture(scope="module")
def panda() -> RobotModel:
    return RobotModel.from_toml(PANDA / "robot.toml")


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"robot": None}, "robot must be a RobotModel"),
        ({"p_tip_goal_in_base": "a"}, "p_tip_goal_in_base must be 3 finite numbers"),
        ({"trocar_in_base": [0.45, 0.0]}, "trocar_in_base must be 3 finite numbers"),
        ({"damping": 0.0}, "damping must be a finite number > 0"),
        ({"damping": float("nan")}, "damping must be a finite number > 0"),
        ({"tolerance_m": float("nan")}, "tolerance_m must be a finite number > 0"),
        ({"tolerance_m": "1e-9"}, "tolerance_m must be a finite number > 0"),
        ({"max_iterations": 100.0}, "max_iterations must be an integer >= 0"),
        ({"max_iterations": -1}, "max_iterations must be an integer >= 0"),
        ({"max_iterations": True}, "max_iterations must be an integer >= 0"),
    ],
)
def test_ik_rejects_bad_arguments(panda, change, match):
    trocar = panda.description.trocar_in_base
    kwargs = {
        "robot": panda,
        "p_tip_goal_in_base": trocar - [0, 0, 0.18],
        "trocar_in_base": trocar,
        "q_start": np.zeros(7),  # J J^T is singular here: damping 0 was a LinAlgError
    }
    with pytest.raises(InvalidInputError, match=match):
        solve_tip_ik(**(kwargs | change))
