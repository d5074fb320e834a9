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
* a certain breach: where the rate is past what braking at :math:`\alpha` stops in
  time, :math:`c_{prev} > \bar v_\alpha(d - d_s)` (a fixture added or moved just ahead
  of a fast instrument), the comfort profile asks for what the whole rate limit can do
  from :math:`\dot q_{base}` along :math:`-N r^T`
  (:func:`~vfix.control.constraints.reach.rate_limit_drop`) instead of :math:`\alpha`:
  the hard row keeps its formula, half the reach per cycle at most (it follows the lower
  profile down to that, not further: feasibility rests on it as before), and daqp meets
  the soft row as far as the box, the RCM and the other hard rows allow (from 0.3 m/s with
  10 mm to go, braking at 1.5 m/s^2 took the shaft 17 mm into the fixture; at the rate
  limit, ~8 m/s^2, it stops at :math:`d_s`). Comfort braking at :math:`\alpha` resumes
  once it stops in time again; runs that never meet a certain breach are unchanged.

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
before it is near. Every such pair gets its closest-point row, however many there are (a
pair left out could approach unbounded): the family's capacity follows the number of
capsule-fixture pairs (:meth:`FixtureDamper.fit`). ``max_rows`` bounds the comfort rows
below: they take what the closest-point rows leave of it, the closest first.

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

Onset (rows that start to bind must not kick the command): a velocity damper binds where
the falling bound :math:`u(d)` meets the approach :math:`c`, and from then on the arm must
follow :math:`\dot u = -u'(d)\,c`: a step of the acceleration (:math:`\xi c/(d_i - d_s)`,
0.5 m/s^2 in one cycle at 0.1 m/s) that no filter of the command can smooth, since the
row is hard. Each closest-point row therefore gets a comfort row that lets the margin
:math:`e = u - c` shrink no faster than :math:`e^{-t/\tau_o}`:

.. math::

    c_k \le u_k - \lambda\, (u_{k-1} - c_{prev}), \qquad \lambda = \frac{\tau_o}{\tau_o + \Delta t},

built while the last margin is positive. A margin that shrinks linearly (constant approach
onto a falling bound) meets it where :math:`e = \tau_o |\dot u|`, with the same slope, so
the braking starts with zero deceleration and grows at :math:`|\dot u|/\tau_o`; the hard row
never binds first. It also caps the acceleration toward a fixture at :math:`e/\tau_o`.
(Measured: the tip's jerk when a damper starts to bind fell from 120-350 to 2-5 m/s^3,
``tests/test_qp_filter.py``.)

