"""Mission items into the simulated aircraft's route (pure; shared by the simulators).

One :class:`~sepassured.sim.aircraft.RoutePoint` per positional NAV item, in the
aircraft's frame (east/north of a home origin, altitude AMSL), each tagged with the
item's index; the DO_CHANGE_SPEED items before a waypoint are commanded when it becomes
the target (both autopilots run the DO items before a NAV item as they start it). The
route ends at an RTL item or after an unlimited loiter.

What a DO_CHANGE_SPEED (param1 speed type, param2 speed) means, :class:`SpeedItems`:

* ``PLANNER`` (the closed loop's model): type 1 holds that ground speed, any other type
  that airspeed; a speed <= 0 changes nothing.
* ``ARDUPLANE`` (``Plane::do_change_speed``): type 0 (airspeed) -2 returns to
  AIRSPEED_CRUISE, a speed inside [AIRSPEED_MIN, AIRSPEED_MAX] is the new airspeed, any
  other is ignored (no clamping: the item does nothing); type 1 (ground speed) sets
  MIN_GROUNDSPEED, a *minimum* (<= 0: none); climb/descent types are ignored.
* ``PX4`` (``Navigator``, VEHICLE_CMD_DO_CHANGE_SPEED): the type is ignored ("not
  differentiating ground and airspeed yet"); a speed > 0 is the cruise airspeed (the
  fixed-wing controller clamps it to FW_AIRSPD_MIN..MAX), anything else (-1 and -2
  alike) returns to the default, FW_AIRSPD_TRIM.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from sepassured.model.missions import (
    AMSL_FRAMES,
    RELATIVE_FRAMES,
    SPEED_TYPE_GROUND_SPEED,
    MavCmd,
    MavFrame,
    Mission,
    MissionItem,
    change_speed_item,
)
from sepassured.sim.aircraft import RoutePoint
from sepassured.sim.navigation import SpeedCommand, SpeedKind

SPEED_TYPE_CLIMB = 2
"""DO_CHANGE_SPEED param1 values ArduPlane ignores: 2 climb speed, 3 descent speed."""
SPEED_RETURN_TO_DEFAULT = -2.0
"""DO_CHANGE_SPEED param2 -2: back to the default speed (MAVLink; ArduPlane's test)."""


class SpeedItems(enum.Enum):
    """How an autopilot reads DO_CHANGE_SPEED (see the module docstring)."""

    PLANNER = "planner"
    ARDUPLANE = "arduplane"
    PX4 = "px4"


def speed_commands(
    item: MissionItem,
    reading: SpeedItems,
    airspeed_range_mps: tuple[float, float] = (0.0, math.inf),
) -> tuple[SpeedCommand, ...]:
    """What one DO_CHANGE_SPEED item commands; ``airspeed_range_mps`` is ArduPlane's
    [AIRSPEED_MIN, AIRSPEED_MAX]."""
    kind, speed = int(item.param1), item.param2
    if reading is SpeedItems.PX4:
        if speed > 0 and math.isfinite(speed):
            return (SpeedCommand(kind=SpeedKind.AIRSPEED, speed_mps=speed),)
        return (SpeedCommand(kind=SpeedKind.DEFAULT),)
    if reading is SpeedItems.ARDUPLANE:
        if not math.isfinite(speed) or kind >= SPEED_TYPE_CLIMB:
            return ()
        if kind == SPEED_TYPE_GROUND_SPEED:
            return (SpeedCommand(kind=SpeedKind.MIN_GROUND, speed_mps=speed),)
        if speed == SPEED_RETURN_TO_DEFAULT:
            return (SpeedCommand(kind=SpeedKind.DEFAULT),)
        low, high = airspeed_range_mps
        if low <= speed <= high and speed > 0:
            return (SpeedCommand(kind=SpeedKind.AIRSPEED, speed_mps=speed),)
        return ()
    if speed > 0 and math.isfinite(speed):
        ground = kind == SPEED_TYPE_GROUND_SPEED
        return (
            SpeedCommand(kind=SpeedKind.GROUND if ground else SpeedKind.AIRSPEED, speed_mps=speed),
        )
    return ()


FLYABLE = frozenset(
    {
        MavCmd.NAV_WAYPOINT,
        MavCmd.NAV_TAKEOFF,
        MavCmd.NAV_LOITER_UNLIM,
        MavCmd.NAV_LOITER_TIME,
        MavCmd.NAV_LOITER_TURNS,
        MavCmd.NAV_LOITER_TO_ALT,
        MavCmd.NAV_LAND,
    }
)


@dataclass(frozen=True, slots=True)
class Route:
    points: tuple[RoutePoint, ...]
    tags: tuple[int, ...]
    """The item index (or seq) of each point."""
    ends_with_rtl: bool

    def index_for(self, tag: int) -> int | None:
        """The first route point at or after item ``tag``."""
        for i, t in enumerate(self.tags):
            if t >= tag:
                return i
        return None


def mission_route(
    items: Sequence[MissionItem],
    home_alt_msl_m: float,
    to_local: Callable[[float, float, float], tuple[float, float]],
    *,
    tag: Callable[[MissionItem], int] = lambda it: it.seq,
    speeds: SpeedItems = SpeedItems.PLANNER,
    airspeed_range_mps: tuple[float, float] = (0.0, math.inf),
) -> Route:
    """The flyable route of ``items``; ``to_local(lat, lon, alt) -> (east, north)``;
    ``speeds`` says how the DO_CHANGE_SPEED items are read (``airspeed_range_mps``:
    ArduPlane's accepted airspeeds)."""
    points: list[RoutePoint] = []
    tags: list[int] = []
    pending: list[SpeedCommand] = []
    rtl = False
    for item in items:
        cmd = item.command
        if cmd == MavCmd.DO_CHANGE_SPEED:
            pending.extend(speed_commands(item, speeds, airspeed_range_mps))
            continue
        if cmd == MavCmd.NAV_RETURN_TO_LAUNCH:
            rtl = True
            break
        if cmd not in FLYABLE:
            continue
        if item.frame in AMSL_FRAMES:
            alt = item.alt_m
        elif item.frame in RELATIVE_FRAMES:
            alt = home_alt_msl_m + item.alt_m
        else:
            continue  # terrain frames: no terrain model here
        e, n = to_local(item.lat_deg, item.lon_deg, alt)
        radius = item.param2 if cmd == MavCmd.NAV_WAYPOINT and item.param2 > 0 else None
        points.append(
            RoutePoint(
                east_m=e,
                north_m=n,
                alt_msl_m=alt,
                speeds=tuple(pending),
                acceptance_radius_m=radius,
                tag=tag(item),
            )
        )
        tags.append(tag(item))
        pending = []
        if cmd == MavCmd.NAV_LOITER_UNLIM:
            break
    return Route(points=tuple(points), tags=tuple(tags), ends_with_rtl=rtl)


LEG_WAYPOINT_INDEX = 1
"""Index of the waypoint in :func:`leg_mission` (after its speed item)."""


def leg_mission(end: tuple[float, float, float], speed_mps: float) -> Mission:
    """A scenario's operator mission: fly to ``end`` (lat, lon, alt AMSL) at ``speed_mps``
    ground speed; the waypoint is item :data:`LEG_WAYPOINT_INDEX`."""
    return Mission.of(
        [
            change_speed_item(SPEED_TYPE_GROUND_SPEED, speed_mps),
            MissionItem(
                seq=1,
                command=MavCmd.NAV_WAYPOINT,
                frame=MavFrame.GLOBAL_INT,
                lat_deg=float(end[0]),
                lon_deg=float(end[1]),
                alt_m=float(end[2]),
            ),
        ]
    )
