"""The QP backends on random strictly convex QPs, each answer certified independently.

Each problem is a :class:`~vfix.control.qp_backends.StackedQP` with box bounds, two-sided
inequality rows and (or not) equality rows. Every answer must be feasible, satisfy the
KKT conditions (the stationarity residual over multipliers of the right sign on its
active constraints), and agree with another backend.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from vfix.control.qp_backends import NO_BOUND, SolveOutcome, StackedQP, make_backend

N = 5


def random_qp(rng: np.random.Generator, n_eq: int, n_in: int) -> StackedQP:
    """A feasible QP: every constraint holds at a random interior point x0."""
    R = rng.normal(size=(N, N))
    H = R @ R.T + 0.5 * np.eye(N)
    g = rng.normal(size=N) * 3.0
    x0 = rng.uniform(-0.5, 0.5, size=N)
    M = rng.normal(size=(n_eq + n_in, N))
    c = M @ x0
    lo = np.concatenate([x0 - rng.uniform(0.05, 1.0, N), c[:n_eq], np.full(n_in, -NO_BOUND)])
    hi = np.concatenate([x0 + rng.uniform(0.05, 1.0, N), c[:n_eq], c[n_eq:] + 0.05])
    two_sided = rng.uniform(size=n_in) < 0.5  # some rows bounded on both sides
    lo[N + n_eq :][two_sided] = c[n_eq:][two_sided] - 0.05
    return StackedQP(H, g, M, lo, hi, n_eq, n_in)


def kkt_residual(qp: StackedQP, x: np.ndarray, tol: float = 1e-7) -> float:
    """The smallest stationarity residual :math:`\\|Hx + g + \\sum_i \\lambda_i a_i\\|` over
    multipliers of the right sign on the constraints active at ``x`` (an optimality
    certificate for a convex QP: zero iff x is the minimiser)."""
    lb, ub, A, _, C, lower, upper = qp.parts()
    normals, low, high = [], [], []
    for a, value, lo_i, hi_i in (
        *((np.eye(N)[j], x[j], lb[j], ub[j]) for j in range(N)),
        *((c, c @ x, lo_i, hi_i) for c, lo_i, hi_i in zip(C, lower, upper, strict=True)),
    ):
        if value >= hi_i - tol:  # at the upper bound: lambda >= 0 pushes down
            normals.append(a), low.append(0.0), high.append(np.inf)
        elif value <= lo_i + tol:
            normals.append(a), low.append(-np.inf), high.append(0.0)
    for a in A:
        normals.append(a), low.append(-np.inf), high.append(np.inf)
    grad = qp.H @ x + qp.g
    if not normals:
        return float(np.linalg.norm(grad))
    G = np.array(normals).T
    fit = lsq_linear(G, -grad, bounds=(low, high))
    return float(np.linalg.norm(G @ fit.x + grad))


@pytest.mark.parametrize("solver", ["daqp", "proxsuite", "quadprog"])
@pytest.mark.parametrize("n_eq", [0, 2])
def test_every_backend_finds_the_reference_minimiser(solver, n_eq) -> None:
    rng = np.random.default_rng(10 + n_eq)
    backend = make_backend(solver, N, n_eq, 6, 1e-10)
    reference = make_backend("quadprog" if solver != "quadprog" else "daqp", N, n_eq, 6, 1e-10)
    for _ in range(30):
        qp = random_qp(rng, n_eq, int(rng.integers(1, 7)))
        x, outcome = backend.solve(qp)
        assert outcome is SolveOutcome.SOLVED
        lb, ub, A, b, C, lower, upper = qp.parts()
        assert np.all(x >= lb - 1e-7) and np.all(x <= ub + 1e-7)
        assert np.all(C @ x <= upper + 1e-7) and np.all(C @ x >= lower - 1e-7)
        np.testing.assert_allclose(A @ x, b, atol=1e-7)
        assert kkt_residual(qp, x) < 1e-6
        x_ref, _ = reference.solve(qp)
        np.testing.assert_allclose(x, x_ref, atol=1e-6)


# proxsuite 0.8.0 runs into its iteration bound on this problem instead of detecting it:
# it may only say it did not converge; daqp must say infeasible.
@pytest.mark.parametrize(
    "solver, outcomes",
    [
        ("daqp", {SolveOutcome.INFEASIBLE}),
        ("proxsuite", {SolveOutcome.INFEASIBLE, SolveOutcome.NOT_CONVERGED}),
    ],
)
def test_an_infeasible_problem_is_not_solved(solver, outcomes) -> None:
    lo = np.concatenate([np.full(N, -1.0), [2.0]])
    hi = np.concatenate([np.full(N, 1.0), [NO_BOUND]])
    M = np.zeros((1, N))
    M[0, 0] = 1.0  # x0 >= 2 against the box x0 <= 1
    qp = StackedQP(np.eye(N), np.zeros(N), M, lo, hi, 0, 1)
    x, outcome = make_backend(solver, N, 0, 1, 1e-10).solve(qp)
    assert x is None and outcome in outcomes


def test_daqp_gives_way_on_soft_rows_only() -> None:
    """A hard row x0 <= -0.5 against a soft row x0 >= 0 (the last row): daqp keeps the
    hard row and violates the soft one; a backend without soft rows finds no solution."""
    lo = np.concatenate([np.full(N, -1.0), [-NO_BOUND, 0.0]])
    hi = np.concatenate([np.full(N, 1.0), [-0.5, NO_BOUND]])
    M = np.zeros((2, N))
    M[:, 0] = 1.0
    qp = StackedQP(np.eye(N), np.zeros(N), M, lo, hi, 0, 2, n_soft=1)
    x, outcome = make_backend("daqp", N, 0, 2, 1e-10).solve(qp)
    assert outcome is SolveOutcome.SOLVED and x[0] <= -0.5 + 1e-9
    x, outcome = make_backend("quadprog", N, 0, 2, 1e-10).solve(qp)
    assert x is None
    qp.n_soft = 0  # both hard: daqp must call it infeasible
    assert make_backend("daqp", N, 0, 2, 1e-10).solve(qp)[1] is SolveOutcome.INFEASIBLE
