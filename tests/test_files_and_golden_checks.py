"""Hand-edited inputs are refused where they are read, before anything runs: golden files
(NaN, a folder, two scenarios of one name), fixture files (unknown keys, mm, control
characters), robot.toml (control characters, absurd sizes, non-string names), a points
fixture nowhere near its organ, a home_q beyond its limits; and the protection report
of a fixture far off its organ is a number, not a ZeroDivisionError.
"""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest

from vfix.cli import main
from vfix.errors import FixtureFileError, InvalidStartError, RobotModelError, ScenarioError
from vfix.fixtures import Fixture, FixtureGroup
from vfix.fixtures.fixture_file import read_fixture_file, save_fixtures
from vfix.fixtures.protection import protection_report
from vfix.geometry import Box
from vfix.robot.description import RobotDescription
from vfix.scenarios import loads_scenario
from vfix.sim import regression, run_episode
from vfix.sim.regression import check_scenarios, read_golden

ROBOT_DIR = Path(__file__).resolve().parents[1] / "robots" / "panda_lap"

SCENARIO = """name = "{name}"
seed = 0
duration_s = 0.05
[controller]
threshold_m = 0.02
[[organs]]
name = "box1"
shape = "box"
half_extents_m = [0.03, 0.03, 0.02]
center_m = [0.47, 0.08, 0.05]
[[fixtures]]
name = "vf1"
organ = "box1"
source = "points"
points_m = {points}
[operator]
[[operator.goals]]
position_m = [0.45, 0.0, 0.10]
t_s = 0.03
[sim]
marking_phase = false
body_wall = false
"""
#: A hull around box1, in metres; and the same points typed in mm (within the 100 m bound).
AROUND = "[[0.43,0.04,0.02],[0.51,0.04,0.02],[0.43,0.12,0.02],[0.51,0.12,0.08],[0.43,0.04,0.08]]"
IN_MM = "[[43,4,2],[51,4,2],[43,12,2],[51,12,8],[43,4,8],[51,12,2.5]]"


@pytest.fixture
def nothing_runs(monkeypatch):
    """Running an episode fails the test: a refusal must come before it."""

    def ran(*args, **kwargs):
        raise AssertionError("an episode ran before the inputs were checked")

    monkeypatch.setattr(regression, "run_episode", ran)


# --- protection of an organ by a fixture far from it -----------------------------------


def test_protection_report_of_a_fixture_far_off_a_small_organ_is_finite():
    # The volume box held the fixture too: no sample fell in the organ, volume 0.
    organ = Box(half_extents=[0.01, 0.01, 0.01], center_in_base=[0.4, 0.0, 0.0])
    corners = np.array([[x, y, z] for x in (40, 41) for y in (0, 1) for z in (0, 1)], float)
    far = Fixture.from_points(corners, merge_radius=1e-3, inflation=1.0, name="far")
    report = protection_report(far, organ, n_volume=1000)
    assert report.organ_volume_m3 == pytest.approx(8e-6, rel=1e-12)
    assert report.coverage == 0.0 and np.isfinite(report.over_protection)


def test_a_points_fixture_nowhere_near_its_organ_stops_the_run_before_it_starts():
    scenario = loads_scenario(SCENARIO.format(name="mm", points=IN_MM), source="mm.toml")
    with pytest.raises(
        ScenarioError, match=r"points fixture 'vf1' is 4\d\.\d m from its organ 'box1'"
    ):
        run_episode(scenario, "qp")


# --- golden files -----------------------------------------------------------------------


@pytest.mark.parametrize("constant", ["NaN", "Infinity", "-Infinity"])
def test_a_non_finite_golden_value_is_refused_naming_scenario_and_key(tmp_path, constant):
    path = tmp_path / "golden.json"
    path.write_text(
        '{"controller": "qp", "scenarios": {"base": {"judge_collisions": 0, '
        f'"min_clearance_m": {constant}, "goal_reached": true}}}}}}'
    )
    with pytest.raises(
        ScenarioError,
        match=r"scenarios\.base\.min_clearance_m must be a number, .* got -?(nan|inf) "
        r"\(numbers must be finite\)",
    ):
        read_golden(path, "qp")


def test_two_scenarios_of_one_name_are_refused_before_any_runs(tmp_path, nothing_runs):
    paths = []
    for folder in ("dupA", "dupB"):
        (tmp_path / folder).mkdir()
        paths.append(tmp_path / folder / "s.toml")
        paths[-1].write_text(SCENARIO.format(name="s", points=AROUND))
    with pytest.raises(ScenarioError, match=r"dupA/s\.toml and .*dupB/s\.toml are both named 's'"):
        check_scenarios(paths, tmp_path / "golden.json", update=True)


