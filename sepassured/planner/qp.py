"""One run's quadratic program, solved with PIQP (the only module that imports piqp).

Variables are the deviations ``d_i`` of the interior nodes' free coordinate from the
nominal straight line (``x = 0``, or the start-to-end altitude line), in units of the
axis's separation minimum so the problem is well scaled. The start and end nodes are
fixed (``d = 0``). Because the nominal profile is a straight line with equal steps, the
paper's Eq. 1 (sum of squared node-to-node distances) equals, up to a constant,
``sum_i (d_{i+1} - d_i)^2``: a tridiagonal ``P`` and ``c = 0``.

Inequalities (``h_l <= G u <= h_u``): the separation rows of :mod:`.constraints`, and
the per-leg angle limits (Eq. 3 as a pair of linear bounds, since ``y`` is fixed per
node). Box bounds: altitude floor/ceiling or lateral corridor.
"""

from __future__ import annotations

import collections
import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import piqp
import scipy.sparse as sp
from numpy.typing import NDArray

from sepassured.model.plan import Axis, PlanRequest
from sepassured.planner.constraints import Rows, box_m, leg_limits_m, reach_m
from sepassured.planner.threed import BandRows, leg_limits_3d_m

FloatArray = NDArray[np.float64]

PIQP_EPS_ABS = 1e-9
"""Absolute tolerance (in separation-minimum units, i.e. ~1e-6 ft): far inside
SOLVER_MARGIN_M, so a solved plan meets every row with margin to spare."""
PIQP_EPS_REL = 1e-10
PIQP_MAX_ITER = 200
"""PIQP typically converges in 10-30 iterations here; 200 bounds a pathological case."""
CONSTANT_ROW_TOL = 1e-9
"""A row whose free coefficients are all zero touches only the fixed start or end node."""


@dataclass(frozen=True, slots=True)
class Problem:
    """The side-independent part of one axis's QP."""

    axis: Axis
    scale_m: float
    nominal_m: FloatArray  # (n,) the straight-line coordinate at each node
    rows: Rows
    row_nominal_m: FloatArray  # nominal coordinate at each row's (leg, alpha)
    constant: NDArray[np.bool_]  # rows that touch no free variable
    P: sp.csc_matrix
    G: sp.csc_matrix
    slope_lo: FloatArray  # (n-1,) scaled bounds on d_{l+1} - d_l
    slope_hi: FloatArray
    x_lo: FloatArray  # (n-2,) scaled box bounds
    x_hi: FloatArray
    reach_lo_m: FloatArray  # (rows,) lowest deviation reachable at each row's point
    reach_hi_m: FloatArray  # (rows,) highest

    @property
    def n_rows(self) -> int:
        return int(np.count_nonzero(~self.constant))


@dataclass(frozen=True, slots=True)
class Solution:
    status: str  # "ok", "infeasible", or PIQP's status name
    values_m: FloatArray  # (n,) the free coordinate at every node (absolute), if ok
    solve_ms: float


@functools.lru_cache(maxsize=16)
def _objective(k: int) -> sp.csc_matrix:
    """``P`` of Eq. 1 on ``k`` interior nodes (read-only: shared between problems)."""
    main = np.full(k, 4.0)
    off = np.full(k - 1, -2.0)
    return sp.csc_matrix(sp.diags_array([off, main, off], offsets=[-1, 0, 1], shape=(k, k)))


