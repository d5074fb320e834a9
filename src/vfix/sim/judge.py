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

A target that moves (a breathing organ, a mocap body) has an odometer of its own,
:math:`E_t`, adding up per cycle the displacement of its centre and its bounding radius
times the rotation angle (a point at radius :math:`r` moves at most
:math:`|\Delta c| + r\,\theta`), and the bound becomes
:math:`\ell_{st} = d_{st} - (D_s - D_s^0) - (E_t - E_t^0)`; a still target's
:math:`E_t` stays 0.

A pair is re-measured whenever :math:`\ell_{st} < \max(b, m)`, with :math:`b` the exact
band (``band_m``) and :math:`m` the smallest distance seen so far, and every pair at least
every ``full_every`` cycles; then the pair with the smallest bound is measured until that
smallest bound is a fresh measurement. Hence collision events, their first time, the
minimum clearance and the per-cycle minimum distance are all exactly what measuring every
pair every cycle would give (at cycle resolution), usually for a few calls per cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from vfix._bound_kernel import BoundKernels, bind_kernel
from vfix.errors import InvalidInputError
from vfix.sim import judge_kernels as jk
from vfix.sim.judge_kernels import DISTMAX_M
from vfix.sim.mujoco_c import GEOM_DISTANCE, addresses, check_pairs
from vfix.sim.scene import Scene


@njit(cache=True)
def _odometer_step(bound):  # pragma: no cover
    """Add each capsule's larger end-point displacement since ``ends`` to ``total`` [m] and
    store the new end points (one compiled call instead of ~10 numpy calls of ~1 µs);
    ``bound.args`` = (xpos, xmat, ids, half_length, ends, total).
    """
    xpos, xmat, ids, half_length, ends, total = bound.args
    for s in range(ids.size):
        g = ids[s]
        largest = 0.0
        for e in range(2):
            sign = 1.0 if e == 0 else -1.0
            d2 = 0.0
            for a in range(3):
                p = xpos[g, a] + sign * (xmat[g, 3 * a + 2] * half_length[s])
                step = p - ends[s, e, a]
                d2 += step * step
                ends[s, e, a] = p
            largest = max(largest, d2)
        total[s] += math.sqrt(largest)


@njit(cache=True)
def _target_step(bound):  # pragma: no cover
    r"""Add each moving target's displacement bound :math:`|\Delta c| + r\theta` since
    ``last_pos`` / ``last_mat`` to ``total`` [m] and store the new pose; ``bound.args`` =
    (xpos, xmat, ids, rbound, last_pos, last_mat, total).
    """
    xpos, xmat, ids, rbound, last_pos, last_mat, total = bound.args
    for k in range(ids.size):
        g = ids[k]
        dc2, trace = 0.0, 0.0
        for a in range(3):
            step = xpos[g, a] - last_pos[k, a]
            dc2 += step * step
            last_pos[k, a] = xpos[g, a]
        for i in range(9):  # trace(R_old^T R_new)
            trace += last_mat[k, i] * xmat[g, i]
            last_mat[k, i] = xmat[g, i]
        cos_angle = min(1.0, max(-1.0, 0.5 * (trace - 1.0)))
        total[k] += math.sqrt(dc2) + rbound[k] * math.acos(cos_angle)


class _GeomOdometer(BoundKernels):
    """An odometer whose compiled step reads MuJoCo's geom poses: ``_kernel`` is bound to
    ``(geom_xpos, geom_xmat, *self._kernel_state())``.
    """

    _bound_names = ("_step",)

    def _bind(self) -> None:
        d = self.scene.data  # its arrays stay the same for the scene's life
        self._step = bind_kernel(self._kernel, (d.geom_xpos, d.geom_xmat, *self._kernel_state()))


class TargetOdometer(_GeomOdometer):
    """Upper bound [m] of how far any point of each moving target geom has moved (module
    docstring); still targets stay at 0. Reads MuJoCo's kinematics.
    """

    _kernel = staticmethod(_target_step)

    def __init__(self, scene: Scene, target_ids, moving) -> None:
        self.scene = scene
        self.total = np.zeros(len(target_ids))
        self._index = np.flatnonzero(np.asarray(moving, dtype=bool))
        self._ids = np.asarray(target_ids, dtype=np.int64)[self._index]
        self._rbound = scene.model.geom_rbound[self._ids].copy()
        self._moved = np.zeros(self._index.size)
        self._pos, self._mat = np.zeros((self._index.size, 3)), np.zeros((self._index.size, 9))
        self._bind()

    def _kernel_state(self) -> tuple:
        return self._ids, self._rbound, self._pos, self._mat, self._moved

    @property
    def any_moving(self) -> bool:
        """Whether any target moves."""
        return self._index.size > 0

    def reset(self) -> None:
        """Start counting from the current kinematics."""
        d = self.scene.data
        self._pos[:], self._mat[:] = d.geom_xpos[self._ids], d.geom_xmat[self._ids]
        self.total[:] = 0.0

    def update(self) -> None:
        """Add this cycle's motion; call once after every kinematics update."""
        if self._index.size:
            self._moved[:] = self.total[self._index]
            self._step()
            self.total[self._index] = self._moved


