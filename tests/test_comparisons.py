"""The comparison scripts in quick mode: they run, write parseable outputs, and two runs
give the same non-timing numbers (the second run of distance_backends goes through
``vfix compare``)."""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from vfix.cli import load_comparison, main

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _read(path: Path) -> tuple[list[str], list[dict]]:
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        return list(reader.fieldnames or []), list(reader)


def _without(rows: list[dict], columns: tuple[str, ...]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in columns} for r in rows]


def _numbers_parse(rows: list[dict], text_columns: set[str]) -> None:
    for r in rows:
        for key, value in r.items():
            if key in text_columns or value in ("", "True", "False"):
                continue
            assert math.isfinite(float(value)), (key, value)


def _check_outputs(out: Path, result: dict) -> None:
    paths = set(result["paths"].values())
    assert paths == set(out.iterdir()), "every output is returned and nothing else written"
    assert (out / "results.md") in paths and (out / "results.csv") in paths
    pngs = [p for p in paths if p.suffix == ".png"]
    assert pngs
    for p in pngs:
        assert p.read_bytes()[:8] == PNG_SIGNATURE, p
    md = (out / "results.md").read_text(encoding="utf-8")
    assert "## Reading" in md and "|---|" in md


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    module = load_comparison("paper_manipulations")
    runs = []
    for k in range(2):
        out = tmp_path_factory.mktemp(f"paper_manipulations{k}")
        runs.append((out, module.main(out, quick=True)))
    return module, runs


@pytest.fixture(scope="module")
def controllers(tmp_path_factory):
    """The quick experiment on its own 2 processes, then by ``vfix compare`` in this
    process (``--workers 1``): where the episodes run changes no result.
    """
    module = load_comparison("controllers")
    first, second = (tmp_path_factory.mktemp(f"controllers{k}") for k in range(2))
    runs = [(first, module.main(first, quick=True))]
    argv = ["compare", "controllers", "--quick", "--workers", "1", "--out", str(second)]
    assert main(argv) == 0
    return module, [*runs, (second, None)]


@pytest.fixture(scope="module")
def distances(tmp_path_factory):
    module = load_comparison("distance_backends")
    first = tmp_path_factory.mktemp("distance_backends0")
    second = tmp_path_factory.mktemp("distance_backends1")
    result = module.main(first, quick=True)
    assert main(["compare", "distance_backends", "--quick", "--out", str(second)]) == 0
    return module, first, result, second


def test_paper_manipulations_writes_its_tables_and_figures(paper):
    module, [(out, result), _] = paper
    _check_outputs(out, result)
    for name in ("fig12_trajectory", "fig13_force", "fig14_distance"):
        assert (out / f"{name}.png").is_file()
    fields, rows = _read(out / "results.csv")
    assert tuple(fields) == module.CSV_FIELDS
    assert {r["mode"] for r in rows} == set(module.MODES)
    _numbers_parse(rows, {"case", "fixture", "mode"})
    fields, episodes = _read(out / "episodes.csv")
    assert tuple(fields) == module.EPISODE_FIELDS
    assert len(episodes) == len(module.MODES) * len(module.QUICK["seeds"])
    _numbers_parse(episodes, {"case", "fixture", "mode"})


def test_paper_manipulations_replay_reproduces_the_master_force(paper):
    # The guiding/repulsive split is only evidence if the replayed force law gives back
    # exactly the force the controller rendered in the episode.
    _, [(_, result), _] = paper
    for e in result["episodes"]:
        assert e["replay_error_n"] <= 1e-12, e
        if e["mode"] == "apf":
            assert e["guiding_peak_n"] == 0.0
        else:
            assert e["guiding_peak_n"] > 0.1  # the guiding force acts in this scene


def test_paper_manipulations_primary_fixture_is_the_papers_four_key_positions(paper):
    # The paper marks 4 key positions (its Fig. 3); their hull is a thin lid over the
    # organ's top face, far from covering the organ, and results.md must say so.
    module, [(out, result), _] = paper
    assert module.FIXTURES[0] == "key4"
    for e in result["episodes"]:
        assert e["fixture"] == "key4" and e["n_key_positions"] == 4, e
        assert e["fixture_key_points"] == 4, e
        assert e["fixture_thickness_mm"] < 1.0 and e["coverage"] < 0.1, e
    md = (out / "results.md").read_text(encoding="utf-8")
    assert "4 key positions (the paper)" in md and "coverage of the organ" in md


def test_paper_manipulations_key_positions_are_the_corners_touchable_from_the_trocar():
    from vfix.scenarios import load_scenario

    module = load_comparison("paper_manipulations")
    scenario = load_scenario(module.SCENARIO_PATH)
    corners, depth = sys.modules["paper_manipulations_fixtures"].touchable_corners(scenario)
    top = corners[:, 2].max()
    assert np.all((depth == 0.0) == np.isclose(corners[:, 2], top))  # the top face's 4
    assert np.all(depth[~np.isclose(corners[:, 2], top)] > 0.001)  # the shaft crosses the organ
    keys = sys.modules["paper_manipulations_fixtures"].fixture_variant(scenario, "key4")
    assert np.allclose(np.sort(keys.fixtures[0].key_positions_m[:, 2]), top)
    assert module.fixture_variant(scenario, "key8") is scenario


