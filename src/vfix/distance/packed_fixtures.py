"""A :class:`~vfix.fixtures.FixtureSet` flattened into contiguous arrays for the kernels.

numba kernels cannot take Python objects, and one call over all (segment, fixture) pairs
needs every hull at once. :class:`PackedFixtures` concatenates the hulls of a fixture set
(in its iteration order) and turns every index into a *global* one; fixture ``m`` owns the
half-open ranges ``vert_ptr[m]:vert_ptr[m+1]`` of vertices, ``face_ptr[m]:face_ptr[m+1]``
of faces and ``edge_ptr[m]:edge_ptr[m+1]`` of edges (CSR offsets). The local index a
result reports is the global one minus the fixture's start.

A pack is immutable and remembers the set's ``version``; the engine re-packs when the
version changes.

Kernels receive the pack as two 2-D buffers, ``fblob`` (float64) and ``iblob`` (int64),
and slice the named views out with :func:`unpack` inside numba: a numba call pays ~60 ns
per array argument to unbox it (measured here), so 15 arrays would cost ~1 µs per control
cycle, two cost ~0.1 µs.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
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
        fblob, iblob: The same arrays flattened for the kernels (see :func:`unpack`).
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
    fblob: FloatArray
    iblob: IntArray

    @property
    def n_fixtures(self) -> int:
        """Number of fixtures M."""
        return len(self.names)

    def geo(self) -> tuple[NDArray, ...]:
        """The named arrays in :func:`unpack` order (for calling kernels from Python)."""
        return tuple(getattr(self, k) for k in _GEO_ORDER)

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
        arrays = {
            "vertices": cat("vertices", None, 3, np.float64),
            "triangles": cat("triangles", vert_ptr, 3, np.int64),
            "normals": cat("normals", None, 3, np.float64),
            "offsets": cat("offsets", None, 0, np.float64),
            "edges": cat("edges", vert_ptr, 2, np.int64),
            "edge_faces": cat("edge_faces", face_ptr, 2, np.int64),
            "face_edges": cat("face_edges", edge_ptr, 3, np.int64),
            "vf_ptr": vf_ptr,
            "vf_idx": vf_idx,
            "vn_ptr": vn_ptr,
            "vn_idx": vn_idx,
            "vert_ptr": vert_ptr.astype(np.int64),
            "face_ptr": face_ptr.astype(np.int64),
            "edge_ptr": edge_ptr.astype(np.int64),
            "centroids": np.array([h.centroid for h in hulls], np.float64).reshape(-1, 3),
        }
        fblob, iblob = _blobs(arrays)
        for x in arrays.values():
            x.setflags(write=False)
        return cls(
            version=int(version),
            names=names,
            hulls=hulls,
            fblob=fblob,
            iblob=iblob,
            **arrays,
        )


_GEO_ORDER = (
    "vertices",
    "triangles",
    "normals",
    "offsets",
    "edges",
    "edge_faces",
    "face_edges",
    "vf_ptr",
    "vf_idx",
    "vn_ptr",
    "vn_idx",
    "vert_ptr",
    "face_ptr",
    "edge_ptr",
    "centroids",
)


def _blobs(x: dict[str, NDArray]) -> tuple[FloatArray, IntArray]:
    """Stack the arrays as row blocks of ``fblob`` (R, 4) and ``iblob`` (R, 6).

    ``fblob``: vertices | 0, normals | offsets, centroids | 0. ``iblob``: a header row
    (V, F, E, M), triangles | face_edges, edges | edge_faces, vf_ptr | vn_ptr,
    vf_idx | vn_idx (both 3F long on a closed triangle mesh), vert | face | edge ptr.
    """
    nv, nf, ne, nm = len(x["vertices"]), len(x["triangles"]), len(x["edges"]), len(x["vert_ptr"])
    if not len(x["vf_idx"]) == len(x["vn_idx"]) == 3 * nf:
        raise InvalidInputError("a hull is not a closed triangle mesh (3F != 2E).")
    fblob = np.zeros((nv + nf + nm - 1, 4))
    fblob[:nv, :3] = x["vertices"]
    fblob[nv : nv + nf, :3] = x["normals"]
    fblob[nv : nv + nf, 3] = x["offsets"]
    fblob[nv + nf :, :3] = x["centroids"]
    iblob = np.zeros((1 + nf + ne + nv + 1 + 3 * nf + nm, 6), dtype=np.int64)
    iblob[0, :4] = nv, nf, ne, nm - 1
    k = 1
    for rows, cols in (
        (nf, ("triangles", "face_edges")),
        (ne, ("edges", "edge_faces")),
        (nv + 1, ("vf_ptr", "vn_ptr")),
        (3 * nf, ("vf_idx", "vn_idx")),
        (nm, ("vert_ptr", "face_ptr", "edge_ptr")),
    ):
        c = 0
        for key in cols:
            block = x[key][:, None] if x[key].ndim == 1 else x[key]
            iblob[k : k + rows, c : c + block.shape[1]] = block
            c += block.shape[1]
        k += rows
    return fblob, iblob


@njit(cache=True)
def unpack(fblob, iblob):
    """Named views of the blobs, in this order (slices, no copies):

    ``(V, tri, nrm, off, edges, edge_faces, face_edges, vf_ptr, vf_idx, vn_ptr, vn_idx,
    vert_ptr, face_ptr, edge_ptr, centroids)`` -- see :class:`PackedFixtures`. Slicing
    costs ~2 ns per view in numba; reshaping a flat buffer cost ~50 ns per view.
    """
    nv, nf, ne, nm = iblob[0, 0], iblob[0, 1], iblob[0, 2], iblob[0, 3]
    k = 1
    tri = iblob[k : k + nf, 0:3]
    face_edges = iblob[k : k + nf, 3:6]
    k += nf
    edges = iblob[k : k + ne, 0:2]
    edge_faces = iblob[k : k + ne, 2:4]
    k += ne
    vf_ptr = iblob[k : k + nv + 1, 0]
    vn_ptr = iblob[k : k + nv + 1, 1]
    k += nv + 1
    vf_idx = iblob[k : k + 3 * nf, 0]
    vn_idx = iblob[k : k + 3 * nf, 1]
    k += 3 * nf
    vert_ptr = iblob[k : k + nm + 1, 0]
    face_ptr = iblob[k : k + nm + 1, 1]
    edge_ptr = iblob[k : k + nm + 1, 2]
    return (
        fblob[0:nv, 0:3],
        tri,
        fblob[nv : nv + nf, 0:3],
        fblob[nv : nv + nf, 3],
        edges,
        edge_faces,
        face_edges,
        vf_ptr,
        vf_idx,
        vn_ptr,
        vn_idx,
        vert_ptr,
        face_ptr,
        edge_ptr,
        fblob[nv + nf : nv + nf + nm, 0:3],
    )
