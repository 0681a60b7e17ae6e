"""The airframe the autopilot flies: its airspeeds and climb/sink limits, and how its
autopilot holds altitude between waypoints. Pure values; the numbers come from the
autopilot's own parameters when they can be read (the daemon reads them at start through
the mission adapter), else from the ``airframe:`` section of the config.

How each autopilot flies the vertical profile between two waypoints (their sources,
ArduPilot 4.7 and PX4 main; see ``sitl/RESULTS.md`` for what SITL showed):

* **ArduPlane** slopes its altitude target along the leg, from the previous waypoint (or
  from where the aircraft is, after a new current item: ``setup_alt_slope``); TECS
  follows it within ``TECS_CLMB_MAX`` / ``TECS_SINK_MAX``.
* **PX4** fixed-wing *captures* on the first leg after an upload, a MISSION_SET_CURRENT
  or a mode change (it has no previous setpoint then): the altitude setpoint is the
  waypoint's at once and it climbs or sinks at its auto-mode rates (``FW_T_CLMB_R_SP`` /
  ``FW_T_SINK_R_SP``, each capped by ``FW_T_CLMB_MAX`` / ``FW_T_SINK_MAX``) until it holds
  it: a knee, not a slope. From waypoint to waypoint after that it slopes.

Wind: the autopilot flies airspeed; the ground velocity is the air velocity plus the wind.
:func:`ground_speed_mps` and :func:`airspeed_for_mps` solve the wind triangle both ways.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Annotated, Literal

from sepassured.model import frozen
from sepassured.model.missions import Flavour
from sepassured.schema import LENGTH, SPEED, VERTICAL_SPEED, FieldError, Meta, check

VerticalGuidance = Literal["slope", "capture"]

THRUST_LIMITED_RATIO = 0.97
"""Holding under 97 % of the commanded airspeed, the aircraft is taken to be at its
thrust limit (PX4's SIH plane: 13.7 m/s against its 15 trim): no faster leg is planned,
and a faster command is expected to be held at that ceiling (the airspeed measurement's
own noise is about 1 %)."""


@frozen
class AirframeConfig:
    """The ``airframe:`` section: used when the autopilot's parameters cannot be read (and
    for what no parameter says). Defaults: a small fixed-wing (the paper's 29 kt cruise)."""

    cruise_airspeed_mps: Annotated[float, Meta(gt=0), SPEED("29 kt")] = 15.0
    """The autopilot's default cruise airspeed (29 kt)."""
    min_airspeed_mps: Annotated[float, Meta(gt=0), SPEED("20 kt")] = 10.0
    """Never command less (a stall margin above the airframe's stall speed)."""
    max_airspeed_mps: Annotated[float, Meta(gt=0), SPEED("50 kt")] = 25.0
    """Never command more."""
    max_climb_mps: Annotated[float, Meta(gt=0), VERTICAL_SPEED("1000 ft/min")] = 5.0
    """The autopilot's climb rate limit (ArduPlane TECS_CLMB_MAX, PX4 FW_T_CLMB_MAX: 5)."""
    max_sink_mps: Annotated[float, Meta(gt=0), VERTICAL_SPEED("1000 ft/min")] = 5.0
    """The autopilot's sink rate limit (ArduPlane TECS_SINK_MAX, PX4 FW_T_SINK_MAX: 5)."""
    waypoint_radius_m: Annotated[float, Meta(gt=0), LENGTH("50 m")] = 50.0
    """Waypoint acceptance radius (ArduPlane WP_RADIUS, PX4 NAV_ACC_RAD): avoidance
    waypoints are kept at least twice this far apart where that is no less safe."""
    read_parameters: bool = True
    """Read the airspeeds and climb/sink limits from the autopilot at start."""

    def __post_init__(self) -> None:
        check(self, "airframe")
        if not self.min_airspeed_mps <= self.cruise_airspeed_mps <= self.max_airspeed_mps:
            raise FieldError(
                "airframe",
                "cruise_airspeed_mps",
                "expected min_airspeed <= cruise_airspeed <= max_airspeed, got "
                f"{self.min_airspeed_mps:g} / {self.cruise_airspeed_mps:g} / "
                f"{self.max_airspeed_mps:g} m/s",
            )


@frozen
class Airframe:
    """What the guardian knows of the aircraft it guards."""

    cruise_airspeed_mps: float
    min_airspeed_mps: float
    max_airspeed_mps: float
    max_climb_mps: float
    max_sink_mps: float
    waypoint_radius_m: float = 50.0
    vertical: VerticalGuidance = "slope"
    """How the autopilot flies the altitude between waypoints (module docstring):
    ``capture`` on the first leg after a new current item (PX4), ``slope`` otherwise."""
    source: str = "config"
    """Where the numbers came from, for the log: ``config`` or the parameters read."""

    def clamp_airspeed(self, airspeed_mps: float) -> float:
        return min(max(airspeed_mps, self.min_airspeed_mps), self.max_airspeed_mps)


VERTICAL_GUIDANCE: dict[Flavour, VerticalGuidance] = {"ardupilot": "slope", "px4": "capture"}

PARAMETERS: dict[Flavour, dict[str, tuple[tuple[str, float], ...]]] = {
    "ardupilot": {
        "cruise_airspeed_mps": (("AIRSPEED_CRUISE", 1.0), ("TRIM_ARSPD_CM", 0.01)),
        "min_airspeed_mps": (("AIRSPEED_MIN", 1.0), ("ARSPD_FBW_MIN", 1.0)),
        "max_airspeed_mps": (("AIRSPEED_MAX", 1.0), ("ARSPD_FBW_MAX", 1.0)),
        "max_climb_mps": (("TECS_CLMB_MAX", 1.0),),
        "max_sink_mps": (("TECS_SINK_MAX", 1.0),),
        "waypoint_radius_m": (("WP_RADIUS", 1.0),),
    },
    "px4": {
        "cruise_airspeed_mps": (("FW_AIRSPD_TRIM", 1.0),),
        "min_airspeed_mps": (("FW_AIRSPD_MIN", 1.0),),
        "max_airspeed_mps": (("FW_AIRSPD_MAX", 1.0),),
        "max_climb_mps": (("FW_T_CLMB_R_SP", 1.0), ("FW_T_CLMB_MAX", 1.0)),
        "max_sink_mps": (("FW_T_SINK_R_SP", 1.0), ("FW_T_SINK_MAX", 1.0)),
        "waypoint_radius_m": (("NAV_ACC_RAD", 1.0),),
    },
}
"""Airframe field -> the autopilot parameters that say it, first found wins, with the
factor to m/s. ArduPlane 4.5 renamed TRIM_ARSPD_CM (cm/s) to AIRSPEED_CRUISE and
ARSPD_FBW_MIN/MAX to AIRSPEED_MIN/MAX; current PX4 climbs and sinks in auto modes at
FW_T_CLMB_R_SP / FW_T_SINK_R_SP (older releases: FW_T_CLMB_MAX / FW_T_SINK_MAX)."""
CAPS: dict[Flavour, dict[str, str]] = {
    "px4": {"max_climb_mps": "FW_T_CLMB_MAX", "max_sink_mps": "FW_T_SINK_MAX"},
}
"""A rate setpoint is capped by the autopilot's own maximum (PX4's TECS)."""


def parameter_names(flavour: Flavour) -> tuple[str, ...]:
    """Every parameter :func:`airframe_for` may use on ``flavour``."""
    return tuple(name for group in parameter_groups(flavour) for name in group)


def parameter_groups(flavour: Flavour) -> tuple[tuple[str, ...], ...]:
    """For each airframe value, the parameters that may say it, first choice first (and
    the caps on them, each a group of its own)."""
    groups = tuple(tuple(name for name, _ in names) for names in PARAMETERS[flavour].values())
    return groups + tuple((cap,) for cap in CAPS.get(flavour, {}).values())


def airframe_for(
    flavour: Flavour, config: AirframeConfig, parameters: Mapping[str, float] | None = None
) -> Airframe:
    """The airframe from the autopilot's ``parameters`` (name -> value as read), each value
    that is missing or implausible taken from ``config``."""
    values = {
        "cruise_airspeed_mps": config.cruise_airspeed_mps,
        "min_airspeed_mps": config.min_airspeed_mps,
        "max_airspeed_mps": config.max_airspeed_mps,
        "max_climb_mps": config.max_climb_mps,
        "max_sink_mps": config.max_sink_mps,
        "waypoint_radius_m": config.waypoint_radius_m,
    }
    used: list[str] = []
    for field_name, names in PARAMETERS[flavour].items():
        for name, factor in names:
            raw = (parameters or {}).get(name)
            if raw is None or not math.isfinite(raw) or raw * factor <= 0:
                continue
            values[field_name] = raw * factor
            used.append(name)
            break
    for field_name, cap in CAPS.get(flavour, {}).items():
        raw = (parameters or {}).get(cap)
        if raw is not None and math.isfinite(raw) and raw > 0:
            values[field_name] = min(values[field_name], raw)
    lo, hi = values["min_airspeed_mps"], values["max_airspeed_mps"]
    if lo > hi:  # inconsistent parameters: the configured envelope instead
        lo, hi = config.min_airspeed_mps, config.max_airspeed_mps
    cruise = min(max(values["cruise_airspeed_mps"], lo), hi)
    return Airframe(
        cruise_airspeed_mps=cruise,
        min_airspeed_mps=lo,
        max_airspeed_mps=hi,
        max_climb_mps=values["max_climb_mps"],
        max_sink_mps=values["max_sink_mps"],
        waypoint_radius_m=values["waypoint_radius_m"],
        vertical=VERTICAL_GUIDANCE[flavour],
        source="parameters " + ", ".join(used) if used else "config",
    )


# --------------------------------------------------------------------------- wind triangle


def ground_speed_mps(
    airspeed_mps: float, course_rad: float, wind_en_mps: tuple[float, float]
) -> float:
    """Ground speed along ``course_rad`` (clockwise from north) flying ``airspeed_mps`` in
    the horizontal wind ``wind_en_mps`` (east, north: where it blows to). 0 when the wind
    is stronger than the airspeed across the course (the course cannot be held)."""
    ce, cn = math.sin(course_rad), math.cos(course_rad)
    we, wn = wind_en_mps
    along = we * ce + wn * cn
    cross = -we * cn + wn * ce
    if abs(cross) >= airspeed_mps:
        return 0.0
    return max(0.0, along + math.sqrt(airspeed_mps**2 - cross**2))


def airspeed_for_mps(ground_en_mps: tuple[float, float], wind_en_mps: tuple[float, float]) -> float:
    """The airspeed that gives the ground velocity ``ground_en_mps`` in the wind."""
    return math.hypot(ground_en_mps[0] - wind_en_mps[0], ground_en_mps[1] - wind_en_mps[1])
