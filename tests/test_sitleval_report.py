"""The SITL evaluation's pure parts: scoring, deviation, mission comparison, speed and
altitude checks, the report and its recording's JSON, on synthetic flights whose answers
are known in closed form (no SITL needed)."""

from __future__ import annotations

import dataclasses
import datetime
import json
import math
from pathlib import Path

import numpy as np
import pytest

from sepassured.airframe import AirframeConfig, airframe_for
from sepassured.errors import InputError
from sepassured.flightpath import predicted_nodes, route_ahead
from sepassured.geo import Geodetic
from sepassured.model.events import (
    Collision,
    GlobalPosition,
    HomePosition,
    MissionCurrent,
    StatusText,
    VfrHud,
)
from sepassured.model.missions import MavCmd, MavFrame, Mission, MissionItem
from sepassured.model.plan import Node
from sepassured.scenario import load_scenario
from sepassured.sitleval import recording
from sepassured.sitleval.autopilots import ARDUPLANE_HOME
from sepassured.sitleval.operator import LEG_INDEX, operator_mission, same_items
from sepassured.sitleval.recording import PlacementRecord, Recording
from sepassured.sitleval.report import build, build_report, upload_kinds
from sepassured.sitleval.table import table, timeline
from sepassured.sitleval.tap import TapCommand, TapSetCurrent, TapUpload
from sepassured.sitleval.track import clear_ahead

pytestmark = pytest.mark.fast

SITL = Path(__file__).resolve().parent.parent / "sitl"
HEAD_ON = SITL / "scenarios" / "sitl_head_on.yaml"
PARAMS = {
    "AIRSPEED_CRUISE": 22.0,
    "AIRSPEED_MIN": 10.0,
    "AIRSPEED_MAX": 30.0,
    "TECS_CLMB_MAX": 5.0,
    "TECS_SINK_MAX": 5.0,
    "WP_RADIUS": 50.0,
}
T0 = 1000.0
"""Monotonic time of the injection in the synthetic runs."""
SPEED = 22.0
"""The synthetic ownship's ground speed along the leg (the head-on scenario's)."""


def _setup() -> tuple[Mission, PlacementRecord, HomePosition]:
    mission, leg = operator_mission(ARDUPLANE_HOME)
    lat, lon, _ = leg.frame.to_geodetic(0.0, 1000.0, 0.0)
    placement = PlacementRecord(
        lat_deg=float(lat),
        lon_deg=float(lon),
        alt_msl_m=leg.alt_msl_m,
        course_deg=leg.frame.course_deg,
        z_offset_m=leg.alt_msl_m - 100.0,
    )
    home = HomePosition(
        lat_deg=ARDUPLANE_HOME.lat_deg,
        lon_deg=ARDUPLANE_HOME.lon_deg,
        alt_msl_m=ARDUPLANE_HOME.alt_msl_m,
    )
    return mission, placement, home


def _positions(
    placement: PlacementRecord, t: np.ndarray, xyz: np.ndarray, vel: np.ndarray | None = None
) -> tuple[tuple[float, GlobalPosition], ...]:
    frame = placement.frame
    lat, lon, alt = frame.to_geodetic(xyz[:, 0], xyz[:, 1], xyz[:, 2])
    if vel is None:
        vel = np.gradient(xyz, t, axis=0)
    out = []
    for i, ts in enumerate(t):
        vx, vy, vz = vel[i]
        e, n = frame.to_enu(vx, vy)
        out.append(
            (
                float(ts),
                GlobalPosition(
                    system_id=1,
                    time_boot_ms=int(ts * 1000),
                    lat_deg=float(lat[i]),
                    lon_deg=float(lon[i]),
                    alt_msl_m=float(alt[i]),
                    relative_alt_m=float(alt[i]) - ARDUPLANE_HOME.alt_msl_m,
                    velocity_ned_mps=(float(n), float(e), -float(vz)),
                    heading_deg=0.0,
                ),
            )
        )
    return tuple(out)


