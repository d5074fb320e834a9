r"""Exact distances to a closed triangle mesh (compiled): the reference for non-convex organs.

* Unsigned distance: the smallest point-triangle (:func:`point_triangle`) or
  segment-triangle (:func:`segment_triangle`) distance over every face; exact, no
  acceleration structure (the meshes here have ~10^3 faces).
* Sign: the generalised winding number :math:`w(p) = \frac{1}{4\pi}\sum_f \Omega_f(p)`
  with the solid angle of each triangle seen from :math:`p` (van Oosterom and Strackee,
  IEEE TBME 1983), with :math:`a, b, c` the corners relative to :math:`p`:

  .. math:: \tan\frac{\Omega}{2} = \frac{a \cdot (b \times c)}
      {|a||b||c| + (a \cdot b)|c| + (a \cdot c)|b| + (b \cdot c)|a|}

  :math:`w` is 1 inside a closed outward-oriented surface and 0 outside, robustly (it is
  off by far less than 1/2 unless the point is on the surface, where the distance is ~0).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from vfix.geometry.closest_points import point_triangle, segment_triangle


@njit(cache=True)
def _corner(V, i):  # pragma: no cover  (compiled)
    return (V[i, 0], V[i, 1], V[i, 2])


@njit(cache=True)
def winding_numbers(points, V, F):  # pragma: no cover  (compiled)
    """Generalised winding number of each point (P, 3) w.r.t. the mesh (V, F); (P,)."""
    out = np.zeros(points.shape[0])
    for i in range(points.shape[0]):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        total = 0.0
        for f in range(F.shape[0]):
            ax, ay, az = V[F[f, 0], 0] - px, V[F[f, 0], 1] - py, V[F[f, 0], 2] - pz
            bx, by, bz = V[F[f, 1], 0] - px, V[F[f, 1], 1] - py, V[F[f, 1], 2] - pz
            cx, cy, cz = V[F[f, 2], 0] - px, V[F[f, 2], 1] - py, V[F[f, 2], 2] - pz
            la = math.sqrt(ax * ax + ay * ay + az * az)
            lb = math.sqrt(bx * bx + by * by + bz * bz)
            lc = math.sqrt(cx * cx + cy * cy + cz * cz)
            det = ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)
            den = (
                la * lb * lc
                + (ax * bx + ay * by + az * bz) * lc
                + (ax * cx + ay * cy + az * cz) * lb
                + (bx * cx + by * cy + bz * cz) * la
            )
            total += 2.0 * math.atan2(det, den)
        out[i] = total / (4.0 * math.pi)
    return out


@njit(cache=True)
def signed_distances(points, V, F):  # pragma: no cover  (compiled)
    """Exact signed distance [m] of each point (P, 3) to the closed mesh, negative inside."""
    inside = winding_numbers(points, V, F) > 0.5
    out = np.empty(points.shape[0])
    for i in range(points.shape[0]):
        p = (points[i, 0], points[i, 1], points[i, 2])
        best = math.inf
        for f in range(F.shape[0]):
            d2 = point_triangle(p, _corner(V, F[f, 0]), _corner(V, F[f, 1]), _corner(V, F[f, 2]))[0]
            best = min(best, d2)
        out[i] = -math.sqrt(best) if inside[i] else math.sqrt(best)
    return out


@njit(cache=True)
def segment_distance(p0, p1, V, F, normals):  # pragma: no cover  (compiled)
    """Exact distance [m] between the segment p0-p1 and the mesh's surface (>= 0; 0 when
    the segment crosses it). ``normals`` (F, 3): unit face normals.
    """
    a0 = (p0[0], p0[1], p0[2])
    a1 = (p1[0], p1[1], p1[2])
    best = math.inf
    for f in range(F.shape[0]):
        n = (normals[f, 0], normals[f, 1], normals[f, 2])
        d2 = segment_triangle(
            a0, a1, _corner(V, F[f, 0]), _corner(V, F[f, 1]), _corner(V, F[f, 2]), n
        )[0]
        best = min(best, d2)
    return math.sqrt(best)
