"""The evaluation's JSON report, built from a :class:`~sepassured.sitleval.recording.Recording`
alone. Pure.

It carries the ``sim`` fields of DESIGN.md (``scenario``, ``units``, ``los_seconds``,
``min_separation_ratio``, ``max_elevation_change``, ``max_climb_angle_deg``,
``path_length``, ``replans``, ``uploads``, ``wall_s``; lengths in the scenario's unit),
scored from the injection on against the intruders' true tracks with the independent
continuous-time checker (:func:`sepassured.separation.check_tracks`) and the scenario's
minima, and then what a real autopilot adds (each in its own key):

* ``upload_log``: every mission transfer the daemon made (avoidance or restore), with
  its time, items, result and ``opaque_id``; ``restores``; ``flaps`` (an avoidance
  after a restore in the same encounter);
* ``waypoint_altitude``: the lowest and highest waypoint of the avoidance missions
  against home, and the floor;
* ``speed_items``: every DO_CHANGE_SPEED, in a mission or as a command, against the
  airframe's limits read from the autopilot's parameters;
* ``mission_restored``: the mission the autopilot held at the end against the
  operator's, item for item, and how the speed was returned to its default;
* ``deviation``: the largest horizontal and vertical distance between the route the
  daemon predicted for each upload and the track flown (:mod:`~sepassured.sitleval.deviation`);
* ``statustext`` / ``collisions``: what the ground station received, with its times;
* ``checks``: issue 9's "done when" figures, each true or false.

Every time is in seconds from the injection (scenario time 0; negative before it).
"""

from __future__ import annotations

import datetime
import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from sepassured import separation
from sepassured.airframe import Airframe, AirframeConfig, airframe_for
from sepassured.flightpath import SPEED_DEFAULT, SPEED_UNCHANGED
from sepassured.guardian import MAX_AIRSPEED_RATIO, MIN_AIRSPEED_RATIO
from sepassured.model import frozen
from sepassured.model.missions import (
    SPEED_TYPE_GROUND_SPEED,
    MavCmd,
    Mission,
    MissionItem,
)
from sepassured.model.plan import Node
from sepassured.scenario import Scenario
from sepassured.sitleval.deviation import Deviation, deviation
from sepassured.sitleval.operator import same_items
from sepassured.sitleval.recording import Recording
from sepassured.sitleval.tap import TapUpload
from sepassured.sitleval.track import Tracks, tracks
from sepassured.units import LENGTH_UNITS_M

MIN_RATIO = 1.1
"""Issue 9: the smallest separation ratio every run must keep."""
MAX_UPLOADS = 3
"""Issue 9: at most three uploads per encounter, one of them the restore."""
SPEED_SETTLE_S = 15.0
"""After the restore, how long the autopilot gets to settle on its default airspeed
before the ground station's VFR_HUD airspeed is averaged."""
BASELINE_S = 20.0
"""The default speed is what the autopilot flew on the operator's leg over this many
seconds before the injection (PX4's SIH plane cruises ~1.5 m/s below FW_AIRSPD_TRIM)."""
DEFAULT_SPEED_TOLERANCE_MPS = 1.0
"""Measured airspeed this close to that baseline counts as back at the default speed
(SITL turbulence and TECS keep a few tenths of variation)."""
FLOOR_TOLERANCE_M = 0.5
"""Waypoint altitudes go over the wire in centimetres or as floats: this much below the
floor is rounding, not a breach."""
ACCEPTED = 0
"""MAV_MISSION_ACCEPTED."""
STALL_S = 1.0
"""A gap in the 10 Hz position stream longer than this is a stall, not a lost datagram."""
LOG_MATCH_S = 10.0
"""The daemon logs an upload once MAVSDK returns (after the ACK, and on ArduPilot after
setting the current item): within this many seconds of the ACK."""
LOG_SLACK_S = 0.5
"""Log stamps are wall-clock milliseconds: allow this much before the ACK."""


def _r(value: float | None, digits: int = 2) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return round(float(value), digits)


