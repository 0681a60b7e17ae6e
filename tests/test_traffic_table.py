"""Track table: every rejection rule, own-aircraft filter, tslc ageing, dead reckoning,
timeout, gates, bounded table, dedupe across systems, plausibility, baro altitude and
the conservative model for tracks without velocity."""

from __future__ import annotations

import dataclasses
import math

import pymap3d
import pytest

from sepassured.geo import Geodetic, PathFrame
from sepassured.mavlink.codec import MavCodec
from sepassured.model.events import AdsbFlag, AltitudeType, EmitterType, HomePosition, TrafficReport
from sepassured.model.tracks import OwnshipState, Track, TrafficConfig
from sepassured.traffic import (
    DropReason,
    TrackTable,
    icao_of,
    intruder_state,
    intruders,
    position_at,
    threat_score,
)
from sepassured.units import FT_M, KT_MPS

pytestmark = pytest.mark.fast

LAT0, LON0, ALT0 = 47.0, 8.0, 600.0
FULL = (
    AdsbFlag.VALID_COORDS
    | AdsbFlag.VALID_ALTITUDE
    | AdsbFlag.VALID_HEADING
    | AdsbFlag.VALID_VELOCITY
    | AdsbFlag.VALID_CALLSIGN
    | AdsbFlag.VALID_SQUAWK
)


def at(e: float, n: float) -> tuple[float, float]:
    lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, LAT0, LON0, ALT0)
    return float(lat), float(lon)


def report(**kw: object) -> TrafficReport:
    lat, lon = at(2000.0, 3000.0)
    base: dict[str, object] = dict(
        icao_address=0xA1B2C3,
        lat_deg=lat,
        lon_deg=lon,
        altitude_m=700.0,
        altitude_type=AltitudeType.GEOMETRIC,
        heading_deg=90.0,
        ground_speed_mps=50.0,
        vertical_speed_mps=0.0,
        callsign="N123AB",
        emitter_type=EmitterType.LIGHT,
        tslc_s=0.0,
        flags=FULL,
        squawk=1200,
        system_id=1,
        component_id=1,
    )
    base.update(kw)
    return TrafficReport(**base)  # type: ignore[arg-type]


def ownship(**kw: object) -> OwnshipState:
    base: dict[str, object] = dict(
        system_id=1,
        time_s=100.0,
        lat_deg=LAT0,
        lon_deg=LON0,
        alt_msl_m=ALT0,
        relative_alt_m=100.0,
        velocity_ned_mps=(15.0, 0.0, 0.0),
        heading_deg=0.0,
        home=HomePosition(lat_deg=LAT0, lon_deg=LON0, alt_msl_m=500.0),
        fix_type=3,
        armed=True,
    )
    base.update(kw)
    return OwnshipState(**base)  # type: ignore[arg-type]


