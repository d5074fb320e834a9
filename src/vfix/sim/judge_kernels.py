"""The judge's measurement cycle in one compiled call (:class:`vfix.sim.judge.PairJudge`).

:func:`measure_cycle` lists the pairs due, measures them with MuJoCo's C
``mj_geomDistance`` (:mod:`vfix.sim.mujoco_c`), then measures the pair of the smallest
bound until that bound is a fresh measurement, and keeps the books: the contact events,
their first time, the smallest distance and its pair. In Python the same cycle took
~20 µs for a few pairs, most of it the interpreter around ~1 µs of C per pair.

Its state lives in two arrays the judge reads back: ``counts`` (int64, indexed by the
``COUNT_*`` constants) and ``reals`` (float64, ``REAL_*``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from vfix.sim.mujoco_c import geom_distance

#: ``mj_geomDistance`` stops at this distance [m]: farther pairs are reported at it (a valid
#: lower bound for the schedule; every organ of a scene is much closer than this).
DISTMAX_M = 1.0

COUNT_CYCLE, COUNT_CHECKS, COUNT_COLLISIONS, COUNT_COLLISION_CYCLES = 0, 1, 2, 3
#: The last cycle with a pair in contact (-1: none), and the smallest distance's pair.
COUNT_TOUCHING_CYCLE, COUNT_MIN_CAPSULE, COUNT_MIN_TARGET = 4, 5, 6
N_COUNTS = 7
#: The smallest distance seen [m], the first contact's time [s] (NaN: none yet).
REAL_MIN_DISTANCE, REAL_FIRST_COLLISION = 0, 1
N_REALS = 2


@njit(cache=True)
def due_pairs(  # pragma: no cover  (compiled)
    odo_at, total, tgt_at, tgt_total, d, active, lb, pairs, full, threshold
):
    """Write every pair's lower bound ``lb = d - (total - odo_at) - (tgt_total - tgt_at)``
    [m] and list in ``pairs`` the pairs to measure now: every active pair when ``full``,
    else those whose bound is below ``threshold`` [m]; returns their number.
    """
    count = 0
    for s in range(lb.shape[0]):
        for k in range(lb.shape[1]):
            lb[s, k] = ((odo_at[s, k] - total[s]) + d[s, k]) + (tgt_at[s, k] - tgt_total[k])
            if active[k] if full else lb[s, k] < threshold:
                pairs[count, 0], pairs[count, 1] = s, k
                count += 1
    return count


@njit(cache=True)
def unproven_minimum(lb, fresh, cycle):  # pragma: no cover  (compiled)
    """Flat index of the smallest bound ``lb`` if its pair was not measured this ``cycle``
    (``fresh``; and it is finite), else -1: the smallest bound is then exact.
    """
    flat = np.argmin(lb)
    s, k = divmod(flat, lb.shape[1])
    if fresh[s, k] == cycle or not np.isfinite(lb[s, k]):
        return -1
    return flat


@njit(cache=True)
def measure_cycle(bound, t):  # pragma: no cover  (compiled)
    """One judge cycle at time ``t`` [s] (module docstring); returns the smallest bound,
    exact [m]. ``bound.args`` = (schedule, books, geoms, band_m, full_every) with
    schedule = (odo_at, total, tgt_at, tgt_total, d, active, lb, pairs, fresh) as
    :func:`due_pairs` takes them, books = (pair_min, contact, counts, reals) and
    geoms = (capsule_ids, target_ids, (function, model, data) addresses).
    """
    schedule, books, _, band_m, full_every = bound.args
    odo_at, total, tgt_at, tgt_total, d, active, lb, pairs, fresh = schedule
    counts, reals = books[2], books[3]
    full = counts[COUNT_CYCLE] % full_every == 0
    smallest = reals[REAL_MIN_DISTANCE]
    threshold = smallest if smallest > band_m else band_m
    n_due = due_pairs(odo_at, total, tgt_at, tgt_total, d, active, lb, pairs, full, threshold)
    counts[COUNT_CYCLE] += 1
    if lb.size == 0:  # no target: a scene without fixtures, or without protected organs
        return np.inf
    cycle = counts[COUNT_CYCLE]
    for i in range(n_due):
        _measure_pair(bound, pairs[i, 0], pairs[i, 1], t)
    # The smallest bound is exact once its pair has been measured this cycle: a measured
    # distance is the true one and every other pair's bound is already no smaller.
    while True:
        flat = unproven_minimum(lb, fresh, cycle)
        if flat < 0:
            break
        _measure_pair(bound, flat // lb.shape[1], flat % lb.shape[1], t)
    if counts[COUNT_TOUCHING_CYCLE] == cycle:
        counts[COUNT_COLLISION_CYCLES] += 1
    return lb.min()


@njit(cache=True)
def _measure_pair(bound, s, k, t):  # pragma: no cover  (compiled)
    schedule, (pair_min, contact, counts, reals), geoms, _, _ = bound.args
    odo_at, total, tgt_at, tgt_total, d, _, lb, _, fresh = schedule
    capsule_ids, target_ids, (function, model, data) = geoms
    dist = geom_distance(function, model, data, capsule_ids[s], target_ids[k], DISTMAX_M)
    counts[COUNT_CHECKS] += 1
    d[s, k], odo_at[s, k], lb[s, k] = dist, total[s], dist
    tgt_at[s, k] = tgt_total[k]
    fresh[s, k] = counts[COUNT_CYCLE]
    if dist < pair_min[s, k]:
        pair_min[s, k] = dist
    if dist < reals[REAL_MIN_DISTANCE]:
        reals[REAL_MIN_DISTANCE] = dist
        counts[COUNT_MIN_CAPSULE], counts[COUNT_MIN_TARGET] = s, k
    touching = dist <= 0.0
    if touching:
        counts[COUNT_TOUCHING_CYCLE] = counts[COUNT_CYCLE]
        if not contact[s, k]:
            counts[COUNT_COLLISIONS] += 1
            if math.isnan(reals[REAL_FIRST_COLLISION]):
                reals[REAL_FIRST_COLLISION] = t
    contact[s, k] = touching
