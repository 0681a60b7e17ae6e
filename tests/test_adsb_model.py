"""The ADS-B error model (sepassured.sim.adsb): statistics, reproducibility, flags, speed."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import numpy.typing as npt
import pytest

from sepassured.geo import PathFrame
from sepassured.model.events import AdsbFlag, AltitudeType, EmitterType
from sepassured.model.plan import IntruderState
from sepassured.model.tracks import TrafficConfig
from sepassured.sim.adsb import (
    ALTITUDE_QUANTUM_M,
    NACP_EPU_M,
    NACV_HORIZONTAL_MPS,
    RAYLEIGH_95,
    VERTICAL_RATE_QUANTUM_MPS,
    AdsbErrorModel,
    AdsbGenerator,
    AdsbSample,
    IntruderIdentity,
    _FastFrame,
    default_identities,
    intruder_from_geodetic,
    sigma_from_95_radius,
)
from sepassured.traffic import TrackTable
from sepassured.units import FT_M

Array = npt.NDArray[np.float64]

FRAME = PathFrame.from_origin(40.2338, -111.6585, 1400.0, 30.0)
"""Somewhere over Utah, the frame's y axis 30 degrees east of north."""


def crowd(n: int, *, speed_mps: float = 40.0, spread_m: float = 20_000.0) -> list[IntruderState]:
    """``n`` intruders scattered over +-spread, flying in all directions at 2,500 m."""
    rng = np.random.default_rng(1234)
    xy = rng.uniform(-spread_m, spread_m, (n, 2))
    course = rng.uniform(0, 2 * math.pi, n)
    return [
        IntruderState(
            id=f"i{k}",
            position_m=(xy[k, 0], xy[k, 1], 2500.0 + 10.0 * k % 300),
            velocity_mps=(speed_mps * math.sin(course[k]), speed_mps * math.cos(course[k]), 1.5),
        )
        for k in range(n)
    ]


def errors_path(
    gen: AdsbGenerator, intruders: list[IntruderState], now_s: float
) -> tuple[AdsbSample, Array, Array, Array, Array, Array, Array]:
    """Reported minus true (at the report's truth time), in the path frame, via pymap3d."""
    s = gen.sample(intruders, now_s)
    x, y, _ = FRAME.to_path(s.lat_deg, s.lon_deg, s.alt_msl_m)
    vx, vy, _ = FRAME.velocity_to_path(s.lat_deg, s.lon_deg, s.v_north_mps, s.v_east_mps, 0.0)
    truth = np.array([i.position_at(t) for i, t in zip(intruders, s.truth_time_s, strict=True)])
    vel = np.array([i.velocity_mps for i in intruders])
    return (
        s,
        x - truth[:, 0],
        y - truth[:, 1],
        s.alt_msl_m - truth[:, 2],
        vx - vel[:, 0],
        vy - vel[:, 1],
        s.v_up_mps - vel[:, 2],
    )


@pytest.mark.fast
def test_tables_match_91_227_minimums() -> None:
    assert NACP_EPU_M[8] == pytest.approx(92.6)
    assert NACV_HORIZONTAL_MPS[1] == 10.0
    assert abs(RAYLEIGH_95 - 2.4477) < 1e-4
    m = AdsbErrorModel()
    assert (m.nacp, m.nacv) == (8, 1)
    assert m.position_sigma_h_m == pytest.approx(92.6 / 2.4477, rel=1e-4)  # 37.83 m
    assert m.velocity_sigma_h_mps == pytest.approx(10 / 2.4477, rel=1e-4)  # 4.09 m/s
    assert m.latency_max_s == 0.6
    assert sorted(NACP_EPU_M) == list(range(12))
    epu = [NACP_EPU_M[k] for k in range(12)]
    assert epu == sorted(epu, reverse=True)
    assert sigma_from_95_radius(1.0) * RAYLEIGH_95 == pytest.approx(1.0)