def log_time(line: dict[str, Any], unix_offset_s: float) -> float | None:
    """A daemon JSON log line's ``ts`` (UTC, ms) on the run's monotonic clock."""
    ts = line.get("ts")
    if not isinstance(ts, str):
        return None
    try:
        when = datetime.datetime.strptime(ts, "%Y-%m-%dT%H:%M:%S.%fZ")
    except ValueError:
        return None
    return when.replace(tzinfo=datetime.UTC).timestamp() - unix_offset_s


def upload_kinds(
    accepted: Sequence[TapUpload], operator: Sequence[MissionItem], rec: Recording
) -> list[str]:
    """``avoid`` or ``restore`` for each accepted upload: what the daemon's log says of
    the upload it finished just after the autopilot's ACK, else ``restore`` when the
    mission is the operator's item for item."""
    logged = [
        (t, str(line.get("action")))
        for line in rec.daemon_log
        if line.get("event") == "upload" and line.get("result") == "ok"
        if (t := log_time(line, rec.unix_offset_s)) is not None
    ]
    out = []
    for u in accepted:
        said = [a for t, a in logged if u.t_s - LOG_SLACK_S <= t <= u.t_s + LOG_MATCH_S]
        if said:
            out.append("restore" if said[0] == "restore" else "avoid")
            continue
        mission = Mission.from_wire(u.items, rec.flavour)
        out.append("restore" if not same_items(mission.items, operator) else "avoid")
    return out


def _speed(item_or_params: Sequence[float], airframe: Airframe, flavour: str) -> dict[str, Any]:
    kind, speed, throttle = item_or_params[0], item_or_params[1], item_or_params[2]
    kind_i = int(kind) if math.isfinite(kind) else 0
    if speed == SPEED_DEFAULT:
        meaning, ok = "return to default", True
    elif speed == SPEED_UNCHANGED or math.isnan(speed):
        meaning, ok = "unchanged", True
    elif speed <= 0:
        meaning, ok = "invalid", False
    elif kind_i == SPEED_TYPE_GROUND_SPEED and flavour == "ardupilot":
        meaning = "ground speed (ArduPlane: a minimum ground speed)"
        ok = speed <= airframe.max_airspeed_mps
    else:
        meaning = "airspeed" if kind_i != SPEED_TYPE_GROUND_SPEED else "ground speed (PX4: cruise)"
        ok = airframe.min_airspeed_mps - 1e-3 <= speed <= airframe.max_airspeed_mps + 1e-3
    return {
        "speed_type": kind_i,
        "speed_mps": _r(speed, 3),
        "throttle": _r(throttle, 1),
        "meaning": meaning,
        "within_limits": ok,
    }


def _operator(rec: Recording) -> tuple[MissionItem, ...]:
    return Mission.from_wire(rec.operator, rec.flavour).items


@frozen
class Built:
    """The report, and what the figure draws: the flight (None when nothing was
    injected) and each upload's predicted route as ``(kind, upload time, nodes)``."""

    report: dict[str, Any]
    flight: Tracks | None
    predicted: tuple[tuple[str, float, tuple[Node, ...]], ...]


def build_report(rec: Recording, scenario: Scenario) -> dict[str, Any]:
    """The report (module docstring)."""
    return build(rec, scenario).report


