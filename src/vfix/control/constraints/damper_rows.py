r"""The fixture dampers' rows in one compiled call: the math is in
:mod:`vfix.control.constraints.fixture_damper`, this module computes it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vfix.control.constraints.braking import braked_upper, braking_speed
from vfix.control.constraints.reach import (
    null_space_reach,
    rate_limit_drop,
    rcm_null_projector,
)
from vfix.control.constraints.rival_points import rival_point
from vfix.robot.point_rows import normal_velocity_rows, point_velocity

KIND_CLOSEST = 0  # the pair's closest points this cycle
KIND_PLANE = 1  # a supporting plane kept after the closest feature switched
KIND_SLIDE = 2  # the sliding speed around a fixture's edge or vertex
KIND_PROFILE = 3  # the part of a braking profile beyond what the hard row asks
KIND_ONSET = 4  # the margin to the damper's bound decays at most exponentially
KIND_RIVAL = 5  # where the closest point jumps to when the axis turns: b side, a side (6)
KIND_NAMES = ("distance", "plane", "slide", "braking", "onset", "rival", "rival")
_EDGE, _VERTEX = 1, 2  # FeatureType values (numba compiles plain ints)
_CULLED = 4  # vfix.distance.broad_phase.CULLED
NO_BOUND = 1e20
#: The viability bound plans with this share of the deceleration the floor may use: the
#: budget :math:`\alpha` shrinks when the witness point's lever does during a brake.
VIABILITY_SHARE = 0.5
#: The braking profile uses at most this share of a row's reach, so that two rows braking
#: at once, or a row and the RCM's own correction, still fit in the rate limit together.
PROFILE_SHARE = 0.5
#: A closest-point row asks, as a hard constraint, for at most this share of its reach per
#: cycle; the rest of its braking profile is a comfort row (two dampers braking on
#: opposite sides of the shaft had no common solution with the RCM for 56 cycles of a
#: stress episode).
HARD_SHARE = 0.5
#: A sliding-speed row slows the slide at this share of the row's budget at most (it is
#: comfort, not safety: it must not compete with the distance rows for the rate limit).
SLIDE_SHARE = 0.0


@njit(cache=True)
def fixture_damper_rows(bound, parity, segments, dt):  # pragma: no cover  (compiled)
    """Fill the damper rows (module docstring) and the pairs' next memory.

    Args:
        bound: :class:`~vfix._bound_kernel.BoundArgs` of (pairs, features, radii, memory,
            settings, kinematics, twists, qdot_prev, out, scratch), below.
        parity: Which of the two memories is the last committed cycle's (0 or 1); the
            other is written for this cycle.
        segments: (S,2,3) capsule axes [m].
        dt: Period [s].

    Bound:
        pairs: (distance (S,M), point_on_segment, normal, point_on_fixture (S,M,3)).
        features: (feature_type, feature_index), (S,M) each.
        radii: (S,) capsule radii [m].
        memory: Two memories, each (ints (S,M,2) int64: feature, plane cycles; floats
            (S,M,8+kinds): plane [n, offset], kept plane, bounds by row kind [m/s] (inf:
            none; the closest row's braking profile in the ``KIND_CLOSEST`` slot, its
            nominal bound in the ``KIND_ONSET`` slot)); the committed one is read only.
        settings: (d_i, d_s, xi, plane lifetime [s], alpha_max, beta a, max_rows,
            the rate limit a [rad/s^2], the onset time tau_o [s]).
        kinematics: (J_world (6,n), capsule support (L,n), owner link of each capsule (S,),
            the lateral RCM rows J_r2 (2,n), the buffer of their null-space projector (n,n),
            written, the previous command (n,), the centre of the rate limit).
        twists: (M, 9) each fixture's (v [m/s], omega [rad/s], t [m]) in the base frame
            (:class:`~vfix.fixtures.FixtureMotion`; zeros: at rest).
        qdot_prev: (n,) previous command, corrected for this cycle's RCM rows
            (:attr:`Cycle.qdot_base`) [rad/s].
        out: (rows (K,n), lower (K,), upper (K,), each row's (s, m, kind) (3,K) int64).
        scratch: :func:`damper_scratch` for S x M pairs (allocating its ~17 work arrays
            in each call cost ~5,000 instructions).

    Returns:
        (rows written, of which closest-point rows (first), smallest distance of any pair
        [m]).
    """
    (pairs, features, radii, memories, settings, kinematics, twists, qdot_prev, out,
     scratch, hulls) = bound.args  # fmt: skip
    X, G, pivots = hulls
    memory, next_memory = memories[parity], memories[1 - parity]
    distance, p_seg, normal, p_fix = pairs
    ftype, fidx = features
    feat, cycles = memory[0][:, :, 0], memory[0][:, :, 1]
    plane, kept, last_u = memory[1][:, :, :4], memory[1][:, :, 4:8], memory[1][:, :, 8:]
    n_feat, n_cycles = next_memory[0][:, :, 0], next_memory[0][:, :, 1]
    n_plane, n_kept = next_memory[1][:, :, :4], next_memory[1][:, :, 4:8]
    n_last_u = next_memory[1][:, :, 8:]
    n_last_u[:] = np.inf
    d_act, d_safe, xi = settings[0], settings[1], settings[2]
    alpha_max, beta_a = settings[4], settings[5]
    memory_cycles = int(np.ceil(settings[3] / dt))
    max_rows, accel = int(settings[6]), settings[7]
    onset_pole = settings[8] / (settings[8] + dt)
    J_world, support, owner_of, J_r2, rcm_null, qdot_last = kinematics
    rcm_null_projector(J_r2, rcm_null)
    rows, lower, upper, row_pairs = out
    out_s, out_m, out_kind = row_pairs[0], row_pairs[1], row_pairs[2]
    cap = rows.shape[0]
    S, M = distance.shape
    n = qdot_prev.size
    # Pairs the engine's broad phase culled (farther than its cull distance) get no row:
    # their rows are not even computed.
    n_live = 0
    live, cand_f, cand_i, pair_f, pair_owner, rival_row = scratch
    for s in range(S):
        for m in range(M):
            if ftype[s, m] != _CULLED:
                live[n_live] = s * M + m
                n_live += 1
    # At most three candidates a live pair (closest points, sliding speed, plane); each
    # field is written before it is read, for the candidate kinds that read it.
    cand_d, cand_p, cand_n = cand_f[0], cand_f[1], cand_f[2]
    cand_age, cand_rho = cand_f[3], cand_f[4]  # planes, sliding speeds
    cand_w = cand_f[5]  # the fixture's own speed along each candidate's row
    cand_s, cand_m, cand_kind = cand_i[0], cand_i[1], cand_i[2]
    cand_pair = cand_i[3]  # closest points: their live pair
    n_cand = 0
    d_min = np.inf
    # Every live pair's closest-point row, to know how fast the last command approaches it.
    pair_p, pair_n, pair_rows, pair_rate, pair_reach = pair_f
    pair_p, pair_n, pair_rows = pair_p[:n_live], pair_n[:n_live], pair_rows[:n_live]
    pair_owner = pair_owner[:n_live]
    for j in range(n_live):
        s, m = live[j] // M, live[j] % M
        pair_p[j], pair_n[j] = p_seg[s, m], normal[s, m]
        pair_owner[j] = owner_of[s]
    normal_velocity_rows(J_world, support, pair_owner, pair_p, pair_n, pair_rows)
    lp = -1  # the live pair's index, in the same (s, m) order as ``live``
    for s in range(S):
        for m in range(M):
            d = distance[s, m]
            d_min = min(d_min, d)
            if ftype[s, m] == _CULLED:  # no row, no memory: tracked afresh when it is back
                # Without a feature or a plane's cycles, the planes are never read again
                # (a pair's plane is kept only when its known feature switches).
                n_cycles[s, m], n_feat[s, m] = 0, -1
                continue
            lp += 1
            feature = ftype[s, m] * 1_000_000 + fidx[s, m]
            row = pair_rows[lp]
            # Rates relative to the fixture: its witness point moves at w along n.
            w = _fixture_speed(twists[m], p_fix[s, m], normal[s, m])
            rate, grow = -w, 0.0
            for j in range(n):
                rate += row[j] * qdot_prev[j]
                grow += abs(row[j])
            reach = null_space_reach(row, rcm_null, beta_a)
            pair_rate[lp], pair_reach[lp] = rate, reach
            decel = max(min(alpha_max, PROFILE_SHARE * reach), 1e-9)
            # Two cycles at the full rate limit: how fast the pair may approach by then.
            soon = rate + 2.0 * accel * dt * grow
            active = d < d_act or soon >= braking_speed(d - d_safe, VIABILITY_SHARE * decel, dt)
            n_cycles[s, m] = cycles[s, m]
            n_kept[s, m] = kept[s, m]
            if not active:
                n_cycles[s, m] = 0
            elif feat[s, m] >= 0 and feature != feat[s, m]:
                n_cycles[s, m] = memory_cycles
                n_kept[s, m] = plane[s, m]
            n_feat[s, m] = feature
            for a in range(3):
                n_plane[s, m, a] = normal[s, m, a]
            n_plane[s, m, 3] = (
                normal[s, m, 0] * p_fix[s, m, 0]
                + normal[s, m, 1] * p_fix[s, m, 1]
                + normal[s, m, 2] * p_fix[s, m, 2]
            )
            if active:
                cand_d[n_cand], cand_s[n_cand], cand_m[n_cand] = d, s, m
                cand_kind[n_cand] = KIND_CLOSEST
                cand_pair[n_cand] = lp
                cand_w[n_cand] = w
                n_cand += 1
                if d > 0.0 and pivots[s]:
                    n_cand = _rivals(
                        s, m, segments[s], p_seg[s, m], radii[s], support[owner_of[s]],
                        J_world, X, G, twists[m], qdot_prev, rcm_null, settings, dt,
                        rival_row, cand_f, cand_i, n_cand,
                    )  # fmt: skip
            if active and (ftype[s, m] == _EDGE or ftype[s, m] == _VERTEX) and d > 0.0:
                # The witness point's velocity under the last command, less its approach.
                t = point_velocity(J_world, support[owner_of[s]], p_seg[s, m], qdot_prev)
                vn = t[0] * normal[s, m, 0] + t[1] * normal[s, m, 1] + t[2] * normal[s, m, 2]
                for a in range(3):
                    t[a] -= vn * normal[s, m, a]
                speed = np.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
                if speed > 1e-6:
                    cand_d[n_cand], cand_s[n_cand], cand_m[n_cand] = d, s, m
                    cand_kind[n_cand] = KIND_SLIDE
                    cand_p[n_cand] = p_seg[s, m]
                    for a in range(3):
                        cand_n[n_cand, a] = t[a] / speed
                    cand_rho[n_cand] = d + radii[s]
                    cand_w[n_cand] = _fixture_speed(twists[m], p_fix[s, m], cand_n[n_cand])
                    n_cand += 1
            if n_cycles[s, m] > 0:
                n_cycles[s, m] -= 1
                nk = n_kept[s, m]
                a_, b_ = segments[s, 0], segments[s, 1]
                da = nk[0] * a_[0] + nk[1] * a_[1] + nk[2] * a_[2]
                db = nk[0] * b_[0] + nk[1] * b_[1] + nk[2] * b_[2]
                d_plane = nk[3] - max(da, db) - radii[s]
                if d_plane > d_safe:
                    cand_d[n_cand], cand_s[n_cand], cand_m[n_cand] = d_plane, s, m
                    cand_kind[n_cand] = KIND_PLANE
                    cand_p[n_cand] = b_ if db > da else a_
                    cand_n[n_cand] = nk[:3]
                    cand_age[n_cand] = (memory_cycles - n_cycles[s, m]) * dt
                    cand_w[n_cand] = _fixture_speed(twists[m], cand_p[n_cand], cand_n[n_cand])
                    n_cand += 1
    # Every closest-point (safety) row is kept, the closest first: a pair left without one
    # could approach unbounded, so the capacity follows the pairs (FixtureDamper.fit).
    # The comfort rows (planes, sliding speed) take what is left of max_rows, the closest
    # first, as a suffix the filter can drop.
    chosen = np.argsort(cand_d[:n_cand], kind="mergesort")
    kinds = cand_kind[chosen]
    safety = chosen[kinds == KIND_CLOSEST]
    rivals = chosen[kinds >= KIND_RIVAL]  # safety rows too, after the closest points
    n_closest = safety.size
    budget = max(max_rows - n_closest - rivals.size, 0)
    comfort = chosen[(kinds != KIND_CLOSEST) & (kinds < KIND_RIVAL)][:budget]
    order = np.concatenate((safety, rivals, comfort))
    k = order.size
    for i in range(k):
        c = order[i]
        out_s[i], out_m[i], out_kind[i] = cand_s[c], cand_m[c], cand_kind[c]
    # Closest-point rows were computed for every pair above; only the rival and comfort
    # rows' are new.
    n_safe = n_closest + rivals.size
    comfort = order[n_closest:]
    normal_velocity_rows(
        J_world, support, owner_of[out_s[n_closest:k]], cand_p[comfort], cand_n[comfort],
        rows[n_closest:k],
    )  # fmt: skip
    extra = k  # braking-profile rows are appended after the comfort rows
    for i in range(k):
        c, s, m, kind = order[i], out_s[i], out_m[i], out_kind[i]
        if kind == KIND_CLOSEST:
            rows[i] = pair_rows[cand_pair[c]]
            rate, reach = pair_rate[cand_pair[c]], pair_reach[cand_pair[c]]
        else:
            rate = -cand_w[c]
            for j in range(n):
                rate += rows[i, j] * qdot_prev[j]
            reach = null_space_reach(rows[i], rcm_null, beta_a)
        decel = min(alpha_max, PROFILE_SHARE * reach)
        gap = cand_d[c] - d_safe
        u = braking_speed(gap, VIABILITY_SHARE * decel, dt)
        if cand_d[c] < d_act and kind < KIND_RIVAL:  # a rival row: the viability only
            u = min(u, xi * gap / (d_act - d_safe))
        lower[i] = -NO_BOUND
        if kind == KIND_SLIDE:  # around the edge at most sqrt(alpha rho): v^2 / rho <= alpha
            upper[i] = max(np.sqrt(decel * cand_rho[c]), rate - SLIDE_SHARE * decel * dt)
        elif kind == KIND_PLANE:  # never asks for a change: the last command meets it
            upper[i] = max(u + decel * cand_age[c], rate)
        else:
            profile = braked_upper(u, last_u[s, m, kind], rate, decel, reach, dt)
            # Hard: half the reach at most; the rest of the profile as a comfort row.
            upper[i] = max(u, rate - HARD_SHARE * reach * dt, profile)
            if rate > braking_speed(gap, decel, dt):
                # A breach is certain at alpha: the comfort row asks for what the whole
                # rate limit can do from qdot_base (the hard row: half the reach at most).
                drop = rate_limit_drop(rows[i], rcm_null, accel * dt, qdot_prev, qdot_last)
                profile = min(profile, max(u, rate - drop))
            n_last_u[s, m, kind] = profile
            if profile < upper[i] and extra < cap:
                rows[extra] = rows[i]
                upper[extra], lower[extra] = profile + cand_w[c], -NO_BOUND
                out_s[extra], out_m[extra], out_kind[extra] = s, m, KIND_PROFILE
                extra += 1
            # Onset: the margin u - c may shrink at most as exp(-t / tau_o), braking at
            # the row's budget at most (a comfort row never asks for what cannot be done).
            if kind != KIND_CLOSEST:  # a rival row: no onset row (comfort; its own slot)
                upper[i] += cand_w[c]
                continue
            margin_prev = last_u[s, m, KIND_ONSET] - rate
            n_last_u[s, m, KIND_ONSET] = u
            onset = max(u - onset_pole * margin_prev, rate - decel * dt)
            fresh = margin_prev == np.inf  # the pair had no row last cycle
            if (
                onset_pole > 0.0
                and not fresh
                and margin_prev > 0.0
                and onset < upper[i]
                and extra < cap
            ):
                rows[extra] = rows[i]
                upper[extra], lower[extra] = onset + cand_w[c], -NO_BOUND
                out_s[extra], out_m[extra], out_kind[extra] = s, m, KIND_ONSET
                extra += 1
        upper[i] += cand_w[c]  # back from the fixture's frame to the arm's rate
    return extra, n_safe, d_min


def damper_scratch(S: int, M: int, n: int) -> tuple:
    """Work arrays of :func:`fixture_damper_rows` for S capsules x M fixtures and n
    joints: (live pairs, candidates' floats (d, p, n, age, rho, w) and ints (s, m, kind,
    pair), pairs' floats (p, n, row, rate, reach), pairs' owner links); at most five
    candidates a pair (closest points, two rivals, sliding speed, plane), and a row's
    buffer (n,) for the rivals' test.
    """
    pairs, candidates = S * M, 5 * S * M
    cand_f = (
        np.empty(candidates), np.empty((candidates, 3)), np.empty((candidates, 3)),
        np.empty(candidates), np.empty(candidates), np.empty(candidates),
    )  # fmt: skip
    cand_i = tuple(np.empty(candidates, np.int64) for _ in range(4))
    pair_f = (
        np.empty((pairs, 3)), np.empty((pairs, 3)), np.empty((pairs, n)), np.empty(pairs),
        np.empty(pairs),
    )  # fmt: skip
    live, owners = np.empty(pairs, np.int64), np.empty(pairs, np.int64)
    return live, cand_f, cand_i, pair_f, owners, np.empty(n)


@njit(cache=True)
def _fixture_speed(twist, p, direction):  # pragma: no cover  (compiled)
    r"""Speed [m/s] along ``direction`` of the fixture point ``p`` [m]: :math:`u^T (v +
    \omega \times (p - t))` with ``twist`` = (v, omega, t).
    """
    rx, ry, rz = p[0] - twist[6], p[1] - twist[7], p[2] - twist[8]
    vx = twist[0] + twist[4] * rz - twist[5] * ry
    vy = twist[1] + twist[5] * rx - twist[3] * rz
    vz = twist[2] + twist[3] * ry - twist[4] * rx
    return direction[0] * vx + direction[1] * vy + direction[2] * vz


@njit(cache=True)
def _rivals(s, m, segment, witness, radius, support, J_world, X, G, twist, qdot_base, rcm_null,
            settings, dt, row, cand_f, cand_i, n_cand):  # fmt: skip  # pragma: no cover
    r"""Append the pair's rival rows (module docstring of
    :mod:`~vfix.control.constraints.fixture_damper`, "Rivals"; the points:
    :func:`~vfix.control.constraints.rival_points.rival_point`) to the candidates; returns
    the new candidate count. A rival gets a row only if, like a pair beyond :math:`d_i`,
    its approach could reach its own viability bound within two cycles of the full rate
    limit.
    """
    cand_d, cand_p, cand_n, cand_w = cand_f[0], cand_f[1], cand_f[2], cand_f[5]
    cand_s, cand_m, cand_kind = cand_i[0], cand_i[1], cand_i[2]
    d_safe, alpha_max, beta_a, accel = settings[1], settings[4], settings[5], settings[7]
    for end in range(2):  # toward b, then toward a
        found, p, x, dist, direction = rival_point(segment, witness, radius, m, X, G, end)
        if not found:
            continue
        nx, ny, nz = direction[0], direction[1], direction[2]
        cx, cy, cz = p[1] * nz - p[2] * ny, p[2] * nx - p[0] * nz, p[0] * ny - p[1] * nx
        rate, grow = 0.0, 0.0
        for j in range(row.size):
            r = nx * J_world[0, j] + ny * J_world[1, j] + nz * J_world[2, j]
            r += cx * J_world[3, j] + cy * J_world[4, j] + cz * J_world[5, j]
            row[j] = r * support[j]
            rate += row[j] * qdot_base[j]
            grow += abs(row[j])
        w = _fixture_speed(twist, x, direction)
        reach = null_space_reach(row, rcm_null, beta_a)
        decel = max(min(alpha_max, PROFILE_SHARE * reach), 1e-9)
        gap = dist - radius - d_safe
        soon = rate - w + 2.0 * accel * dt * grow
        if soon < braking_speed(gap, VIABILITY_SHARE * decel, dt):
            continue
        cand_d[n_cand], cand_s[n_cand], cand_m[n_cand] = dist - radius, s, m
        cand_kind[n_cand] = KIND_RIVAL + end
        for k in range(3):
            cand_p[n_cand, k] = p[k]
            cand_n[n_cand, k] = direction[k]
        cand_w[n_cand] = w
        n_cand += 1
    return n_cand