@pytest.mark.fast
@pytest.mark.parametrize(("nacp", "nacv"), [(8, 1), (9, 2), (6, 3)])
def test_95_percent_radii_over_many_samples(nacp: int, nacv: int) -> None:
    model = AdsbErrorModel(nacp=nacp, nacv=nacv, latency_max_s=0.0, dropout_probability=0.0)
    gen = AdsbGenerator(FRAME, model, seed=7)
    intruders = crowd(20_000)
    _s, ex, ey, _ez, evx, evy, _evz = errors_path(gen, intruders, 10.0)
    r95 = np.quantile(np.hypot(ex, ey), 0.95)
    v95 = np.quantile(np.hypot(evx, evy), 0.95)
    assert r95 == pytest.approx(NACP_EPU_M[nacp], rel=0.03)
    assert v95 == pytest.approx(NACV_HORIZONTAL_MPS[nacv], rel=0.03)
    # isotropic, unbiased, per-axis sigma as documented
    for e in (ex, ey):
        assert np.std(e) == pytest.approx(model.position_sigma_h_m, rel=0.03)
        assert abs(np.mean(e)) < 4 * model.position_sigma_h_m / math.sqrt(len(e))


@pytest.mark.fast
def test_altitude_is_quantised_to_25_ft_with_a_small_error() -> None:
    model = AdsbErrorModel(latency_max_s=0.0, dropout_probability=0.0)
    gen = AdsbGenerator(FRAME, model, seed=3)
    intruders = crowd(20_000)
    s, _ex, _ey, ez, _evx, _evy, evz = errors_path(gen, intruders, 0.0)
    steps = s.alt_msl_m / (25 * FT_M)
    assert np.allclose(steps, np.round(steps), atol=1e-9)
    assert abs(ALTITUDE_QUANTUM_M - 7.62) < 1e-9
    assert np.std(ez) == pytest.approx(model.position_sigma_v_m, rel=0.03)
    assert np.quantile(np.abs(ez), 0.95) < 12.0  # "small": about 2 quanta
    rate_steps = s.v_up_mps / VERTICAL_RATE_QUANTUM_MPS
    assert np.allclose(rate_steps, np.round(rate_steps), atol=1e-9)
    assert np.std(evz) < 1.0


@pytest.mark.fast
def test_vertical_rate_from_nacv_uses_the_table() -> None:
    model = AdsbErrorModel(vertical_rate_from_nacv=True, latency_max_s=0.0)
    assert model.vertical_rate_sigma == pytest.approx(50 * FT_M / 1.96, rel=1e-3)
    gen = AdsbGenerator(FRAME, model, seed=5)
    *_rest, evz = errors_path(gen, crowd(20_000), 0.0)
    assert np.quantile(np.abs(evz), 0.95) == pytest.approx(50 * FT_M, rel=0.04)


@pytest.mark.fast
def test_latency_shows_an_older_truth_within_0_6_s() -> None:
    # NACp 11 (sigma 1.2 m) so the 0..60 m lag stands out of the position noise
    model = dataclasses.replace(
        AdsbErrorModel.perfect(), perfect_reports=False, nacp=11, nacv=4, latency_max_s=0.6
    )
    gen = AdsbGenerator(FRAME, model, seed=11)
    intruders = crowd(5_000, speed_mps=100.0)
    s = gen.sample(intruders, 50.0)
    lag = 50.0 - s.truth_time_s
    assert lag.min() >= 0.0 and lag.max() <= 0.6
    assert lag.mean() == pytest.approx(0.3, abs=0.02)
    # the reported position is the truth 0..0.6 s ago: 0..60 m behind at 100 m/s
    x, y, _ = FRAME.to_path(s.lat_deg, s.lon_deg, s.alt_msl_m)
    now = np.array([i.position_at(50.0) for i in intruders])
    v = np.array([i.velocity_mps for i in intruders])
    along = ((x - now[:, 0]) * v[:, 0] + (y - now[:, 1]) * v[:, 1]) / 100.0
    assert along.max() <= 6.0 and along.min() >= -66.0
    assert np.std(-along - lag * 100.0) == pytest.approx(model.position_sigma_h_m, rel=0.05)
    assert abs(np.mean(-along - lag * 100.0)) < 0.1


def test_dropout_rate() -> None:
    model = AdsbErrorModel(dropout_probability=0.1)
    gen = AdsbGenerator(FRAME, model, seed=2)
    intruders = crowd(1_000)
    sent = 0
    for k in range(50):
        sent += len(gen.reports(intruders, float(k)))
    rate = 1.0 - sent / 50_000
    assert rate == pytest.approx(0.1, abs=0.006)  # 4.5 sigma of a binomial(50000, 0.1)
    assert gen.counters == {"reports": sent, "dropped": 50_000 - sent}
    default = AdsbGenerator(FRAME, seed=2)
    n = sum(len(default.reports(intruders, float(k))) for k in range(20))
    assert 1.0 - n / 20_000 == pytest.approx(0.02, abs=0.005)


