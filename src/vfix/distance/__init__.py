"""Distances between the instrument / arm capsules and the virtual fixtures.

:class:`DistanceEngine` is the one entry point; ``backend`` picks the algorithm:
``"tracker"`` (the paper's closest-feature tracking, certified exact), ``"brute"`` (the
paper's traversal of every face) or ``"coal"`` (GJK/EPA). Results are
:class:`ClosestPairs` arrays of shape (S capsules, M fixtures).

The kernels are numba ``@njit(cache=True)`` functions cached next to their sources. numba
does not notice when a *callee in another module* changes (e.g. an edit of
``geometry/closest_points.py`` leaves the cached ``brute``/``tracker`` kernels stale):
delete ``src/vfix/**/__pycache__/*.nb[ic]`` after editing the kernels.
"""

from __future__ import annotations

from vfix.distance.closest_pairs import ClosestPairs, FeatureType
from vfix.distance.engine import BACKENDS, DistanceEngine
from vfix.distance.packed_fixtures import PackedFixtures

__all__ = ["BACKENDS", "ClosestPairs", "DistanceEngine", "FeatureType", "PackedFixtures"]
