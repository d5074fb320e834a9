"""The words every controller uses to report a state beyond a limit (a joint beyond its
range, the shaft off the trocar or inside a fixture), so that one breach reads the same
whichever controller meets it.
"""

from __future__ import annotations

import numpy as np

from vfix.fixtures import FixtureSet


def mm_text(distance_m: float) -> str:
    """A distance [m] in mm for a message: 2 decimals, 6 below 10 µm (not "0.00")."""
    return f"{distance_m * 1e3:.{2 if abs(distance_m) >= 1e-5 else 6}f}"


def rcm_off_text(off_m: float) -> str:
    """The shaft ``off_m`` [m] off the trocar."""
    return f"the shaft is {mm_text(off_m)} mm off the trocar"


def joint_beyond_text(j: int, excess_rad: float, limits: np.ndarray) -> str:
    """Joint ``j`` (0-based) ``excess_rad`` beyond its ``limits`` ((2, nq) [rad])."""
    lo, hi = limits[0, j], limits[1, j]
    return f"joint {j + 1} is {excess_rad:.4f} rad beyond its limits [{lo:.4f}, {hi:.4f}] rad"


def trocar_trap_text(fixtures: FixtureSet, name: str, trocar_in_base: np.ndarray) -> str:
    """If fixture ``name`` contains the trocar, that the instrument cannot get out ("")."""
    trocar = np.asarray(trocar_in_base, float)[None]
    if name in fixtures and fixtures[name].contains(trocar)[0]:
        return " (it cannot: the fixture contains the trocar; remove it or mark it again)"
    return ""


def inside_fixture_text(
    fixtures: FixtureSet, name: str, depth_m: float, trocar_in_base: np.ndarray, part: str
) -> str:
    """``part`` ``depth_m`` [m] inside fixture ``name`` (one added onto it)."""
    text = f"{part} is {mm_text(depth_m)} mm inside fixture {name!r}"
    return text + trocar_trap_text(fixtures, name, trocar_in_base)