def _straight(placement: PlacementRecord, dz: float, end_s: float = 240.0) -> Recording:
    mission, _, home = _setup()
    t = T0 + np.arange(0.0, end_s, 0.5)
    xyz = np.column_stack([np.zeros_like(t), SPEED * (t - T0), np.full_like(t, 704.0 + dz)])
    return Recording(
        flavour="ardupilot",
        sitl="test",
        scenario_path=str(HEAD_ON),
        t_inject_s=T0,
        placement=placement,
        home=home,
        params=PARAMS,
        operator=mission.to_wire("ardupilot"),
        positions=_positions(placement, t, xyz),
        phases={"inject": T0, "stop": T0 + end_s},
    )


# --------------------------------------------------------------------------- scoring


def test_straight_flight_into_the_head_on_intruder_loses_separation_for_the_closed_form_time() -> (
    None
):
    _, placement, _ = _setup()
    doc = build_report(_straight(placement, 0.0), load_scenario(HEAD_ON))
    # Both at the same altitude, closing at 22 + 30 m/s: inside 610 m for 2 * 610 / 52 s.
    assert doc["los_seconds"] == pytest.approx(2 * 610 / 52, abs=0.05)
    assert doc["min_separation_ratio"] == pytest.approx(0.0, abs=1e-3)
    assert doc["worst_time"] == pytest.approx(6000 / 52, abs=0.5)
    assert doc["checks"]["no_loss_of_separation"] is False
    assert doc["path_length"] == pytest.approx(SPEED * 239.5, rel=1e-3)


def test_a_scripted_turn_is_scored_as_the_intruder_flew_it() -> None:
    """sitl_turning.yaml's intruder passes 3 km abeam straight on, but turns into the leg:
    a 13.7 m/s aircraft flying straight along it is scored against the turn (the test's
    own integration of it, 10 ms steps), not against the straight line."""
    _, placement, _ = _setup()
    scenario = load_scenario(SITL / "scenarios" / "sitl_turning.yaml")
    speed, z = 13.7, 704.0
    flown = dataclasses.replace(
        _straight(placement, 0.0),
        positions=_positions(placement, *_line(speed, z)),
    )
    doc = build_report(flown, scenario)
    dt, t, p, v = 0.01, 0.0, np.array([-3000.0, 4090.0, 100.0]), np.array([0.0, -40.0, 0.0])
    worst = math.inf
    while t < 239.0:
        if 40.0 <= t < 70.0:
            a = math.radians(-3.0) * dt
            v = np.array([math.cos(a) * v[0] + math.sin(a) * v[1],
                          -math.sin(a) * v[0] + math.cos(a) * v[1], 0.0])  # fmt: skip
        p = p + v * dt
        t += dt
        own = np.array([0.0, speed * t, 100.0])
        h, vert = math.hypot(*(p - own)[:2]), abs(p[2] - own[2])
        worst = min(worst, max(h / 610.0, vert / 76.0))
    assert worst < 0.2  # the turn brings it across the leg
    assert doc["los_seconds"] > 10.0
    assert doc["min_separation_ratio"] == pytest.approx(worst, abs=0.01)


def _line(speed: float, z: float, end_s: float = 240.0) -> tuple[np.ndarray, np.ndarray]:
    t = T0 + np.arange(0.0, end_s, 0.5)
    return t, np.column_stack([np.zeros_like(t), speed * (t - T0), np.full_like(t, z)])


def test_flying_100_m_above_keeps_separation_with_ratio_100_over_76() -> None:
    _, placement, _ = _setup()
    doc = build_report(_straight(placement, 100.0), load_scenario(HEAD_ON))
    assert doc["los_seconds"] == 0.0
    assert doc["min_separation_ratio"] == pytest.approx(100.0 / 76.0, abs=1e-3)
    assert doc["checks"]["no_loss_of_separation"] and doc["checks"]["min_ratio_at_least_1_1"]
    assert doc["max_elevation_change"] == pytest.approx(0.0, abs=1e-6)
    assert doc["max_climb_angle_deg"] == pytest.approx(0.0, abs=1e-6)


