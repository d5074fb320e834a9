"""Marking as a surgeon would, and no episode from an invalid state (issue 11, 1-2).

Scenes whose organs the instrument can reach only in part: walls with a slot between
them, an organ under another, a structure outside the body marked by mistake. Each either
gives fixtures that cover what was reachable (with the skipped marks reported) or stops
before the first task cycle with a typed error that names the organ; none gives a fixture
far larger than its organ. Then starts that no result could be valid from: an arm link
inside a protected organ or a fixture, the shaft off the trocar, a joint beyond its limit.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest

from vfix.cli import main as cli_main
from vfix.errors import InvalidStartError, MarkingError, ScenarioError
from vfix.fixtures import coverage
from vfix.fixtures.arm_contact import arm_contact
from vfix.fixtures.marking import MAX_STANDOFF_M
from vfix.geometry.convex_hull import ConvexHull
from vfix.scenarios import load_scenario
from vfix.sim import compute_metrics, run_episode
from vfix.sim.episode_scene import build_scene

HEADER = """
name = "{name}"
seed = 4
duration_s = 0.05
[controller]
threshold_m = 0.01
[operator]
[[operator.goals]]
position_m = [0.45, 0.0, 0.12]
t_s = 0.01
"""

WALLS = """
[[organs]]
name = "target"
shape = "sphere"
radius_m = 0.006
center_m = [0.47, 0.0, 0.01]
protected = false
[[organs]]
name = "wall_left"
shape = "box"
half_extents_m = [0.04, 0.02, 0.04]
center_m = [0.47, 0.0325, 0.04]
[[organs]]
name = "wall_right"
shape = "box"
half_extents_m = [0.04, 0.02, 0.04]
center_m = [0.47, -0.0325, 0.04]
[[fixtures]]
name = "vf_left"
organ = "wall_left"
min_coverage = 0.6
[[fixtures]]
name = "vf_right"
organ = "wall_right"
min_coverage = 0.6
"""

ORGAN_UNDER_ANOTHER = """
[[organs]]
name = "liver"
shape = "box"
half_extents_m = [0.05, 0.05, 0.012]
center_m = [0.47, 0.0, 0.06]
[[organs]]
name = "kidney"
shape = "sphere"
radius_m = 0.012
center_m = [0.47, 0.0, 0.025]
[[fixtures]]
name = "vf_kidney"
organ = "kidney"
n_key_positions = 8
"""

OUTSIDE_THE_BODY = """
[[organs]]
name = "lamp"
shape = "sphere"
radius_m = 0.02
center_m = [0.45, 0.0, 0.45]
[[fixtures]]
name = "vf_lamp"
organ = "lamp"
"""


def _scenario(tmp_path, name: str, body: str):
    path = tmp_path / f"{name}.toml"
    path.write_text(HEADER.format(name=name) + body)
    return load_scenario(path)


def _extent(points: np.ndarray) -> np.ndarray:
    return np.ptp(points, axis=0)


def test_walls_with_a_slot_cover_what_is_reachable_and_say_what_was_skipped(robot, caplog) -> None:
    """The shipped slot (two 70 mm walls 34 mm apart): the walls' outer feet are behind
    the walls as seen from the trocar."""
    scenario = dataclasses.replace(load_scenario("scenarios/narrow_gap.toml"), duration_s=0.05)
    with caplog.at_level(logging.WARNING, logger="vfix"):
        _, built = build_scene(scenario, robot, scenario.seed)
    fixtures = {name: b.fixture for name, b in built.items()}
    marks = {name: b.mark_qs for name, b in built.items()}
    assert "targets skipped" in built["vf_left"].skipped
    skipped = [r.getMessage() for r in caplog.records if "targets skipped" in r.getMessage()]
    assert any("wall_left" in m for m in skipped) and any("wall_right" in m for m in skipped)
    organs = {o.name: o.shape for o in scenario.organs}
    for name, organ in (("vf_left", "wall_left"), ("vf_right", "wall_right")):
        shape = organs[organ]
        assert coverage(fixtures[name], shape, 1000).fraction_inside >= 0.7
        organ_hull = ConvexHull.from_points(shape.sample_surface(2000, np.random.default_rng(0)))
        # Not far larger: inflation about the centroid, plus at most a key position's
        # standoff and the marks' scatter on each side.
        slack = 0.1 * _extent(organ_hull.vertices) + 2 * (MAX_STANDOFF_M + 0.004)
        assert np.all(_extent(fixtures[name].vertices) <= _extent(organ_hull.vertices) + slack)
        for q in marks[name]:  # every recorded mark: no link on an organ
            robot.update(q)
            assert arm_contact(robot, organs, organ) is None
    slot = fixtures["vf_left"].vertices[:, 1].min() - fixtures["vf_right"].vertices[:, 1].max()
    assert slot > 0.015  # open for the 8 mm shaft
    result = run_episode(scenario, "qp")  # starts valid, and its marking touched nothing
    assert result.judge.collisions == 0
    assert result.marking.unintended_contacts == ()
    assert set(result.marking.skipped_marks) == {"vf_left", "vf_right"}
    assert compute_metrics(result).marking_skipped == result.marking.skipped_marks


def test_a_deep_slot_between_walls_stops_before_the_task_and_names_the_walls(tmp_path) -> None:
    """80 mm walls 25 mm apart: from the trocar above the slot the shaft touches a wall's
    top edge before the tip gets near its inner foot."""
    scenario = _scenario(tmp_path, "slot", WALLS)
    with pytest.raises(MarkingError, match=r"organ 'wall_left'.*shaft touches wall_left"):
        run_episode(scenario, "qp")


def test_an_organ_under_another_stops_before_the_task_and_says_what_to_change(tmp_path) -> None:
    scenario = _scenario(tmp_path, "under", ORGAN_UNDER_ANOTHER)
    with pytest.raises(MarkingError, match=r"organ 'kidney'.*shaft touches liver") as e:
        run_episode(scenario, "qp")
    assert "source = 'surface'" in str(e.value)


def test_a_structure_outside_the_body_marked_by_mistake_stops_before_the_task(tmp_path) -> None:
    scenario = _scenario(tmp_path, "outside", OUTSIDE_THE_BODY)
    with pytest.raises(
        MarkingError, match=r"organ 'lamp'.*60 of 60 targets skipped: .*tip outside the body"
    ):
        run_episode(scenario, "qp")
    assert cli_main(["run", str(tmp_path / "outside.toml"), "--out", str(tmp_path / "o")]) == 2


def test_a_link_inside_a_protected_organ_at_the_start_is_refused(tmp_path, robot) -> None:
    robot.update(robot.home_q)
    a, b = robot.capsule_segments()[robot.capsule_names.index("link4")]
    body = f"""
