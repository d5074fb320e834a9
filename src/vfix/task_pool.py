"""Tasks on worker processes, on this machine or on a Ray cluster: the one runner of
``vfix compare`` and ``vfix stress``.

A task is ``fn(task)`` with ``fn`` a module-level function (pickled by reference, so a
fresh interpreter must be able to import it) and ``task`` picklable. Results stream back
as they finish (:meth:`TaskPool.imap_unordered`, with each task's index) or in task order
(:meth:`TaskPool.imap`). Where a task runs never changes its result: the episodes are
deterministic for their seeds, so a campaign on Ray equals the same campaign on the
local pool (tested), timing aside.

Backends:

- **Local processes** (``ray=None``): ``workers`` spawned interpreters (spawn, not
  fork: a forked worker inherits the parent's OpenGL context if it rendered before, and
  hung rendering in the test suite), one thread each (``OPENBLAS_NUM_THREADS=1`` ...:
  BLAS threads that spin between calls took the other worker's core).
- **Ray** (``ray="local"`` starts Ray in this process with ``workers`` CPUs; ``ray=ADDRESS``
  joins a running cluster, e.g. ``"auto"`` or ``"10.0.0.1:6379"``). Every node needs the
  same Python environment with vfix installed (and, for ``vfix compare``, the checkout's
  ``comparisons/`` at the same path): this module does not ship code. A locally started
  Ray gets this process's ``sys.path`` as its workers' ``PYTHONPATH``.

A worker that dies (killed, out of memory, its node lost) loses only the task it was
running: that task is submitted again, at most ``max_retries`` times, and
:attr:`TaskPool.retried` lists it, so a campaign's summary can say so. (On local
processes a dead worker breaks the whole pool, which cannot say whose task it was: every
task in flight, at most one per worker, is listed and run again alone, and only a task
whose worker dies while it runs alone counts as a retry.) A task that raises is not
retried: its exception is raised here (the work is deterministic; it would raise again).

Local workers end with the process that started them (Linux: ``PR_SET_PDEATHSIG``), and
a pool that is stopped early (an error, Ctrl-C, SIGTERM) terminates them at once.
"""

from __future__ import annotations

import argparse
import contextlib
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from vfix._log import logger
from vfix.errors import BackendNotInstalledError, InvalidInputError, WorkerLostError

#: ``ray=`` value that starts Ray in this process instead of joining a cluster.
RAY_LOCAL = "local"
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
_SINGLE_THREAD = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def int_at_least(low: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer >= ``low``, else a usage error saying so."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    return parse


def add_pool_options(parser, *, workers_default: int | None, workers_help: str) -> None:
    """``--workers N`` and ``--ray [ADDRESS]`` on an argparse parser: without an address
    Ray starts here.
    """
    parser.add_argument(
        "--workers", type=int_at_least(1), default=workers_default, help=workers_help
    )
    parser.add_argument(
        "--ray", nargs="?", const=RAY_LOCAL, default=None, metavar="ADDRESS",
        help="run the episodes on Ray: alone, Ray starts here with --workers CPUs; with an "
        "address (auto, HOST:6379) it joins that cluster (ray start --head, then "
        "ray start --address=HOST:6379 on the other nodes); needs vfix[cluster]",
    )  # fmt: skip


def _task_number(task: Any, index: int) -> str:
    return f"task {index}"


def _die_with_parent(parent: int) -> None:
    """Initializer of a local worker: end it when the campaign's process ends.

    A worker outlived a parent killed by SIGTERM before it could shut the pool down, or
    by SIGKILL (it never can), reparented to init with its ~300 MB, for good. Linux can
    say so at the parent's death (``PR_SET_PDEATHSIG``); elsewhere the parent's own
    cleanup on SIGTERM (:mod:`vfix.cli`) is all there is.
    """
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):  # no prctl here: work on
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent:  # the parent died before the request above took effect
        os._exit(1)


def _stop_workers(executor: ProcessPoolExecutor) -> None:
    """Terminate the executor's workers now: an interrupted pool's tasks are not wanted,
    and ``shutdown(wait=True)`` waited for each to finish its episode (a SIGTERM to the
    parent does not reach them, as Ctrl-C does the whole process group).
    """
    # _processes is private but stable since 3.8; Python 3.14 has terminate_workers().
    for process in list((getattr(executor, "_processes", None) or {}).values()):
        with contextlib.suppress(OSError, ValueError):  # already gone
            process.terminate()


