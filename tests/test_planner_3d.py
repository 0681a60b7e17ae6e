"""3-D candidates: each intruder passed on its own axis, one convex QP, safe at every instant."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, note
from hypothesis import strategies as st
from oracle import plan_min_ratio

from sepassured import separation
from sepassured.encounters import random_request
from sepassured.model.plan import (
    IntruderState,
    Plan,
    PlannerSettings,
    PlanRequest,
    Separation,
    ThreeD,
)
from sepassured.planner import core, plan
from sepassured.planner.heuristics import NINE
from sepassured.scenario import bundled_scenario_path, load_scenario
from sepassured.units import FPM_MPS, FT_M, KT_MPS, NMI_M

SEP = Separation(horizontal_m=4000 * FT_M, vertical_m=500 * FT_M)
SPEED_MPS = 29 * KT_MPS
LENGTH_M = 8 * NMI_M
ALT_M = 1000.0


def _request(
    intruders: Sequence[IntruderState], three_d: ThreeD = "fallback", **kw: Any
) -> PlanRequest:
    kw.setdefault("speed_factors", ())  # the nominal speed only, unless a test asks
    return PlanRequest(
        start_m=(0.0, 0.0, ALT_M),
        end_m=(0.0, LENGTH_M, ALT_M),
        speed_mps=SPEED_MPS,
        separation=SEP,
        intruders=tuple(intruders),
        settings=PlannerSettings(nodes=60, three_d=three_d, **kw),
    )


def _crosser_and_climber() -> tuple[IntruderState, IntruderState]:
    """A: a fast level crosser at the ownship's altitude (a sideways pass cannot stay on
    one side of it); B: a climber on the ownship's course and speed, 600 m to the right,
    through the ownship's altitude at 2,000 ft/min (no 8-degree climb or descent stays
    clear of it). Both at t = 300 s: A can only be passed vertically, B only sideways."""
    t = 300.0
    v_a = np.array([80.0, 0.0, 0.0])
    v_b = np.array([0.0, SPEED_MPS, 2000 * FPM_MPS])
    a = IntruderState(
        id="A",
        position_m=tuple(np.array([0, SPEED_MPS * t, ALT_M]) - v_a * t),
        velocity_mps=tuple(v_a),
    )
    b = IntruderState(
        id="B",
        position_m=tuple(np.array([600, SPEED_MPS * t, ALT_M]) - v_b * t),
        velocity_mps=tuple(v_b),
    )
    return a, b


@pytest.mark.fast
def test_a_3d_candidate_solves_what_no_single_axis_can() -> None:
    a, b = _crosser_and_climber()
    assert plan(_request([a, b], three_d="off")).status == "infeasible"
    req = _request([a, b])
    result = plan(req)
    assert result.ok, result.reason
    assert result.chosen is not None and result.chosen.startswith("3d-")
    sides = dict(result.sides)
    assert sides["A"] in ("above", "below") and sides["B"] in ("left", "right")
    assert separation.check(result.nodes, req.intruders, req.separation).safe
    ratio, t, j = plan_min_ratio(result, req, step_s=0.25)
    assert ratio >= 1.0, (ratio, t, j)
    chosen = next(c for c in result.candidates if c.heuristic == result.chosen)
    assert chosen.axis == "3d" and chosen.status == "ok"
    # both coordinates moved: up for A, sideways for B
    assert max(n.z_m for n in result.nodes) > ALT_M + SEP.vertical_m
    assert max(abs(n.x_m) for n in result.nodes) > 100


@pytest.mark.fast
def test_fallback_leaves_the_paper_scenarios_alone() -> None:
    for name in ("paper_table1", "paper_table3"):
        req = load_scenario(bundled_scenario_path(name)).to_request()
        assert req.settings.three_d == "fallback"
        result = plan(req)
        assert result.ok and len(result.candidates) == 9
        assert not any(c.axis == "3d" for c in result.candidates)


@pytest.mark.fast
def test_off_and_always() -> None:
    a, _ = _crosser_and_climber()
    assert not any(c.axis == "3d" for c in plan(_request([a], three_d="off")).candidates)
    always = plan(_request([a], three_d="always"))
    assert any(c.axis == "3d" for c in always.candidates)
    assert always.ok
    with pytest.raises(
        ValueError, match=r"planner\.three_d: expected one of off, fallback, always"
    ):
        PlannerSettings(three_d="sometimes")  # type: ignore[arg-type]


def _assert_flyable(result: Plan, req: PlanRequest) -> None:
    s = req.settings
    speeds = np.array(result.leg_speeds_mps) / req.speed_mps
    assert np.all(speeds <= 1 + s.speed_tolerance + 1e-9), speeds.max()
    for p, q in zip(result.nodes, result.nodes[1:], strict=False):
        run = math.hypot(q.x_m - p.x_m, q.y_m - p.y_m)
        gamma = math.degrees(math.atan2(q.z_m - p.z_m, run))
        assert -s.max_descent_deg - 1e-6 <= gamma <= s.max_climb_deg + 1e-6
        assert math.degrees(math.atan2(abs(q.x_m - p.x_m), q.y_m - p.y_m)) <= s.max_lateral_deg


@given(st.integers(0, 10_000), st.integers(2, 16), st.booleans())
def test_every_3d_candidate_is_safe_and_flyable(seed: int, count: int, buffers: bool) -> None:
    """Not only the chosen plan: every 3-D candidate the QP solves is checked, so a
    missing row (a band, a window) cannot hide behind a safe 1-D path."""
    rng = np.random.default_rng(seed)
    req = random_request(rng, count, nodes=40, length_m=6 * NMI_M)
    if buffers:
        req = replace(
            req,
            intruders=tuple(
                replace(i, pos_sigma_h_m=40.0, pos_sigma_v_m=15.0, vel_sigma_h_mps=2.0)
                for i in req.intruders
            ),
        )
    shared = core.setup(req)
    solved = 0
    for a, sol, nodes in core.solve_3d(req, shared, shared.assignments(req)):
        note(f"{a.heuristic} {sol.status}")
        if not nodes:
            continue
        solved += 1
        result = Plan(
            status="ok", chosen=a.heuristic, nodes=nodes, candidates=(), total_ms=0.0, solve_ms=0.0
        )
        assert separation.check(nodes, req.intruders, req.separation).safe, a.heuristic
        ratio, t, j = plan_min_ratio(result, req, step_s=1.0)
        assert ratio >= 1.0, (a.heuristic, ratio, t, j)
        _assert_flyable(result, req)
    note(f"{solved} solved")


@pytest.mark.fast
@pytest.mark.parametrize("seed", [345, 386, 387, 389])
def test_band_rows_keep_the_other_axis_clear(seed: int) -> None:
    """Encounters in which a 3-D candidate solved without its band rows loses separation
    (found by search): with them, every solved candidate is safe."""
    rng = np.random.default_rng(seed)
    req = random_request(rng, int(rng.integers(2, 16)), nodes=40, length_m=6 * NMI_M)
    shared = core.setup(req)
    solved = [nodes for _, _, nodes in core.solve_3d(req, shared, shared.assignments(req))]
    assert any(solved)
    for nodes in filter(None, solved):
        assert separation.check(nodes, req.intruders, req.separation).safe


@pytest.mark.fast
def test_other_speeds_when_the_end_is_taken() -> None:
    """An intruder overtaking on the ownship's own track reaches the end waypoint just as
    the ownship would: at the nominal speed every candidate is infeasible (the end node
    is inside its volume); 20 % faster, the ownship is there first and flies straight."""
    duration = LENGTH_M / SPEED_MPS
    v = np.array([0.0, 20.0, 0.0])
    late = IntruderState(
        id="O",
        position_m=tuple(np.array([0.0, LENGTH_M, ALT_M]) - v * duration),
        velocity_mps=tuple(v),
    )
    nominal = plan(_request([late]))
    assert not nominal.ok and "inside the separation volume of the end node" in nominal.reason
    req = replace(
        _request([late]), settings=replace(_request([]).settings, speed_factors=(0.8, 1.2))
    )
    result = plan(req)
    assert result.ok, result.reason
    assert result.chosen is not None and result.chosen.endswith("@1.2x")
    speeds = np.array(result.leg_speeds_mps)
    assert np.all(speeds >= 1.2 * SPEED_MPS - 1e-9) and np.all(speeds <= 1.32 * SPEED_MPS + 1e-9)
    assert result.nodes[-1].t_s == pytest.approx(duration / 1.2)
    assert separation.check(result.nodes, req.intruders, req.separation).safe
    ratio, _, _ = plan_min_ratio(result, req, step_s=0.5)
    assert ratio >= 1.0
    names = {c.heuristic for c in result.candidates}
    assert "vertical-above@0.8x" in names and "vertical-above" in names


@pytest.mark.fast
def test_the_margin_ladder_plans_wide_when_it_can() -> None:
    a, _ = _crosser_and_climber()
    req = replace(_request([a]), settings=replace(_request([]).settings, margins=(1.3,)))
    result = plan(req)
    assert result.ok and result.chosen is not None and result.chosen.endswith("*1.3")
    report = separation.check(result.nodes, req.intruders, req.separation)
    assert report.min_ratio >= 1.3 - 1e-6
    # an intruder 1.1 R_v above the end: the wide volume holds the end node, the bare one not
    high = IntruderState(
        id="H", position_m=(0.0, LENGTH_M, ALT_M + 1.1 * SEP.vertical_m), velocity_mps=(0, 0, 0)
    )
    result = plan(replace(req, intruders=(a, high)))
    assert result.ok and result.chosen is not None
    assert not result.chosen.endswith("*1.3"), result.chosen
    assert any(c.heuristic.endswith("*1.3") for c in result.candidates)
    with pytest.raises(ValueError, match=r"planner\.margins\[0\]: expected a number > 1"):
        PlannerSettings(margins=(0.9,))


@pytest.mark.fast
def test_relaxed_minima_only_when_nothing_buffered_is_safe() -> None:
    """The guardian's order: every stage against the buffered volumes (the nine, 3-D,
    other speeds), and only then against the bare minima."""
    a, b = _crosser_and_climber()
    # 2 km buffers make everything infeasible; the bare request needs a 3-D candidate
    buffered = _request([replace(i, pos_sigma_h_m=1000.0) for i in (a, b)], speed_factors=(0.8,))
    bare = replace(buffered, intruders=(a, b), settings=replace(buffered.settings, sigma_k=0.0))
    result = plan(buffered, relaxed=bare, relaxed_label="bare")
    assert result.ok and result.chosen is not None
    assert result.chosen.startswith("3d-") and result.chosen.endswith("~bare")
    names = [c.heuristic for c in result.candidates]
    assert names[:9] == [n for n, _ in NINE]
    first_bare = next(k for k, n in enumerate(names) if n.endswith("~bare"))
    assert any(n.startswith("3d-") for n in names[:first_bare])  # 3-D buffered first
    assert any(n.endswith("@0.8x") for n in names[:first_bare])  # and the other speed
    assert names[first_bare : first_bare + 9] == [f"{n}~bare" for n, _ in NINE]
    assert separation.check(result.nodes, bare.intruders, bare.separation).safe
    # a head-on intruder whose buffers (3 km lateral, 800 m vertical) close every way
    # past it: every buffered stage fails, and the bare nine find a path
    v = np.array([0.0, -40.0, 0.0])
    head_on = IntruderState(
        id="H",
        position_m=tuple(np.array([0, SPEED_MPS * 300, ALT_M]) - v * 300),
        velocity_mps=tuple(v),
    )
    wide = replace(head_on, pos_sigma_h_m=1500.0, pos_sigma_v_m=400.0)
    easy = plan(
        replace(buffered, intruders=(wide,)),
        relaxed=replace(bare, intruders=(head_on,)),
    )
    assert easy.chosen == "vertical-above~relaxed", easy.chosen
    names = [c.heuristic for c in easy.candidates]
    assert names.index("vertical-above~relaxed") > max(
        k for k, n in enumerate(names) if n.endswith("@0.8x")
    )
