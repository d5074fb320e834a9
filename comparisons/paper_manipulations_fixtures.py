"""The fixture variants of ``paper_manipulations.py``: the paper's 4 key positions
(``key4``, the primary case) and a box's 8 corners (``key8``, the scenario as shipped).

The paper marks "approximately 60 points in four key positions" (Fig. 3b) but does not
say where on the box; here they are the corners the marking instrument can touch from
the trocar with its shaft outside the organ (:func:`touchable_corners`), which for a
trocar above the organ are the 4 corners of its top face.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from paper_manipulations_tables import FIXTURES

from vfix.errors import ScenarioError
from vfix.fixtures.marking import spread_key_positions
from vfix.geometry import Box
from vfix.scenarios import Scenario


def touchable_corners(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """The 8 corners of the scenario's first fixture's (box) organ [m] and, per corner,
    how deep [m] the straight line from the trocar to it runs inside the organ: 0 for a
    corner the instrument can touch without its shaft crossing the organ.

    Raises:
        ScenarioError: The organ of the first fixture is not a box.
    """
    shape = scenario.organ(scenario.fixtures[0].organ).shape
    if not isinstance(shape, Box):
        raise ScenarioError(f"{scenario.name}: the first fixture's organ must be a box")
    corners = spread_key_positions(shape, 8, np.random.default_rng(0))  # a box: its corners
    u = np.linspace(0.0, 1.0, 2001)[:, None, None]
    line = scenario.trocar_in_base + u * (corners - scenario.trocar_in_base)  # (U, 8, 3)
    sd = shape.signed_distance(line.reshape(-1, 3)).reshape(len(u), len(corners))
    return corners, np.maximum(0.0, -sd.min(axis=0))


def fixture_variant(scenario: Scenario, fixture: str) -> Scenario:
    """``key8``: the scenario as shipped (a box's 8 corners); ``key4``: its first
    fixture marked at the 4 touchable corners (:func:`touchable_corners`).

    Raises:
        ScenarioError: An unknown variant, or not exactly 4 corners are touchable.
    """
    if fixture == "key8":
        return scenario
    if fixture != "key4":
        raise ScenarioError(f"unknown fixture variant {fixture!r}; valid: {FIXTURES}")
    corners, depth = touchable_corners(scenario)
    keys = corners[depth == 0.0]
    if len(keys) != 4:
        raise ScenarioError(f"{scenario.name}: {len(keys)} corners touchable from the trocar")
    fdefs = list(scenario.fixtures)
    # The 4 key points span a lid, not a hull around the organ: the scenario's coverage
    # check (min_coverage) would reject it; results.md reports its coverage instead.
    fdefs[0] = dataclasses.replace(
        fdefs[0], key_positions_m=keys, n_key_positions=4, min_coverage=0.0
    )
    return dataclasses.replace(scenario, fixtures=tuple(fdefs))


def n_key_positions(scenario: Scenario) -> int:
    fdef = scenario.fixtures[0]
    if fdef.key_positions_m is not None:
        return len(fdef.key_positions_m)
    return 8 if isinstance(scenario.organ(fdef.organ).shape, Box) else fdef.n_key_positions


def thinnest_width(vertices: np.ndarray, triangles: np.ndarray) -> float:
    """The hull's width [m] along the face normal that makes it thinnest."""
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    n = np.cross(b - a, c - a)
    n = n[np.linalg.norm(n, axis=1) > 0]
    n /= np.linalg.norm(n, axis=1)[:, None]
    proj = vertices @ n.T
    return float((proj.max(axis=0) - proj.min(axis=0)).min())


def fixture_facts(scenario: Scenario, fixtures: tuple[str, ...]) -> dict[str, dict]:
    """Per variant: its key positions [m] and how deep [m] the trocar-to-key-position line
    runs inside the organ (for results.md).
    """
    corners, depth = touchable_corners(scenario)
    out = {}
    for fx in fixtures:
        keys = fixture_variant(scenario, fx).fixtures[0].key_positions_m
        keys = corners if keys is None else keys
        idx = [int(np.argmin(np.linalg.norm(corners - k, axis=1))) for k in keys]
        out[fx] = {"key_positions_m": keys, "shaft_depth_m": depth[idx]}
    return out


def hull_sizes(outcomes: list, cases: dict) -> dict[str, dict]:
    """Per fixture variant: the mean size (x, y, z) [mm] of its hull over the episodes and
    the lowest and highest z [mm] of any of them.
    """
    out = {}
    for fx in dict.fromkeys(c["fixture"] for c in cases.values()):
        v = [o.extra["fixture_vertices"] for o in outcomes if cases[o.job.tag]["fixture"] == fx]
        out[fx] = {
            "size_mm": 1e3 * np.mean([np.ptp(x, axis=0) for x in v], axis=0),
            "z_mm": (1e3 * min(x[:, 2].min() for x in v), 1e3 * max(x[:, 2].max() for x in v)),
        }
    return out