class CapsuleOdometer(_GeomOdometer):
    """Upper bound [m] of the distance each robot capsule has moved (see module docstring)."""

    _kernel = staticmethod(_odometer_step)

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.ids = np.ascontiguousarray(scene.capsule_geom_ids, dtype=np.int64)
        self.half_length = scene.model.geom_size[self.ids, 1].copy()
        self.total = np.zeros(self.ids.size)
        self._ends = np.zeros((self.ids.size, 2, 3))
        self._bind()
        self.reset()

    def _kernel_state(self) -> tuple:
        return self.ids, self.half_length, self._ends, self.total

    def reset(self) -> None:
        """Start counting from the current kinematics."""
        self.update()
        self.total[:] = 0.0

    def update(self) -> None:
        """Add this cycle's motion; call once after every kinematics update."""
        self._step()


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


class PairJudge(BoundKernels):
    """Signed distances between the robot capsules and a set of target geoms.

    Args:
        scene: The compiled scene.
        odometer: The scene's shared :class:`CapsuleOdometer` (updated by the caller).
        target_ids: (T,) geom ids to watch; ``target_names`` their names.
        moving: (T,) which targets move (their bound gets a :class:`TargetOdometer`).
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
        moving=None,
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
        check_pairs(self.model, self.data, self.capsule_ids, self.target_ids, DISTMAX_M)
        self.band_m, self.full_every = float(band_m), int(full_every)
        shape = (len(self.capsule_ids), len(self.target_ids))
        self.active = np.ones(shape[1], dtype=bool)
        self._d = np.empty(shape)
        self._odo_at, self._tgt_at = np.zeros(shape), np.zeros(shape)
        moving = np.zeros(shape[1], dtype=bool) if moving is None else moving
        self.targets = TargetOdometer(scene, self.target_ids, moving)
        self._contact = np.zeros(shape, dtype=bool)
        self._lb = np.empty(shape)
        self._fresh = np.zeros(shape, dtype=np.int64)  # cycle of each pair's last measurement
        self._pair_min = np.empty(shape)
        self._counts = np.zeros(jk.N_COUNTS, dtype=np.int64)
        self._reals = np.zeros(jk.N_REALS)
        self._pairs = np.zeros((shape[0] * shape[1], 2), dtype=np.int64)
        self._bind()
        self.reset()

    _bound_names = ("_measure",)

    def _bind(self) -> None:
        schedule = (self._odo_at, self.odometer.total, self._tgt_at, self.targets.total,
                    self._d, self.active, self._lb, self._pairs, self._fresh)  # fmt: skip
        books = (self._pair_min, self._contact, self._counts, self._reals)
        ids = [np.array(i, dtype=np.int64) for i in (self.capsule_ids, self.target_ids)]
        geoms = (*ids, addresses(GEOM_DISTANCE, self.model, self.data))
        self._measure = bind_kernel(
            jk.measure_cycle, (schedule, books, geoms, self.band_m, self.full_every), 0.0
        )

    def reset(self) -> None:
        """Forget everything measured (call after the odometer's reset)."""
        self.targets.reset()
        self._tgt_at[:] = 0.0
        # -inf: never measured, so measured next cycle; +inf: inactive, never measured.
        self._d[:] = np.where(self.active, -np.inf, np.inf)
        self._contact[:] = False
        self._pair_min[:] = np.inf
        self._fresh[:] = -1
        self._counts[:] = 0
        self._counts[[jk.COUNT_TOUCHING_CYCLE, jk.COUNT_MIN_CAPSULE, jk.COUNT_MIN_TARGET]] = -1
        self._reals[jk.REAL_MIN_DISTANCE], self._reals[jk.REAL_FIRST_COLLISION] = np.inf, np.nan

    @property
    def checks(self) -> int:
        """``mj_geomDistance`` calls since :meth:`reset`."""
        return int(self._counts[jk.COUNT_CHECKS])

    @property
    def collisions(self) -> int:
        """Contact events since :meth:`reset` (a pair going from clear to touching)."""
        return int(self._counts[jk.COUNT_COLLISIONS])

    @property
    def collision_cycles(self) -> int:
        """Cycles with at least one pair touching since :meth:`reset`."""
        return int(self._counts[jk.COUNT_COLLISION_CYCLES])

    @property
    def first_collision_time_s(self) -> float | None:
        """Time of the first contact [s], or None."""
        t = float(self._reals[jk.REAL_FIRST_COLLISION])
        return None if math.isnan(t) else t

    @property
    def min_distance_m(self) -> float:
        """Smallest distance of any pair measured since :meth:`reset` [m] (inf: none)."""
        return float(self._reals[jk.REAL_MIN_DISTANCE])

    def set_active(self, index: int, active: bool = True) -> None:
        """Watch (or ignore) target ``index``; a newly watched target is measured next."""
        self.active[index] = active
        self._d[:, index] = -np.inf if active else np.inf
        self._contact[:, index] = False

    def measure(self, t: float) -> float:
        """Measure the pairs that could matter at time ``t`` [s]
        (:func:`~vfix.sim.judge_kernels.measure_cycle`).

        Returns:
            The smallest distance of any watched pair [m], exact (``inf`` when no target
            is active).
        """
        self.targets.update()
        return self._measure(float(t))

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
        s, k = self._counts[jk.COUNT_MIN_CAPSULE], self._counts[jk.COUNT_MIN_TARGET]
        pair = None if s < 0 else (self.capsule_names[s], self.target_names[k])
        return JudgeReport(
            collisions=self.collisions,
            collision_cycles=self.collision_cycles,
            first_collision_time_s=self.first_collision_time_s,
            min_distance_m=self.min_distance_m,
            min_pair=pair,
            checks=self.checks,
            cycles=int(self._counts[jk.COUNT_CYCLE]),
            pairs=len(self.capsule_ids) * len(self.target_ids),
            band_m=self.band_m,
        )
