"""Many episodes in a fixed order, on a :class:`~vfix.task_pool.TaskPool`: what the
comparison scripts run.

A job is one (scenario, controller, seed); the worker runs the episode, computes its
metrics and, if the job asks, a picklable extract of the full result (``post``: the
:class:`~vfix.sim.results.EpisodeResult` holds the MuJoCo scene, which cannot leave the
worker). Outcomes come back in job order, whatever the pool. ``post`` functions must be
importable by module name in a fresh interpreter (``vfix compare`` puts ``comparisons/``
on ``sys.path``). ``vfix compare --ray`` runs every batch of the experiment on Ray
(:func:`batches_on`).

Every shipped controller is bit-exact for its seed, in any process (the QP filter's
default solver is daqp), so outcomes do not depend on the pool, timing metrics
(:data:`TIMING_METRICS`) aside. With ``solver="proxsuite"`` they can: proxsuite 0.8.0's
answer changes in the last bit with the memory placement of its buffers (4 digests from
4 processes on ``paper_box``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tqdm import tqdm

from vfix.errors import InvalidInputError
from vfix.sim.episode import run_episode
from vfix.sim.metrics import compute_metrics
from vfix.sim.results import EpisodeResult
from vfix.task_pool import TaskPool

if TYPE_CHECKING:
    from vfix.scenarios.schema import Scenario

#: Metrics that measure the machine, not the episode: they differ between runs.
TIMING_METRICS: tuple[str, ...] = (
    "step_time_us", "step_cpu_us", "cycle_time_us", "realtime_factor",
)  # fmt: skip


@dataclass(frozen=True)
class EpisodeJob:
    """One episode to run.

    Attributes:
        scenario: A scenario file or a :class:`~vfix.scenarios.Scenario` (picklable).
        controller: A name of :data:`vfix.control.CONTROLLER_NAMES`.
        seed: Seed of marking and of the hand's noise.
        tag: Free label carried to the outcome (e.g. which variant of a scenario).
        post: ``post(result) -> Any`` run in the worker on the full result; its return
            value (picklable) becomes :attr:`EpisodeOutcome.extra`. Must be a
            module-level function (it is pickled by reference).
    """

    scenario: str | Path | Scenario
    controller: str
    seed: int
    tag: str = ""
    post: Callable[[EpisodeResult], Any] | None = None


@dataclass(frozen=True)
class EpisodeOutcome:
    """What a worker sends back for one job.

    Attributes:
        job: The job.
        scenario_name: The scenario's ``name``.
        metrics: :meth:`EpisodeMetrics.to_dict` of the episode.
        extra: ``job.post(result)``, or None without ``post``.
        wall_time_s: Wall time of the episode in the worker, marking included [s].
    """

    job: EpisodeJob
    scenario_name: str
    metrics: dict
    extra: Any
    wall_time_s: float


def non_timing(metrics: dict) -> dict:
    """``metrics`` without :data:`TIMING_METRICS`: the part a rerun must reproduce."""
    return {k: v for k, v in metrics.items() if k not in TIMING_METRICS}


def run_job(job: EpisodeJob) -> EpisodeOutcome:
    """Run one job in this process."""
    start = time.perf_counter()
    result = run_episode(job.scenario, job.controller, seed=job.seed)
    metrics = compute_metrics(result, protection=False).to_dict()  # no experiment reads it
    extra = job.post(result) if job.post is not None else None
    return EpisodeOutcome(
        job=job,
        scenario_name=result.scenario.name,
        metrics=metrics,
        extra=extra,
        wall_time_s=time.perf_counter() - start,
    )


_session_pool: TaskPool | None = None


@contextmanager
def batches_on(pool: TaskPool | None) -> Iterator[None]:
    """Within the block, :func:`run_batch` runs on ``pool`` whatever its ``processes``
    (None: as asked).
    """
    global _session_pool
    previous, _session_pool = _session_pool, pool
    try:
        yield
    finally:
        _session_pool = previous


def run_batch(
    jobs: Sequence[EpisodeJob],
    *,
    processes: int = 2,
    desc: str = "episodes",
    progress: bool = True,
) -> list[EpisodeOutcome]:
    """Run ``jobs`` on ``processes`` local worker processes (or the pool of
    :func:`batches_on`); outcomes in job order.

    Args:
        jobs: The episodes, in the order the outcomes are wanted.
        processes: Worker processes (1: run in this process, no pool).
        desc: Label of the tqdm progress bar.
        progress: Show the progress bar (one tick per episode).

    Raises:
        InvalidInputError: ``processes`` < 1.
    """
    if not (isinstance(processes, int) and processes >= 1):
        raise InvalidInputError(f"processes must be an integer >= 1, got {processes!r}")
    pool = _session_pool or TaskPool(processes)
    jobs = list(jobs)
    # Groups small enough for 4 a worker: the last one does not keep the others waiting.
    groups = scene_groups(jobs, max(1, -(-len(jobs) // (4 * pool.workers))))
    outcomes: list[EpisodeOutcome | None] = [None] * len(jobs)
    with tqdm(total=len(jobs), desc=desc, unit="episode", disable=not progress) as bar:
        tasks = [[jobs[i] for i in group] for group in groups]
        for g, group_outcomes in pool.imap_unordered(run_jobs, tasks):
            for i, outcome in zip(groups[g], group_outcomes, strict=True):
                outcomes[i] = outcome
            bar.update(len(group_outcomes))
    return outcomes


def run_jobs(jobs: list[EpisodeJob]) -> list[EpisodeOutcome]:
    """Run ``jobs`` one after the other in this process (one task of a pool)."""
    return [run_job(job) for job in jobs]


def scene_groups(jobs: Sequence[EpisodeJob], most: int) -> list[list[int]]:
    """Job indices grouped by (scenario, seed), at most ``most`` a group, in order.

    One group runs in one worker: its episodes share their built fixtures and marking
    plan there (:mod:`vfix.sim.input_cache`; 0.1-3 s an episode of the shipped scenes),
    which jobs of the same scene spread over the workers would each build again. The
    groups are what a worker runs, never what it computes: outcomes stay those of the jobs.
    """
    by_scene: dict[tuple[str, int], list[int]] = {}
    for i, job in enumerate(jobs):
        name = str(job.scenario) if isinstance(job.scenario, str | Path) else job.scenario.name
        by_scene.setdefault((name, job.seed), []).append(i)
    return [g[k : k + most] for g in by_scene.values() for k in range(0, len(g), most)]
