"""The paper's traversal: every segment against every face of every fixture, one numba call.

For the axis :math:`S = [a, b]` of a capsule of radius :math:`r` and a fixture :math:`P`
with triangles :math:`T_f`,

.. math:: d_{axis}(S, P) = \\min_f d(S, T_f), \\qquad d = d_{axis} - r,

where :math:`d(S, T_f)` is the smallest of the five candidates of Figure 5 or zero when
the segment crosses the face (:func:`~vfix.geometry.closest_points.segment_triangle`).
If the axis touches or enters :math:`P` (distance below :data:`CONTACT_DISTANCE`, or an
endpoint strictly inside every face plane) the signed distance is
:math:`-\\delta - r` with the separating-axis depth :math:`\\delta` of ``penetration.py``.

The per-pair helpers here (:func:`full_search`, :func:`write_separated`,
:func:`solve_pair`) are shared with the tracker, so both backends produce bit-identical
answers whenever they pick the same closest face.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from vfix.distance.penetration import most_aligned_face, segment_depth
from vfix.geometry.closest_points import TRI_FACE, TRI_VERTEX_A, segment_triangle

#: Axis distance [m] at or below which a pair counts as in contact (penetration branch).
CONTACT_DISTANCE = 1e-12
CONTACT_D2 = CONTACT_DISTANCE * CONTACT_DISTANCE

#: Result feature types (also :class:`vfix.distance.closest_pairs.FeatureType`).
FACE, EDGE, VERTEX, PENETRATING = 0, 1, 2, 3


@njit(cache=True)
def inputs_ok(seg, radii):
    """True if every coordinate is finite and every radius finite and >= 0."""
    for i in range(seg.shape[0]):
        for j in range(2):
            for k in range(3):
                if not math.isfinite(seg[i, j, k]):
                    return False
        if not (radii[i] >= 0.0 and math.isfinite(radii[i])):
            return False
    return True


@njit(cache=True)
def triangle_distance(a, b, f, V, tri, nrm):
    """:func:`segment_triangle` of segment ``[a, b]`` and global face ``f``."""
    i, j, k = tri[f, 0], tri[f, 1], tri[f, 2]
    return segment_triangle(
        a,
        b,
        (V[i, 0], V[i, 1], V[i, 2]),
        (V[j, 0], V[j, 1], V[j, 2]),
        (V[k, 0], V[k, 1], V[k, 2]),
        (nrm[f, 0], nrm[f, 1], nrm[f, 2]),
    )


@njit(cache=True)
def full_search(a, b, m, V, tri, nrm, off, face_ptr):
    """Closest face of fixture ``m`` to segment ``[a, b]`` over all its faces.

    Returns:
        ``(d2, s, x, face, feat, height)``: squared axis distance [m^2], segment parameter,
        witness on the fixture, global face, its local feature code, and
        :math:`\\max_f n_f \\cdot a - o_f` [m] (negative iff ``a`` is strictly inside).
    """
    best = math.inf
    bs = 0.0
    bx = (0.0, 0.0, 0.0)
    bf = face_ptr[m]
    bfeat = TRI_FACE
    height = -math.inf
    for f in range(face_ptr[m], face_ptr[m + 1]):
        d2, s, x, feat = triangle_distance(a, b, f, V, tri, nrm)
        if d2 < best:
            best, bs, bx, bf, bfeat = d2, s, x, f, feat
        h = nrm[f, 0] * a[0] + nrm[f, 1] * a[1] + nrm[f, 2] * a[2] - off[f]
        height = max(height, h)
    return best, bs, bx, bf, bfeat, height


@njit(cache=True)
def global_feature(f, feat, tri, face_edges):
    """Map face ``f`` + local feature code to ``(type, global index)``."""
    if feat == TRI_FACE:
        return FACE, f
    if feat < TRI_VERTEX_A:
        return EDGE, face_edges[f, feat - 1]
    return VERTEX, tri[f, feat - TRI_VERTEX_A]


@njit(cache=True)
def local_index(gtype, g, m, vert_ptr, face_ptr, edge_ptr):
    """Global feature index -> index local to fixture ``m``."""
    if gtype == EDGE:
        return g - edge_ptr[m]
    if gtype == VERTEX:
        return g - vert_ptr[m]
    return g - face_ptr[m]


@njit(cache=True)
def write_separated(i, m, a, b, r, d2, s, x, gtype, g, n, out):
    """Write a separated pair: ``n`` is the unit normal from the capsule to the fixture."""
    dist, p_seg, p_fix, normal, ftype, findex, vert_ptr, face_ptr, edge_ptr = out
    dist[i, m] = math.sqrt(d2) - r
    for k in range(3):
        p_seg[i, m, k] = a[k] + s * (b[k] - a[k])
        p_fix[i, m, k] = x[k]
        normal[i, m, k] = n[k]
    ftype[i, m] = gtype
    findex[i, m] = local_index(gtype, g, m, vert_ptr, face_ptr, edge_ptr)


@njit(cache=True)
def separated_normal(a, b, s, x, d2, gtype, g, nrm):
    """Normal capsule -> fixture: exact ``-n_f`` on a face, else the witness direction."""
    if gtype == FACE:
        return (-nrm[g, 0], -nrm[g, 1], -nrm[g, 2])
    inv = 1.0 / math.sqrt(d2)
    return (
        (x[0] - a[0] - s * (b[0] - a[0])) * inv,
        (x[1] - a[1] - s * (b[1] - a[1])) * inv,
        (x[2] - a[2] - s * (b[2] - a[2])) * inv,
    )


@njit(cache=True)
def solve_pair(i, m, a, b, r, geo, out):
    """Full search of pair (i, m), penetration included; writes ``out``.

    Returns:
        ``(type, global index)`` of the closest feature (``PENETRATING, -1`` on contact).
    """
    V, tri, nrm, off, edges, edge_faces, face_edges, vf_ptr, vf_idx = geo[:9]
    vn_ptr, vn_idx, vert_ptr, face_ptr, edge_ptr, centroids = geo[9:]
    d2, s, x, f, feat, height = full_search(a, b, m, V, tri, nrm, off, face_ptr)
    if d2 > CONTACT_D2 and height >= 0.0:
        gtype, g = global_feature(f, feat, tri, face_edges)
        n = separated_normal(a, b, s, x, d2, gtype, g, nrm)
        write_separated(i, m, a, b, r, d2, s, x, gtype, g, n, out)
        return gtype, g
    depth, n_out, s, face = segment_depth(
        a, b, m, V, nrm, off, edges, vn_ptr, vn_idx, face_ptr, edge_ptr, centroids
    )
    if face < 0:
        face = most_aligned_face(n_out, m, nrm, face_ptr)
    dist, p_seg, p_fix, normal, ftype, findex = out[:6]
    dist[i, m] = -depth - r
    for k in range(3):
        p = a[k] + s * (b[k] - a[k])
        p_seg[i, m, k] = p
        p_fix[i, m, k] = p + depth * n_out[k]  # q = p + d_axis * normal, d_axis = -depth
        normal[i, m, k] = -n_out[k]
    ftype[i, m] = PENETRATING
    findex[i, m] = face - face_ptr[m]
    return PENETRATING, -1


@njit(cache=True)
def brute_kernel(seg, radii, geo, out):
    """All (S, M) pairs by full search. Returns the number of pairs computed (S M)."""
    n_fix = geo[11].shape[0] - 1
    for i in range(seg.shape[0]):
        a = (seg[i, 0, 0], seg[i, 0, 1], seg[i, 0, 2])
        b = (seg[i, 1, 0], seg[i, 1, 1], seg[i, 1, 2])
        for m in range(n_fix):
            solve_pair(i, m, a, b, radii[i], geo, out)
    return seg.shape[0] * n_fix


def empty_outputs(n_seg: int, n_fix: int) -> tuple[np.ndarray, ...]:
    """Preallocated result buffers (distance, p_seg, p_fix, normal, type, index)."""
    return (
        np.zeros((n_seg, n_fix)),
        np.zeros((n_seg, n_fix, 3)),
        np.zeros((n_seg, n_fix, 3)),
        np.zeros((n_seg, n_fix, 3)),
        np.zeros((n_seg, n_fix), dtype=np.int8),
        np.zeros((n_seg, n_fix), dtype=np.int64),
    )
