"""Intruders on piecewise-linear trajectories: the model, the checker, the planner and the
turn-aware prediction, each against the independent dense-time oracle."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, note
from hypothesis import strategies as st
from oracle import Array, Motion, describe, min_ratio, plan_min_ratio

from sepassured import separation
from sepassured.model import Vec3
from sepassured.model.plan import (
    IntruderState,
    Node,
    PlannerSettings,
    PlanRequest,
    Separation,
    Trajectory,
)
from sepassured.planner import plan
from sepassured.traffic.hypotheses import PredictionMode, arc, predict
from sepassured.units import FT_M, KT_MPS, NMI_M

SEP = Separation(horizontal_m=4000 * FT_M, vertical_m=500 * FT_M)
LENGTH_M = 10 * NMI_M
SPEED_MPS = 29 * KT_MPS
ALT_M = 2000.0
DURATION_S = LENGTH_M / SPEED_MPS


def _request(intruders: Sequence[IntruderState], **settings: Any) -> PlanRequest:
    return PlanRequest(
        start_m=(0.0, 0.0, ALT_M),
        end_m=(0.0, LENGTH_M, ALT_M),
        speed_mps=SPEED_MPS,
        separation=SEP,
        intruders=tuple(intruders),
        settings=PlannerSettings(nodes=60, **settings),
    )


def _flown_turn(
    p0: Vec3, v0: Vec3, turn_dps: float, turn_s: float, t_end: float, dt: float = 0.01
) -> tuple[Array, Array]:
    """The true motion of a turning aircraft, integrated in small steps (clockwise
    positive), straight after ``turn_s``: an independent reference for the arcs."""
    times = np.arange(0.0, t_end + dt, dt)
    p = np.array(p0, dtype=float)
    v = np.array(v0, dtype=float)
    out = np.empty((times.size, 3))
    w = math.radians(turn_dps)
    for k, t in enumerate(times):
        out[k] = p
        if t < turn_s:
            # exact rotation over the step, so only the integration of p is approximate
            a = w * dt
            c, s = math.cos(a), math.sin(a)
            v_next = np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]])
            p = p + 0.5 * (v + v_next) * dt
            v = v_next
        else:
            p = p + v * dt
    return times, out


def _along(times: Array, positions: Array) -> Motion:
    return lambda t: np.stack([np.interp(t, times, positions[:, c]) for c in range(3)], axis=1)


# ----------------------------------------------------------------------------- model


@pytest.mark.fast
def test_trajectory_rejects_bad_knots() -> None:
    with pytest.raises(ValueError, match=r"trajectory\.times_s: expected at least 2 knots"):
        Trajectory(times_s=(0.0,), positions_m=((0, 0, 0),))
    with pytest.raises(ValueError, match="increase strictly"):
        Trajectory(times_s=(0.0, 0.0), positions_m=((0, 0, 0), (1, 0, 0)))
    with pytest.raises(ValueError, match="2 times but 1 positions"):
        Trajectory(times_s=(0.0, 1.0), positions_m=((0, 0, 0),))
    with pytest.raises(ValueError, match=r"trajectory\.pad_h_m: expected a length >= 0"):
        Trajectory(times_s=(0.0, 1.0), positions_m=((0, 0, 0), (1, 0, 0)), pad_h_m=-1)
    with pytest.raises(ValueError, match=r"trajectory\.positions_m\[1\]: expected 3 numbers"):
        Trajectory(times_s=(0.0, 1.0), positions_m=((0, 0, 0), (1, 0)))  # type: ignore[arg-type]


@pytest.mark.fast
def test_trajectory_extends_straight_beyond_its_knots() -> None:
    tr = Trajectory(times_s=(10.0, 20.0, 30.0), positions_m=((0, 0, 0), (100, 0, 0), (100, 50, 0)))
    assert tr.position_at(15.0) == pytest.approx((50, 0, 0))
    assert tr.position_at(0.0) == pytest.approx((-100, 0, 0))  # first piece, backwards
    assert tr.position_at(40.0) == pytest.approx((100, 100, 0))  # last piece, onwards
    assert tr.velocity_at(20.0) == pytest.approx((0, 5, 0))  # at a knot: the piece after


@pytest.mark.fast
def test_intruder_state_must_agree_with_its_trajectory() -> None:
    tr = Trajectory(times_s=(0.0, 10.0), positions_m=((0, 0, 0), (100, 0, 0)))
    ok = IntruderState.following("A", [tr], 5.0)
    assert ok.position_m == pytest.approx((50, 0, 0)) and ok.velocity_mps == pytest.approx(
        (10, 0, 0)
    )
    assert ok.position_at(20.0) == pytest.approx((200, 0, 0))
    with pytest.raises(
        ValueError, match=r"intruder B\.position_m: 50\.0 m from its first trajectory"
    ):
        IntruderState(
            id="B", position_m=(0, 0, 0), velocity_mps=(0, 0, 0), time_s=5.0, trajectories=(tr,)
        )


# ----------------------------------------------------------------------------- checker


@pytest.mark.fast
def test_two_knot_trajectory_is_the_constant_velocity_intruder() -> None:
    nodes = (
        Node(t_s=0.0, x_m=0.0, y_m=0.0, z_m=0.0),
        Node(t_s=100.0, x_m=0.0, y_m=2000.0, z_m=0.0),
    )
    sep = Separation(horizontal_m=1000.0, vertical_m=150.0)
    cv = IntruderState(id="H", position_m=(0.0, 4000.0, 50.0), velocity_mps=(0, -30, 0))
    tr = Trajectory(times_s=(20.0, 30.0), positions_m=(cv.position_at(20.0), cv.position_at(30.0)))
    as_traj = IntruderState.following("H", [tr], 0.0)
    a = separation.check(nodes, [cv], sep)
    b = separation.check(nodes, [as_traj], sep)
    assert b.losses[0].start_s == pytest.approx(a.losses[0].start_s)
    assert b.losses[0].end_s == pytest.approx(a.losses[0].end_s)
    assert b.min_ratio == pytest.approx(a.min_ratio, abs=1e-9)


@pytest.mark.fast
def test_pads_widen_the_volume() -> None:
    nodes = (
        Node(t_s=0.0, x_m=0.0, y_m=0.0, z_m=0.0),
        Node(t_s=100.0, x_m=0.0, y_m=2000.0, z_m=0.0),
    )
    sep = Separation(horizontal_m=1000.0, vertical_m=150.0)
    still = ((1100.0, 1000.0, 0.0), (1100.0, 1000.0, 0.0))
    bare = Trajectory(times_s=(0.0, 100.0), positions_m=still)
    padded = Trajectory(times_s=(0.0, 100.0), positions_m=still, pad_h_m=200.0)
    assert separation.check(nodes, [IntruderState.following("P", [bare], 0.0)], sep).safe
    report = separation.check(nodes, [IntruderState.following("P", [padded], 0.0)], sep)
    assert not report.safe and report.min_ratio == pytest.approx(1100 / 1200)


knot = st.tuples(st.floats(-4000, 4000), st.floats(-2000, 6000), st.floats(-300, 300))


@pytest.mark.fast
@given(
    st.lists(st.tuples(st.floats(-2000, 2000), st.floats(-200, 200)), min_size=2, max_size=5),
    st.lists(
        st.tuples(
            st.lists(st.floats(0.5, 60.0), min_size=1, max_size=6),
            st.lists(knot, min_size=7, max_size=7),
            st.floats(-20, 180),
            st.floats(0, 300),
            st.floats(0, 50),
        ),
        min_size=1,
        max_size=3,
    ),
    st.booleans(),
)
def test_checker_agrees_with_dense_sampling_on_trajectories(
    path: list[tuple[float, float]],
    hyps: list[tuple[list[float], list[Vec3], float, float, float]],
    straight_too: bool,
) -> None:
    nodes = [Node(t_s=40.0 * k, x_m=x, y_m=600.0 * k, z_m=z) for k, (x, z) in enumerate(path)]
    sep = Separation(horizontal_m=1000.0, vertical_m=150.0)
    trajs: list[Trajectory] = []
    for gaps, pts, t_first, pad_h, pad_v in hyps:
        times = t_first + np.concatenate([[0.0], np.cumsum(gaps)])
        trajs.append(
            Trajectory(
                times_s=tuple(times),
                positions_m=tuple(pts[: times.size]),
                pad_h_m=pad_h,
                pad_v_m=pad_v,
            )
        )
    intruders = [IntruderState.following("T", trajs, 0.0)]
    if straight_too:
        intruders.append(
            IntruderState(id="S", position_m=(500, 3000, 0), velocity_mps=(-5, -20, 1))
        )
    report = separation.check(nodes, intruders, sep)
    sampled, _, _ = min_ratio(
        [(n.t_s, n.x_m, n.y_m, n.z_m) for n in nodes],
        [d for i in intruders for d in describe(i)],
        sep.horizontal_m,
        sep.vertical_m,
        step_s=0.05,
    )
    note(f"{report.min_ratio} {sampled}")
    assert report.min_ratio <= sampled + 1e-9
    # sampling every 0.05 s misses at most half a step of the ratio's fastest change
    speeds = [
        np.diff(np.array(tr.positions_m), axis=0) / np.diff(tr.times_s)[:, None] for tr in trajs
    ]
    own = np.diff([n.position_m for n in nodes], axis=0) / 40.0
    v = np.abs(np.concatenate([*speeds, own, [[5, 20, 1]]]))
    rate = 2 * (
        np.max(np.hypot(v[:, 0], v[:, 1])) / sep.horizontal_m + np.max(v[:, 2]) / sep.vertical_m
    )
    assert sampled - report.min_ratio < 0.01 + 0.025 * rate
    if sampled < 0.99:
        assert not report.safe
    if report.min_ratio > 1.0 + 1e-9:
        assert report.safe


# ----------------------------------------------------------------------------- planner


def _wiggle(
    ident: str,
    t_c: float,
    miss_x: float,
    speed: float,
    heading_deg: float,
    zig_s: float,
    zig_m: float,
    vz: float = 0.0,
) -> IntruderState:
    """An intruder aimed near the ownship at ``t_c`` that zig-zags sideways every
    ``zig_s`` seconds by ``zig_m``: no constant velocity describes it."""
    h = math.radians(heading_deg)
    v = np.array([speed * math.sin(h), speed * math.cos(h), vz])
    side = np.array([math.cos(h), -math.sin(h), 0.0])
    meet = np.array([miss_x, SPEED_MPS * t_c, ALT_M])
    times = np.arange(0.0, DURATION_S + zig_s, zig_s)
    pts = [meet + v * (t - t_c) + side * (zig_m if k % 2 else 0.0) for k, t in enumerate(times)]
    tr = Trajectory(times_s=tuple(times), positions_m=tuple(tuple(p) for p in pts))
    return IntruderState.following(ident, [tr], 0.0)


@given(
    st.lists(
        st.tuples(
            st.floats(0.1, 0.9),
            st.floats(-1.5, 1.5),
            st.floats(20, 120),
            st.floats(0, 360),
            st.floats(10, 120),
            st.floats(-1500, 1500),
            st.sampled_from([0.0, 0.0, 5.0, -5.0]),
        ),
        min_size=1,
        max_size=8,
    )
)
def test_plans_against_trajectories_are_safe_at_every_instant(
    draws: list[tuple[float, float, float, float, float, float, float]],
) -> None:
    intruders = [
        _wiggle(f"W{k}", f * DURATION_S, mx * SEP.horizontal_m, v, h, zs, zm, vz)
        for k, (f, mx, v, h, zs, zm, vz) in enumerate(draws)
    ]
    req = _request(intruders)
    result = plan(req)
    note(f"{result.status} {result.chosen} {result.reason}")
    if result.ok:
        assert separation.check(result.nodes, req.intruders, req.separation).safe
        ratio, t, j = plan_min_ratio(result, req, step_s=0.5)
        assert ratio >= 1.0, (ratio, t, j)


@pytest.mark.fast
def test_clairvoyant_plan_on_a_densely_sampled_track() -> None:
    """The clairvoyant use: the intruder's whole future sampled at 1 Hz (a turn through
    the ownship's path); the plan is safe against that very track."""
    p0, v0 = (-6000.0, 3000.0, ALT_M), (0.0, 60.0, 0.0)
    times, truth = _flown_turn(p0, v0, 2.0, 90.0, DURATION_S + 1, dt=0.05)
    every = slice(None, None, 20)  # one knot a second
    tr = Trajectory(times_s=tuple(times[every]), positions_m=tuple(map(tuple, truth[every])))
    req = _request([IntruderState.following("C", [tr], 0.0)])
    result = plan(req)
    assert result.ok, result.reason
    ratio, _, _ = plan_min_ratio(result, req, step_s=0.5, truth=[_along(times, truth)])
    assert ratio >= 1.0 - 1e-3  # the 1-Hz chords of a 60 m/s turn stray < 0.1 m


