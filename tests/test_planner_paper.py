"""The paper's scenarios: golden results, safety at every instant, node timing."""

from __future__ import annotations

import itertools
import json
import math
import os
from pathlib import Path

import pytest
from oracle import plan_min_ratio

from sepassured import separation
from sepassured.model.plan import Plan, PlanRequest
from sepassured.planner import plan
from sepassured.scenario import bundled_scenario_path, load_scenario
from sepassured.units import FT_M

pytestmark = pytest.mark.fast

GOLDEN = Path(__file__).parent / "golden"
REGEN = os.environ.get("SEPASSURED_REGEN_GOLDEN") == "1"
REGEN_HINT = (
    "if the planner changed on purpose, regenerate with: "
    "SEPASSURED_REGEN_GOLDEN=1 python -m pytest tests/test_planner_paper.py"
)
LENGTH_TOL_FT = 1.0

Case = tuple[str, PlanRequest, Plan]
"""A paper scenario: its name, its request and the plan."""


@pytest.fixture(scope="module", params=["paper_table1", "paper_table3"])
def case(request: pytest.FixtureRequest) -> Case:
    name: str = request.param
    req = load_scenario(bundled_scenario_path(name)).to_request()
    return name, req, plan(req)


def test_golden(case: Case) -> None:
    name, _req, result = case
    got = {
        "status": result.status,
        "chosen": result.chosen,
        "path_length_ft": (
            round(result.path_length_m / FT_M, 2)
            if result.ok and result.path_length_m is not None
            else None
        ),
        "candidates": {c.heuristic: c.status for c in result.candidates},
    }
    path = GOLDEN / f"{name}.json"
    if REGEN:
        path.write_text(json.dumps(got, indent=1, sort_keys=True) + "\n")
    want = json.loads(path.read_text())
    assert got["status"] == want["status"], REGEN_HINT
    assert got["chosen"] == want["chosen"], REGEN_HINT
    assert got["candidates"] == want["candidates"], REGEN_HINT
    if want["path_length_ft"] is not None:
        assert abs(got["path_length_ft"] - want["path_length_ft"]) <= LENGTH_TOL_FT, REGEN_HINT


def test_table1_meets_targets() -> None:
    req = load_scenario(bundled_scenario_path("paper_table1")).to_request()
    result = plan(req)
    assert result.ok and result.chosen is not None and result.path_length_m is not None
    assert result.chosen.startswith("vertical")  # the paper also found a vertical path
    assert result.path_length_m / FT_M <= 91_300  # the paper: 94,412 ft; straight: 91,141
    assert len(result.nodes) == 80


def test_every_ok_plan_is_safe_at_every_instant(case: Case) -> None:
    _name, req, result = case
    assert result.ok
    ratio, t, j = plan_min_ratio(result, req)
    worst = None if j is None else req.intruders[j].id
    assert ratio >= 1.0, f"oracle: loss of separation with {worst} at t={t}"
    report = separation.check(result.nodes, req.intruders, req.separation)
    assert report.safe and report.min_ratio >= 1.0
    # the analytic minimum and the sampled one agree (the sampled is never lower)
    assert report.min_ratio <= ratio + 1e-9
    assert ratio - report.min_ratio < 1e-3


def test_node_times_are_what_the_aircraft_flies(case: Case) -> None:
    _name, req, result = case
    speeds = result.leg_speeds_mps
    assert len(speeds) == len(result.nodes) - 1
    tol = req.settings.speed_tolerance
    assert all(abs(v / req.speed_mps - 1) <= tol + 1e-12 for v in speeds)
    times = [n.t_s for n in result.nodes]
    assert times[0] == req.depart_s
    assert all(b > a for a, b in itertools.pairwise(times))


def test_angle_limits_hold(case: Case) -> None:
    _name, req, result = case
    s = req.settings
    for a, b in zip(result.nodes, result.nodes[1:], strict=False):
        run = math.hypot(b.x_m - a.x_m, b.y_m - a.y_m)
        gamma = math.degrees(math.atan2(b.z_m - a.z_m, run))
        assert -s.max_descent_deg - 1e-6 <= gamma <= s.max_climb_deg + 1e-6
        lateral = math.degrees(math.atan2(abs(b.x_m - a.x_m), b.y_m - a.y_m))
        assert lateral <= s.max_lateral_deg + 1e-6
