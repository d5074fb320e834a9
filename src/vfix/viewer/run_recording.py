"""A run directory written by ``vfix run``, read back for the replay.

``timeseries.csv`` gives the per-cycle quantities and the measured joint angles
(``q1_rad`` ...), ``scenario.toml`` (or ``scenario_path.txt``) the scene, and
``fixtures.json`` the fixtures exactly as the episode built them (no marking is re-run).
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vfix.errors import VfixError, ViewerError
from vfix.fixtures import Fixture, load_fixtures
from vfix.sim.episode_scene import scene_config
from vfix.sim.outputs import FIXTURES_FILE, SCENARIO_FILE
from vfix.sim.scene import Scene


@dataclass(frozen=True)
class RunRecording:
    """One recorded episode.

    Attributes:
        run_dir: Where it was read from.
        scenario: The scenario run; ``fixtures`` the episode's fixtures.
        columns: Numeric columns of ``timeseries.csv`` by name (N,) each (units in the
            names: ``_m``, ``_n``, ``_s``).
        status: (N,) the controller's status per cycle.
        q: (N, nq) measured joint angles [rad].
        metrics: ``metrics.json`` (empty if absent).
    """

    run_dir: Path
    scenario: Any
    fixtures: tuple[Fixture, ...]
    columns: dict[str, np.ndarray]
    status: tuple[str, ...]
    q: np.ndarray
    metrics: dict

    @property
    def t(self) -> np.ndarray:
        """(N,) task time [s]."""
        return self.columns["t_s"]

    def index_at(self, t_s: float) -> int:
        """The last cycle at or before ``t_s`` [s] (clamped to the run)."""
        return int(np.clip(np.searchsorted(self.t, t_s, side="right") - 1, 0, len(self.t) - 1))

    def scene(self) -> Scene:
        """The run's MuJoCo scene with every fixture shown, arm at the first sample."""
        scene = Scene(self.scenario.robot, scene_config(self.scenario, self.fixtures))
        for f in self.fixtures:
            scene.show_fixture(f.name)
        scene.set_q(self.q[0])
        return scene


def _scenario(run_dir: Path) -> Any:
    from vfix.scenarios import load_scenario

    if (run_dir / SCENARIO_FILE).is_file():
        return load_scenario(run_dir / SCENARIO_FILE)
    pointer = run_dir / "scenario_path.txt"
    if pointer.is_file():
        return load_scenario(pointer.read_text().strip())
    raise ViewerError(
        f"{run_dir}: no {SCENARIO_FILE} (nor scenario_path.txt); it was written before the "
        "replay existed: run `vfix run SCENARIO --out DIR` again"
    )


def load_run(run_dir: str | Path) -> RunRecording:
    """Read the run directory ``run_dir``.

    Raises:
        ViewerError: Not a run directory, or one without joint angles or the replay's
            files (written by an older ``vfix run``: run it again), or unreadable.
    """
    run_dir = Path(run_dir)
    series = run_dir / "timeseries.csv"
    if not series.is_file():
        raise ViewerError(f"{run_dir}: no timeseries.csv; is it a directory `vfix run` wrote?")
    try:
        with series.open(newline="") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError) as e:
        raise ViewerError(f"{series}: cannot read it: {e}") from e
    if len(rows) < 2:
        raise ViewerError(f"{series}: no samples")
    header, body = rows[0], rows[1:]
    q_cols = [i for i, name in enumerate(header) if name.startswith("q") and name.endswith("_rad")]
    if not q_cols:
        raise ViewerError(f"{series}: no joint angles (q1_rad ...); run `vfix run` again")
    try:
        status_col = header.index("status")
        table = np.array([[r[i] for i in range(len(header)) if i != status_col] for r in body])
        numeric = table.astype(float)
    except (ValueError, IndexError) as e:
        raise ViewerError(f"{series}: malformed ({e})") from e
    names = [n for i, n in enumerate(header) if i != status_col]
    columns = {n: numeric[:, i] for i, n in enumerate(names)}
    q = np.column_stack([columns.pop(header[i]) for i in q_cols])
    try:
        scenario = _scenario(run_dir)
        fixtures = tuple(load_fixtures(run_dir / FIXTURES_FILE))
    except VfixError as e:
        raise ViewerError(f"{run_dir}: cannot replay it: {e}") from e
    metrics_path = run_dir / "metrics.json"
    metrics = json.loads(metrics_path.read_text()) if metrics_path.is_file() else {}
    return RunRecording(
        run_dir, scenario, fixtures, columns, tuple(r[status_col] for r in body), q, metrics
    )