def test_the_track_is_timed_through_harness_bursts_and_sitl_pauses() -> None:
    """A busy machine: every 20 s the harness stalls 3 s and then takes the queued
    positions in one burst (late arrivals, right boot times), one of them over the start
    of the loss of separation; and at boot time 95 s the SITL itself stalls 5 s (its
    boot clock stops: the plane hangs in the air while the traffic flies on). The
    head-on intruder then meets the plane 5 s x 22 / 52 later than without the pause,
    and the loss of separation still lasts 2 x 610 / 52 s."""
    _, placement, _ = _setup()
    rec = _straight(placement, 0.0)
    pause_at, pause_s = 95.0, 5.0
    out = []
    for t, p in rec.positions:
        wall = t if t - T0 < pause_at else t + pause_s  # later on the wall after the pause
        arrival = wall + 0.003
        since = (wall - T0 - 3.0) % 20.0
        if since < 3.0:
            arrival = wall - since + 3.0  # queued until the stall ends
        out.append((arrival, p))
    doc = build_report(dataclasses.replace(rec, positions=tuple(out)), load_scenario(HEAD_ON))
    start = (6000 - 610 + pause_s * SPEED) / 52  # 105.8 s: inside the burst of 103-106 s
    assert doc["losses"][0]["from"] == pytest.approx(start, abs=0.05)
    assert doc["los_seconds"] == pytest.approx(2 * 610 / 52, abs=0.05)
    assert doc["worst_time"] == pytest.approx((6000 + pause_s * SPEED) / 52, abs=0.1)


def test_scoring_starts_at_the_injection() -> None:
    _, placement, _ = _setup()
    rec = _straight(placement, 100.0)
    early = rec.positions[0][1]
    # a sample long before the injection, far below: not scored
    rec = dataclasses.replace(
        rec,
        positions=((T0 - 50.0, dataclasses.replace(early, alt_msl_m=0.0)), *rec.positions),
    )
    doc = build_report(rec, load_scenario(HEAD_ON))
    assert doc["min_separation_ratio"] == pytest.approx(100.0 / 76.0, abs=1e-3)


def test_no_injection_is_reported_not_a_traceback() -> None:
    _, placement, _ = _setup()
    rec = dataclasses.replace(_straight(placement, 0.0), t_inject_s=None, placement=None)
    doc = build_report(rec, load_scenario(HEAD_ON))
    assert "before the scenario was injected" in doc["error"]
    assert doc["los_seconds"] is None and doc["checks"]["no_loss_of_separation"] is False


def test_clear_ahead_until_the_head_on_intruder_is_past_and_gone() -> None:
    """The harness ends a run once every intruder stays clear ahead: the head-on one
    closes at 52 m/s from 6 km; once past, it is clear when 1.5 x 610 m away."""
    _, placement, _ = _setup()
    rec = _straight(placement, 0.0)
    scenario = load_scenario(HEAD_ON)

    def clear(t: float, r: Recording = rec) -> bool:
        i = round((t - T0) / 0.5)
        ts, pos = r.positions[i]
        return clear_ahead(scenario, placement, T0, ts, pos, 240.0, 1.5, 3.0)

    assert not clear(T0)  # it will meet the ownship at 115 s
    assert not clear(T0 + 120.0)  # just past: still within 1.5 x 610 m
    assert clear(T0 + 115.4 + 1.5 * 610 / 52 + 1.0)  # beyond 915 m and opening
    # 300 m above it the whole time (3.9 x 76 m): never close, done with from the start
    assert clear(T0, _straight(placement, 300.0))
    # 150 m above (2 x 76 m): not close, but not past either: done with once past
    assert not clear(T0, _straight(placement, 150.0))
    assert clear(T0 + 120.0, _straight(placement, 150.0))


