"""The result of a distance query: closest pairs between S capsules and M fixtures."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray


class FeatureType(IntEnum):
    """Which feature of the fixture holds the closest point (``ClosestPairs.feature_type``)."""

    FACE = 0
    EDGE = 1
    VERTEX = 2
    PENETRATING = 3


@dataclass(frozen=True, eq=False)
class ClosestPairs:
    r"""Closest points between every capsule ``s`` and every fixture ``m`` (base frame).

    For a capsule with axis :math:`[a_s, b_s]` and radius :math:`r_s`:

    .. math:: d_{sm} = \min_{p \in [a_s, b_s],\, q \in P_m} \lVert q - p \rVert - r_s

    when the axis is outside the fixture :math:`P_m`, and :math:`d_{sm} = -\delta - r_s`
    with the penetration depth :math:`\delta \ge 0` of the axis otherwise. In both cases
    ``point_on_fixture = point_on_segment + (distance + radius) * normal``, and translating
    the capsule by :math:`\epsilon` changes the distance by
    :math:`-\mathrm{normal} \cdot \epsilon` (first order): the normal is the gradient
    direction, continuous through contact.

    The arrays are read-only views of buffers owned by the :class:`DistanceEngine` that
    produced them and are overwritten by its next query (no allocation in the control
    loop); call :meth:`copy` to keep a result.

    Attributes:
        distance: (S, M) signed distance capsule surface -> fixture [m], negative when
            overlapping.
        point_on_segment: (S, M, 3) closest point on the capsule axis [m].
        point_on_fixture: (S, M, 3) closest point on the fixture surface [m] (penetrating:
            the point where the axis point would exit along ``-normal``).
        normal: (S, M, 3) unit vector from the capsule toward the fixture; when
            penetrating, ``-normal`` points out of the fixture (the escape direction).
        feature_type: (S, M) int8 :class:`FeatureType` of the closest feature.
        feature_index: (S, M) int64 index of that face / edge / vertex within its fixture's
            ``ConvexHull`` (penetrating: the face whose normal is closest to ``-normal``).
        fixture_names: The M fixture names, column order.
    """

    distance: NDArray[np.float64]
    point_on_segment: NDArray[np.float64]
    point_on_fixture: NDArray[np.float64]
    normal: NDArray[np.float64]
    feature_type: NDArray[np.int8]
    feature_index: NDArray[np.int64]
    fixture_names: tuple[str, ...]

    @classmethod
    def from_buffers(
        cls,
        fout: NDArray[np.float64],
        ftype: NDArray[np.int8],
        iout: NDArray[np.int64],
        fixture_names: tuple[str, ...],
    ) -> ClosestPairs:
        """Read-only views of kernel buffers ``fout`` (S, M, 10), ``ftype``, ``iout``."""
        views = [fout[:, :, 0], fout[:, :, 1:4], fout[:, :, 4:7], fout[:, :, 7:10]]
        views += [ftype.view(), iout[:, :, 0]]
        for v in views:
            v.setflags(write=False)
        return cls(*views, fixture_names=tuple(fixture_names))

    @property
    def shape(self) -> tuple[int, int]:
        """(S, M): number of capsules and of fixtures."""
        return self.distance.shape  # type: ignore[return-value]

    def copy(self) -> ClosestPairs:
        """An independent copy that later queries do not overwrite."""
        return ClosestPairs(
            self.distance.copy(),
            self.point_on_segment.copy(),
            self.point_on_fixture.copy(),
            self.normal.copy(),
            self.feature_type.copy(),
            self.feature_index.copy(),
            self.fixture_names,
        )

    def min_per_segment(self) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """``(distance (S,), fixture index (S,))`` of the closest fixture of each capsule.

        With no fixture, the distance is ``inf`` and the index -1.
        """
        s = self.distance.shape[0]
        if self.distance.shape[1] == 0:
            return np.full(s, np.inf), np.full(s, -1, dtype=np.int64)
        idx = np.argmin(self.distance, axis=1)
        return self.distance[np.arange(s), idx], idx.astype(np.int64)