def test_good_report_becomes_a_track() -> None:
    table = TrackTable()
    tr = table.update(report(), 100.0)
    assert isinstance(tr, Track)
    assert tr.id == "A1B2C3" and tr.callsign == "N123AB" and tr.squawk == 1200
    assert tr.velocity_known and tr.vertical_known
    assert tr.velocity_ned_mps == pytest.approx((0.0, 50.0, 0.0), abs=1e-9)
    no_squawk = TrackTable().update(report(flags=FULL & ~AdsbFlag.VALID_SQUAWK), 100.0)
    assert isinstance(no_squawk, Track) and no_squawk.squawk is None
    assert table.prune(100.0) == (tr,)
    assert table.counters == {"accepted": 1, "new_track": 1}


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"lat_deg": math.nan}, DropReason.NOT_FINITE),
        ({"altitude_m": math.inf}, DropReason.NOT_FINITE),
        ({"heading_deg": -math.inf}, DropReason.NOT_FINITE),
        ({"ground_speed_mps": math.nan}, DropReason.NOT_FINITE),
        ({"tslc_s": math.nan}, DropReason.NOT_FINITE),
        ({"icao_address": 0x1000000}, DropReason.BAD_ICAO),
        ({"icao_address": -1}, DropReason.BAD_ICAO),
        ({"icao_address": 0}, DropReason.ZERO_ICAO),
        ({"flags": FULL & ~AdsbFlag.VALID_COORDS}, DropReason.NO_COORDS),
        ({"lat_deg": None}, DropReason.NO_COORDS),
        ({"flags": FULL & ~AdsbFlag.VALID_ALTITUDE}, DropReason.NO_ALTITUDE),
        ({"altitude_m": None}, DropReason.NO_ALTITUDE),
        ({"lat_deg": 90.5}, DropReason.BAD_COORDS),
        ({"lon_deg": -180.01}, DropReason.BAD_COORDS),
        ({"lat_deg": 0.0, "lon_deg": 0.0}, DropReason.BAD_COORDS),
        ({"altitude_m": 40_000.0}, DropReason.BAD_ALTITUDE),
        ({"emitter_type": EmitterType.SERVICE_SURFACE}, DropReason.SURFACE_VEHICLE),
        ({"emitter_type": EmitterType.EMERGENCY_SURFACE}, DropReason.SURFACE_VEHICLE),
        ({"emitter_type": EmitterType.POINT_OBSTACLE}, DropReason.OBSTACLE),
        ({"tslc_s": 6.0}, DropReason.STALE),
        ({"ground_speed_mps": 601 * KT_MPS}, DropReason.TOO_FAST),
        ({"vertical_speed_mps": -60.0}, DropReason.TOO_FAST),
    ],
)
def test_each_rejection_rule(change: dict[str, object], reason: DropReason) -> None:
    table = TrackTable()
    assert table.update(report(**change), 100.0) == reason
    assert len(table) == 0
    assert table.counters == {reason.value: 1}


def test_equator_and_prime_meridian_are_fine_only_null_island_is_not() -> None:
    table = TrackTable()
    assert isinstance(table.update(report(icao_address=1, lat_deg=0.0, lon_deg=8.0), 1.0), Track)
    assert isinstance(table.update(report(icao_address=2, lat_deg=47.0, lon_deg=0.0), 1.0), Track)


def test_surface_and_obstacles_when_configured() -> None:
    table = TrackTable(TrafficConfig(accept_surface_emitters=True, accept_obstacles=True))
    assert isinstance(table.update(report(icao_address=1, emitter_type=18), 1.0), Track)
    assert isinstance(table.update(report(icao_address=2, emitter_type=19), 1.0), Track)


def test_simulated_flag_kept_by_default_refusable() -> None:
    sim = report(flags=FULL | AdsbFlag.SIMULATED)
    tr = TrackTable().update(sim, 1.0)
    assert isinstance(tr, Track) and tr.simulated
    assert TrackTable(TrafficConfig(accept_simulated=False)).update(sim, 1.0) == "simulated"


def test_own_icao_and_callsign_filter() -> None:
    cfg = TrafficConfig(
        own_icao_addresses=frozenset({0xA1B2C3}), own_callsigns=frozenset({" uas1 "})
    )
    table = TrackTable(cfg)
    assert table.update(report(), 1.0) == DropReason.OWN_AIRCRAFT
    assert table.update(report(icao_address=0x123456, callsign="UAS1"), 1.0) == "own_aircraft"
    assert table.update(report(icao_address=0x123456, callsign="uas1  "), 1.0) == "own_aircraft"
    assert isinstance(table.update(report(icao_address=0x123456, callsign="UAS2"), 1.0), Track)
    assert table.counters["own_aircraft"] == 3


def test_tslc_ages_the_report_and_timeout_drops_it() -> None:
    table = TrackTable()
    tr = table.update(report(tslc_s=3.0), 100.0)
    assert isinstance(tr, Track) and tr.time_s == 97.0
    assert len(table.prune(101.9)) == 1  # 4.9 s old
    assert table.prune(102.1) == ()  # 5.1 s old: dropped
    assert table.counters["timeout"] == 1
    # Exactly at the timeout is still fresh; beyond it a report is refused outright.
    assert isinstance(TrackTable().update(report(tslc_s=5.0), 0.0), Track)
    assert TrackTable().update(report(tslc_s=5.5), 0.0) == DropReason.STALE


def test_configurable_timeout() -> None:
    table = TrackTable(TrafficConfig(timeout_s=2.0))
    table.update(report(), 0.0)
    assert len(table.prune(1.9)) == 1 and table.prune(2.1) == ()


