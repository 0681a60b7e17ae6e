"""Each heuristic's PIQP optimum equals the CVXPY/Clarabel optimum of the same QP."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import numpy.typing as npt
import pytest

from sepassured.encounters import random_request
from sepassured.model.plan import PlanRequest
from sepassured.planner import core, qp
from sepassured.planner.reference import solve_cvxpy
from sepassured.scenario import bundled_scenario_path, load_scenario

OBJECTIVE_RTOL = 1e-5
NODE_TOL_M = 0.05  # both solvers' tolerances are far below this


def _requests() -> Iterator[tuple[str, PlanRequest]]:
    for name in ("paper_table1", "paper_table3"):
        yield name, load_scenario(bundled_scenario_path(name)).to_request()
    rng = np.random.default_rng(7)
    for k in range(6):
        yield f"random-{k}", random_request(rng, int(rng.integers(1, 12)))


def _objective(values: npt.NDArray[np.float64]) -> float:
    return float(np.sum(np.diff(values) ** 2))


@pytest.mark.fast
@pytest.mark.parametrize(
    ("name", "req"), list(_requests()), ids=lambda v: v if isinstance(v, str) else ""
)
def test_piqp_matches_cvxpy(name: str, req: PlanRequest) -> None:
    shared = core.setup(req)
    problems = shared.problems
    compared = 0
    for a in shared.assignments(req):
        mine = qp.solve(problems[a.axis], a.side)
        ref = solve_cvxpy(problems[a.axis], a.side)
        assert (mine.status == "ok") == (ref.status == "ok"), (a.heuristic, mine.status, ref.status)
        if mine.status == "ok":
            compared += 1
            f_mine, f_ref = _objective(mine.values_m), _objective(ref.values_m)
            assert f_mine == pytest.approx(f_ref, rel=OBJECTIVE_RTOL, abs=1e-6), a.heuristic
            assert np.max(np.abs(mine.values_m - ref.values_m)) < NODE_TOL_M, a.heuristic
    assert compared >= 1


def test_scalar_cvxpy_formulation_is_the_same_problem() -> None:
    """The benchmark's per-constraint CVXPY route states the very same QP."""
    from sepassured.planner.reference import solve_cvxpy_scalar

    req = load_scenario(bundled_scenario_path("paper_table1")).to_request()
    shared = core.setup(req)
    problem = shared.problems["vertical"]
    for a in shared.assignments(req):
        if a.axis != "vertical":
            continue
        mine = qp.solve(problem, a.side)
        ref = solve_cvxpy_scalar(problem, a.side)
        assert mine.status == ref.status == "ok"
        assert np.max(np.abs(mine.values_m - ref.values_m)) < NODE_TOL_M
