"""What ``vfix run`` writes for one episode: metrics, time series, plots, renders.

A run's files are written as one set (:func:`output_set`): first into a hidden staging
folder inside the output folder, then moved into place together once every one of them
was written. A full disk, an error or Ctrl-C on the way leaves the previous run's files
as they were; a run that finishes replaces them all, so a folder never mixes two runs.
"""

from __future__ import annotations

import csv
import os
import pickle
import shutil
import signal
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from vfix._log import logger
from vfix.errors import SimulationError
from vfix.sim.episode import run_episode
from vfix.sim.metrics import write_metrics
from vfix.sim.plots import plot_episode
from vfix.sim.render import save_png
from vfix.sim.results import STATUS_NAMES, EpisodeResult

_LOG_COLUMNS = (
    "t_s", "tip_x_m", "tip_y_m", "tip_z_m", "ref_x_m", "ref_y_m", "ref_z_m",
    "v_des_x_mps", "v_des_y_mps", "v_des_z_mps", "force_x_n", "force_y_n", "force_z_n",
    "fixture_distance_m", "controller_distance_m", "clearance_m", "rcm_error_m",
    "status", "step_time_us",
)  # fmt: skip
#: Files of a run directory that ``vfix view RUN_DIR`` replays from (with the time series);
#: a run writes one of ``scenario.toml`` / ``scenario_path.txt``, never both.
SCENARIO_FILE, FIXTURES_FILE = "scenario.toml", "fixtures.json"
SCENARIO_POINTER = "scenario_path.txt"
REPLAY_FILES = (FIXTURES_FILE, SCENARIO_FILE, SCENARIO_POINTER)
#: Every file :func:`write_episode` may write. A run removes those it did not write this
#: time (the other scenario file, renders of an earlier run that had OpenGL) and leaves
#: any other file in the folder alone.
RUN_FILES = (
    "metrics.json", "timeseries.csv", *REPLAY_FILES, "trajectory.png", "distance.png",
    "force.png", "scene_overview.png", "scene_site.png",
)  # fmt: skip
_STAGING_PREFIX = ".vfix-staging-"


@contextmanager
def output_set(out_dir: str | Path, names: Iterable[str]) -> Iterator[Path]:
    """Write a set of output files into ``out_dir`` all at once, or not at all.

    Yields a staging folder (hidden, inside ``out_dir``: the same file system, so each
    move is a rename) to write the files into, with the names (sub-folders allowed) they
    are to have in ``out_dir``. When the block ends without an exception, every staged
    file is flushed to disk and moved into place with ``os.replace``, and each of
    ``names`` that was not staged is removed from ``out_dir``: ``names`` are the files
    this kind of output may consist of, so a leftover of an earlier set cannot pass for
    part of this one. Other files are never touched. When the block raises (a full disk,
    Ctrl-C), the staging folder is deleted and ``out_dir`` keeps what it had. A Ctrl-C
    during the moves is held until they are done. Only a process killed outright can
    leave a ``.vfix-staging-*`` folder behind, and never a mixed set.

    Raises:
        OSError: ``out_dir`` cannot be created or written, or a staged name is a folder
            in ``out_dir`` (checked before anything moves).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=_STAGING_PREFIX, dir=out))
    try:
        yield stage
        _commit(stage, out, names)
    except OSError as e:
        if e.filename is not None or e.errno is None:
            raise
        # A failed write() names no file (a full disk): say which folder it was.
        raise OSError(e.errno, e.strerror, str(out)) from e
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _commit(stage: Path, out: Path, names: Iterable[str]) -> None:
    """Move every file staged in ``stage`` to ``out``, then remove the ``names`` not staged."""
    staged = sorted(p.relative_to(stage) for p in stage.rglob("*") if not p.is_dir())
    for rel in staged:
        if (out / rel).is_dir() and not (out / rel).is_symlink():  # os.replace would fail
            raise IsADirectoryError(21, "a folder is in the way of an output file", str(out / rel))
        with (stage / rel).open("rb") as f:
            os.fsync(f.fileno())  # on a power cut, a rename must not overtake the data
    with _sigint_held():
        for rel in staged:
            (out / rel).parent.mkdir(parents=True, exist_ok=True)
            os.replace(stage / rel, out / rel)
        for name in {Path(n) for n in names} - set(staged):
            if (out / name).is_file() or (out / name).is_symlink():
                (out / name).unlink()
    logger.info("wrote %d files to %s", len(staged), out)


@contextmanager
def _sigint_held() -> Iterator[None]:
    """Hold a Ctrl-C that comes during the block, then raise it: between two renames it
    would leave exactly the mix of two runs that :func:`output_set` exists to prevent.
    """
    caught: list[tuple] = []
    try:
        previous = signal.signal(signal.SIGINT, lambda *sig: caught.append(sig))
    except ValueError:  # not the main thread, where no KeyboardInterrupt arrives anyway
        yield
        return
    try:
        yield
    finally:  # None: a handler not set from Python; the default is the closest to it
        signal.signal(signal.SIGINT, signal.SIG_DFL if previous is None else previous)
    if caught and callable(previous):
        previous(*caught[0])  # Python's default handler raises KeyboardInterrupt


def joint_columns(nq: int) -> tuple[str, ...]:
    """The time series' joint-angle columns ``q1_rad`` ... (after :data:`_LOG_COLUMNS`)."""
    return tuple(f"q{i + 1}_rad" for i in range(nq))


