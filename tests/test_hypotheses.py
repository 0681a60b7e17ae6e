"""The hypotheses of a track's motion in the traffic picture: a turning track's arcs, a
climbing or descending track's level-offs and the bounds of a change of its vertical
rate, each planned against and checked by the independent dense-time oracle; and the
guardian's use of them (a margin worth an upload only when a path clears them all)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from oracle import Array, Motion, plan_min_ratio
from test_traffic_table import LAT0, LON0, ownship, report
from test_trajectories import DURATION_S, SPEED_MPS, _request

from sepassured.geo import PathFrame
from sepassured.model import Vec3
from sepassured.model.plan import IntruderState
from sepassured.model.tracks import TrafficConfig
from sepassured.planner import plan
from sepassured.traffic import TrackTable
from sepassured.traffic.hypotheses import predict, rate_changes
from sepassured.units import FPM_MPS

FRAME = PathFrame.from_origin(LAT0, LON0, 600.0, 0.0)
DELTA_MPS = 500 * FPM_MPS


def _vertical(start: Vec3, velocity: Vec3, vz_of_t: Callable[[Array], Array]) -> Motion:
    """Straight and level in the horizontal; its height the integral of ``vz_of_t``."""
    p0, v0 = np.array(start, dtype=float), np.array(velocity, dtype=float)

    def at(t: Array) -> Array:
        out: Array = p0[None, :] + v0[None, :] * t[:, None]
        fine = np.linspace(0.0, float(np.max(t)) if t.size else 0.0, 20_001)
        z = p0[2] + np.concatenate([[0.0], np.cumsum(vz_of_t(fine[1:]) * np.diff(fine))])
        out[:, 2] = np.interp(t, fine, z)
        return out

    return at


def _rate_changes(vz: float) -> list[Motion]:
    """Motions whose vertical rate strays from ``vz`` by up to ``DELTA_MPS``: at once, late,
    back and forth, and the reported rate kept."""
    return [
        lambda t: np.full_like(t, vz),
        lambda t: np.full_like(t, vz + DELTA_MPS),
        lambda t: np.full_like(t, vz - DELTA_MPS),
        lambda t: np.where(t > 90.0, vz - DELTA_MPS, vz),
        lambda t: np.where(t > 40.0, vz + DELTA_MPS, vz),
        lambda t: vz + DELTA_MPS * np.sin(t / 25.0),
    ]


@pytest.mark.fast
def test_rate_change_bounds_hold_every_change_between_them() -> None:
    p0, v0 = (0.0, 9000.0, 2100.0), (0.0, -60.0, -2.0)
    low, high = rate_changes(p0, v0, 0.0, 300.0, DELTA_MPS)
    for vz_of_t in _rate_changes(v0[2]):
        truth = _vertical(p0, v0, vz_of_t)(np.linspace(0.0, 300.0, 301))
        for k, t in enumerate(np.linspace(0.0, 300.0, 301)):
            lo, hi = sorted((low.position_at(t)[2], high.position_at(t)[2]))
            assert lo - 1e-6 <= truth[k, 2] <= hi + 1e-6
            assert math.isclose(truth[k, 1], low.position_at(t)[1], abs_tol=1e-6)
    assert rate_changes(p0, v0, 0.0, 300.0, 0.0) == []


def test_a_plan_clear_of_the_rate_change_bounds_is_clear_of_every_change() -> None:
    """Head-on, descending gently 150 m above the ownship's altitude: at its reported rate
    it passes 290 ft over when they meet, clear; descending 500 ft/min faster from any
    moment it meets the ownship. Planned against the two bounds, the path is clear of
    every such motion (checked by the oracle, not the planner's own check)."""
    t_meet = 200.0
    v0 = (0.0, -60.0, -0.3)
    p0 = (0.0, SPEED_MPS * t_meet + 60.0 * t_meet, 2000.0 + 150.0)
    cv = IntruderState(id="D", position_m=p0, velocity_mps=v0)
    motions = [_vertical(p0, v0, f) for f in _rate_changes(v0[2])]
    naive = plan(_request([cv]))
    assert naive.ok
    worst = min(plan_min_ratio(naive, _request([cv]), step_s=0.5, truth=[m])[0] for m in motions)
    assert worst < 1.0
    hedged = predict(cv, 0.0, DURATION_S, rate_change_mps=DELTA_MPS)
    assert len(hedged.trajectories) == 3  # straight on, and the two bounds
    req = _request([hedged])
    result = plan(req)
    assert result.ok, result.reason
    for m in motions:
        ratio, t, _ = plan_min_ratio(result, req, step_s=0.5, truth=[m])
        assert ratio >= 1.0, (ratio, t)


def _picture_of(table: TrackTable, now_s: float) -> tuple[IntruderState, ...]:
    own = ownship(time_s=now_s)
    return table.picture(now_s).intruders(FRAME, now_s, own, time_s=now_s)


@pytest.mark.fast
def test_the_picture_gives_a_climbing_track_its_hypotheses_and_a_level_one_none() -> None:
    table = TrackTable()
    for k in range(5):
        table.update(report(icao_address=0xA00001, vertical_speed_mps=5.0, tslc_s=0.0), 100.0 + k)
        table.update(report(icao_address=0xA00002, vertical_speed_mps=0.0), 100.0 + k)
    by_id = {i.id: i for i in _picture_of(table, 104.0)}
    level, climbing = by_id["A00002"], by_id["A00001"]
    assert level.trajectories == ()  # the paper's constant-velocity intruder, unchanged
    assert len(climbing.trajectories) > 3  # straight, level-offs, the two rate bounds
    vz = climbing.velocity_mps[2]
    rates = sorted(tr.velocity_at(104.0)[2] for tr in climbing.trajectories)
    assert rates[0] == pytest.approx(vz - DELTA_MPS) and rates[-1] == pytest.approx(vz + DELTA_MPS)
    later = [tr.velocity_at(104.0 + 250.0)[2] for tr in climbing.trajectories]
    assert sum(1 for r in later if r == 0.0) >= 2  # level-offs, near our altitude
    assert climbing.nominal().trajectories == () and climbing.nominal().position_m == (
        climbing.position_m
    )
    off = TrafficConfig(level_off_prediction=False, vertical_rate_change_mps=0.0)
    table_off = TrackTable(off)
    for k in range(5):
        table_off.update(report(icao_address=0xA00001, vertical_speed_mps=5.0), 100.0 + k)
    assert _picture_of(table_off, 104.0)[0].trajectories == ()


@pytest.mark.fast
@pytest.mark.parametrize("mode", ["straight", "arc", "envelope"])
def test_the_picture_predicts_a_measurably_turning_track_on_its_arc(mode: str) -> None:
    """A track reporting a standard-rate right turn: its hypotheses are the arc (and, in
    the envelope, straight on and the tighter turn); ``straight`` keeps none."""
    cfg = TrafficConfig(turn_prediction=mode, level_off_prediction=False)  # type: ignore[arg-type]
    table = TrackTable(cfg)
    speed, rate_dps, radius = 50.0, 3.0, 50.0 / math.radians(3.0)
    for k in range(30):
        heading = 90.0 + rate_dps * k
        a = math.radians(heading - 90.0)
        east, north = 2000.0 + radius * math.sin(a), 3000.0 - radius * (1 - math.cos(a))
        lat, lon = _at(east, north)
        table.update(
            report(lat_deg=lat, lon_deg=lon, heading_deg=heading % 360, ground_speed_mps=speed),
            100.0 + k,
        )
    (intr,) = _picture_of(table, 129.0)
    count = {"straight": 0, "arc": 1, "envelope": 3}[mode]
    assert len(intr.trajectories) == count
    if count:
        # a minute on, the arc is where the turn goes (within the chords' pad and the
        # reports' noise-free fit)
        t = 129.0 + 60.0
        truth_a = math.radians(90.0 + rate_dps * 89 - 90.0)
        truth = (2000.0 + radius * math.sin(truth_a), 3000.0 - radius * (1 - math.cos(truth_a)))
        x, y, _ = intr.trajectories[-1 if mode == "arc" else 1].position_at(t)
        e, n = FRAME.to_enu(x, y) if hasattr(FRAME, "to_enu") else (x, y)
        assert math.dist((e, n), truth) < 150.0


def _at(e: float, n: float) -> tuple[float, float]:
    from test_traffic_table import at

    return at(e, n)
