"""CI regression: every shipped scenario with the whole-arm QP filter stays collision-free,
keeps the RCM, reaches its goal, and matches its golden metrics (vfix check)."""

from __future__ import annotations

from pathlib import Path

from vfix.scenarios import shipped_scenarios
from vfix.sim.regression import check_scenarios

GOLDEN = Path(__file__).with_name("golden_qp.json")


def test_every_shipped_scenario_passes_with_the_whole_arm_qp_filter(capsys) -> None:
    assert check_scenarios(shipped_scenarios(), GOLDEN, controller="qp") == 0, (
        capsys.readouterr().out
    )


def test_breaking_the_whole_arm_constraint_is_caught(capsys) -> None:
    # With only the shaft constrained, the forearm runs into the obstacle next to it.
    arm_links = [p for p in shipped_scenarios() if p.stem == "arm_links"]
    code = check_scenarios(arm_links, GOLDEN, controller="qp", overrides={"capsules": ("shaft",)})
    assert code == 1
    assert "judge collisions" in capsys.readouterr().out
