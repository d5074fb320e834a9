r"""The paper's traversal: every segment against every face of every fixture, one numba call.

For the axis :math:`S = [a, b]` of a capsule of radius :math:`r` and a fixture :math:`P`
with triangles :math:`T_f`,

.. math:: d_{axis}(S, P) = \min_f d(S, T_f), \qquad d = d_{axis} - r,

where :math:`d(S, T_f)` is the smallest of the five candidates of Figure 5 or zero when
the segment crosses the face (:func:`~vfix.geometry.closest_points.segment_triangle`).
If the axis touches or enters :math:`P` (distance below :data:`CONTACT_DISTANCE`, or an
endpoint strictly inside every face plane) the signed distance is
:math:`-\delta - r` with the separating-axis depth :math:`\delta` of ``penetration.py``.

The per-pair helpers here (:func:`full_search`, :func:`write_separated`,
:func:`solve_pair`) are shared with the tracker, so both backends produce bit-identical
answers whenever they pick the same closest face.
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np
from numba import njit

from vfix.distance.packed_fixtures import PackedFixtures, unpack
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
def full_search(a, b, m, V, tri, nrm, off, face_ptr, cull, best):
    r"""Closest face of fixture ``m`` to segment ``[a, b]`` over all its faces.

    With ``cull`` false this is the paper's traversal (every face, five candidates). With
    ``cull`` true two exact tests skip faces (used by the tracker's fallback): a face with
    both endpoints strictly outside its plane cannot beat ``best`` if
    :math:`\min(h_a, h_b)^2 \ge` ``best``; a face with both endpoints on or behind its
    plane cannot hold the closest point of a separated segment (the outward normal
    :math:`p - x` lies in the normal cone of the closest feature, so some face of that
    feature has :math:`p` strictly outside). Penetration is still detected: a crossing
    face has endpoints on both sides, and ``height`` covers a segment fully inside.

    Args:
        best: Initial bound on the squared distance [m^2] (``inf`` for none); only faces
            strictly closer replace it.

    Returns:
        ``(d2, s, x, face, feat, height)``: squared axis distance [m^2] (``best`` and face
        -1 if nothing beat the bound), segment parameter, witness on the fixture, global
        face, its local feature code, and :math:`\max_f n_f \cdot a - o_f` [m] (negative
        iff ``a`` is strictly inside).
    """
    bs = 0.0
    bx = (0.0, 0.0, 0.0)
    bf = -1
    bfeat = TRI_FACE
    height = -math.inf
    for f in range(face_ptr[m], face_ptr[m + 1]):
        ha = nrm[f, 0] * a[0] + nrm[f, 1] * a[1] + nrm[f, 2] * a[2] - off[f]
        height = max(height, ha)
        if cull:
            hb = nrm[f, 0] * b[0] + nrm[f, 1] * b[1] + nrm[f, 2] * b[2] - off[f]
            if ha <= 0.0 and hb <= 0.0:
                continue
            if ha > 0.0 and hb > 0.0 and min(ha, hb) ** 2 >= best:
                continue
        d2, s, x, feat = triangle_distance(a, b, f, V, tri, nrm)
        if d2 < best:
            best, bs, bx, bf, bfeat = d2, s, x, f, feat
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
def write_separated(i, m, a, b, r, d2, s, x, gtype, g, n, geo, out):
    """Write a separated pair: ``n`` is the unit normal from the capsule to the fixture.

    ``out = (fout, ftype, iout)``; ``fout[i, m]`` holds distance [m], point on segment,
    point on fixture and normal (columns 0, 1:4, 4:7, 7:10), ``iout[i, m, 0]`` the local
    feature index.
    """
    fout, ftype, iout = out
    fout[i, m, 0] = math.sqrt(d2) - r
    for k in range(3):
        fout[i, m, 1 + k] = a[k] + s * (b[k] - a[k])
        fout[i, m, 4 + k] = x[k]
        fout[i, m, 7 + k] = n[k]
    ftype[i, m] = gtype
    iout[i, m, 0] = local_index(gtype, g, m, geo[11], geo[12], geo[13])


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
def solve_pair(i, m, a, b, r, geo, out, cull, best, s0, x0, f0, feat0):
    """Full search of pair (i, m), penetration included; writes ``out``.

    Args:
        cull: Skip faces that provably cannot win (see :func:`full_search`).
        best, s0, x0, f0, feat0: A known candidate (squared distance [m^2], segment
            parameter, witness, global face, local feature) the search must beat;
            ``best = inf`` for none.

    Returns:
        ``(type, global index)`` of the closest feature (``PENETRATING, -1`` on contact).
    """
    V, tri, nrm, off, edges, edge_faces, face_edges = geo[:7]
    face_ptr, edge_ptr = geo[12], geo[13]
    d2, s, x, f, feat, height = full_search(a, b, m, V, tri, nrm, off, face_ptr, cull, best)
    if f < 0:
        s, x, f, feat = s0, x0, f0, feat0
    if d2 > CONTACT_D2 and height >= 0.0:
        gtype, g = global_feature(f, feat, tri, face_edges)
        n = separated_normal(a, b, s, x, d2, gtype, g, nrm)
        write_separated(i, m, a, b, r, d2, s, x, gtype, g, n, geo, out)
        return gtype, g
    depth, n_out, s, face = segment_depth(
        a, b, m, V, nrm, off, edges, edge_faces, face_ptr, edge_ptr
    )
    if face < 0:
        face = most_aligned_face(n_out, m, nrm, face_ptr)
    fout, ftype, iout = out
    fout[i, m, 0] = -depth - r
    for k in range(3):
        p = a[k] + s * (b[k] - a[k])
        fout[i, m, 1 + k] = p
        fout[i, m, 4 + k] = p + depth * n_out[k]  # q = p + d_axis * normal, d_axis = -depth
        fout[i, m, 7 + k] = -n_out[k]
    ftype[i, m] = PENETRATING
    iout[i, m, 0] = face - face_ptr[m]
    return PENETRATING, -1


@njit(cache=True)
def brute_kernel(fblob, iblob, fout, ftype, iout, seg, radii):
    """All (S, M) pairs by the paper's full traversal; writes the outputs.

    Args:
        fblob, iblob: :class:`~vfix.distance.packed_fixtures.PackedFixtures` buffers.
        fout: (S, M, 10) distance, point on segment, point on fixture, normal.
        ftype: (S, M) int8 feature type.
        iout: (S, M, 3) int64: local feature index, then the tracker's state.
        seg: (S, 2, 3) segment endpoints [m]. radii: (S,) capsule radii [m].

    Returns:
        0, or -1 (nothing computed) if an input is NaN/inf or a radius negative.
    """
    if not inputs_ok(seg, radii):
        return -1
    geo = unpack(fblob, iblob)
    out = (fout, ftype, iout)
    n_fix = geo[11].shape[0] - 1
    for i in range(seg.shape[0]):
        a = (seg[i, 0, 0], seg[i, 0, 1], seg[i, 0, 2])
        b = (seg[i, 1, 0], seg[i, 1, 1], seg[i, 1, 2])
        for m in range(n_fix):
            solve_pair(i, m, a, b, radii[i], geo, out, False, math.inf, 0.0, a, -1, 0)
    return 0


def empty_outputs(n_seg: int, n_fix: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Result buffers ``fout (S, M, 10)``, ``ftype (S, M) int8``, ``iout (S, M, 3) int64``.

    ``iout[..., 0]`` is the feature index; ``iout[..., 1:]`` the tracker state (feature
    type, global index), -1 = unknown, so fresh buffers make the tracker search in full.
    """
    iout = np.zeros((n_seg, n_fix, 3), dtype=np.int64)
    iout[:, :, 1] = -1
    return np.zeros((n_seg, n_fix, 10)), np.zeros((n_seg, n_fix), dtype=np.int8), iout


class BruteBackend:
    """The paper's traversal over all pairs in one numba call (no state)."""

    name = "brute"

    def __init__(self, packed: PackedFixtures) -> None:
        self.packed = packed

    def bind(self, fout: np.ndarray, ftype: np.ndarray, iout: np.ndarray):
        """``run(seg, radii) -> int`` writing into these buffers (0, or -1 on bad input)."""
        return partial(brute_kernel, self.packed.fblob, self.packed.iblob, fout, ftype, iout)
