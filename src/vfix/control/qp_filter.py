r"""QP velocity filter: the operator's tip velocity, filtered so no capsule of the arm
crosses a fixture, with the shaft held through the trocar, and never a command the arm
cannot follow.

Each cycle solves, over joint velocities :math:`\dot q \in \mathbb{R}^n`,

.. math::

    \min_{\dot q}\; w_t \|J_{tip}\dot q - v^*\|^2 + w_f \|J_{tip}(\dot q - \dot q_{prev})\|^2
    + w_\rho (z^T J_\omega \dot q - \rho^*)^2
    + w_r \|J_r \dot q + K r\|^2 + \lambda \|\dot q\|^2
    + w_p \|\dot q - k_p (q_{home} - q)\|^2

subject to the rows of the constraint families (:mod:`vfix.control.constraints`),
stacked in one layout (:class:`~vfix.control.qp_backends.StackedQP`):

* :class:`~vfix.control.constraints.JointBox`: velocity limits, brake-aware position
  limits and the rate limit :math:`|\dot q - \dot q_{prev}| \le a\,dt`, as bounds that
  always contain a command within the rate limit;
* :class:`~vfix.control.constraints.RCMEquality` (or ``RCMBand``): shaft through trocar;
* :class:`~vfix.control.constraints.FixtureDamper`: brake-aware dampers of every
  capsule-fixture pair, with bounds reachable from the previous command.

The operator's tip velocity is first limited by the speed governor
(:mod:`vfix.control.speed_governor`): no joint is driven to its velocity limit, where the
RCM equality would have no room (status ``CONSTRAINED`` while it limits).

Feasible by construction, and what remains: each row family alone can be met within the
rate limit; their intersection with the RCM equality can still be empty. Then the
fallbacks of :mod:`vfix.control.qp_fallbacks` run, in order, each with its status.

Beyond a limit (a capsule below a fixture's :math:`d_s` by ``BREACH_TOLERANCE_M``: a
fixture added or moved onto the arm; the trocar past an insertion limit; the shaft off
the trocar by ``rcm_fallback_max_m``): the rows move back within the rate limit, and the
cycle is ``RECOVERING``, its message naming what and how far (a fallback of the world).

:meth:`QPFilter.build` returns the problem without solving and without changing the
filter's state; :meth:`~vfix.control.Controller.step` builds, solves, and only then lets
the families take their new state.
"""

from __future__ import annotations

import math
import time

import numpy as np

from vfix._bound_kernel import bind_kernel, caller_array, kernel_array
from vfix._log import logger
from vfix.control import constraints, qp_fallbacks, qp_kernels
from vfix.control._validate import capsule_indices
from vfix.control.breach_text import rcm_off_text
from vfix.control.constraints import Cycle, FixtureDamper, JointBox, RCMBand, RCMEquality
from vfix.control.controller import ControlDiagnostics, Controller, ControlOutput, ControlStatus
from vfix.control.haptic_proxy import HapticProxy
from vfix.control.qp_backends import NO_BOUND, SolveOutcome, StackedQP, make_backend
from vfix.control.qp_cycle import fixed_part
from vfix.control.qp_kernels import COST_WEIGHTS, check_and_clip
from vfix.control.qp_params import QPFilterParams
from vfix.control.roll_stage import RollStage
from vfix.control.speed_governor import SpeedGovernor
from vfix.distance import DistanceEngine
from vfix.errors import InvalidInputError
from vfix.fixtures import Fixture, FixtureSet
from vfix.robot import RobotModel

_FEASIBILITY_TOL = 1e-6  # accepted constraint violation of a solver's answer
#: A capsule this far below the safety distance [m] makes the cycle ``RECOVERING``: the
#: dampers converge to d_s from above, and a discrete step may undershoot it by microns.
BREACH_TOLERANCE_M = 1e-4


