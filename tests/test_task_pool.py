"""The task pool: local processes and a real local Ray (2 CPUs) give the same results,
a worker that dies loses only its task (retried, and said), a task's error comes back."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from vfix.errors import InvalidInputError, WorkerLostError
from vfix.stress.campaign import run_campaign
from vfix.task_pool import RAY_LOCAL, TaskPool

_TIMING = ("overruns", "step_time_us_max", "step_cpu_us_max", "wall_time_s")


def square(x: int) -> int:
    return x * x


def fail_on_three(x: int) -> int:
    if x == 3:
        raise ArithmeticError("three is not allowed")
    return x


def die_once(task: tuple[str, int]) -> int:
    """Kills its own worker process the first time it sees ``task`` (a marker file says
    it did), as a crash in native code or the OOM killer would."""
    folder, x = task
    marker = Path(folder) / f"died_{x}"
    if x == 2 and not marker.exists():
        marker.write_text("")
        os._exit(7)
    return x * 10


def always_die(x: int) -> int:
    os._exit(7)


@pytest.fixture(scope="module")
def ray_pool():
    pool = TaskPool(2, ray=RAY_LOCAL)
    yield pool
    pool.close()


@pytest.mark.parametrize("backend", ["process", "ray"])
def test_results_in_order_and_as_they_finish(backend, ray_pool) -> None:
    pool = ray_pool if backend == "ray" else TaskPool(2)
    assert list(pool.imap(square, range(7))) == [x * x for x in range(7)]
    assert sorted(pool.imap_unordered(square, [5, 6, 7])) == [(0, 25), (1, 36), (2, 49)]


@pytest.mark.parametrize("backend", ["process", "ray"])
def test_a_task_that_raises_raises_here(backend, ray_pool) -> None:
    pool = ray_pool if backend == "ray" else TaskPool(2)
    with pytest.raises(ArithmeticError, match="three is not allowed"):
        list(pool.imap(fail_on_three, range(6)))


@pytest.mark.parametrize("backend", ["process", "ray"])
def test_a_dead_worker_loses_only_its_task_which_is_retried(backend, ray_pool, tmp_path) -> None:
    pool = ray_pool if backend == "ray" else TaskPool(2)
    pool.retried.clear()
    tasks = [(str(tmp_path), x) for x in range(5)]
    assert list(pool.imap(die_once, tasks)) == [0, 10, 20, 30, 40]
    assert (tmp_path / "died_2").exists()  # it really died once
    if backend == "ray":
        assert pool.retried == [2]
    else:  # a dead worker breaks a process pool: the task beside it is run again too
        assert 2 in pool.retried and len(pool.retried) <= 2


def test_a_task_that_always_kills_its_worker_gives_up_with_a_typed_error() -> None:
    with pytest.raises(WorkerLostError, match="task 0: its worker died 2 times"):
        list(TaskPool(2, max_retries=1).imap(always_die, [1, 2]))


@pytest.mark.parametrize(
    "kwargs", [{"workers": 0}, {"workers": 2.0}, {"max_retries": -1}, {"ray": ""}, {"ray": 5}]
)
def test_bad_arguments_are_typed_errors(kwargs) -> None:
    with pytest.raises(InvalidInputError):
        TaskPool(**kwargs)


def test_a_stress_campaign_on_ray_equals_the_local_pool(ray_pool, tmp_path) -> None:
    """The same seeds on 2 local processes and on Ray: the same records, timing aside."""

    def records(path: Path) -> list[dict]:
        out = []
        for line in path.read_text().splitlines():
            r = json.loads(line)
            for result in r["results"].values():
                for key in _TIMING:
                    result.pop(key, None)
            out.append(r)
        return sorted(out, key=lambda r: r["index"])

    args = dict(controllers=("qp", "apf"), duration_s=0.4, progress=False)
    local = run_campaign(4, 3, tmp_path / "local.json", workers=2, **args)
    on_ray = run_campaign(4, 3, tmp_path / "ray.json", workers=2, ray=RAY_LOCAL, **args)
    assert on_ray["timing"]["backend"] == "ray (local)"
    assert local["timing"]["episodes_retried"] == on_ray["timing"]["episodes_retried"] == []
    assert records(tmp_path / "local.json.jsonl") == records(tmp_path / "ray.json.jsonl")

    def untimed(summary: dict) -> dict:
        return {
            name: {k: v for k, v in c.items() if "step" not in k and "overrun" not in k}
            for name, c in summary["controllers"].items()
        }

    assert untimed(local) == untimed(on_ray)


def test_a_batch_runs_each_scene_in_one_worker_and_returns_its_jobs_in_order() -> None:
    """`run_batch` groups the jobs of one (scenario, seed), so that they share their built
    fixtures in one worker (vfix.sim.input_cache), and hands back every outcome in job
    order, equal to running the jobs one by one here."""
    import dataclasses

    from vfix.scenarios import load_scenario
    from vfix.sim.batch import EpisodeJob, non_timing, run_batch, scene_groups

    scenario = load_scenario("scenarios/arm_links.toml")
    scenario = dataclasses.replace(scenario, duration_s=0.02)
    controllers = ("qp", "apf", "qp-tip", "apf-guided")
    jobs = [EpisodeJob(scenario, c, seed) for seed in range(4) for c in controllers]
    assert scene_groups(jobs, most=8)[:2] == [[0, 1, 2, 3], [4, 5, 6, 7]]
    assert scene_groups(jobs, most=3)[:3] == [[0, 1, 2], [3], [4, 5, 6]]
    pooled = run_batch(jobs, processes=2, progress=False)
    inline = run_batch(jobs, processes=1, progress=False)
    order = [(j.controller, j.seed) for j in jobs]
    assert [(o.job.controller, o.job.seed) for o in pooled] == order
    assert [(o.job.controller, o.job.seed) for o in inline] == order
    assert [non_timing(o.metrics) for o in pooled] == [non_timing(o.metrics) for o in inline]