def test_an_intruder_whose_turn_is_still_to_come_is_not_done_with() -> None:
    """sitl_turning.yaml: straight on, the intruder 3 km abeam is never near (done with
    at once); its scripted turn brings it across the leg at 126 s, so the run goes on."""
    _, placement, _ = _setup()
    scenario = load_scenario(SITL / "scenarios" / "sitl_turning.yaml")
    rec = dataclasses.replace(
        _straight(placement, 0.0), positions=_positions(placement, *_line(13.7, 704.0))
    )

    def clear(t: float) -> bool:
        ts, pos = rec.positions[round((t - T0) / 0.5)]
        return clear_ahead(scenario, placement, T0, ts, pos, 240.0, 1.5, 3.0)

    straight = dataclasses.replace(scenario, manoeuvres=())
    ts, pos = rec.positions[20]
    assert clear_ahead(straight, placement, T0, ts, pos, 240.0, 1.5, 3.0)
    assert not clear(T0 + 10.0) and not clear(T0 + 100.0)
    assert clear(T0 + 200.0)  # long past, heading east away from the leg


# --------------------------------------------------------------------------- uploads


def _avoidance(mission: Mission, lift_m: float) -> Mission:
    """The operator's mission with two waypoints lifted into the leg (a vertical-above)."""
    leg_start, leg_end = mission.items[LEG_INDEX - 1], mission.items[LEG_INDEX]
    inserted = []
    for f in (0.3, 0.5):
        inserted.append(
            MissionItem(
                seq=0,
                command=MavCmd.NAV_WAYPOINT,
                frame=MavFrame.GLOBAL_INT,
                lat_deg=leg_start.lat_deg + f * (leg_end.lat_deg - leg_start.lat_deg),
                lon_deg=leg_start.lon_deg,
                alt_m=ARDUPLANE_HOME.alt_msl_m + 120.0 + lift_m,
            )
        )
    items = [*mission.items[:LEG_INDEX], *inserted, *mission.items[LEG_INDEX:]]
    return Mission.of(items, home=mission.home)


def _upload(mission: Mission, t: float, *, current: int, result: int = 0) -> TapUpload:
    wire = mission.to_wire("ardupilot", current_index=current)
    return TapUpload(
        link="mavsdk", started_s=t - 0.2, t_s=t, items=wire, count=len(wire), result=result
    )


def _log_line(t_mono: float, action: str, offset: float) -> dict[str, object]:
    when = datetime.datetime.fromtimestamp(t_mono + offset, tz=datetime.UTC)
    ts = when.strftime("%Y-%m-%dT%H:%M:%S.") + f"{when.microsecond // 1000:03d}Z"
    return {"ts": ts, "level": "info", "event": "upload", "action": action, "result": "ok"}


def test_uploads_are_told_apart_by_the_daemon_log_and_else_by_their_items() -> None:
    mission, placement, _ = _setup()
    avoid = _avoidance(mission, 150.0)
    ups = (
        _upload(avoid, T0 + 5, current=LEG_INDEX),
        _upload(mission, T0 + 120, current=LEG_INDEX),
        _upload(avoid, T0 + 150, current=LEG_INDEX),
    )
    rec = dataclasses.replace(_straight(placement, 100.0), uploads=ups, unix_offset_s=1.7e9)
    operator = mission.items
    # by items: avoid, restore, avoid
    assert upload_kinds(list(ups), operator, rec) == ["avoid", "restore", "avoid"]
    # the daemon's log outranks the items (a restore it logged as such)
    logged = (_log_line(T0 + 5.3, "upload", 1.7e9), _log_line(T0 + 150.2, "restore", 1.7e9))
    rec2 = dataclasses.replace(rec, daemon_log=logged)
    assert upload_kinds(list(ups), operator, rec2) == ["avoid", "restore", "restore"]
    doc = build_report(rec, load_scenario(HEAD_ON))
    assert doc["uploads"] == 3 and doc["restores"] == 1 and doc["flaps"] == 1
    assert doc["checks"]["no_flapping"] is False
    assert [u["kind"] for u in doc["upload_log"]] == ["avoid", "restore", "avoid"]


