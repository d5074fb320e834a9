"""comparisons/paper_stomach.py in quick mode (1 seed, the first 3.5 s of the task, the
gallbladder's fixture added at 2 s): it writes what it says, the QP filter keeps the whole
arm off every organ and the instrument out of every fixture, the force replay is exact and
the guiding force acts at the chosen gain."""

from __future__ import annotations

import csv
import re

import numpy as np
import pytest
from matplotlib.image import imread

from vfix.cli import COMPARISONS, load_comparison


@pytest.fixture(scope="module")
def stomach(tmp_path_factory):
    module = load_comparison("paper_stomach")
    out = tmp_path_factory.mktemp("paper_stomach")
    return module, out, module.main(out, quick=True)


def _rows(path) -> list[dict]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_it_is_a_registered_comparison():
    assert COMPARISONS.index("paper_stomach") == COMPARISONS.index("paper_manipulations") + 1


def test_writes_every_output_and_the_figures_are_not_blank(stomach):
    _, out, result = stomach
    assert set(result["paths"].values()) == set(out.iterdir())
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == ["distance.png", "force.png", "renders.png", "trajectory.png"]
    for name in pngs:
        image = imread(out / name)[..., :3]
        assert image.shape[0] > 300 and image.shape[1] > 600, name
        # Axes, grids and text are grey; the curves, organs and renders are coloured. (A
        # 2 x 3 figure of empty axes has no coloured pixel; the sparsest figure here, 0.6 %.)
        coloured = np.mean(image.max(axis=-1) - image.min(axis=-1) > 0.25)
        assert coloured > 0.002, (name, coloured)
    md = (out / "results.md").read_text(encoding="utf-8")
    verdicts = re.findall(r"^\d\. .*\*\*(holds|partly holds|does not hold|not shown)\*\*", md, re.M)
    assert len(verdicts) == 5, md


def test_qp_keeps_the_arm_off_the_organs_and_the_instrument_out_of_the_fixtures(stomach):
    _, out, _ = stomach
    episodes = _rows(out / "episodes.csv")
    assert {e["controller"] for e in episodes} == {"apf", "apf-guided", "qp"}
    (qp,) = [e for e in episodes if e["controller"] == "qp"]
    assert int(qp["judge_collisions"]) == 0
    assert float(qp["arm_clearance_mm"]) > 0.0
    fixtures = [k for k in qp if k.startswith("inst_vf_")]
    assert len(fixtures) == 4
    assert all(float(qp[k]) >= 0.0 for k in fixtures), qp
    # The gallbladder's fixture, added at 2 s, is reached: d_th is 10 mm.
    assert float(qp["inst_vf_gallbladder_mm"]) < 10.0


def test_force_replay_is_exact_and_the_guiding_force_acts(stomach):
    _, _, result = stomach
    for e in result["episodes"]:
        assert e["replay_error_n"] <= 1e-9, e
        if e["controller"] == "apf":
            assert e["guiding_peak_n"] == 0.0
        elif e["controller"] == "apf-guided":
            assert e["guiding_peak_n"] > 0.1
            assert e["dev_from_apf_mm"] > 1.0  # it moves the tip off the repulsive-only path
        assert e["raw_peak_n"] >= e["master_peak_n"] - 1e-9
