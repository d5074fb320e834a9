r"""A non-convex organ: a closed triangle mesh with a pose (from STL/OBJ/PLY or arrays).

The mesh is checked when it is built, because everything downstream (coverage, the
decomposition into convex fixtures, the judge) assumes it encloses a volume:

* finite vertices, at least 4 faces, face indices in range (:class:`DegenerateMeshError`);
* watertight: every edge is shared by exactly two faces that traverse it in opposite
  directions (:class:`MeshNotWatertightError`, with the number of open or inconsistent
  edges); vertices equal to the last bit are merged first (STL stores each face's own);
* a volume of at least :data:`MIN_VOLUME_M3` (:class:`DegenerateMeshError`); faces are
  turned outward when the signed volume :math:`\frac16 \sum_f a \cdot (b \times c)` is
  negative.

Distances are exact (:mod:`vfix.geometry.mesh_kernels`): the nearest face, signed by the
generalised winding number. Files are read with trimesh (imported only here, on use).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vfix._numbers import is_finite_real
from vfix.errors import (
    DegenerateMeshError,
    InvalidInputError,
    MeshFileError,
    MeshNotWatertightError,
)
from vfix.geometry.shapes import Shape, _real_array, sample_triangles

FloatArray = NDArray[np.float64]

#: Smallest enclosed volume accepted [m^3] (1 mm^3): an organ is far larger.
MIN_VOLUME_M3 = 1e-9
#: Fewest faces of a closed mesh (a tetrahedron).
MIN_FACES = 4
#: Mesh formats read from files (trimesh's loaders).
MESH_FORMATS = ("obj", "off", "ply", "stl")


def _signed_volume(v: FloatArray, f: NDArray[np.int64]) -> float:
    t = v[f]
    return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6.0)


def _check_closed(f: NDArray[np.int64], what: str) -> None:
    """Raise unless every undirected edge has exactly two faces, in opposite directions."""
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    keys = np.sort(directed, axis=1)
    _, counts = np.unique(keys, axis=0, return_counts=True)
    open_edges = int(np.sum(counts != 2))
    _, dir_counts = np.unique(directed, axis=0, return_counts=True)
    flipped = int(np.sum(dir_counts > 1))
    if open_edges or flipped:
        raise MeshNotWatertightError(
            f"{what} is not watertight: {open_edges} edge(s) not shared by exactly two faces, "
            f"{flipped} traversed twice in the same direction (inconsistent winding). Close "
            "the holes and fix the winding (e.g. trimesh.repair.fill_holes and fix_normals, "
            "or remesh the segmentation with a closed surface such as marching cubes)."
        )


@dataclass(frozen=True, eq=False)
class TriangleMesh(Shape):
    """A closed triangle mesh, vertices ``vertices`` (V, 3) [m] in the shape frame and
    outward ``faces`` (F, 3); may be non-convex.

    Raises:
        DegenerateMeshError: NaN/inf vertices, bad indices, fewer than 4 faces, or a volume
            below :data:`MIN_VOLUME_M3`.
        MeshNotWatertightError: Open or inconsistently wound edges.
    """

    vertices: FloatArray
    faces: NDArray[np.int64]
    name: str = "mesh"
    source_file: str | None = None
    source_scale: float = 1.0
    normals: FloatArray = field(init=False, repr=False)
    volume_m3: float = field(init=False)
    area_m2: float = field(init=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        what = f"mesh {self.name!r}"
        v = _real_array(self.vertices, f"{what} vertices")
        if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
            raise DegenerateMeshError(
                f"{what}: vertices must be finite (V, 3) [m], got shape {v.shape} "
                f"({int(np.sum(~np.isfinite(v)))} non-finite values); remove NaN/inf vertices."
            )
        f = np.asarray(self.faces)
        if f.ndim != 2 or f.shape[1] != 3 or f.dtype.kind not in "iu":
            raise DegenerateMeshError(f"{what}: faces must be integer (F, 3), got {f.shape}.")
        f = f.astype(np.int64)
        if len(f) < MIN_FACES or f.min() < 0 or f.max() >= len(v):
            raise DegenerateMeshError(
                f"{what}: {len(f)} faces with indices in [{f.min(initial=0)}, "
                f"{f.max(initial=0)}] for {len(v)} vertices; a closed mesh needs >= {MIN_FACES} "
                "faces indexing existing vertices."
            )
        v, inverse = np.unique(v, axis=0, return_inverse=True)  # STL repeats corners per face
        f = inverse.reshape(-1)[f]
        f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])]
        _check_closed(f, what)
        volume = _signed_volume(v, f)
        if abs(volume) < MIN_VOLUME_M3:
            raise DegenerateMeshError(
                f"{what} encloses {abs(volume):.3g} m^3 (< {MIN_VOLUME_M3:g} m^3): flat or "
                "collapsed. Check the units (metres) and that the surface is not a sheet."
            )
        if volume < 0.0:
            f = f[:, ::-1].copy()
        t = v[f]
        n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        area = np.linalg.norm(n, axis=1)
        normals = n / np.where(area > 0.0, area, 1.0)[:, None]
        for name, value in (("vertices", v), ("faces", np.ascontiguousarray(f)),
                            ("normals", normals)):  # fmt: skip
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "volume_m3", abs(volume))
        object.__setattr__(self, "area_m2", float(area.sum() / 2.0))

    @classmethod
    def from_file(
        cls,
        path: str | os.PathLike[str],
        *,
        scale: float = 1.0,
        center_in_base: ArrayLike = (0.0, 0.0, 0.0),
        R_base_shape: ArrayLike | None = None,
    ) -> TriangleMesh:
        """Read an STL, OBJ, PLY or OFF file (through trimesh) as the organ's surface.

        Args:
            path: The mesh file; its vertices are in the shape frame.
            scale: Factor applied to the file's coordinates to get metres (0.001 for mm).
            center_in_base: Origin of the shape frame in the base frame [m].
            R_base_shape: Rotation shape -> base (identity by default).

        Raises:
            InvalidInputError: ``scale`` is not a finite number > 0.
            MeshFileError: Missing or unreadable file, or an unknown format.
            MeshNotWatertightError, DegenerateMeshError: See the class.
        """
        # A negative scale would mirror the organ (a left kidney becomes a right one).
        if not (is_finite_real(scale) and scale > 0):
            raise InvalidInputError(
                f"mesh scale must be a finite number > 0 (file units to m, 0.001 for mm), "
                f"got {scale!r}"
            )
        p = Path(path)
        if not p.is_file():
            what = "is a directory, not a file" if p.is_dir() else "does not exist"
            raise MeshFileError(f"mesh file {str(p)!r} {what}; check the path.")
        suffix = p.suffix.lower().lstrip(".")
        if suffix not in MESH_FORMATS:
            raise MeshFileError(
                f"mesh file {str(p)!r}: unknown format {suffix!r}; convert it to one of "
                f"{list(MESH_FORMATS)}."
            )
        import trimesh

        try:
            loaded = trimesh.load(str(p), force="mesh", process=False)
            v, f = np.asarray(loaded.vertices, float), np.asarray(loaded.faces, np.int64)
        except Exception as e:  # trimesh raises many kinds on corrupt files
            raise MeshFileError(f"cannot read mesh file {str(p)!r}: {e}; re-export it.") from e
        if v.size == 0 or f.size == 0:
            raise DegenerateMeshError(
                f"mesh file {str(p)!r} holds no triangles ({len(v)} vertices, {len(f)} faces);"
                " export the organ's closed surface."
            )
        kwargs = {} if R_base_shape is None else {"R_base_shape": R_base_shape}
        return cls(v * float(scale), f, name=p.stem, source_file=str(p), source_scale=float(scale),
                   center_in_base=center_in_base, **kwargs)  # fmt: skip

    @property
    def bounding_radius(self) -> float:
        """Distance of the farthest vertex from the frame origin [m]."""
        return float(np.linalg.norm(self.vertices, axis=1).max())

    @property
    def hull_volume_m3(self) -> float:
        """Volume of the mesh's convex hull [m^3] (the paper's single fixture, uninflated)."""
        from vfix.geometry.convex_hull import ConvexHull

        h = ConvexHull.from_points(self.vertices)
        return abs(_signed_volume(h.vertices, h.triangles))

    def capsule_distance(self, p0_in_base: ArrayLike, p1_in_base: ArrayLike, radius: float):
        """Distance [m] from a capsule (axis p0-p1 [m], ``radius`` [m]) to the organ's
        surface, minus the radius; negative when it touches or an end point is inside
        (the depth is then not exact: -radius at least).
        """
        from vfix.geometry.mesh_kernels import segment_distance

        a, b = self.to_shape(np.vstack([p0_in_base, p1_in_base]))
        d = segment_distance(a, b, self.vertices, self.faces, self.normals) - float(radius)
        if self._sd(np.vstack([a, b])).min() < 0.0:
            return min(d, -float(radius))
        return d

    def contains(self, points_in_base: ArrayLike, tol: float = 0.0) -> NDArray[np.bool_]:
        """True where a point [m] is inside the mesh (winding number > 1/2) or within
        ``tol`` [m] of it.
        """
        from vfix.geometry.mesh_kernels import winding_numbers

        if tol != 0.0:
            return super().contains(points_in_base, tol)
        p = self.to_shape(points_in_base)
        flat = np.ascontiguousarray(p.reshape(-1, 3))
        return (winding_numbers(flat, self.vertices, self.faces) > 0.5).reshape(p.shape[:-1])

    def _sd(self, p: FloatArray) -> FloatArray:
        from vfix.geometry.mesh_kernels import signed_distances

        flat = np.ascontiguousarray(p.reshape(-1, 3))
        return signed_distances(flat, self.vertices, self.faces).reshape(p.shape[:-1])

    def _sample(self, n: int, rng: np.random.Generator) -> FloatArray:
        return sample_triangles(self.vertices[self.faces], n, rng)