def test_refused_uploads_are_logged_but_not_counted() -> None:
    mission, placement, _ = _setup()
    ups = (_upload(_avoidance(mission, 150.0), T0 + 5, current=LEG_INDEX, result=1),)
    doc = build_report(
        dataclasses.replace(_straight(placement, 0.0), uploads=ups), load_scenario(HEAD_ON)
    )
    assert doc["uploads"] == 0
    assert doc["upload_log"][0]["result"] == 1 and doc["upload_log"][0]["kind"] is None


def test_waypoint_altitudes_against_home_and_the_floor() -> None:
    mission, placement, _ = _setup()
    high = _upload(_avoidance(mission, 150.0), T0 + 5, current=LEG_INDEX)
    low = _upload(_avoidance(mission, -100.0), T0 + 60, current=LEG_INDEX)  # 20 m above home
    rec = dataclasses.replace(_straight(placement, 0.0), uploads=(high, low), floor_agl_m=30.0)
    doc = build_report(rec, load_scenario(HEAD_ON))["waypoint_altitude"]
    assert doc["highest_agl_m"] == pytest.approx(270.0, abs=0.01)
    assert doc["lowest_agl_m"] == pytest.approx(20.0, abs=0.01)
    assert doc["above_floor"] is False
    assert [round(u["lowest_agl_m"]) for u in doc["per_upload"]] == [120, 20]


def test_speed_items_and_commands_against_the_airframe_limits() -> None:
    mission, placement, _ = _setup()
    fast = Mission.of(
        [
            *mission.items[:LEG_INDEX],
            MissionItem(
                seq=0,
                command=MavCmd.DO_CHANGE_SPEED,
                frame=MavFrame.MISSION,
                param1=0.0,
                param2=35.0,
                param3=-1.0,
            ),
            MissionItem(
                seq=0,
                command=MavCmd.DO_CHANGE_SPEED,
                frame=MavFrame.MISSION,
                param1=0.0,
                param2=24.0,
                param3=-1.0,
            ),
            *mission.items[LEG_INDEX:],
        ],
        home=mission.home,
    )
    reset = TapCommand(
        link="telemetry",
        t_s=T0 + 130,
        command=int(MavCmd.DO_CHANGE_SPEED),
        params=(0.0, -2.0, -1.0, 0.0, 0.0, 0.0, 0.0),
        via="COMMAND_LONG",
        result=0,
    )
    rec = dataclasses.replace(
        _straight(placement, 0.0),
        uploads=(_upload(fast, T0 + 5, current=LEG_INDEX),),
        commands=(reset,),
    )
    items = build_report(rec, load_scenario(HEAD_ON))["speed_items"]
    assert [(s["speed_mps"], s["within_limits"]) for s in items] == [
        (35.0, False),  # above AIRSPEED_MAX 30
        (24.0, True),
        (-2.0, True),
    ]
    assert items[2]["meaning"] == "return to default" and items[2]["result"] == 0


# --------------------------------------------------------------------------- restore


def test_mission_restored_item_for_item_and_at_default_speed() -> None:
    mission, placement, _ = _setup()
    restore = _upload(mission, T0 + 120, current=LEG_INDEX)
    vfr = tuple(
        (
            T0 + s,
            VfrHud(
                system_id=1, airspeed_mps=22.4 if s < 5 or s > 120 else 25.0, groundspeed_mps=22.0
            ),
        )
        for s in range(-30, 220, 2)
    )
    rec = dataclasses.replace(
        _straight(placement, 0.0),
        uploads=(_upload(_avoidance(mission, 150.0), T0 + 5, current=LEG_INDEX), restore),
        final_mission=mission.to_wire("ardupilot", current_index=LEG_INDEX),
        vfr_hud=vfr,
    )
    doc = build_report(rec, load_scenario(HEAD_ON))["mission_restored"]
    assert doc["item_for_item"] is True and doc["differences"] == []
    assert doc["by"] == "restore upload"
    assert doc["airspeed_after_restore_mps"] == pytest.approx(22.4)
    assert doc["airspeed_before_mps"] == pytest.approx(22.4)
    assert doc["at_default_speed"] is True
    # still at the avoidance's 25 m/s after the restore: not at the default speed
    fast = tuple(
        (t, dataclasses.replace(v, airspeed_mps=25.0)) if t > T0 + 5 else (t, v) for t, v in vfr
    )
    doc = build_report(dataclasses.replace(rec, vfr_hud=fast), load_scenario(HEAD_ON))
    assert doc["mission_restored"]["at_default_speed"] is False


