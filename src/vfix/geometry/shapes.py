r"""Organ shapes: boxes, spheres, ellipsoids, capsules and convex meshes with a pose.

These model the organs a fixture must cover (the paper's green boxes): the simulation
places them as MuJoCo geoms and :func:`vfix.fixtures.coverage` checks that a fixture
contains their surface. Each shape is a small frozen dataclass with its size in its own
frame ``shape`` and its pose in the robot base frame:

.. math:: p_{base} = R_{base,shape} \, p_{shape} + c_{base}

The pose is a rotation matrix ``R_base_shape`` (3, 3) and ``center_in_base`` (3,) [m]; use
:func:`rotation_from_quaternion` for a (w, x, y, z) quaternion such as MuJoCo's ``xquat``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vfix.errors import InvalidInputError
from vfix.geometry.convex_hull import ConvexHull, finite_tolerance

FloatArray = NDArray[np.float64]

#: Largest entry of :math:`|R^T R - I|` accepted for a rotation matrix.
ORTHONORMAL_TOL = 1e-9
#: Most surface samples one call draws; far beyond any use, it stops absurd requests
#: with a clear error instead of a MemoryError (or numpy's overflow) deep inside.
MAX_SURFACE_SAMPLES = 10_000_000
#: Largest entry of :math:`|R^T R - I|` :func:`quaternion_from_rotation` accepts: looser
#: than ``ORTHONORMAL_TOL`` as the quaternion is normalised (a matrix stored in float32 or
#: printed with 7 digits is still the rotation it was).
QUATERNION_ROTATION_TOL = 1e-6


def sample_triangles(triangles: FloatArray, n: int, rng: np.random.Generator) -> FloatArray:
    """``n`` points uniform over the area of ``triangles`` (T, 3, 3) [m], (n, 3)."""
    tri = triangles
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    f = rng.choice(len(tri), size=n, p=area / area.sum())
    u, v = rng.uniform(size=(2, n))
    flip = u + v > 1.0  # fold the unit square onto the triangle
    u, v = np.where(flip, 1.0 - u, u), np.where(flip, 1.0 - v, v)
    t = tri[f]
    return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])


def _real_array(x: ArrayLike, what: str) -> FloatArray:
    """A float64 copy of ``x``; bool, complex and str arrays raise (they cast silently)."""
    try:
        raw = np.array(x)
        if raw.dtype.kind not in "fiuO":
            raise TypeError(f"dtype {raw.dtype} is not a real number type")
        return raw.astype(np.float64)
    except (TypeError, ValueError) as e:
        raise InvalidInputError(f"{what} must be real numbers: {e}") from e


def _vector(x: ArrayLike, shape: tuple[int, ...], what: str, positive: bool = False) -> FloatArray:
    a = _real_array(x, f"{what} (shape {shape})")  # a copy: callers cannot mutate a shape
    if a.shape != shape or not np.all(np.isfinite(a)):
        raise InvalidInputError(f"{what} must be finite with shape {shape}, got {a!r}.")
    if positive and not np.all(a > 0.0):
        raise InvalidInputError(f"{what} must be > 0 [m], got {a.tolist()}.")
    a.setflags(write=False)
    return a


def rotation_from_quaternion(q_wxyz: ArrayLike) -> FloatArray:
    """Rotation matrix (3, 3) of a quaternion (w, x, y, z); it is normalised first.

    Raises:
        InvalidInputError: Not 4 finite numbers, or zero norm.
    """
    q = _vector(q_wxyz, (4,), "quaternion (w, x, y, z)")
    with np.errstate(over="ignore"):
        norm = float(np.linalg.norm(q))
    if norm == np.inf:  # |q|^2 overflowed (q / inf = 0 gave the identity): scale first
        q = q / np.abs(q).max()
        norm = float(np.linalg.norm(q))
    if norm < 1e-12:
        raise InvalidInputError("quaternion has zero norm; pass (1, 0, 0, 0) for identity.")
    w, x, y, z = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_from_rotation(R: ArrayLike) -> FloatArray:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (3, 3) (Shepperd's
    method: the largest of the four diagonal combinations keeps it well conditioned).

    Raises:
        InvalidInputError: ``R`` is not finite real (3, 3), not orthonormal within
            ``QUATERNION_ROTATION_TOL``, or a reflection (determinant -1).
    """
    m = _vector(R, (3, 3), "R")
    # A reflection or a scaled matrix has no quaternion: Shepperd's formulas would still
    # return one (the identity for diag(1, 1, -1)), i.e. a silently wrong orientation.
    err = float(np.abs(m.T @ m - np.eye(3)).max())
    det = float(np.linalg.det(m))
    if err > QUATERNION_ROTATION_TOL or det < 0.0:
        raise InvalidInputError(
            f"R must be a rotation matrix (|R^T R - I| = {err:.2e}, tolerance "
            f"{QUATERNION_ROTATION_TOL:g}; det = {det:.3f}, must be +1); re-orthonormalise "
            "it, or fix a flipped axis of a left-handed frame."
        )
    trace = np.trace(m)
    candidates = (trace, m[0, 0], m[1, 1], m[2, 2])
    k = int(np.argmax(candidates))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + trace)
        q = [s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4]
    q = np.array(q) / np.linalg.norm(q)
    return -q if q[0] < 0 else q


