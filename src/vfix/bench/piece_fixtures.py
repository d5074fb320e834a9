"""The bench scene with non-convex organs: tens of convex pieces instead of 5 hulls.

Two shipped concave organs (``scenarios/meshes``) decomposed finely (CoACD at threshold
0.02, the judge's settings, read from the shipped cache: no CoACD run), each piece a
fixture of a :class:`~vfix.fixtures.FixtureGroup`: the duodenum's 16 pieces where the
5-hull scene has ``organ_d`` (under the trocar) and the kidney's 12 where it has
``organ_a`` (the tip path runs into it), plus the 3 other hulls of
:func:`~vfix.bench.controller_bench.bench_fixtures`: 31 fixtures, 8 capsules.
"""

from __future__ import annotations

import numpy as np

from vfix._paths import shipped
from vfix.fixtures import FixtureSet
from vfix.fixtures.convex_decomposition import DecompositionSettings, decompose
from vfix.fixtures.fixture_group import FixtureGroup
from vfix.geometry import TriangleMesh

#: The judge's decomposition settings (:func:`vfix.sim.scene_spec.judge_pieces`).
FINE = DecompositionSettings(threshold=0.02, max_pieces=64, max_piece_vertices=256)
_ORGANS = (("duodenum", (0.45, 0.0, 0.02)), ("kidney", (0.51, 0.0, 0.11)))


def bench_pieces(hulls: FixtureSet) -> FixtureSet:
    """The organs' pieces (uninflated) plus the hulls of ``hulls`` other than
    ``organ_a`` and ``organ_d`` [m], base frame.
    """
    folder = shipped("scenarios") / "meshes"
    groups = []
    for name, centre in _ORGANS:
        mesh = TriangleMesh.from_file(folder / f"{name}.obj", center_in_base=centre)
        pieces = decompose(mesh, FINE, cache_dirs=[folder / "cache"])
        groups.append(FixtureGroup.from_pieces([mesh.to_base(p) for p in pieces], name=name))
    others = [f for f in hulls if f.name not in ("organ_a", "organ_d")]
    return FixtureSet(others, groups=groups)


def piece_faces(fixtures: FixtureSet) -> tuple[int, float]:
    """Number of fixtures and their mean face count."""
    return len(fixtures), float(np.mean([len(f.triangles) for f in fixtures]))
