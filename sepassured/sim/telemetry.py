"""What the simulated autopilot streams, as codec events (pure; the wiring encodes them
with :meth:`sepassured.mavlink.codec.MavCodec.encode`).

Per flavour, as the real ones send it: HEARTBEAT with MAV_AUTOPILOT and the flavour's
custom mode; MISSION_CURRENT.total without ArduPilot's home, and its ``mission_id``
only from PX4; VFR_HUD on both; the wind estimate as ArduPilot's WIND (where it blows
*from*, ``atan2(-wind_east, -wind_north)`` in degrees, the speed, the vertical
component) or PX4's WIND_COV (the north/east velocity of the air), through the codec's
:class:`~sepassured.model.events.WindEstimate`.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.mavlink.modes import AUTOPILOT_OF_FLAVOUR, FlightMode, custom_mode
from sepassured.model.events import (
    GlobalPosition,
    GnssFix,
    GnssFixType,
    Heartbeat,
    HomePosition,
    VfrHud,
    WindEstimate,
)
from sepassured.model.missions import Flavour
from sepassured.sim.aircraft import AircraftState

GPS_EPH = 0.8
"""HDOP the simulated receiver reports."""
GPS_EPV = 1.2
GPS_SATELLITES = 14
CRUISE_THROTTLE_PCT = 50
"""VFR_HUD throttle when flying (the simulated airframe has no engine model)."""

_AUTO_MODES = (FlightMode.AUTO, FlightMode.RTL, FlightMode.LOITER)


def heartbeat(flavour: Flavour, mode: FlightMode, armed: bool) -> Heartbeat:
    base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
    if mode in _AUTO_MODES:
        base |= mav.MAV_MODE_FLAG_AUTO_ENABLED | mav.MAV_MODE_FLAG_GUIDED_ENABLED
    else:
        base |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    if armed:
        base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
    return Heartbeat(
        vehicle_type=mav.MAV_TYPE_FIXED_WING,
        autopilot=AUTOPILOT_OF_FLAVOUR[flavour],
        base_mode=base,
        custom_mode=custom_mode(flavour, mode),
        system_status=mav.MAV_STATE_ACTIVE if armed else mav.MAV_STATE_STANDBY,
    )


def position(
    s: AircraftState, lat_deg: float, lon_deg: float, home_alt_msl_m: float, boot_ms: int
) -> GlobalPosition:
    return GlobalPosition(
        time_boot_ms=boot_ms & 0xFFFFFFFF,
        lat_deg=lat_deg,
        lon_deg=lon_deg,
        alt_msl_m=s.alt_msl_m,
        relative_alt_m=s.alt_msl_m - home_alt_msl_m,
        velocity_ned_mps=(
            _wire_velocity(s.ground_north_mps),
            _wire_velocity(s.ground_east_mps),
            _wire_velocity(-s.climb_mps),
        ),
        heading_deg=s.heading_deg,
    )


def _wire_velocity(v_mps: float) -> float:
    """A velocity component the wire's int16 cm/s can hold."""
    return max(-327.68, min(327.67, v_mps))


def gps(s: AircraftState, lat_deg: float, lon_deg: float) -> GnssFix:
    return GnssFix(
        fix_type=GnssFixType.FIX_3D,
        satellites_visible=GPS_SATELLITES,
        lat_deg=lat_deg,
        lon_deg=lon_deg,
        alt_msl_m=s.alt_msl_m,
        eph=GPS_EPH,
        epv=GPS_EPV,
        ground_speed_mps=min(655.34, s.ground_speed_mps),
        course_deg=s.course_deg,
    )


def home(lat_deg: float, lon_deg: float, alt_msl_m: float) -> HomePosition:
    return HomePosition(lat_deg=lat_deg, lon_deg=lon_deg, alt_msl_m=alt_msl_m)


def vfr_hud(s: AircraftState, armed: bool, eas2tas: float = 1.0) -> VfrHud:
    """VFR_HUD: the airspeed as the autopilot measures it (equivalent: the true airspeed
    over ``eas2tas``)."""
    flying = armed and not s.on_ground
    return VfrHud(
        airspeed_mps=s.airspeed_mps / eas2tas,
        groundspeed_mps=s.ground_speed_mps,
        heading_deg=s.heading_deg,
        throttle_pct=CRUISE_THROTTLE_PCT if flying else 0,
        alt_msl_m=s.alt_msl_m,
        climb_mps=s.climb_mps,
    )


def wind(flavour: Flavour, wind_enu_mps: tuple[float, float, float]) -> WindEstimate:
    """The autopilot's wind estimate (the true wind: the simulated estimator is perfect),
    as ArduPilot's WIND or PX4's WIND_COV."""
    east, north, up = wind_enu_mps
    return WindEstimate(
        wind_ned_mps=(north, east, -up), source="WIND" if flavour == "ardupilot" else "WIND_COV"
    )


def wind_from(speed_mps: float, from_deg: float) -> tuple[float, float, float]:
    """The ENU wind vector (where the air moves *to*) of a wind of ``speed_mps`` blowing
    from ``from_deg`` (degrees clockwise from north, as a forecast gives it)."""
    if not (math.isfinite(speed_mps) and math.isfinite(from_deg)) or speed_mps < 0:
        raise ValueError(f"wind: expected a speed >= 0 and a direction, got {speed_mps}@{from_deg}")
    to = math.radians(from_deg + 180.0)
    return (speed_mps * math.sin(to), speed_mps * math.cos(to), 0.0)