def _unit_vectors(n: int, rng: np.random.Generator) -> FloatArray:
    u = rng.normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


@dataclass(frozen=True, eq=False)
class Shape:
    """Base of the organ shapes: pose, frame changes, sampling and distance dispatch.

    Attributes:
        center_in_base: (3,) origin of the shape frame in the base frame [m].
        R_base_shape: (3, 3) rotation from the shape frame to the base frame (orthonormal,
            determinant +1, checked to ``ORTHONORMAL_TOL``).
    """

    center_in_base: FloatArray = field(default_factory=lambda: np.zeros(3), kw_only=True)
    R_base_shape: FloatArray = field(default_factory=lambda: np.eye(3), kw_only=True)

    def __post_init__(self) -> None:
        c = _vector(self.center_in_base, (3,), "center_in_base")
        R = _vector(self.R_base_shape, (3, 3), "R_base_shape")
        err = float(np.abs(R.T @ R - np.eye(3)).max())
        if err > ORTHONORMAL_TOL or np.linalg.det(R) < 0.0:
            raise InvalidInputError(
                f"R_base_shape must be a rotation (|R^T R - I| = {err:.2e}, det = "
                f"{np.linalg.det(R):.3f}); re-orthonormalise it or build it from a quaternion."
            )
        object.__setattr__(self, "center_in_base", c)
        object.__setattr__(self, "R_base_shape", R)

    def to_shape(self, points_in_base: ArrayLike) -> FloatArray:
        """Points (N, 3) or (3,) [m] from the base frame to the shape frame."""
        p = _real_array(points_in_base, "points")
        if p.shape[-1:] != (3,) or p.ndim > 2 or not np.all(np.isfinite(p)):
            raise InvalidInputError(f"points must be finite, shape (N, 3) or (3,), got {p.shape}.")
        return (p - self.center_in_base) @ self.R_base_shape

    def to_base(self, points_in_shape: ArrayLike) -> FloatArray:
        """Points (N, 3) [m] from the shape frame to the base frame."""
        return np.asarray(points_in_shape, dtype=np.float64) @ self.R_base_shape.T + (
            self.center_in_base
        )

    def signed_distance(self, points_in_base: ArrayLike) -> FloatArray:
        """Signed distance [m] to the surface, negative inside; shape (N,) or ()."""
        return self._sd(self.to_shape(points_in_base))

    def contains(self, points_in_base: ArrayLike, tol: float = 0.0) -> NDArray[np.bool_]:
        """True where a point [m] is inside the shape or within ``tol`` [m] of it.

        Raises:
            InvalidInputError: Bad points, or ``tol`` is not a finite number.
        """
        return self.signed_distance(points_in_base) <= finite_tolerance(tol)

    def sample_surface(self, n: int, rng: np.random.Generator) -> FloatArray:
        """``n`` surface points (n, 3) in the base frame [m], roughly uniform in area.

        Raises:
            InvalidInputError: ``n`` is not an int in [1, ``MAX_SURFACE_SAMPLES``] or ``rng``
                not a numpy Generator.
        """
        if (
            isinstance(n, bool)
            or not isinstance(n, int | np.integer)
            or not 1 <= n <= MAX_SURFACE_SAMPLES
        ):
            raise InvalidInputError(f"n must be an int in [1, {MAX_SURFACE_SAMPLES}], got {n!r}.")
        if not isinstance(rng, np.random.Generator):
            raise InvalidInputError("rng must be a numpy Generator: np.random.default_rng(seed).")
        return self.to_base(self._sample(int(n), rng))

    @property
    def bounding_radius(self) -> float:
        """Radius [m] of a sphere about ``center_in_base`` that holds the shape."""
        raise NotImplementedError

    def _sd(self, p: FloatArray) -> FloatArray:
        raise NotImplementedError

    def _sample(self, n: int, rng: np.random.Generator) -> FloatArray:
        raise NotImplementedError