def test_dead_reckoning_coasts_along_the_velocity() -> None:
    table = TrackTable()
    tr = table.update(report(tslc_s=1.0, vertical_speed_mps=2.0), 100.0)
    assert isinstance(tr, Track)
    lat, lon, alt = position_at(tr, 103.0)  # 4 s after the report
    e, n, _ = pymap3d.geodetic2enu(lat, lon, ALT0, LAT0, LON0, ALT0)
    assert (e, n) == pytest.approx((2000.0 + 200.0, 3000.0), abs=0.5)
    assert alt == pytest.approx(708.0)


def test_dedupe_one_icao_through_two_systems() -> None:
    table = TrackTable()
    receiver = report(system_id=42, component_id=156)
    restream = dataclasses.replace(receiver, system_id=1, component_id=1)
    a = table.update(receiver, 10.0)
    b = table.update(restream, 10.05)
    assert isinstance(a, Track) and isinstance(b, Track)
    assert len(table) == 1 and b.sources == (42, 1) and b.reports == 2
    assert table.counters["merged_source"] == 1 and table.counters["new_track"] == 1
    # A late copy, older than what the table has, changes nothing.
    late = dataclasses.replace(restream, tslc_s=1.0)
    assert table.update(late, 10.1) == DropReason.OUT_OF_ORDER
    assert table.get(0xA1B2C3) == b


def test_a_position_jump_confirmed_by_a_second_report_starts_a_second_track() -> None:
    table = TrackTable()
    first = table.update(report(), 10.0)
    far = 2000.0 + 308.0 * 2 + 300.0 + 50.0  # beyond 600 kt x (1 s + 1 s) + 300 m
    lat, lon = at(far, 3000.0)
    # one report alone is held (a bad decode, a stale copy): no track, no alert
    assert table.update(report(lat_deg=lat, lon_deg=lon), 11.0) == DropReason.POSITION_JUMP
    assert isinstance(first, Track) and table.prune(11.0) == (first,)
    assert table.drain_alerts() == ()
    # the first track goes on (a plausible second of flight from it)
    lat, lon = at(2000.0 + 50.0, 3000.0)
    cont = table.update(report(lat_deg=lat, lon_deg=lon), 11.0)
    assert isinstance(cont, Track) and cont.branch == 0 and cont.reports == 2
    # a second report that fits the held one: the two are a second aircraft, tracked
    lat, lon = at(far + 50.0, 3000.0)
    jumped = table.update(report(lat_deg=lat, lon_deg=lon), 12.0)
    assert isinstance(jumped, Track) and jumped.reports == 2 and jumped.first_seen_s == 11.0
    assert jumped.id == "A1B2C3/1" and icao_of(jumped.id) == 0xA1B2C3
    assert table.prune(12.0) == (cont, jumped) == table.hypotheses(0xA1B2C3)
    (alert,) = table.drain_alerts()
    assert alert.kind == "icao_split" and alert.icao_address == 0xA1B2C3
    assert "A1B2C3" in alert.text and len(alert.text) <= 50 and table.drain_alerts() == ()
    # a vertical jump is one too; no second alert while the address is already split
    lat, lon = at(2000.0 + 50.0, 3000.0)
    for t in (12.0, 13.0):
        up = table.update(
            report(lat_deg=lat, lon_deg=lon, altitude_m=1000.0, ground_speed_mps=0.0), t
        )
    assert isinstance(up, Track) and up.id == "A1B2C3/2" and table.drain_alerts() == ()
    assert table.counters["new_hypothesis"] == 2 and table.counters["position_jump"] == 2
    # a hypothesis that is no longer heard times out; the one that is heard stays
    lat, lon = at(2000.0 + 4 * 50.0, 3000.0)
    later = table.update(report(lat_deg=lat, lon_deg=lon), 14.0)
    assert isinstance(later, Track) and later.branch == 0
    assert [t.id for t in table.prune(17.5)] == ["A1B2C3", "A1B2C3/2"]
    assert [t.id for t in table.prune(18.1)] == ["A1B2C3"]


