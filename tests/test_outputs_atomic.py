"""An output folder always holds exactly one run: its files are replaced as a set, and
only once all were written; an error, a full disk or Ctrl-C leaves the previous run's
files as they were. Ctrl-C in any command is one line and exit code 130, also when the
command was started with SIGINT ignored (a job a non-interactive shell backgrounds).
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

import vfix
from vfix.cli import main
from vfix.viewer import load_run

ROOT = Path(__file__).parents[1]
PANDA_SCENE = ROOT / "scenarios" / "fixture_in_path.toml"
OWN_SCENE = Path(__file__).parent / "data" / "own_arm" / "scene.toml"
SRC = Path(vfix.__file__).parents[1]  # the tree under test, for the subprocesses


def _short(path: Path, duration_s: float):
    from vfix.scenarios import load_scenario

    return dataclasses.replace(load_scenario(path), duration_s=duration_s)


@pytest.fixture(scope="module")
def panda_result():
    from vfix.sim import run_episode

    return run_episode(_short(PANDA_SCENE, 0.05), "qp")  # 50 cycles


def _snapshot(folder: Path) -> dict[str, str]:
    """Every entry of ``folder`` (hidden ones too) -> a hash of its bytes."""
    return {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "folder"
        for p in sorted(folder.iterdir())
    }


@pytest.fixture
def previous_run(tmp_path, panda_result) -> Path:
    """A complete run folder, as a first ``vfix run`` leaves it."""
    from vfix.sim.outputs import write_episode

    out = tmp_path / "out"
    write_episode(panda_result, out, render=False)
    return out


def _vfix(args: list[str], **kwargs) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(SRC), "PYTHONDONTWRITEBYTECODE": "1"}
    return subprocess.Popen(
        ["nice", "-n", "10", sys.executable, "-m", "vfix", *args], env=env, **kwargs
    )


# --- a reused --out folder holds the last run only -----------------------------------


def test_a_reused_folder_holds_only_the_last_runs_files(tmp_path, previous_run, panda_result):
    from vfix.sim import run_episode
    from vfix.sim.outputs import write_episode

    out = previous_run
    assert (out / "scenario.toml").is_file()
    (out / "scene_site.png").write_bytes(b"a render of an earlier run that had OpenGL")
    (out / "notes.txt").write_text("the user's own file")
    own = run_episode(_short(OWN_SCENE, 0.05), "qp")
    write_episode(own, out, render=False)
    # The panda's scenario.toml was left beside scenario_path.txt, and the replay, which
    # reads it first, showed the panda moved by the other arm's joint angles.
    assert not (out / "scenario.toml").exists()
    assert (out / "scenario_path.txt").read_text() == str(OWN_SCENE.resolve())
    assert load_run(out).scenario.robot.name == own.scenario.robot.name
    # No render this time: the earlier one must not pass as this run's; others stay.
    assert {p.name for p in out.iterdir()} == {
        "metrics.json", "timeseries.csv", "fixtures.json", "scenario_path.txt",
        "trajectory.png", "distance.png", "force.png", "notes.txt",
    }  # fmt: skip
    write_episode(panda_result, out, render=False)
    assert not (out / "scenario_path.txt").exists()
    assert load_run(out).scenario.name == panda_result.scenario.name


def test_a_run_of_the_folders_own_scenario_toml_keeps_it(tmp_path, previous_run, panda_result):
    """``vfix run DIR/scenario.toml --out DIR`` (as ``vfix stress --replay`` suggests):
    the file the run was read from stays the folder's scenario.
    """
    from vfix.sim.outputs import write_replay_files

    own = dataclasses.replace(
        panda_result,
        scenario=dataclasses.replace(
            _short(OWN_SCENE, 0.05), source_path=previous_run / "scenario.toml"
        ),
    )
    text = (previous_run / "scenario.toml").read_text()
    write_replay_files(own, previous_run)
    assert (previous_run / "scenario.toml").read_text() == text
    assert not (previous_run / "scenario_path.txt").exists()


# --- a failed or interrupted run leaves the previous one untouched --------------------


def test_a_write_that_fails_midway_leaves_the_previous_run_untouched(tmp_path, previous_run):
    """The kernel refuses the second file (RLIMIT_FSIZE: a write past it fails with
    EFBIG, as one past a full disk fails with ENOSPC). Before: the new metrics.json, a
    cut timeseries.csv and the old plots.
    """
    from vfix.scenarios.writer import write_scenario

    scenario = write_scenario(_short(PANDA_SCENE, 0.2), tmp_path / "short.toml")
    before = _snapshot(previous_run)
    limit = 16_000  # above metrics.json (2 kB), below a 200-cycle timeseries.csv (90 kB)

    def small_files() -> None:
        resource.setrlimit(
            resource.RLIMIT_FSIZE, (limit, resource.getrlimit(resource.RLIMIT_FSIZE)[1])
        )

    proc = _vfix(
        ["run", str(scenario), "--out", str(previous_run)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=small_files,
    )  # fmt: skip
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 2, err[-3000:]
    errors = [line for line in err.splitlines() if "error" in line]
    assert "Traceback" not in err and len(errors) == 1, err[-3000:]
    assert errors[0].startswith("vfix run: error: ") and "File too large" in errors[0]
    assert _snapshot(previous_run) == before  # no new file, no staging folder either


def test_ctrl_c_while_writing_leaves_the_previous_run_untouched(
    tmp_path, previous_run, monkeypatch, capsys
):
    """Ctrl-C after metrics.json and timeseries.csv were written, during the plots (as the
    fuzzer's Ctrl-C hit it): before, those two were new beside the old run's plots, and a
    traceback of 55-78 lines.
    """
    from vfix.scenarios.writer import write_scenario

    scenario = write_scenario(_short(PANDA_SCENE, 0.05), tmp_path / "short.toml")
    before = _snapshot(previous_run)

    def ctrl_c(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("vfix.sim.outputs.plot_episode", ctrl_c)
    try:
        code = main(["run", str(scenario), "--out", str(previous_run)])
    except KeyboardInterrupt:
        code = "KeyboardInterrupt escaped vfix.cli.main"
    assert code == 130
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(_last_lines(err)) == 1
    assert _last_lines(err)[0].startswith(
        f"vfix run: interrupted; {previous_run} keeps its previous files"
    )
    assert _snapshot(previous_run) == before


def test_an_interrupted_stress_replay_leaves_the_previous_run_untouched(previous_run, monkeypatch):
    """``vfix stress --replay`` wrote its scenario.toml into the folder before the run: an
    interrupted replay left it beside the last run's results."""
    from vfix.stress import replay

    before = _snapshot(previous_run)

    def ctrl_c(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("vfix.sim.outputs.plot_episode", ctrl_c)
    with pytest.raises(KeyboardInterrupt):
        replay(3, "apf", previous_run, duration_s=0.1)
    assert _snapshot(previous_run) == before


def test_ctrl_c_between_two_moves_is_held_until_the_set_is_in_place(tmp_path, monkeypatch):
    """A real SIGINT as the first staged file is moved: the rest follow, then it raises."""
    from vfix.sim import outputs

    out = tmp_path / "out"
    out.mkdir()
    for name in ("a.txt", "b.txt", "c.txt"):
        (out / name).write_text("old")
    real_replace = os.replace

    def replace_then_ctrl_c(src, dst):
        real_replace(src, dst)
        os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(outputs.os, "replace", replace_then_ctrl_c)
    names = ("a.txt", "b.txt", "c.txt")
    with pytest.raises(KeyboardInterrupt), outputs.output_set(out, names) as stage:
        for name in ("a.txt", "b.txt"):
            (stage / name).write_text("new")
    assert sorted(p.name for p in out.iterdir()) == ["a.txt", "b.txt"]
    assert (out / "a.txt").read_text() == (out / "b.txt").read_text() == "new"
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_failed_demo_leaves_the_previous_demo_untouched(tmp_path, monkeypatch):
    """The demo's files are one set: its last controller failing does not leave the first
    two controllers' folders new beside the old third and the old table.
    """
    from vfix.scenarios.writer import write_scenario
    from vfix.sim import demo

    scenario = write_scenario(_short(PANDA_SCENE, 0.05), tmp_path / "short.toml")
    out = tmp_path / "demo"
    for name in ("apf", "apf-guided", "qp"):
        (out / name).mkdir(parents=True)
        (out / name / "metrics.json").write_text('{"old": true}\n')
    (out / "table.md").write_text("old table\n")
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    real = demo.write_episode

    def fail_on_qp(result, out_dir, **kwargs):
        if Path(out_dir).name == "qp":
            raise OSError(28, "No space left on device")
        return real(result, out_dir, render=False)

    monkeypatch.setattr(demo, "write_episode", fail_on_qp)
    with pytest.raises(OSError, match="No space left"):
        demo.run_demo(out, scenario)
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before
    assert not any(p.name.startswith(".vfix-staging-") for p in out.iterdir())


# --- Ctrl-C in a command started with SIGINT ignored ---------------------------------


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _ctrl_c_lines(args: list[str], ready, what: str) -> list[str]:
    """Start ``vfix args`` with SIGINT ignored (a backgrounded job), wait for ``ready(err)``
    (stderr so far), send Ctrl-C: the command must end within 60 s with code 130 and no
    traceback; returns its last stderr lines (:func:`_last_lines`)."""
    with tempfile.TemporaryFile(mode="w+") as err:
        proc = _vfix(args, stdout=subprocess.DEVNULL, stderr=err, text=True,
                     preexec_fn=_ignore_sigint)  # fmt: skip

        def seen() -> bool:
            err.seek(0)
            return ready(err.read())

        deadline = time.monotonic() + 300
        while not seen():
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                pytest.fail(f"never saw {what} (exit code {proc.poll()})")
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            pytest.fail("still running 60 s after Ctrl-C: SIGINT stayed ignored")
        err.seek(0)
        text = err.read()
    assert proc.returncode == 130, text[-3000:]
    assert "Traceback" not in text
    return _last_lines(text)


def _last_lines(text: str) -> list[str]:
    """stderr without the progress bars and the scenes' warnings."""
    return [
        line for line in text.replace("\r", "\n").splitlines()
        if line.strip() and "|" not in line and not line.startswith("WARNING")
    ]  # fmt: skip


def test_vfix_stress_stops_on_ctrl_c_started_with_sigint_ignored(tmp_path) -> None:
    summary = tmp_path / "s.json"
    jsonl = tmp_path / "s.json.jsonl"
    args = ["stress", "--episodes", "500", "--workers", "1", "--duration", "0.2",
            "--controllers", "apf", "--json", str(summary)]  # fmt: skip
    lines = _ctrl_c_lines(
        args, lambda _: jsonl.is_file() and jsonl.read_text().count("\n") >= 1, "an episode"
    )
    assert lines == [
        f"vfix stress: interrupted; the finished episodes are kept in {jsonl}: run the same "
        "command again to resume"
    ]


def test_vfix_run_stops_on_ctrl_c_started_with_sigint_ignored(tmp_path, previous_run) -> None:
    from vfix.scenarios.writer import write_scenario

    scenario = write_scenario(_short(PANDA_SCENE, 120.0), tmp_path / "long.toml")
    before = _snapshot(previous_run)
    args = ["run", str(scenario), "--out", str(previous_run)]
    lines = _ctrl_c_lines(args, lambda err: "cycle/s" in err, "the episode's progress bar")
    assert lines == [
        f"vfix run: interrupted; {previous_run} keeps its previous files (they are replaced "
        "only once all are written)"
    ]
    assert _snapshot(previous_run) == before


def test_a_ctrl_c_that_python_drops_in_a_finalizer_is_delivered_again(monkeypatch) -> None:
    """Python prints and drops a KeyboardInterrupt raised in a weakref callback or
    ``__del__``; a ``vfix run`` hit there ran on to exit code 0 with a traceback shown.
    """
    import weakref

    from vfix.cli import allow_ctrl_c

    monkeypatch.setattr(sys, "unraisablehook", sys.unraisablehook)  # restored afterwards
    allow_ctrl_c()

    class Garbage:
        pass

    def ctrl_c_in_callback(ref) -> None:
        os.kill(os.getpid(), signal.SIGINT)  # its KeyboardInterrupt is raised in here
        time.sleep(0.1)

    garbage = Garbage()
    ref = weakref.ref(garbage, ctrl_c_in_callback)
    with pytest.raises(KeyboardInterrupt):
        del garbage
        time.sleep(5.0)
    assert ref() is None


# --- file modes -----------------------------------------------------------------------


@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_the_fixture_file_gets_the_mode_open_gives(tmp_path, umask) -> None:
    """Was 0600 whatever the umask (mkstemp's), unlike every other output."""
    from vfix.fixtures import Fixture, save_fixtures

    corners = np.array([[x, y, z] for x in (0, 0.1) for y in (0, 0.1) for z in (0, 0.1)])
    fixture = Fixture.from_points(corners, merge_radius=0.001, inflation=1.0, name="box")
    previous = os.umask(umask)
    try:
        save_fixtures(tmp_path / "fixtures.json", [fixture])
        (tmp_path / "plain.txt").write_text("")
    finally:
        os.umask(previous)
    mode = (tmp_path / "fixtures.json").stat().st_mode & 0o777
    assert mode == 0o666 & ~umask == (tmp_path / "plain.txt").stat().st_mode & 0o777
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_output_set_leaves_nothing_behind_when_the_block_fails(tmp_path) -> None:
    from vfix.sim.outputs import output_set

    with pytest.raises(RuntimeError), output_set(tmp_path, ("x.txt",)) as stage:
        (stage / "x.txt").write_text("half")
        raise RuntimeError
    assert list(tmp_path.iterdir()) == []