def test_a_mission_left_changed_is_not_restored() -> None:
    mission, placement, _ = _setup()
    changed = list(mission.to_wire("ardupilot"))
    changed[3] = dataclasses.replace(changed[3], alt_m=changed[3].alt_m + 1.0)
    rec = dataclasses.replace(_straight(placement, 0.0), final_mission=tuple(changed))
    doc = build_report(rec, load_scenario(HEAD_ON))["mission_restored"]
    assert doc["item_for_item"] is False
    assert doc["differences"] == ["item 2: altitude 121 != 120"]
    assert doc["by"] is None


def test_same_items_takes_a_frame_and_its_int_twin_as_one_datum() -> None:
    a = MissionItem(
        seq=0, command=16, frame=MavFrame.GLOBAL_INT, lat_deg=1.0, lon_deg=2.0, alt_m=870.6798706
    )
    b = dataclasses.replace(a, frame=MavFrame.GLOBAL, alt_m=870.67)  # ArduPilot's cm, frame 0
    assert same_items([a], [b]) == []
    c = dataclasses.replace(a, frame=MavFrame.GLOBAL_RELATIVE_ALT)
    assert same_items([a], [c]) == ["item 0: frame 5 != 3"]
    assert same_items([a], [a, a]) == ["1 items against 2"]


# --------------------------------------------------------------------------- deviation


def _flown_as_predicted(
    shift_x_m: float = 0.0, late_s: float = 0.0, airspeed_ratio: float = 1.0
) -> tuple[Recording, tuple[Node, ...]]:
    """The avoidance flown exactly as predicted, then shifted sideways by ``shift_x_m``
    or flown ``late_s`` behind its times, by an autopilot that holds ``airspeed_ratio``
    of the airspeed it is told."""
    mission, placement, home = _setup()
    avoid = _avoidance(mission, 150.0)
    frame = placement.frame
    airframe = airframe_for("ardupilot", AirframeConfig(), PARAMS)
    t_up = T0 + 5.0
    here = Geodetic(*[float(v) for v in frame.to_geodetic(0.0, SPEED * 5.0, 704.0)])
    route = route_ahead(here, avoid, LEG_INDEX, home.alt_msl_m, airframe, "ardupilot")
    nodes = predicted_nodes(frame, route, t_up, 1e7, airframe, airspeed_ratio=airspeed_ratio)
    t = np.arange(T0, T0 + 300.0, 0.5)
    tn = np.array([n.t_s for n in nodes])
    before = t < t_up
    tf = np.maximum(t - late_s, t_up)
    xyz = np.column_stack(
        [np.interp(tf, tn, np.array([getattr(n, a) for n in nodes])) for a in ("x_m", "y_m", "z_m")]
    )
    xyz[before] = np.column_stack(
        [np.zeros(before.sum()), SPEED * (t[before] - T0), np.full(before.sum(), 704.0)]
    )
    xyz[~before, 0] += shift_x_m
    rec = dataclasses.replace(
        _straight(placement, 0.0),
        positions=_positions(placement, t, xyz),
        uploads=(_upload(avoid, t_up, current=LEG_INDEX),),
        set_current=(TapSetCurrent(link="mavsdk", t_s=t_up, seq=LEG_INDEX + 1),),
        phases={"inject": T0, "stop": T0 + 300.0},
    )
    return rec, nodes


