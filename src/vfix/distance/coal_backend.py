"""GJK/EPA distances through coal, batched in C++ by pinocchio.

Each capsule is a ``coal.Capsule`` on its own free-flyer joint of a small pinocchio model
(placement: the segment midpoint, z axis along the segment, ``halfLength`` = |b - a| / 2);
each fixture a ``coal.Convex`` (``convexHull`` of its vertices) fixed to the universe.
One ``pinocchio.computeDistances(model, data, geom_model, geom_data, q)`` call then places
all capsules and runs GJK (EPA when overlapping) on all S x M pairs in C++.

coal reports ``min_distance`` between the capsule *surface* and the fixture (negative when
overlapping), the witness points on both and a normal from object 1 (capsule) to object 2
(fixture) with ``p2 - p1 = min_distance * normal`` (checked here, also when penetrating):
the convention of :class:`~vfix.distance.closest_pairs.ClosestPairs` already. The axis
point is ``p1 - r * normal``. coal does not report features; they are classified from the
support set of ``-normal`` (see :func:`classify_features`).

Pitfall found here: ``GeometryData.oMg`` is not initialised; with the 2-argument
``computeDistances`` a fixture placement stays garbage. The 5-argument form used here
writes every placement from the model's kinematics.
"""

from __future__ import annotations

import math
import warnings
from functools import partial

import numpy as np
from numba import njit

from vfix.distance.brute import CONTACT_DISTANCE, EDGE, FACE, PENETRATING, VERTEX, inputs_ok
from vfix.distance.packed_fixtures import PackedFixtures, fixture_row
from vfix.distance.penetration import most_aligned_face
from vfix.errors import BackendNotInstalledError, DistanceError

#: GJK and EPA tolerance; at 1e-12 coal and brute agreed to ~1e-16 m on this machine.
COAL_TOLERANCE = 1e-12
#: Capsules per pinocchio model (see ``_build``).
CHUNK = 16
#: Vertices within this height [m] of the support plane belong to the support set.
SUPPORT_TOL = 1e-9
#: coal's own start of every query (GJK direction, support vertex hints).
_FIRST_GUESS = np.array([1.0, 0.0, 0.0]), np.zeros(2, dtype=np.int32)


@njit(cache=True)
def capsule_configuration(seg, radii, q, half, shape_now, changed):
    r"""Free-flyer configuration ``q`` (7 S) and half lengths [m] of the capsules.

    The quaternion turns z onto :math:`u = (b - a) / \lVert b - a \rVert`:
    :math:`(x, y, z, w) \propto (-u_y, u_x, 0, 1 + u_z)`, a half turn about x when
    :math:`u = -z`, identity for a zero-length segment. ``changed[i]`` is set where
    (radius, half length) differs from ``shape_now[i]`` (what coal's capsule holds).

    Returns:
        The number of capsules whose shape must be updated in coal.
    """
    n_changed = 0
    for i in range(seg.shape[0]):
        d0 = seg[i, 1, 0] - seg[i, 0, 0]
        d1 = seg[i, 1, 1] - seg[i, 0, 1]
        d2 = seg[i, 1, 2] - seg[i, 0, 2]
        length = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        half[i] = 0.5 * length
        for k in range(3):
            q[7 * i + k] = 0.5 * (seg[i, 0, k] + seg[i, 1, k])
        x, y, z, w = 0.0, 0.0, 0.0, 1.0
        if length > 1e-15:
            uz = d2 / length
            x, y = -d1 / length, d0 / length
            w = 1.0 + uz
            if w <= 1e-12:  # within ~1.4e-6 rad of -z: 1 + u_z without its cancellation
                w = (d0 * d0 + d1 * d1) / (length * (length - d2))
                if w == 0.0:  # exactly -z: half a turn about x
                    x, y = 1.0, 0.0
        nq = math.sqrt(x * x + y * y + z * z + w * w)
        q[7 * i + 3] = x / nq
        q[7 * i + 4] = y / nq
        q[7 * i + 5] = z / nq
        q[7 * i + 6] = w / nq
        changed[i] = shape_now[i, 0] != radii[i] or shape_now[i, 1] != half[i]
        n_changed += changed[i]
    return n_changed


