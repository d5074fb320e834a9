"""Geometry primitives: convex hulls and organ shapes (all lengths in metres)."""

from __future__ import annotations

from vfix.geometry.convex_hull import ConvexHull

__all__ = ["ConvexHull"]