@pytest.mark.fast
def test_seeded_reproducibility() -> None:
    intruders = crowd(5)
    runs = []
    for seed in (42, 42, 43):
        gen = AdsbGenerator(FRAME, seed=seed)
        runs.append([gen.reports(intruders, float(t)) for t in range(30)])
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]
    # a Generator passed in is used as is
    a = AdsbGenerator(FRAME, seed=np.random.default_rng(42)).reports(intruders, 0.0)
    assert a == runs[0][0]


@pytest.mark.fast
def test_flags_identity_and_fields() -> None:
    intruders = crowd(3)
    gen = AdsbGenerator(FRAME, AdsbErrorModel(dropout_probability=0.0), seed=1)
    reports = gen.reports(intruders, 0.0)
    assert [r.callsign for r in reports] == ["I0", "I1", "I2"]
    assert [r.icao_address for r in reports] == [0xF10000, 0xF10001, 0xF10002]
    for r in reports:
        flags = AdsbFlag(r.flags)
        for f in (
            AdsbFlag.VALID_COORDS,
            AdsbFlag.VALID_ALTITUDE,
            AdsbFlag.VALID_HEADING,
            AdsbFlag.VALID_VELOCITY,
            AdsbFlag.VALID_CALLSIGN,
            AdsbFlag.VALID_SQUAWK,
            AdsbFlag.VERTICAL_VELOCITY_VALID,
            AdsbFlag.SIMULATED,
        ):
            assert f in flags, f
        assert AdsbFlag.BARO_VALID not in flags
        assert r.simulated
        assert r.altitude_type == AltitudeType.GEOMETRIC
        assert r.emitter_type == EmitterType.LIGHT
        assert r.squawk == 1200 and r.tslc_s == 0.0
        assert r.heading_deg is not None and 0.0 <= r.heading_deg < 360.0
    real = AdsbGenerator(FRAME, simulated=False, seed=1).reports(intruders, 0.0)
    assert all(not r.simulated for r in real)
    ids = default_identities(["head-on", "HEADON", "", "overtaking-from-behind"])
    assert ids["head-on"].callsign == "HEADON"
    assert ids["HEADON"].callsign.startswith("SIM") and len(ids["HEADON"].callsign) == 8
    assert ids[""].callsign.startswith("SIM")
    assert ids["overtaking-from-behind"].callsign == "OVERTAKI"
    assert len({i.icao_address for i in ids.values()}) == 4
    custom = {"i0": IntruderIdentity(icao_address=0xABCDEF, callsign="N123AB", squawk=None)}
    r0 = AdsbGenerator(FRAME, identities=custom, seed=1).reports(intruders[:1], 0.0)
    assert r0 and r0[0].icao_address == 0xABCDEF and r0[0].callsign == "N123AB"
    assert not AdsbFlag(r0[0].flags) & AdsbFlag.VALID_SQUAWK
    with pytest.raises(ValueError, match="callsign"):
        IntruderIdentity(icao_address=1, callsign="bad-sign")
    with pytest.raises(ValueError, match="24 bits"):
        IntruderIdentity(icao_address=1 << 24, callsign="X")


@pytest.mark.fast
def test_perfect_reports_are_the_truth() -> None:
    intruders = crowd(200, speed_mps=70.0, spread_m=80_000.0)
    gen = AdsbGenerator(FRAME, AdsbErrorModel.perfect(), seed=9)
    for t in (0.0, 123.0):
        s, ex, ey, ez, evx, evy, evz = errors_path(gen, intruders, t)
        assert s.sent.all()
        assert np.all(s.truth_time_s == t)
        for e in (ex, ey, ez, evx, evy, evz):
            assert np.max(np.abs(e)) < 1e-6


@pytest.mark.fast
def test_fast_frame_agrees_with_geo_pathframe() -> None:
    rng = np.random.default_rng(0)
    for lat0, lon0, h0, course in [
        (40.0, -111.0, 2500.0, 30.0),
        (-33.9, 151.2, 0.0, 275.0),
        (65.0, 179.95, 100.0, 90.0),
    ]:
        frame = PathFrame.from_origin(lat0, lon0, h0, course)
        fast = _FastFrame(frame)
        x, y = rng.uniform(-150e3, 150e3, (2, 200))
        lat, lon, _ = frame.to_geodetic(x, y, np.full(200, h0 + 500.0))
        lat2, lon2 = fast.to_geodetic(x, y)
        assert np.max(np.abs(lat - np.degrees(lat2))) * 111e3 < 1e-4
        dlon = (lon - np.degrees(lon2) + 180.0) % 360.0 - 180.0
        assert np.max(np.abs(dlon)) * 111e3 < 1e-4
        vx, vy = rng.normal(0, 60, (2, 200))
        vn, ve, _ = frame.velocity_to_ned(lat, lon, vx, vy, 0.0)
        vn2, ve2 = fast.velocity_to_ned(lat2, lon2, vx, vy)
        assert np.allclose(vn, vn2, atol=1e-9) and np.allclose(ve, ve2, atol=1e-9)


