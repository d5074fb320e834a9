r"""The independent judge: MuJoCo's own distances between the arm and the organs.

The judge never calls the controller's distance engine: it asks ``mj_geomDistance`` for
the signed distance between each robot capsule geom and each watched geom (the protected
organs, or the fixture meshes for the fixture-distance log).

Measuring all :math:`S \times T` pairs every 1 ms cycle costs ~0.5-1 µs per pair, too much
for a 10x-real-time episode, so pairs are re-measured only when they could matter, with a
bound that cannot miss anything. For each capsule an odometer :math:`D_s` adds up, cycle by
cycle, the larger displacement of its two axis end points; every point of a rigid segment
moves at most that much, and a distance is 1-Lipschitz, so after a measurement
:math:`d_{st}` at odometer :math:`D_s^0` the true distance obeys

.. math:: d_{st}(t) \ge \ell_{st}(t) = d_{st} - (D_s(t) - D_s^0).

A pair is re-measured whenever :math:`\ell_{st} < \max(b, m)`, with :math:`b` the exact
band (``band_m``) and :math:`m` the smallest distance seen so far, and every pair at least
every ``full_every`` cycles; then the pair with the smallest bound is measured until that
smallest bound is a fresh measurement. Hence collision events, their first time, the
minimum clearance and the per-cycle minimum distance are all exactly what measuring every
pair every cycle would give (at cycle resolution), usually for a few calls per cycle.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from vfix.errors import InvalidInputError
from vfix.sim.scene import Scene

#: ``mj_geomDistance`` stops at this distance [m]: farther pairs are reported at it (a valid
#: lower bound for the schedule; every organ of a scene is much closer than this).
DISTMAX_M = 1.0


class CapsuleOdometer:
    """Upper bound [m] of the distance each robot capsule has moved (see module docstring)."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        ids = np.asarray(scene.capsule_geom_ids)
        # MuJoCo numbers geoms body by body, so the capsules are usually contiguous: a slice
        # reads views instead of fancy-indexed copies (this runs every cycle).
        contiguous = ids.size and np.array_equal(ids, np.arange(ids[0], ids[0] + ids.size))
        self.ids = slice(int(ids[0]), int(ids[0]) + ids.size) if contiguous else ids
        self.half_length = scene.model.geom_size[ids, 1][:, None].copy()
        n = ids.size
        self.total = np.zeros(n)
        self._ends, self._new = np.zeros((n, 2, 3)), np.zeros((n, 2, 3))
        self._axis, self._step = np.zeros((n, 3)), np.zeros((n, 2, 3))
        self.reset()

    def _read(self, out: np.ndarray) -> None:
        d = self.scene.data
        np.multiply(d.geom_xmat[self.ids][:, 2::3], self.half_length, out=self._axis)
        centre = d.geom_xpos[self.ids]
        np.add(centre, self._axis, out=out[:, 0])
        np.subtract(centre, self._axis, out=out[:, 1])

    def reset(self) -> None:
        """Start counting from the current kinematics."""
        self._read(self._ends)
        self.total[:] = 0.0

    def update(self) -> None:
        """Add this cycle's motion; call once after every kinematics update."""
        self._read(self._new)
        step = self._step
        np.subtract(self._new, self._ends, out=step)
        step *= step
        self.total += np.sqrt(step.sum(axis=2).max(axis=1))
        self._ends, self._new = self._new, self._ends


@dataclass(frozen=True)
class JudgeReport:
    """What a :class:`PairJudge` saw over an episode.

    Attributes:
        collisions: Contact events: a (capsule, target) pair going from clear to distance
            <= 0 [count].
        collision_cycles: Cycles with at least one pair at distance <= 0.
        first_collision_time_s: Time of the first contact [s], or None.
        min_distance_m: Smallest signed distance of any pair [m] (negative = penetration).
        min_pair: (capsule, target) names of that pair, or None.
        checks: Number of ``mj_geomDistance`` calls.
        cycles: Number of :meth:`PairJudge.measure` calls.
        pairs: Number of (capsule, target) pairs watched.
        band_m: Distance below which every pair is measured every cycle [m].
    """

    collisions: int
    collision_cycles: int
    first_collision_time_s: float | None
    min_distance_m: float
    min_pair: tuple[str, str] | None
    checks: int
    cycles: int
    pairs: int
    band_m: float