def test_paper_manipulations_instrument_distance_is_the_controllers_and_within_the_arms(paper):
    # Fig. 14 plots the instrument's distance (replayed from the logged joints); it must be
    # the controller's own logged distance and never below the whole arm's (judge).
    _, [(_, result), _] = paper
    for e in result["episodes"]:
        assert e["instrument_distance_check_m"] <= 1e-9, e
        assert e["min_fixture_distance_mm"] <= e["min_instrument_distance_mm"] + 1e-3, e
        assert e["master_force_raw_max_n"] >= e["master_force_max_n"] - 1e-9, e


def test_paper_manipulations_results_name_what_the_paper_does_not_give(paper):
    _, [(out, _), _] = paper
    md = (out / "results.md").read_text(encoding="utf-8")
    for needle in ("repulsive gain lambda", "guiding gain gamma", "merge radius", "| hand |",
                   "guiding force's sign", "saturates at"):  # fmt: skip
        assert needle in md, needle


def test_paper_manipulations_is_deterministic(paper):
    _, [(a, _), (b, _)] = paper
    assert (a / "results.csv").read_bytes() == (b / "results.csv").read_bytes()
    timing = ("step_time_median_us",)
    ea, eb = _read(a / "episodes.csv")[1], _read(b / "episodes.csv")[1]
    assert _without(ea, timing) == _without(eb, timing)


def test_controllers_covers_every_controller_and_parses(controllers):
    module, [(out, result), _] = controllers
    _check_outputs(out, result)
    from vfix.control import CONTROLLER_NAMES

    fields, rows = _read(out / "results.csv")
    assert tuple(fields) == module.CSV_FIELDS
    scenarios = module.QUICK["scenarios"]
    assert len(rows) == len(CONTROLLER_NAMES) * (len(scenarios) + 1)  # + the "all" rows
    assert {r["controller"] for r in rows if r["scenario"] == "all"} == set(CONTROLLER_NAMES)
    _numbers_parse(rows, {"scenario", "controller"})
    fields, episodes = _read(out / "episodes.csv")
    assert tuple(fields) == module.EPISODE_FIELDS
    assert len(episodes) == len(CONTROLLER_NAMES) * len(scenarios) * len(module.QUICK["seeds"])
    for s in scenarios:
        assert (out / f"trajectory_{s}.png").is_file()


def test_controllers_is_deterministic(controllers):
    module, [(a, ra), (b, _)] = controllers
    assert all(not c["differing"] for c in ra["determinism"]), ra["determinism"]
    for name in ("results.csv", "episodes.csv"):
        rows_a, rows_b = _read(a / name)[1], _read(b / name)[1]
        assert _without(rows_a, module.TIMING_FIELDS) == _without(rows_b, module.TIMING_FIELDS)


def test_distance_backends_agree_and_parse(distances):
    module, out, result, _ = distances
    _check_outputs(out, result)
    fields, rows = _read(out / "results.csv")
    assert tuple(fields) == module.CSV_FIELDS
    cases = len(module.QUICK["faces_single"]) + len(module.QUICK["faces_arm"])
    assert len(rows) == cases * len(module.TIMED)
    _numbers_parse(rows, {"case", "kind", "backend"})
    for r in rows:
        if r["max_abs_diff_m"]:
            assert float(r["max_abs_diff_m"]) <= 1e-9, r


def test_distance_backends_through_the_cli_is_deterministic(distances):
    module, first, _, second = distances
    rows_a, rows_b = _read(first / "results.csv")[1], _read(second / "results.csv")[1]
    assert _without(rows_a, module.TIMING_FIELDS) == _without(rows_b, module.TIMING_FIELDS)
    assert (second / "query_time_vs_faces.png").is_file()


@pytest.mark.parametrize("argv", [["no_such_experiment"], ["controllers", "--workers", "0"]])
def test_compare_rejects_unknown_experiments_and_no_workers(argv):
    # --workers was read only with --ray: 0 ran the whole experiment on 2 processes.
    with pytest.raises(SystemExit) as info:
        main(["compare", *argv])
    assert info.value.code == 2


def test_moving_organs_shows_the_static_assumption_overrun(tmp_path):
    module = load_comparison("moving_organs")
    result = module.main(tmp_path, quick=True)
    _check_outputs(tmp_path, result)
    rows = {(r["scenario"], r["variant"]): r for r in result["rows"]}
    for scene in module.SCENES:
        aware = rows[(scene, "qp")]
        assert aware["judge_collisions"] == 0 and aware["max_penetration_mm"] == 0.0
    assert rows[("organ_rises_into_instrument", "qp-static")]["max_penetration_mm"] > 0.5


def test_nonconvex_organs_reach_the_concavity_that_the_hull_blocks(tmp_path):
    module = load_comparison("nonconvex_organs")
    result = module.main(tmp_path, quick=True)
    _check_outputs(tmp_path, result)
    rows = {(r["scenario"], r["variant"]): r for r in result["rows"]}
    for scene in module.SCENES:
        pieces, hull = rows[(scene, "pieces")], rows[(scene, "hull")]
        assert pieces["goals_reached"] == pieces["episodes"] == 1  # the target, with qp
        assert hull["goals_reached"] == 0 and hull["final_tip_error_mm_mean"] > 8.0
        for r in (pieces, hull):
            assert r["judge_collisions"] == 0 and r["max_penetration_mm"] == 0.0
        assert pieces["coverage"] >= 0.995 and pieces["pieces"] >= 3
        assert pieces["over_protection"] < 0.5 * hull["over_protection"]