@pytest.mark.fast
def test_correlated_errors_keep_their_sigma() -> None:
    model = AdsbErrorModel(correlation_time_s=30.0, latency_max_s=0.0, dropout_probability=0.0)
    gen = AdsbGenerator(FRAME, model, seed=4)
    intruders = crowd(400)
    series = []
    for t in range(0, 120, 2):
        _s, ex, *_ = errors_path(gen, intruders, float(t))
        series.append(ex)
    e = np.array(series)  # (time, intruder)
    lag1 = np.mean(e[1:] * e[:-1]) / np.mean(e * e)
    assert lag1 == pytest.approx(math.exp(-2.0 / 30.0), abs=0.02)
    assert np.std(e) == pytest.approx(model.position_sigma_h_m, rel=0.05)


@pytest.mark.fast
def test_bad_model_values_are_refused() -> None:
    with pytest.raises(ValueError, match="nacp"):
        AdsbErrorModel(nacp=12)
    with pytest.raises(ValueError, match="nacv"):
        AdsbErrorModel(nacv=5)
    with pytest.raises(ValueError, match="dropout"):
        AdsbErrorModel(dropout_probability=1.0)
    with pytest.raises(ValueError, match="latency"):
        AdsbErrorModel(latency_max_s=-1.0)
    with pytest.raises(ValueError, match="altitude_sigma"):
        AdsbErrorModel(altitude_sigma_m=math.nan)


@pytest.mark.fast
def test_reports_feed_the_track_table() -> None:
    table = TrackTable(TrafficConfig(max_range_m=None, max_relative_alt_m=None))
    gen = AdsbGenerator(FRAME, seed=8)
    intruders = crowd(10)
    for t in range(10):
        for r in gen.reports(intruders, float(t)):
            table.update(r, float(t))
    assert len(table.prune(9.0)) == 10
    assert table.counters.get("accepted", 0) >= 90


@pytest.mark.fast
def test_empty_and_from_quality() -> None:
    gen = AdsbGenerator(FRAME, seed=1)
    assert gen.reports([], 0.0) == []
    assert len(gen.sample([], 0.0).sent) == 0

    class Quality:
        nacp, nacv, rate_hz = 9, 2, 1.0

    m = AdsbErrorModel.from_quality(Quality(), dropout_probability=0.0)
    assert (m.nacp, m.nacv, m.dropout_probability) == (9, 2, 0.0)
    assert AdsbErrorModel.from_quality(None) == AdsbErrorModel()


def test_cheap_enough_for_the_closed_loop() -> None:
    """20 intruders at 1 Hz for 40 minutes (48,000 reports)."""
    gen = AdsbGenerator(FRAME, seed=1)
    intruders = crowd(20)
    start = time.process_time()  # CPU time: a loaded machine does not make it fail
    n = sum(len(gen.reports(intruders, float(t))) for t in range(2400))
    elapsed = time.process_time() - start
    assert n > 45_000
    assert elapsed < 2.0, f"{elapsed:.2f} s of CPU"  # ~0.4 s measured on an idle core


@pytest.mark.fast
def test_geodetic_truth_in_perfect_reports_out() -> None:
    truth = intruder_from_geodetic(FRAME, "ga", 40.30, -111.70, 2100.0, (30.0, -40.0, -2.0))
    gen = AdsbGenerator(FRAME, AdsbErrorModel.perfect(), seed=1)
    (r,) = gen.reports([truth], 0.0)
    assert r.lat_deg == pytest.approx(40.30, abs=1e-10)
    assert r.lon_deg == pytest.approx(-111.70, abs=1e-10)
    assert r.altitude_m == pytest.approx(2100.0)
    assert r.ground_speed_mps == pytest.approx(50.0, abs=1e-9)
    assert r.heading_deg == pytest.approx(math.degrees(math.atan2(-40.0, 30.0)) % 360.0, abs=1e-7)
    assert r.vertical_speed_mps == pytest.approx(2.0)