def test_an_address_holds_at_most_max_hypotheses() -> None:
    own = ownship(velocity_ned_mps=(0.0, 0.0, 0.0))
    table = TrackTable(TrafficConfig(max_hypotheses=2))

    def twice(north: float) -> Track | DropReason:
        lat, lon = at(0.0, north)
        first = table.update(report(lat_deg=lat, lon_deg=lon, ground_speed_mps=0.0), 100.0, own)
        second = table.update(report(lat_deg=lat, lon_deg=lon, ground_speed_mps=0.0), 100.5, own)
        return second if isinstance(first, DropReason) else first

    assert isinstance(twice(3000.0), Track) and isinstance(twice(6000.0), Track)
    assert len(table.hypotheses(0xA1B2C3)) == 2
    # a third place, farther than both: refused; nearer than the farther one: replaces it
    assert twice(9000.0) == "position_jump"
    near = twice(1000.0)
    assert isinstance(near, Track) and len(table.hypotheses(0xA1B2C3)) == 2
    assert table.prune(100.5, own)[0] == near
    assert table.counters["evicted"] == 1


def test_configurable_max_speed() -> None:
    table = TrackTable(TrafficConfig(max_speed_mps=100.0))
    assert table.update(report(ground_speed_mps=101.0), 1.0) == DropReason.TOO_FAST
    assert isinstance(table.update(report(ground_speed_mps=99.0), 1.0), Track)


def test_pressure_altitude_gets_the_offset() -> None:
    offset = -600 * FT_M  # a cold day: more than 500 ft between baro and GNSS
    table = TrackTable(TrafficConfig(baro_to_geometric_offset_m=offset))
    tr = table.update(report(altitude_type=AltitudeType.PRESSURE_QNH, altitude_m=1000.0), 1.0)
    assert isinstance(tr, Track) and tr.alt_msl_m == pytest.approx(1000.0 + offset)
    geo = table.update(report(icao_address=7, altitude_m=1000.0), 1.0)
    assert isinstance(geo, Track) and geo.alt_msl_m == 1000.0


def test_range_and_relative_altitude_gates() -> None:
    cfg = TrafficConfig(max_range_m=10_000.0, max_relative_alt_m=500.0)
    table = TrackTable(cfg)
    own = ownship()
    lat, lon = at(0.0, 10_500.0)
    assert table.update(report(lat_deg=lat, lon_deg=lon), 100.0, own) == "out_of_range"
    assert table.update(report(altitude_m=ALT0 + 600.0), 100.0, own) == "relative_altitude"
    assert isinstance(table.update(report(altitude_m=ALT0 + 400.0), 100.0, own), Track)
    # Without an ownship state nothing can be gated.
    assert isinstance(table.update(report(icao_address=5, lat_deg=lat, lon_deg=lon), 100.0), Track)
    # At a snapshot the far track is removed (it was admitted before ownship was known).
    assert [t.icao_address for t in table.prune(100.0, own)] == [0xA1B2C3]
    assert table.counters["out_of_range"] == 2


def test_bounded_table_keeps_the_most_threatening() -> None:
    table = TrackTable(TrafficConfig(max_tracks=3))
    own = ownship(velocity_ned_mps=(0.0, 0.0, 0.0))
    for i, north in enumerate((9000.0, 8000.0, 7000.0)):
        lat, lon = at(0.0, north)
        assert isinstance(
            table.update(
                report(icao_address=i + 1, lat_deg=lat, lon_deg=lon, ground_speed_mps=0.0),
                100.0,
                own,
            ),
            Track,
        )
    far_lat, far_lon = at(0.0, 20_000.0)
    far = report(icao_address=99, lat_deg=far_lat, lon_deg=far_lon, ground_speed_mps=0.0)
    assert table.update(far, 100.0, own) == DropReason.TABLE_FULL
    # A closer newcomer pushes out the least threatening (the 9 km one).
    near_lat, near_lon = at(0.0, 2000.0)
    near = report(icao_address=100, lat_deg=near_lat, lon_deg=near_lon, ground_speed_mps=0.0)
    assert isinstance(table.update(near, 100.0, own), Track)
    assert sorted(t.icao_address for t in table.prune(100.0)) == [2, 3, 100]
    assert [t.icao_address for t in table.prune(100.0, own)] == [100, 3, 2]
    assert table.counters["evicted"] == 1 and table.counters["table_full"] == 1


