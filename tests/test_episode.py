"""Short episodes end to end: marking in the loop, the task, the judge, metrics, outputs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vfix.control.registry import CONTROLLER_NAMES
from vfix.errors import ScenarioError, UnknownBackendError
from vfix.scenarios import load_scenario
from vfix.sim import (
    compute_metrics,
    count_oscillations,
    plot_episode,
    run_episode,
    save_png,
    write_metrics,
)
from vfix.sim.metrics import jerk_rms

# A free path to the goal; a protected box off to the side with a marked fixture, and a
# second fixture that joins the set during the task.
SCENARIO = """
name = "short"
seed = 3
duration_s = 1.5

[controller]
threshold_m = 0.02

[[organs]]
name = "box"
shape = "box"
half_extents_m = [0.02, 0.02, 0.02]
center_m = [0.47, 0.07, 0.06]

[[organs]]
name = "ball"
shape = "sphere"
radius_m = 0.015
center_m = [0.40, -0.06, 0.06]

[[fixtures]]
name = "vf_box"
organ = "box"
n_points = 8
n_key_positions = 8

[[fixtures_added]]
name = "vf_ball"
organ = "ball"
source = "surface"
n_points = 100
merge_radius_m = 0.0005
t_s = 0.5

[operator]
[[operator.goals]]
position_m = [0.46, 0.0, 0.09]
t_s = 0.8
"""

CONTROLLERS = [c for c in ("apf", "qp") if c in CONTROLLER_NAMES]


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    path = tmp_path_factory.mktemp("scenario") / "short.toml"
    path.write_text(SCENARIO)
    return load_scenario(path)


@pytest.fixture(scope="module", params=CONTROLLERS)
def result(request, scenario):
    return run_episode(scenario, request.param, seed=None)


def test_episode_runs_end_to_end(result, scenario):
    log, n = result.log, round(scenario.duration_s / scenario.dt_s)
    assert log.t.shape == (n,) and log.q.shape == (n, 7) and log.force.shape == (n, 3)
    assert np.all(np.isfinite(log.tip)) and np.all(np.isfinite(log.q))
    m = compute_metrics(result)
    assert m.goal_reached, m
    assert m.final_tip_error_m < scenario.operator.goal_tolerance_m
    assert m.judge_collisions == 0 and m.first_collision_time_s is None
    assert m.max_fixture_penetration_m == 0.0
    assert m.max_rcm_error_m < 2e-3
    assert m.realtime_factor > 0 and m.step_time_us["median"] > 0
    assert set(m.step_time_us) == {"median", "p99", "max"}
    assert m.marking_points == 8 and m.marking_duration_s > 0


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_a_scene_without_fixtures_or_without_protected_organs_runs(tmp_path, controller):
    # With nothing to judge the judge's kernel took the minimum of an empty array.
    bare = SCENARIO.split("[[fixtures]]")[0] + "[operator]" + SCENARIO.split("[operator]")[1]
    unprotected = SCENARIO.replace('shape = "box"', 'shape = "box"\nprotected = false')
    unprotected = unprotected.replace('shape = "sphere"', 'shape = "sphere"\nprotected = false')
    for name, text in (("bare", bare), ("unprotected", unprotected)):
        path = tmp_path / f"{name}.toml"
        path.write_text(text)
        r = run_episode(load_scenario(path), controller)
        judge, measured = (
            (r.fixture_judge, r.log.fixture_distance)
            if name == "bare"
            else (r.judge, r.log.clearance)
        )
        assert judge.pairs == 0 and judge.min_distance_m == np.inf and judge.collisions == 0
        assert np.all(measured == np.inf)
        assert compute_metrics(r).goal_reached


def test_a_fixture_added_around_the_trocar_stops_the_run_before_it_starts(tmp_path):
    # It ran on in RECOVERING for every cycle after it was added: no way out of it.
    corners = [[0.45 + x, y, 0.30 + z] for x in (-0.01, 0.01) for y in (-0.01, 0.01)
               for z in (-0.01, 0.01)]  # fmt: skip
    path = tmp_path / "trocar.toml"
    path.write_text(SCENARIO.replace("[operator]", f"""[[fixtures_added]]
name = "vf_wall"
organ = "ball"
source = "points"
points_m = {corners}
merge_radius_m = 0.001
t_s = 0.5

