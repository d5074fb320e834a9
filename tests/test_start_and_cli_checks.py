"""A run that cannot be valid stops before it simulates: the start is checked where the
first cycle measures (moving organs at t = 0, fixtures scheduled at t = 0), the CLI checks
its output paths when it reads them, and a live fixture cannot take a scheduled name.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import vfix
from vfix.cli import main
from vfix.control import CONTROLLER_NAMES
from vfix.errors import DuplicateFixtureError, InvalidStartError
from vfix.fixtures.fixture_group import FixtureGroup
from vfix.scenarios import loads_scenario
from vfix.sim import run_episode
from vfix.sim.episode import EpisodeRunner
from vfix.sim.episode_scene import attached_fixtures

#: The home tip is at [0.45, 0, 0.12], the shaft from the trocar [0.45, 0, 0.30] down to it.
HEAD = """name = "x"
seed = 1
duration_s = 0.05
[controller]
threshold_m = 0.02
[sim]
marking_phase = false
[operator]
[[operator.goals]]
position_m = [0.45, 0.0, 0.12]
t_s = 0.02
"""
BLOB = """[[organs]]
name = "blob"
shape = "box"
half_extents_m = [0.02, 0.02, 0.02]
center_m = {center}
{motion}
[[fixtures]]
name = "vf_blob"
organ = "blob"
source = "surface"
n_points = 200
merge_radius_m = 0.001
"""
#: A fixture around the shaft, and one well clear of the arm.
AROUND_THE_SHAFT = (
    "[[0.43,-0.02,0.10],[0.47,-0.02,0.10],[0.43,0.02,0.10],[0.43,-0.02,0.14],[0.47,0.02,0.14]]"
)
CLEAR = "[[0.30,0.10,0.0],[0.34,0.10,0.0],[0.30,0.14,0.0],[0.30,0.10,0.04]]"


def _scheduled(name: str, points: str, t_s: float) -> str:
    return f'[[fixtures_added]]\nname = "{name}"\nsource = "points"\npoints_m = {points}\n' + (
        f"t_s = {t_s}\n"
    )


# --- the start check --------------------------------------------------------------------


@pytest.mark.parametrize(
    "motion",
    [
        '[organs.motion]\nkind = "breathing"\namplitude_m = 0.05\nphase_rad = 1.5707963',
        '[organs.motion]\nkind = "trajectory"\n'
        "samples = [[0.0, 0,0,0.05, 1,0,0,0], [10.0, 0,0,0.05, 1,0,0,0]]",
    ],
    ids=["breathing_phase", "trajectory_first_sample"],
)
def test_an_organ_its_motion_puts_on_the_arm_at_t0_stops_the_run_before_it_starts(motion):
    # At rest the organ is 50 mm below the tip; at t = 0 its motion puts it on the shaft.
    text = HEAD + BLOB.format(center="[0.45, 0.0, 0.07]", motion=motion)
    with pytest.raises(
        InvalidStartError, match=r"inside protected organ 'blob' where its motion puts it at t = 0"
    ):
        run_episode(loads_scenario(text, source="x.toml"), "apf")


def test_the_start_check_leaves_moving_organs_where_the_task_finds_them():
    # A displaced start clear of the arm passes; the organs' poses are put back.
    motion = '[organs.motion]\nkind = "breathing"\namplitude_m = 0.02\nphase_rad = 1.5707963'
    text = HEAD + BLOB.format(center="[0.47, 0.07, 0.03]", motion=motion)
    runner = EpisodeRunner(loads_scenario(text, source="x.toml"), "apf", 1)
    before = runner.scene.data.mocap_pos.copy(), runner.scene.data.mocap_quat.copy()
    runner.prepare()
    assert np.array_equal(runner.scene.data.mocap_pos, before[0])
    assert np.array_equal(runner.scene.data.mocap_quat, before[1])


def test_a_fixture_scheduled_at_t0_around_the_shaft_stops_the_run_before_it_starts():
    text = HEAD + _scheduled("vf_tip", AROUND_THE_SHAFT, 0.0)
    with pytest.raises(
        InvalidStartError, match=r"inside fixture 'vf_tip' \(scheduled at t_s = 0: present"
    ):
        run_episode(loads_scenario(text, source="x.toml"), "apf")


def test_a_fixture_scheduled_at_t0_clear_of_the_arm_is_still_added_by_the_first_cycle():
    runner = EpisodeRunner(loads_scenario(HEAD + _scheduled("vf", CLEAR, 0.0)), "apf", 1)
    runner.prepare()
    assert not runner.fixture_judge.active.any()  # watched again only once it is added
    log, events, _ = runner.run_task(progress=False)
    assert events == ((0.0, "vf"),) and np.isfinite(log.fixture_distance[0])


def test_a_points_fixture_may_name_the_organ_it_moves_with():
    # Not refused by the loader: `organ` attaches a points fixture to a moving organ.
    motion = '[organs.motion]\nkind = "breathing"\namplitude_m = 0.01'
    text = HEAD + BLOB.format(center="[0.47, 0.07, 0.03]", motion=motion)
    text = text.replace('"surface"\nn_points = 200', f'"points"\npoints_m = {CLEAR}')
    assert attached_fixtures(loads_scenario(text, source="x.toml")) == {"vf_blob": "blob"}


# --- the command line's output paths ----------------------------------------------------


@pytest.fixture
def nothing_runs(monkeypatch):
    """Every command's work raises: a refusal must come before it."""

    def ran(*args, **kwargs):
        raise AssertionError("the command ran before its --out was checked")

    for target in (
        "vfix.sim.outputs.run_and_write", "vfix.sim.demo.run_demo", "vfix.cli.load_comparison",
        "vfix.stress.campaign.replay", "vfix.fixtures.picture.box_organ_marking_picture",
    ):  # fmt: skip
        monkeypatch.setattr(target, ran)


