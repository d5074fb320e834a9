r"""QP velocity filter: the operator's tip velocity, filtered so no capsule of the arm
crosses a fixture, with the shaft held through the trocar.

Each cycle solves, over joint velocities :math:`\dot q \in \mathbb{R}^n`,

.. math::

    \min_{\dot q}\; w_t \|J_{tip}\dot q - v^*\|^2 + w_\rho (z^T J_\omega \dot q - \rho^*)^2
    + \lambda \|\dot q\|^2 + w_p \|\dot q - k_p (q_{home} - q)\|^2

subject to

* distance rows, one per (capsule, fixture) pair closer than :math:`d_i` (velocity
  damper): :math:`\dot d = -n^T J_p \dot q \ge -\xi \frac{d - d_s}{d_i - d_s}`, with
  :math:`n` the unit normal from capsule to fixture and :math:`p` the witness point;
  where a pair's closest feature switched, the previous supporting plane is kept as a
  second row for a few cycles so the motion does not chatter along edges;
* RCM: :math:`J_{r,0:2}\dot q = -K r_{0:2}` (equality) or
  :math:`|r_{0:2} + \tau J_{r,0:2}\dot q| \le b` (band, :math:`\tau = 1/K`);
* joint position dampers, velocity limits and :math:`|\dot q - \dot q_{prev}| \le a\,dt`
  as box bounds.

The solver is one persistent proxsuite dense QP updated and warm-started every cycle, or
any qpsolvers backend by name. :meth:`QPFilter.build` returns the same problem as a
``qpsolvers.Problem`` for inspection. If the QP is infeasible the filter falls back, in
order: drop the acceleration limit; soften the RCM into a heavy cost term (fixture
rows keep priority), accepted only while the predicted RCM error stays within
``rcm_fallback_max_m``; hold (:math:`\dot q = 0`), naming the rows that conflicted.
"""

from __future__ import annotations

import time

import numpy as np
import proxsuite
import qpsolvers

from vfix.control import qp_kernels
from vfix.control.controller import ControlDiagnostics, Controller, ControlOutput, ControlStatus
from vfix.control.qp_kernels import assemble_cost, joint_bounds, max_violation, select_distance_rows
from vfix.control.qp_params import QPFilterParams
from vfix.distance import DistanceEngine
from vfix.errors import InvalidInputError, UnknownBackendError
from vfix.fixtures import Fixture, FixtureSet
from vfix.robot import RobotModel

_INF = 1e20  # proxsuite's "no bound"
_PLANE_MEMORY_CYCLES = 50
_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
_FEASIBILITY_TOL = 1e-6  # accepted constraint violation of a solver's answer
_SOFT_RCM_WEIGHT = 1e4  # the soft-RCM fallback's weight, against a tracking weight ~1