def build(request: PlanRequest, rows: Rows, z_nominal_m: FloatArray) -> Problem:
    n = request.settings.nodes
    axis = rows.axis
    scale = request.separation.vertical_m if axis == "vertical" else request.separation.horizontal_m
    nominal = z_nominal_m if axis == "vertical" else np.zeros(n)
    k = n - 2  # free variables: the interior nodes
    # P = 2 D^T D for the difference operator D restricted to the interior nodes:
    # tridiagonal, 4 on the diagonal and -2 beside it
    P = _objective(k)
    # separation rows: (1 - alpha) on node leg, alpha on node leg + 1
    r = rows.size
    cols = np.concatenate([rows.leg, rows.leg + 1])
    vals = np.concatenate([1.0 - rows.alpha, rows.alpha])
    ridx = np.concatenate([np.arange(r), np.arange(r)])
    free = (cols >= 1) & (cols <= n - 2) & (np.abs(vals) > CONSTANT_ROW_TOL)
    touched = np.zeros(r, dtype=bool)
    touched[ridx[free]] = True
    constant = ~touched
    keep = np.flatnonzero(touched)
    remap = -np.ones(r, dtype=np.int64)
    remap[keep] = np.arange(keep.size)
    # angle rows after them: d_{l+1} - d_l for every leg l (fixed end terms dropped)
    legs = np.arange(n - 1)
    slope_cols = np.concatenate([legs, legs + 1])
    slope_vals = np.concatenate([-np.ones(n - 1), np.ones(n - 1)])
    slope_rows = keep.size + np.concatenate([legs, legs])
    slope_free = (slope_cols >= 1) & (slope_cols <= n - 2)
    G = sp.csc_matrix(
        (
            np.concatenate([vals[free], slope_vals[slope_free]]),
            (
                np.concatenate([remap[ridx[free]], slope_rows[slope_free]]),
                np.concatenate([cols[free], slope_cols[slope_free]]) - 1,
            ),
        ),
        shape=(keep.size + n - 1, k),
    )
    row_nominal = (1.0 - rows.alpha) * nominal[rows.leg] + rows.alpha * nominal[rows.leg + 1]
    lo, hi = leg_limits_m(request, axis)
    step = np.diff(nominal)
    box_lo, box_hi = box_m(request, axis)
    node_lo, node_hi = reach_m(request, axis, nominal)
    a = rows.alpha
    reach_lo = (1 - a) * node_lo[rows.leg] + a * node_lo[rows.leg + 1] - row_nominal
    reach_hi = (1 - a) * node_hi[rows.leg] + a * node_hi[rows.leg + 1] - row_nominal
    return Problem(
        axis=axis,
        scale_m=scale,
        nominal_m=nominal,
        rows=rows,
        row_nominal_m=row_nominal,
        constant=constant,
        P=P,
        G=G,
        slope_lo=(lo - step) / scale,
        slope_hi=(hi - step) / scale,
        x_lo=(box_lo - nominal[1:-1]) / scale,
        x_hi=(box_hi - nominal[1:-1]) / scale,
        reach_lo_m=reach_lo,
        reach_hi_m=reach_hi,
    )