def test_threat_score_prefers_the_converging_track() -> None:
    cfg = TrafficConfig()
    own = ownship(velocity_ned_mps=(0.0, 0.0, 0.0))
    table = TrackTable(cfg)
    lat, lon = at(-8000.0, 0.0)
    toward = table.update(report(icao_address=1, lat_deg=lat, lon_deg=lon, heading_deg=90.0), 100.0)
    away = table.update(report(icao_address=2, lat_deg=lat, lon_deg=lon, heading_deg=270.0), 100.0)
    assert isinstance(toward, Track) and isinstance(away, Track)
    assert threat_score(toward, own, 100.0, cfg) < threat_score(away, own, 100.0, cfg)


def test_no_velocity_means_conservative_model_not_zero() -> None:
    table = TrackTable()
    frame = PathFrame.from_origin(LAT0, LON0, ALT0, 0.0)
    no_vel = report(flags=FULL & ~AdsbFlag.VALID_VELOCITY, tslc_s=2.0)
    tr = table.update(no_vel, 100.0)
    assert isinstance(tr, Track) and not tr.velocity_known and not tr.vertical_known
    cfg = table.config
    st = intruder_state(tr, frame, cfg, 100.0, time_s=0.0)
    assert st.velocity_mps == (0.0, 0.0, 0.0)
    assert st.vel_sigma_h_mps == cfg.unknown_speed_mps
    assert st.vel_sigma_v_mps == cfg.unknown_vertical_speed_mps
    assert st.pos_sigma_h_m == pytest.approx(cfg.position_sigma_h_m + 2.0 * cfg.unknown_speed_mps)
    # No heading flag: also unusable; an out-of-range heading with flags set is degraded.
    tr2 = table.update(report(icao_address=2, flags=FULL & ~AdsbFlag.VALID_HEADING), 100.0)
    assert isinstance(tr2, Track) and not tr2.velocity_known and tr2.vertical_known
    tr3 = table.update(report(icao_address=3, heading_deg=400.0), 100.0)
    assert isinstance(tr3, Track) and not tr3.velocity_known
    assert table.counters["velocity_unusable"] == 1


def test_intruder_state_in_the_path_frame() -> None:
    table = TrackTable()
    start = Geodetic(LAT0, LON0, ALT0)
    end_lat, end_lon = at(0.0, 20_000.0)
    frame = PathFrame.from_waypoints(start, Geodetic(end_lat, end_lon, ALT0))
    tr = table.update(report(tslc_s=1.0, altitude_type=AltitudeType.PRESSURE_QNH), 100.0)
    assert isinstance(tr, Track)
    st = intruder_state(tr, frame, table.config, 101.0, time_s=5.0)
    assert st.id == "A1B2C3" and st.time_s == 5.0
    # Report at (2000 E, 3000 N) at t=99 flying east at 50 m/s: at t=101 it is 100 m east.
    assert st.position_m == pytest.approx((2100.0, 3000.0, 700.0), abs=1.0)
    # (true east at the intruder is turned 0.02° from east at the origin: meridian convergence)
    assert st.velocity_mps == pytest.approx((50.0, 0.0, 0.0), abs=0.05)
    cfg = table.config
    assert st.pos_sigma_v_m == pytest.approx(
        cfg.position_sigma_v_m + cfg.baro_sigma_m + 2.0 * cfg.velocity_sigma_v_mps
    )
    assert st.pos_sigma_h_m == pytest.approx(
        cfg.position_sigma_h_m + 2.0 * cfg.velocity_sigma_h_mps
    )
    assert intruders(table.prune(101.0), frame, cfg, 101.0, time_s=5.0) == (st,)


def test_reports_through_the_codec_land_in_the_table() -> None:
    """Real pymavlink bytes: encode with one codec, decode with another, admit."""
    sender, receiver = MavCodec(system_id=200, component_id=156), MavCodec()
    table = TrackTable()
    wire = sender.encode(report(tslc_s=1.0))
    (decoded,) = receiver.feed(wire)
    assert isinstance(decoded, TrafficReport) and decoded.system_id == 200
    tr = table.update(decoded, 50.0)
    assert isinstance(tr, Track) and tr.time_s == 49.0 and tr.sources == (200,)


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="own_icao"):
        TrafficConfig(own_icao_addresses=frozenset({0x1000000}))
    with pytest.raises(ValueError, match="timeout_s"):
        TrafficConfig(timeout_s=0.0)
    with pytest.raises(ValueError, match="max_tracks"):
        TrafficConfig(max_tracks=0)