[operator]"""))  # fmt: skip
    with pytest.raises(ScenarioError, match="'vf_wall' contains the trocar"):
        run_episode(load_scenario(path), "qp")


def test_metrics_without_protection_leave_out_only_the_protection(result):
    full = compute_metrics(result).to_dict()
    fast = compute_metrics(result, protection=False).to_dict()
    assert set(full["fixture_protection"]) == {"vf_box", "vf_ball"}
    assert all(0.9 <= p["coverage"] <= 1.0 for p in full["fixture_protection"].values())
    assert fast.pop("fixture_protection") is None
    full.pop("fixture_protection")
    assert fast == full


def test_marked_fixture_is_present_and_scheduled_one_joins_on_time(result):
    assert [f.name for f in result.fixtures] == ["vf_box", "vf_ball"]
    assert result.fixture_events == ((0.5, "vf_ball"),)
    log = result.log
    # The fixture judge watches vf_ball only from t = 0.5 s; the tip is far from both.
    assert np.all(np.isfinite(log.fixture_distance))
    scene = result.scene
    assert scene.model.geom_rgba[scene.fixture_geom_ids["vf_ball"], 3] > 0


def test_metrics_json_has_the_documented_fields(result, tmp_path):
    data = write_metrics(result, tmp_path / "metrics.json")
    loaded = json.loads((tmp_path / "metrics.json").read_text())
    assert loaded == json.loads(json.dumps(data))
    for key, kind in {
        "judge_collisions": int,
        "goal_reached": bool,
        "min_clearance_m": float,
        "min_fixture_distance_m": float,
        "max_fixture_penetration_m": float,
        "max_rcm_error_m": float,
        "final_tip_error_m": float,
        "path_length_m": float,
        "jerk_rms": float,
        "distance_oscillations": int,
        "master_force_max_n": float,
        "master_force_rms_n": float,
        "step_time_us": dict,
    }.items():
        assert isinstance(loaded[key], kind), key
    assert "first_collision_time_s" in loaded and "time_to_goal_s" in loaded


def test_judge_catches_a_controller_that_ignores_the_fixtures(scenario):
    # APF with no force and the goal inside the protected box: the arm must go in.
    goal = scenario.organ("box").shape.center_in_base + [0.0, 0.0, 0.01]
    from dataclasses import replace

    from vfix.sim import Goal

    bad = replace(
        scenario,
        operator=replace(scenario.operator, goals=(Goal(goal, 0.8),)),
        controller_overrides={"apf": {"repulsive_gain": 0.0}},
    )
    m = compute_metrics(run_episode(bad, "apf"))
    assert m.judge_collisions >= 1
    assert 0.0 < m.first_collision_time_s < bad.duration_s
    assert m.min_clearance_m < 0 and m.max_fixture_penetration_m > 0


def test_same_seed_same_episode(scenario):
    a = run_episode(scenario, "apf", seed=11)
    b = run_episode(scenario, "apf", seed=11)
    np.testing.assert_array_equal(a.log.tip, b.log.tip)
    np.testing.assert_array_equal(a.fixtures[0].vertices, b.fixtures[0].vertices)


def test_unknown_controller_fails_before_marking(scenario, monkeypatch):
    def build_scene(*args, **kwargs):
        raise AssertionError("the scene was built (and its organs marked) for a bad name")

    monkeypatch.setattr("vfix.sim.episode.build_scene", build_scene)
    with pytest.raises(UnknownBackendError, match="choose one of"):
        run_episode(scenario, "teleport")


def test_plots_and_renders_are_written(result, tmp_path):
    paths = plot_episode(result, tmp_path)
    assert [p.name for p in paths] == ["trajectory.png", "distance.png", "force.png"]
    assert all(p.stat().st_size > 10_000 for p in paths)
    # vfix defaults MUJOCO_GL to egl and the Makefile installs EGL: a render must work.
    png = save_png(result.scene, tmp_path / "overview.png", width=320, height=240)
    assert png.stat().st_size > 5_000


def test_count_oscillations_counts_bounces_below_the_band():
    t = np.linspace(0, 4 * np.pi, 2000)
    bouncing = 0.01 + 0.004 * np.cos(t)  # two full bounces, all below a 2 cm band
    assert count_oscillations(bouncing, band_m=0.02, hysteresis_m=0.001) == 2
    assert count_oscillations(bouncing, band_m=0.005, hysteresis_m=0.001) == 0  # outside
    assert count_oscillations(bouncing, band_m=0.02, hysteresis_m=0.01) == 0  # too small
    approach = np.linspace(0.05, 0.001, 500)  # straight in, no retreat
    assert count_oscillations(approach, band_m=0.02, hysteresis_m=0.001) == 0


def test_jerk_rms_of_a_cubic_is_its_constant_jerk():
    t = np.arange(0, 1, 1e-3)
    tip = np.zeros((t.size, 3))
    tip[:, 0] = 0.5 * t**3  # jerk = 3 m/s^3
    assert jerk_rms(tip, 1e-3) == pytest.approx(3.0, rel=1e-6)


def test_the_force_replay_reproduces_the_logged_master_force_exactly(tmp_path):
    """An APF episode that presses toward the box (goal 1 cm above its fixture) while the
    second fixture joins mid-run: the replay's master force is the logged one, bit for
    bit; a QP episode has no forces to replay."""
    from vfix.errors import InvalidInputError
    from vfix.sim.force_replay import replay_apf_forces

    path = tmp_path / "press.toml"
    path.write_text(SCENARIO.replace("[0.46, 0.0, 0.09]", "[0.47, 0.07, 0.093]"))
    result = run_episode(load_scenario(path), "apf")
    with pytest.raises(InvalidInputError, match="not an APF controller"):
        replay_apf_forces(run_episode(load_scenario(path), "qp"))
    replay = replay_apf_forces(result)
    assert np.abs(replay.master_n).max() > 0.1  # the episode does feel the fixtures
    np.testing.assert_array_equal(replay.master_n, result.log.force)
    np.testing.assert_array_equal(replay.instrument_distance_m, result.log.controller_distance)
    raw = np.linalg.norm(replay.at_tip_n, axis=1)
    assert np.all(
        np.linalg.norm(replay.master_n, axis=1) <= np.minimum(raw, replay.max_force_n) + 1e-9
    )