def build(rec: Recording, scenario: Scenario) -> Built:
    """The report and the figure's data."""
    home_alt = rec.home.alt_msl_m if rec.home is not None else 0.0
    airframe = airframe_for(rec.flavour, AirframeConfig(), rec.params)
    t0 = rec.t_inject_s if rec.t_inject_s is not None else 0.0
    end = rec.phases.get("stop", math.inf)
    k = LENGTH_UNITS_M[scenario.units.length]
    out: dict[str, Any] = {
        "scenario": scenario.name,
        "units": {"length": scenario.units.length, "time": "s", "angle": "deg", "speed": "m/s"},
        "autopilot": rec.flavour,
        "autopilot_version": rec.autopilot_version,
        "sitl": rec.sitl,
        "wind": rec.wind,
        "seed": rec.seed,
    }
    flight: Tracks | None = None
    try:
        flight = tracks(rec, scenario).window(t0, end)
    except ValueError as exc:
        out["error"] = str(exc)
    out.update(_separation(flight, scenario, k))
    operator = _operator(rec)
    accepted = [u for u in rec.uploads if u.result == ACCEPTED]
    kinds = upload_kinds(accepted, operator, rec)
    kind_of = {id(u): kind for u, kind in zip(accepted, kinds, strict=True)}
    flaps = sum(1 for a, b in itertools.pairwise(kinds) if (a, b) == ("restore", "avoid"))
    replans = sum(
        1
        for line in rec.daemon_log
        if line.get("event") == "replan"
        and (line.get("chosen") is not None or line.get("action") in ("upload", "restore"))
    )
    out.update(
        {
            "replans": replans,
            "uploads": len(accepted),
            "refused_uploads": len(rec.uploads) - len(accepted),
            "wall_s": _r(rec.wall_s, 1),
            "restores": kinds.count("restore"),
            "flaps": flaps,
            "upload_log": [
                {
                    "t": _r(u.t_s - t0),
                    "link": u.link,
                    "kind": kind_of.get(id(u)),
                    "items": u.count,
                    "result": u.result,
                    "opaque_id": u.opaque_id,
                    "refusals": list(u.refusals),
                    "transfer_s": _r(u.t_s - u.started_s, 3),
                }
                for u in rec.uploads
            ],
        }
    )
    out["waypoint_altitude"] = _altitudes(accepted, kinds, rec, home_alt)
    out["speed_items"] = _speeds(accepted, rec, airframe, t0)
    out["airframe"] = {
        "cruise_airspeed_mps": airframe.cruise_airspeed_mps,
        "min_airspeed_mps": airframe.min_airspeed_mps,
        "max_airspeed_mps": airframe.max_airspeed_mps,
        "max_climb_mps": airframe.max_climb_mps,
        "max_sink_mps": airframe.max_sink_mps,
        "vertical": airframe.vertical,
        "source": airframe.source,
    }
    out["mission_restored"] = _restored(rec, operator, accepted, kinds, airframe, t0)
    devs = _deviations(accepted, flight, rec, airframe, home_alt) if flight is not None else []
    out["deviation"] = _deviation_json(devs, kinds, rec, t0)
    out["statustext"] = [
        {"t": _r(t - t0), "severity": s.severity, "text": s.text} for t, s in rec.statustext
    ]
    out["collisions"] = [
        {
            "t": _r(t - t0),
            "id": f"{c.threat_id:06X}",
            "action": c.action,
            "threat_level": c.threat_level,
            "time_to_minimum_delta_s": _r(c.time_to_minimum_delta_s, 1),
            "altitude_minimum_delta_m": _r(c.altitude_minimum_delta_m, 1),
            "horizontal_minimum_delta_m": _r(c.horizontal_minimum_delta_m, 1),
        }
        for t, c in rec.collisions
    ]
    out["mission_current"] = [
        {"t": _r(t - t0), "seq": m.seq, "total": m.total, "mission_id": m.mission_id}
        for t, m in rec.mission_current
    ]
    out["adsb_at_gcs"] = rec.adsb_senders
    out["sim_time_ratio"] = _sim_time_ratio(rec, t0, end)
    out["stalls"] = _stalls(rec, t0, end)
    out["phases"] = {name: _r(t - t0, 1) for name, t in rec.phases.items()}
    out["daemon"] = _daemon(rec)
    out["notes"] = list(rec.notes)
    out["checks"] = _checks(out)
    predicted = tuple(
        (kind, d.upload_t_s, d.predicted)
        for d, kind in zip(devs, kinds, strict=False)
        if d is not None
    )
    return Built(report=out, flight=flight, predicted=predicted)