# ----------------------------------------------------------------------------- prediction


@pytest.mark.parametrize("turn_dps", [-3.0, -1.0, 0.5, 3.0, 6.0])
def test_arc_chords_stay_within_their_pad(turn_dps: float) -> None:
    p0, v0 = (100.0, -200.0, ALT_M), (40.0, 50.0, 2.0)
    tr = arc(p0, v0, 0.0, turn_dps, 400.0)
    times, truth = _flown_turn(p0, v0, turn_dps, 180.0 / abs(turn_dps), 400.0)
    poly = np.array([tr.position_at(t) for t in times])
    off = np.hypot(*(poly - truth)[:, :2].T)
    assert np.max(off) <= tr.pad_h_m + 0.05  # 0.05 m: the reference's integration error
    assert 0 < tr.pad_h_m <= 30.0
    assert np.max(np.abs(poly[:, 2] - truth[:, 2])) < 1e-6


def _turner() -> tuple[Vec3, Vec3, float]:
    """Left of the path, flying north at 60 m/s, turning right at 3 deg/s: straight on it
    passes 3 km clear; turning, it crosses the path in front of the ownship."""
    v0 = (0.0, 60.0, 0.0)
    p0 = (-3000.0, 15000.0, ALT_M)
    return p0, v0, 3.0


