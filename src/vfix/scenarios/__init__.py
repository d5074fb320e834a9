"""Scenario files: the TOML schema (``scenarios/README.md``), its loader, shipped files."""

from __future__ import annotations

from pathlib import Path

from vfix.scenarios.loader import SCENARIO_DIR, load_scenario, loads_scenario
from vfix.scenarios.schema import FixtureDef, OperatorDef, OrganDef, Scenario, SimDef


def shipped_scenarios() -> list[Path]:
    """Paths of the shipped scenario files, sorted by name."""
    return sorted(SCENARIO_DIR.glob("*.toml"))


__all__ = [
    "SCENARIO_DIR",
    "FixtureDef",
    "OperatorDef",
    "OrganDef",
    "Scenario",
    "SimDef",
    "load_scenario",
    "loads_scenario",
    "shipped_scenarios",
]