def _separation(flight: Tracks | None, scenario: Scenario, k: float) -> dict[str, Any]:
    if flight is None or flight.t_s.size < 2:
        return {
            "los_seconds": None,
            "min_separation_ratio": None,
            "max_elevation_change": None,
            "max_climb_angle_deg": None,
            "path_length": None,
        }
    report = separation.check_tracks(
        flight.t_s, flight.own_m, flight.truth(flight.t_s), scenario.separation
    )
    z = flight.own_m[:, 2]
    v = flight.velocity_ned_mps
    fpa = np.degrees(np.arctan2(-v[:, 2], np.hypot(v[:, 0], v[:, 1])))
    length = float(np.sum(np.linalg.norm(np.diff(flight.own_m, axis=0), axis=1)))
    return {
        "los_seconds": _r(report.los_seconds, 3),
        "min_separation_ratio": _r(report.min_ratio, 4),
        "worst_intruder": report.worst_intruder,
        "worst_time": _r(
            None if report.worst_time_s is None else report.worst_time_s - flight.t0_s
        ),
        "losses": [
            {
                "intruder": x.intruder,
                "from": _r(x.start_s - flight.t0_s),
                "to": _r(x.end_s - flight.t0_s),
            }
            for x in report.losses
        ],
        "max_elevation_change": _r(float(np.max(np.abs(z - z[0]))) / k),
        "max_climb_angle_deg": _r(float(np.max(np.abs(fpa))), 3),
        "path_length": _r(length / k, 1),
        "scored_s": _r(float(flight.t_s[-1] - flight.t_s[0]), 1),
    }


def _altitudes(
    accepted: Sequence[TapUpload], kinds: Sequence[str], rec: Recording, home_alt: float
) -> dict[str, Any]:
    per = []
    for u, kind in zip(accepted, kinds, strict=True):
        if kind != "avoid":
            continue
        alts = []
        for item in Mission.from_wire(u.items, rec.flavour).items:
            if item.has_position:
                try:
                    alts.append(item.alt_msl_m(home_alt) - home_alt)
                except ValueError:
                    continue
        if alts:
            per.append((u, min(alts), max(alts)))
    lowest = min((lo for _, lo, _ in per), default=None)
    highest = max((hi for _, _, hi in per), default=None)
    return {
        "home_alt_msl_m": _r(home_alt),
        "floor_agl_m": rec.floor_agl_m,
        "lowest_agl_m": _r(lowest),
        "highest_agl_m": _r(highest),
        "above_floor": lowest is None or lowest >= rec.floor_agl_m - FLOOR_TOLERANCE_M,
        "per_upload": [
            {
                "t": _r(u.t_s - (rec.t_inject_s or 0.0)),
                "lowest_agl_m": _r(lo),
                "highest_agl_m": _r(hi),
            }
            for u, lo, hi in per
        ],
    }


def _speeds(
    accepted: Sequence[TapUpload], rec: Recording, airframe: Airframe, t0: float
) -> list[dict[str, Any]]:
    out = []
    for u in accepted:
        for item in Mission.from_wire(u.items, rec.flavour).items:
            if item.command == MavCmd.DO_CHANGE_SPEED:
                entry = {"t": _r(u.t_s - t0), "as": "mission item", "index": item.seq}
                entry |= _speed((item.param1, item.param2, item.param3), airframe, rec.flavour)
                out.append(entry)
    for c in rec.commands:
        if c.command == MavCmd.DO_CHANGE_SPEED:
            entry = {"t": _r(c.t_s - t0), "as": f"{c.via} on the {c.link} link", "result": c.result}
            entry |= _speed(c.params, airframe, rec.flavour)
            out.append(entry)
    return out


