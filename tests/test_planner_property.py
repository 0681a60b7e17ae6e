"""Random encounters (hypothesis): the planner never raises, every ok plan is safe, and
every refusal is one where the straight path loses separation (each example asserts)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import event, given, note
from hypothesis import strategies as st
from oracle import Knots, plan_min_ratio

from sepassured import separation
from sepassured.model.plan import IntruderState, Plan, PlannerSettings, PlanRequest, Separation
from sepassured.planner import plan
from sepassured.units import FPM_MPS, FT_M, KT_MPS, NMI_M

SEP = Separation(horizontal_m=4000 * FT_M, vertical_m=500 * FT_M)
LENGTH_M = 15 * NMI_M
SPEED_MPS = 29 * KT_MPS
ALT_M = 8200 * FT_M
DURATION_S = LENGTH_M / SPEED_MPS


@st.composite
def intruder(draw: st.DrawFn, ident: str) -> IntruderState:
    """An intruder aimed near the nominal path at a random time, any geometry."""
    t_c = draw(st.floats(0.05, 0.95)) * DURATION_S
    miss_x = draw(st.floats(-1.5, 1.5)) * SEP.horizontal_m
    miss_y = draw(st.floats(-1.5, 1.5)) * SEP.horizontal_m
    miss_z = draw(st.floats(-2.0, 2.0)) * SEP.vertical_m
    speed = draw(st.floats(0, 300)) * KT_MPS
    track = math.radians(draw(st.floats(0, 360)))
    vz = draw(st.sampled_from([0.0, 0.0, 1.0, -1.0])) * draw(st.floats(0, 3000)) * FPM_MPS
    v = np.array([speed * math.sin(track), speed * math.cos(track), vz])
    point = np.array([miss_x, SPEED_MPS * t_c + miss_y, ALT_M + miss_z])
    return IntruderState(id=ident, position_m=tuple(point - v * t_c), velocity_mps=tuple(v))


@st.composite
def request(draw: st.DrawFn) -> PlanRequest:
    m = draw(st.integers(1, 20))
    intruders = tuple(draw(intruder(f"T{k}")) for k in range(m))
    nodes = draw(st.sampled_from([20, 40, 80]))
    extended = draw(st.booleans())
    settings = PlannerSettings(nodes=nodes, extended=extended and m <= 8)
    return PlanRequest(
        start_m=(0.0, 0.0, ALT_M),
        end_m=(0.0, LENGTH_M, ALT_M),
        speed_mps=SPEED_MPS,
        separation=SEP,
        intruders=intruders,
        settings=settings,
    )


def _assert_safe(result: Plan, req: PlanRequest) -> None:
    report = separation.check(result.nodes, req.intruders, req.separation)
    assert report.safe, report.losses
    ratio, t, j = plan_min_ratio(result, req, step_s=1.0)
    assert ratio >= 1.0, (ratio, t, None if j is None else req.intruders[j])


def _assert_refused_for_cause(result: Plan, req: PlanRequest) -> None:
    """An infeasible plan says why, has no candidate left ok, and is one the encounter
    called for: the straight path loses separation (by the oracle, against each volume
    widened by the largest uncertainty buffer the planner can give it), so a planner
    that refused everything would fail here."""
    assert result.status == "infeasible" and result.reason and not result.nodes
    assert all(c.status != "ok" for c in result.candidates), result.candidates
    straight = plan(replace(req, intruders=()))
    assert straight.ok
    k, ahead_s = req.settings.sigma_k, req.settings.sigma_horizon_s
    widened: list[Knots] = [
        {
            "t": (i.time_s, i.time_s + 1.0),
            "p": (i.position_m, i.position_at(i.time_s + 1.0)),
            "pad_h": k * (i.pos_sigma_h_m + i.vel_sigma_h_mps * ahead_s),
            "pad_v": k * (i.pos_sigma_v_m + i.vel_sigma_v_mps * ahead_s),
        }
        for i in req.intruders
    ]
    ratio, _, _ = plan_min_ratio(straight, req, step_s=1.0, truth=widened)
    assert ratio < 1.0, (ratio, result.reason)


def _assert_plan_honest(result: Plan, req: PlanRequest) -> None:
    """Safe when ok, refused for cause when not: something is asserted on every example."""
    event("ok" if result.ok else "infeasible")
    if result.ok:
        _assert_safe(result, req)
    else:
        _assert_refused_for_cause(result, req)


@given(request())
def test_random_encounters_ok_plans_are_safe(req: PlanRequest) -> None:
    result = plan(req)  # must not raise
    note(f"{result.status} {result.chosen} {result.reason}")
    assert result.status in ("ok", "infeasible")
    assert len(result.candidates) >= 9
    for c in result.candidates:
        assert c.status == "ok" or c.reason, c
    if result.ok:
        assert result.chosen in {c.heuristic for c in result.candidates if c.ok}
    _assert_plan_honest(result, req)


@given(request(), st.floats(0.5, 3.0))
def test_uncertainty_buffers_keep_plans_safe(req: PlanRequest, k: float) -> None:
    sigma = tuple(
        replace(i, pos_sigma_h_m=50.0, pos_sigma_v_m=20.0, vel_sigma_h_mps=2.0, vel_sigma_v_mps=0.5)
        for i in req.intruders
    )
    req = replace(req, intruders=sigma, settings=replace(req.settings, sigma_k=k))
    _assert_plan_honest(plan(req), req)


@pytest.mark.fast
def test_horizontal_plan_when_vertical_is_closed() -> None:
    """A floor and ceiling that leave no vertical room force a horizontal avoidance."""
    t_c = 900.0  # it crosses the nominal path exactly where the ownship is then
    crossing = IntruderState(
        id="X", position_m=(-60.0 * t_c, SPEED_MPS * t_c, ALT_M), velocity_mps=(60.0, 0.0, 0.0)
    )
    req = PlanRequest(
        start_m=(0.0, 0.0, ALT_M),
        end_m=(0.0, LENGTH_M, ALT_M),
        speed_mps=SPEED_MPS,
        separation=SEP,
        intruders=(crossing,),
        settings=PlannerSettings(floor_m=ALT_M - 10, ceiling_m=ALT_M + 10),
    )
    result = plan(req)
    assert result.ok and result.chosen is not None, result
    assert result.chosen.startswith("horizontal"), result
    assert max(abs(n.x_m) for n in result.nodes) > 100
    _assert_safe(result, req)
    speeds = np.array(result.leg_speeds_mps) / SPEED_MPS
    assert np.all(np.abs(speeds - 1) <= req.settings.speed_tolerance + 1e-12)


@pytest.mark.fast
def test_fast_intruder_between_nodes_is_avoided() -> None:
    """A 250-kt intruder that crosses the path between two node times: constraining only
    the nodes would fly through it; the plan keeps separation at every instant."""
    n = 12  # few nodes: ~1.25 nmi and ~155 s apart
    req0 = PlanRequest(
        start_m=(0.0, 0.0, ALT_M),
        end_m=(0.0, LENGTH_M, ALT_M),
        speed_mps=SPEED_MPS,
        separation=SEP,
        settings=PlannerSettings(nodes=n),
    )
    leg_t = DURATION_S / (n - 1)
    t_c = 5.5 * leg_t  # halfway between nodes 5 and 6
    v = np.array([250 * KT_MPS, 0.0, 0.0])
    point = np.array([0.0, SPEED_MPS * t_c, ALT_M])
    fast = IntruderState(id="FAST", position_m=tuple(point - v * t_c), velocity_mps=tuple(v))
    req = replace(req0, intruders=(fast,))
    # at the node times the intruder is far from the ownship: a node-only check passes
    for k in range(n):
        t = k * leg_t
        p = fast.position_at(t)
        assert math.hypot(p[0], p[1] - SPEED_MPS * t) > SEP.horizontal_m
    # ...but the straight path loses separation between the nodes
    straight = plan(req0)
    assert not separation.check(straight.nodes, (fast,), SEP).safe
    result = plan(req)
    assert result.ok
    _assert_safe(result, req)


@pytest.mark.fast
def test_intruder_on_the_end_node_is_infeasible_with_a_reason() -> None:
    parked = IntruderState(id="B", position_m=(0.0, LENGTH_M, ALT_M), velocity_mps=(0, 0, 0))
    req = PlanRequest(
        start_m=(0.0, 0.0, ALT_M),
        end_m=(0.0, LENGTH_M, ALT_M),
        speed_mps=SPEED_MPS,
        separation=SEP,
        intruders=(parked,),
    )
    result = plan(req)
    assert result.status == "infeasible"
    assert "intruder B is inside the separation volume of the end node" in result.reason


@pytest.mark.fast
def test_intruder_on_the_start_node_is_infeasible_with_a_reason() -> None:
    parked = IntruderState(id="S", position_m=(100.0, 0.0, ALT_M + 30), velocity_mps=(0, 0, 0))
    req = PlanRequest(
        start_m=(0.0, 0.0, ALT_M),
        end_m=(0.0, LENGTH_M, ALT_M),
        speed_mps=SPEED_MPS,
        separation=SEP,
        intruders=(parked,),
    )
    result = plan(req)
    assert result.status == "infeasible"
    assert (
        "intruder S is inside the separation volume of the start node at t = 0 s" in result.reason
    )


@pytest.mark.fast
def test_no_intruders_gives_the_straight_line() -> None:
    req = PlanRequest(
        start_m=(0.0, 0.0, ALT_M),
        end_m=(0.0, LENGTH_M, ALT_M + 100),
        speed_mps=SPEED_MPS,
        separation=SEP,
    )
    result = plan(req)
    assert result.ok and result.path_length_m is not None
    assert abs(result.path_length_m - math.hypot(LENGTH_M, 100)) < 1e-6
