"""comparisons/fixture_generation.py in quick mode: it runs and writes sane results."""

from __future__ import annotations

import csv
import importlib.util
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "comparisons" / "fixture_generation.py"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("fixture_generation", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop(spec.name, None)


@pytest.fixture(scope="module")
def quick_run(script, tmp_path_factory):
    out = tmp_path_factory.mktemp("fixture_generation")
    return out, script.main(out, quick=True)


def test_quick_mode_writes_a_csv_with_coverage_in_0_1(script, quick_run):
    out, result = quick_run
    with (out / "results.csv").open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    q = script.QUICK
    expected = len(q["organs"]) * len(q["n_points"]) * len(q["noises_m"]) * len(q["inflations"])
    assert len(rows) == expected == len(result["rows"])
    assert tuple(rows[0]) == script.CSV_FIELDS
    for r in rows:
        lo, mean = float(r["coverage_min"]), float(r["coverage_mean"])
        assert 0.0 <= lo <= mean <= 1.0
        assert 0 <= int(r["seeds_full"]) <= int(r["n_seeds"]) == len(q["seeds"])
        assert float(r["max_ik_error_um"]) < 1.0  # the marks are where they were aimed


def test_quick_mode_writes_markdown_and_pictures(quick_run):
    out, result = quick_run
    md = (out / "results.md").read_text(encoding="utf-8")
    assert "| organ | inflation |" in md and "## Reading" in md
    pngs = sorted(out.glob("*.png"))
    assert out / "coverage_vs_points.png" in pngs and len(pngs) >= 2
    for p in pngs:
        assert p.read_bytes()[:8] == PNG_SIGNATURE
    assert set(result["paths"].values()) == {*pngs, out / "results.csv", out / "results.md"}


def test_more_inflation_never_covers_less(quick_run):
    # The fixtures of one marking are nested (scaled about one centroid), so for the same
    # marks and samples a larger inflation covers at least as much.
    _, result = quick_run
    by_case: dict[tuple, list[tuple[float, float]]] = {}
    for r in result["rows"]:
        by_case.setdefault((r["organ"], r["n_points"], r["noise_mm"]), []).append(
            (r["inflation"], r["coverage_min"])
        )
    for series in by_case.values():
        covered = [c for _, c in sorted(series)]
        assert covered == sorted(covered)


def test_quick_mode_is_deterministic(script, quick_run, tmp_path):
    out, _ = quick_run
    script.main(tmp_path, quick=True)
    for name in ("results.csv", "results.md"):
        assert (tmp_path / name).read_bytes() == (out / name).read_bytes(), name
