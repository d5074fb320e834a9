"""A run directory written by ``vfix run``, read back for the replay.

``timeseries.csv`` gives the per-cycle quantities and the measured joint angles
(``q1_rad`` ...), ``scenario.toml`` (or ``scenario_path.txt``) the scene, and
``fixtures.json`` the fixtures exactly as the episode built them (no marking is re-run).

:func:`load_run` checks, once, everything the replay page later reads (columns, values,
statuses, the joint count against the robot, ``metrics.json``), so that a damaged
directory is refused with a :class:`~vfix.errors.ViewerError` naming the file, the row
and the column, instead of failing inside the page or drawing NaN poses.
"""

from __future__ import annotations

import csv
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vfix.errors import VfixError, ViewerError
from vfix.fixtures import Fixture, load_fixtures
from vfix.sim.episode_scene import scene_config
from vfix.sim.outputs import FIXTURES_FILE, SCENARIO_FILE, joint_columns
from vfix.sim.results import STATUS_NAMES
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
        scene = _fixture_scene(self.scenario, self.fixtures)
        scene.set_q(self.q[0])
        return scene


#: Columns the replay reads that must hold a finite number on every row: the slider's
#: time, the tip and the master force it draws, the RCM error it prints.
_FINITE_COLUMNS = (
    "t_s", "tip_x_m", "tip_y_m", "tip_z_m", "force_x_n", "force_y_n", "force_z_n",
    "rcm_error_m",
)  # fmt: skip
#: Columns the replay reads that may be inf or NaN in a valid run (no active fixture, a
#: controller without a distance): the panel shows "none" and the charts a gap.
_NUMBER_COLUMNS = ("fixture_distance_m", "controller_distance_m", "clearance_m")
_JOINT_COLUMN = re.compile(r"q([0-9]+)_rad")
#: Characters of a bad cell quoted in a message (a damaged file may hold a huge field).
_QUOTE_CHARS = 40


def _damaged(path: Path, what: str) -> ViewerError:
    return ViewerError(
        f"{path}: {what}; the run directory is damaged: rerun "
        f"`vfix run SCENARIO --controller NAME --out {path.parent}`"
    )


def _quote(text: str) -> str:
    text = str(text)  # not numpy's repr (np.str_('...'))
    return repr(text if len(text) <= _QUOTE_CHARS else text[:_QUOTE_CHARS] + "...")


def _read_rows(series: Path) -> tuple[list[str], list[list[str]]]:
    try:
        with series.open(newline="") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as e:  # csv.Error: NUL, huge field
        raise ViewerError(f"{series}: cannot read it: {e}") from e
    if len(rows) < 2:
        raise ViewerError(f"{series}: no samples")
    header, body = rows[0], rows[1:]
    for k, row in enumerate(body):
        if len(row) != len(header):  # a cut or spliced line: its fields are shifted
            raise _damaged(series, f"row {k + 2}: {len(row)} fields, the header has {len(header)}")
    return header, body


def _joint_names(series: Path, header: list[str]) -> list[str]:
    """The joint-angle columns ``q1_rad`` ... in joint order; the header has no duplicate
    and every column the replay reads.
    """
    for name in header:
        if header.count(name) > 1:
            at = [i + 1 for i, n in enumerate(header) if n == name]
            raise _damaged(series, f"column {name!r} appears {len(at)} times in the header {at}")
    missing = [n for n in (*_FINITE_COLUMNS, *_NUMBER_COLUMNS, "status") if n not in header]
    if missing:
        raise _damaged(series, f"no column {', '.join(missing)} (the replay reads it)")
    joints = sorted((int(m[1]), n) for n in header if (m := _JOINT_COLUMN.fullmatch(n)))
    if not joints:
        raise ViewerError(f"{series}: no joint angles (q1_rad ...); run `vfix run` again")
    names = [n for _, n in joints]
    if tuple(names) != joint_columns(len(names)):
        raise _damaged(series, f"joint columns {names}: expected q1_rad ... q{len(names)}_rad")
    return names


def _numbers(series: Path, header: list[str], body: list[list[str]]) -> dict[str, np.ndarray]:
    """Every column but ``status`` as floats (inf and NaN as written)."""
    cells = np.array(body, dtype=str)
    columns = {}
    for i, name in enumerate(header):
        if name == "status":
            continue
        try:
            columns[name] = cells[:, i].astype(float)
        except ValueError:  # find the cell, for the message
            for k, text in enumerate(cells[:, i]):
                try:
                    float(text)
                except ValueError:
                    raise _damaged(
                        series, f"row {k + 2}, column {name}: not a number ({_quote(text)})"
                    ) from None
            raise
    return columns


