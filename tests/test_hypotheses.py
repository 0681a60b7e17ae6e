"""The hypotheses of a track's motion in the traffic picture: a turning track's arcs, a
climbing or descending track's level-offs and the bounds of a change of its vertical
rate, each planned against and checked by the independent dense-time oracle; and the
guardian's use of them (a margin worth an upload only when a path clears them all)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import pytest
from oracle import Array, Motion, plan_min_ratio
from test_guardian import FRAME as GUARDIAN_FRAME
from test_guardian import (
    HOME,
    SEP,
    SPEED,
    _flown,
    _guardian,
    _mission,
    _ownship,
    _report,
    _uploaded,
)
from test_traffic_table import LAT0, LON0, at, ownship, report
from test_trajectories import DURATION_S, SPEED_MPS, _request

from sepassured import separation
from sepassured.geo import Geodetic, PathFrame
from sepassured.guardian import Guardian
from sepassured.model import Vec3
from sepassured.model.plan import IntruderState
from sepassured.model.tracks import TrafficConfig
from sepassured.planner import plan
from sepassured.traffic import TrackTable
from sepassured.traffic.hypotheses import RATE_FAN_GAP_M, predict, rate_changes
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
    fan = rate_changes(p0, v0, 0.0, 300.0, DELTA_MPS)
    assert len(fan) == 2 * math.ceil(DELTA_MPS * 300.0 / RATE_FAN_GAP_M)
    times = np.linspace(0.0, 300.0, 301)
    heights = np.array([[tr.position_at(t)[2] for tr in fan] for t in times])
    heights.sort(axis=1)
    # neighbours (with the straight one) never farther apart than the gap
    with_straight = np.sort(np.column_stack([heights, p0[2] + v0[2] * times]), axis=1)
    assert np.max(np.diff(with_straight, axis=1)) <= RATE_FAN_GAP_M + 1e-6
    for vz_of_t in _rate_changes(v0[2]):
        truth = _vertical(p0, v0, vz_of_t)(times)
        assert np.all(heights[:, 0] - 1e-6 <= truth[:, 2])
        assert np.all(truth[:, 2] <= heights[:, -1] + 1e-6)
        assert np.allclose(truth[:, 1], [fan[0].position_at(t)[1] for t in times])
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
    assert len(hedged.trajectories) > 3  # straight on, and the fan of rates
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
    table = TrackTable(TrafficConfig(level_off_prediction=True, vertical_rate_change_mps=DELTA_MPS))
    for k in range(5):
        table.update(report(icao_address=0xA00001, vertical_speed_mps=5.0, tslc_s=0.0), 100.0 + k)
        table.update(report(icao_address=0xA00002, vertical_speed_mps=0.0), 100.0 + k)
    by_id = {i.id: i for i in _picture_of(table, 104.0)}
    level, climbing = by_id["A00002"], by_id["A00001"]
    assert level.trajectories == ()  # the paper's constant-velocity intruder, unchanged
    assert len(climbing.trajectories) > 3  # straight, level-offs, the fan of rates
    vz = climbing.velocity_mps[2]
    rates = sorted(tr.velocity_at(104.0)[2] for tr in climbing.trajectories)
    assert rates[0] == pytest.approx(vz - DELTA_MPS) and rates[-1] == pytest.approx(vz + DELTA_MPS)
    later = [tr.velocity_at(104.0 + 250.0)[2] for tr in climbing.trajectories]
    assert sum(1 for r in later if r == 0.0) >= 2  # level-offs, near our altitude
    (first,) = climbing.nominal().trajectories  # straight on, the likeliest
    assert first.velocity_at(200.0) == pytest.approx(climbing.velocity_mps)
    levels_only = TrackTable(TrafficConfig(level_off_prediction=True))  # no fan of rates
    for k in range(5):
        levels_only.update(report(icao_address=0xA00001, vertical_speed_mps=5.0), 100.0 + k)
    (levels,) = _picture_of(levels_only, 104.0)
    assert {tr.velocity_at(104.0)[2] for tr in levels.trajectories} == {levels.velocity_mps[2]}
    table_off = TrackTable()  # by default: the reported rate only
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
        lat, lon = at(east, north)
        table.update(
            report(lat_deg=lat, lon_deg=lon, heading_deg=heading % 360, ground_speed_mps=speed),
            100.0 + k,
        )
    (intr,) = _picture_of(table, 129.0)
    count = {"straight": 0, "arc": 1, "envelope": 3}[mode]
    assert len(intr.trajectories) == count
    if count:
        # a minute on, the measured arc is where the turn goes (noise-free reports)
        t = 129.0 + 60.0
        truth_a = math.radians(90.0 + rate_dps * 89 - 90.0)
        truth = (2000.0 + radius * math.sin(truth_a), 3000.0 - radius * (1 - math.cos(truth_a)))
        x, y, _ = intr.trajectories[-1 if mode == "arc" else 1].position_at(t)
        assert math.dist(FRAME.to_enu(x, y), truth) < 150.0


# ----------------------------------------------------------------------------- the guardian


def _descending(t_meet_s: float, above_m: float, vz_mps: float) -> tuple[Guardian, TrackTable]:
    """Head-on, ``above_m`` over the ownship and descending: straight on it is far below
    when they meet; levelling off on the way it would not be."""
    g = _guardian()
    table = TrackTable(TrafficConfig(level_off_prediction=True))
    closing = SPEED + 60.0
    rep = _report(0xABC00D, closing * t_meet_s, -60.0, 2500.0 + above_m)
    table.update(dataclasses.replace(rep, vertical_speed_mps=vz_mps), 0.0)
    return g, table


@pytest.mark.fast
def test_a_conflict_with_a_level_off_alone_is_avoided_when_a_path_clears_them_all() -> None:
    g, table = _descending(300.0, 400.0, -5.0)
    picture = table.picture(0.0)
    own = _ownship(0.0)
    intr = picture.intruders(GUARDIAN_FRAME, 0.0, own, time_s=0.0)
    assert len(intr[0].trajectories) > 5
    straight = _flown(HOME, _mission(), 1)
    assert separation.check(straight, [i.nominal() for i in intr], SEP).safe
    assert not separation.check(straight, intr, SEP).safe  # a level-off meets it
    d = g.tick(0.0, own, picture, 1)
    assert d.action == "upload" and "~nominal" not in d.reason, d.reason
    here = Geodetic(own.lat_deg, own.lon_deg, own.alt_msl_m)
    assert separation.check(_flown(here, _uploaded(d), 1), intr, SEP).safe


@pytest.mark.fast
def test_a_conflict_with_hypotheses_no_path_clears_keeps_the_mission_without_alarm() -> None:
    """A minute out, 150 m above and descending 10 m/s through our altitude: no path
    clears its level-offs in time, while straight on it passes clear below; so the mission
    stays, with no alert, no fallback and no best effort."""
    g, table = _descending(60.0, 150.0, -10.0)
    own = _ownship(0.0)
    picture = table.picture(0.0)
    intr = picture.intruders(GUARDIAN_FRAME, 0.0, own, time_s=0.0)
    straight = _flown(HOME, _mission(), 1)
    assert separation.check(straight, [i.nominal() for i in intr], SEP).safe
    assert not separation.check(straight, intr, SEP).safe
    d = g.tick(0.0, own, picture, 1)
    assert d.action == "keep" and "straight on" in d.reason, d.reason
    assert d.mission is None and not any(a.severity <= 2 for a in d.alerts)


@pytest.mark.fast
def test_one_trajectory_is_a_prediction_not_hypotheses() -> None:
    """A true future (the clairvoyant's) or a measured arc alone is the intruder's motion:
    nothing to drop, so the guardian never falls back to straight on for it."""
    arc_only = predict(
        IntruderState(id="A", position_m=(0, 0, 0), velocity_mps=(50, 0, 0)), 3.0, 300.0,
        mode="arc",
    )  # fmt: skip
    assert len(arc_only.trajectories) == 1 and not arc_only.hedged
    assert arc_only.nominal() is arc_only
