"""Convex hull of key points: the shape of one forbidden-region virtual fixture.

Tang, Cao and Pan (2013) build each fixture as the convex hull of the surgeon's key points,
expanded "by a factor of 1.1 or 1.2". :class:`ConvexHull` stores it as a closed outward
triangle mesh with plane equations and the adjacency arrays the distance backends walk. All
arrays are float64 / int64 and read-only, so backends and threads share them without copies.
Every array is derived deterministically from ``(vertices, triangles)`` by
:meth:`ConvexHull.from_mesh`, so a hull saved as those two arrays loads back bit-equal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
import scipy.spatial
from numpy.typing import ArrayLike, NDArray

from vfix.errors import DegenerateHullError, InvalidInputError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

FLAT_RTOL = 1e-7  #: Hulls with mean width 2 volume / area below this x diagonal are flat.
CONVEX_RTOL = 1e-7  #: Largest vertex height above a face plane in from_mesh, x diagonal.
# |cross| below this x diag^2: no trustworthy normal. qhull's triangulation of a merged
# coplanar facet can create such slivers; they take a neighbour's orientation and normal.
_SLIVER_RTOL = 1e-12
_HINT = "mark points at different depths around the organ."
_BLOCK = 1 << 16  # vertices x faces per block in from_mesh, bounds temporary memory


def _readonly(a: NDArray) -> NDArray:
    out = np.array(a, copy=True)  # own copy: the caller cannot mutate the hull
    out.setflags(write=False)
    return out


def _csr(keys: IntArray, values: IntArray, n: int) -> tuple[IntArray, IntArray]:
    """CSR (ptr (n+1,), idx) of the relation key -> values, values sorted per key."""
    order = np.lexsort((values, keys))
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(keys, minlength=n), out=ptr[1:])
    return ptr, values[order].astype(np.int64)


def _check_points(points: ArrayLike, what: str, err: type = DegenerateHullError) -> FloatArray:
    """(N, 3) finite float64 points, or (3,) when ``err`` is InvalidInputError (queries)."""
    try:
        raw = np.asarray(points)
        # bool, complex and str would cast silently (complex drops its imaginary part).
        if raw.dtype.kind not in "fiuO":
            raise TypeError(f"dtype {raw.dtype} is not a real number type")
        p = raw.astype(np.float64)
    except (TypeError, ValueError) as e:
        raise err(f"{what} must be a numeric (N, 3) array: {e}") from e
    if p.shape[-1:] != (3,) or not (p.ndim == 2 or (p.ndim == 1 and err is InvalidInputError)):
        raise err(f"{what} must have shape (N, 3), got {p.shape}.")
    if not np.all(np.isfinite(p)):
        raise err(f"{what} contain NaN or inf; remove those rows.")
    return p


def real_number(value: object, what: str) -> float:
    """``value`` as a float; a NumPy scalar or 0-d array is one number, but bools,
    strings, complex numbers and arrays with an axis (even of one element) raise.

    Raises:
        InvalidInputError: ``value`` is not one real number (says which argument).
    """
    # float() would take np.array([1.1]) too: an argument of the wrong shape is a bug in
    # the caller, and Fixture, which stores the value, refuses it.
    if (
        isinstance(value, bool | str | bytes | np.bool_)
        or np.iscomplexobj(value)
        or np.ndim(value) != 0
    ):
        raise InvalidInputError(f"{what} must be a real number, got {value!r}.")
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as e:
        raise InvalidInputError(f"{what} must be a real number, got {value!r}.") from e


def finite_tolerance(tol: object) -> float:
    """``tol`` [m] as a finite float.

    Raises:
        InvalidInputError: Not a finite real number (NaN would silently report every point
            outside).
    """
    t = real_number(tol, "tol")
    if not np.isfinite(t):
        raise InvalidInputError(f"tol must be finite [m], got {tol!r}.")
    return t


def _orient_outward(v: FloatArray, tri: IntArray) -> IntArray:
    """Reorder each triangle counter-clockwise seen from outside (checked against centroid)."""
    a, b, c = v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]]
    n = np.cross(b - a, c - a)
    sliver = np.linalg.norm(n, axis=1) <= _SLIVER_RTOL * np.sum(np.ptp(v, axis=0) ** 2)
    flip = (np.einsum("ij,ij->i", n, a - v.mean(axis=0)) < 0) & ~sliver
    tri = np.where(flip[:, None], tri[:, [0, 2, 1]], tri).tolist()
    # A zero-area triangle has no orientation of its own: take it from a neighbour so that
    # every shared edge is walked once in each direction.
    walked = {(t[k], t[k - 2]) for f, t in enumerate(tri) if not sliver[f] for k in range(3)}
    pending, stuck = list(np.flatnonzero(sliver)), 0
    while pending and stuck <= len(pending):
        f = pending.pop(0)
        e = {(tri[f][k], tri[f][k - 2]) for k in range(3)}
        if e & walked:
            tri[f] = tri[f][::-1]
        elif not {(j, i) for i, j in e} & walked:
            pending.append(f)  # no oriented neighbour yet
            stuck += 1
            continue
        walked.update((tri[f][k], tri[f][k - 2]) for k in range(3))
        stuck = 0
    return np.array(tri, dtype=np.int64)


@dataclass(frozen=True, eq=False, repr=False)
class ConvexHull:
    r"""A closed convex triangle mesh with planes and adjacency (see docs/ARCHITECTURE.md).

    The region is :math:`\{x : n_f \cdot x \le o_f \; \forall f\}`. Build it with
    :meth:`from_points` (qhull) or :meth:`from_mesh` (given triangles, validated).

    Attributes:
        vertices: (V, 3) hull vertices [m]; interior and coplanar input points are dropped.
        triangles: (F, 3) vertex indices, counter-clockwise seen from outside.
        normals: (F, 3) unit outward normals.
        offsets: (F,) plane offsets [m], :math:`o_f = \max_v n_f \cdot v`.
        edges: (E, 2) vertex indices with ``i < j``.
        edge_faces: (E, 2) faces of each edge; column 0 walks it ``i -> j``, column 1 ``j -> i``.
        face_edges: (F, 3) edge indices of (a, b), (b, c), (c, a) of each triangle.
        vertex_face_ptr: (V+1,) CSR pointers vertex -> incident faces.
        vertex_face_idx: incident face indices (sorted per vertex).
        vertex_neighbor_ptr: (V+1,) CSR pointers vertex -> adjacent vertices.
        vertex_neighbor_idx: adjacent vertex indices (sorted per vertex).
        centroid: (3,) mean of the vertices [m], strictly interior.
    """

    vertices: FloatArray
    triangles: IntArray
    normals: FloatArray
    offsets: FloatArray
    edges: IntArray
    edge_faces: IntArray
    face_edges: IntArray
    vertex_face_ptr: IntArray
    vertex_face_idx: IntArray
    vertex_neighbor_ptr: IntArray
    vertex_neighbor_idx: IntArray
    centroid: FloatArray

    @classmethod
    def from_points(cls, points: ArrayLike) -> ConvexHull:
        """Convex hull of ``points`` (N, 3) [m] with qhull (``scipy.spatial.ConvexHull``).

        Raises:
            DegenerateHullError: Wrong shape, NaN/inf, fewer than 4 points, or the points are
                (nearly) coplanar or collinear.
        """
        p = _check_points(points, "points")
        if len(p) < 4:
            raise DegenerateHullError(f"a 3-D hull needs >= 4 points, got {len(p)}; {_HINT}")
        try:
            qh = scipy.spatial.ConvexHull(p)
        except scipy.spatial.QhullError as e:
            why = " ".join(str(e).strip().splitlines()[:1])
            raise DegenerateHullError(
                f"the {len(p)} points span no 3-D volume (coplanar or collinear; qhull: {why}); "
                + _HINT
            ) from e
        remap = np.full(len(p), -1, dtype=np.int64)
        remap[qh.vertices] = np.arange(len(qh.vertices))
        v = p[qh.vertices]
        return cls.from_mesh(v, _orient_outward(v, remap[qh.simplices]))

    @classmethod
    def from_mesh(cls, vertices: ArrayLike, triangles: ArrayLike) -> ConvexHull:
        """Build from a closed convex mesh given as vertices [m] and outward triangles.

        Checks that every vertex is used, every edge has exactly two faces walking it in
        opposite directions, :math:`V - E + F = 2`, triangles face away from the centroid,
        and no vertex lies above a face plane by more than ``CONVEX_RTOL`` times the diagonal.

        Raises:
            DegenerateHullError: The arrays do not describe such a mesh (says which check).
        """
        v = _check_points(vertices, "vertices")
        try:
            t = np.asarray(triangles)
        except ValueError as e:  # ragged nested lists
            raise DegenerateHullError(f"triangles must be an (F, 3) int array: {e}") from e
        if t.ndim != 2 or t.shape[1] != 3 or not np.issubdtype(t.dtype, np.integer):
            raise DegenerateHullError(f"triangles must be an (F, 3) int array, got {t.shape}.")
        t = t.astype(np.int64)
        nv, nf = len(v), len(t)
        if nf < 4:
            raise DegenerateHullError(f"a closed 3-D mesh needs >= 4 triangles, got {nf}.")
        bad = np.flatnonzero(((t < 0) | (t >= nv)).any(axis=1))
        if bad.size:
            raise DegenerateHullError(
                f"triangles index vertices 0..{nv - 1}, but triangle {bad[0]} is "
                f"{t[bad[0]].tolist()} ({bad.size} of {nf} out of range); pass the vertices "
                "the triangles were built on."
            )
        if np.any(np.bincount(t.ravel(), minlength=nv) == 0):
            raise DegenerateHullError("some vertices are used by no triangle.")
        directed = t[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
        edges, inv, counts = np.unique(
            np.sort(directed, axis=1), axis=0, return_inverse=True, return_counts=True
        )
        forward = directed[:, 0] < directed[:, 1]
        if np.any(directed[:, 0] == directed[:, 1]) or np.any(counts != 2):
            raise DegenerateHullError("the mesh is not closed: an edge has != 2 triangles.")
        if np.any(np.bincount(inv[forward], minlength=len(edges)) != 1):
            raise DegenerateHullError("triangles are not consistently oriented.")
        if nv - len(edges) + nf != 2:
            raise DegenerateHullError(f"Euler V - E + F = {nv - len(edges) + nf}, not 2.")
        face = np.arange(3 * nf) // 3
        edge_faces = np.empty((len(edges), 2), dtype=np.int64)
        edge_faces[inv[forward], 0] = face[forward]
        edge_faces[inv[~forward], 1] = face[~forward]
        face_edges = inv.reshape(nf, 3).astype(np.int64)
        centroid = v.mean(axis=0)
        diag = float(np.linalg.norm(np.ptp(v, axis=0)))
        a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
        cross = np.cross(b - a, c - a)
        area2 = np.linalg.norm(cross, axis=1)
        ok = area2 > _SLIVER_RTOL * diag**2
        if np.any(np.einsum("ij,ij->i", cross[ok], a[ok] - centroid) <= 0):
            raise DegenerateHullError("some triangles face the centroid (inward or non-convex).")
        volume = float(np.einsum("ij,ij->", cross, a - centroid)) / 6.0
        if not volume > FLAT_RTOL * diag * float(area2.sum()) / 4.0:
            raise DegenerateHullError(f"the hull is flat (coplanar or collinear points); {_HINT}")
        normals = np.zeros_like(cross)
        normals[ok] = cross[ok] / area2[ok, None]
        other = edge_faces[face_edges]  # (F, 3, 2): both faces of each edge of each face
        while not ok.all():  # slivers lie inside a merged coplanar facet: copy a neighbour
            nbr = np.where(other[:, :, 0] == np.arange(nf)[:, None], other[:, :, 1], other[:, :, 0])
            has = ok[nbr] & ~ok[:, None]
            pick = np.flatnonzero(has.any(axis=1))
            if len(pick) == 0:
                raise DegenerateHullError("a group of zero-area triangles has no neighbour.")
            normals[pick] = normals[nbr[pick, np.argmax(has[pick], axis=1)]]
            ok[pick] = True
        step = max(1, _BLOCK // nv)  # (V, step) blocks of heights bound the memory
        offsets = np.concatenate(
            [(v @ normals[i : i + step].T).max(axis=0) for i in range(0, nf, step)]
        )
        if np.any(offsets - np.einsum("ij,ij->i", normals, a) > CONVEX_RTOL * diag):
            raise DegenerateHullError("the mesh is not convex: a vertex is above a face plane.")
        vf_ptr, vf_idx = _csr(t.ravel(), face, nv)
        both = np.concatenate([edges, edges[:, ::-1]])
        vn_ptr, vn_idx = _csr(both[:, 0], both[:, 1], nv)
        fields = (v, t, normals, offsets, edges, edge_faces, face_edges)
        return cls(*map(_readonly, (*fields, vf_ptr, vf_idx, vn_ptr, vn_idx, centroid)))

    def __repr__(self) -> str:
        return f"ConvexHull(V={len(self.vertices)}, F={len(self.triangles)})"

    @property
    def volume(self) -> float:
        """Enclosed volume [m^3] (divergence theorem about the centroid)."""
        a, b, c = (self.vertices[self.triangles[:, k]] - self.centroid for k in range(3))
        return float(np.einsum("ij,ij->", np.cross(a, b), c)) / 6.0

    def inflated(self, factor: float, margin: float = 0.0) -> ConvexHull:
        r"""Expanded copy: scaled about the centroid (the paper's inflation), then every face
        plane moved out by ``margin``.

        .. math::

            v' = c + s\,(v - c), \qquad
            H' = \{x : n_f \cdot x \le o'_f + m \;\; \forall f\}

        with :math:`c` the centroid, :math:`s` = ``factor`` (the paper uses 1.1-1.2),
        :math:`o'_f` the scaled hull's plane offsets and :math:`m` = ``margin`` [m]. The
        offset region is the intersection of the moved half-spaces
        (``scipy.spatial.HalfspaceIntersection``): every point of the scaled hull is at
        least ``m`` inside it, i.e. it contains the scaled hull grown by a ball of radius
        ``m`` (at sharp corners it reaches farther: a vertex where faces meet at an angle
        moves out by more than ``m``).

        Raises:
            InvalidInputError: ``factor < 1``, ``margin`` outside ``[0, MAX_MARGIN_M]``,
                either is not finite or not one real number (says which).
        """
        s, m = real_number(factor, "inflation"), real_number(margin, "margin")
        if not (np.isfinite(s) and s >= 1.0):
            raise InvalidInputError(
                f"inflation must be a finite factor >= 1 (paper: 1.1-1.2), got {factor!r}."
            )
        if not 0.0 <= m <= MAX_MARGIN_M:
            raise InvalidInputError(
                f"margin must be in [0, {MAX_MARGIN_M}] m, got {margin!r}; it is a clearance "
                "in metres, not a fraction."
            )
        if s == 1.0 and m == 0.0:
            return self
        # Uniform scaling keeps the combinatorics.
        scaled = ConvexHull.from_mesh(
            self.centroid + s * (self.vertices - self.centroid), self.triangles
        )
        return scaled if m == 0.0 else scaled._offset(m)

    def _offset(self, margin: float) -> ConvexHull:
        """The intersection of this hull's face half-spaces, each moved out by ``margin``
        [m] (see :meth:`inflated`).
        """
        # Triangles of one planar facet share a plane: one half-space per distinct plane.
        planes = np.unique(np.round(np.column_stack([self.normals, self.offsets]), 12), axis=0)
        halfspaces = np.column_stack([planes[:, :3], -(planes[:, 3] + margin)])
        corners = scipy.spatial.HalfspaceIntersection(halfspaces, self.centroid).intersections
        for rtol in _MERGE_RTOLS:
            try:
                return ConvexHull.from_points(_merge_close(corners, rtol))
            except DegenerateHullError:
                if rtol == _MERGE_RTOLS[-1]:
                    raise
        raise AssertionError("unreachable")  # pragma: no cover

    def plane_distance(self, points: ArrayLike) -> FloatArray:
        r"""Largest plane distance :math:`\max_f (n_f \cdot x - o_f)` [m], shape (N,) or ()."""
        p = _check_points(points, "points", InvalidInputError)
        step = max(1, (_BLOCK << 6) // len(self.offsets))
        if p.ndim == 1 or len(p) <= step:
            return (p @ self.normals.T - self.offsets).max(axis=-1)
        # (N, F) at once: 1e5 key points of a dense marking asked numpy for 149 GB.
        return np.concatenate(
            [
                (p[i : i + step] @ self.normals.T - self.offsets).max(axis=1)
                for i in range(0, len(p), step)
            ]
        )

    def contains(self, points: ArrayLike, tol: float = 0.0) -> NDArray[np.bool_]:
        """True where a point [m] is inside or within ``tol`` [m] of every face plane.

        Raises:
            InvalidInputError: Bad points, or ``tol`` is not a finite number.
        """
        return self.plane_distance(points) <= finite_tolerance(tol)

    def signed_distance(self, points: ArrayLike) -> FloatArray:
        r"""Signed Euclidean distance [m] to the hull surface, shape (N,) or ().

        Inside, :math:`-\min_f (o_f - n_f \cdot x)` (exact for a convex polytope). Outside,
        the exact distance to the closest point over all triangles
        (:mod:`vfix.geometry.hull_distance`, meant for set-up and tests, not for the control
        loop).
        """
        from vfix.geometry.hull_distance import min_sq_distance  # compiled: loaded when used

        p = _check_points(points, "points", InvalidInputError)
        flat = np.atleast_2d(p)
        sd = np.atleast_1d(self.plane_distance(flat)).copy()
        out = np.flatnonzero(sd > 0.0)
        if len(out):
            outside = np.ascontiguousarray(flat[out], dtype=np.float64)
            sd[out] = np.sqrt(min_sq_distance(outside, self.vertices, self.triangles))
        return sd.reshape(p.shape[:-1])


#: Largest margin of an inflated hull [m]: far beyond any organ's safety margin, and
#: well below where qhull's half-space arithmetic overflows (~1e150).
MAX_MARGIN_M = 10.0

#: Corners of an offset hull closer than this [x diagonal] are one corner, tried in turn:
#: where more than three planes meet (a finely tessellated piece of a convex
#: decomposition), qhull's half-space intersection returns one corner per triple,
#: 1e-15-1e-8 m apart, and their hull can fail the convexity check. The largest, 1e-4 of
#: the diagonal (5 µm on a 5 cm piece), moves the offset surface by at most that much.
_MERGE_RTOLS = (0.0, 1e-9, 1e-7, 1e-6, 1e-5, 1e-4)


def _merge_close(points: FloatArray, rtol: float) -> FloatArray:
    """Points closer than ``rtol`` x their diagonal merged into their mean."""
    tol = rtol * float(np.linalg.norm(np.ptp(points, axis=0)))
    if tol == 0.0:
        return points
    pairs = scipy.spatial.cKDTree(points).query_pairs(tol, output_type="ndarray")
    if len(pairs) == 0:
        return points
    n = len(points)
    graph = scipy.sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), (n, n))
    _, label = scipy.sparse.csgraph.connected_components(graph, directed=False)
    sums = np.zeros((label.max() + 1, 3))
    np.add.at(sums, label, points)
    return sums / np.bincount(label)[:, None]
