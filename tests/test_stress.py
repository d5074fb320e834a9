"""The stress campaign: valid random scenes, the QP target on 100 episodes, resume, replay.

The 100-episode campaign is the first tenth of the committed 1000-episode run
(``comparisons/results/stress/``, campaign seed 0): same seeds, same scenes.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shlex

import numpy as np
import pytest

from vfix.cli import main
from vfix.errors import InvalidInputError, UnknownBackendError
from vfix.robot import solve_tip_ik
from vfix.scenarios import loads_scenario, shipped_scenarios
from vfix.scenarios.writer import scenario_to_toml
from vfix.stress import random_scene
from vfix.stress.campaign import episode_seed, run_campaign, stress_scenario
from vfix.stress.random_scene import MIN_COVERAGE, START_CLEARANCE_M
from vfix.stress.workspace import REACH_CONE_RAD, REACH_M, shipped_robot

#: Keys that measure the machine, not the episodes (they differ between two runs).
TIMING_KEYS = {
    "timing", "overruns", "overrun_episodes", "step_time_us_max", "step_cpu_us_max",
    "max_step_us", "max_step_cpu_us", "wall_time_s",
}  # fmt: skip


def without_timing(x):
    if isinstance(x, dict):
        return {k: without_timing(v) for k, v in x.items() if k not in TIMING_KEYS}
    if isinstance(x, list):
        return [without_timing(v) for v in x]
    return x


def test_scenes_are_valid_and_a_function_of_their_seed() -> None:
    robot = shipped_robot()
    for i in range(12):
        seed = episode_seed(0, i)
        scene, scenario, text = stress_scenario(seed)
        assert text == stress_scenario(seed)[2]
        assert 1 <= len(scenario.fixtures) <= 5
        assert scene.start_clearance_m >= START_CLEARANCE_M
        assert min(scene.coverage.values()) >= MIN_COVERAGE
        trocar = scenario.trocar_in_base
        assert np.all(np.abs(trocar - robot.description.trocar_in_base) <= [0.02, 0.02, 0.01])
        for goal in scenario.operator.goals:
            v = goal.position_m - trocar
            rho = float(np.linalg.norm(v))
            assert REACH_M[0] - 1e-9 <= rho <= REACH_M[1] + 1e-9
            assert math.acos(-v[2] / rho) <= REACH_CONE_RAD + 1e-9
            ik = solve_tip_ik(robot, goal.position_m, trocar, scenario.home_q, tolerance_m=1e-6)
            assert ik.converged


def test_scenario_files_round_trip() -> None:
    texts = [scenario_to_toml(stress_scenario(episode_seed(0, 0))[1])]
    texts += [
        scenario_to_toml(loads_scenario(p.read_text(), source=p)) for p in shipped_scenarios()
    ]
    for text in texts:
        again = scenario_to_toml(loads_scenario(text))
        a, b = text.splitlines(), again.splitlines()
        # Only the quaternions may move (matrix -> quaternion -> matrix, ~1e-16).
        assert [x for x in a if "quat" not in x] == [x for x in b if "quat" not in x]
        for x, y in zip(a, b, strict=True):
            if x.startswith("quat_wxyz"):
                qx, qy = (np.array(json.loads(s.split("=")[1])) for s in (x, y))
                assert np.allclose(qx, qy, atol=1e-14)


# The QP filter's target on 100 campaign episodes (the 1000-episode campaign is
# comparisons/results/stress): no collision, no penetration, no RCM error, and no
# fallback, every command within the rate limit.
def test_the_qp_meets_its_target_on_100_episodes(tmp_path) -> None:
    summary = run_campaign(
        100, 0, tmp_path / "stress.json", controllers=("qp",), workers=2, progress=False
    )
    qp = summary["controllers"]["qp"]
    assert summary["generator_errors"] == [] and qp["errors"] == 0
    assert qp["episodes"] == 100
    assert qp["judge_collisions"] == 0, qp["failing_seeds"]
    assert qp["fixture_penetrations"] == 0, qp["failing_seeds"]
    assert qp["rcm_violations"] == 0, qp["failing_seeds"]
    assert qp["infeasible_cycles"]["total"] == 0, qp["infeasible_cycles"]
    assert qp["rate_limit_violations"] == 0


class InterruptError(Exception):
    pass


def test_an_interrupted_campaign_resumes_to_the_same_summary(tmp_path) -> None:
    kwargs = dict(controllers=("apf",), workers=2, duration_s=0.3, progress=False)
    whole = run_campaign(6, 5, tmp_path / "whole.json", **kwargs)
    seen = []

    def stop_after_two(record):
        seen.append(record["index"])
        if len(seen) == 2:
            raise InterruptError

    path = tmp_path / "resumed.json"
    with pytest.raises(InterruptError):
        run_campaign(6, 5, path, on_record=stop_after_two, **kwargs)
    jsonl = tmp_path / "resumed.json.jsonl"
    assert len(jsonl.read_text().splitlines()) == 2 and not path.exists()
    with jsonl.open("a") as f:  # killed while writing a third line
        f.write('{"index": 3, "se')
    resumed = run_campaign(6, 5, path, **kwargs)
    assert resumed["timing"]["episodes_this_run"] == 4
    assert without_timing(resumed) == without_timing(whole)
    assert json.loads(path.read_text()) == resumed
    with pytest.raises(InvalidInputError, match="another campaign"):
        run_campaign(6, 6, path, **kwargs)


def test_replay_reproduces_an_episode_and_vfix_run_reproduces_the_replay(tmp_path) -> None:
    seed = episode_seed(0, 1)
    summary = run_campaign(
        2, 0, tmp_path / "s.json", controllers=("apf",), workers=1, progress=False
    )
    record = json.loads((tmp_path / "s.json.jsonl").read_text().splitlines()[1])
    assert record["seed"] == seed and summary["episodes"] == 2
    out = tmp_path / "replay"
    assert main(["stress", "--replay", str(seed), "--controller", "apf", "--out", str(out)]) == 0
    replayed = json.loads((out / "metrics.json").read_text())
    assert main(["run", str(out / "scenario.toml"), "--controller", "apf", "--out", str(out)]) == 0
    rerun = json.loads((out / "metrics.json").read_text())
    for key in ("judge_collisions", "max_fixture_penetration_m", "max_rcm_error_m"):
        assert replayed[key] == record["results"]["apf"][key] == rerun[key]


def test_the_summarys_replay_line_reproduces_an_episode_of_a_moving_campaign(tmp_path) -> None:
    # The scene of a seed depends on the campaign's duration and moving fraction: a
    # replay that dropped either would run another episode than the one recorded.
    summary = run_campaign(
        1, 4, tmp_path / "s.json", controllers=("apf",), workers=1, progress=False,
        duration_s=1.0, moving_fraction=1.0,
    )  # fmt: skip
    record = json.loads((tmp_path / "s.json.jsonl").read_text())
    out = tmp_path / "replay"
    line = summary["replay"].replace("SEED", str(record["seed"])).replace("NAME", "apf")
    assert main(shlex.split(line.replace("DIR", str(out)))[1:]) == 0
    replayed = json.loads((out / "metrics.json").read_text())
    for key in ("min_clearance_m", "max_fixture_penetration_m", "max_rcm_error_m"):
        assert replayed[key] == record["results"]["apf"][key]


def test_replay_options_without_a_replay_and_unknown_replay_controllers_are_refused(
    tmp_path, capsys
) -> None:
    path, out = tmp_path / "s.json", tmp_path / "replay"
    assert main(["stress", "--json", str(path), "--controller", "apf", "--episodes", "1"]) == 2
    assert "--controllers" in capsys.readouterr().err and not path.exists()
    assert main(["stress", "--replay", "5", "--controller", "teleport", "--out", str(out)]) == 2
    # refused before the scenario was written or marked
    assert "choose among" in capsys.readouterr().err and not out.exists()


def test_the_command_writes_its_files_and_rejects_bad_arguments(tmp_path, capsys) -> None:
    path = tmp_path / "s.json"
    argv = ["stress", "--episodes", "2", "--json", str(path), "--controllers", "apf"]
    assert main([*argv, "--workers", "1", "--duration", "0.2"]) == 0
    assert json.loads(path.read_text())["controllers"]["apf"]["episodes"] == 2
    assert "apf | 2 |" in capsys.readouterr().out
    for bad in (
        ["--episodes", "0"],
        ["--controllers", "qp,teleport"],
        ["--workers", "x"],
        ["--duration", "-1"],
        ["--set", "qp.max_joint_accel_rad_s2"],
        ["--replay", "-2"],
    ):
        with pytest.raises(SystemExit) as info:
            main(["stress", "--json", str(path), *bad])
        assert info.value.code == 2
        assert "error: argument" in capsys.readouterr().err
    assert main(["stress", "--episodes", "1"]) == 2  # no --json
    assert main(["stress", "--json", str(path), "--set", "qp.wings=2"]) == 2
    assert "no option ['wings']" in capsys.readouterr().err
    with pytest.raises(UnknownBackendError, match="choose among"):
        run_campaign(1, 0, path, controllers=("teleport",))
    with pytest.raises(InvalidInputError, match="episodes"):
        run_campaign(0, 0, path)
    with pytest.raises(InvalidInputError):
        random_scene(-1)


def test_a_moving_fraction_moves_one_organ_and_leaves_the_rest_of_the_scene_alone() -> None:
    seed = episode_seed(0, 3)
    still = stress_scenario(seed)[1]
    scene, moving, text = stress_scenario(seed, moving_fraction=1.0)
    moved = [o for o in moving.organs if o.motion is not None]
    assert len(moved) == 1 and moved[0].name in {f.organ for f in moving.fixtures}
    assert scene.moves[-1].startswith(moved[0].name)
    assert [o.name for o in moving.organs] == [o.name for o in still.organs]
    same = dataclasses.replace(moving, organs=still.organs, description=still.description)
    assert scenario_to_toml(same) == scenario_to_toml(still)  # only the motion differs
    assert scenario_to_toml(loads_scenario(text, source="s.toml")) == text  # round trip
    with pytest.raises(InvalidInputError, match="moving_fraction"):
        run_campaign(1, 0, "unused.json", moving_fraction=1.5)
