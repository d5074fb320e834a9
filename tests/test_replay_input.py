"""``load_run`` / ``vfix view RUN_DIR`` on damaged run directories: a ViewerError naming the
file, the row and the column, never a traceback or a page drawn from NaN.

One valid run directory is written per module (a shipped scenario cut to 50 cycles); each
case copies it and damages one thing. No browser: the checks all happen before a page.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from vfix.errors import ViewerError
from vfix.viewer import load_run

ROOT = Path(__file__).parents[1]
SCENARIO = ROOT / "scenarios" / "fixture_in_path.toml"
#: The data row a single bad cell is put on (the header is row 1, so it is reported as 17).
BAD_ROW = 15


@pytest.fixture(scope="module")
def good_run(tmp_path_factory) -> Path:
    from vfix.scenarios import load_scenario
    from vfix.sim import run_episode
    from vfix.sim.outputs import write_episode

    out = tmp_path_factory.mktemp("good_run")
    short = dataclasses.replace(load_scenario(SCENARIO), duration_s=0.05)  # 50 cycles
    write_episode(run_episode(short, "qp"), out, render=False)
    return out


def _rows(d: Path) -> list[list[str]]:
    with (d / "timeseries.csv").open(newline="") as f:
        return list(csv.reader(f))


def _write_rows(d: Path, rows: list[list[str]]) -> None:
    with (d / "timeseries.csv").open("w", newline="") as f:
        csv.writer(f).writerows(rows)


def _drop(*names: str) -> Callable[[Path], None]:
    def damage(d: Path) -> None:
        rows = _rows(d)
        keep = [i for i, n in enumerate(rows[0]) if n not in names]
        _write_rows(d, [[r[i] for i in keep] for r in rows])

    return damage


def _set(name: str, value: Callable[[int], str], rows_: slice = slice(None)) -> Callable:
    def damage(d: Path) -> None:
        rows = _rows(d)
        i = rows[0].index(name)
        body = rows[1:]
        for k in range(len(body))[rows_]:
            body[k][i] = value(k)
        _write_rows(d, [rows[0], *body])

    return damage


def _rename(old: str, new: str) -> Callable[[Path], None]:
    def damage(d: Path) -> None:
        rows = _rows(d)
        rows[0][rows[0].index(old)] = new
        _write_rows(d, rows)

    return damage


def _eighth_joint(d: Path) -> None:
    rows = _rows(d)
    _write_rows(d, [rows[0] + ["q8_rad"], *(r + [r[-1]] for r in rows[1:])])


def _ragged(d: Path) -> None:
    rows = _rows(d)
    rows[1 + BAD_ROW] += ["extra", "fields"]
    _write_rows(d, rows)


def _file(name: str, data: bytes | Callable[[bytes], bytes]) -> Callable[[Path], None]:
    def damage(d: Path) -> None:
        path = d / name
        path.write_bytes(data(path.read_bytes()) if callable(data) else data)

    return damage


def _metrics_key(key: str, value: object) -> Callable[[Path], None]:
    def damage(d: Path) -> None:
        metrics = json.loads((d / "metrics.json").read_text())
        metrics[key] = value
        (d / "metrics.json").write_text(json.dumps(metrics))

    return damage


def _binary_pointer(d: Path) -> None:
    (d / "scenario.toml").unlink()
    (d / "scenario_path.txt").write_bytes(b"\xb5\x00\xff" * 20)


ROW = rf"row {BAD_ROW + 2}"
RERUN = r"the run directory is damaged: rerun `vfix run SCENARIO --controller NAME --out "
#: (id, damage, what the message must say).
CASES = [
    ("metrics_truncated", _file("metrics.json", lambda b: b[:100]),
     r"metrics\.json: not readable JSON"),
    ("metrics_empty", _file("metrics.json", b""), r"metrics\.json: not readable JSON"),
    ("metrics_binary", _file("metrics.json", b"\xb5\x00\xff" * 50),
     r"metrics\.json: not readable JSON"),
    ("metrics_list", _file("metrics.json", b"[1, 2, 3]"),
     r"metrics\.json: a JSON list, expected an object"),
    ("metrics_other_scenario", _metrics_key("scenario", "detour"),
     r"metrics\.json: names scenario 'detour', but scenario\.toml is 'fixture_in_path'"),
    ("metrics_unknown_controller", _metrics_key("controller", "<b>x</b>"),
     r"metrics\.json: controller '<b>x</b>' is not one of"),
    ("no_t_s", _drop("t_s"), r"timeseries\.csv: no column t_s \(the replay reads it\)"),
    ("no_tip_x_m", _drop("tip_x_m"), r"timeseries\.csv: no column tip_x_m"),
    ("no_force_z_n", _drop("force_z_n"), r"timeseries\.csv: no column force_z_n"),
    ("no_fixture_distance_m", _drop("fixture_distance_m"), r"no column fixture_distance_m"),
    ("no_status", _drop("status"), r"timeseries\.csv: no column status"),
    ("duplicate_header", _rename("ref_x_m", "tip_x_m"),
     r"timeseries\.csv: column 'tip_x_m' appears 2 times in the header \[2, 5\]"),
    ("three_joints", _drop("q4_rad", "q5_rad", "q6_rad", "q7_rad"),
     r"timeseries\.csv: 3 joint columns \(q1_rad \.\.\. q3_rad\), but the robot 'panda_lap' "
     r"of scenario\.toml has 7 joints"),
    ("eight_joints", _eighth_joint, r"timeseries\.csv: 8 joint columns .* has 7 joints"),
    ("joint_gap", _drop("q3_rad"), r"joint columns \['q1_rad', 'q2_rad', 'q4_rad'"),
    ("t_all_nan", _set("t_s", lambda k: "nan"),
     r"row 2, column t_s: not a finite number \(nan\); 50 rows"),
    ("t_constant", _set("t_s", lambda k: "0"), r"row 3, column t_s: 0 s after 0 s on row 2"),
    ("t_decreasing", _set("t_s", lambda k: str(6.0 - k * 1e-3)),
     r"row 3, column t_s: 5\.999 s after 6 s"),
    ("q_nan", _set("q3_rad", lambda k: "nan", slice(BAD_ROW, BAD_ROW + 1)),
     rf"timeseries\.csv: {ROW}, column q3_rad: not a finite number \(nan\); {RERUN}"),
    ("q_nan_rows", _set("q2_rad", lambda k: "nan", slice(BAD_ROW, BAD_ROW + 10)),
     rf"{ROW}, column q2_rad: not a finite number \(nan\); 10 rows like it"),
    ("tip_inf", _set("tip_y_m", lambda k: "inf", slice(BAD_ROW, BAD_ROW + 1)),
     rf"{ROW}, column tip_y_m: not a finite number \(inf\)"),
    ("force_nan", _set("force_x_n", lambda k: "nan", slice(BAD_ROW, BAD_ROW + 1)),
     rf"{ROW}, column force_x_n: not a finite number"),
    ("rcm_nan", _set("rcm_error_m", lambda k: "nan", slice(BAD_ROW, BAD_ROW + 1)),
     rf"{ROW}, column rcm_error_m: not a finite number"),
    ("not_a_number", _set("clearance_m", lambda k: "1.2.3", slice(BAD_ROW, BAD_ROW + 1)),
     rf"{ROW}, column clearance_m: not a number \('1\.2\.3'\)"),
    ("status_script", _set("status", lambda k: "<script>alert(1)</script>", slice(BAD_ROW, None)),
     rf"{ROW}, column status: '<script>alert\(1\)</script>' is not a controller status "
     r"\(one of ok, constrained,"),
    ("ragged_row", _ragged, rf"timeseries\.csv: {ROW}: 28 fields, the header has 26"),
    ("scenario_pointer_binary", _binary_pointer, r"scenario_path\.txt: cannot read it"),
]  # fmt: skip


def _snapshot(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())}


@pytest.mark.parametrize(("damage", "message"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_damaged_run_directory_is_refused_by_name(good_run, tmp_path, damage, message) -> None:
    run = tmp_path / "run"
    shutil.copytree(good_run, run)
    damage(run)
    before = _snapshot(run)
    with pytest.raises(ViewerError, match=message):
        load_run(run)
    assert _snapshot(run) == before  # nothing written into the run directory


def test_the_valid_run_directory_loads_unchanged(good_run) -> None:
    before = _snapshot(good_run)
    rec = load_run(good_run)
    assert rec.q.shape == (50, 7) and set(rec.status) == {"ok"}
    assert rec.metrics["scenario"] == rec.scenario.name == "fixture_in_path"
    assert "t_s" in rec.columns and "q1_rad" not in rec.columns
    assert _snapshot(good_run) == before


def test_vfix_view_of_a_damaged_run_directory_exits_2_without_traceback(good_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(good_run, run)
    _set("q3_rad", lambda k: "nan", slice(BAD_ROW, BAD_ROW + 1))(run)
    p = subprocess.run(
        [sys.executable, "-m", "vfix.cli", "view", str(run), "--port", "0"],
        capture_output=True, text=True, timeout=120,  # a refused load takes seconds
    )  # fmt: skip
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr
    assert f"vfix view: error: {run / 'timeseries.csv'}: {ROW}, column q3_rad" in p.stderr
