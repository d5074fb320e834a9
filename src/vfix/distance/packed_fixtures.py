r"""A :class:`~vfix.fixtures.FixtureSet` flattened into two arrays for the numba kernels.

numba kernels cannot take Python objects, and one call over all (segment, fixture) pairs
needs every hull at once. Unboxing an array argument costs ~50 ns per call and slicing a
view inside a kernel ~17 ns (measured here), so the whole set is two arrays indexed by
*IDs*, with no views made per call:

* ``X`` (rows, 4) float64 and ``G`` (rows, 6) int64 share one row space.
* Vertex IDs ``[0, V)``: ``X`` = (x, y, z, 0) [m]; ``G`` = (first, end) rows of its faces
  in the CSR block (column 0), then (first, end) rows of its neighbours (column 1).
* Face IDs ``[V, V+F)``: ``X`` = (outward unit normal, offset [m]), the plane
  :math:`n \cdot x = o`; ``G`` = its 3 vertex IDs (counter-clockwise from outside), then
  the edge IDs of (a, b), (b, c), (c, a).
* Edge IDs ``[V+F, V+F+E)``: ``G`` = 2 vertex IDs (i < j), then its 2 face IDs.
* CSR rows ``[V+F+E, V+F+E+3F)``: ``G[:, 0]`` incident face IDs, ``G[:, 1]`` neighbour
  vertex IDs (both have 3F entries on a closed triangle mesh). ``X`` rows
  ``V+F+E+m`` hold the centroid of fixture m.
* Fixture rows ``R0 + m``: ``G`` = (first, end) vertex IDs, face IDs, edge IDs.
* The last row of ``G``: (M, R0, V, F, E, 0).

Fixtures keep the set's iteration order; a result's local index is the ID minus the
fixture's first ID of that kind. A pack's topology is immutable and remembers the set's
``version``; its coordinates ``X`` are where the fixtures are now: a moving fixture's rows
are placed from their rest values by :func:`place_fixtures` (vertices and centroid
:math:`R x + t`, face planes :math:`n' = R n`, :math:`o' = o + n' \cdot t`), which keeps
every kernel's geometry and the tracker's features valid.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from vfix.errors import InvalidInputError


@dataclass(frozen=True, eq=False)
class PackedFixtures:
    """The hulls of a fixture set as the kernels' ``X`` / ``G`` arrays (module docstring).

    Attributes:
        version: ``FixtureSet.version`` the pack was built from.
        names: Fixture names in set order (the M columns of every result).
        hulls: The ``ConvexHull`` of each fixture (for backends that build their own shapes).
        X: (rows, 4) float64 coordinates, planes and centroids [m].
        G: (rows, 6) int64 topology.
    """

    version: int
    names: tuple[str, ...]
    hulls: tuple[Any, ...]
    X: NDArray[np.float64]
    G: NDArray[np.int64]

    @property
    def n_fixtures(self) -> int:
        """Number of fixtures M."""
        return len(self.names)

    @classmethod
    def from_fixtures(cls, fixtures: Iterable[Any], version: int = 0) -> PackedFixtures:
        """Pack fixtures (objects with ``name`` and ``hull``) in iteration order.

        Raises:
            InvalidInputError: An item has no ``hull`` with the ``ConvexHull`` arrays.
        """
        items = list(fixtures)
        try:
            return cls.from_hulls([f.hull for f in items], [str(f.name) for f in items], version)
        except AttributeError as e:
            raise InvalidInputError(
                f"fixtures must yield Fixture objects with a name and a ConvexHull: {e}"
            ) from e

    @classmethod
    def from_hulls(
        cls, hulls: Iterable[Any], names: Iterable[str], version: int = 0
    ) -> PackedFixtures:
        """Pack ``ConvexHull`` objects (see docs/ARCHITECTURE.md) with the given names."""
        hulls, names = tuple(hulls), tuple(names)
        if len(hulls) != len(names):
            raise InvalidInputError(f"{len(hulls)} hulls but {len(names)} names.")
        nv = [len(h.vertices) for h in hulls]
        nf = [len(h.triangles) for h in hulls]
        ne = [len(h.edges) for h in hulls]
        if any(2 * e != 3 * f for e, f in zip(ne, nf, strict=True)):
            raise InvalidInputError("a hull is not a closed triangle mesh (2E != 3F).")
        V, F, E, M = sum(nv), sum(nf), sum(ne), len(hulls)
        r0 = V + F + E + 3 * F
        X = np.zeros((V + F + E + M, 4))
        G = np.zeros((r0 + M + 1, 6), dtype=np.int64)
        G[-1, :5] = M, r0, V, F, E
        v0, f0, e0, c0 = 0, V, V + F, V + F + E
        for m, h in enumerate(hulls):
            v1, f1, e1 = v0 + nv[m], f0 + nf[m], e0 + ne[m]
            X[v0:v1, :3] = h.vertices
            X[f0:f1, :3] = h.normals
            X[f0:f1, 3] = h.offsets
            X[V + F + E + m, :3] = h.centroid
            vf_ptr = np.asarray(h.vertex_face_ptr, dtype=np.int64) + c0
            vn_ptr = np.asarray(h.vertex_neighbor_ptr, dtype=np.int64) + c0
            G[v0:v1, 0], G[v0:v1, 1] = vf_ptr[:-1], vf_ptr[1:]
            G[v0:v1, 2], G[v0:v1, 3] = vn_ptr[:-1], vn_ptr[1:]
            G[f0:f1, 0:3] = np.asarray(h.triangles) + v0
            G[f0:f1, 3:6] = np.asarray(h.face_edges) + e0
            G[e0:e1, 0:2] = np.asarray(h.edges) + v0
            G[e0:e1, 2:4] = np.asarray(h.edge_faces) + f0
            G[c0 : c0 + 3 * nf[m], 0] = np.asarray(h.vertex_face_idx) + f0
            G[c0 : c0 + 3 * nf[m], 1] = np.asarray(h.vertex_neighbor_idx) + v0
            G[r0 + m] = v0, v1, f0, f1, e0, e1
            v0, f0, e0, c0 = v1, f1, e1, c0 + 3 * nf[m]
        return cls(version=int(version), names=names, hulls=hulls, X=X, G=G)


@njit(cache=True)
def place_fixtures(X_rest, G, rotations, translations, X):  # pragma: no cover  (compiled)
    """Write into ``X`` every fixture's rows of ``X_rest`` placed by its rotation and
    translation (module docstring).

    Args:
        X_rest: (rows, 4) the pack's coordinates in each fixture's rest frame [m].
        G: The pack's topology.
        rotations: (M, 3, 3) rotations.
        translations: (M, 3) translations [m].
        X: (rows, 4) written (may share nothing with ``X_rest``).
    """
    last = G.shape[0] - 1
    M, V, F, E = G[last, 0], G[last, 2], G[last, 3], G[last, 4]
    for m in range(M):
        R, t = rotations[m], translations[m]
        r = G[G[last, 1] + m]
        centre = V + F + E + m
        for lo, hi, is_plane in (
            (r[0], r[1], False),
            (r[2], r[3], True),
            (centre, centre + 1, False),
        ):
            for i in range(lo, hi):
                x0, x1, x2 = X_rest[i, 0], X_rest[i, 1], X_rest[i, 2]
                for a in range(3):
                    X[i, a] = R[a, 0] * x0 + R[a, 1] * x1 + R[a, 2] * x2
                if is_plane:
                    X[i, 3] = X_rest[i, 3] + X[i, 0] * t[0] + X[i, 1] * t[1] + X[i, 2] * t[2]
                else:
                    for a in range(3):
                        X[i, a] += t[a]
                    X[i, 3] = X_rest[i, 3]


@njit(cache=True)
def n_fixtures(G):
    """Number of fixtures M."""
    return G[G.shape[0] - 1, 0]


@njit(cache=True)
def fixture_row(G, m):
    """Row of fixture ``m``: (first, end) vertex IDs, face IDs, edge IDs in columns 0-5."""
    return G[G.shape[0] - 1, 1] + m


@njit(cache=True)
def centroid(X, G, m):
    """Strictly interior point of fixture ``m`` [m] (3-tuple)."""
    last = G.shape[0] - 1
    r = G[last, 2] + G[last, 3] + G[last, 4] + m
    return (X[r, 0], X[r, 1], X[r, 2])


@njit(cache=True)
def point(X, i):
    """Vertex ``i`` (or the normal of face ``i``) as a 3-tuple."""
    return (X[i, 0], X[i, 1], X[i, 2])