@njit(cache=True)
def classify_features(radii, X, G, fout, ftype, iout):
    r"""Fill ``ftype``/``iout[..., 0]`` from coal's witness and normal in ``fout``.

    The closest feature of a separated pair is the support set of
    :math:`n_{out} = -\mathrm{normal}`: one vertex, two (an edge) or a face (the face
    best aligned with :math:`n_{out}`). Penetrating pairs report the face most aligned
    with :math:`n_{out}`.
    """
    for i in range(fout.shape[0]):
        for m in range(fout.shape[1]):
            row = fixture_row(G, m)
            n_out = (-fout[i, m, 7], -fout[i, m, 8], -fout[i, m, 9])
            if fout[i, m, 0] + radii[i] <= CONTACT_DISTANCE:
                ftype[i, m] = PENETRATING
                iout[i, m, 0] = most_aligned_face(n_out, m, X, G) - G[row, 2]
                continue
            h = -math.inf
            for v in range(G[row, 0], G[row, 1]):
                h = max(h, n_out[0] * X[v, 0] + n_out[1] * X[v, 1] + n_out[2] * X[v, 2])
            count, first, second = 0, -1, -1
            for v in range(G[row, 0], G[row, 1]):
                if n_out[0] * X[v, 0] + n_out[1] * X[v, 1] + n_out[2] * X[v, 2] >= h - SUPPORT_TOL:
                    count += 1
                    if count == 1:
                        first = v
                    elif count == 2:
                        second = v
            if count == 1:
                ftype[i, m], iout[i, m, 0] = VERTEX, first - G[row, 0]
                continue
            if count == 2:
                for e in range(G[row, 4], G[row, 5]):
                    if G[e, 0] == min(first, second) and G[e, 1] == max(first, second):
                        ftype[i, m], iout[i, m, 0] = EDGE, e - G[row, 4]
                        break
                else:
                    count = 3  # not an edge (round-off): report the face
            if count >= 3:
                ftype[i, m] = FACE
                iout[i, m, 0] = most_aligned_face(n_out, m, X, G) - G[row, 2]


def _import() -> tuple[object, object]:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # pinocchio's hppfcl shim
            import coal
            import pinocchio as pin
    except ImportError as e:  # pragma: no cover - both are hard dependencies
        raise BackendNotInstalledError(
            f"the coal backend needs coal and pin (pip install coal pin): {e}"
        ) from e
    return coal, pin