def _check_values(series: Path, columns: dict[str, np.ndarray], status: tuple[str, ...]) -> None:
    """Finite numbers where the page needs them, increasing times, known statuses."""
    for name in (*_FINITE_COLUMNS, *(n for n in columns if _JOINT_COLUMN.fullmatch(n))):
        bad = np.flatnonzero(~np.isfinite(columns[name]))
        if bad.size:
            more = f"; {bad.size} rows like it" if bad.size > 1 else ""
            raise _damaged(
                series,
                f"row {bad[0] + 2}, column {name}: not a finite number "
                f"({float(columns[name][bad[0]])!r}){more}",
            )
    t = columns["t_s"]
    back = np.flatnonzero(np.diff(t) <= 0.0)
    if back.size:  # the slider's range and step, and index_at's search, need increasing t
        k = back[0] + 1
        raise _damaged(
            series,
            f"row {k + 2}, column t_s: {t[k]:.9g} s after {t[k - 1]:.9g} s on row {k + 1}; "
            "the times must increase from row to row",
        )
    known = frozenset(STATUS_NAMES)  # the page prints the status: only the writer's words
    k = next((k for k, s in enumerate(status) if s not in known), None)
    if k is not None:
        raise _damaged(
            series,
            f"row {k + 2}, column status: {_quote(status[k])} is not a controller status "
            f"(one of {', '.join(STATUS_NAMES)})",
        )


def _scenario(run_dir: Path) -> tuple[Any, Path]:
    """The run's scenario and the file it was read from."""
    from vfix.scenarios import load_scenario

    if (run_dir / SCENARIO_FILE).is_file():
        return load_scenario(run_dir / SCENARIO_FILE), run_dir / SCENARIO_FILE
    pointer = run_dir / "scenario_path.txt"
    if pointer.is_file():
        try:
            source = pointer.read_text().strip()
        except (OSError, UnicodeDecodeError) as e:
            raise _damaged(pointer, f"cannot read it: {e}") from e
        return load_scenario(source), pointer
    raise ViewerError(
        f"{run_dir}: no {SCENARIO_FILE} (nor scenario_path.txt); it was written before the "
        "replay existed: run `vfix run SCENARIO --out DIR` again"
    )


def _fixture_scene(scenario: Any, fixtures: tuple[Fixture, ...]) -> Scene:
    """The scenario's MuJoCo scene with every fixture shown (:meth:`RunRecording.scene`;
    :func:`load_run` builds one too, so that a scenario and fixtures that make no scene,
    or a robot of another joint count, fail there).
    """
    scene = Scene(scenario.robot, scene_config(scenario, fixtures))
    for f in fixtures:
        scene.show_fixture(f.name)
    return scene


def _metrics(run_dir: Path, scenario: Any, scenario_file: Path) -> dict:
    """``metrics.json`` (empty if absent): an object whose scenario, if named, is the run's."""
    from vfix.control import CONTROLLER_NAMES

    path = run_dir / "metrics.json"
    if not path.is_file():
        return {}
    try:
        metrics = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as e:
        raise _damaged(path, f"not readable JSON ({e})") from e
    if not isinstance(metrics, dict):
        raise _damaged(path, f"a JSON {type(metrics).__name__}, expected an object")
    name = metrics.get("scenario", scenario.name)
    if name != scenario.name:
        raise _damaged(
            path,
            f"names scenario {_quote(str(name))}, but {scenario_file.name} is "
            f"{scenario.name!r}: the files are from different runs",
        )
    controller = metrics.get("controller", CONTROLLER_NAMES[0])
    if controller not in CONTROLLER_NAMES:  # the page's title shows it
        raise _damaged(
            path,
            f"controller {_quote(str(controller))} is not one of {', '.join(CONTROLLER_NAMES)}",
        )
    return metrics


def load_run(run_dir: str | Path) -> RunRecording:
    """Read the run directory ``run_dir`` and check everything the replay reads.

    Rows in messages count the header as row 1 (a spreadsheet's numbering).

    Raises:
        ViewerError: Not a run directory, or one without joint angles or the replay's
            files (written by an older ``vfix run``: run it again), or unreadable, or
            damaged: a missing or duplicated column, a ragged row, a non-numeric cell,
            a non-finite time, tip, force, RCM error or joint angle, times that do not
            increase, an unknown status, joint columns that are not the robot's, a
            ``metrics.json`` that is not a JSON object or names another scenario or an
            unknown controller. The message names the file, row and column.
    """
    run_dir = Path(run_dir)
    series = run_dir / "timeseries.csv"
    if not series.is_file():
        raise ViewerError(f"{run_dir}: no timeseries.csv; is it a directory `vfix run` wrote?")
    header, body = _read_rows(series)
    joints = _joint_names(series, header)
    columns = _numbers(series, header, body)
    status_col = header.index("status")
    status = tuple(r[status_col] for r in body)
    _check_values(series, columns, status)
    q = np.column_stack([columns.pop(n) for n in joints])
    try:
        scenario, scenario_file = _scenario(run_dir)
        fixtures = tuple(load_fixtures(run_dir / FIXTURES_FILE))
        nq = _fixture_scene(scenario, fixtures).nq
    except VfixError as e:
        raise ViewerError(f"{run_dir}: cannot replay it: {e}") from e
    if q.shape[1] != nq:
        raise _damaged(
            series,
            f"{q.shape[1]} joint columns (q1_rad ... q{q.shape[1]}_rad), but the robot "
            f"{scenario.robot.name!r} of {scenario_file.name} has {nq} joints",
        )
    metrics = _metrics(run_dir, scenario, scenario_file)
    return RunRecording(run_dir, scenario, fixtures, columns, status, q, metrics)