@pytest.mark.fast
def test_constant_velocity_prediction_misses_the_turn() -> None:
    p0, v0, turn = _turner()
    req = _request([IntruderState(id="T", position_m=p0, velocity_mps=v0)])
    result = plan(req)
    assert result.ok
    times, truth = _flown_turn(p0, v0, turn, 60.0, DURATION_S + 1)
    ratio, _, _ = plan_min_ratio(result, req, step_s=0.5, truth=[_along(times, truth)])
    assert ratio < 1.0


@pytest.mark.parametrize("mode", ["arc", "envelope"])
def test_turn_aware_prediction_avoids_the_turn(mode: PredictionMode) -> None:
    p0, v0, turn = _turner()
    straight = IntruderState(id="T", position_m=p0, velocity_mps=v0)
    predicted = predict(straight, turn, DURATION_S, turn_rate_sigma_dps=0.3, mode=mode)
    assert len(predicted.trajectories) == (1 if mode == "arc" else 3)
    req = _request([predicted])
    result = plan(req)
    assert result.ok, result.reason
    assert separation.check(result.nodes, req.intruders, req.separation).safe
    for trial_turn_s in (60.0, 0.0) if mode == "envelope" else (60.0,):
        # the turn as predicted (60 s: the 180-degree limit), and for the envelope also a
        # turn that ends at once
        times, truth = _flown_turn(p0, v0, turn, trial_turn_s, DURATION_S + 1)
        ratio, t, _ = plan_min_ratio(result, req, step_s=0.5, truth=[_along(times, truth)])
        assert ratio >= 1.0, (trial_turn_s, ratio, t)