def write_timeseries(result: EpisodeResult, path: str | Path) -> Path:
    """Write the task phase's time series as CSV (one row per control cycle): the
    columns of :data:`_LOG_COLUMNS`, then the measured joint angles (:func:`joint_columns`).
    The file is written in place: :func:`write_episode` stages it (:func:`output_set`).
    """
    log = result.log
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    numeric = np.column_stack(
        [log.t, log.tip, log.tip_reference, log.v_des, log.force, log.fixture_distance,
         log.controller_distance, log.clearance, log.rcm_error]
    )  # fmt: skip
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(_LOG_COLUMNS + joint_columns(log.q.shape[1]))
        for row, status, us, q in zip(numeric, log.status, log.step_time_us, log.q, strict=True):
            writer.writerow(
                [*(f"{x:.9g}" for x in row), STATUS_NAMES[status], f"{us:.2f}"]
                + [f"{x:.17g}" for x in q]
            )
    return path


def write_replay_files(result: EpisodeResult, out_dir: str | Path) -> None:
    """The scenario and the episode's fixtures, for the replay (``vfix view RUN_DIR``): the
    scenario as TOML when its robot is the shipped one, else its source path in
    ``scenario_path.txt``; the other of the two is removed (the replay reads
    ``scenario.toml`` first: a stale one replayed another arm's scene). Written as one set
    (:func:`output_set`).
    """
    with output_set(out_dir, REPLAY_FILES) as stage:
        _stage_replay_files(result, stage, Path(out_dir))


def _stage_replay_files(result: EpisodeResult, stage: Path, out: Path) -> None:
    """:func:`write_replay_files` into the staging folder ``stage`` of ``out``."""
    from vfix.fixtures import save_fixtures
    from vfix.robot import panda_lap_description
    from vfix.scenarios.writer import write_scenario

    save_fixtures(stage / FIXTURES_FILE, result.fixtures)
    s = result.scenario
    # Descriptions hold arrays (no ==): equal pickles mean equal fields.
    if pickle.dumps(s.robot) == pickle.dumps(panda_lap_description()):
        write_scenario(s, stage / SCENARIO_FILE)
    elif s.source_path is not None:
        source = Path(s.source_path).resolve()
        if source == (out / SCENARIO_FILE).resolve():
            # Run from this folder's own scenario.toml (``vfix run DIR/scenario.toml --out
            # DIR``): keep that file, the pointer would name a file the set removes.
            shutil.copyfile(source, stage / SCENARIO_FILE)
        else:
            (stage / SCENARIO_POINTER).write_text(str(source))


def write_episode(result: EpisodeResult, out_dir: str | Path, *, render: bool = True) -> dict:
    """Write metrics.json, timeseries.csv, the replay's files, the plots and (if possible)
    scene renders, as one set (:func:`output_set` with :data:`RUN_FILES`): all of them
    replace the folder's previous run, or, on an error or Ctrl-C, none.
    """
    out = Path(out_dir)
    with output_set(out, RUN_FILES) as stage:
        metrics = write_metrics(result, stage / "metrics.json")
        write_timeseries(result, stage / "timeseries.csv")
        _stage_replay_files(result, stage, out)
        plot_episode(result, stage)
        if render:
            try:
                for camera in ("overview", "site"):
                    save_png(result.scene, stage / f"scene_{camera}.png", camera=camera)
            except SimulationError as e:  # no GL here: say so, keep the rest
                logger.warning("no render: %s", e)
    return metrics


def run_and_write(
    scenario: str | Path, controller: str, out_dir: str | Path, *, seed: int | None = None
) -> dict:
    """``vfix run``: one episode with a progress bar, every output in ``out_dir``."""
    result = run_episode(scenario, controller, seed=seed, progress=True)
    return write_episode(result, out_dir)