[[organs]]
name = "spleen"
shape = "sphere"
radius_m = 0.02
center_m = {((a + b) / 2).tolist()}
"""
    scenario = _scenario(tmp_path, "inside", body)
    with pytest.raises(
        InvalidStartError, match=r"link4 is \d+\.\d mm inside protected organ 'spleen'"
    ):
        run_episode(scenario, "qp")
    assert cli_main(["run", str(tmp_path / "inside.toml"), "--out", str(tmp_path / "o")]) == 2


def test_a_start_inside_a_fixture_is_refused(tmp_path, robot) -> None:
    robot.update(robot.home_q)
    tip = robot.tip_position()
    corners = [
        (tip + 0.01 * np.array([x, y, z])).tolist()
        for x in (-1, 1)
        for y in (-1, 1)
        for z in (-1, 1)
    ]
    body = f"""
[[fixtures]]
name = "vf_around_the_tip"
source = "points"
points_m = {corners}
"""
    scenario = _scenario(tmp_path, "in_fixture", body)
    with pytest.raises(
        InvalidStartError, match=r"shaft is \d+\.\d mm inside fixture 'vf_around_the_tip'"
    ):
        run_episode(scenario, "qp")


def _home_body(home: np.ndarray) -> str:
    return f"""
[robot]
description = "panda_lap"
home_q_rad = {home.tolist()}
"""


def test_a_start_off_the_trocar_is_refused(tmp_path, robot) -> None:
    home = robot.home_q.copy()
    home[0] += 0.05
    scenario = _scenario(tmp_path, "bad_home", _home_body(home))
    with pytest.raises(InvalidStartError, match=r"shaft is \d+\.\d mm off the trocar"):
        run_episode(scenario, "qp")


def test_a_start_beyond_a_joint_limit_is_refused(tmp_path, robot) -> None:
    home = robot.home_q.copy()
    home[3] = robot.q_upper[3] + 0.2
    with pytest.raises(ScenarioError, match=r"joint 4 \('panda_joint4'\) is at 0\.1302"):
        _scenario(tmp_path, "bad_home", _home_body(home))  # when the file loads
    built_in_code = dataclasses.replace(_scenario(tmp_path, "home", ""), home_q=home)
    with pytest.raises(InvalidStartError, match=r"in home_q joint 4 is at 0\.1302 rad"):
        run_episode(built_in_code, "qp")
