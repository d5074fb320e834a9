r"""The paper's traversal: every segment against every face of every fixture, one numba call.

For the axis :math:`S = [a, b]` of a capsule of radius :math:`r` and a fixture :math:`P`
with triangles :math:`T_f`,

.. math:: d_{axis}(S, P) = \min_f d(S, T_f), \qquad d = d_{axis} - r,

where :math:`d(S, T_f)` is the smallest of the five candidates of Figure 5 or zero when
the segment crosses the face (:func:`~vfix.geometry.closest_points.segment_triangle`).
If the axis touches or enters :math:`P` (distance below :data:`CONTACT_DISTANCE`, or an
endpoint strictly inside every face plane) the signed distance is
:math:`-\delta - r` with the separating-axis depth :math:`\delta` of ``penetration.py``.

The per-pair helpers here are shared with the tracker, so both backends produce identical
answers whenever they pick the same closest face. Kernels take the pack's ``X``/``G``
arrays (see ``packed_fixtures.py``) and write ``fout`` (S, M, 10): distance [m], point on
segment, point on fixture, normal (columns 0, 1:4, 4:7, 7:10); ``ftype`` (S, M) int8;
``iout`` (S, M, 3): local feature index, then the tracker's state (type, ID).
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np
from numba import njit

from vfix.distance.packed_fixtures import PackedFixtures, fixture_row, n_fixtures, point
from vfix.distance.penetration import most_aligned_face, segment_depth
from vfix.geometry.closest_points import TRI_FACE, TRI_VERTEX_A, segment_triangle

#: Axis distance [m] at or below which a pair counts as in contact (penetration branch).
CONTACT_DISTANCE = 1e-12
CONTACT_D2 = CONTACT_DISTANCE * CONTACT_DISTANCE

#: Result feature types (also :class:`vfix.distance.closest_pairs.FeatureType`).
FACE, EDGE, VERTEX, PENETRATING = 0, 1, 2, 3


#: How far behind a face's plane [m] both endpoints must be for the culled search to skip
#: the face: far above the planes' rounding (1e-16 relative), far below any distance.
BEHIND_TOLERANCE_M = 1e-9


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
def triangle_distance(a, b, f, X, G):
    """:func:`segment_triangle` of segment ``[a, b]`` and face ID ``f``."""
    return segment_triangle(
        a, b, point(X, G[f, 0]), point(X, G[f, 1]), point(X, G[f, 2]), point(X, f)
    )


@njit(cache=True)
def full_search(a, b, m, X, G, cull, best):
    r"""Closest face of fixture ``m`` to segment ``[a, b]`` over all its faces.

    With ``cull`` false this is the paper's traversal (every face, five candidates). With
    ``cull`` true two exact tests skip faces (used by the tracker's fallback): a face with
    both endpoints strictly outside its plane cannot beat ``best`` if
    :math:`\min(h_a, h_b)^2 \ge` ``best``; a face with both endpoints strictly behind its
    plane cannot hold the closest point of a separated segment (the outward normal
    :math:`p - x` lies in the normal cone of the closest feature, so some face of that
    feature has :math:`p` strictly outside). Penetration is still detected: the face
    where the segment enters has an endpoint on or above its plane, and ``height`` covers
    a segment strictly inside.

    Args:
        a: Segment start, 3-tuple [m].
        b: Segment end, 3-tuple [m].
        m: Fixture index (0..M-1).
        X: (rows, 4) packed coordinates and face planes [m] (``packed_fixtures.py``).
        G: (rows, 6) packed topology (``packed_fixtures.py``).
        cull: Skip faces that provably cannot win (the two tests above).
        best: Bound on the squared distance [m^2] to beat (``inf`` for none).

    Returns:
        ``(d2, s, x, face, feat, height)``: squared axis distance [m^2] (``best`` and face
        -1 if nothing beat the bound), segment parameter, witness on the fixture, face ID,
        its local feature code, and :math:`\max_f n_f \cdot a - o_f` [m] (negative iff
        ``a`` is strictly inside).
    """
    bs = 0.0
    bx = (0.0, 0.0, 0.0)
    bf = -1
    bfeat = TRI_FACE
    height = -math.inf
    row = fixture_row(G, m)
    for f in range(G[row, 2], G[row, 3]):
        ha = X[f, 0] * a[0] + X[f, 1] * a[1] + X[f, 2] * a[2] - X[f, 3]
        height = max(height, ha)
        if cull:
            hb = X[f, 0] * b[0] + X[f, 1] * b[1] + X[f, 2] * b[2] - X[f, 3]
            # Strictly behind, beyond rounding: an endpoint on a box's side is ~1e-16 behind
            # one of its coplanar triangles and in front of the other; skipping both
            # lost the entry face, and a shaft 2 mm in was reported centimetres away.
            if ha < -BEHIND_TOLERANCE_M and hb < -BEHIND_TOLERANCE_M:
                continue
            if ha > 0.0 and hb > 0.0 and min(ha, hb) ** 2 >= best:
                continue
        d2, s, x, feat = triangle_distance(a, b, f, X, G)
        if d2 < best:
            best, bs, bx, bf, bfeat = d2, s, x, f, feat
    return best, bs, bx, bf, bfeat, height


@njit(cache=True)
def global_feature(f, feat, G):
    """Face ID ``f`` + local feature code -> ``(type, ID)``."""
    if feat == TRI_FACE:
        return FACE, f
    if feat < TRI_VERTEX_A:
        return EDGE, G[f, 2 + feat]  # face_edges are columns 3-5, codes 1-3
    return VERTEX, G[f, feat - TRI_VERTEX_A]


@njit(cache=True)
def local_index(gtype, g, m, G):
    """Feature ID -> index local to fixture ``m``'s hull."""
    row = fixture_row(G, m)
    if gtype == EDGE:
        return g - G[row, 4]
    if gtype == VERTEX:
        return g - G[row, 0]
    return g - G[row, 2]


@njit(cache=True)
def separated_normal(a, b, s, x, gtype, g, X):
    """Normal capsule -> fixture: exact ``-n_f`` on a face, else the witness direction.

    The witness direction is normalised by its own length, not ``sqrt(d2)``: at contact
    distances (1e-11 m) their round-off differs by 1e-7 relative.
    """
    if gtype == FACE:
        return (-X[g, 0], -X[g, 1], -X[g, 2])
    v0 = x[0] - (a[0] + s * (b[0] - a[0]))
    v1 = x[1] - (a[1] + s * (b[1] - a[1]))
    v2 = x[2] - (a[2] + s * (b[2] - a[2]))
    inv = 1.0 / math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    return (v0 * inv, v1 * inv, v2 * inv)


@njit(cache=True)
def write_separated(i, m, a, b, r, d2, s, x, gtype, g, n, G, out):
    """Write a separated pair; ``n`` is the unit normal from the capsule to the fixture."""
    fout, ftype, iout = out
    fout[i, m, 0] = math.sqrt(d2) - r
    for k in range(3):
        fout[i, m, 1 + k] = a[k] + s * (b[k] - a[k])
        fout[i, m, 4 + k] = x[k]
        fout[i, m, 7 + k] = n[k]
    ftype[i, m] = gtype
    iout[i, m, 0] = local_index(gtype, g, m, G)


@njit(cache=True)
def solve_pair(i, m, a, b, r, X, G, out, cull, best, s0, x0, f0, feat0):
    """Full search of pair (i, m), penetration included; writes ``out``.

    Args:
        i: Segment (capsule) index, the first output index.
        m: Fixture index, the second output index.
        a: Segment start, 3-tuple [m].
        b: Segment end, 3-tuple [m].
        r: Capsule radius [m].
        X: (rows, 4) packed coordinates and face planes [m] (``packed_fixtures.py``).
        G: (rows, 6) packed topology (``packed_fixtures.py``).
        out: ``(fout, ftype, iout)`` output buffers (module docstring), written at
            ``[i, m]``.
        cull: Skip faces that provably cannot win (see :func:`full_search`).
        best: Squared axis distance [m^2] of a known candidate to beat (``inf`` for none).
        s0: The candidate's segment parameter in [0, 1].
        x0: The candidate's witness point on the fixture, 3-tuple [m].
        f0: The candidate's face ID (-1 for none).
        feat0: The candidate's local feature code on that face.

    Returns:
        ``(type, ID)`` of the closest feature (``PENETRATING, -1`` on contact).
    """
    d2, s, x, f, feat, height = full_search(a, b, m, X, G, cull, best)
    if f < 0:
        s, x, f, feat = s0, x0, f0, feat0
    if d2 > CONTACT_D2 and height >= 0.0 and f >= 0:
        gtype, g = global_feature(f, feat, G)
        n = separated_normal(a, b, s, x, gtype, g, X)
        write_separated(i, m, a, b, r, d2, s, x, gtype, g, n, G, out)
        return gtype, g
    depth, n_out, s, face = segment_depth(a, b, m, X, G)
    if face < 0:
        face = most_aligned_face(n_out, m, X, G)
    fout, ftype, iout = out
    fout[i, m, 0] = -depth - r
    for k in range(3):
        p = a[k] + s * (b[k] - a[k])
        fout[i, m, 1 + k] = p
        fout[i, m, 4 + k] = p + depth * n_out[k]  # q = p + d_axis * normal, d_axis = -depth
        fout[i, m, 7 + k] = -n_out[k]
    ftype[i, m] = PENETRATING
    iout[i, m, 0] = local_index(FACE, face, m, G)
    return PENETRATING, -1


@njit(cache=True)
def brute_kernel(X, G, fout, ftype, iout, seg, radii):
    """All (S, M) pairs by the paper's full traversal; writes the outputs.

    Args:
        X: (rows, 4) coordinates and face planes [m] of the
            :class:`~vfix.distance.packed_fixtures.PackedFixtures`.
        G: (rows, 6) topology of the same pack.
        fout: (S, M, 10) distance [m], point on segment, point on fixture, normal; written.
        ftype: (S, M) int8 feature type (FACE, EDGE, VERTEX, PENETRATING); written.
        iout: (S, M, 3) int64; column 0 (local feature index) written.
        seg: (S, 2, 3) segment endpoints [m].
        radii: (S,) capsule radii [m].

    Returns:
        0, or -1 (nothing computed) if an input is NaN/inf or a radius negative.
    """
    if not inputs_ok(seg, radii):
        return -1
    out = (fout, ftype, iout)
    for i in range(seg.shape[0]):
        a = (seg[i, 0, 0], seg[i, 0, 1], seg[i, 0, 2])
        b = (seg[i, 1, 0], seg[i, 1, 1], seg[i, 1, 2])
        for m in range(n_fixtures(G)):
            solve_pair(i, m, a, b, radii[i], X, G, out, False, math.inf, 0.0, a, -1, 0)
    return 0


def empty_outputs(n_seg: int, n_fix: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Result buffers ``fout (S, M, 10)``, ``ftype (S, M) int8``, ``iout (S, M, 3) int64``.

    ``iout[..., 1:]`` is the tracker state (feature type, ID); type -1 = unknown, so fresh
    buffers make the tracker search every pair in full.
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
        return partial(brute_kernel, self.packed.X, self.packed.G, fout, ftype, iout)