def test_update_into_a_folder_is_refused_before_any_runs(tmp_path, nothing_runs, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SCENARIO.format(name="s", points=AROUND))
    argv = ["check", str(scenario), "--golden", str(tmp_path), "--update"]
    assert main(argv) == 2
    assert re.search(r"golden file .* is a folder", capsys.readouterr().err)


# --- fixture files ----------------------------------------------------------------------


@pytest.fixture
def fixture_file(tmp_path) -> Path:
    cube = np.array([[x, y, z] for x in (0.4, 0.5) for y in (0.0, 0.1) for z in (0.0, 0.1)])
    a = Fixture.from_points(cube, name="p/0", inflation=1.15, merge_radius=0.008)
    b = Fixture.from_points(cube + [0.2, 0, 0], name="p/1", inflation=1.15, merge_radius=0.008)
    path = tmp_path / "f.json"
    save_fixtures(path, [a, b], [FixtureGroup("p", (a, b))])
    return path


def _edited(path: Path, edit) -> Path:
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))
    return path


def _scaled(doc: dict, factor: float) -> None:
    for fx in doc["fixtures"]:
        for key in ("key_points", "hull_vertices"):
            fx[key] = [[c * factor for c in row] for row in fx[key]]


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda d: d.update(unit=d.pop("units")), "unit"),
        (lambda d: d.update(group=d.pop("groups")), "group"),
        (lambda d: d["fixtures"][0].update(inflaton=1.2), "inflaton"),
        (lambda d: d["groups"][0].update(colour="red"), "colour"),
    ],
    ids=["unit", "group", "fixture_key", "group_key"],
)
def test_an_unknown_key_of_a_fixture_file_is_refused_at_every_level(fixture_file, edit, key):
    with pytest.raises(FixtureFileError, match=rf"unknown key '{key}'; the keys here are \["):
        read_fixture_file(_edited(fixture_file, edit))


@pytest.mark.parametrize(
    ("factor", "message"),
    [(1000.0, r"beyond 100 m; .* mm\?"), (1e-6, r"the hull is .* m across, not more than 1e-06")],
    ids=["mm", "tiny"],
)
def test_fixture_file_coordinates_out_of_scale_are_refused(fixture_file, factor, message):
    with pytest.raises(FixtureFileError, match=message):
        read_fixture_file(_edited(fixture_file, lambda d: _scaled(d, factor)))


def test_a_fixture_name_with_a_control_character_is_refused(fixture_file):
    def edit(doc):
        doc["fixtures"][0]["name"] = "p/\x000"
        doc["groups"][0]["pieces"][0] = "p/\x000"

    with pytest.raises(FixtureFileError, match=r"fixture name 'p/\\x000' has a control character"):
        read_fixture_file(_edited(fixture_file, edit))


# --- robot.toml -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            'name = "link2"',
            'name = "li\\u0000nk2"',
            r"capsules\[1\]\.name 'li\\x00nk2' has a control",
        ),
        ('frame = "panda_link2"', 'frame = "panda_\\u001flink2"', r"capsules\[1\]\.frame"),
        ("radius_m = 0.06", "radius_m = 1e300", r"radius_m = 1e\+300 is beyond 1 m"),
        ("from_m = [0.0, 0.0, -0.19]", "from_m = [0.0, 0.0, -1e300]", r"from_m is 1e\+300 m"),
        ('name = "panda_lap"', "name = 3", r"name must be a string, got 3"),
    ],
    ids=["capsule_name_nul", "frame_control", "radius_huge", "from_huge", "name_int"],
)
def test_robot_toml_names_and_capsule_sizes_are_checked_at_load(tmp_path, old, new, message):
    text = (ROBOT_DIR / "robot.toml").read_text()
    assert old in text
    text = text.replace(old, new, 1).replace(
        'urdf = "panda_lap.urdf"', f'urdf = "{ROBOT_DIR / "panda_lap.urdf"}"'
    )
    (tmp_path / "robot.toml").write_text(text)
    with pytest.raises(RobotModelError, match=message):
        RobotDescription.from_toml(tmp_path / "robot.toml")


# --- the start check --------------------------------------------------------------------


def test_the_start_check_names_the_joint_of_home_q_beyond_its_limits(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo may write MUJOCO_LOG.TXT into the cwd
    scenario = loads_scenario(SCENARIO.format(name="h", points=AROUND), source="h.toml")
    q = np.array([1e300, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0])
    # The loader refuses it too; a Scenario built in code reaches the start check.
    scenario = dataclasses.replace(scenario, home_q=q)
    with pytest.raises(InvalidStartError, match=r"in home_q joint 1 is at 1e\+300 rad, outside"):
        run_episode(scenario, "qp")