class PairJudge:
    """Signed distances between the robot capsules and a set of target geoms.

    Args:
        scene: The compiled scene.
        odometer: The scene's shared :class:`CapsuleOdometer` (updated by the caller).
        target_ids: (T,) geom ids to watch; ``target_names`` their names.
        band_m: Below this distance [m] a pair is measured every cycle.
        full_every: Every pair is re-measured at least this often [cycles].
    """

    def __init__(
        self,
        scene: Scene,
        odometer: CapsuleOdometer,
        target_ids: np.ndarray,
        target_names: tuple[str, ...],
        *,
        band_m: float = 0.02,
        full_every: int = 50,
    ) -> None:
        numbers = all(
            isinstance(x, int | float) and not isinstance(x, bool) for x in (band_m, full_every)
        )
        if not (numbers and band_m > 0 and float(full_every).is_integer() and full_every >= 1):
            raise InvalidInputError(
                f"band_m must be > 0 [m] and full_every >= 1, got {band_m}, {full_every}"
            )
        self.model, self.data = scene.model, scene.data
        self.odometer = odometer
        self.capsule_ids = [int(i) for i in scene.capsule_geom_ids]
        self.capsule_names = scene.capsule_names
        self.target_ids = [int(i) for i in target_ids]
        self.target_names = tuple(target_names)
        self.band_m, self.full_every = float(band_m), int(full_every)
        shape = (len(self.capsule_ids), len(self.target_ids))
        self.active = np.ones(shape[1], dtype=bool)
        self._d = np.empty(shape)
        self._odo_at = np.zeros(shape)
        self._contact = np.zeros(shape, dtype=bool)
        self._lb = np.empty(shape)
        self._fresh = np.zeros(shape, dtype=np.int64)  # cycle of each pair's last measurement
        self._pair_min = np.empty(shape)
        self.reset()

    def reset(self) -> None:
        """Forget everything measured (call after the odometer's reset)."""
        # -inf: never measured, so measured next cycle; +inf: inactive, never measured.
        self._d[:] = np.where(self.active, -np.inf, np.inf)
        self._contact[:] = False
        self._pair_min[:] = np.inf
        self._cycle = self.checks = self.collisions = self.collision_cycles = 0
        self._fresh[:] = -1
        self._touching_cycle = -1
        self.first_collision_time_s: float | None = None
        self.min_distance_m = np.inf
        self._min_pair: tuple[int, int] | None = None

    def set_active(self, index: int, active: bool = True) -> None:
        """Watch (or ignore) target ``index``; a newly watched target is measured next."""
        self.active[index] = active
        self._d[:, index] = -np.inf if active else np.inf
        self._contact[:, index] = False

    def measure(self, t: float) -> float:
        """Measure the pairs that could matter at time ``t`` [s].

        Returns:
            The smallest distance of any watched pair [m], exact (``inf`` when no target
            is active).
        """
        lb = self._lb
        np.subtract(self._odo_at, self.odometer.total[:, None], out=lb)
        lb += self._d
        if self._cycle % self.full_every == 0:
            rows, cols = np.nonzero(np.broadcast_to(self.active, lb.shape))
        else:
            # A pair in contact has lb <= 0 and is always re-measured, so contact flags of
            # pairs skipped here are necessarily False already.
            rows, cols = np.nonzero(lb < max(self.band_m, self.min_distance_m))
        self._cycle += 1
        cycle, fresh = self._cycle, self._fresh
        for s, k in zip(rows.tolist(), cols.tolist(), strict=True):
            self._measure_pair(s, k, t)
        # The smallest bound is exact once its pair has been measured this cycle: a measured
        # distance is the true one and every other pair's bound is already no smaller.
        while True:
            flat = int(lb.argmin())
            s, k = divmod(flat, lb.shape[1])
            if fresh[s, k] == cycle or not np.isfinite(lb[s, k]):
                break
            self._measure_pair(s, k, t)
        self.collision_cycles += bool(self._touching_cycle == cycle)
        return float(lb[s, k])

    def _measure_pair(self, s: int, k: int, t: float) -> None:
        dist = mujoco.mj_geomDistance(
            self.model, self.data, self.capsule_ids[s], self.target_ids[k], DISTMAX_M, None
        )
        self.checks += 1
        self._d[s, k], self._odo_at[s, k], self._lb[s, k] = dist, self.odometer.total[s], dist
        self._fresh[s, k] = self._cycle
        self._pair_min[s, k] = min(self._pair_min[s, k], dist)
        if dist < self.min_distance_m:
            self.min_distance_m, self._min_pair = dist, (s, k)
        touching = dist <= 0.0
        if touching:
            self._touching_cycle = self._cycle
            if not self._contact[s, k]:
                self.collisions += 1
                if self.first_collision_time_s is None:
                    self.first_collision_time_s = float(t)
        self._contact[s, k] = touching

    def contacts_since(self, allowed: dict[tuple[str, str], float]) -> list[str]:
        """``"<capsule> touched <target> (d mm deep)"`` for every pair that touched since
        the last call (or :meth:`reset`), except (capsule, target) pairs of ``allowed``
        no deeper than their value [m]; then forgets those minima. Exact: a pair in
        contact is measured in every cycle.
        """
        out = []
        for s, k in zip(*np.nonzero(self._pair_min <= 0.0), strict=True):
            pair, depth = (self.capsule_names[s], self.target_names[k]), -self._pair_min[s, k]
            if depth > allowed.get(pair, -1.0):
                out.append(f"{pair[0]} touched {pair[1]} ({depth * 1e3:.1f} mm deep)")
        self._pair_min[:] = np.inf
        return out

    def report(self) -> JudgeReport:
        """Summary of everything measured since :meth:`reset`."""
        pair = None
        if self._min_pair is not None:
            s, k = self._min_pair
            pair = (self.capsule_names[s], self.target_names[k])
        return JudgeReport(
            collisions=self.collisions,
            collision_cycles=self.collision_cycles,
            first_collision_time_s=self.first_collision_time_s,
            min_distance_m=float(self.min_distance_m),
            min_pair=pair,
            checks=self.checks,
            cycles=self._cycle,
            pairs=len(self.capsule_ids) * len(self.target_ids),
            band_m=self.band_m,
        )
