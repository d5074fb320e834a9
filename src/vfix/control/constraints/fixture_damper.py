r"""Fixture dampers: no capsule of the arm may cross a fixture, and none approaches faster
than it can stop.

For a capsule-fixture pair at distance :math:`d` with unit normal :math:`n` (capsule to
fixture) and witness point :math:`p` on the capsule axis, the distance changes at
:math:`\dot d = -n^T J_p \dot q` (:mod:`vfix.robot.point_rows`). The row bounds the
approach rate :math:`c = n^T J_p \dot q`:

.. math::

    c \le u = \max\!\Big(\underbrace{\min\big(\xi \tfrac{d - d_s}{d_i - d_s},\;
    \bar v_{\alpha/2}(d - d_s)\big)}_{u_{nominal}},\;
    \min(u_{prev}, c_{prev}) - \alpha\Delta t,\; c_{prev} - \beta a \Delta t
    \|n^T J_p\|_1\Big)

* the velocity damper :math:`\xi (d - d_s)/(d_i - d_s)` (Kanoun / Faverjon-Tournassoud),
  applied below the activation distance :math:`d_i`, converges to :math:`d_s`;
* the viability bound :math:`\bar v` (:mod:`~vfix.control.constraints.braking`) keeps
  the approach slow enough to stop before :math:`d_s` at *half* the row's deceleration
  budget :math:`\alpha`: the budget depends on the configuration (a link's lever shrinks
  as it turns), and a brake planned at :math:`\alpha` stopped 1 mm late in a stress
  episode where the lever halved during the brake;
* the braking profile (:func:`~vfix.control.constraints.braking.braked_upper`), with
  :math:`c_{prev} = n^T J_p \dot q_{base}` and :math:`u_{prev}` the pair's bound last
  cycle (:math:`\dot q_{base}` is the last command plus the least change that meets this
  cycle's RCM rows, :attr:`~vfix.control.constraints.Cycle.qdot_base`: the correction of
  the shaft's drift moves the rows too, and measured from the bare last command a damper
  asked for a change the RCM correction had already used up), makes the bound reachable
  from the previous command within the rate limit: a row that enters while the arm
  approaches fast (or whose normal turned) brakes the arm at :math:`\alpha`, whatever
  the row's own turning adds, instead of demanding an impossible jump. This is also what
  keeps the command smooth when rows enter. The hard row asks for at most half the reach
  per cycle, :math:`\max(u_{nominal}, c_{prev} - \tfrac12\rho\Delta t, u_{profile})`;
  where the profile asks for more, it is a second, comfort row (kind ``braking``).

The budget :math:`\alpha = \min(\alpha_{max}, \tfrac12 \rho)` [m/s^2] with the reach
:math:`\rho = \beta a \|rN\|_2^2 / \|rN\|_\infty`, the row :math:`r = n^T J_p`
and :math:`N` the null-space projector of the lateral RCM rows: changing :math:`\dot q`
by :math:`-\beta a\Delta t\, N r^T / \|rN\|_\infty` moves no joint by more than
:math:`\beta a\Delta t`, leaves the RCM rows' rate unchanged (the shaft stays pivoting
about the trocar) and lowers :math:`c` by :math:`\beta a\Delta t \|rN\|_2^2 /
\|rN\|_\infty`. :math:`\beta = 1/2` leaves the
other half of the rate limit to the RCM's own corrections and the other rows, and the
profile plans with half the reach (two rows braking at once still fit: with the full
reach, a plane row and its pair's closest-point row made the problem infeasible in a
stress episode). :math:`\alpha_{max}` bounds the deceleration felt at the instrument.
:math:`\rho` is the braking profile's reach term.

Which pairs get a row: every pair closer than :math:`d_i`, and every farther pair whose
viability bound :math:`\bar v(d - d_s)` could bind within two cycles: where
:math:`c_{prev} + 2 a\Delta t \|n^T J_p\|_1 \ge \bar v` (the rate limit lets the
approach grow by :math:`a\Delta t \|n^T J_p\|_1` per cycle), so a fast link is braked
before it is near; at most ``max_rows``, the closest first.

Plane memory (anti-chatter): when a pair's closest feature switches (face to edge, edge
to vertex), last cycle's supporting plane :math:`\{x: n^T x = o\}` is kept as a second
row. The fixture lies beyond that plane, so the plane distance
:math:`o - \max(n^T a, n^T b) - r` of the capsule :math:`[a, b]` is a lower bound of
:math:`d`; its row is built at the capsule end nearest the plane, and only while the
plane distance exceeds :math:`d_s` (a plane must never push the arm). A plane row only
keeps the approach toward the old plane from growing: its bound is never below the last
command's rate on it, :math:`u = \max(u_{nominal}, c_{prev})`. The plane lets go
gradually: its bound is raised by :math:`\alpha` per second of its age,
:math:`u + \alpha\,t_{age}`, and it is dropped after :math:`\xi / \alpha_{max}`
seconds, when its bound has grown past the damper's largest speed. A plane that was
holding the arm back thus releases it at the row's deceleration budget, not in one
cycle (dropping a binding plane at once let the tip jump from 0.04 to 0.12 m/s in
12 ms, 6.6 m/s^2, on ``paper_box``).

Sliding speed: a capsule sliding at speed :math:`v_t` around a fixture's edge or vertex
at distance :math:`d` follows a curve of radius :math:`\rho = d + r` (the level set of
the distance), so the witness point accelerates by :math:`v_t^2/\rho` (3.3 m/s^2 at
0.1 m/s and 3 mm). Where the closest feature is an edge or a vertex, a row along the
witness point's sliding direction :math:`t` under the last command bounds
:math:`t^T J_p \dot q \le \max(\sqrt{\alpha\rho}, t^T J_p \dot q_{prev})`: the slide
may not speed up past the speed whose turn costs :math:`\alpha`.

Moving fixtures (an organ that breathes, :class:`~vfix.fixtures.FixtureMotion`): the
fixture's witness point moves at :math:`\dot p_f = v + \omega \times (p_f - t)`, so
:math:`\dot d = -(c - w)` with :math:`w = n^T \dot p_f` (the dynamic velocity-field
inequality of Marinho et al., T-RO 2019). Every rate above is taken relative to the
fixture, :math:`c_{prev} - w`, and every bound is shifted back, :math:`c \le u + w`:
the damper, the viability bound and the braking profile hold in the fixture's frame, and
a fixture moving toward a resting capsule (:math:`w < 0`) makes the row ask the arm to
move away by :math:`|w|`, within the rate limit (the profile's floor stays reachable:
:math:`c_{prev} - \tfrac12\rho\Delta t`). ``fixture_velocity=False`` leaves
:math:`w = 0`: the static assumption, for comparison.

Planes, sliding-speed rows and the braking profile's remainder are *comfort* rows: the
filter's rows are written with the closest-point (safety) rows first and the comfort
rows as a suffix, which the filter
passes as soft constraints (daqp), or drops when a backend that takes them as hard finds
no solution (:class:`~vfix.control.ControlStatus` ``COMFORT_RELAXED``). Safety never
rests on them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vfix.control.constraints.base import ConstraintFamily, Cycle
from vfix.control.constraints.braking import braked_upper, braking_speed
from vfix.control.constraints.reach import null_space_reach, rcm_null_projector
from vfix.robot.point_rows import normal_velocity_rows, point_velocity

KIND_CLOSEST = 0  # the pair's closest points this cycle
KIND_PLANE = 1  # a supporting plane kept after the closest feature switched
KIND_SLIDE = 2  # the sliding speed around a fixture's edge or vertex
KIND_PROFILE = 3  # the part of a braking profile beyond what the hard row asks
_KIND_NAMES = ("distance", "plane", "slide", "braking")
_EDGE, _VERTEX = 1, 2  # FeatureType values (numba compiles plain ints)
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
def fixture_damper_rows(  # pragma: no cover  (compiled)
    pairs,
    features,
    capsules,
    memory,
    next_memory,
    settings,
    kinematics,
    twists,
    qdot_prev,
    dt,
    out,
):
    """Fill the damper rows (module docstring) and the pairs' next memory.

    Args:
        pairs: (distance (S,M), point_on_segment, normal, point_on_fixture (S,M,3)).
        features: (feature_type, feature_index), (S,M) each.
        capsules: (segments (S,2,3) [m], radii (S,) [m]).
        memory: (feature (S,M) int64, plane (S,M,4) [n, offset], plane_cycles (S,M) int64,
            kept_plane (S,M,4), bounds (S,M,2) [closest row, plane row; inf: none] [m/s])
            of the last committed cycle; read only.
        next_memory: The same arrays, written for this cycle.
        settings: (d_i, d_s, xi, plane lifetime [s], alpha_max, beta a, max_rows,
            the rate limit a [rad/s^2]).
        kinematics: (J_world (6,n), capsule support (L,n), owner link of each capsule (S,),
            the RCM rows' null-space projector (n,n)).
        twists: (M, 9) each fixture's (v [m/s], omega [rad/s], t [m]) in the base frame
            (:class:`~vfix.fixtures.FixtureMotion`; zeros: at rest).
        qdot_prev: (n,) previous command, corrected for this cycle's RCM rows
            (:attr:`Cycle.qdot_base`) [rad/s].
        dt: Period [s].
        out: (rows (K,n), lower (K,), upper (K,), pair s (K,), pair m (K,), kind (K,)).

    Returns:
        (rows written, of which closest-point rows (first), smallest distance of any pair
        [m]).
    """
    distance, p_seg, normal, p_fix = pairs
    ftype, fidx = features
    segments, radii = capsules
    feat, plane, cycles, kept, last_u = memory
    n_feat, n_plane, n_cycles, n_kept, n_last_u = next_memory
    n_last_u[:] = np.inf
    d_act, d_safe, xi = settings[0], settings[1], settings[2]
    alpha_max, beta_a = settings[4], settings[5]
    memory_cycles = int(np.ceil(settings[3] / dt))
    max_rows, accel = int(settings[6]), settings[7]
    J_world, support, owner_of, rcm_null = kinematics
    rows, lower, upper, out_s, out_m, out_kind = out
    S, M = distance.shape
    cand_d = np.empty(3 * S * M)
    cand_s = np.empty(3 * S * M, np.int64)
    cand_m = np.empty(3 * S * M, np.int64)
    cand_kind = np.empty(3 * S * M, np.int64)
    cand_p = np.empty((3 * S * M, 3))
    cand_n = np.empty((3 * S * M, 3))
    cand_age = np.zeros(3 * S * M)
    cand_rho = np.zeros(3 * S * M)
    cand_pair = np.full(3 * S * M, -1, np.int64)  # closest-point rows: their pair_rows row
    n_cand = 0
    d_min = np.inf
    # Every pair's closest-point row, to know how fast the last command approaches it.
    n = qdot_prev.size
    pair_p, pair_n = np.empty((S * M, 3)), np.empty((S * M, 3))
    pair_owner = np.empty(S * M, np.int64)
    for s in range(S):
        for m in range(M):
            pair_p[s * M + m], pair_n[s * M + m] = p_seg[s, m], normal[s, m]
            pair_owner[s * M + m] = owner_of[s]
    pair_rows = normal_velocity_rows(
        J_world, support, pair_owner, pair_p, pair_n, np.empty((S * M, n))
    )
    pair_rate, pair_reach = np.empty(S * M), np.empty(S * M)
    cand_w = np.zeros(3 * S * M)  # the fixture's own speed along each candidate's row
    for s in range(S):
        for m in range(M):
            d = distance[s, m]
            d_min = min(d_min, d)
            feature = ftype[s, m] * 1_000_000 + fidx[s, m]
            row = pair_rows[s * M + m]
            # Rates relative to the fixture: its witness point moves at w along n.
            w = _fixture_speed(twists[m], p_fix[s, m], normal[s, m])
            rate, grow = -w, 0.0
            for j in range(n):
                rate += row[j] * qdot_prev[j]
                grow += abs(row[j])
            reach = null_space_reach(row, rcm_null, beta_a)
            pair_rate[s * M + m], pair_reach[s * M + m] = rate, reach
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
                cand_pair[n_cand] = s * M + m
                cand_w[n_cand] = w
                n_cand += 1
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
    # The closest pairs win the capacity; within it the safety rows come first, so that
    # the comfort rows (planes, sliding speed) are a suffix the filter can drop.
    chosen = np.argsort(cand_d[:n_cand], kind="mergesort")[:max_rows]
    safety = chosen[cand_kind[chosen] == KIND_CLOSEST]
    order = np.concatenate((safety, chosen[cand_kind[chosen] != KIND_CLOSEST]))
    k = order.size
    for i in range(k):
        c = order[i]
        out_s[i], out_m[i], out_kind[i] = cand_s[c], cand_m[c], cand_kind[c]
    # Closest-point rows were computed for every pair above; only the comfort rows' are new.
    n_safe = safety.size
    comfort = order[n_safe:]
    normal_velocity_rows(
        J_world, support, owner_of[out_s[n_safe:k]], cand_p[comfort], cand_n[comfort],
        rows[n_safe:k],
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
        if cand_d[c] < d_act:
            u = min(u, xi * gap / (d_act - d_safe))
        lower[i] = -NO_BOUND
        if kind == KIND_SLIDE:  # around the edge at most sqrt(alpha rho): v^2 / rho <= alpha
            upper[i] = max(np.sqrt(decel * cand_rho[c]), rate - SLIDE_SHARE * decel * dt)
        elif kind == KIND_PLANE:  # never asks for a change: the last command meets it
            upper[i] = max(u + decel * cand_age[c], rate)
        else:
            profile = braked_upper(u, last_u[s, m, kind], rate, decel, reach, dt)
            n_last_u[s, m, kind] = profile
            # Hard: half the reach at most; the rest of the profile as a comfort row.
            upper[i] = max(u, rate - HARD_SHARE * reach * dt, profile)
            if profile < upper[i] and extra < rows.shape[0]:
                rows[extra] = rows[i]
                upper[extra], lower[extra] = profile + cand_w[c], -NO_BOUND
                out_s[extra], out_m[extra], out_kind[extra] = s, m, KIND_PROFILE
                extra += 1
        upper[i] += cand_w[c]  # back from the fixture's frame to the arm's rate
    return extra, n_safe, d_min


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


class PairMemory:
    """Per-pair memory of the damper, double-buffered: ``write`` fills ``next``,
    ``advance`` swaps it in (sized on first use and whenever the fixture count changes).
    """

    def __init__(self) -> None:
        self.shape: tuple[int, int] | None = None

    def fit(self, S: int, M: int) -> None:
        """Size both buffers for S capsules x M fixtures; fresh (empty) memory if the shape
        changed, untouched otherwise.
        """
        if self.shape != (S, M):
            self.shape = (S, M)
            self.current, self.next = self._fresh(S, M), self._fresh(S, M)

    @staticmethod
    def _fresh(S: int, M: int):
        return (
            np.full((S, M), -1, np.int64),
            np.zeros((S, M, 4)),
            np.zeros((S, M), np.int64),
            np.zeros((S, M, 4)),
            np.full((S, M, 3), np.inf),
        )

    def advance(self) -> None:
        """Swap ``next`` in as ``current`` (the cycle's command was sent)."""
        if self.shape is not None:
            self.current, self.next = self.next, self.current


class FixtureDamper(ConstraintFamily):
    r"""Brake-aware velocity dampers between the arm's capsules and every fixture (module
    docstring). Rows go into the inequality part: :math:`-\infty \le c \le u`.

    Args:
        fixtures: The live fixture set.
        engine: The distance engine on it.
        capsule_indices: Robot capsule index of each constrained capsule (S,).
        capsule_names: Every robot capsule's name (for labels).
        radii: Radii of the constrained capsules [m], (S,).
        activation_distance_m, safety_distance_m, damper_speed_mps: :math:`d_i, d_s, \xi`.
        max_decel_mps2: :math:`\alpha_{max}` [m/s^2].
        decel_per_m: :math:`\beta a` [1/s^2].
        max_rows: Row capacity.
        fixture_velocity: Account for the fixtures' own motion (module docstring).
    """

    def __init__(
        self, fixtures, engine, capsule_indices, capsule_names, radii, *, activation_distance_m,
        safety_distance_m, damper_speed_mps, max_decel_mps2, decel_per_m, max_accel_rad_s2,
        max_rows, fixture_velocity=True,
    ) -> None:  # fmt: skip
        self.fixtures, self.engine = fixtures, engine
        self.fixture_velocity = bool(fixture_velocity)
        self._twists = np.zeros((0, 9))
        self._motion_version = -1
        self.capacity = 2 * int(max_rows)  # each closest-point row may add a profile row
        self._caps = np.asarray(capsule_indices, dtype=np.int64)
        self._names = capsule_names
        self._radii = np.asarray(radii, dtype=float)
        self._settings = np.array(
            [activation_distance_m, safety_distance_m, damper_speed_mps,
             damper_speed_mps / max_decel_mps2, max_decel_mps2, decel_per_m, max_rows,
             max_accel_rad_s2],
            dtype=float,
        )  # fmt: skip
        self._memory = PairMemory()
        self._s = np.zeros(self.capacity, np.int64)
        self._m = np.zeros(self.capacity, np.int64)
        self._kind = np.zeros(self.capacity, np.int64)
        self._fixture_names: tuple[str, ...] = ()
        self._rcm_null = np.zeros((0, 0))  # the RCM null-space projector, sized on use
        self._bound = None  # the engine result the kernel arguments below were taken from
        self.min_distance_m = np.inf
        self.safety_rows = 0  # the first rows of the last write: closest points

    def _bind(self, res, robot) -> None:
        """The kernel's argument tuples over the engine's result buffers and the robot's,
        taken once per result object (the engine reuses its buffers until the fixture
        set changes): building them each cycle cost ~4 µs.
        """
        self._bound = res
        self._memory.fit(*res.distance.shape)
        self._fixture_names = res.fixture_names
        if self._rcm_null.shape != (robot.nq, robot.nq):
            self._rcm_null = np.eye(robot.nq)
        self._pairs = (res.distance, res.point_on_segment, res.normal, res.point_on_fixture)
        self._features = (res.feature_type, res.feature_index)
        self._kinematics = (robot.J_world, robot.capsule_support, self._caps, self._rcm_null)
        self._twists = np.zeros((len(self._fixture_names), 9))
        self._motion_version = -1

    def _read_twists(self) -> None:
        """Each fixture's (v, omega, t) in the engine's fixture order (zeros at rest)."""
        version, motions = self.fixtures.motions_snapshot()
        for m, name in enumerate(self._fixture_names):
            motion = motions.get(name)
            if motion is None:
                self._twists[m] = 0.0
            else:
                self._twists[m, 0:3] = motion.linear_velocity_mps
                self._twists[m, 3:6] = motion.angular_velocity_rad_s
                self._twists[m, 6:9] = motion.translation_m
        self._motion_version = version

    def write(self, cycle: Cycle, rows, lower, upper) -> int:
        """Query the distances, write the damper rows (safety rows first, then comfort
        rows) and the pairs' next memory, and set ``min_distance_m`` and ``safety_rows``;
        returns the number of rows (0 without fixtures).
        """
        self.min_distance_m, self.safety_rows = np.inf, 0
        if len(self.fixtures) == 0:
            return 0
        robot = cycle.robot
        segments = robot.capsule_segments()[self._caps]
        res = self.engine.query(segments, self._radii)
        if res is not self._bound:
            self._bind(res, robot)
        if self.fixture_velocity and self.fixtures.motion_version != self._motion_version:
            self._read_twists()
        rcm_null_projector(cycle.J_r2, self._rcm_null)
        k, self.safety_rows, self.min_distance_m = fixture_damper_rows(
            self._pairs,
            self._features,
            (segments, self._radii),
            self._memory.current,
            self._memory.next,
            self._settings,
            self._kinematics,
            self._twists,
            cycle.qdot_base,
            cycle.dt,
            (rows, lower, upper, self._s, self._m, self._kind),
        )
        return k

    def labels(self, count: int) -> tuple[str, ...]:
        """``kind[capsule,fixture]`` of each row, kind one of distance, plane, slide, braking."""
        return tuple(
            f"{_KIND_NAMES[kind]}[{self._names[self._caps[s]]},{self._fixture_names[m]}]"
            for s, m, kind in zip(self._s[:count], self._m[:count], self._kind[:count], strict=True)
        )

    def advance(self) -> None:
        """Take the pairs' memory (features, planes, bounds) the last write computed."""
        self._memory.advance()

    def reset(self) -> None:
        """Forget the pairs' memory and the bound engine result."""
        self._memory, self._bound = PairMemory(), None
