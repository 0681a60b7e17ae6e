# mypy: disable-error-code="attr-defined,no-untyped-call,arg-type"
# (CVXPY ships partial type hints: its operators and solve() are untyped.)
"""The same QPs through CVXPY and Clarabel: the benchmark's comparison and the tests' oracle.

CVXPY is a test/benchmark extra, not a runtime dependency: import this module only
where CVXPY is installed. It takes the planner's own :class:`~.qp.Problem` (the same
rows and bounds) and states it the way a CVXPY user would (as the paper did with CVX):
minimise ``||D u||^2`` subject to the row bounds, the angle limits and the box.
"""

from __future__ import annotations

import time

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from sepassured.model.plan import PlanRequest
from sepassured.planner import core
from sepassured.planner.constraints import FloatArray
from sepassured.planner.qp import Problem, Solution, timed_solve

Outcome = tuple[str, FloatArray | None]
"""A solver's status and the scaled interior deviations (see :data:`.qp.SolveBody`)."""


def solve_cvxpy(problem: Problem, side: FloatArray) -> Solution:
    """Solve one candidate with CVXPY + Clarabel; same result type as :func:`.qp.solve`."""
    return timed_solve(problem, side, _vectorised)


def _vectorised(problem: Problem, h_l: FloatArray, h_u: FloatArray) -> Outcome:
    n = problem.nominal_m.size
    k = n - 2
    d = sp.diags_array([-np.ones(n - 1), np.ones(n - 1)], offsets=[0, 1], shape=(n - 1, n))
    d_int = sp.csc_matrix(d)[:, 1:-1]
    u = cp.Variable(k)
    gu = problem.G @ u
    cons = []
    lo_ok, hi_ok = np.isfinite(h_l), np.isfinite(h_u)
    if lo_ok.any():
        cons.append(gu[np.flatnonzero(lo_ok)] >= h_l[lo_ok])
    if hi_ok.any():
        cons.append(gu[np.flatnonzero(hi_ok)] <= h_u[hi_ok])
    if np.isfinite(problem.x_lo).any():
        idx = np.flatnonzero(np.isfinite(problem.x_lo))
        cons.append(u[idx] >= problem.x_lo[idx])
    if np.isfinite(problem.x_hi).any():
        idx = np.flatnonzero(np.isfinite(problem.x_hi))
        cons.append(u[idx] <= problem.x_hi[idx])
    prob = cp.Problem(cp.Minimize(cp.sum_squares(d_int @ u)), cons)
    return _clarabel(prob, u)


def _clarabel(prob: cp.Problem, u: cp.Variable) -> Outcome:
    """Clarabel on ``prob``: its status and ``u`` (the scaled deviations)."""
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return "solver_error", None
    if prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and u.value is not None:
        return "ok", np.asarray(u.value)
    infeasible = prob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE)
    return ("infeasible" if infeasible else str(prob.status)), None


def solve_cvxpy_scalar(problem: Problem, side: FloatArray) -> Solution:
    """The same QP written the way a port of the paper's CVX code reads: one CVXPY
    constraint per separation bound, per leg angle limit and per node box bound, each
    built from scalar expressions. Same optimum; this is what CVXPY costs when used so."""
    return timed_solve(problem, side, _scalar)


def _scalar(problem: Problem, h_l: FloatArray, h_u: FloatArray) -> Outcome:
    n = problem.nominal_m.size
    u = cp.Variable(n - 2)
    g = problem.G.tocsr()
    cons = []
    for r in range(g.shape[0]):
        lo, hi = g.indptr[r], g.indptr[r + 1]
        expr = sum(float(g.data[k]) * u[int(g.indices[k])] for k in range(lo, hi))
        if np.isfinite(h_l[r]):
            cons.append(expr >= float(h_l[r]))
        if np.isfinite(h_u[r]):
            cons.append(expr <= float(h_u[r]))
    for i in range(n - 2):
        if np.isfinite(problem.x_lo[i]):
            cons.append(u[i] >= float(problem.x_lo[i]))
        if np.isfinite(problem.x_hi[i]):
            cons.append(u[i] <= float(problem.x_hi[i]))
    steps = [u[0]] + [u[i + 1] - u[i] for i in range(n - 3)] + [-u[n - 3]]
    prob = cp.Problem(cp.Minimize(sum(cp.square(s) for s in steps)), cons)
    return _clarabel(prob, u)


def cvxpy_route(request: PlanRequest, *, scalar: bool = False) -> tuple[float, list[str]]:
    """The nine candidates built by the planner's rows and solved with CVXPY/Clarabel:
    vectorised (sparse matrices), or ``scalar`` (one constraint per bound, as a port of
    the paper's CVX code reads). Returns (wall ms, statuses); constraint building is
    included, as in ``plan``."""
    solver = solve_cvxpy_scalar if scalar else solve_cvxpy
    t0 = time.perf_counter()
    shared = core.setup(request)
    statuses = [solver(shared.problems[a.axis], a.side).status for a in shared.assignments(request)]
    return (time.perf_counter() - t0) * 1e3, statuses
