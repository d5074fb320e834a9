"""Geometry: convex hulls and organ shapes (lengths in metres, points float64 (N, 3))."""

from __future__ import annotations

from vfix.geometry.convex_hull import ConvexHull
from vfix.geometry.shapes import (
    Box,
    Capsule,
    ConvexMesh,
    Ellipsoid,
    Shape,
    Sphere,
    quaternion_from_rotation,
    rotation_from_quaternion,
)
from vfix.geometry.triangle_mesh import TriangleMesh

__all__ = [
    "Box",
    "Capsule",
    "ConvexHull",
    "ConvexMesh",
    "Ellipsoid",
    "Shape",
    "Sphere",
    "TriangleMesh",
    "quaternion_from_rotation",
    "rotation_from_quaternion",
]
