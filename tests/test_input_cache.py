"""Set-up results kept per process (:mod:`vfix.sim.input_cache`): built fixtures,
marking plans and marking phases. The same inputs give the kept result, any changed input
builds anew, and what is kept is exactly what a fresh build gives."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest

from vfix.scenarios import load_scenario
from vfix.sim import fixture_build, marking_phase, run_episode
from vfix.sim.episode import EpisodeRunner
from vfix.sim.episode_scene import build_scene
from vfix.sim.fixture_build import build_fixture, fixture_seed
from vfix.sim.input_cache import InputCache


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("scenarios/paper_box.toml")


CACHES = (fixture_build.BUILT_FIXTURES, marking_phase.MARKING_PLANS, marking_phase.MARKING_OUTCOMES)


@pytest.fixture(autouse=True)
def nothing_kept():
    for cache in CACHES:
        cache.clear()
    yield
    for cache in CACHES:
        cache.clear()


def _build(scenario, robot, index=0, seed=None):
    seed = fixture_seed(scenario.seed, index) if seed is None else seed
    return build_fixture(scenario, robot, scenario.fixtures[index], seed)


def test_the_same_inputs_give_the_kept_fixture_read_only(scenario, robot):
    first = _build(scenario, robot)
    assert scenario.fixtures[0].source == "marking" and first.mark_qs is not None
    again = _build(load_scenario("scenarios/paper_box.toml"), robot)  # equal, not the same
    assert again is first
    with pytest.raises(ValueError):
        first.mark_qs[0, 0] = 0.0  # shared by every later hit: nobody may change it


def test_the_kept_fixture_is_what_a_fresh_build_gives(scenario, robot):
    kept = _build(scenario, robot)
    fresh = fixture_build._build_fixture(
        scenario, robot, scenario.fixtures[0], fixture_seed(scenario.seed, 0)
    )
    np.testing.assert_array_equal(kept.fixture.vertices, fresh.fixture.vertices)
    np.testing.assert_array_equal(kept.mark_qs, fresh.mark_qs)
    assert kept.skipped == fresh.skipped


def _moved_organ(scenario, name, offset_m):
    organs = tuple(
        dataclasses.replace(o, shape=dataclasses.replace(
            o.shape, center_in_base=o.shape.center_in_base + offset_m))
        if o.name == name else o
        for o in scenario.organs
    )  # fmt: skip
    return dataclasses.replace(scenario, organs=organs)


@pytest.mark.parametrize("change", ["seed", "noise", "marked organ", "other organ", "trocar"])
def test_any_changed_input_builds_anew(scenario, robot, change):
    kept = _build(scenario, robot)
    fdef = scenario.fixtures[0]
    seed = fixture_seed(scenario.seed, 0)
    if change == "seed":
        seed += 1
    elif change == "noise":
        fdef = dataclasses.replace(fdef, noise_m=fdef.noise_m + 1e-4)
    elif change == "marked organ":
        scenario = _moved_organ(scenario, fdef.organ, np.array([1e-3, 0.0, 0.0]))
    elif change == "other organ":  # an obstacle for the marking arm
        other = next(o.name for o in scenario.organs if o.name != fdef.organ)
        scenario = _moved_organ(scenario, other, np.array([0.0, 1e-3, 0.0]))
    else:
        scenario = dataclasses.replace(
            scenario, trocar_in_base=scenario.trocar_in_base + np.array([0.0, 0.0, 1e-4])
        )
    changed = build_fixture(scenario, robot, fdef, seed)
    assert changed is not kept
    if change in ("seed", "noise", "marked organ"):
        assert not np.array_equal(changed.fixture.vertices, kept.fixture.vertices)


def test_a_kept_fixture_says_again_what_its_marking_skipped(robot, caplog):
    scenario = load_scenario("scenarios/narrow_gap.toml")
    for _ in range(2):
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="vfix"):
            built = _build(scenario, robot)
        assert built.skipped
        assert any("targets skipped" in r.getMessage() for r in caplog.records)


def test_inputs_that_do_not_pickle_are_built_and_not_kept(scenario, robot):
    shape = scenario.organ(scenario.fixtures[0].organ).shape
    odd = dataclasses.replace(shape)
    object.__setattr__(odd, "note", lambda: "a user's attribute that does not pickle")
    organs = tuple(
        dataclasses.replace(o, shape=odd) if o.shape is shape else o for o in scenario.organs
    )
    scenario = dataclasses.replace(scenario, organs=organs)
    built = _build(scenario, robot)
    assert built.mark_qs is not None and len(fixture_build.BUILT_FIXTURES) == 0


def test_the_marking_plan_is_kept_and_is_what_planning_gives(scenario, robot):
    _, built = build_scene(scenario, robot, scenario.seed)
    marks = {name: b.mark_qs for name, b in built.items()}
    plan = marking_phase.marking_plan(scenario, robot, marks)
    assert marking_phase.marking_plan(scenario, robot, dict(marks)) is plan
    marked = tuple(f for f in scenario.initial_fixtures if marks.get(f.name) is not None)
    fresh = marking_phase._plan(scenario, robot, marked, marks)
    assert [f.name for f, _ in plan] == [f.name for f, _ in fresh] and len(plan) == 3
    for (_, legs), (_, fresh_legs) in zip(plan, fresh, strict=True):
        assert [d for _, d in legs] == [d for _, d in fresh_legs]
        for (path, _), (fresh_path, _) in zip(legs, fresh_legs, strict=True):
            np.testing.assert_array_equal(path, fresh_path)
            assert not path.flags.writeable
    moved = {**marks, plan[0][0].name: marks[plan[0][0].name] + 1e-4}
    assert marking_phase.marking_plan(scenario, robot, moved) is not plan


def _same_data(a, b) -> None:
    """Two MuJoCo ``MjData`` equal in what the next step reads and what it computed."""
    for name in ("qpos", "qvel", "qacc_warmstart", "ctrl", "qfrc_applied", "xpos", "time"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def _same_episode(a, b) -> None:
    """Two episode results equal in everything but their wall times."""
    timing = {"step_time_us", "step_cpu_us", "cycle_time_us"}
    for field in dataclasses.fields(a.log):
        if field.name not in timing:
            np.testing.assert_array_equal(getattr(a.log, field.name), getattr(b.log, field.name))
    assert (a.judge, a.fixture_judge, a.marking) == (b.judge, b.fixture_judge, b.marking)
    assert [f.name for f in a.fixtures] == [f.name for f in b.fixtures]
    _same_data(a.scene.data, b.scene.data)


def test_a_kept_marking_phase_gives_the_episode_that_marking_gives():
    """A marking phase restored from the kept one (same scenario and seed, another
    controller or the same) leaves the episode to run, to the bit, as marking in the loop
    does; another seed marks anew."""
    s = dataclasses.replace(load_scenario("scenarios/narrow_gap.toml"), duration_s=0.4)
    marked = {c: run_episode(s, c) for c in ("qp", "apf")}  # the second restores
    assert len(marking_phase.MARKING_OUTCOMES) == 1 and marked["qp"].marking.cycles > 1000
    kept = run_episode(s, "qp")
    marking_phase.MARKING_OUTCOMES.clear()
    fresh_apf = run_episode(s, "apf")
    for a, b in ((marked["qp"], kept), (marked["apf"], fresh_apf)):
        _same_episode(a, b)
    run_episode(s, "qp", seed=s.seed + 1)
    assert len(marking_phase.MARKING_OUTCOMES) == 2


def test_a_kept_marking_phase_adds_the_fixtures_and_leaves_the_scene_as_marking_does():
    s = load_scenario("scenarios/narrow_gap.toml")
    outcomes = []
    for damping in (0.0, 0.0, 0.5):  # marks, restores, marks again on a changed model
        runner = EpisodeRunner(s, "qp", s.seed)
        runner.scene.model.dof_damping[0] += damping
        runner.scene.begin_cycle()
        runner.organ_judge.measure(0.0)  # a judge that has measured before
        added: list[str] = []
        summary = marking_phase.run_marking_phase(
            s, runner.robot, runner.scene, runner.odometer, runner.organ_judge, runner.marks,
            added.append,
        )  # fmt: skip
        outcomes.append((added, summary, runner.scene.state(), runner.organ_judge.report()))
    (added, summary, state, report), kept, changed = outcomes
    assert len(marking_phase.MARKING_OUTCOMES) == 2  # the changed model missed
    assert changed[1].max_rcm_error_m != summary.max_rcm_error_m
    assert kept[0] == added and len(added) == 2 and kept[1] == summary
    assert report.cycles == summary.cycles and kept[3].cycles == 0  # reset, as at the start
    _same_data(kept[2].data, state.data)
    for name in ("q_ref", "qdot_cmd"):
        np.testing.assert_array_equal(getattr(kept[2], name), getattr(state, name))


def test_the_cache_keeps_the_most_recent_and_never_what_does_not_pickle():
    cache, calls = InputCache(keep=2), []

    def build(x):
        calls.append(x)
        return [x]

    for x in (1, 2, 1, 3, 1, 2):  # 2 is dropped when 3 comes in: 1 was used since
        cache.get_or_build((x,), lambda x=x: build(x))
    assert calls == [1, 2, 3, 2] and len(cache) == 2
    first, kept = cache.get_or_build((lambda: None,), lambda: build("odd"))
    again, kept_again = cache.get_or_build((lambda: None,), lambda: build("odd"))
    assert first == again == ["odd"] and not kept and not kept_again and calls[-2:] == ["odd"] * 2