def row_bounds(problem: Problem, side: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(lower, upper) bound on each row's interpolated deviation, in metres."""
    bound = problem.rows.bounds(side) - problem.row_nominal_m
    s = side[problem.rows.intruder]
    lower = np.where(s > 0, bound, -np.inf)
    upper = np.where(s > 0, np.inf, bound)
    return lower, upper


def scaled_bounds(problem: Problem, side: FloatArray) -> tuple[FloatArray, FloatArray] | None:
    """``(h_l, h_u)`` of ``G u`` for one side assignment, or None when a constant row
    (one touching only the fixed start or end node) is already violated."""
    lower, upper = row_bounds(problem, side)
    const = problem.constant
    if np.any(lower[const] > 0.0) or np.any(upper[const] < 0.0):
        return None
    s = problem.scale_m
    h_l = np.concatenate([lower[~const] / s, problem.slope_lo])
    h_u = np.concatenate([upper[~const] / s, problem.slope_hi])
    return h_l, h_u


def _solver() -> piqp.SparseSolver:
    """A PIQP solver with this module's tolerances."""
    solver = piqp.SparseSolver()
    st = solver.settings
    st.verbose = False
    st.compute_timings = False
    st.eps_abs = PIQP_EPS_ABS
    st.eps_rel = PIQP_EPS_REL
    st.max_iter = PIQP_MAX_ITER
    return solver


SolveBody = Callable[[Problem, FloatArray, FloatArray], tuple[str, FloatArray | None]]
"""A solver of one QP: (problem, row lower bounds, row upper bounds) -> (status, the
interior nodes' deviations in units of ``problem.scale_m``, or None unless ``ok``)."""


def timed_solve(problem: Problem, side: FloatArray, body: SolveBody) -> Solution:
    """One side assignment's QP: its scaled row bounds (infeasible at once when they
    cross), ``body`` on them, the result as a :class:`Solution` timed from the start."""
    t0 = time.perf_counter()
    bounds = scaled_bounds(problem, side)
    if bounds is None:
        return Solution("infeasible", problem.nominal_m.copy(), _ms(t0))
    status, deviation = body(problem, *bounds)
    values = problem.nominal_m.copy()
    if deviation is not None:
        values[1:-1] += deviation * problem.scale_m
    return Solution(status, values, _ms(t0))


def _piqp(problem: Problem, h_l: FloatArray, h_u: FloatArray) -> tuple[str, FloatArray | None]:
    n = problem.nominal_m.size
    solver = _solver()
    solver.setup(
        problem.P, np.zeros(n - 2), None, None, problem.G, h_l, h_u, problem.x_lo, problem.x_hi
    )
    status = solver.solve()
    if status == piqp.PIQP_SOLVED:
        return "ok", np.array(solver.result.x)  # a copy: the solver goes with this frame
    return ("infeasible" if status == piqp.PIQP_PRIMAL_INFEASIBLE else _status_name(status)), None


def solve(problem: Problem, side: FloatArray) -> Solution:
    """Solve the QP for one side assignment (PIQP)."""
    return timed_solve(problem, side, _piqp)


@dataclass(frozen=True, slots=True)
class Problem3D:
    """The assignment-independent part of a 3-D QP (both ``x`` and ``z`` free).

    Variables: the interior nodes' ``x`` deviations in units of ``R_h``, then their ``z``
    deviations in units of ``R_v``. Row sets, stacked in this order: the horizontal
    run's separation rows (``x``), the vertical run's (``z``), the ``x`` band rows and
    the ``z`` band rows (:func:`.constraints.band_rows`); ``kind`` says which (0..3).
    """

    nominal_x_m: FloatArray  # (n,)
    nominal_z_m: FloatArray  # (n,)
    x_scale_m: float  # R_h: the unit of the x variables
    z_scale_m: float  # R_v: the unit of the z variables
    scale_m: FloatArray  # (rows,) the scale of each row's axis
    kind: NDArray[np.int64]  # (rows,)
    intruder: NDArray[np.int64]  # (rows,)
    t_s: FloatArray  # (rows,)
    center_m: FloatArray  # (rows,) separation rows: deviation of the bound's centre
    half_m: FloatArray  # (rows,)
    band_lo_m: FloatArray  # (rows,) band rows: deviation bounds
    band_hi_m: FloatArray
    reach_lo_m: FloatArray  # (rows,) lowest deviation reachable at each row's point
    reach_hi_m: FloatArray  # (rows,) highest (the 1-D runs' reach: a superset)
    constant: NDArray[np.bool_]  # rows that touch no free variable
    G_rows: sp.csr_matrix  # (rows, 2k)
    G_slope: sp.csc_matrix  # (2(n-1), 2k)
    slope_lo: FloatArray
    slope_hi: FloatArray
    x_lo: FloatArray  # (2k,)
    x_hi: FloatArray
    P: sp.csc_matrix

    def select(self, axis_of: NDArray[np.int64]) -> NDArray[np.bool_]:
        """Rows that apply when intruder ``j`` is passed on axis ``axis_of[j]`` (0:
        horizontally, 1: vertically): its own axis's separation rows, the other's bands."""
        mine = axis_of[self.intruder]
        k = self.kind
        return np.asarray(((k == 0) | (k == 3)) & (mine == 0) | ((k == 1) | (k == 2)) & (mine == 1))


@dataclass(frozen=True, slots=True)
class Solution3D:
    status: str
    x_m: FloatArray  # (n,) absolute node coordinates when ok
    z_m: FloatArray
    solve_ms: float


def build_3d(
    request: PlanRequest,
    rows_x: Rows,
    rows_z: Rows,
    bands_x: BandRows,
    bands_z: BandRows,
    z_nominal_m: FloatArray,
) -> Problem3D:
    n = request.settings.nodes
    k = n - 2
    sh, sv = request.separation.horizontal_m, request.separation.vertical_m
    nominal_x = np.zeros(n)
    sets: list[tuple[int, Rows | BandRows, float, FloatArray, int]] = [
        (0, rows_x, sh, nominal_x, 0),
        (1, rows_z, sv, z_nominal_m, k),
        (2, bands_x, sh, nominal_x, 0),
        (3, bands_z, sv, z_nominal_m, k),
    ]
    parts: dict[str, list[FloatArray]] = collections.defaultdict(list)
    data, ri, ci = [], [], []
    offset = 0
    reach = {
        0: reach_m(request, "horizontal", nominal_x),
        1: reach_m(request, "vertical", z_nominal_m),
    }
    for kind, rows, scale, nominal, col0 in sets:
        r = rows.size
        a = rows.alpha
        row_nominal = (1 - a) * nominal[rows.leg] + a * nominal[rows.leg + 1]
        node_lo, node_hi = reach[0 if col0 == 0 else 1]
        r_lo = (1 - a) * node_lo[rows.leg] + a * node_lo[rows.leg + 1] - row_nominal
        r_hi = (1 - a) * node_hi[rows.leg] + a * node_hi[rows.leg + 1] - row_nominal
        cols = np.concatenate([rows.leg, rows.leg + 1])
        vals = np.concatenate([1.0 - a, a])
        idx = np.concatenate([np.arange(r), np.arange(r)])
        free = (cols >= 1) & (cols <= n - 2) & (np.abs(vals) > CONSTANT_ROW_TOL)
        touched = np.zeros(r, dtype=bool)
        touched[idx[free]] = True
        data.append(vals[free])
        ri.append(idx[free] + offset)
        ci.append(cols[free] - 1 + col0)
        offset += r
        inf = np.full(r, np.inf)
        if isinstance(rows, Rows):
            center, half, blo, bhi = rows.center_m - row_nominal, rows.half_m, -inf, inf
        else:
            center, half = np.zeros(r), np.zeros(r)
            blo, bhi = rows.lo_m - row_nominal, rows.hi_m - row_nominal
        for name, v in (
            ("scale", np.full(r, scale)),
            ("kind", np.full(r, kind)),
            ("intr", rows.intruder),
            ("t", rows.t_s),
            ("center", center),
            ("half", half),
            ("blo", blo),
            ("bhi", bhi),
            ("rlo", r_lo),
            ("rhi", r_hi),
            ("const", ~touched),
        ):
            parts[name].append(np.asarray(v))
    cat = {name: np.concatenate(v) for name, v in parts.items()}
    g_rows = sp.csr_matrix(
        (np.concatenate(data), (np.concatenate(ri), np.concatenate(ci))), shape=(offset, 2 * k)
    )
    # slope rows: d_{l+1} - d_l of x for every leg, then of z
    legs = np.arange(n - 1)
    s_cols = np.concatenate([legs, legs + 1])
    s_vals = np.concatenate([-np.ones(n - 1), np.ones(n - 1)])
    s_rows = np.concatenate([legs, legs])
    s_free = (s_cols >= 1) & (s_cols <= n - 2)
    g_slope = sp.csc_matrix(
        (
            np.concatenate([s_vals[s_free], s_vals[s_free]]),
            (
                np.concatenate([s_rows[s_free], s_rows[s_free] + n - 1]),
                np.concatenate([s_cols[s_free] - 1, s_cols[s_free] - 1 + k]),
            ),
        ),
        shape=(2 * (n - 1), 2 * k),
    )
    (xl, xh), (zl, zh) = leg_limits_3d_m(request)
    step_z = np.diff(z_nominal_m)
    box_x, box_z = box_m(request, "horizontal"), box_m(request, "vertical")
    weight = (sh / sv) ** 2  # the objective in metres^2 / R_v^2
    p1 = _objective(k)
    return Problem3D(
        nominal_x_m=nominal_x,
        nominal_z_m=z_nominal_m,
        x_scale_m=sh,
        z_scale_m=sv,
        scale_m=cat["scale"],
        kind=cat["kind"].astype(np.int64),
        intruder=cat["intr"].astype(np.int64),
        t_s=cat["t"],
        center_m=cat["center"],
        half_m=cat["half"],
        band_lo_m=cat["blo"],
        band_hi_m=cat["bhi"],
        reach_lo_m=cat["rlo"],
        reach_hi_m=cat["rhi"],
        constant=cat["const"].astype(bool),
        G_rows=g_rows,
        G_slope=g_slope,
        slope_lo=np.concatenate([np.full(n - 1, xl / sh), (zl - step_z) / sv]),
        slope_hi=np.concatenate([np.full(n - 1, xh / sh), (zh - step_z) / sv]),
        x_lo=np.concatenate([np.full(k, box_x[0] / sh), (box_z[0] - z_nominal_m[1:-1]) / sv]),
        x_hi=np.concatenate([np.full(k, box_x[1] / sh), (box_z[1] - z_nominal_m[1:-1]) / sv]),
        P=sp.csc_matrix(sp.block_diag([weight * p1, p1])),
    )


def bounds_3d(
    problem: Problem3D, axis_of: NDArray[np.int64], side: FloatArray
) -> tuple[NDArray[np.bool_], FloatArray, FloatArray]:
    """Rows in use, and their (lower, upper) bounds on the interpolated deviation in
    metres, for intruder ``j`` passed on axis ``axis_of[j]`` at side ``side[j]``."""
    use = problem.select(axis_of)
    s = side[problem.intruder]
    sep = problem.kind <= 1
    bound = problem.center_m + s * problem.half_m
    lower = np.where(sep, np.where(s > 0, bound, -np.inf), problem.band_lo_m)
    upper = np.where(sep, np.where(s > 0, np.inf, bound), problem.band_hi_m)
    return use, lower, upper


def solve_3d(problem: Problem3D, axis_of: NDArray[np.int64], side: FloatArray) -> Solution3D:
    """Solve the 3-D QP for one assignment (axis and side per intruder)."""
    t0 = time.perf_counter()
    n = problem.nominal_x_m.size
    k = n - 2
    use, lower, upper = bounds_3d(problem, axis_of, side)
    const = problem.constant & use
    if np.any(lower[const] > 0.0) or np.any(upper[const] < 0.0):
        return Solution3D("infeasible", problem.nominal_x_m, problem.nominal_z_m, _ms(t0))
    keep = np.flatnonzero(use & ~problem.constant)
    sc = problem.scale_m[keep]
    G = sp.csc_matrix(sp.vstack([problem.G_rows[keep], problem.G_slope]))
    h_l = np.concatenate([lower[keep] / sc, problem.slope_lo])
    h_u = np.concatenate([upper[keep] / sc, problem.slope_hi])
    solver = _solver()
    solver.setup(problem.P, np.zeros(2 * k), None, None, G, h_l, h_u, problem.x_lo, problem.x_hi)
    status = solver.solve()
    if status != piqp.PIQP_SOLVED:
        name = "infeasible" if status == piqp.PIQP_PRIMAL_INFEASIBLE else _status_name(status)
        return Solution3D(name, problem.nominal_x_m, problem.nominal_z_m, _ms(t0))
    u = np.asarray(solver.result.x)
    x = problem.nominal_x_m.copy()
    z = problem.nominal_z_m.copy()
    x[1:-1] += u[:k] * problem.x_scale_m
    z[1:-1] += u[k:] * problem.z_scale_m
    return Solution3D("ok", x, z, _ms(t0))


ELASTIC_WEIGHT = 100.0
"""Best-effort solve: cost of one separation-minimum unit of violation, against path
length terms of order 1e-2: any reduction of the violation beats any saving in length."""
ELASTIC_REGULARISATION = 1e-6
"""A tiny quadratic on the slacks keeps the KKT system strictly convex."""


def solve_elastic(problem: Problem, side: FloatArray) -> tuple[Solution, float]:
    """The QP with every separation row softened by a non-negative slack (angle limits
    and the box stay hard): the path that violates the rows least (L1, exact penalty),
    then the shortest. Returns the solution and the total violation in metres (0 when
    the hard problem is feasible). Rows touching only the fixed start or end node cannot
    be helped by any path and are left out."""
    t0 = time.perf_counter()
    n = problem.nominal_m.size
    k = n - 2
    lower, upper = row_bounds(problem, side)
    const = problem.constant
    free = ~const
    sc = problem.scale_m
    sense = np.where(np.isfinite(lower[free]), 1.0, -1.0)  # +1: a lower bound
    r = int(np.count_nonzero(free))
    g_sep = problem.G[:r]
    g_slope = problem.G[r:]
    slack = sp.csc_matrix(sp.diags_array(sense, shape=(r, r)))
    G = sp.csc_matrix(sp.block_array([[g_sep, slack], [g_slope, None]], format="csc"))
    P = sp.csc_matrix(
        sp.block_diag([problem.P, sp.diags_array(np.full(r, ELASTIC_REGULARISATION))])
    )
    c = np.concatenate([np.zeros(k), np.full(r, ELASTIC_WEIGHT)])
    h_l = np.concatenate([lower[free] / sc, problem.slope_lo])
    h_u = np.concatenate([upper[free] / sc, problem.slope_hi])
    x_lo = np.concatenate([problem.x_lo, np.zeros(r)])
    x_hi = np.concatenate([problem.x_hi, np.full(r, np.inf)])
    solver = piqp.SparseSolver()
    st = solver.settings
    st.verbose = False
    st.max_iter = PIQP_MAX_ITER
    solver.setup(P, c, None, None, G, h_l, h_u, x_lo, x_hi)
    status = solver.solve()
    if status != piqp.PIQP_SOLVED:
        return Solution(_status_name(status), problem.nominal_m.copy(), _ms(t0)), math.inf
    x = np.asarray(solver.result.x)
    values = problem.nominal_m.copy()
    values[1:-1] += x[:k] * sc
    return Solution("ok", values, _ms(t0)), float(np.sum(np.maximum(x[k:], 0.0)) * sc)


def _status_name(status: object) -> str:
    text = str(status).rsplit(".", 1)[-1].lower()
    return text.removeprefix("piqp_") or "unsolved"


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1e3
