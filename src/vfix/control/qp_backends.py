"""The solvers behind the QP filter, one interface over daqp, proxsuite and qpsolvers.

Every backend solves the filter's stacked problem (:class:`StackedQP`) and says how it
ended (:class:`SolveOutcome`): solved, infeasible, or not converged within its bounded
iterations. Measured here (``vfix bench controller``): daqp is bit-reproducible and the
fastest (4-7 µs per solve), so it is the default; proxsuite 0.8.0 (persistent,
warm-started) answers differ in the last bit with the memory placement of its buffers,
and a closed loop amplifies that (two fresh controllers on the same push, 800 cycles:
commands up to 0.09 rad/s apart): use daqp where runs must repeat to the bit;
any other qpsolvers backend goes through ``qpsolvers.solve_problem`` (slower: it rebuilds
the problem each call).
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from ctypes import c_int
from dataclasses import dataclass

import daqp
import numpy as np
import proxsuite
import qpsolvers

from vfix.errors import UnknownBackendError

#: proxsuite's and the filter's "no bound".
NO_BOUND = 1e20
#: Iteration bounds: a solve must end within the cycle (a fallback step once took 1.9 s
#: in proxsuite's unbounded inner loop).
DAQP_ITER_LIMIT = 200
PROXSUITE_MAX_ITER = 200
PROXSUITE_MAX_ITER_IN = 100
_EQUALITY, _SOFT = 5, 8  # daqp's sense flags
#: daqp's soft-constraint parameter: a slack s on a soft row costs s^2 / (2 rho) against a
#: tracking cost of order (0.1 m/s)^2, so a comfort row gives way only to a hard one.
DAQP_RHO_SOFT = 1e-6


class SolveOutcome(enum.Enum):
    """How a solve ended."""

    SOLVED = "solved"
    INFEASIBLE = "infeasible"
    NOT_CONVERGED = "not_converged"


@dataclass
class StackedQP:
    r"""The filter's problem in one layout (views into buffers the filter owns).

    .. math::

        \min \tfrac12 \dot q^T H \dot q + g^T \dot q \quad \text{s.t.}\quad
        lo \le \begin{bmatrix} I \\ M \end{bmatrix} \dot q \le hi

    with ``M`` = [equality rows (``n_eq``, lo = hi); inequality rows (``n_in``)] and
    ``lo``/``hi`` = [box (n); equality (n_eq); inequality (n_in)]. The last ``n_soft``
    inequality rows are *soft*: a backend that can may violate them, at a heavy cost,
    where the other rows leave no room (daqp); the others treat them as hard.
    """

    H: np.ndarray
    g: np.ndarray
    M: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    n_eq: int
    n_in: int
    n_soft: int = 0

    @property
    def n_hard(self) -> int:
        """Rows of ``M`` that must hold: equality and hard inequality rows."""
        return self.n_eq + self.n_in - self.n_soft

    @property
    def n(self) -> int:
        """Number of variables (joints)."""
        return self.g.size

    def parts(self):
        """(lb, ub, A, b, C, l, u) as views."""
        n, e, k = self.n, self.n_eq, self.n_in
        return (
            self.lo[:n], self.hi[:n], self.M[:e], self.lo[n : n + e],
            self.M[e : e + k], self.lo[n + e : n + e + k], self.hi[n + e : n + e + k],
        )  # fmt: skip

    def to_problem(self) -> qpsolvers.Problem:
        """The same problem as a ``qpsolvers.Problem`` (copies; infinite bounds dropped)."""
        lb, ub, A, b, C, lower, upper = self.parts()
        G = np.vstack([C, -C])
        h = np.concatenate([upper, -lower])
        finite = h < NO_BOUND
        return qpsolvers.Problem(
            P=self.H.copy(), q=self.g.copy(),
            G=G[finite] if finite.any() else None, h=h[finite] if finite.any() else None,
            A=A.copy() if A.size else None, b=b.copy() if b.size else None,
            lb=lb.copy(), ub=ub.copy(),
        )  # fmt: skip


class QPBackend(ABC):
    """A solver for :class:`StackedQP` problems of ``n`` variables, ``n_eq`` equality rows
    and at most ``max_rows`` inequality rows.
    """

    name: str = ""

    @abstractmethod
    def solve(self, qp: StackedQP) -> tuple[np.ndarray | None, SolveOutcome]:
        """The minimiser (None unless SOLVED) and how the solve ended."""

    def reset(self) -> None:  # noqa: B027  (only warm-started backends keep anything)
        """Forget warm starts."""


class DaqpBackend(QPBackend):
    """daqp's dual active-set solver, called directly (no allocation of the problem).
    Soft rows are daqp's soft constraints: a slack on each, of weight
    ``1 / DAQP_RHO_SOFT``.
    """

    name = "daqp"

    def __init__(self, n: int, n_eq: int, max_rows: int) -> None:
        # +3: the roll stage's tip rows (vfix.control.roll_stage) on a full problem.
        self._sense = np.zeros(n + n_eq + max_rows + 3, dtype=c_int)
        self._problem: StackedQP | None = None  # the views below are of its buffers
        self._rows = (-1, -1)  # its (n_in, n_soft) the sense flags were written for
        self._views: tuple[np.ndarray, ...] = ()

    def solve(self, qp: StackedQP) -> tuple[np.ndarray | None, SolveOutcome]:
        """Solve with daqp in place (sense flags and views rewritten only when the row
        layout changes); daqp's flag -1 is INFEASIBLE, any other failure NOT_CONVERGED.
        """
        rows = qp.n_in, qp.n_soft
        if qp is not self._problem or rows != self._rows:  # another problem, or row counts
            self._problem, self._rows = qp, rows
            n, m = qp.n, qp.n_eq + qp.n_in
            sense = self._sense[: n + m]
            sense[:] = 0
            sense[n : n + qp.n_eq] = _EQUALITY
            sense[n + qp.n_hard : n + m] = _SOFT
            self._views = (qp.M[:m], qp.hi[: n + m], qp.lo[: n + m], sense)
        x, _, flag, _ = daqp.solve(
            qp.H, qp.g, *self._views, iter_limit=DAQP_ITER_LIMIT, rho_soft=DAQP_RHO_SOFT
        )
        if flag > 0:
            return x, SolveOutcome.SOLVED
        if flag == -1:
            return None, SolveOutcome.INFEASIBLE
        return None, SolveOutcome.NOT_CONVERGED


class ProxsuiteBackend(QPBackend):
    """proxsuite's dense solver: one persistent, warm-started object per row capacity
    (its cost grows with the row count, which is fixed per object), iterations bounded.
    Within those bounds it often reports an infeasible problem as not converged.
    """

    name = "proxsuite"
    _SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    _INFEASIBLE = proxsuite.proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE
    _WARM = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT

    def __init__(self, n: int, n_eq: int, max_rows: int, eps_abs: float) -> None:
        self._n, self._eps = n, eps_abs
        self._capacities = sorted({min(c, max_rows) for c in (2, 4, 8, 16)} | {max_rows})
        self._qps: dict[tuple[int, int], object] = {}
        self._warm: set[tuple[int, int]] = set()

    def reset(self) -> None:
        """Start cold: new solver objects (an object keeps its last result as the next
        initial guess even through ``init``, so an episode after a reset followed the
        previous episode's answers).
        """
        self._qps.clear()
        self._warm.clear()

    def _new(self, n_in: int, n_eq: int):
        qp = proxsuite.proxqp.dense.QP(self._n, n_eq, n_in, True)
        qp.settings.eps_abs = self._eps
        qp.settings.eps_rel = 0.0
        # 0.8.0's default 1e-4 reports feasible centimetre-scale QPs as infeasible.
        qp.settings.eps_primal_inf = 1e-8
        qp.settings.eps_dual_inf = 1e-8
        qp.settings.max_iter = PROXSUITE_MAX_ITER
        qp.settings.max_iter_in = PROXSUITE_MAX_ITER_IN
        qp.settings.initial_guess = self._WARM
        qp.settings.verbose = False
        return qp

    def solve(self, qp: StackedQP) -> tuple[np.ndarray | None, SolveOutcome]:
        """Solve with the warm-started object of the smallest capacity that holds the
        rows (unused rows padded free), retrying cold once if it does not solve.
        """
        n, e, k = qp.n, qp.n_eq, qp.n_in
        cap = next((c for c in self._capacities if c >= k), None)
        if cap is None or qp.M.shape[0] < e + cap:
            cap = k  # a soft-RCM copy: exactly its rows
        # Rows past the active ones, up to the capacity, must bind nothing.
        qp.M[e + k : e + cap] = 0.0
        qp.lo[n + e + k : n + e + cap] = -NO_BOUND
        qp.hi[n + e + k : n + e + cap] = NO_BOUND
        solver = self._qps.get((cap, e)) or self._qps.setdefault((cap, e), self._new(cap, e))
        lb, ub, A, b = qp.lo[:n], qp.hi[:n], qp.M[:e], qp.lo[n : n + e]
        C, lower, upper = qp.M[e : e + cap], qp.lo[n + e : n + e + cap], qp.hi[n + e : n + e + cap]
        if (cap, e) not in self._warm:
            solver.init(qp.H, qp.g, A, b, C, lower, upper, lb, ub)
            self._warm.add((cap, e))
        else:
            solver.update(
                H=qp.H, g=qp.g, A=A, b=b, C=C, l=lower, u=upper, l_box=lb, u_box=ub,
                update_preconditioner=False,
            )  # fmt: skip
        solver.solve()
        if solver.results.info.status != self._SOLVED:
            # A warm start from a far-off previous solution can stall it: retry cold. (init
            # alone is not cold: the previous result stays the initial guess.)
            solver.settings.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
            solver.init(qp.H, qp.g, A, b, C, lower, upper, lb, ub)
            solver.solve()
            solver.settings.initial_guess = self._WARM
        status = solver.results.info.status
        if status == self._SOLVED:
            return solver.results.x.copy(), SolveOutcome.SOLVED
        self._warm.discard((cap, e))
        infeasible = status == self._INFEASIBLE
        return None, SolveOutcome.INFEASIBLE if infeasible else SolveOutcome.NOT_CONVERGED


#: The absolute tolerance's keywords of the qpsolvers backends that take one (their own
#: defaults, ~1e-5 for proxqp, break rows by more than the filter accepts: 41 % of a push's
#: cycles fell back). Others (quadprog: an active-set solver) run at their own precision.
TOLERANCE_KEYWORDS = {"proxqp": ("eps_abs", "eps_rel"), "osqp": ("eps_abs", "eps_rel")}


class QpsolversBackend(QPBackend):
    """Any solver qpsolvers has installed, through ``qpsolvers.solve_problem``, at the
    absolute tolerance ``eps_abs`` where it takes one (:data:`TOLERANCE_KEYWORDS`).
    qpsolvers does not say why a solve failed: every failure is NOT_CONVERGED.
    """

    def __init__(self, name: str, eps_abs: float) -> None:
        self.name = name
        absolute, relative = TOLERANCE_KEYWORDS.get(name, (None, None))
        self._settings = {} if absolute is None else {absolute: eps_abs, relative: 0.0}

    def solve(self, qp: StackedQP) -> tuple[np.ndarray | None, SolveOutcome]:
        """Solve a copy of the problem (:meth:`StackedQP.to_problem`) with qpsolvers."""
        solution = qpsolvers.solve_problem(qp.to_problem(), solver=self.name, **self._settings)
        if not solution.found or solution.x is None:
            return None, SolveOutcome.NOT_CONVERGED
        return solution.x, SolveOutcome.SOLVED


def solver_names() -> tuple[str, ...]:
    """Every name :func:`make_backend` accepts."""
    return tuple(sorted({"daqp", "proxsuite", *qpsolvers.available_solvers}))


def make_backend(name: str, n: int, n_eq: int, max_rows: int, eps_abs: float) -> QPBackend:
    """The backend called ``name``.

    Raises:
        UnknownBackendError: Not installed (the message lists what is).
    """
    if name == "daqp":
        return DaqpBackend(n, n_eq, max_rows)
    if name == "proxsuite":
        return ProxsuiteBackend(n, n_eq, max_rows, eps_abs)
    if isinstance(name, str) and name in qpsolvers.available_solvers:
        return QpsolversBackend(name, eps_abs)
    raise UnknownBackendError(
        f"QP solver {name!r} is not available; use one of {list(solver_names())} "
        "(other qpsolvers backends: pip install them)"
    )
