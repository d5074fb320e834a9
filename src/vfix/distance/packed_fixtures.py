"""A :class:`~vfix.fixtures.FixtureSet` flattened into contiguous arrays for the kernels.

numba kernels cannot take Python objects, and one call over all (segment, fixture) pairs
needs every hull at once. :class:`PackedFixtures` concatenates the hulls of a fixture set
(in its iteration order) and turns every index into a *global* one; fixture ``m`` owns the
half-open ranges ``vert_ptr[m]:vert_ptr[m+1]`` of vertices, ``face_ptr[m]:face_ptr[m+1]``
of faces and ``edge_ptr[m]:edge_ptr[m+1]`` of edges (CSR offsets). The local index a
result reports is the global one minus the fixture's start.

A pack is immutable and remembers the set's ``version``; the engine re-packs when the
version changes.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfix.errors import InvalidInputError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class PackedFixtures:
    """Concatenated hull arrays of all fixtures (global indices, float64 / int64).

    Attributes:
        version: ``FixtureSet.version`` the pack was built from.
        names: Fixture names in set order (the M columns of every result).
        hulls: The ``ConvexHull`` of each fixture (for backends that build their own shapes).
        vertices: (V, 3) all hull vertices [m].
        triangles: (F, 3) global vertex indices, counter-clockwise seen from outside.
        normals: (F, 3) unit outward face normals; offsets: (F,) plane offsets [m].
        edges: (E, 2) global vertex indices; edge_faces: (E, 2) global face indices.
        face_edges: (F, 3) global edge indices of (a, b), (b, c), (c, a).
        vf_ptr, vf_idx: CSR vertex -> incident faces (global).
        vn_ptr, vn_idx: CSR vertex -> adjacent vertices (global).
        vert_ptr, face_ptr, edge_ptr: (M+1,) start of each fixture's vertices/faces/edges.
        centroids: (M, 3) strictly interior point of each hull [m].
    """

    version: int
    names: tuple[str, ...]
    hulls: tuple[Any, ...]
    vertices: FloatArray
    triangles: IntArray
    normals: FloatArray
    offsets: FloatArray
    edges: IntArray
    edge_faces: IntArray
    face_edges: IntArray
    vf_ptr: IntArray
    vf_idx: IntArray
    vn_ptr: IntArray
    vn_idx: IntArray
    vert_ptr: IntArray
    face_ptr: IntArray
    edge_ptr: IntArray
    centroids: FloatArray

    @property
    def n_fixtures(self) -> int:
        """Number of fixtures M."""
        return len(self.names)

    def kernel_args(self) -> tuple[NDArray, ...]:
        """The arrays in the order every distance kernel takes them (see ``brute.py``)."""
        return (
            self.vertices,
            self.triangles,
            self.normals,
            self.offsets,
            self.edges,
            self.edge_faces,
            self.face_edges,
            self.vf_ptr,
            self.vf_idx,
            self.vn_ptr,
            self.vn_idx,
            self.vert_ptr,
            self.face_ptr,
            self.edge_ptr,
            self.centroids,
        )

    @classmethod
    def from_fixtures(cls, fixtures: Iterable[Any], version: int = 0) -> PackedFixtures:
        """Pack fixtures (objects with ``name`` and ``hull``) in iteration order.

        Args:
            fixtures: A ``FixtureSet`` or any iterable of ``Fixture``.
            version: The set's ``version`` (stored, compared by the engine).

        Raises:
            InvalidInputError: An item has no ``hull`` with the ``ConvexHull`` arrays.
        """
        items = list(fixtures)
        try:
            names = tuple(str(f.name) for f in items)
            hulls = tuple(f.hull for f in items)
            return cls.from_hulls(hulls, names, version)
        except AttributeError as e:
            raise InvalidInputError(
                f"fixtures must yield Fixture objects with a name and a ConvexHull: {e}"
            ) from e

    @classmethod
    def from_hulls(
        cls, hulls: Iterable[Any], names: Iterable[str], version: int = 0
    ) -> PackedFixtures:
        """Pack ``ConvexHull`` objects with the given names (same length)."""
        hulls = tuple(hulls)
        names = tuple(names)
        if len(hulls) != len(names):
            raise InvalidInputError(f"{len(hulls)} hulls but {len(names)} names.")
        nv = np.array([len(h.vertices) for h in hulls], dtype=np.int64)
        nf = np.array([len(h.triangles) for h in hulls], dtype=np.int64)
        ne = np.array([len(h.edges) for h in hulls], dtype=np.int64)
        vert_ptr, face_ptr, edge_ptr = (np.concatenate([[0], np.cumsum(n)]) for n in (nv, nf, ne))

        def cat(key: str, shift: IntArray | None, width: int, dtype: type) -> NDArray:
            parts = [np.asarray(getattr(h, key), dtype=dtype) for h in hulls]
            if shift is not None:
                parts = [p + shift[m] for m, p in enumerate(parts)]
            if not parts:
                return np.zeros((0, width) if width else (0,), dtype=dtype)
            return np.ascontiguousarray(np.concatenate(parts))

        def csr(ptr_key: str, idx_key: str, shift: IntArray) -> tuple[IntArray, IntArray]:
            ptrs = [np.asarray(getattr(h, ptr_key), dtype=np.int64) for h in hulls]
            sizes = np.array([p[-1] for p in ptrs], dtype=np.int64)
            base = np.concatenate([[0], np.cumsum(sizes)])
            ptr = np.concatenate([[0]] + [p[1:] + base[m] for m, p in enumerate(ptrs)])
            return ptr.astype(np.int64), cat(idx_key, shift, 0, np.int64)

        vf_ptr, vf_idx = csr("vertex_face_ptr", "vertex_face_idx", face_ptr)
        vn_ptr, vn_idx = csr("vertex_neighbor_ptr", "vertex_neighbor_idx", vert_ptr)
        centroids = (
            np.array([h.centroid for h in hulls], dtype=np.float64).reshape(-1, 3).copy()
        )
        return cls(
            version=int(version),
            names=names,
            hulls=hulls,
            vertices=cat("vertices", None, 3, np.float64),
            triangles=cat("triangles", vert_ptr, 3, np.int64),
            normals=cat("normals", None, 3, np.float64),
            offsets=cat("offsets", None, 0, np.float64),
            edges=cat("edges", vert_ptr, 2, np.int64),
            edge_faces=cat("edge_faces", face_ptr, 2, np.int64),
            face_edges=cat("face_edges", edge_ptr, 3, np.int64),
            vf_ptr=vf_ptr,
            vf_idx=vf_idx,
            vn_ptr=vn_ptr,
            vn_idx=vn_idx,
            vert_ptr=vert_ptr.astype(np.int64),
            face_ptr=face_ptr.astype(np.int64),
            edge_ptr=edge_ptr.astype(np.int64),
            centroids=centroids,
        )