def _refused(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


@pytest.mark.parametrize("where", ["file", "under_a_file"])
@pytest.mark.parametrize(
    "argv",
    [["run", "paper_box"], ["demo"], ["compare", "controllers"], ["stress", "--replay", "1"]],
    ids=lambda a: a[0],
)
def test_an_output_folder_that_is_a_file_or_under_one_is_refused_before_anything_runs(
    argv, where, tmp_path, capsys, nothing_runs
):
    file = tmp_path / "metrics.json"
    file.write_text("{}")
    out = file if where == "file" else file / "run"
    err = _refused([*argv, "--out", str(out)], capsys)
    assert f"vfix {argv[0]}: error: argument --out: output folder" in err
    assert "is not a folder" in err


def test_mark_refuses_an_image_format_matplotlib_cannot_write(tmp_path, capsys, nothing_runs):
    err = _refused(["mark", "--out", str(tmp_path / "m.xyz")], capsys)
    assert "vfix mark: error: argument --out: expected an image file name" in err
    assert ".png" in err and "m.xyz" in err


def test_mark_refuses_an_image_under_a_file(tmp_path, capsys, nothing_runs):
    (tmp_path / "file").write_text("")
    err = _refused(["mark", "--out", str(tmp_path / "file" / "m.png")], capsys)
    assert "vfix mark: error: argument --out: cannot write" in err and "not a folder" in err


def test_an_os_error_while_writing_is_one_line_and_exit_2(monkeypatch, tmp_path, capsys):
    def disk_full(*args, **kwargs):
        raise OSError(28, "No space left on device", str(tmp_path / "metrics.json"))

    monkeypatch.setattr("vfix.sim.outputs.run_and_write", disk_full)
    assert main(["run", "paper_box", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("vfix run: error: ") and err.count("\n") == 1
    assert "No space left on device" in err and "metrics.json" in err


def test_python_dash_m_vfix_runs_the_command():
    src = Path(vfix.__file__).parents[1]  # the tree under test
    env = {**os.environ, "PYTHONPATH": str(src)}
    out = subprocess.run(
        [sys.executable, "-m", "vfix", "list", "controllers"],
        capture_output=True, text=True, env=env, timeout=300, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == list(CONTROLLER_NAMES)


# --- live fixtures and the schedule -----------------------------------------------------

LIVE = (
    HEAD.replace("duration_s = 0.05", "duration_s = 5.0")
    + """[[organs]]
name = "box"
shape = "box"
half_extents_m = [0.02, 0.02, 0.02]
center_m = [0.47, 0.07, 0.03]
[[fixtures_added]]
name = "late"
organ = "box"
source = "surface"
n_points = 100
merge_radius_m = 0.001
split_radius_m = 0.02
t_s = 0.02
"""
)


def _live_session():
    from vfix.viewer.live_session import LiveSession

    return LiveSession(loads_scenario(LIVE, source="live.toml"), "qp")


def _run_cycles(session, n: int) -> None:
    """What the session's thread does each cycle (the thread is not started)."""
    for _ in range(n):
        session.runner.cycle(0, session._t, session.hand, session.controller, session._log)
        session._t += session.scenario.dt_s


def test_a_live_fixture_cannot_take_a_name_the_schedule_adds_later():
    s = _live_session()
    assert isinstance(s.runner.fixtures["late"], FixtureGroup)  # pieces late/0, late/1, ...
    corners = [[0.38 + x, -0.08 + y, 0.12 + z] for x in (-0.01, 0.01) for y in (-0.01, 0.01)
               for z in (-0.01, 0.01)]  # fmt: skip
    s._marks.extend(np.array(c) for c in corners)  # well clear of the arm
    for name in ("late", "late/0"):
        with pytest.raises(DuplicateFixtureError, match=r"'late', added at t = 0.02 s; pick"):
            s.close_fixture(name)
    assert len(s._marks) == 8 and "late" not in s.runner.fixture_set.group_names
    s.close_fixture("mine")
    _run_cycles(s, 30)  # the schedule adds its group inside a cycle: it must not raise
    assert set(s.runner.fixture_set.group_names) == {"late"}
    assert "mine" in s.runner.fixture_set


def test_a_live_reset_does_not_add_a_scheduled_group_again():
    s = _live_session()
    _run_cycles(s, 30)
    assert s.runner.fixture_set.group_names == ("late",)
    s.reset()
    _run_cycles(s, 30)  # re-adding the present group raised DuplicateFixtureError here
    assert s.runner.fixture_set.group_names == ("late",)
