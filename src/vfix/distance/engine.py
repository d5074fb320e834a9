"""One distance interface over three backends: ``"tracker"``, ``"brute"`` and ``"coal"``.

:class:`DistanceEngine` turns capsules (segment + radius) and a live
:class:`~vfix.fixtures.FixtureSet` into :class:`ClosestPairs`. It polls the set's
``version`` at every query and re-packs the fixtures when it changed (add, remove or
replace is picked up by the next query, no other call needed). Kernels are compiled (or
loaded from numba's cache) in the constructor, result buffers are reused, and the hot path
is a version check, a few attribute checks, one input scan and one kernel call.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vfix._log import logger
from vfix._numbers import is_real
from vfix.distance.brute import BruteBackend, empty_outputs
from vfix.distance.closest_pairs import ClosestPairs
from vfix.distance.coal_backend import CoalBackend
from vfix.distance.packed_fixtures import PackedFixtures, place_fixtures
from vfix.distance.tracker import TrackerBackend
from vfix.errors import InvalidInputError, UnknownBackendError
from vfix.fixtures.fixture_motion import AT_REST

#: Valid backend names.
BACKENDS: tuple[str, ...] = ("brute", "coal", "tracker")
_CLASSES = {"brute": BruteBackend, "coal": CoalBackend, "tracker": TrackerBackend}
#: Most capsules an engine allocates for (an arm has ~10; more is a mistake, and 1e12
#: would try to allocate terabytes).
MAX_SEGMENTS = 1024
_F64 = np.dtype(np.float64)


def _snapshot(fixtures: Any) -> tuple[int, tuple[Any, ...]]:
    if hasattr(fixtures, "snapshot"):
        return fixtures.snapshot()
    return fixtures.version, tuple(fixtures)


class DistanceEngine:
    """Signed distances between capsules and every fixture of a set.

    An engine pickles and copies (:mod:`pickle`, :func:`copy.deepcopy`, :func:`copy.copy`)
    by being built again from its construction arguments: the copy has buffers (and coal
    objects) of its own and gives bit-equal answers to a freshly built engine's, but it
    starts without the tracking history (every pair is searched in full at its first
    query) and with ``fallback_count`` 0. A deep copy or pickle watches a copy of the
    fixture set; a shallow copy watches the same set.

    Args:
        fixtures: A :class:`~vfix.fixtures.FixtureSet` (anything with ``version`` and
            iteration over fixtures with ``name`` and ``hull``); watched, not copied.
        backend: ``"tracker"`` (closest-feature tracking, certified exact, fastest),
            ``"brute"`` (the paper's traversal of every face) or ``"coal"`` (GJK/EPA).
        n_segments: Optional number of capsules to prepare buffers (and coal's model) for,
            so that the first query allocates nothing.
        cull_distance_m: With the tracker, pairs provably farther than this [m] are not
            measured (:mod:`vfix.distance.broad_phase`: their distance is a lower bound
            > ``cull_distance_m``, feature type ``CULLED``); None: every pair exact.

    Raises:
        UnknownBackendError: ``backend`` is not one of :data:`BACKENDS`.
        InvalidInputError: ``fixtures`` is not a fixture set.

    Attributes:
        fallback_count: Total number of (capsule, fixture) pairs the tracker searched in
            full (first query, fixture changes, failed certificates, contact); 0 for the
            other backends.
        last_fallback_count: The same for the last query only.
    """

    def __init__(
        self,
        fixtures: Any,
        backend: str = "tracker",
        n_segments: int | None = None,
        cull_distance_m: float | None = None,
    ):
        if not isinstance(backend, str) or backend not in BACKENDS:
            raise UnknownBackendError(
                f"unknown distance backend {backend!r}; valid names: {list(BACKENDS)}."
            )
        if cull_distance_m is not None:
            positive = is_real(cull_distance_m) and 0 < cull_distance_m < np.inf
            if backend != "tracker" or not positive:
                raise InvalidInputError(
                    "cull_distance_m must be a finite number > 0 [m], with the tracker "
                    f"backend only; got {cull_distance_m!r} with {backend!r}."
                )
            cull_distance_m = float(cull_distance_m)
        if n_segments is not None and not (
            is_real(n_segments) and 1 <= n_segments <= MAX_SEGMENTS and n_segments % 1 == 0
        ):
            raise InvalidInputError(
                f"n_segments must be a whole number of capsules in [1, {MAX_SEGMENTS}], got "
                f"{n_segments!r}."
            )
        self.cull_distance_m = cull_distance_m
        if not hasattr(fixtures, "version"):
            raise InvalidInputError(
                f"fixtures must be a FixtureSet (with a version), got {type(fixtures).__name__}."
            )
        self.backend = backend
        self._n_segments = n_segments
        self.fallback_count = 0
        self.last_fallback_count = 0
        self._fixtures = fixtures
        self._rebuild()
        self._warm_up()
        if n_segments is not None:
            self._allocate(int(n_segments))

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        # The bound kernels, result buffers and coal's objects cannot be pickled, and a
        # shallow copy sharing them would have each engine overwrite the other's results
        # and tracked features: rebuild instead (kernels load from numba's cache).
        args = (self._fixtures, self.backend, self._n_segments, self.cull_distance_m)
        return type(self), args

    @property
    def fixture_names(self) -> tuple[str, ...]:
        """Names of the fixtures of the current pack (result columns)."""
        return self._packed.names

    @property
    def packed(self) -> PackedFixtures:
        """The fixtures as packed for the kernels (rebuilt when the set's version changes)."""
        return self._packed

    def _rebuild(self) -> None:
        version, items = _snapshot(self._fixtures)
        self._packed = PackedFixtures.from_fixtures(items, version)
        self._version = version
        self._X_rest = self._packed.X.copy()
        n = len(items)
        self._placements = np.zeros((n, 3, 3)), np.zeros((n, 3))
        self._motion_version = -1  # placed before the next query
        self._impl = _CLASSES[self.backend](self._packed)
        self._n_seg = -1
        logger.debug(
            "distance engine (%s): packed %d fixtures, version %d",
            self.backend,
            len(items),
            version,
        )

    def _place(self) -> None:
        """Move the packed geometry to the fixtures' current placements (no re-packing: the
        tracker keeps its features, and its certificates check the moved geometry).
        """
        snapshot = getattr(self._fixtures, "motions_snapshot", None)
        version, motions = snapshot() if snapshot is not None else (0, {})
        rotations, translations = self._placements
        for m, name in enumerate(self._packed.names):
            motion = motions.get(name, AT_REST)
            rotations[m], translations[m] = motion.rotation, motion.translation_m
        place_fixtures(self._X_rest, self._packed.G, rotations, translations, self._packed.X)
        place = getattr(self._impl, "place", None)
        if place is not None:  # a backend with shapes of its own (coal)
            place(rotations, translations)
        self._motion_version = version

    def forget_tracking(self) -> None:
        """Forget the closest features tracked so far, as a new engine would not know them:
        the next query searches every pair in full. Two equally close features (a face
        and its edge) give witnesses 1 ulp apart, so without this a controller's answers
        after its reset would depend on the queries before it.
        """
        if self._n_seg >= 0:  # in place: the kernels and results are bound to the buffers
            fresh = empty_outputs(*self._buffers[1].shape)
            for buffer, value in zip(self._buffers, fresh, strict=True):
                np.copyto(buffer, value)

    def _allocate(self, n_seg: int) -> None:
        """Fresh buffers (and tracker state) for ``n_seg`` capsules."""
        fout, ftype, iout = self._buffers = empty_outputs(n_seg, self._packed.n_fixtures)
        self._result = ClosestPairs.from_buffers(fout, ftype, iout, self._packed.names)
        if self.cull_distance_m is None:
            self._run = self._impl.bind(fout, ftype, iout)
        else:
            self._run = self._impl.bind(fout, ftype, iout, self.cull_distance_m)
        self._n_seg = n_seg

    def _warm_up(self) -> None:
        """Compile (or load from numba's cache) every kernel now, never in a control cycle."""
        seg = np.zeros((1, 2, 3))
        seg[0, 1, 2] = 1.0
        self._impl.bind(*empty_outputs(1, self._packed.n_fixtures))(seg, np.zeros(1))
        if self.cull_distance_m is not None:
            self._impl.bind(*empty_outputs(1, self._packed.n_fixtures), 1.0)(seg, np.zeros(1))

    def query(self, segments: ArrayLike, radii: ArrayLike) -> ClosestPairs:
        """Closest pairs between capsules and all fixtures, in fixture order.

        Args:
            segments: (S, 2, 3) capsule axis endpoints [m], base frame.
            radii: (S,) capsule radii [m], >= 0.

        Returns:
            The engine's :class:`ClosestPairs` (views overwritten by the next query).

        Raises:
            InvalidInputError: Wrong shape, NaN/inf coordinates or negative radii.
            DistanceError: The coal backend failed.
        """
        if self._fixtures.version != self._version:
            self._rebuild()
        if getattr(self._fixtures, "motion_version", 0) != self._motion_version:
            self._place()
        seg, r = segments, radii
        # Hot path: the kernels take float64, C-contiguous, aligned, writeable arrays as they
        # are (``flags.carray``); anything else would make numba compile a new
        # specialisation in the loop, so it is copied instead.
        if type(seg) is not np.ndarray or seg.dtype is not _F64 or not seg.flags.carray:
            seg = _as_input(seg)
        if type(r) is not np.ndarray or r.dtype is not _F64 or not r.flags.carray:
            r = _as_input(r)
        shape = seg.shape
        if len(shape) != 3 or shape[1] != 2 or shape[2] != 3 or r.shape != shape[:1]:
            raise InvalidInputError(
                f"segments must be (S, 2, 3) and radii (S,) [m], got {shape} and {r.shape}."
            )
        if shape[0] != self._n_seg:
            self._allocate(shape[0])
        f = self._run(seg, r)
        if f:
            if f < 0:
                raise _bad_values(seg, r)
            self.last_fallback_count = f
            self.fallback_count += f
        else:
            self.last_fallback_count = 0
        return self._result


def _as_input(x: ArrayLike) -> NDArray[np.float64]:
    """A float64 C-contiguous writeable copy of ``x``."""
    try:
        kind = np.asarray(x).dtype.kind
        if kind not in "fiu":  # complex would drop its imaginary part, bool cast to 0/1
            raise TypeError(f"dtype kind {kind!r} is not a real number type")
        return np.array(x, dtype=np.float64, order="C")
    except (TypeError, ValueError) as e:
        raise InvalidInputError(f"segments and radii must be real numeric arrays [m]: {e}") from e


def _bad_values(seg: NDArray[np.float64], r: NDArray[np.float64]) -> InvalidInputError:
    bad_seg = np.flatnonzero(~np.isfinite(seg).all(axis=(1, 2)))
    if bad_seg.size:
        return InvalidInputError(
            f"segments {bad_seg[:10].tolist()} contain NaN or inf; check the kinematics."
        )
    bad_r = np.flatnonzero(~(np.isfinite(r) & (r >= 0.0)))
    return InvalidInputError(
        f"radii must be finite and >= 0 [m]; capsules {bad_r[:10].tolist()} have "
        f"{r[bad_r[:10]].tolist()}."
    )