@dataclass(frozen=True, eq=False)
class Box(Shape):
    r"""Axis-aligned box in its frame, :math:`|x_i| \le h_i`. ``half_extents`` (3,) [m]."""

    half_extents: FloatArray

    def __post_init__(self) -> None:
        super().__post_init__()
        h = _vector(self.half_extents, (3,), "half_extents", positive=True)
        object.__setattr__(self, "half_extents", h)

    @property
    def bounding_radius(self) -> float:
        r"""Half the diagonal, :math:`\lVert h \rVert` [m]."""
        return float(np.linalg.norm(self.half_extents))

    def _sd(self, p: FloatArray) -> FloatArray:
        # Exact: length of the outside excess, or minus the depth to the nearest face.
        q = np.abs(p) - self.half_extents
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
        return outside + np.minimum(q.max(axis=-1), 0.0)

    def _sample(self, n: int, rng: np.random.Generator) -> FloatArray:
        h = self.half_extents
        area = np.array([h[1] * h[2], h[0] * h[2], h[0] * h[1]])  # faces normal to x, y, z
        axis = rng.choice(3, size=n, p=area / area.sum())
        p = rng.uniform(-1.0, 1.0, size=(n, 3)) * h
        p[np.arange(n), axis] = rng.choice([-1.0, 1.0], size=n) * h[axis]
        return p


@dataclass(frozen=True, eq=False)
class Sphere(Shape):
    """Sphere of ``radius`` [m] about the frame origin."""

    radius: float

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "radius", float(_vector(self.radius, (), "radius", True)))

    @property
    def bounding_radius(self) -> float:
        """The radius [m]."""
        return self.radius

    def _sd(self, p: FloatArray) -> FloatArray:
        return np.linalg.norm(p, axis=-1) - self.radius

    def _sample(self, n: int, rng: np.random.Generator) -> FloatArray:
        return self.radius * _unit_vectors(n, rng)