class QPFilter(Controller):
    """Whole-arm QP velocity filter with the RCM (see the module docstring).

    Args:
        robot: Kinematic model.
        fixtures: Live fixture set.
        trocar_in_base: Trocar point [m], (3,).
        params: Gains and limits.
        solver: ``"proxsuite"`` (persistent, warm-started) or a qpsolvers solver name.
        distance_backend: DistanceEngine backend (``"tracker"``, ``"brute"``, ``"coal"``).
    """

    name = "qp"

    def __init__(
        self,
        robot: RobotModel,
        fixtures: FixtureSet,
        trocar_in_base: np.ndarray,
        *,
        params: QPFilterParams | None = None,
        solver: str = "proxsuite",
        distance_backend: str = "tracker",
    ) -> None:
        super().__init__(robot, fixtures, trocar_in_base)
        self.params = params = params or QPFilterParams()
        if solver != "proxsuite" and solver not in qpsolvers.available_solvers:
            raise UnknownBackendError(
                f"QP solver {solver!r} is not available; use 'proxsuite' or one of "
                f"{qpsolvers.available_solvers} (other qpsolvers backends: pip install them)"
            )
        self.solver = solver
        names = robot.capsule_names
        wanted = names if params.capsules is None else params.capsules
        unknown = [c for c in wanted if c not in names]
        if unknown:
            raise InvalidInputError(f"unknown capsules {unknown}; the robot has {list(names)}")
        self._caps = np.array([names.index(c) for c in wanted], dtype=np.int64)
        self._radii = robot.capsule_radii[self._caps].copy()
        self.engine = DistanceEngine(fixtures, backend=distance_backend)

        n = robot.nq
        self._n_eq = 2 if params.rcm_mode == "equality" else 0
        self._n_band = 2 if params.rcm_mode == "band" else 0
        self._n_dist = params.max_distance_rows
        self._n_in = self._n_band + self._n_dist
        self._n_used = self._n_band
        self._H = np.zeros((n, n))
        self._g = np.zeros(n)
        self._A = np.zeros((self._n_eq, n))
        self._b = np.zeros(self._n_eq)
        self._C = np.zeros((self._n_in, n))
        self._l = np.full(self._n_in, -_INF)
        self._u = np.full(self._n_in, _INF)
        self._lb = np.zeros(n)
        self._ub = np.zeros(n)
        self._base_lb = np.zeros(n)
        self._base_ub = np.zeros(n)
        self._row_s = np.zeros(self._n_dist, dtype=np.int64)
        self._row_m = np.zeros(self._n_dist, dtype=np.int64)
        self._row_kind = np.zeros(self._n_dist, dtype=np.int64)
        self._row_fixtures: tuple[str, ...] = ()
        self._home = (
            robot.home_q if robot.home_q is not None else (robot.q_lower + robot.q_upper) / 2
        )
        # proxsuite's cost grows with its row count, and the count is fixed per object:
        # keep one warm-started object per capacity and use the smallest that fits.
        self._capacities = sorted(
            {min(self._n_band + c, self._n_in) for c in (2, 4, 8, 16)} | {self._n_in}
        )
        self._qps = {}
        qp_kernels.warm_up()
        self.reset(None)
        self._warm_up(distance_backend)

    # --- state --------------------------------------------------------------------------
    def reset(self, q: np.ndarray | None) -> None:
        """Forget the previous command, plane memory, warm starts and haptic offset."""
        self._qdot_prev = np.zeros(self.robot.nq)
        self._haptic_offset = np.zeros(3)
        self._pair_state_shape = None  # per-pair state, sized on the first query
        self._warm = set()

    def _pair_state(self, S: int, M: int) -> None:
        if self._pair_state_shape == (S, M):
            return
        self._pair_state_shape = (S, M)
        self._state_f = np.full((S, M), -1, dtype=np.int64)
        self._state_n = np.zeros((S, M, 3))
        self._state_off = np.zeros((S, M))
        self._mem_count = np.zeros((S, M), dtype=np.int64)
        self._mem_n = np.zeros((S, M, 3))
        self._mem_off = np.zeros((S, M))

    def _new_proxsuite(self, n_in: int):
        qp = proxsuite.proxqp.dense.QP(self.robot.nq, self._n_eq, n_in, True)
        qp.settings.eps_abs = self.params.solver_eps_abs
        qp.settings.eps_rel = 0.0
        # 0.8.0's default 1e-4 reports feasible centimetre-scale QPs as infeasible.
        qp.settings.eps_primal_inf = 1e-8
        qp.settings.eps_dual_inf = 1e-8
        qp.settings.max_iter = 200
        qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        qp.settings.verbose = False
        return qp

    # --- build --------------------------------------------------------------------------
    def build(self, q: np.ndarray, v_des: np.ndarray, dt: float, roll_rate: float = 0.0):
        """Assemble this cycle's QP and return it as a ``qpsolvers.Problem`` (active rows
        only) without solving. Same inputs as :meth:`step`; raises InvalidInputError.
        Building advances the filter's per-pair state like a step does."""
        q = self.robot.check_q(q)
        v_des = np.asarray(v_des, dtype=float)
        if v_des.shape != (3,) or not np.all(np.isfinite(v_des)) or not dt > 0:
            raise InvalidInputError("v_des must be 3 finite numbers [m/s] and dt > 0 [s]")
        self._assemble(q, v_des, float(dt), float(roll_rate))
        return self._problem(self._lb, self._ub, self._A, self._b)

    @property
    def row_labels(self) -> tuple[str, ...]:
        """Labels of the inequality rows of the last built problem, in row order."""
        band = ("rcm_band_x", "rcm_band_y") if self._n_band else ()
        names = self.robot.capsule_names
        k = self._n_used - self._n_band
        return band + tuple(
            f"{'plane' if kind else 'distance'}[{names[self._caps[s]]},{self._row_fixtures[m]}]"
            for s, m, kind in zip(self._row_s[:k], self._row_m[:k], self._row_kind[:k], strict=True)
        )

    def _assemble(self, q, v_des, dt, roll_rate) -> tuple[float, float, int]:
        p, robot = self.params, self.robot
        robot.update(q)
        J_tip_v = robot.point_velocity_jacobian(robot.tip_position())
        roll_row = robot.tip_rotation()[:, 2] @ robot.J_world[3:]
        r, J_r = robot.rcm(self.trocar_in_base)
        r2, Jr2 = r[:2], J_r[:2]
        self._r2, self._Jr2 = r2, Jr2
        assemble_cost(
            J_tip_v, roll_row, Jr2, r2, v_des, roll_rate, q, self._home,
            p.tracking_weight, p.roll_weight, p.rcm_weight, p.rcm_gain_per_s,
            p.damping, p.posture_weight, p.posture_gain_per_s, self._H, self._g,
        )  # fmt: skip
        if self._n_eq:
            self._A[:] = Jr2
            self._b[:] = -p.rcm_gain_per_s * r2
        else:
            tau = 1.0 / p.rcm_gain_per_s
            self._C[:2] = Jr2
            self._l[:2] = (-p.rcm_band_m - r2) / tau
            self._u[:2] = (p.rcm_band_m - r2) / tau
        n_rows, min_distance = self._distance_rows()
        joint_bounds(
            q, robot.q_lower, robot.q_upper, robot.v_max, self._qdot_prev,
            p.joint_limit_margin_rad, p.joint_limit_gain_per_s, p.max_joint_accel_rad_s2 * dt,
            self._base_lb, self._base_ub, self._lb, self._ub,
        )  # fmt: skip
        return min_distance, float(np.hypot(r2[0], r2[1])), n_rows

    def _distance_rows(self) -> tuple[int, float]:
        b = self._n_band
        self._C[b:] = 0.0
        self._u[b:] = _INF
        self._n_used = b
        if len(self.fixtures) == 0:
            return 0, float("inf")
        segments = self.robot.capsule_segments()[self._caps]
        k, d_min = self._select_rows(self.engine.query(segments, self._radii), segments)
        self._n_used = b + k
        return k, d_min

    def _select_rows(self, res, segments: np.ndarray) -> tuple[int, float]:
        p, b = self.params, self._n_band
        self._pair_state(*res.distance.shape)
        self._row_fixtures = res.fixture_names
        return select_distance_rows(
            res.distance, res.point_on_segment, res.normal, res.point_on_fixture,
            res.feature_type, res.feature_index, segments, self._radii,
            self._state_f, self._state_n, self._state_off,
            self._mem_count, self._mem_n, self._mem_off,
            p.activation_distance_m, p.safety_distance_m, p.damper_speed_mps,
            _PLANE_MEMORY_CYCLES, self._n_dist,
            self.robot.J_world, self.robot.capsule_support, self._caps,
            self._C[b:], self._u[b:], self._row_s, self._row_m, self._row_kind,
        )  # fmt: skip

    def _warm_up(self, distance_backend: str) -> None:
        """Compile the row kernel for the exact array types the engine returns, on a
        probe fixture, so no compilation happens in a control cycle (not even the first
        one after a fixture is added mid-run)."""
        tetrahedron = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float) * 0.01
        probe = FixtureSet(
            [Fixture.from_points(tetrahedron, merge_radius=1e-6, inflation=1.0, name="probe")]
        )
        self.robot.update(self._home)
        segments = self.robot.capsule_segments()[self._caps]
        self._select_rows(
            DistanceEngine(probe, backend=distance_backend).query(segments, self._radii), segments
        )
        self._C[self._n_band :] = 0.0
        self._u[self._n_band :] = _INF
        self._pair_state_shape = None

    # --- solve --------------------------------------------------------------------------
    def _problem(self, lb, ub, A, b) -> qpsolvers.Problem:
        rows = np.arange(self._n_used)
        G = np.vstack([self._C[rows], -self._C[rows]])
        h = np.concatenate([self._u[rows], -self._l[rows]])
        finite = h < _INF
        return qpsolvers.Problem(
            P=self._H.copy(),
            q=self._g.copy(),
            G=G[finite] if finite.any() else None,
            h=h[finite] if finite.any() else None,
            A=A.copy() if A.size else None,
            b=b.copy() if b.size else None,
            lb=lb.copy(),
            ub=ub.copy(),
        )

    def _solve(self, lb, ub, A, b) -> np.ndarray | None:
        if self.solver == "proxsuite":
            cap = next(c for c in self._capacities if c >= self._n_used)
            qp = self._qps.get(cap) or self._qps.setdefault(cap, self._new_proxsuite(cap))
            C, lower, u = self._C[:cap], self._l[:cap], self._u[:cap]
            if cap not in self._warm:
                qp.init(self._H, self._g, A, b, C, lower, u, lb, ub)
                self._warm.add(cap)
            else:
                qp.update(
                    H=self._H, g=self._g, A=A, b=b, C=C, l=lower, u=u, l_box=lb, u_box=ub,
                    update_preconditioner=False,
                )  # fmt: skip
            qp.solve()
            if qp.results.info.status != _SOLVED:
                # A warm start from a far-off previous solution can stall proxsuite on a
                # feasible problem: retry once from a cold start before giving up.
                qp.init(self._H, self._g, A, b, C, lower, u, lb, ub)
                qp.solve()
            if qp.results.info.status != _SOLVED:
                self._warm.discard(cap)
                return None
            x = qp.results.x
        else:
            solution = qpsolvers.solve_problem(self._problem(lb, ub, A, b), solver=self.solver)
            if not solution.found or solution.x is None:
                return None
            x = solution.x
        violation = max_violation(x, self._C, self._l, self._u, lb, ub, A, b, self._n_used)
        return x.copy() if violation <= _FEASIBILITY_TOL else None

    def _step(self, q, v_des, dt, roll_rate, t0) -> ControlOutput:
        min_d, rcm_err, n_rows = self._assemble(q, v_des, dt, roll_rate)
        status, message = (ControlStatus.CONSTRAINED if n_rows else ControlStatus.OK), ""
        x = self._solve(self._lb, self._ub, self._A, self._b)
        if x is None:
            message = "acceleration limit dropped"
            x = self._solve(self._base_lb, self._base_ub, self._A, self._b)
        if x is None and self._n_eq:
            status, message = ControlStatus.RCM_RELAXED, "RCM softened: fixtures kept"
            x = self._solve_soft_rcm(dt)
        if x is None:
            self._qdot_prev[:] = 0.0
            conflicting = self.row_labels + (("rcm_x", "rcm_y") if self._n_eq else ())
            return self._hold(ControlStatus.HOLD, "QP infeasible: holding", t0, conflicting)
        self._qdot_prev[:] = x
        force = self._haptic_force(x, v_des, dt)
        diagnostics = ControlDiagnostics(
            active_constraints=n_rows,
            min_distance_m=min_d,
            rcm_error_m=rcm_err,
            solve_time_us=(time.perf_counter_ns() - t0) / 1e3,
            conflicting_rows=("rcm_x", "rcm_y") if status is ControlStatus.RCM_RELAXED else (),
            message=message,
        )
        return ControlOutput(x, force, status, diagnostics)

    def _solve_soft_rcm(self, dt: float) -> np.ndarray | None:
        r"""Fixtures hard, the RCM as a heavy cost term instead of an equality:
        :math:`w \|J_r \dot q + K r\|^2`. Accepted only if the predicted lateral error
        :math:`|r + dt J_r \dot q|` stays within ``rcm_fallback_max_m``; the RCM is never
        simply dropped (the shaft would lever the abdominal wall)."""
        p, Jr2, r2 = self.params, self._Jr2, self._r2
        H_saved, g_saved = self._H.copy(), self._g.copy()
        self._H += _SOFT_RCM_WEIGHT * (Jr2.T @ Jr2)
        self._g += _SOFT_RCM_WEIGHT * p.rcm_gain_per_s * (Jr2.T @ r2)
        x = self._solve(
            self._base_lb, self._base_ub, np.zeros_like(self._A), np.zeros_like(self._b)
        )
        self._H[:], self._g[:] = H_saved, g_saved
        if x is None:
            return None
        r_next = r2 + dt * (Jr2 @ x)
        return x if float(np.hypot(r_next[0], r_next[1])) <= p.rcm_fallback_max_m else None

    def _haptic_force(self, qdot: np.ndarray, v_des: np.ndarray, dt: float) -> np.ndarray:
        """Proxy spring: the master feels the tip motion the filter removed,
        :math:`F = K e`, :math:`\\dot e = J\\dot q - v^* - e/\\tau`, :math:`|e| \\le e_{max}`."""
        p = self.params
        if not p.haptic:
            return np.zeros(3)
        v_tip = self.robot.tip_jacobian()[:3] @ qdot
        e = self._haptic_offset
        e += (v_tip - v_des) * dt
        e *= np.exp(-dt / p.haptic_leak_time_s)
        norm = float(np.linalg.norm(e))
        if norm > p.haptic_max_offset_m:
            e *= p.haptic_max_offset_m / norm
        return p.haptic_stiffness_n_per_m * e