Rivals (where the closest point jumps to): a pair's distance is the minimum over the
capsule's axis, :math:`d = \min_t d(t)`; each point's :math:`d(t)` is smooth, the minimum
is not. A shaft pivoting about the trocar beside a face that spans both sides of it (a
box 1.5 mm beside the shaft, 2 cm above and below the trocar) has its closest point at
one end of the face, receding at :math:`\ell\omega` (:math:`\ell` = 2 cm); when the axis
passes parallel to the face the closest point jumps to the other end, approaching:
:math:`\dot d` went from -14.5 to +14.5 mm/s in one cycle, 0.49 mm from :math:`d_s`, with
no row on that end (it was no pair's closest point) and a reach of 0.14 m/s^2 there; it
needed 1.5 mm to stop, and under a roll (joints 1 and 7 on their rate limits) the shaft
went 1.04 mm inside :math:`d_s`, into the fixture (all 30 roll variations of a fuzzer's
scene went below :math:`d_s`, the worst 3.1 mm into the box). The rows' one-cycle
prediction was right to 6e-8 m: not the second-order motion. The rival
(:mod:`~vfix.control.constraints.rival_points`) is the end of the flat part of
:math:`d(t)` toward each end of the axis, and gets a *hard* row of kind ``rival``: its
distance and normal across the axis only (an axial part let the insertion "brake" the
point while the face's end kept approaching), the viability bound at its own gap, the
braking profile and the hard share of :math:`u` (no damper term), admitted like a pair
beyond :math:`d_i` only where its approach could reach that bound within two cycles of
the full rate limit: the jump lands on a row already binding. Runs whose rivals never
approach so fast are unchanged, bit for bit. Only the shaft gets rivals: it pivots about
a point of its own axis, so the two ends move in opposite directions and the jump is the
whole :math:`2\ell\omega`; the search costs ~36 point distances a pair and cycle (on
every link, ``arm_links``' median step went from 49 to 557 µs). A face tilted by more
than ~11 deg against the axis is not flat (``RIVAL_SLOPE``): a heuristic, not a bound.

Planes, sliding-speed rows, onset rows and the braking profile's remainder are *comfort* rows: the
filter's rows are written with the closest-point (safety) rows first and the comfort
rows as a suffix, which the filter
passes as soft constraints (daqp), or drops when a backend that takes them as hard finds
no solution (:class:`~vfix.control.ControlStatus` ``COMFORT_RELAXED``). Safety never
rests on them.
"""

from __future__ import annotations

import numpy as np

from vfix._bound_kernel import bind_kernel, kernel_array
from vfix.control.breach_text import trocar_trap_text
from vfix.control.constraints.base import ConstraintFamily, Cycle
from vfix.control.constraints.damper_rows import (
    KIND_NAMES,
    damper_scratch,
    fixture_damper_rows,
)
from vfix.errors import ControllerError
from vfix.robot.capsule import SHAFT_CAPSULE_NAME

#: A pair's rows at most: closest point, braking profile, onset, two rivals and their
#: profiles (planes and sliding rows share ``max_rows``).
ROWS_PER_PAIR = 7


class PairMemory:
    """Per-pair memory of the damper, double-buffered: ``write`` fills the buffer that is
    not ``buffers[parity]`` (the committed one), ``advance`` flips ``parity`` (sized on
    first use and whenever the fixture count changes).
    """

    def __init__(self) -> None:
        self.shape: tuple[int, int] | None = None
        self.parity = 0

    def fit(self, S: int, M: int) -> None:
        """Size both buffers for S capsules x M fixtures; fresh (empty) memory if the shape
        changed, untouched otherwise.
        """
        if self.shape != (S, M):
            self.shape, self.parity = (S, M), 0
            self.buffers = self._fresh(S, M), self._fresh(S, M)

    @staticmethod
    def _fresh(S: int, M: int):
        # Two arrays, not five: each array a compiled call takes costs ~1000 instructions.
        ints = np.zeros((S, M, 2), np.int64)  # feature (-1: none), plane cycles
        ints[:, :, 0] = -1
        floats = np.zeros((S, M, 8 + len(KIND_NAMES)))  # plane, kept plane, bounds
        floats[:, :, 8:] = np.inf
        return ints, floats

    def advance(self) -> None:
        """Commit the buffer the last write filled (the cycle's command was sent)."""
        if self.shape is not None:
            self.parity = 1 - self.parity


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
        max_rows: Rows the closest-point and comfort rows share, the closest first; the
            closest-point rows are never left out (module docstring).
        onset_time_s: :math:`\tau_o` of the onset rows [s] (0: none).
        fixture_velocity: Account for the fixtures' own motion (module docstring).
    """

    def __init__(
        self, fixtures, engine, capsule_indices, capsule_names, radii, *, activation_distance_m,
        safety_distance_m, damper_speed_mps, max_decel_mps2, decel_per_m, max_accel_rad_s2,
        max_rows, onset_time_s=0.0, fixture_velocity=True,
    ) -> None:  # fmt: skip
        self.fixtures, self.engine = fixtures, engine
        self.fixture_velocity = bool(fixture_velocity)
        self._twists = np.zeros((0, 9))
        self._motion_version = -1
        self._max_rows = int(max_rows)
        self._caps = np.asarray(capsule_indices, dtype=np.int64)
        # Not every capsule, or not in the robot's order: gathered each cycle.
        self._subset = not np.array_equal(self._caps, np.arange(len(capsule_names)))
        self._names = capsule_names
        self._radii = kernel_array(radii)
        # The capsules that get rival rows (module docstring): the shaft, which pivots
        # about the trocar, a point of its own axis.
        self._pivots = np.array([capsule_names[c] == SHAFT_CAPSULE_NAME for c in self._caps])
        self._settings = np.array(
            [activation_distance_m, safety_distance_m, damper_speed_mps,
             damper_speed_mps / max_decel_mps2, max_decel_mps2, decel_per_m, max_rows,
             max_accel_rad_s2, onset_time_s],
            dtype=float,
        )  # fmt: skip
        self._memory = PairMemory()
        self.capacity = 0
        self.fit(len(fixtures))
        self._fixture_names: tuple[str, ...] = ()
        self._rcm_null = np.zeros((0, 0))  # the RCM null-space projector, sized on use
        self._bound = None  # the engine result, cycle and rows the kernel was bound to
        self._kernel = None
        self.min_distance_m = np.inf
        self.safety_rows = 0  # the first rows of the last write: closest points

    def fit(self, n_fixtures: int) -> bool:
        """Make room for every pair's rows with ``n_fixtures`` fixtures (pieces); returns
        whether the capacity grew (the filter then sizes its problem again). Each
        closest-point row may add two comfort rows (a braking profile and an onset row),
        and two rival rows, each with its braking profile.
        """
        needed = ROWS_PER_PAIR * max(self._max_rows, self._caps.size * int(n_fixtures))
        if needed <= self.capacity:
            return False
        self.capacity = needed
        self._row_pairs = np.zeros((3, needed), np.int64)  # each row's s, m, kind
        self._s, self._m, self._kind = self._row_pairs
        self._bound = None
        return True

    def _bind(self, bound, segments) -> None:
        """Bind the kernel (:func:`~vfix._bound_kernel.bind_kernel`) to the engine's result
        buffers, the robot's, the cycle's and the rows': once per ``bound`` = (result,
        cycle, rows, lower, upper), since the engine reuses its buffers until the fixture
        set changes and the filter its rows.
        """
        res, cycle, rows, lower, upper = bound
        robot = cycle.robot
        self._bound = bound
        self._packed = self.engine.packed  # the hulls the rivals' distances are taken to
        self._memory.fit(*res.distance.shape)
        self._fixture_names = res.fixture_names
        if self._rcm_null.shape != (robot.nq, robot.nq):
            self._rcm_null = np.eye(robot.nq)
        self._twists = np.zeros((len(self._fixture_names), 9))
        self._motion_version = -1
        self._kernel = bind_kernel(
            fixture_damper_rows,
            (
                (res.distance, res.point_on_segment, res.normal, res.point_on_fixture),
                (res.feature_type, res.feature_index), self._radii, self._memory.buffers,
                self._settings,
                (robot.J_world, robot.capsule_support, self._caps, cycle.J_r2, self._rcm_null,
                 cycle.qdot_prev),
                self._twists, cycle.qdot_base, (rows, lower, upper, self._row_pairs),
                damper_scratch(*res.distance.shape, robot.nq),
                (self._packed.X, self._packed.G, self._pivots),
            ),
            0, segments, 1e-3,  # parity, segments, dt: as write passes them
        )  # fmt: skip

    def _read_twists(self) -> None:
        """Each fixture's (v, omega, t) in the engine's fixture order (zeros at rest)."""
        version, motions = self.fixtures.motions_snapshot()
        for m, name in enumerate(self._fixture_names):
            motion = motions.get(name)
            self._twists[m] = 0.0 if motion is None else motion.twist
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
        segments = robot.capsule_segments()
        if self._subset:
            segments = segments[self._caps]
        res = self.engine.query(segments, self._radii)
        if ROWS_PER_PAIR * res.distance.size > self.capacity:  # the kernel would overrun
            raise ControllerError(
                f"{res.distance.shape[1]} fixtures were added after the filter sized its "
                f"problem for {self.capacity // ROWS_PER_PAIR} pairs' rows (another thread?): "
                "this cycle stops, the next one sizes it again"
            )
        bound = self._bound
        if (
            bound is None
            or res is not bound[0]
            or cycle is not bound[1]
            or rows is not bound[2]
            or lower is not bound[3]
            or upper is not bound[4]
            or self.engine.packed is not self._packed
        ):
            self._bind((res, cycle, rows, lower, upper), segments)
        if self.fixture_velocity and self.fixtures.motion_version != self._motion_version:
            self._read_twists()
        k, self.safety_rows, self.min_distance_m = self._kernel(
            self._memory.parity, segments, cycle.dt
        )
        return k

    def closest_pair(self) -> tuple[str, str, float]:
        """(capsule, fixture, distance [m]) of the closest pair of the last write."""
        d = self._bound[0].distance
        s, m = np.unravel_index(int(np.argmin(d)), d.shape)
        return self._names[self._caps[s]], self._fixture_names[m], float(d[s, m])

    def breach_message(self, trocar_in_base: np.ndarray) -> str:
        """The closest pair of the last write, inside the safety distance: which, how far,
        and, if its fixture contains the trocar, that it cannot get out.
        """
        capsule, fixture, d = self.closest_pair()
        text = (
            f"{capsule} {d * 1e3:.2f} mm from fixture {fixture!r}, inside its safety "
            f"distance {self._settings[1] * 1e3:.2f} mm: moving it out"
        )
        return text + trocar_trap_text(self.fixtures, fixture, trocar_in_base)

    def labels(self, count: int) -> tuple[str, ...]:
        """``kind[capsule,fixture]`` of each row, kind one of :data:`KIND_NAMES`."""
        return tuple(
            f"{KIND_NAMES[kind]}[{self._names[self._caps[s]]},{self._fixture_names[m]}]"
            for s, m, kind in zip(self._s[:count], self._m[:count], self._kind[:count], strict=True)
        )

    def advance(self) -> None:
        """Take the pairs' memory (features, planes, bounds) the last write computed."""
        self._memory.advance()

    def reset(self) -> None:
        """Forget the pairs' memory, the bound engine result and the features the engine
        tracked: the next cycles are those of a new damper.
        """
        self._memory, self._bound = PairMemory(), None
        self.engine.forget_tracking()