class QPFilter(Controller):
    """Whole-arm QP velocity filter with the RCM (see the module docstring).

    Args:
        robot: Kinematic model.
        fixtures: Live fixture set.
        trocar_in_base: Trocar point [m], (3,).
        params: Gains and limits.
        solver: ``"daqp"`` (default: bit-reproducible, fastest here), ``"proxsuite"``
            (persistent, warm-started) or any qpsolvers solver name.
        distance_backend: DistanceEngine backend (``"tracker"``, ``"brute"``, ``"coal"``).

    Attributes:
        damper, rcm, box: The constraint families.
        haptic: The proxy spring of the master force, or None.
    """

    name = "qp"
    params_type = QPFilterParams
    params: QPFilterParams

    def __init__(
        self,
        robot: RobotModel,
        fixtures: FixtureSet,
        trocar_in_base: np.ndarray,
        *,
        params: QPFilterParams | None = None,
        solver: str = "daqp",
        distance_backend: str = "tracker",
    ) -> None:
        super().__init__(robot, fixtures, trocar_in_base, params)
        p = self.params
        self._breach_below_m = p.safety_distance_m - BREACH_TOLERANCE_M
        names = robot.capsule_names
        caps = np.array(capsule_indices(names, p.capsules), dtype=np.int64)
        n, a = robot.nq, p.max_joint_accel_rad_s2
        self.rate_limit_rad_s2 = self.stop_decel_rad_s2 = a
        decel_per_m = p.brake_share * a
        self.box = JointBox(
            robot.q_lower, robot.q_upper, robot.v_max, margin_rad=p.joint_limit_margin_rad,
            gain_per_s=p.joint_limit_gain_per_s, max_accel_rad_s2=a,
        )  # fmt: skip
        equality, gain = p.rcm_mode == "equality", p.rcm_gain_per_s
        self.rcm = RCMEquality(gain) if equality else RCMBand(gain, p.rcm_band_m, decel_per_m)
        self.damper = FixtureDamper(
            fixtures,
            DistanceEngine(fixtures, backend=distance_backend, cull_distance_m=p.broad_phase_m),
            caps, names,
            robot.capsule_radii[caps], activation_distance_m=p.activation_distance_m,
            safety_distance_m=p.safety_distance_m, damper_speed_mps=p.damper_speed_mps,
            max_decel_mps2=p.max_approach_decel_mps2, decel_per_m=decel_per_m,
            max_accel_rad_s2=a, max_rows=p.max_distance_rows,
            onset_time_s=p.damper_onset_time_s, fixture_velocity=p.fixture_velocity,
        )  # fmt: skip
        haptic = p.haptic_stiffness_n_per_m, p.haptic_leak_time_s, p.haptic_max_offset_m
        self.haptic = HapticProxy(*haptic, p.tip_filter_time_s) if p.haptic else None
        home = robot.home_q if robot.home_q is not None else (robot.q_lower + robot.q_upper) / 2
        self._home = kernel_array(home)
        self._rcm = np.zeros(3), np.zeros((3, n))  # r and J_r; the cycle holds their rows 0:2
        self.insertion = constraints.InsertionLimits(
            self._rcm, robot.tip_along_shaft_m, p.insertion_margin_m, p.joint_limit_gain_per_s,
            decel_per_m,
        )  # fmt: skip
        self._equalities = (self.rcm,) if equality else ()
        rest = (self.insertion, self.damper)
        self._inequalities = rest if equality else (self.rcm, *rest)
        self._counts = [f.capacity for f in self._inequalities[:-1]] + [0]  # the damper's vary
        self.solver = solver
        self._weights = np.array([getattr(p, name) for name in COST_WEIGHTS], dtype=float)
        self._cycle = Cycle(
            robot, self._home, self.qdot_prev, 1e-3, self.trocar_in_base,
            self._rcm[0][:2], self._rcm[1][:2], np.zeros(n),
        )  # fmt: skip
        self._q_est = kernel_array(self._home).copy()  # where the arm is, for a stop
        self.governor = SpeedGovernor(
            self.qdot_prev, robot.v_max, robot.tip_linear_jacobian, robot.tip_roll_row,
            p.speed_headroom,
        )  # fmt: skip
        self.roll = RollStage(robot, self.governor.tip_jacobian, self.qdot_prev, self._home, p)
        self._allocate()
        constraints.warm_up()
        qp_kernels.warm_up()
        self._warm_up(distance_backend)

    def _allocate(self) -> None:
        """The stacked problem for the families' capacities, the backend for its size, and
        the fixed part's kernel bound to it (again when the damper's capacity grows).
        """
        n, p = self.robot.nq, self.params
        n_eq = sum(f.capacity for f in self._equalities)
        n_in = sum(f.capacity for f in self._inequalities)
        self._qp = qp = StackedQP(
            np.zeros((n, n)), np.zeros(n), np.zeros((n_eq + n_in, n)),
            np.full(n + n_eq + n_in, -NO_BOUND), np.full(n + n_eq + n_in, NO_BOUND), n_eq, 0,
        )  # fmt: skip
        # Every family but the last (the damper) fills its capacity, so each one's slice of
        # the stacked problem is fixed: views taken once (slicing them per cycle cost ~2 µs).
        row, slices = 0, []
        for family in (*self._equalities, *self._inequalities):
            end = row + family.capacity
            rows = slice(n + row, n + end)
            slices.append((qp.M[row:end], qp.lo[rows], qp.hi[rows]))
            row = end
        # fixed_part writes the RCM's rows (the first family in either mode) and the box;
        # every other family writes its own, each cycle, in _assemble.
        self._written = [
            (i, family, *slices[len(self._equalities) + i])
            for i, family in enumerate(self._inequalities)
            if family is not self.rcm
        ]
        self.backend = make_backend(self.solver, n, n_eq, n_in, p.solver_eps_abs)
        self._fixed_part = bind_kernel(
            fixed_part,
            (
                (*self.robot.kernel_args, self.trocar_in_base), self._rcm,
                (self._weights, self._home, qp.H, qp.g), self.rcm.kernel_args(*slices[0]),
                self.box.kernel_args(qp.lo[:n], qp.hi[:n]), self.qdot_prev,
                self._cycle.qdot_base,
            ),
            self._home, np.zeros(3), 0.0, 1e-3,  # q, v_des, roll rate, dt: as step passes them
        )  # fmt: skip
        self._sized_for = self.damper.fixtures.version

    # --- state --------------------------------------------------------------------------
    def _reset_state(self, q: np.ndarray) -> None:
        np.copyto(self._q_est, q)
        self.robot.update(q)  # the governor's first cycle reads the tip's rows at q
        self.governor.remember()
        self.roll.reset()
        for family in (*self._equalities, *self._inequalities):
            family.reset()
        self.backend.reset()
        if self.haptic is not None:
            self.haptic.reset()

    def _warm_up(self, distance_backend: str) -> None:
        """Compile the damper kernel for the engine's array types, on a probe fixture."""
        tetrahedron = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float) * 0.01
        probe = Fixture.from_points(tetrahedron, merge_radius=1e-6, inflation=1.0, name="probe")
        probe = FixtureSet([probe])
        damper = self.damper
        live = damper.fixtures, damper.engine
        damper.fixtures, damper.engine = probe, DistanceEngine(probe, distance_backend)
        try:
            self._assemble(self._home, np.zeros(3), 1e-3, 0.0)
        finally:
            damper.fixtures, damper.engine = live
        # No compilation in a control cycle (not even the first after a fixture is added):
        # the live engine's first query allocates its buffers, the first step loads every
        # kernel of the step's path, here.
        self.step(self._home, np.zeros(3), 1e-3)
        self.reset(self._home)

    # --- build --------------------------------------------------------------------------
    def build(self, q: np.ndarray, v_des: np.ndarray, dt: float, roll_rate: float = 0.0):
        """This cycle's QP as a ``qpsolvers.Problem`` (active rows only), without solving
        and without changing the filter's state. Same inputs as :meth:`step`.

        Raises:
            InvalidInputError: Bad ``q``, ``v_des`` or ``dt``.
        """
        q = kernel_array(self.robot.check_q(q))
        try:
            v_des, dt, roll_rate = caller_array(v_des), float(dt), float(roll_rate)
        except (TypeError, ValueError):
            v_des = None
        finite = v_des is not None and v_des.shape == (3,) and np.all(np.isfinite(v_des))
        if not (finite and math.isfinite(roll_rate) and 0 < dt < math.inf):
            raise InvalidInputError(
                "v_des must be 3 finite numbers [m/s], dt a finite number > 0 [s] and "
                "roll_rate a finite number [rad/s]"
            )
        return self._assemble(q, v_des, dt, roll_rate).to_problem()

    @property
    def row_labels(self) -> tuple[str, ...]:
        """Labels of the inequality rows of the last built problem, in row order."""
        return sum((f.labels(k) for f, k in zip(self._inequalities, self._counts, strict=True)), ())

    def _assemble(self, q, v_des, dt, roll_rate) -> StackedQP:
        fixtures = self.damper.fixtures
        if fixtures.version != self._sized_for:  # fixtures added: room for their pairs?
            self._sized_for = fixtures.version
            if self.damper.fit(len(fixtures)):
                self._allocate()
        qp, cycle = self._qp, self._cycle
        cycle.q, cycle.dt = q, dt
        v_des, self.roll.rate = self.governor.target(v_des, roll_rate)
        # Kinematics, RCM, cost, the RCM rows and the box: one compiled call.
        self._fixed_part(q, v_des, self.roll.rate, dt)
        for i, family, rows, lower, upper in self._written:
            self._counts[i] = family.write(cycle, rows, lower, upper)
        qp.n_in = sum(self._counts)
        qp.n_soft = self._counts[-1] - self.damper.safety_rows  # the comfort rows, last
        return qp

    # --- solve --------------------------------------------------------------------------
    def _solve(self, qp: StackedQP) -> tuple[np.ndarray | None, SolveOutcome, str]:
        x, outcome = self.backend.solve(qp)
        if x is None:
            return None, outcome, f"QP {outcome.value} ({self.backend.name})"
        violation = check_and_clip(x, qp.M, qp.lo, qp.hi, qp.n_hard, _FEASIBILITY_TOL)
        if violation > _FEASIBILITY_TOL:
            why = f"QP answer of {self.backend.name} breaks a constraint by {violation:.2e}"
            return None, SolveOutcome.NOT_CONVERGED, why
        return x, outcome, ""

    def _step(self, q, v_des, dt, roll_rate, t0) -> ControlOutput:
        np.copyto(self._q_est, q)
        qp = self._assemble(q, v_des, dt, roll_rate)
        n_rows = self._counts[-1]
        active = n_rows or self.governor.active or self.insertion.active
        status = ControlStatus.CONSTRAINED if active else ControlStatus.OK
        staged = self.roll.before(qp, q, dt)  # only while a roll is asked (or dies out)
        x, outcome, message = self._solve(qp)
        x = self.roll.after(qp, x, self._solve) if staged else x
        conflicting: tuple[str, ...] = ()
        full, soft = qp.n_in, qp.n_soft
        comfort = full - soft
        if x is None and soft:  # a backend that took the comfort rows as hard ones
            labels, qp.n_in, qp.n_soft = self.row_labels, comfort, 0
            x, outcome, message = self._solve(qp)
            if x is not None:
                status, conflicting = ControlStatus.COMFORT_RELAXED, labels[comfort:]
                message = "QP infeasible: comfort rows dropped"
        if x is None and self._equalities:
            x = self._solve_soft_rcm(qp)
            if x is not None:
                status, conflicting = ControlStatus.RCM_RELAXED, ("rcm_x", "rcm_y")
                message = f"{message}: RCM softened, fixtures kept"
        if x is None:
            infeasible = outcome is SolveOutcome.INFEASIBLE
            status = ControlStatus.HOLD_INFEASIBLE if infeasible else ControlStatus.HOLD_SOLVER
            conflicting = self.row_labels + self.rcm.labels(2 if self._equalities else 0)
            x = self._solve_braking(qp, soft)
            message = f"{message}: controlled stop" + ("" if x is None else ", RCM kept")
        qp.n_in, qp.n_soft = full, soft
        if staged and not status.is_fallback and (binding := self.roll.shortfall(qp, x)):
            status, conflicting = ControlStatus.CONSTRAINED, binding  # no message: normal
        if breach := self._breach_message(x):  # the blind stop's too: its rows were written
            status = ControlStatus.RECOVERING if not status.is_fallback else status
            message = "; ".join(filter(None, (message, breach)))
        self._advance()  # the command is final either way: the families take their state
        force, stop = np.zeros(3), status.is_safe_fallback
        if x is None:  # the blind stop
            x = Controller._hold(self, status, message, t0).qdot
        if self.haptic is not None:  # a stop pulls nothing
            J = self.robot.tip_linear_jacobian
            v_prev = J @ self.qdot_prev
            force = self.haptic.release() if stop else self.haptic.force(J @ x, v_des, v_prev, dt)
        return self._output(x, force, status, n_rows, conflicting, message, t0)

    def _output(self, x, force, status, n_rows, conflicting, message, t0) -> ControlOutput:
        r2 = self._cycle.r2
        diagnostics = ControlDiagnostics(  # positional (keywords cost 0.6 µs more): rows,
            n_rows, self.damper.min_distance_m, math.hypot(r2[0], r2[1]),  # d, rcm error,
            (time.perf_counter_ns() - t0) / 1e3, conflicting, message,  # step time [µs]
        )  # fmt: skip
        return ControlOutput(x, force, status, diagnostics)

    def _breach_message(self, x: np.ndarray | None = None) -> str:
        """What is beyond its limit (the shaft off the trocar by more than
        ``rcm_fallback_max_m``, a joint that command ``x`` takes past its limit, the
        trocar's insertion, a capsule inside a fixture's safety distance) and what the rows
        do about it; "" if nothing.
        """
        r2, rcm = self._cycle.r2, ""
        off = math.hypot(r2[0], r2[1])
        if off > self.params.rcm_fallback_max_m:  # the RCM rows bring it back (was OK)
            rcm = f"{rcm_off_text(off)}: moving it back"
        joint = "" if x is None else self.box.breach_message(self._q_est, x, self._cycle.dt)
        near = self.damper.min_distance_m < self._breach_below_m
        pair = self.damper.breach_message(self.trocar_in_base) if near else ""
        return "; ".join(filter(None, (rcm, joint, self.insertion.breach_message(), pair)))

    def _advance(self) -> None:
        for family in self._inequalities:
            family.advance()
        self.governor.remember()

    def _hold(self, status, message, t0, conflicting=(), q_now=None) -> ControlOutput:
        """A stop :meth:`step` did not solve for (bad input, a fault, the watchdog) where the
        arm is (``q_now`` if measured, else the last measurement moved on by the commands
        since): the braking QP, or at rest none, with that pose's RCM error and distance.
        """
        if q_now is not None:
            np.copyto(self._q_est, q_now)
        else:
            self._q_est += self.qdot_prev * self._dt
        if self.haptic is not None:  # a stop pulls nothing, nor keeps a pull for later
            self.haptic.release()
        moving = self.qdot_prev.any()
        try:
            qp = self._assemble(self._q_est, np.zeros(3), self._dt, 0.0)
            x = self._solve_braking(qp, qp.n_soft) if moving else np.zeros(self.robot.nq)
        except Exception:  # the state that failed may be corrupt: the blind stop
            logger.exception("%s: the braking QP failed, blind stop", self.name)
            return Controller._hold(self, status, message, t0, conflicting)
        if x is None or not np.all(np.isfinite(x)):
            x = Controller._hold(self, status, message, t0, conflicting).qdot
        elif moving:
            self._advance()
            message = f"{message}; RCM kept"
        message = "; ".join(filter(None, (message, self._breach_message())))
        return self._output(x, np.zeros(3), status, self._counts[-1], conflicting, message, t0)

    def _solve_braking(self, qp: StackedQP, n_soft: int) -> np.ndarray | None:
        """The stop of :func:`.qp_fallbacks.braking_problem` (``n_soft``: comfort rows)."""
        c = self._cycle
        end = qp.n_eq + sum(self._counts) - n_soft  # the damper's safety rows end there
        cone = qp_fallbacks.stop_cone(self.qdot_prev, self.stop_decel_rad_s2 * c.dt)
        rows = slice(end - self._counts[-1] + n_soft - 1, end)  # the insertion row first
        gain = constraints.discrete_gain(self.params.rcm_gain_per_s, c.dt)
        braking = qp_fallbacks.braking_problem(qp, c.J_r2, c.r2, gain, rows, cone)
        return None if braking is None else self._solve(braking)[0]

    def _solve_soft_rcm(self, qp: StackedQP) -> np.ndarray | None:
        """The answer of :func:`.qp_fallbacks.soft_rcm_problem` if it is acceptable."""
        c, p = self._cycle, self.params
        gain = constraints.discrete_gain(p.rcm_gain_per_s, c.dt)
        x, _, _ = self._solve(qp_fallbacks.soft_rcm_problem(qp, c.J_r2, c.r2, gain))
        acceptable = x is not None and qp_fallbacks.soft_rcm_acceptable(x, c, p.rcm_fallback_max_m)
        return x if acceptable else None