def _restored(
    rec: Recording,
    operator: Sequence[MissionItem],
    accepted: Sequence[TapUpload],
    kinds: Sequence[str],
    airframe: Airframe,
    t0: float,
) -> dict[str, Any]:
    final = None if rec.final_mission is None else Mission.from_wire(rec.final_mission, rec.flavour)
    diffs = (
        ["no mission downloaded at the end"] if final is None else same_items(final.items, operator)
    )
    restores = [u for u, kind in zip(accepted, kinds, strict=True) if kind == "restore"]
    last = restores[-1].t_s if restores else None
    stop = rec.phases.get("stop", math.inf)
    resets = [
        c
        for c in rec.commands
        if c.command == MavCmd.DO_CHANGE_SPEED
        and c.params[1] == SPEED_DEFAULT
        and (last is None or c.t_s >= last - 1.0)
    ]
    before = [v.airspeed_mps for t, v in rec.vfr_hud if t0 - BASELINE_S <= t <= t0]
    baseline = float(np.mean(before)) if before else None
    measured = None
    if last is not None:
        after = [v.airspeed_mps for t, v in rec.vfr_hud if last + SPEED_SETTLE_S <= t <= stop]
        measured = float(np.mean(after)) if after else None
    return {
        "item_for_item": final is not None and not diffs,
        "differences": diffs,
        "by": None
        if diffs
        else (
            "daemon exit"
            if last is not None and last > stop
            else "restore upload"
            if last is not None
            else "never changed"
        ),
        "default_speed_command": [
            {"t": _r(c.t_s - t0), "link": c.link, "result": c.result} for c in resets
        ],
        "airspeed_before_mps": _r(baseline),
        "airspeed_after_restore_mps": _r(measured),
        "cruise_airspeed_mps": airframe.cruise_airspeed_mps,
        "at_default_speed": measured is not None
        and baseline is not None
        and abs(measured - baseline) <= DEFAULT_SPEED_TOLERANCE_MPS,
    }


def _deviations(
    accepted: Sequence[TapUpload],
    flight: Tracks,
    rec: Recording,
    airframe: Airframe,
    home_alt: float,
) -> list[Deviation | None]:
    assert rec.placement is not None
    frame = rec.placement.frame
    out: list[Deviation | None] = []
    ratios = logged_ratios(accepted, rec)
    for i, u in enumerate(accepted):
        until = accepted[i + 1].t_s if i + 1 < len(accepted) else float(flight.t_s[-1])
        out.append(
            deviation(
                u,
                until,
                flight,
                frame,
                flavour=rec.flavour,
                home_alt_m=home_alt,
                airframe=airframe,
                mission_current=rec.mission_current,
                set_current=rec.set_current,
                wind=rec.wind_estimates,
                airspeed_ratio=ratios[i],
            )
        )
    return out


def logged_ratios(accepted: Sequence[TapUpload], rec: Recording) -> list[float]:
    """For each upload, the airspeed ratio the daemon timed it with (held over commanded,
    as the guardian bounds it): that of its last replan line that queued an upload
    before the autopilot's ACK; 1 when the log has none (a daemon that did not log it)."""
    queued = [
        (t, float(line["airspeed_ratio"]))
        for line in rec.daemon_log
        if line.get("event") == "replan" and line.get("upload") == "queued"
        if isinstance(line.get("airspeed_ratio"), int | float)
        if (t := log_time(line, rec.unix_offset_s)) is not None
    ]
    out = []
    for u in accepted:
        before = [r for t, r in queued if u.started_s - LOG_MATCH_S <= t <= u.t_s + LOG_SLACK_S]
        ratio = before[-1] if before else 1.0
        out.append(min(max(ratio, MIN_AIRSPEED_RATIO), MAX_AIRSPEED_RATIO))
    return out