def test_a_flight_that_follows_the_prediction_deviates_by_nothing() -> None:
    rec, _ = _flown_as_predicted()
    doc = build_report(rec, load_scenario(HEAD_ON))["deviation"]
    assert doc["max_horizontal_m"] < 0.5 and doc["max_vertical_m"] < 0.05
    assert doc["max_off_route_m"] < 0.5
    (per,) = doc["per_upload"]
    assert per["first_index"] == LEG_INDEX and per["first_index_from"] == "MISSION_SET_CURRENT"


def test_a_flight_40_m_to_the_side_deviates_by_40_m() -> None:
    rec, _ = _flown_as_predicted(40.0)
    rec = dataclasses.replace(rec, margins_m=(100.0, 30.0))
    doc = build_report(rec, load_scenario(HEAD_ON))["deviation"]
    assert doc["max_horizontal_m"] == pytest.approx(40.0, abs=0.5)
    assert doc["max_off_route_m"] == pytest.approx(40.0, abs=0.5)
    assert doc["max_vertical_m"] < 0.05
    assert doc["inside_margin"] is True
    doc = build_report(dataclasses.replace(rec, margins_m=(30.0, 30.0)), load_scenario(HEAD_ON))
    assert doc["deviation"]["inside_margin"] is False


def test_a_flight_5_s_late_on_the_route_is_off_in_time_not_off_the_route() -> None:
    rec, _ = _flown_as_predicted(late_s=5.0)
    doc = build_report(rec, load_scenario(HEAD_ON))["deviation"]
    # the leg is flown at the airframe's 22 m/s cruise airspeed in still air: 110 m behind
    assert doc["max_horizontal_m"] == pytest.approx(22.0 * 5.0, rel=0.02)
    assert doc["max_off_route_m"] < 0.5


def test_the_route_is_predicted_at_the_airspeed_ratio_the_daemon_logged() -> None:
    # PX4's SIH plane holds 13.7 of its 15 m/s trim: the daemon times its nodes at 0.913
    # of what it commands, and logs it on the replan line that queued the upload.
    rec, _ = _flown_as_predicted(airspeed_ratio=0.9)
    unlogged = build_report(rec, load_scenario(HEAD_ON))["deviation"]
    # without the ratio the prediction runs ahead: 10 % of 22 m/s over the 235 s flown
    assert unlogged["max_horizontal_m"] > 400.0
    assert unlogged["per_upload"][0]["airspeed_ratio"] == 1.0
    offset = 1.7e9
    line = {**_log_line(T0 + 4.9, "upload", offset), "event": "replan", "upload": "queued"}
    logged = dataclasses.replace(
        rec, unix_offset_s=offset, daemon_log=({**line, "airspeed_ratio": 0.9},)
    )
    doc = build_report(logged, load_scenario(HEAD_ON))["deviation"]
    assert doc["max_horizontal_m"] < 0.5 and doc["per_upload"][0]["airspeed_ratio"] == 0.9


def test_a_sitl_that_stalls_does_not_count_as_deviation() -> None:
    """The SITL stops for 5 s (its boot clock with it) 20 s after the upload: the plane
    flies its route 5 s late on the wall clock, which is not how the autopilot flies it."""
    rec, _ = _flown_as_predicted()
    pause_at, pause_s = T0 + 25.0, 5.0
    shifted = tuple((t + (pause_s if t >= pause_at else 0.0) + 0.003, p) for t, p in rec.positions)
    doc = build_report(dataclasses.replace(rec, positions=shifted), load_scenario(HEAD_ON))
    assert doc["deviation"]["max_horizontal_m"] < 1.0
    assert doc["sim_time_ratio"] < 1.0


def test_the_figure_data_carries_each_prediction() -> None:
    rec, nodes = _flown_as_predicted()
    built = build(rec, load_scenario(HEAD_ON))
    assert built.flight is not None
    ((kind, t_up, shown),) = built.predicted
    assert kind == "avoid" and t_up == pytest.approx(T0 + 5.0)
    assert shown[0].t_s == pytest.approx(nodes[0].t_s)
    assert shown[-1].t_s <= T0 + 300.0