@dataclass(frozen=True, eq=False)
class Ellipsoid(Shape):
    r"""Ellipsoid :math:`\sum_i (x_i / r_i)^2 \le 1`, ``radii`` (3,) [m].

    :meth:`signed_distance` is an approximation: with :math:`k_0 = |x / r|` and
    :math:`k_1 = |x / r^2|` it returns :math:`k_0 (k_0 - 1) / k_1`, whose sign is exact,
    which is exact for a sphere and first-order exact at the surface; far from the surface
    of an eccentric ellipsoid the magnitude can be off by tens of percent.
    """

    radii: FloatArray

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "radii", _vector(self.radii, (3,), "radii", positive=True))

    @property
    def bounding_radius(self) -> float:
        """The largest semi-axis [m]."""
        return float(self.radii.max())

    def _sd(self, p: FloatArray) -> FloatArray:
        k0 = np.linalg.norm(p / self.radii, axis=-1)
        k1 = np.linalg.norm(p / self.radii**2, axis=-1)
        centre = k1 == 0.0  # the centre is min(r) deep
        d = k0 * (k0 - 1.0) / np.where(centre, 1.0, k1)
        return np.where(centre, -self.radii.min(), d)

    def _sample(self, n: int, rng: np.random.Generator) -> FloatArray:
        # Map the unit sphere by diag(r) and keep a point with probability proportional to
        # the area stretch |diag(r)^-1 u| (times det r): uniform in area on the ellipsoid.
        out: list[FloatArray] = []
        w_max = 1.0 / self.radii.min()
        while sum(len(o) for o in out) < n:
            u = _unit_vectors(2 * n, rng)
            w = np.linalg.norm(u / self.radii, axis=1)
            out.append(u[rng.uniform(0.0, w_max, size=len(u)) < w] * self.radii)
        return np.concatenate(out)[:n]


@dataclass(frozen=True, eq=False)
class Capsule(Shape):
    """Points within ``radius`` [m] of the segment from z = -half_length to +half_length [m]."""

    radius: float
    half_length: float

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "radius", float(_vector(self.radius, (), "radius", True)))
        hl = float(_vector(self.half_length, (), "half_length"))
        if hl < 0.0:
            raise InvalidInputError(f"half_length must be >= 0 [m], got {hl}.")
        object.__setattr__(self, "half_length", hl)

    @property
    def bounding_radius(self) -> float:
        """Radius plus half-length [m]."""
        return self.radius + self.half_length

    def _sd(self, p: FloatArray) -> FloatArray:
        z = np.clip(p[..., 2], -self.half_length, self.half_length)
        axis = np.stack([np.zeros_like(z), np.zeros_like(z), z], axis=-1)
        return np.linalg.norm(p - axis, axis=-1) - self.radius

    def _sample(self, n: int, rng: np.random.Generator) -> FloatArray:
        r, h = self.radius, self.half_length
        p = r * _unit_vectors(n, rng)
        on_side = rng.uniform(size=n) < (4 * np.pi * r * h) / (4 * np.pi * r * h + 4 * np.pi * r**2)
        p[on_side, :2] /= np.linalg.norm(p[on_side, :2], axis=1, keepdims=True) / r
        p[on_side, 2] = rng.uniform(-h, h, size=int(on_side.sum()))
        p[~on_side, 2] += np.sign(p[~on_side, 2]) * h  # hemispheres moved to the ends
        return p


@dataclass(frozen=True, eq=False)
class ConvexMesh(Shape):
    """Convex hull of ``vertices`` (N, 3) given in the shape frame [m] (exact distances).

    Raises:
        DegenerateHullError: The vertices span no 3-D volume.
    """

    vertices: FloatArray
    hull: ConvexHull = field(init=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        v = _real_array(self.vertices, "vertices")
        if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
            raise InvalidInputError(f"vertices must be finite with shape (N, 3), got {v.shape}.")
        hull = ConvexHull.from_points(v)
        object.__setattr__(self, "hull", hull)
        object.__setattr__(self, "vertices", hull.vertices)

    @property
    def bounding_radius(self) -> float:
        """Distance of the farthest hull vertex from the frame origin [m]."""
        return float(np.linalg.norm(self.vertices, axis=1).max())

    def _sd(self, p: FloatArray) -> FloatArray:
        return self.hull.signed_distance(p)

    def _sample(self, n: int, rng: np.random.Generator) -> FloatArray:
        return sample_triangles(self.hull.vertices[self.hull.triangles], n, rng)
