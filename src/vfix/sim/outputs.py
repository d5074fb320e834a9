"""What ``vfix run`` writes for one episode: metrics, time series, plots, renders."""

from __future__ import annotations

import csv
import pickle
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
#: Files of a run directory that ``vfix view RUN_DIR`` replays from (with the time series).
SCENARIO_FILE, FIXTURES_FILE = "scenario.toml", "fixtures.json"


def joint_columns(nq: int) -> tuple[str, ...]:
    """The time series' joint-angle columns ``q1_rad`` ... (after :data:`_LOG_COLUMNS`)."""
    return tuple(f"q{i + 1}_rad" for i in range(nq))


def write_timeseries(result: EpisodeResult, path: str | Path) -> Path:
    """Write the task phase's time series as CSV (one row per control cycle): the
    columns of :data:`_LOG_COLUMNS`, then the measured joint angles (:func:`joint_columns`).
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
    ``scenario_path.txt``.
    """
    from vfix.fixtures import save_fixtures
    from vfix.robot import panda_lap_description
    from vfix.scenarios.writer import write_scenario

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    save_fixtures(out / FIXTURES_FILE, result.fixtures)
    s = result.scenario
    # Descriptions hold arrays (no ==): equal pickles mean equal fields.
    if pickle.dumps(s.robot) == pickle.dumps(panda_lap_description()):
        write_scenario(s, out / SCENARIO_FILE)
    elif s.source_path is not None:
        (out / "scenario_path.txt").write_text(str(Path(s.source_path).resolve()))


def write_episode(result: EpisodeResult, out_dir: str | Path, *, render: bool = True) -> dict:
    """Write metrics.json, timeseries.csv, the replay's files, the plots and (if possible)
    scene renders.
    """
    out = Path(out_dir)
    metrics = write_metrics(result, out / "metrics.json")
    write_timeseries(result, out / "timeseries.csv")
    write_replay_files(result, out)
    plot_episode(result, out)
    if render:
        try:
            for camera in ("overview", "site"):
                save_png(result.scene, out / f"scene_{camera}.png", camera=camera)
        except SimulationError as e:  # no GL here: say so, keep the rest
            logger.warning("no render: %s", e)
    return metrics


def run_and_write(
    scenario: str | Path, controller: str, out_dir: str | Path, *, seed: int | None = None
) -> dict:
    """``vfix run``: one episode with a progress bar, every output in ``out_dir``."""
    result = run_episode(scenario, controller, seed=seed, progress=True)
    return write_episode(result, out_dir)