# --------------------------------------------------------------------------- recording


def test_a_recording_survives_json_exactly(tmp_path: Path) -> None:
    rec, _ = _flown_as_predicted()
    rec = dataclasses.replace(
        rec,
        statustext=((T0 + 3, StatusText(system_id=1, severity=4, text="DAA: avoiding F10000")),),
        collisions=(
            (
                T0 + 3,
                Collision(
                    system_id=1,
                    threat_id=0xF10000,
                    action=2,
                    threat_level=2,
                    time_to_minimum_delta_s=100.0,
                ),
            ),
        ),
        mission_current=((T0 + 5.1, MissionCurrent(system_id=1, seq=3, total=8)),),
        commands=(
            TapCommand(
                link="telemetry",
                t_s=T0,
                command=178,
                params=(0.0, -2.0, math.nan, 0, 0, 0, 0),
                via="COMMAND_LONG",
            ),
        ),
        daemon_log=({"ts": "x", "msg": "ready"},),
        notes=("a note",),
        adsb_senders={"1/156": 3},
    )
    path = tmp_path / "recording.json"
    recording.save(rec, path)
    back = recording.load(path)
    assert back.commands[0].params[2] != back.commands[0].params[2]  # NaN came back as NaN
    same = dataclasses.replace(back, commands=rec.commands)
    assert same == rec
    assert build_report(back, load_scenario(HEAD_ON)) == build_report(rec, load_scenario(HEAD_ON))


@pytest.mark.parametrize(
    "text,where",
    [
        ('{"format": "something else"}', "format"),
        ('{"format": "sepassured-sitl-recording", "version": 9}', "version"),
        (
            '{"format": "sepassured-sitl-recording", "version": 1, "flavour": "ardupilot",'
            ' "sitl": "x", "scenario_path": "y", "colour": 1}',
            "colour",
        ),
        ("[" * 100_000, "cannot read"),
    ],
)
def test_a_bad_recording_is_one_clear_error(tmp_path: Path, text: str, where: str) -> None:
    path = tmp_path / "r.json"
    path.write_text(text)
    with pytest.raises(InputError) as err:
        recording.load(path)
    assert str(path) in str(err.value) and where in str(err.value)


def test_report_is_json() -> None:
    rec, _ = _flown_as_predicted()
    doc = build_report(rec, load_scenario(HEAD_ON))
    json.dumps(doc, allow_nan=False)
    for key in (
        "scenario",
        "units",
        "los_seconds",
        "min_separation_ratio",
        "max_elevation_change",
        "max_climb_angle_deg",
        "path_length",
        "replans",
        "uploads",
        "wall_s",
    ):
        assert key in doc


def test_the_results_table_and_timeline() -> None:
    rec, _ = _flown_as_predicted()
    rec = dataclasses.replace(
        rec,
        statustext=(
            (T0 + 5.5, StatusText(system_id=1, severity=4, text="DAA: avoiding F10000")),
            (T0 + 6.0, StatusText(system_id=1, severity=6, text="EKF3 IMU0 ok")),
        ),
        collisions=tuple(
            (
                T0 + k,
                Collision(
                    system_id=1,
                    threat_id=0xF10000,
                    action=2,
                    threat_level=2,
                    time_to_minimum_delta_s=100.0 - k,
                ),
            )
            for k in range(5, 9)
        ),
    )
    doc = build_report(rec, load_scenario(HEAD_ON))
    text = table([("ap-head", doc)])
    header, rule, row = text.splitlines()
    assert header.count("|") == rule.count("|") == row.count("|")
    assert row.startswith("| ap-head | 0.00 | ")
    lines = timeline("ap-head", doc).splitlines()
    assert lines[0] == "ap-head:"
    # one COLLISION line (the level never changed), the DAA text, the upload; not the EKF
    assert [ln.split("s  ", 1)[1].split()[0] for ln in lines[1:]] == [
        "COLLISION",  # at 5 s, with the upload
        "upload",
        "STATUSTEXT",
    ]