@pytest.mark.fast
def test_straight_tracks_are_left_alone() -> None:
    cv = IntruderState(id="S", position_m=(0, 0, 0), velocity_mps=(10, 0, 0))
    assert predict(cv, 0.05, 600.0) is cv
    flat = arc((0, 0, 0), (10, 0, 0), 0.0, 0.0, 600.0)
    assert flat.times_s == (0.0, 600.0) and flat.pad_h_m == 0.0


@pytest.mark.fast
def test_sigmas_survive_prediction() -> None:
    cv = IntruderState(
        id="S",
        position_m=(0, 0, 0),
        velocity_mps=(10, 0, 0),
        pos_sigma_h_m=30.0,
        vel_sigma_v_mps=1.0,
    )
    out = predict(cv, 2.0, 300.0)
    assert (out.pos_sigma_h_m, out.vel_sigma_v_mps) == (30.0, 1.0)
    assert replace(out, trajectories=()).position_m == cv.position_m


def _levelling(start: Vec3, velocity: Vec3, level_s: float) -> Motion:
    """A descending aircraft that levels off at ``level_s`` (never: ``inf``)."""
    p0, v0 = np.array(start, dtype=float), np.array(velocity, dtype=float)

    def at(t: Array) -> Array:
        climb_t = np.minimum(t, level_s)
        out: Array = p0[None, :] + v0[None, :] * t[:, None]
        out[:, 2] = p0[2] + v0[2] * climb_t
        return out

    return at


