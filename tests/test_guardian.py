"""The guardian's decisions on a real track table, without sockets (virtual time)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import pytest

from sepassured import separation
from sepassured.airframe import Airframe
from sepassured.config import GuardianConfig
from sepassured.decision import Decision
from sepassured.flightpath import predicted_nodes, route_ahead
from sepassured.geo import Geodetic, PathFrame
from sepassured.guardian import RESTORE_HOLD_S, Guardian
from sepassured.model.events import AdsbFlag, HomePosition, TrafficReport
from sepassured.model.missions import Flavour, MavCmd, MavFrame, Mission, MissionItem, Waypoint
from sepassured.model.plan import IntruderState, Node, PlannerSettings, Separation
from sepassured.model.tracks import OwnshipState
from sepassured.splice import splice
from sepassured.traffic import TrackTable
from sepassured.units import FT_M, KT_MPS

SEP = Separation(horizontal_m=4000 * FT_M, vertical_m=500 * FT_M)
HOME = Geodetic(40.25, -111.65, 2500.0)
SPEED = 29 * KT_MPS
FRAME = PathFrame.from_origin(HOME.lat_deg, HOME.lon_deg, HOME.alt_msl_m, 0.0)  # north
LEG_M = 20_000.0
AIRFRAME = Airframe(
    cruise_airspeed_mps=SPEED,
    min_airspeed_mps=0.6 * SPEED,
    max_airspeed_mps=1.5 * SPEED,
    max_climb_mps=5.0,
    max_sink_mps=5.0,
    waypoint_radius_m=30.0,
)
PX4 = Airframe(**{**{f: getattr(AIRFRAME, f) for f in AIRFRAME.__dataclass_fields__},
                  "vertical": "capture"})  # fmt: skip


def _flown(
    here: Geodetic, mission: Mission, index: int, airframe: Airframe = AIRFRAME
) -> tuple[Node, ...]:
    """The predicted flight of ``mission`` from ``here`` (what the guardian checks)."""
    route = route_ahead(here, mission, index, HOME.alt_msl_m, airframe, "ardupilot")
    return predicted_nodes(FRAME, route, 0.0, 30_000, airframe)


def _point(y_m: float, z_m: float = 2500.0) -> tuple[float, float, float]:
    lat, lon, alt = FRAME.to_geodetic(0.0, y_m, z_m)
    return float(lat), float(lon), float(alt)


def _mission() -> Mission:
    end = _point(LEG_M)
    return Mission.of(
        [
            MissionItem(
                seq=0,
                command=MavCmd.NAV_WAYPOINT,
                lat_deg=HOME.lat_deg,
                lon_deg=HOME.lon_deg,
                alt_m=2500.0,
            ),
            MissionItem(
                seq=1, command=MavCmd.NAV_WAYPOINT, lat_deg=end[0], lon_deg=end[1], alt_m=2500.0
            ),
            MissionItem(seq=2, command=MavCmd.DO_JUMP, frame=MavFrame.MISSION, param1=2, param2=3),
        ]
    )


def _ownship(t: float, y_m: float = 0.0) -> OwnshipState:
    lat, lon, alt = _point(y_m)
    return OwnshipState(
        system_id=1,
        time_s=t,
        lat_deg=lat,
        lon_deg=lon,
        alt_msl_m=alt,
        relative_alt_m=0.0,
        velocity_ned_mps=(SPEED, 0.0, 0.0),
        heading_deg=0.0,
        home=HomePosition(lat_deg=HOME.lat_deg, lon_deg=HOME.lon_deg, alt_msl_m=HOME.alt_msl_m),
        fix_type=3,
        armed=True,
    )


def _report(icao: int, y_m: float, v_north_mps: float, z_m: float = 2500.0) -> TrafficReport:
    lat, lon, alt = _point(y_m, z_m)
    return TrafficReport(
        icao_address=icao,
        lat_deg=lat,
        lon_deg=lon,
        altitude_m=alt,
        heading_deg=0.0 if v_north_mps >= 0 else 180.0,
        ground_speed_mps=abs(v_north_mps),
        vertical_speed_mps=0.0,
        flags=AdsbFlag.VALID_COORDS
        | AdsbFlag.VALID_ALTITUDE
        | AdsbFlag.VALID_HEADING
        | AdsbFlag.VALID_VELOCITY,
    )


def _guardian(
    airframe: Airframe = AIRFRAME, flavour: Flavour = "ardupilot", **cfg: Any
) -> Guardian:
    g = Guardian(
        config=GuardianConfig(**{"horizon_m": 30_000, "min_upload_interval_s": 0, **cfg}),
        separation_minima=SEP,
        planner=PlannerSettings(nodes=40),
        airframe=airframe,
        flavour=flavour,
    )
    g.set_operator_mission(_mission())
    return g


def _uploaded(d: Decision) -> Mission:
    """The mission a decision uploads (it must have one)."""
    assert d.mission is not None, d.reason
    return d.mission


@pytest.mark.fast
def test_clear_sky_keeps_the_mission() -> None:
    g = _guardian()
    d = g.tick(0.0, _ownship(0.0), TrackTable().picture(0.0), 1)
    assert d.action == "keep" and d.mission is None and not d.threats


@pytest.mark.fast
def test_head_on_conflict_uploads_a_safe_splice_then_keeps_then_restores() -> None:
    g = _guardian()
    table = TrackTable()
    table.update(_report(0xABC001, 15_000.0, -40.0), 0.0)  # head-on, same altitude
    own = _ownship(0.0)
    d = g.tick(0.0, own, table.picture(0.0), 1)
    assert d.action == "upload" and d.uploads, d.reason
    assert d.threats and d.threats[0].intruder == "ABC001"
    mission = _uploaded(d)
    # splice: avoidance items first at the current index, operator's target after them
    assert d.current_index == 1
    assert mission.items[0] == _mission().items[0]
    k = len(mission.items) - len(_mission().items)
    assert k >= 1
    assert mission.items[1 + k].lat_deg == _mission().items[1].lat_deg
    # the DO_JUMP follows its target (wire seq 2 on ArduPilot -> 2 + k)
    jump = mission.items[-1]
    assert jump.command == MavCmd.DO_JUMP and jump.param1 == 2 + k
    # the spliced route is safe against the track at every instant
    nodes = _flown(Geodetic(own.lat_deg, own.lon_deg, own.alt_msl_m), mission, 1)
    intr = table.picture(0.0).intruders(FRAME, 0.0, own, time_s=0.0)
    assert separation.check(nodes, intr, SEP).safe
    g.confirm(d, True, 0.0)
    assert g.avoiding
    # next tick, same picture: the plan is still valid: nothing is uploaded
    table.update(_report(0xABC001, 15_000.0 - 40.0, -40.0), 1.0)
    d2 = g.tick(1.0, _ownship(1.0, SPEED), table.picture(1.0), 1)
    assert d2.action == "keep" and d2.mission is None, d2.reason
    # the traffic goes away: once the operator's route has stayed clear for the hold
    # time, the operator's mission comes back, rejoin item current
    d3 = g.tick(20.0, _ownship(20.0, 20 * SPEED), TrackTable().picture(20.0), 1)
    assert d3.action == "keep", d3.reason  # clear, but not for long enough yet
    t = 20.0 + RESTORE_HOLD_S
    d3 = g.tick(t, _ownship(t, t * SPEED), TrackTable().picture(t), 1)
    assert d3.action == "restore" and d3.mission == _mission() and d3.current_index == 1
    g.confirm(d3, True, 20.0)
    assert not g.avoiding


@pytest.mark.fast
def test_failed_upload_keeps_the_old_mission_and_retries() -> None:
    g = _guardian()
    table = TrackTable()
    table.update(_report(0xABC001, 15_000.0, -40.0), 0.0)
    d = g.tick(0.0, _ownship(0.0), table.picture(0.0), 1)
    g.confirm(d, False, 0.0)
    assert not g.avoiding and g.on_autopilot == _mission()
    d2 = g.tick(1.0, _ownship(1.0, SPEED), table.picture(1.0), 1)
    assert d2.action == "upload"


@pytest.mark.fast
def test_rate_limit_and_advisory_mode() -> None:
    g = _guardian(min_upload_interval_s=30)
    table = TrackTable()
    table.update(_report(0xABC001, 15_000.0, -40.0), 0.0)
    d = g.tick(0.0, _ownship(0.0), table.picture(0.0), 1, act=False)
    assert d.action == "upload" and d.advisory and not d.uploads
    g.confirm(d, False, 0.0)
    d2 = g.tick(1.0, _ownship(1.0, SPEED), table.picture(1.0), 1)
    assert d2.action == "keep" and "rate-limited" in d2.reason


def test_infeasible_takes_the_fallback_once() -> None:
    g = _guardian(fallback="loiter")
    table = TrackTable()
    # an intruder parked on the rejoin waypoint: no path can end there safely
    table.update(_report(0xABC002, LEG_M, 0.0), 0.0)
    d = g.tick(0.0, _ownship(0.0), table.picture(0.0), 1)
    assert d.action == "fallback" and d.fallback == "loiter"
    assert any(a.severity <= 2 for a in d.alerts)
    d2 = g.tick(1.0, _ownship(1.0, SPEED), table.picture(1.0), 1)
    assert d2.action == "keep" and "infeasible" in d2.reason  # once; never fights it


def test_infeasible_flies_the_least_bad_path() -> None:
    """Head-on, 80 s to meet: no climb within 8 degrees clears 500 ft in time. With no
    fallback configured, the guardian flies the path that loses separation least instead
    of flying straight through."""
    g = _guardian(fallback="none")
    table = TrackTable()
    v = 60.0
    table.update(_report(0xABC003, (SPEED + v) * 80.0, -v), 0.0)
    own = _ownship(0.0)
    d = g.tick(0.0, own, table.picture(0.0), 1)
    assert d.action == "upload" and "best effort" in d.reason, d.reason
    assert any(a.severity <= 2 for a in d.alerts)
    here = Geodetic(own.lat_deg, own.lon_deg, own.alt_msl_m)
    # the best effort is the least bad against the likeliest motion (the intruder flying
    # straight on), not against the hypotheses of a change of vertical rate
    intr = [i.nominal() for i in table.picture(0.0).intruders(FRAME, 0.0, own, time_s=0.0)]

    def report(mission: Mission) -> separation.SeparationReport:
        return separation.check(_flown(here, mission, 1), intr, SEP)

    straight, effort = report(_mission()), report(_uploaded(d))
    assert straight.min_ratio < 0.1  # straight through it
    assert effort.min_ratio > 0.8  # a graze near the edge of the volume
    # simplified to what a fixed-wing flies: waypoints at least 2 radii apart
    wps = [it for it in _uploaded(d).items[1:] if it.command == MavCmd.NAV_WAYPOINT]
    gaps = [FRAME.to_path(a.lat_deg, a.lon_deg, 0)[1] - FRAME.to_path(b.lat_deg, b.lon_deg, 0)[1]
            for a, b in zip(wps[1:], wps[:-1], strict=False)]  # fmt: skip
    assert len(wps) < 15 and min(abs(g) for g in gaps) >= 2 * AIRFRAME.waypoint_radius_m - 1


@pytest.mark.fast
def test_idle_without_ownship_or_mission() -> None:
    g = Guardian(config=GuardianConfig(), separation_minima=SEP, planner=PlannerSettings(),
                 airframe=AIRFRAME)  # fmt: skip
    assert g.tick(0.0, _ownship(0.0), TrackTable().picture(0.0), 0).action == "idle"
    g.set_operator_mission(_mission())
    assert g.tick(0.0, None, TrackTable().picture(0.0), 0).action == "idle"


@pytest.mark.fast
def test_splice_renumbers_px4_jumps_too() -> None:
    wp = [Waypoint(lat_deg=40.0, lon_deg=-111.0, alt_msl_m=2600.0, speed_mps=16.0)]
    spliced, first = splice(_mission(), 1, wp, SPEED, "px4")
    assert first == 1
    k = len(spliced.items) - 3
    assert spliced.items[-1].param1 == 2 + k  # PX4: wire seq == index, 2 >= 1 moves
    kinds = [it.command for it in spliced.items[1 : 1 + k]]
    assert MavCmd.DO_CHANGE_SPEED in kinds and MavCmd.NAV_WAYPOINT in kinds
    assert spliced.items[1 + k - 1].param2 == -2.0  # back to the default speed after


@pytest.mark.fast
def test_speed_items_are_airspeeds_on_both_autopilots() -> None:
    wp = [Waypoint(lat_deg=40.0, lon_deg=-111.0, alt_msl_m=2600.0, speed_mps=16.0)]
    for flavour in ("ardupilot", "px4"):
        spliced, _ = splice(_mission(), 1, wp, SPEED, flavour)
        speeds = [it for it in spliced.items if it.command == MavCmd.DO_CHANGE_SPEED]
        assert speeds and all(it.param1 == 0.0 for it in speeds), flavour
        assert [it.param2 for it in speeds] == [16.0, -2.0]


# --------------------------------------------------------------------------- issue 9:
# what the guardian proves is what the autopilot flies


def _intruders(table: TrackTable, own: OwnshipState) -> tuple[IntruderState, ...]:
    return table.picture(own.time_s).intruders(FRAME, own.time_s, own, time_s=own.time_s)


@pytest.mark.fast
def test_px4_avoidance_is_safe_as_px4_flies_it() -> None:
    """PX4 captures each waypoint's altitude at once: the uploaded avoidance, predicted the
    way PX4 flies it (knees at its climb/sink rate), is safe at every instant, and so is
    the same mission flown on a slope."""
    g = _guardian(PX4, "px4")
    table = TrackTable()
    table.update(_report(0xABC001, 15_000.0, -40.0), 0.0)
    own = _ownship(0.0)
    d = g.tick(0.0, own, table.picture(0.0), 1)
    assert d.action == "upload", d.reason
    here = Geodetic(own.lat_deg, own.lon_deg, own.alt_msl_m)
    for airframe in (PX4, AIRFRAME):
        nodes = _flown(here, _uploaded(d), 1, airframe)
        assert separation.check(nodes, _intruders(table, own), SEP).safe, airframe.vertical


@pytest.mark.fast
def test_no_avoidance_below_the_floor_above_home() -> None:
    """Flying 60 m above home, head-on with one intruder level and one 180 m above:
    passing below both would be the short way, but nothing goes lower than home +
    floor_agl (home is sea level here; without the floor the plan would descend)."""
    low = 60.0
    g = _guardian(floor_agl_m=30.0)
    table = TrackTable()
    z = HOME.alt_msl_m + low
    table.update(_report(0xABC011, 14_000.0, -40.0, z_m=z), 0.0)
    table.update(_report(0xABC012, 14_000.0, -40.0, z_m=z + 180.0), 0.0)
    own = replace(_ownship(0.0), alt_msl_m=z)
    mission = Mission.of(
        [replace(it, alt_m=z) if it.has_position else it for it in _mission().items]
    )
    g.set_operator_mission(mission)
    d = g.tick(0.0, own, table.picture(0.0), 1)
    assert d.action == "upload" and d.stats.chosen != "vertical-below", d.reason
    alts = [it.alt_m for it in _uploaded(d).items if it.has_position]
    assert min(alts) >= HOME.alt_msl_m + 30.0 - 0.01, alts


@pytest.mark.fast
def test_wind_sets_node_times_and_airspeeds() -> None:
    """In 6 m/s of head wind the plan is timed at the ground speed the cruise airspeed
    gives, and every leg is commanded as the airspeed that flies it, inside the limits."""
    g = _guardian()
    table = TrackTable()
    table.update(_report(0xABC001, 12_000.0, -40.0), 0.0)
    d = g.tick(0.0, _ownship(0.0), table.picture(0.0), 1, wind_en_mps=(0.0, -6.0))
    assert d.action == "upload" and d.plan is not None
    speeds = d.plan.leg_speeds_mps
    assert min(speeds) >= SPEED - 6.0 - 1e-6 and max(speeds) <= 1.1 * (SPEED - 6.0) + 1e-6
    air = [it.param2 for it in _uploaded(d).items if it.command == MavCmd.DO_CHANGE_SPEED]
    assert air[-1] == -2.0  # back to the default after the avoidance
    assert all(AIRFRAME.min_airspeed_mps <= a <= AIRFRAME.max_airspeed_mps for a in air[:-1])
    assert all(abs(a - SPEED) < 0.15 * SPEED for a in air[:-1])  # ~cruise, not ground speed


@pytest.mark.fast
def test_restore_waits_for_a_clear_route_and_shutdown_leaves_the_avoidance() -> None:
    g = _guardian()
    table = TrackTable()
    table.update(_report(0xABC001, 15_000.0, -40.0), 0.0)
    d = g.tick(0.0, _ownship(0.0), table.picture(0.0), 1)
    g.confirm(d, True, 0.0)
    # still head-on: the operator's route is not clear, so no restore, and on exit the
    # avoidance stays (with an alert) instead of turning back into the intruder
    table.update(_report(0xABC001, 15_000.0 - 400.0, -40.0), 10.0)
    d2 = g.tick(10.0, _ownship(10.0, 10 * SPEED), table.picture(10.0), 1)
    assert d2.action == "keep"
    stop = g.shutdown(10.0, _ownship(10.0, 10 * SPEED), table.picture(10.0), 1)
    assert stop.action == "keep" and stop.alerts and "left in place" in stop.alerts[0].text
    # the COLLISION picture: the avoidance handles it (low), still closing
    (w,) = d2.watch
    assert w.intruder == "ABC001" and w.level == "low" and not w.approach.loss
    assert w.approach.time_s > 10.0 and w.approach.horizontal_m < SEP.horizontal_m
    # traffic gone: shutdown puts the operator's mission back
    stop = g.shutdown(20.0, _ownship(20.0, 20 * SPEED), TrackTable().picture(20.0), 1)
    assert stop.action == "restore" and stop.mission == _mission()


@pytest.mark.fast
def test_watch_reports_high_then_clear_once() -> None:
    g = _guardian()
    table = TrackTable()
    table.update(_report(0xABC001, 15_000.0, -40.0), 0.0)
    d = g.tick(0.0, _ownship(0.0), table.picture(0.0), 1, act=False)
    (w,) = d.watch
    assert w.level == "high" and w.approach.loss and w.approach.ratio < 1.0
    # it flew past: behind us and opening, clear of the flight ahead
    past = TrackTable()
    past.update(_report(0xABC001, -8_000.0, -40.0), 100.0)
    d2 = g.tick(100.0, _ownship(100.0, 100 * SPEED), past.picture(100.0), 1)
    assert [(x.intruder, x.level) for x in d2.watch] == [("ABC001", "none")]
    d3 = g.tick(101.0, _ownship(101.0, 101 * SPEED), past.picture(101.0), 1)
    assert d3.watch == ()  # reported clear once


@pytest.mark.fast
def test_an_autopilot_that_holds_less_airspeed_than_told_is_timed_as_it_flies() -> None:
    """PX4's SIH plane holds 13.7 m/s when told 15: node times follow what it holds, and
    the commands ask for what gives the planned ground speed in spite of it."""
    g = _guardian()
    table = TrackTable()
    table.update(_report(0xABC001, 12_000.0, -40.0), 0.0)
    d = g.tick(0.0, _ownship(0.0), table.picture(0.0), 1, airspeed_ratio=0.9)
    assert d.action == "upload" and d.plan is not None
    speeds = d.plan.leg_speeds_mps
    assert min(speeds) >= 0.9 * SPEED - 1e-6 and max(speeds) <= 1.1 * 0.9 * SPEED + 1e-6
    air = [it.param2 for it in _uploaded(d).items if it.command == MavCmd.DO_CHANGE_SPEED]
    assert all(a == -2.0 or abs(a - SPEED) < 0.11 * SPEED for a in air)


def test_a_conflict_on_the_final_approach_is_still_planned() -> None:
    """1.8 km from the last waypoint (less than the 2 R_h a leg needs elsewhere) with a
    head-on intruder at the waypoint: with nothing after it, the guardian plans to it."""
    g = _guardian()
    table = TrackTable()
    y = LEG_M - 1800.0
    table.update(_report(0xABC002, LEG_M + 600.0, -20.0), 100.0)
    own = _ownship(100.0, y)
    d = g.tick(100.0, own, table.picture(100.0), 1)
    assert d.threats, "the straight route is in conflict"
    assert d.plan is not None, d.reason  # planned, not "no operator waypoint ahead"
    assert "no operator waypoint ahead" not in d.reason


@pytest.mark.fast
def test_conflicts_is_the_ticks_route_check_alone() -> None:
    g = _guardian()
    table = TrackTable()
    assert g.conflicts(0.0, _ownship(0.0), table.picture(0.0), 1) == frozenset()
    table.update(_report(0xABC001, 15_000.0, -40.0), 0.0)
    before = (g.on_autopilot, g.avoiding)
    assert g.conflicts(0.0, _ownship(0.0), table.picture(0.0), 1) == {"ABC001"}
    assert (g.on_autopilot, g.avoiding) == before  # nothing decided, nothing changed
    d = g.tick(0.0, _ownship(0.0), table.picture(0.0), 1)
    assert {t.intruder for t in d.threats} == {"ABC001"}
    assert g.conflicts(0.0, None, table.picture(0.0), 1) == frozenset()


@pytest.mark.fast
def test_an_aircraft_at_its_thrust_limit_is_planned_no_faster_leg() -> None:
    """Holding 0.9x of what it is told (PX4's SIH plane at full throttle), a 1.2x leg
    cannot be flown: only the slower speed factors are left to the planner."""
    from sepassured.replan import _reachable_speeds

    settings = PlannerSettings(speed_factors=(0.8, 1.2))
    assert _reachable_speeds(settings, 1.0).speed_factors == (0.8, 1.2)
    assert _reachable_speeds(settings, 0.9).speed_factors == (0.8,)
