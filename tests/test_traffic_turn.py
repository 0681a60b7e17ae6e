"""Turn rate for the planner (issue 12): each track's turn rate is estimated from its
reported headings; a turn is called only when measurable, and a straight flight is
never called turning by the noise of the 91.227 minimums (NACp 8, NACv 1: 37.8 m per
axis, 4.09 m/s per axis), whatever the configuration believes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sepassured.geo import PathFrame
from sepassured.model.plan import IntruderState
from sepassured.model.tracks import Track, TrafficConfig
from sepassured.sim.adsb import AdsbErrorModel, AdsbGenerator
from sepassured.traffic import TrackTable
from sepassured.traffic.turn import TurnEstimator

FRAME = PathFrame.from_origin(47.0, 8.0, 1000.0, 0.0)
NACV1_SIGMA = AdsbErrorModel().velocity_sigma_h_mps
DEFAULT = TrafficConfig(max_range_m=None, max_relative_alt_m=None, max_tracks=500)
CALIBRATED = TrafficConfig(
    max_range_m=None, max_relative_alt_m=None, max_tracks=500, velocity_sigma_h_mps=NACV1_SIGMA
)


def straight(n: int, speed: float, t: float) -> list[IntruderState]:
    """``n`` aircraft 3 km apart flying north at ``speed``."""
    return [
        IntruderState(
            id=f"S{i}",
            position_m=(3000.0 * i, speed * t, 1000.0),
            velocity_mps=(0.0, speed, 0.0),
            time_s=t,
        )
        for i in range(n)
    ]


@pytest.mark.parametrize("floor", [DEFAULT.velocity_sigma_h_mps, NACV1_SIGMA])
def test_straight_flights_are_never_called_turning(floor: float) -> None:
    """~65,000 reports of straight flights at 10-250 m/s with NACv-1 noise, 2 % dropouts
    and latency, through the estimator, for the default configuration (which assumes
    1.5 m/s) and one that knows the noise: no rate ever 6 standard errors from zero."""
    calls = turning = 0
    for speed in (10.0, 15.0, 30.0, 60.0, 120.0, 250.0):
        gen = AdsbGenerator(FRAME, AdsbErrorModel(), seed=int(speed))
        estimators = [TurnEstimator() for _ in range(100)]
        worst = 0.0
        for k in range(110):
            t = float(k)
            s = gen.sample(straight(100, speed, t), t)
            for i in np.flatnonzero(s.sent).tolist():
                got = estimators[i].update(t, s.v_north_mps[i], s.v_east_mps[i], floor)
                calls += 1
                turning += got.turning
                if got.sigma_dps < math.inf:
                    worst = max(worst, abs(got.rate_dps) / got.sigma_dps)
        assert worst < 6.0, speed
    assert calls > 63_000 and turning == 0


def arc(
    speed: float, rate_dps: float, t: float, start_s: float = 60.0, turn_s: float = 60.0
) -> tuple[IntruderState, float]:
    """North at ``speed``; from ``start_s`` a turn at ``rate_dps`` (positive: right) for
    ``turn_s``; then straight on. Returns the state and the true heading (deg)."""
    w = math.radians(rate_dps)
    r = speed / w
    y0 = speed * start_s
    if t < start_s:
        psi, x, y = 0.0, 0.0, speed * t
    else:
        psi = w * (min(t, start_s + turn_s) - start_s)
        x, y = r * (1 - math.cos(psi)), y0 + r * math.sin(psi)
        if t > start_s + turn_s:
            dt = t - start_s - turn_s
            x, y = x + speed * math.sin(psi) * dt, y + speed * math.cos(psi) * dt
    v = (speed * math.sin(psi), speed * math.cos(psi), 0.0)
    state = IntruderState(id="T", position_m=(x, y, 1000.0), velocity_mps=v, time_s=t)
    return state, math.degrees(psi)


def _heading(track: Track) -> float:
    return math.degrees(math.atan2(track.velocity_ned_mps[1], track.velocity_ned_mps[0]))


@pytest.mark.fast
@pytest.mark.parametrize("rate_dps", [3.0, -3.0])
@pytest.mark.parametrize("seed", range(3))
def test_a_standard_rate_turn_is_measured_and_its_heading_followed(
    rate_dps: float, seed: int
) -> None:
    """50 m/s: straight for a minute, a 180-degree standard-rate turn, straight again."""
    table = TrackTable(CALIBRATED)
    gen = AdsbGenerator(FRAME, AdsbErrorModel(), seed=seed)
    flags: dict[int, Track] = {}
    for k in range(200):
        t = float(k)
        truth, _ = arc(50.0, rate_dps, t)
        for r in gen.reports([truth], t):
            got = table.update(r, t)
            assert isinstance(got, Track)
            flags[k] = got
    turning = [k for k, tr in flags.items() if tr.turning]
    assert not [k for k in turning if k < 60]  # straight: never
    assert turning and 60 < turning[0] <= 75  # the turn: seen within 15 s
    during = [flags[k] for k in range(80, 120) if k in flags]
    assert sum(tr.turning for tr in during) >= 0.9 * len(during)
    rates = [tr.turn_rate_dps for tr in during]
    assert np.median(rates) == pytest.approx(rate_dps, abs=0.3)
    errors = []
    for k in range(80, 120):
        if k in flags and flags[k].turning:
            true_heading = arc(50.0, rate_dps, float(k))[1]
            errors.append(abs((_heading(flags[k]) - true_heading + 180.0) % 360.0 - 180.0))
    assert max(errors) < 12.0 and np.median(errors) < 5.0  # not the 30 the smoothing lags
    assert not any(flags[k].turning for k in range(140, 200) if k in flags)  # rolled out
    assert all(tr.turn_rate_sigma_dps < 1.0 for k, tr in flags.items() if k > 20)


@pytest.mark.fast
def test_straight_tracks_in_the_table_stay_straight_and_carry_their_rate() -> None:
    table = TrackTable(DEFAULT)
    gen = AdsbGenerator(FRAME, AdsbErrorModel(), seed=11)
    for k in range(150):
        t = float(k)
        for r in gen.reports(straight(20, 40.0, t), t):
            got = table.update(r, t)
            assert isinstance(got, Track) and not got.turning
    tracks = table.prune(149.5)
    assert len(tracks) == 20
    assert all(abs(tr.turn_rate_dps) < 3 * tr.turn_rate_sigma_dps for tr in tracks)
    assert all(tr.turn_rate_sigma_dps < 1.0 for tr in tracks)


@pytest.mark.fast
def test_too_slow_or_too_new_for_a_turn_rate() -> None:
    est = TurnEstimator()
    first = est.update(0.0, 40.0, 0.0, 1.5)
    assert first.sigma_dps == math.inf and not first.turning and first.heading_deg is None
    # 6 headings in the fit and 10 samples of its noise before a rate is given
    for k in range(1, 12):
        assert est.update(float(k), 40.0, 0.0, 1.5).sigma_dps == math.inf
    got = est.update(12.0, 40.0, 0.0, 1.5)
    assert got.sigma_dps < math.inf and got.rate_dps == 0.0 and got.heading_deg == 0.0  # north
    assert est.update(13.0, 3.0, 1.0, 1.5).sigma_dps == math.inf  # hovering: no course
    # too slow for its noise: 6 m/s with 1.5 m/s per axis is under five sigmas
    slow = TurnEstimator()
    assert all(slow.update(float(k), 6.0, 0.0, 1.5).sigma_dps == math.inf for k in range(30))