@pytest.mark.fast
def test_level_off_hypothesis_covers_every_level_off_time() -> None:
    """Head-on, descending through the ownship's altitude: at constant velocity it is
    far below when they meet, so the straight path looks clear; but it may level off at
    any moment. With the level-off hypothesis the plan is clear of all of them."""
    t_meet = 300.0
    v0 = (0.0, -60.0, -5.0)
    p0 = (0.0, SPEED_MPS * t_meet + 60.0 * t_meet, ALT_M + 400.0)
    cv = IntruderState(id="D", position_m=p0, velocity_mps=v0)
    levels = [0.0, 40.0, 75.0, 120.0, math.inf]
    naive = plan(_request([cv]))
    assert naive.ok
    worst = min(
        plan_min_ratio(naive, _request([cv]), step_s=0.5, truth=[_levelling(p0, v0, s)])[0]
        for s in levels
    )
    assert worst < 1.0  # levelling off at 75 s it is 25 m above the ownship's altitude
    predicted = predict(cv, 0.0, DURATION_S, level_off=True)
    assert len(predicted.trajectories) > 10
    req = _request([predicted])
    result = plan(req)
    assert result.ok, result.reason
    for s in levels:
        ratio, t, _ = plan_min_ratio(result, req, step_s=0.5, truth=[_levelling(p0, v0, s)])
        assert ratio >= 1.0, (s, ratio, t)
    # only level altitudes the ownship can come near need a hypothesis (here: its 8-degree
    # reach and the minimum), and the first beyond
    reach = SEP.vertical_m + SPEED_MPS * DURATION_S / 2 * math.tan(math.radians(8))
    reach = min(reach, 800.0)
    band = predict(
        cv, 0.0, DURATION_S, level_off=True, altitude_band_m=(ALT_M - reach, ALT_M + reach)
    )
    assert 10 < len(band.trajectories) < len(predicted.trajectories)
    result = plan(_request([band]))
    for s in levels:
        ratio, t, _ = plan_min_ratio(result, req, step_s=0.5, truth=[_levelling(p0, v0, s)])
        assert ratio >= 1.0, (s, ratio, t)
    level = IntruderState(id="L", position_m=p0, velocity_mps=(0.0, -60.0, 0.5))
    assert predict(level, 0.0, 600.0, level_off=True) is level  # 0.5 m/s: not climbing