def test_report_from_state_round_trips_through_the_wire_into_a_track() -> None:
    from sepassured.traffic import report_from_state

    lat, lon = at(1000.0, -2000.0)
    r = report_from_state(
        icao_address=0xBEEF01,
        lat_deg=lat,
        lon_deg=lon,
        alt_msl_m=800.0,
        velocity_ned_mps=(-30.0, 40.0, 2.0),
        callsign="SIM1",
        emitter_type=EmitterType.UAV,
        squawk=0o7000,
        tslc_s=1.0,
        simulated=True,
    )
    assert r.heading_deg == pytest.approx(126.8698976) and r.ground_speed_mps == pytest.approx(50.0)
    assert r.vertical_speed_mps == -2.0 and r.simulated
    (decoded,) = MavCodec().feed(MavCodec(system_id=250).encode(r))
    tr = TrackTable().update(decoded, 10.0)  # type: ignore[arg-type]
    assert isinstance(tr, Track) and tr.simulated and tr.squawk == 0o7000 and tr.callsign == "SIM1"
    assert tr.velocity_ned_mps == pytest.approx((-30.0, 40.0, 2.0), abs=0.01)
    assert tr.time_s == 9.0 and tr.emitter_type == EmitterType.UAV
    blind = report_from_state(
        icao_address=1, lat_deg=lat, lon_deg=lon, alt_msl_m=800.0, velocity_ned_mps=None
    )
    tr2 = TrackTable().update(blind, 10.0)
    assert isinstance(tr2, Track) and not tr2.velocity_known and not tr2.vertical_known


def test_a_forged_far_report_does_not_delete_the_track() -> None:
    """A report out of the range gate is dropped, but the track of its address stays:
    one forged report must not make a real intruder disappear."""
    table = TrackTable(TrafficConfig(max_range_m=10_000.0))
    own = ownship()
    tr = table.update(report(), 100.0, own)
    far_lat, far_lon = at(0.0, 15_000.0)
    assert table.update(report(lat_deg=far_lat, lon_deg=far_lon), 100.5, own) == "out_of_range"
    assert table.prune(100.5, own) == (tr,)


def test_the_guardian_reads_the_pruned_tracks_and_changes_nothing() -> None:
    """The guardian gets an immutable tuple: its tick leaves the table exactly as it was
    (no deepcopy needed), and the pure functions give the same answer twice."""
    from sepassured.airframe import AirframeConfig, airframe_for
    from sepassured.config import GuardianConfig
    from sepassured.guardian import Guardian
    from sepassured.model.plan import PlannerSettings, Separation
    from sepassured.sim.flood import leg_along

    cfg = TrafficConfig()
    table = TrackTable(cfg)
    own = ownship()
    for i, (e, n) in enumerate(((0.0, 6000.0), (1500.0, 4000.0), (-3000.0, 9000.0))):
        lat, lon = at(e, n)
        table.update(report(icao_address=i + 1, lat_deg=lat, lon_deg=lon, heading_deg=180.0), 99.5)
    picture = table.picture(100.0, own)
    live = picture.tracks
    before = (table.tracks, table.counters)
    frame = PathFrame.from_origin(LAT0, LON0, ALT0, 0.0)
    g = Guardian(
        config=GuardianConfig(horizon_m=30_000, min_upload_interval_s=0),
        separation_minima=Separation(horizontal_m=1219.2, vertical_m=152.4),
        planner=PlannerSettings(nodes=40),
        airframe=airframe_for("ardupilot", AirframeConfig()),
    )
    g.set_operator_mission(leg_along(frame, 20_000.0, ALT0))
    decision = g.tick(100.0, own, picture, 1)
    assert decision.action == "upload" and decision.threats
    assert (table.tracks, table.counters) == before
    first = intruders(live, frame, cfg, 100.0, own, time_s=100.0)
    assert picture.intruders(frame, 100.0, own, time_s=100.0) == first
    assert [i.id for i in first] == [t.id for t in live] and len(first) == 3
