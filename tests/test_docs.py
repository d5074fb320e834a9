"""The contributor's guide names only things that exist."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

GUIDE = Path(__file__).parents[1] / "docs" / "ARCHITECTURE.md"


def resolve(dotted: str) -> object:
    """The object a dotted name ``vfix.a.b.C.d`` names: the longest importable module
    prefix, then attributes."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ModuleNotFoundError:
            continue
        for name in parts[cut:]:
            obj = getattr(obj, name)
        return obj
    raise ModuleNotFoundError(dotted)


def test_every_vfix_symbol_in_the_guide_exists() -> None:
    names = set(re.findall(r"`(vfix(?:\.\w+)+)", GUIDE.read_text()))
    assert len(names) > 30
    missing = []
    for name in sorted(names):
        try:
            resolve(name)
        except (ModuleNotFoundError, AttributeError):
            missing.append(name)
    assert missing == []


def test_the_check_finds_a_missing_symbol() -> None:
    try:
        resolve("vfix.control.NoSuchController")
    except AttributeError:
        return
    raise AssertionError("a missing name resolved")
