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
order: drop the acceleration limit; drop the RCM (fixture rows keep priority); hold
(:math:`\dot q = 0`), naming the rows that conflicted.
"""

from __future__ import annotations

import time

import numpy as np
import proxsuite
import qpsolvers

from vfix.control.controller import ControlDiagnostics, Controller, ControlOutput, ControlStatus
from vfix.control.qp_params import QPFilterParams
from vfix.distance import DistanceEngine
from vfix.errors import InvalidInputError, UnknownBackendError
from vfix.fixtures import FixtureSet
from vfix.robot import RobotModel

_INF = 1e20  # proxsuite's "no bound"
_PLANE_MEMORY_CYCLES = 50
_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED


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
        self._caps = np.array([names.index(c) for c in wanted])
        self._radii = robot.capsule_radii[self._caps].copy()
        self.engine = DistanceEngine(fixtures, backend=distance_backend)

        n = robot.nq
        self._n_eq = 2 if params.rcm_mode == "equality" else 0
        self._n_dist = params.max_distance_rows
        self._n_in = self._n_dist + (2 if params.rcm_mode == "band" else 0)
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
        self._labels: list[str] = []
        self._home = (
            robot.home_q if robot.home_q is not None else (robot.q_lower + robot.q_upper) / 2
        )
        self._qp = self._new_proxsuite() if solver == "proxsuite" else None
        self.reset(None)

    # --- state --------------------------------------------------------------------------
    def reset(self, q: np.ndarray | None) -> None:
        """Forget the previous command, plane memory and haptic offset."""
        self._qdot_prev = np.zeros(self.robot.nq)
        self._haptic_offset = np.zeros(3)
        self._mem_valid = None  # (S,M) planes kept after a feature switch, sized lazily
        self._prev_feature = None
        self._warm = False

    def _new_proxsuite(self):
        qp = proxsuite.proxqp.dense.QP(self.robot.nq, self._n_eq, self._n_in, True)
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
        only) without solving. Same inputs as :meth:`step`; raises InvalidInputError."""
        q = self.robot.check_q(q)
        v_des = np.asarray(v_des, dtype=float)
        if v_des.shape != (3,) or not np.all(np.isfinite(v_des)) or not dt > 0:
            raise InvalidInputError("v_des must be 3 finite numbers [m/s] and dt > 0 [s]")
        self._assemble(q, v_des, float(dt), float(roll_rate))
        return self._problem(self._lb, self._ub, self._A, self._b)

    @property
    def row_labels(self) -> tuple[str, ...]:
        """Labels of the inequality rows in the last built problem."""
        return tuple(self._labels)

    def _assemble(self, q, v_des, dt, roll_rate) -> tuple[float, float, int]:
        p, robot = self.params, self.robot
        robot.update(q)
        J_tip = robot.tip_jacobian()
        Jv, Jw = J_tip[:3], J_tip[3:]
        z_shaft = robot.tip_rotation()[:, 2]
        roll_row = z_shaft @ Jw
        r, J_r = robot.rcm(self.trocar_in_base)
        r2, Jr2 = r[:2], J_r[:2]

        H, g = self._H, self._g
        np.matmul(Jv.T, Jv, out=H)
        H *= p.tracking_weight
        H += p.roll_weight * np.outer(roll_row, roll_row)
        H += p.rcm_weight * (Jr2.T @ Jr2)
        H.flat[:: robot.nq + 1] += p.damping + p.posture_weight
        g[:] = -p.tracking_weight * (Jv.T @ v_des) - p.roll_weight * roll_rate * roll_row
        g += p.rcm_weight * p.rcm_gain_per_s * (Jr2.T @ r2)
        g -= p.posture_weight * p.posture_gain_per_s * (self._home - q)

        if self._n_eq:
            self._A[:] = Jr2
            self._b[:] = -p.rcm_gain_per_s * r2
        n_rows, min_distance = self._distance_rows(dt)
        if p.rcm_mode == "band":
            tau = 1.0 / p.rcm_gain_per_s
            k = self._n_dist
            self._C[k : k + 2] = Jr2
            self._l[k : k + 2] = (-p.rcm_band_m - r2) / tau
            self._u[k : k + 2] = (p.rcm_band_m - r2) / tau
        self._bounds(q, dt)
        return min_distance, float(np.linalg.norm(r2)), n_rows

    def _distance_rows(self, dt: float) -> tuple[int, float]:
        p, robot = self.params, self.robot
        C, lower, u = self._C, self._l, self._u
        C[: self._n_dist] = 0.0
        lower[: self._n_dist] = -_INF
        u[: self._n_dist] = _INF
        self._labels = []
        if len(self.fixtures) == 0:
            self._mem_valid = None
            return 0, float("inf")
        segments = robot.capsule_segments()[self._caps]
        res = self.engine.query(segments, self._radii)
        d = res.distance
        S, M = d.shape
        if self._mem_valid is None or self._mem_valid.shape != (S, M):
            self._mem_valid = np.zeros((S, M), dtype=np.int64)
            self._mem_normal = np.zeros((S, M, 3))
            self._mem_offset = np.zeros((S, M))
            self._prev_feature = None
        active = d < p.activation_distance_m
        # A switched feature keeps last cycle's supporting plane (a valid lower bound of
        # the distance on a convex fixture) as a second row for a few cycles.
        feature = res.feature_type.astype(np.int64) * 1_000_000 + res.feature_index
        if self._prev_feature is not None:
            switched = active & (feature != self._prev_feature)
            if switched.any():
                self._mem_valid[switched] = _PLANE_MEMORY_CYCLES
                self._mem_normal[switched] = self._prev_normal[switched]
                self._mem_offset[switched] = self._prev_offset[switched]
        self._mem_valid[~active] = 0
        self._prev_feature = feature
        self._prev_normal = res.normal.copy()
        self._prev_offset = np.einsum("smi,smi->sm", res.normal, res.point_on_fixture)

        s_idx, m_idx = np.nonzero(active)
        dist = d[s_idx, m_idx]
        points = res.point_on_segment[s_idx, m_idx]
        normals = res.normal[s_idx, m_idx]
        kinds = np.zeros(s_idx.size, dtype=np.int64)
        ms_idx, mm_idx = np.nonzero(self._mem_valid > 0)
        if ms_idx.size:
            n_mem = self._mem_normal[ms_idx, mm_idx]
            seg = segments[ms_idx]
            ends = np.where(
                (np.einsum("ki,ki->k", n_mem, seg[:, 1] - seg[:, 0]) > 0)[:, None],
                seg[:, 1],
                seg[:, 0],
            )
            d_plane = self._mem_offset[ms_idx, mm_idx] - np.einsum("ki,ki->k", n_mem, ends)
            d_plane -= self._radii[ms_idx]
            keep = d_plane > p.safety_distance_m  # an expired plane must never push
            s_idx = np.concatenate([s_idx, ms_idx[keep]])
            m_idx = np.concatenate([m_idx, mm_idx[keep]])
            dist = np.concatenate([dist, d_plane[keep]])
            points = np.concatenate([points, ends[keep]])
            normals = np.concatenate([normals, n_mem[keep]])
            kinds = np.concatenate([kinds, np.ones(int(keep.sum()), dtype=np.int64)])
            self._mem_valid[self._mem_valid > 0] -= 1
        if dist.size > self._n_dist:
            order = np.argsort(dist)[: self._n_dist]
            s_idx, m_idx, dist, points, normals, kinds = (
                a[order] for a in (s_idx, m_idx, dist, points, normals, kinds)
            )
        k = dist.size
        if k:
            C[:k] = robot.distance_rows(self._caps[s_idx], points, normals)
            u[:k] = (
                p.damper_speed_mps
                * (dist - p.safety_distance_m)
                / (p.activation_distance_m - p.safety_distance_m)
            )
            names, fixtures = robot.capsule_names, res.fixture_names
            self._labels = [
                f"{'plane' if kind else 'distance'}[{names[self._caps[s]]},{fixtures[m]}]"
                for s, m, kind in zip(s_idx, m_idx, kinds, strict=True)
            ]
        return k, float(d.min()) if d.size else float("inf")

    def _bounds(self, q: np.ndarray, dt: float) -> None:
        p, robot = self.params, self.robot
        vmax = robot.v_max
        lo = (robot.q_lower + p.joint_limit_margin_rad - q) * p.joint_limit_gain_per_s
        hi = (robot.q_upper - p.joint_limit_margin_rad - q) * p.joint_limit_gain_per_s
        np.maximum(-vmax, np.minimum(lo, vmax), out=self._base_lb)
        np.minimum(vmax, np.maximum(hi, -vmax), out=self._base_ub)
        step = p.max_joint_accel_rad_s2 * dt
        np.maximum(self._base_lb, self._qdot_prev - step, out=self._lb)
        np.minimum(self._base_ub, self._qdot_prev + step, out=self._ub)
        crossed = self._lb > self._ub  # the rate limit cannot be met: keep the safe box
        self._lb[crossed] = self._base_lb[crossed]
        self._ub[crossed] = self._base_ub[crossed]

    # --- solve --------------------------------------------------------------------------
    def _problem(self, lb, ub, A, b) -> qpsolvers.Problem:
        rows = np.flatnonzero((self._u < _INF) | (self._l > -_INF))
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
        if self._qp is not None:
            qp = self._qp
            if not self._warm:
                qp.init(self._H, self._g, A, b, self._C, self._l, self._u, lb, ub)
                self._warm = True
            else:
                qp.update(
                    H=self._H,
                    g=self._g,
                    A=A,
                    b=b,
                    C=self._C,
                    l=self._l,
                    u=self._u,
                    l_box=lb,
                    u_box=ub,
                    update_preconditioner=False,
                )
            qp.solve()
            if qp.results.info.status != _SOLVED:
                self._warm = False  # restart cleanly next time
                return None
            x = qp.results.x
        else:
            solution = qpsolvers.solve_problem(self._problem(lb, ub, A, b), solver=self.solver)
            if not solution.found or solution.x is None:
                return None
            x = solution.x
        return x.copy() if self._feasible(x, lb, ub, A, b) else None

    def _feasible(self, x, lb, ub, A, b, tol: float = 1e-6) -> bool:
        if not np.all(np.isfinite(x)):
            return False
        Cx = self._C @ x
        ok = np.all(Cx <= self._u + tol) and np.all(Cx >= self._l - tol)
        ok = ok and np.all(x <= ub + tol) and np.all(x >= lb - tol)
        return bool(ok and (A.size == 0 or np.all(np.abs(A @ x - b) <= tol)))

    def _step(self, q, v_des, dt, roll_rate, t0) -> ControlOutput:
        min_d, rcm_err, n_rows = self._assemble(q, v_des, dt, roll_rate)
        status, message = (ControlStatus.CONSTRAINED if n_rows else ControlStatus.OK), ""
        x = self._solve(self._lb, self._ub, self._A, self._b)
        if x is None:
            message = "acceleration limit dropped"
            x = self._solve(self._base_lb, self._base_ub, self._A, self._b)
        if x is None and self._n_eq:
            status, message = ControlStatus.RCM_RELAXED, "infeasible with the RCM: fixtures kept"
            x = self._solve(
                self._base_lb, self._base_ub, np.zeros_like(self._A), np.zeros_like(self._b)
            )
        if x is None:
            self._qdot_prev[:] = 0.0
            conflicting = tuple(self._labels) + (("rcm_x", "rcm_y") if self._n_eq else ())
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
