r"""The thinnest wall of a closed triangle mesh: the least inward normal chord.

For each face :math:`f` (unit outward normal :math:`n_f`, centroid :math:`g_f`) the ray
:math:`g_f - t\,n_f`, :math:`t > 0`, starts on the surface and runs into the solid; the
first other face it meets (exact Möller-Trumbore intersection, edges and vertices
included) is where it leaves, at :math:`t_f`. The segment from :math:`g_f` to the exit
lies in the solid and ends on its surface on both sides, so :math:`t_f` is the organ's
thickness behind :math:`g_f`, measured across the wall. :func:`least_normal_chord`
returns :math:`\min_f t_f`.

Why this does not overestimate a wall: a wall is two pieces of surface facing each
other, distance :math:`w` apart, and every face of one side shoots its ray across to the
other side, so some :math:`t_f` is at most :math:`w` (equal for plane-parallel sides,
e.g. an L-shaped plate of 1 mm walls gives 1 mm exactly); near a sharp edge the ray
leaves through the adjacent face, which only makes the minimum smaller (conservative).
A convex piece's chords are at most its width along each face normal, which the
caller also takes (the hull's); both can exceed a polytope's least width where that is
between two edges (a regular tetrahedron: its height, 1.15 times the edge-to-edge
width; a flat one up to about 2 times).

The search keeps the best chord so far and, with the faces sorted by their lowest
:math:`x`, tests only faces whose bounding box meets that of the ray's segment up to it:
thin walls prune hard, and a fat organ costs at most all face pairs.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray


def least_normal_chord(
    vertices: NDArray[np.float64],
    faces: NDArray[np.int64],
    normals: NDArray[np.float64],
    upper_m: float,
) -> float:
    """Least inward normal chord over the faces (module docstring) [m], at most
    ``upper_m`` (returned when no chord is shorter).

    Args:
        vertices: (V, 3) vertices [m] of a closed mesh.
        faces: (F, 3) outward-wound faces.
        normals: (F, 3) unit outward normals (zero for a face of no area: skipped).
        upper_m: A known upper bound, e.g. the convex hull's width [m].
    """
    tri = np.ascontiguousarray(vertices[faces], dtype=np.float64)
    lo = tri.min(axis=1)
    order = np.argsort(lo[:, 0], kind="stable")
    tri, normals, lo = tri[order], np.ascontiguousarray(normals[order]), lo[order]
    hi = tri.max(axis=1)
    return float(_least_chord(tri, normals, lo, hi, float(upper_m)))


@njit(cache=True)
def _least_chord(tri, normals, lo, hi, best):  # pragma: no cover  (compiled)
    n = tri.shape[0]
    lo_x = lo[:, 0].copy()
    for f in range(n):
        dx, dy, dz = -normals[f, 0], -normals[f, 1], -normals[f, 2]
        if dx == 0.0 and dy == 0.0 and dz == 0.0:
            continue
        ox = (tri[f, 0, 0] + tri[f, 1, 0] + tri[f, 2, 0]) / 3.0
        oy = (tri[f, 0, 1] + tri[f, 1, 1] + tri[f, 2, 1]) / 3.0
        oz = (tri[f, 0, 2] + tri[f, 1, 2] + tri[f, 2, 2]) / 3.0
        # an exit nearer than best is on the segment from the origin to best along the
        # ray: only faces whose box meets the segment's can hold it (sorted by lowest x)
        ex, ey, ez = ox + best * dx, oy + best * dy, oz + best * dz
        x0, x1 = min(ox, ex), max(ox, ex)
        y0, y1 = min(oy, ey), max(oy, ey)
        z0, z1 = min(oz, ez), max(oz, ez)
        stop = np.searchsorted(lo_x, x1, side="right")
        for g in range(stop):
            if g == f:
                continue
            if hi[g, 0] < x0 or lo[g, 1] > y1 or hi[g, 1] < y0 or lo[g, 2] > z1 or hi[g, 2] < z0:
                continue
            ax, ay, az = tri[g, 0, 0], tri[g, 0, 1], tri[g, 0, 2]
            e1x, e1y, e1z = tri[g, 1, 0] - ax, tri[g, 1, 1] - ay, tri[g, 1, 2] - az
            e2x, e2y, e2z = tri[g, 2, 0] - ax, tri[g, 2, 1] - ay, tri[g, 2, 2] - az
            px, py, pz = dy * e2z - dz * e2y, dz * e2x - dx * e2z, dx * e2y - dy * e2x
            det = e1x * px + e1y * py + e1z * pz
            if det == 0.0:  # the ray runs in the face's plane: it leaves elsewhere
                continue
            inv = 1.0 / det
            sx, sy, sz = ox - ax, oy - ay, oz - az
            u = (sx * px + sy * py + sz * pz) * inv
            if u < 0.0 or u > 1.0:
                continue
            qx, qy, qz = sy * e1z - sz * e1y, sz * e1x - sx * e1z, sx * e1y - sy * e1x
            v = (dx * qx + dy * qy + dz * qz) * inv
            if v < 0.0 or u + v > 1.0:
                continue
            t = (e2x * qx + e2y * qy + e2z * qz) * inv
            if 0.0 < t < best:
                best = t
    return best