def _deviation_json(
    devs: Sequence[Deviation | None], kinds: Sequence[str], rec: Recording, t0: float
) -> dict[str, Any]:
    per = []
    for d, kind in zip(devs, kinds, strict=True):
        if d is None:
            continue
        per.append(
            {
                "kind": kind,
                "t": _r(d.upload_t_s - t0),
                "from": _r(d.from_t_s - t0),
                "until": _r(d.until_t_s - t0),
                "first_index": d.current_index,
                "first_index_from": d.index_from,
                "max_horizontal_m": _r(d.max_horizontal_m, 1),
                "max_horizontal_at": _r(d.max_horizontal_at_s - t0),
                "max_vertical_m": _r(d.max_vertical_m, 1),
                "max_vertical_at": _r(d.max_vertical_at_s - t0),
                "max_off_route_m": _r(d.max_off_route_m, 1),
                "airspeed_ratio": _r(d.airspeed_ratio, 3),
            }
        )
    real = [d for d in devs if d is not None]
    h = max((d.max_horizontal_m for d in real), default=None)
    v = max((d.max_vertical_m for d in real), default=None)
    off = max((d.max_off_route_m for d in real), default=None)
    mh, mv = rec.margins_m
    return {
        "max_horizontal_m": _r(h, 1),
        "max_vertical_m": _r(v, 1),
        "max_off_route_m": _r(off, 1),
        "margin_horizontal_m": mh,
        "margin_vertical_m": mv,
        "inside_margin": (h is None or h <= mh) and (v is None or v <= mv),
        "per_upload": per,
    }


def _sim_time_ratio(rec: Recording, start: float, end: float) -> float | None:
    """Autopilot boot-clock seconds per wall second over the scored window: 1.0 when the
    SITL kept real time (a starved SITL runs slow, while traffic and daemon keep the wall
    clock)."""
    inside = [(t, p.time_boot_ms) for t, p in rec.positions if start <= t <= end]
    if len(inside) < 2 or inside[-1][0] - inside[0][0] <= 0:
        return None
    (ta, ma), (tb, mb) = inside[0], inside[-1]
    return _r((mb - ma) / 1000.0 / (tb - ta), 3)


def _stalls(rec: Recording, start: float, end: float) -> dict[str, Any]:
    """Gaps in the ground station's position stream (arrival times, 10 Hz asked) over the
    scored window: a busy machine stalls the SITL, the harness (and so the taps on the
    daemon's links) and the daemon for seconds at a time."""
    t = np.array([ts for ts, _ in rec.positions if start <= ts <= end])
    if t.size < 2:
        return {"max_gap_s": None, "gaps_over_1_s": None}
    gaps = np.diff(t)
    return {
        "max_gap_s": _r(float(np.max(gaps))),
        "gaps_over_1_s": int(np.sum(gaps > STALL_S)),
        "daemon_link_lost": sum(
            1 for ln in rec.daemon_log if str(ln.get("msg", "")).startswith("telemetry link lost")
        ),
    }


def _daemon(rec: Recording) -> dict[str, Any]:
    lines = rec.daemon_log
    bad = [ln for ln in lines if ln.get("level") in ("warning", "error", "critical")]
    return {
        "exit_code": rec.daemon_exit,
        "log_lines": len(lines),
        "warnings": [f"{ln.get('level')}: {ln.get('msg')}" for ln in bad[:40]],
        "warning_count": len(bad),
        "params_read": rec.daemon_params,
        "mission_downloads": len(rec.daemon_downloads),
    }


def _checks(out: dict[str, Any]) -> dict[str, bool]:
    los, ratio = out.get("los_seconds"), out.get("min_separation_ratio")
    restored = out["mission_restored"]
    speeds_ok = all(s["within_limits"] for s in out["speed_items"])
    return {
        "no_loss_of_separation": los is not None and los == 0.0,
        "min_ratio_at_least_1_1": ratio is not None and ratio >= MIN_RATIO,
        "at_most_3_uploads_one_restore": out["uploads"] <= MAX_UPLOADS and out["restores"] <= 1,
        "no_flapping": out["flaps"] == 0,
        "waypoints_above_floor": bool(out["waypoint_altitude"]["above_floor"]),
        "speed_items_inside_limits": speeds_ok,
        "mission_restored_item_for_item": bool(restored["item_for_item"]),
        "restored_at_default_speed": bool(restored["at_default_speed"])
        or (out["restores"] == 0 and out["uploads"] == 0),
        "deviation_inside_margin": bool(out["deviation"]["inside_margin"]),
    }
