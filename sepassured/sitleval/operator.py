"""The operator's mission of an evaluation run, and how to tell that the aircraft flies
its leg: a take-off, a climb-out to the start of a long straight leg, the leg, and a
way back, all at one height above home (what an operator plans in a ground station:
altitudes relative to home). Pure.

The encounter is injected on the long leg, so it must outlast the encounter: a SITL
plane flies 13-24 m/s, and an encounter with its restore takes 4-6 minutes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from sepassured.geo import Geodetic, PathFrame
from sepassured.mavlink.items import int_coordinates
from sepassured.model import frozen
from sepassured.model.events import GlobalPosition
from sepassured.model.missions import Flavour, MavCmd, MavFrame, Mission, MissionItem
from sepassured.sitleval.autopilots import Home

ALT_AGL_M = 120.0
"""Height of the mission above home (the usual small-UAS ceiling)."""
TAKEOFF_ALONG_M = 500.0
"""Where the take-off item points (PX4 takes off toward it; ArduPlane ignores it)."""
CLIMB_OUT_M = 1_500.0
"""The start of the long leg, far enough that the aircraft is level when it gets there."""
LEG_M = 12_000.0
"""The long leg: 9 minutes for PX4's SIH plane at 13 m/s, 8.5 for ArduPlane at 23.5 m/s."""
RETURN_OFFSET_M = 1_500.0
"""The way back runs this far to the right of the leg."""
TAKEOFF_PITCH_DEG = 15.0
"""ArduPlane NAV_TAKEOFF param1: the minimum pitch of the climb."""
LEG_INDEX = 2
"""Neutral index of the item that ends the long leg (take-off 0, climb-out 1)."""

ON_LEG_ALT_M = 10.0
"""On the leg: within this much of the leg's altitude ..."""
ON_LEG_CLIMB_MPS = 1.5
"""... climbing or sinking no faster than this ..."""
ON_LEG_CROSS_TRACK_M = 40.0
"""... this close to the leg's line ..."""
ON_LEG_ALONG_M = 300.0
"""... and this far along it (past the turn onto it)."""


@frozen
class Leg:
    """The long leg: its frame (origin at its start, ``y`` along it) and altitude."""

    frame: PathFrame
    alt_msl_m: float

    def flying(self, position: GlobalPosition) -> bool:
        """Whether ``position`` is level on the leg (the module's ``ON_LEG_*`` tests)."""
        x, y, _ = self.frame.to_path(position.lat_deg, position.lon_deg, position.alt_msl_m)
        climb = -position.velocity_ned_mps[2]
        return (
            abs(position.alt_msl_m - self.alt_msl_m) <= ON_LEG_ALT_M
            and abs(climb) <= ON_LEG_CLIMB_MPS
            and abs(float(x)) <= ON_LEG_CROSS_TRACK_M
            and ON_LEG_ALONG_M <= float(y) <= self.frame.length_m
        )


def _along(frame: PathFrame, x_m: float, y_m: float) -> tuple[float, float]:
    lat, lon, _ = frame.to_geodetic(x_m, y_m, 0.0)
    return float(lat), float(lon)


def operator_mission(home: Home, *, course_deg: float | None = None) -> tuple[Mission, Leg]:
    """The mission (neutral view; ArduPilot's home item set to ``home``) and its leg."""
    course = home.heading_deg if course_deg is None else course_deg
    frame = PathFrame.from_origin(home.lat_deg, home.lon_deg, home.alt_msl_m, course)
    rel = MavFrame.GLOBAL_RELATIVE_ALT_INT

    def waypoint(x: float, y: float) -> MissionItem:
        lat, lon = _along(frame, x, y)
        return MissionItem(
            seq=0,
            command=MavCmd.NAV_WAYPOINT,
            frame=rel,
            lat_deg=lat,
            lon_deg=lon,
            alt_m=ALT_AGL_M,
        )

    t_lat, t_lon = _along(frame, 0.0, TAKEOFF_ALONG_M)
    takeoff = MissionItem(
        seq=0,
        command=MavCmd.NAV_TAKEOFF,
        frame=rel,
        param1=TAKEOFF_PITCH_DEG,
        lat_deg=t_lat,
        lon_deg=t_lon,
        alt_m=ALT_AGL_M,
    )
    far = CLIMB_OUT_M + LEG_M
    items = [
        takeoff,
        waypoint(0.0, CLIMB_OUT_M),
        waypoint(0.0, far),
        waypoint(RETURN_OFFSET_M, far),
        waypoint(RETURN_OFFSET_M, CLIMB_OUT_M),
    ]
    home_item = MissionItem(
        seq=0,
        command=MavCmd.NAV_WAYPOINT,
        frame=MavFrame.GLOBAL,
        lat_deg=home.lat_deg,
        lon_deg=home.lon_deg,
        alt_m=home.alt_msl_m,
    )
    mission = Mission.of(items, home=home_item)
    start, end = items[LEG_INDEX - 1], items[LEG_INDEX]
    alt = home.alt_msl_m + ALT_AGL_M
    leg = Leg(
        frame=PathFrame.from_waypoints(
            Geodetic(start.lat_deg, start.lon_deg, alt), Geodetic(end.lat_deg, end.lon_deg, alt)
        ),
        alt_msl_m=alt,
    )
    return mission, leg


def wire_items(mission: Mission, flavour: Flavour) -> tuple[MissionItem, ...]:
    """What the ground station uploads: the first item current."""
    return mission.to_wire(flavour, current_index=0)


_DATUM: dict[int, int] = {
    MavFrame.GLOBAL_INT: MavFrame.GLOBAL,
    MavFrame.GLOBAL_RELATIVE_ALT_INT: MavFrame.GLOBAL_RELATIVE_ALT,
    MavFrame.GLOBAL_TERRAIN_ALT_INT: MavFrame.GLOBAL_TERRAIN_ALT,
}
"""A frame and its ``_INT`` twin mean the same altitude datum (autopilots store the datum
and may hand back either)."""


def same_items(a: Sequence[MissionItem], b: Sequence[MissionItem]) -> list[str]:
    """Where two neutral missions differ, item for item, as an autopilot stores them
    (command, altitude datum, params, degE7 positions, altitude to the centimetre; not
    the ``current`` flag). Empty when they are the same."""
    out: list[str] = []
    if len(a) != len(b):
        out.append(f"{len(a)} items against {len(b)}")
    for x, y in zip(a, b, strict=False):
        diffs = []
        for name in ("command", "autocontinue"):
            if getattr(x, name) != getattr(y, name):
                diffs.append(f"{name} {getattr(x, name)} != {getattr(y, name)}")
        if _DATUM.get(x.frame, x.frame) != _DATUM.get(y.frame, y.frame):
            diffs.append(f"frame {x.frame} != {y.frame}")
        for name in ("param1", "param2", "param3", "param4"):
            u, v = getattr(x, name), getattr(y, name)
            if not (u == v or (math.isnan(u) and math.isnan(v)) or abs(u - v) < 1e-4):
                diffs.append(f"{name} {u:g} != {v:g}")
        if int_coordinates(x) != int_coordinates(y):
            diffs.append("position")
        if abs(x.alt_m - y.alt_m) > 0.01:
            diffs.append(f"altitude {x.alt_m:g} != {y.alt_m:g}")
        if diffs:
            out.append(f"item {x.seq}: " + ", ".join(diffs))
    return out