def _indexed(item: tuple[Callable[[Any], Any], int, Any]) -> tuple[int, Any]:
    fn, index, task = item
    return index, fn(task)


class TaskPool:
    """Where tasks run (see the module docstring).

    Args:
        workers: Local worker processes, or the CPUs of a locally started Ray (>= 1; 1 with
            ``ray=None``: in this process, no pool). Ignored when joining a cluster (it has
            its own CPUs).
        ray: None (local processes), :data:`RAY_LOCAL`, or a cluster address.
        max_retries: How often a task whose worker died is submitted again (>= 0).

    Attributes:
        retried: Indices of tasks submitted again after their worker died, once per retry.
        backend: ``"process"``, ``"ray"`` (or ``"inline"`` for one local worker).

    Raises:
        InvalidInputError: Bad ``workers``, ``ray`` or ``max_retries``.
        BackendNotInstalledError: ``ray`` given and Ray not installed
            (``pip install 'vfix[cluster]'``).
    """

    def __init__(self, workers: int = 2, *, ray: str | None = None, max_retries: int = 2):
        for name, value, low in (("workers", workers, 1), ("max_retries", max_retries, 0)):
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise InvalidInputError(f"{name} must be an int >= {low}, got {value!r}")
        if ray is not None and (not isinstance(ray, str) or not ray.strip()):
            raise InvalidInputError(
                f"ray must be {RAY_LOCAL!r} or a cluster address such as 'auto' or "
                f"'10.0.0.1:6379', got {ray!r}"
            )
        if ray is not None:
            try:
                import ray as _ray  # noqa: F401
            except ImportError as e:
                raise BackendNotInstalledError(
                    "Ray is not installed: pip install 'vfix[cluster]' (or pip install ray)"
                ) from e
        self.workers, self.ray_address, self.max_retries = workers, ray, max_retries
        self.backend = "ray" if ray is not None else ("inline" if workers == 1 else "process")
        self.retried: list[int] = []
        self._started_ray = False

    def __enter__(self) -> TaskPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Shut down the Ray this pool started (a joined cluster keeps running)."""
        if self._started_ray:
            import ray

            ray.shutdown()
            self._started_ray = False

    def imap(self, fn: Callable[[Any], Any], tasks: Iterable[Any]) -> Iterator[Any]:
        """``fn(task)`` for every task, yielded in task order."""
        buffered: dict[int, Any] = {}
        following = 0
        for index, result in self.imap_unordered(fn, tasks):
            buffered[index] = result
            while following in buffered:
                yield buffered.pop(following)
                following += 1

    def imap_unordered(
        self,
        fn: Callable[[Any], Any],
        tasks: Iterable[Any],
        describe: Callable[[Any, int], str] | None = None,
    ) -> Iterator[tuple[int, Any]]:
        """``(index, fn(task))`` for every task, as each finishes.

        Args:
            fn: A module-level function of one task.
            tasks: The tasks.
            describe: ``describe(task, index)`` names a task in messages (default
                ``"task INDEX"``; a campaign names its episode and seed).

        Raises:
            WorkerLostError: A task's worker died more than ``max_retries`` times.
            Exception: Whatever a task raised.
        """
        tasks = list(tasks)
        describe = describe or _task_number
        if self.backend == "ray":
            yield from self._ray(fn, tasks, describe)
        elif self.backend == "inline" or len(tasks) <= 1:
            for index, task in enumerate(tasks):
                yield index, fn(task)
        else:
            yield from self._processes(fn, tasks, describe)

    # --- local processes ------------------------------------------------------------
    def _processes(self, fn, tasks, describe) -> Iterator[tuple[int, Any]]:
        for name in _SINGLE_THREAD:
            os.environ.setdefault(name, "1")
        # At most one task per worker in flight: when a worker dies, the pool breaks and
        # every task in flight fails with it, so the ones to run again are exactly those.
        # Which of them killed it is unknown: they are run again one at a time ("alone"),
        # and only a task that breaks the pool while alone is charged an attempt (charging
        # all of them made a slow innocent task beside a crashing one run out first).
        queue = list(reversed(range(len(tasks))))
        alone: list[int] = []
        attempts = [0] * len(tasks)
        workers = min(self.workers, len(tasks))
        context = multiprocessing.get_context("spawn")
        while queue or alone:
            executor = ProcessPoolExecutor(
                workers, mp_context=context, initializer=_die_with_parent, initargs=(os.getpid(),)
            )
            running: dict[Future, int] = {}
            finished_cleanly, solo = False, False  # solo: the task in flight runs alone
            try:
                while queue or alone or running:
                    while (queue or alone) and not solo and len(running) < workers:
                        solo = bool(alone)
                        index = alone.pop() if alone else queue.pop()
                        running[executor.submit(_indexed, (fn, index, tasks[index]))] = index
                    finished, _ = wait(running, return_when=FIRST_COMPLETED)
                    for future in finished:
                        result = future.result()  # a dead worker raises here, still running
                        del running[future]
                        solo = False
                        yield result
                finished_cleanly = True
            except BrokenProcessPool:
                lost = sorted(running.values())
                if len(lost) == 1:
                    self._retry(lost[0], attempts, describe(tasks[lost[0]], lost[0]))
                else:
                    self.retried.extend(lost)
                    logger.warning(
                        "tasks %s: a worker died with them in flight; each runs again alone",
                        lost,
                    )
                alone.extend(reversed(lost))
                finished_cleanly = True  # the pool is broken: its workers are gone
            finally:
                if not finished_cleanly:  # interrupted or failed: do not wait for the tasks
                    _stop_workers(executor)
                executor.shutdown(wait=True, cancel_futures=True)

    def _retry(self, index: int, attempts: list[int], what: str) -> None:
        attempts[index] += 1
        if attempts[index] > self.max_retries:
            raise WorkerLostError(
                f"{what}: its worker died {attempts[index]} times; "
                f"raise max_retries (now {self.max_retries}) or look for what kills it "
                "(memory, a crash in native code)"
            )
        self.retried.append(index)
        logger.warning("%s: its worker died; submitted again (%d)", what, attempts[index])

    # --- Ray ------------------------------------------------------------------------
    def _ray(self, fn, tasks, describe) -> Iterator[tuple[int, Any]]:
        import ray
        from ray import exceptions as rex

        lost_worker = (
            rex.WorkerCrashedError, rex.NodeDiedError, rex.ObjectLostError,
            rex.OutOfMemoryError, rex.LocalRayletDiedError,
        )  # fmt: skip
        if not ray.is_initialized():
            self._init_ray(ray)
            self._started_ray = True
        # max_retries=0: a lost task is resubmitted here, so it is counted.
        remote = ray.remote(max_retries=0)(_indexed)
        window = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
        queue = list(reversed(range(len(tasks))))
        attempts = [0] * len(tasks)
        running: dict[Any, int] = {}
        try:
            while queue or running:
                while queue and len(running) < window:
                    index = queue.pop()
                    running[remote.remote((fn, index, tasks[index]))] = index
                (ref,), _ = ray.wait(list(running), num_returns=1)
                index = running.pop(ref)
                try:
                    result = ray.get(ref)
                except lost_worker:
                    self._retry(index, attempts, describe(tasks[index], index))
                    queue.append(index)
                    continue
                except rex.RayTaskError as e:
                    raise e.as_instanceof_cause() from None
                yield result
        finally:  # stopped early (an error, Ctrl-C): nothing keeps running for it
            for ref in running:
                ray.cancel(ref, force=True)

    def _init_ray(self, ray) -> None:
        if self.ray_address == RAY_LOCAL:
            # The workers inherit this environment: the same imports, one thread each.
            saved = dict(os.environ)
            paths = [p for p in sys.path if p and os.path.isdir(p)]
            os.environ["PYTHONPATH"] = os.pathsep.join(paths)
            for name in _SINGLE_THREAD:
                os.environ.setdefault(name, "1")
            try:
                with _keeping_sigterm_handler():
                    ray.init(
                        num_cpus=self.workers, include_dashboard=False, log_to_driver=False,
                        configure_logging=False,
                    )  # fmt: skip
            finally:  # Ray's processes have the environment now; this one gets its own back
                os.environ.clear()
                os.environ.update(saved)
        else:
            try:
                with _keeping_sigterm_handler():
                    ray.init(address=self.ray_address, log_to_driver=False, configure_logging=False)
            except ConnectionError as e:
                raise InvalidInputError(
                    f"no Ray cluster at {self.ray_address!r} ({e}); start one with "
                    "`ray start --head` or use --ray without an address"
                ) from e


@contextlib.contextmanager
def _keeping_sigterm_handler() -> Iterator[None]:
    """Put back a Python SIGTERM handler (``vfix``'s clean stop) that ``ray.init`` replaced
    with its own, which dumped a C++ stack and aborted (exit 134) instead.
    """
    previous = signal.getsignal(signal.SIGTERM)
    try:
        yield
    finally:
        if callable(previous) and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, previous)
