"""The `vfix` command end to end, on a scenario written by hand from scenarios/README.md."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from vfix.cli import main
from vfix.control import CONTROLLER_NAMES
from vfix.scenarios import shipped_scenarios

HAND_WRITTEN = """
name = "hand_written"
seed = 3
duration_s = 2.0

[controller]
threshold_m = 0.02

[[organs]]
name = "kidney"
shape = "ellipsoid"
center_m = [0.46, 0.03, 0.06]
radii_m = [0.02, 0.015, 0.012]

[[fixtures]]
name = "vf_kidney"
source = "surface"
organ = "kidney"
n_points = 200
merge_radius_m = 0.001
inflation = 1.2
margin_m = 0.003

[operator]
max_speed_m_s = 0.1

[[operator.goals]]
position_m = [0.45, -0.02, 0.09]
t_s = 1.5

[sim]
marking_phase = false
"""


def test_list_prints_one_name_per_line(capsys) -> None:
    assert main(["list", "controllers"]) == 0
    assert capsys.readouterr().out.split() == list(CONTROLLER_NAMES)
    assert main(["list", "scenarios"]) == 0
    assert capsys.readouterr().out.split() == [str(p) for p in shipped_scenarios()]


def test_run_and_check_a_hand_written_scenario(tmp_path, capsys) -> None:
    scenario = tmp_path / "hand_written.toml"
    scenario.write_text(HAND_WRITTEN)
    out = tmp_path / "run"
    assert main(["run", str(scenario), "--controller", "qp", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["judge_collisions"] == 0 and metrics["goal_reached"] is True
    for name in ("timeseries.csv", "trajectory.png", "distance.png", "force.png"):
        assert (out / name).stat().st_size > 0
    golden = tmp_path / "golden.json"
    assert main(["check", str(scenario), "--golden", str(golden), "--update"]) == 0
    assert main(["check", str(scenario), "--golden", str(golden)]) == 0
    assert "1 passed, 0 failed" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (b"[1, 2]", "no golden values"),
        (b"\xff\xfe", "not valid JSON"),
        (b'{"controller": "qp", "scenarios": {"paper_box": null}}', "must map metric names"),
        (b'{"controller": "qp", "scenarios": {"paper_box": {"min_clearance_m": "x"}}}',
         "scenarios.paper_box.min_clearance_m must be a number"),
        (b'{"controller": "qp", "scenarios": {"paper_box": {"goal_reached": [true]}}}',
         "scenarios.paper_box.goal_reached must be a number"),
    ],
)  # fmt: skip
def test_a_damaged_golden_file_is_refused_before_any_episode_runs(
    tmp_path, capsys, monkeypatch, text, expected
) -> None:
    # A hand-edited file gave a traceback, after the first episode had run.
    def run_episode(*args, **kwargs):
        raise AssertionError("an episode ran before the golden file was checked")

    monkeypatch.setattr("vfix.sim.regression.run_episode", run_episode)
    golden = tmp_path / "golden.json"
    golden.write_bytes(text)
    assert main(["check", "paper_box", "--golden", str(golden)]) == 2
    assert expected in capsys.readouterr().err


def test_bad_scenario_file_is_a_clear_cli_error(tmp_path, capsys) -> None:
    scenario = tmp_path / "bad.toml"
    scenario.write_text(HAND_WRITTEN.replace("radii_m", "radius_typo_m"))
    assert main(["run", str(scenario), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "organs[0]" in err and "Traceback" not in err


def test_bench_episode_reports_every_shipped_scenario(tmp_path) -> None:
    out = tmp_path / "episode.json"
    assert main(["bench", "episode", "--quick", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert set(result["scenarios"]) == {p.stem for p in shipped_scenarios()}
    factors = [v["realtime_factor"] for v in result["scenarios"].values()]
    assert result["realtime_factor_median"] == pytest.approx(float(np.median(factors)), abs=0.01)
    assert all(f > 0 for f in factors)


def test_a_mujoco_gl_backend_that_cannot_load_is_one_line(tmp_path) -> None:
    # MUJOCO_GL=osmesa without its library ended every command in PyOpenGL's traceback.
    env = {**os.environ, "MUJOCO_GL": "nonsense"}
    argv = [sys.executable, "-m", "vfix", "run", "paper_box", "--out", str(tmp_path / "r")]
    done = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 2
    assert done.stderr.startswith("vfix: error: importing MuJoCo failed with MUJOCO_GL='nonsense'")
    assert len(done.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists()
