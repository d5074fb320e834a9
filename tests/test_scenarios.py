"""Scenario files: the shipped ones load; malformed ones raise ScenarioError naming the key."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from vfix.errors import ScenarioError
from vfix.geometry.shapes import Box, Capsule, Sphere
from vfix.scenarios import SCENARIO_DIR, load_scenario, shipped_scenarios

MINIMAL = """
name = "mini"
duration_s = 1.0

[controller]
threshold_m = 0.02

[[organs]]
name = "ball"
shape = "sphere"
radius_m = 0.02
center_m = [0.47, 0.0, 0.05]

[[fixtures]]
name = "vf_ball"
organ = "ball"

[operator]
[[operator.goals]]
position_m = [0.45, 0.0, 0.10]
t_s = 0.5
"""


def _write(tmp_path, text: str):
    path = tmp_path / "scenario.toml"
    path.write_text(textwrap.dedent(text))
    return path


def _load_with(tmp_path, old: str, new: str):
    assert old in MINIMAL, f"test bug: {old!r} is not in the minimal scenario"
    return load_scenario(_write(tmp_path, MINIMAL.replace(old, new)))


@pytest.mark.parametrize("path", shipped_scenarios(), ids=lambda p: p.stem)
def test_shipped_scenarios_load(path):
    scenario = load_scenario(path)
    assert scenario.name == path.stem
    assert scenario.organs and scenario.operator.goals
    assert any(o.protected for o in scenario.organs)
    assert scenario.source_path == path


def test_paper_scenes_use_the_paper_thresholds():
    assert load_scenario(SCENARIO_DIR / "paper_box.toml").threshold_m == 0.10
    stomach = load_scenario(SCENARIO_DIR / "stomach.toml")
    assert stomach.threshold_m == 0.01
    assert [f.name for f in stomach.scheduled_fixtures] == ["vf_gallbladder"]
    assert stomach.scheduled_fixtures[0].t_s == 2.0


def test_minimal_scenario_gets_the_documented_defaults(tmp_path):
    s = load_scenario(_write(tmp_path, MINIMAL))
    np.testing.assert_allclose(s.trocar_in_base, [0.45, 0.0, 0.30])
    assert s.dt_s == 1e-3 and s.seed == 0 and s.sim.actuation == "servo"
    f = s.fixtures[0]
    assert (f.source, f.inflation, f.merge_radius_m, f.n_points) == ("marking", 1.15, 0.008, 60)
    assert isinstance(s.organs[0].shape, Sphere) and s.organs[0].protected
    assert s.operator.goal_tolerance_m == 0.005


def test_shapes_and_poses_are_built(tmp_path):
    text = MINIMAL.replace(
        'shape = "sphere"\nradius_m = 0.02',
        'shape = "box"\nhalf_extents_m = [0.01, 0.02, 0.03]\nquat_wxyz = [0, 0, 0, 1]',
    )
    text += '\n[[organs]]\nname = "tube"\nshape = "capsule"\nradius_m = 0.01\n'
    text += "half_length_m = 0.03\ncenter_m = [0.4, 0.0, 0.05]\n"
    s = load_scenario(_write(tmp_path, text))
    box, tube = s.organs[0].shape, s.organs[1].shape
    assert isinstance(box, Box) and isinstance(tube, Capsule)
    np.testing.assert_allclose(box.R_base_shape, np.diag([-1.0, -1.0, 1.0]), atol=1e-12)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("duration_s = 1.0", "duration_s = 1.0\ncolour = 3", "unknown key 'colour'"),
        ("duration_s = 1.0", 'duration_s = "long"', "duration_s: expected a number"),
        ("duration_s = 1.0", "duration_s = -1.0", "duration_s: expected a number > 0"),
        ("duration_s = 1.0", "", "missing required key 'duration_s'"),
        ("threshold_m = 0.02", "", "missing required key 'controller.threshold_m'"),
        ('shape = "sphere"', 'shape = "cube"', "organs[0].shape: expected one of"),
        ("radius_m = 0.02", "radius_m = 0.0", "organs[0].radius_m: expected a number > 0"),
        ("radius_m = 0.02", "", "missing required key 'organs[0].radius_m'"),
        ("center_m = [0.47, 0.0, 0.05]", "center_m = [0.47, 0.0]", "organs[0].center_m"),
        ('organ = "ball"', 'organ = "liver"', "refers to organ 'liver'"),
        ('organ = "ball"', 'organ = "ball"\ninflation = 0.9', "fixtures[0].inflation"),
        ('organ = "ball"', 'organ = "ball"\nsource = "dream"', "source must be one of"),
        ('organ = "ball"', 'source = "points"', "needs points_m"),
        ('organ = "ball"', 'organ = "ball"\nn_points = 6.5', "n_points: expected an integer"),
        ("t_s = 0.5", "t_s = -0.5", "operator.goals[0].t_s"),
        ("[[operator.goals]]\nposition_m = [0.45, 0.0, 0.10]\nt_s = 0.5", "", "operator.goals"),
        ("[operator]", "[operator]\nmass_kg = 0.0", "operator.mass_kg must be a finite number > 0"),
        ("[operator]", "[operator]\nmode = 3", "operator.mode: expected a string"),
        ("[operator]", "[sim]\nactuation = true\n[operator]", "sim.actuation: expected a str"),
        ("[operator]", "[sim]\njudge_full_every = 2.5\n[operator]", "judge_full_every"),
        ("threshold_m = 0.02", "threshold_m = 0.02\n[controller.magic]\nx = 1", "controller"),
        ("threshold_m = 0.02", "threshold_m = 0.02\nqp = 3", "controller.qp: expected a"),
        ('name = "ball"', 'name = "vf_ball"', "unique"),
    ],
)
def test_schema_errors_name_the_key(tmp_path, old, new, message):
    with pytest.raises(ScenarioError) as info:
        _load_with(tmp_path, old, new)
    assert message in str(info.value)
    assert "scenario.toml" in str(info.value) or "mini" in str(info.value)


def test_scheduled_fixture_must_fall_inside_the_episode(tmp_path):
    text = MINIMAL + '\n[[fixtures_added]]\nname = "late"\norgan = "ball"\nt_s = 5.0\n'
    with pytest.raises(ScenarioError, match=r"late.*t_s = 5.0.*duration_s"):
        load_scenario(_write(tmp_path, text))
    text = MINIMAL + '\n[[fixtures_added]]\nname = "late"\norgan = "ball"\n'
    with pytest.raises(ScenarioError, match=r"fixtures_added\[0\].t_s"):
        load_scenario(_write(tmp_path, text))


def test_unreadable_files_raise_scenario_error(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "missing.toml")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(_write(tmp_path, "name = = 3"))
    with pytest.raises(ScenarioError, match=r"robot\.description"):
        _load_with(tmp_path, "[controller]", '[robot]\ndescription = "nope.toml"\n[controller]')


def test_scenario_error_is_a_value_error(tmp_path):
    with pytest.raises(ValueError):
        _load_with(tmp_path, "duration_s = 1.0", "duration_s = 0")