class CoalBackend:
    """Batched coal GJK/EPA over all (capsule, fixture) pairs (see the module docstring).

    Args:
        packed: The fixtures.
        tolerance: GJK and EPA tolerance of every distance request.
    """

    name = "coal"

    def __init__(self, packed: PackedFixtures, tolerance: float = COAL_TOLERANCE) -> None:
        self._coal, self._pin = _import()
        self.packed = packed
        self.tolerance = float(tolerance)
        coal = self._coal
        self._convexes = []
        for hull in packed.hulls:
            pts = coal.StdVec_Vec3s()
            for v in np.asarray(hull.vertices, dtype=np.float64):
                pts.append(v.copy())
            self._convexes.append(coal.Convex.convexHull(pts, True, "Qt"))
        self._placements = [self._pin.SE3.Identity() for _ in self._convexes]
        self._n_seg = -1

    def _build(self, n_seg: int) -> None:
        # Chunks of <= CHUNK capsules: a pinocchio Data holds nv x nv matrices (nv = 6 per
        # free flyer), so one model for hundreds of capsules would not fit in memory.
        self._chunks = [
            self._build_chunk(s0, min(CHUNK, n_seg - s0)) for s0 in range(0, n_seg, CHUNK)
        ]
        self._q = np.zeros(7 * n_seg)
        self._half = np.zeros(n_seg)
        self._shape_now = np.full((n_seg, 2), -1.0)  # (radius, halfLength) set in coal
        self._changed = np.zeros(n_seg, dtype=np.bool_)
        self._capsules = [cap for chunk in self._chunks for cap in chunk[5]]
        self._requests = [req for chunk in self._chunks for req in chunk[3].distanceRequests]
        self._n_seg = n_seg
        self._apply_placements()

    def _build_chunk(self, s0: int, n: int) -> tuple:
        """(model, data, geom, gdata, q view, capsules, results) for capsules s0..s0+n."""
        coal, pin = self._coal, self._pin
        model = pin.Model()
        geom = pin.GeometryModel()
        capsules = []
        for s in range(s0, s0 + n):
            jid = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), f"capsule_{s}")
            capsules.append(coal.Capsule(0.0, 0.0))
            geom.addGeometryObject(
                pin.GeometryObject(f"capsule_{s}", jid, 0, pin.SE3.Identity(), capsules[-1])
            )
        for m, cvx in enumerate(self._convexes):
            geom.addGeometryObject(
                pin.GeometryObject(f"fixture_{m}", 0, 0, pin.SE3.Identity(), cvx)
            )
        for s in range(n):
            for m in range(len(self._convexes)):
                geom.addCollisionPair(pin.CollisionPair(s, n + m))
        gdata = pin.GeometryData(geom)
        for req in gdata.distanceRequests:
            req.gjk_tolerance = self.tolerance
            req.epa_tolerance = self.tolerance
            req.gjk_max_iterations = 1000
            req.epa_max_iterations = 1000
        return model, model.createData(), geom, gdata, (s0, n), capsules, gdata.distanceResults

    def place(self, rotations: np.ndarray, translations: np.ndarray) -> None:
        """Put fixture ``m``'s convex at rotation ``rotations[m]``, translation
        ``translations[m]`` [m] (rest-frame vertices, like the pack's).
        """
        self._placements = [
            self._pin.SE3(np.array(R), np.array(t))
            for R, t in zip(rotations, translations, strict=True)
        ]
        if self._n_seg >= 0:
            self._apply_placements()

    def _apply_placements(self) -> None:
        for _, _, geom, _, (_, n), _, _ in self._chunks:
            for m, placement in enumerate(self._placements):
                geom.geometryObjects[n + m].placement = placement

    def bind(self, fout: np.ndarray, ftype: np.ndarray, iout: np.ndarray):
        """``run(seg, radii) -> int`` writing into these buffers (0, or -1 on bad input)."""
        if fout.shape[0] != self._n_seg:
            self._build(fout.shape[0])
        return partial(self._run, fout, ftype, iout)

    def compute(self, seg: np.ndarray, radii: np.ndarray) -> None:
        """Place the capsules and run coal on all pairs (the batched C++ part only)."""
        if seg.shape[0] != self._n_seg:
            self._build(seg.shape[0])
        now, changed = self._shape_now, self._changed
        if capsule_configuration(seg, radii, self._q, self._half, now, changed):
            for s in np.flatnonzero(changed):  # rigid links: first call, or a new insertion
                cap = self._capsules[s]
                cap.radius = float(radii[s])
                cap.halfLength = float(self._half[s])
                cap.computeLocalAABB()
                now[s] = radii[s], self._half[s]
        # pinocchio writes each answer's GJK direction and support vertices back into its
        # request as the next query's start (NaN after a degenerate one): a penetration
        # depth then came out 9 mm shallower than the same query on a fresh engine.
        for req in self._requests:
            req.cached_gjk_guess, req.cached_support_func_guess = _FIRST_GUESS
        try:
            for model, data, geom, gdata, (s0, n), _, _ in self._chunks:
                q = self._q if n == self._n_seg else self._q[7 * s0 : 7 * (s0 + n)]
                self._pin.computeDistances(model, data, geom, gdata, q)
        except RuntimeError as e:
            raise DistanceError(f"coal failed on a distance query: {e}") from e

    def _run(self, fout, ftype, iout, seg, radii) -> int:
        if not inputs_ok(seg, radii):
            return -1
        self.compute(seg, radii)
        n_fix = fout.shape[1]
        for s in range(seg.shape[0]):
            r = float(radii[s])
            res = self._chunks[s // CHUNK][6]
            for m in range(n_fix):
                out = fout[s, m]
                cr = res[(s % CHUNK) * n_fix + m]
                out[0] = d = cr.min_distance
                n = cr.normal
                out[7:10] = n
                out[1:4] = cr.getNearestPoint1() - r * n
                out[4:7] = cr.getNearestPoint2()
                # coal's failure value is -DBL_MAX with NaN witnesses, not a NaN distance
                if not (math.isfinite(d) and d > -1e300 and math.isfinite(n[0])):
                    raise DistanceError(
                        f"coal returned distance {d} for capsule {s} and fixture "
                        f"{self.packed.names[m]!r}; try the 'brute' backend."
                    )
        classify_features(radii, self.packed.X, self.packed.G, fout, ftype, iout)
        return 0
