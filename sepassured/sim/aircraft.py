"""A simulated fixed-wing aircraft: pure, time-stepped, no I/O and no clock.

Frame
-----
Horizontal position is local **ENU** east/north in metres on the tangent plane of a
fixed origin (the autopilot uses its home); altitude is **above mean sea level**
(``alt_msl_m``), not ENU up, so an aircraft holding altitude keeps a constant
``alt_msl_m`` however far it flies (the same convention as :mod:`sepassured.geo`'s path
frame). Headings and courses are degrees clockwise from true north, in [0, 360).
Converting to and from latitude/longitude is the caller's job
(:mod:`sepassured.sim.autopilot` does it with pymap3d).

Model
-----
* Airspeed follows the commanded airspeed (or the airspeed that gives a commanded
  ground speed in the wind) at ``accel_mps2``, within ``[min, max]_airspeed_mps``.
* Lateral: bank-limited coordinated turns, turn rate ``g tan(bank) / V``, bank moving
  toward the commanded bank at ``roll_rate_dps``, never beyond ``max_bank_deg``.
* Vertical: climb rate follows the command with time constant ``climb_tau_s``, within
  ``max_climb_mps`` / ``max_sink_mps`` *and* the flight-path-angle limits
  (``|climb| <= V sin(max_*_fpa_deg)``).
* Wind: a constant ENU vector in m/s; ground velocity = air velocity + wind.

Guidance (what an autopilot's navigation layer does)
----------------------------------------------------
``fly_route(points, index)`` flies waypoint by waypoint: the aircraft follows the
*straight line* from the previous waypoint to the next (vector-field line following,
so the legs are the straight lines a planner drew, not curved homing). A waypoint is
reached when the aircraft is within its acceptance radius or has passed the line through
the waypoint square to the leg (fixed-wing autopilots do the same, so a missed waypoint
never makes the aircraft circle back). After the last waypoint the aircraft loiters
around it. ``loiter(...)`` circles a point clockwise; ``hold_heading(...)`` flies
straight and level.

How the altitude changes along a leg, how fast, and what a speed command means are the
autopilot's choices: :class:`sepassured.sim.navigation.Navigation` and
:class:`~sepassured.sim.navigation.SpeedCommand` (the ``RoutePoint.speeds`` are commanded
when that waypoint becomes the target, which is how a DO_CHANGE_SPEED item before a
waypoint acts). Every airspeed target is clamped to ``[min, max]_airspeed_mps``.

``step(dt_s)`` integrates with sub-steps of at most ``MAX_SUBSTEP_S``, so any caller step
(10 Hz or 1 Hz) is stable; one sub-step is a few microseconds of plain float math.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence

from sepassured.model import frozen
from sepassured.sim.navigation import (
    AltitudeGuidance,
    Navigation,
    SpeedCommand,
    SpeedKind,
    finite_or_raise,
)

G_MPS2 = 9.80665
"""Standard gravity."""

MAX_SUBSTEP_S = 0.2
"""Longest internal integration step. At 35 m/s and 13 deg/s of turn one sub-step moves
7 m and turns 2.6 degrees, so Euler integration stays well inside a metre per turn."""

HEADING_GAIN_PER_S = 0.8
"""Turn rate commanded per radian of heading error (before the bank limit). With the roll
rate limit below this settles a heading change without overshoot."""

ALTITUDE_GAIN_PER_S = 0.25
"""Climb rate commanded per metre of altitude error (a 4 s altitude time constant), on
top of the leg's own slope."""

LINE_APPROACH_DEG = 60.0
"""Largest angle at which the line-following guidance approaches a leg from far off it."""

LINE_GAIN_PER_M = 1.0 / 60.0
"""Cross-track gain: at 60 m off the line the approach angle is half of the maximum."""

ORBIT_GAIN = 3.0
"""Radial gain of the loiter guidance, per loiter radius of radial error."""

HOLD_DISTANCE_MIN_M = 1.0
"""Shortest leg remainder the first-order hold slopes over: keeps the slope finite on a
leg no longer than the acceptance radius."""

__all__ = [
    "G_MPS2",
    "Aircraft",
    "AircraftLimits",
    "AircraftState",
    "AltitudeGuidance",
    "Guidance",
    "Navigation",
    "RoutePoint",
    "SpeedCommand",
    "SpeedKind",
]


def _deg360(angle_rad: float) -> float:
    deg = math.degrees(angle_rad) % 360.0
    return 0.0 if deg >= 360.0 else deg


def _wrap_pi(angle_rad: float) -> float:
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


_finite = finite_or_raise


@frozen
class AircraftLimits:
    """Performance limits of the simulated aircraft. Defaults: a small fixed-wing UAS."""

    cruise_airspeed_mps: float = 25.0
    """Airspeed flown until a speed change says otherwise."""
    min_airspeed_mps: float = 15.0
    """No commanded speed goes below this (a margin above stall)."""
    max_airspeed_mps: float = 35.0
    """No commanded speed goes above this."""
    accel_mps2: float = 1.0
    """Airspeed change rate (thrust-limited acceleration and drag-limited slowing)."""
    max_bank_deg: float = 30.0
    """Bank limit of coordinated turns: at 25 m/s that is a 110 m turn radius, 13 deg/s."""
    roll_rate_dps: float = 30.0
    """How fast the bank angle can change."""
    max_climb_mps: float = 5.0
    """Best climb rate."""
    max_sink_mps: float = 5.0
    """Largest descent rate."""
    max_climb_fpa_deg: float = 8.0
    """Largest flight-path angle up (the planner's default ``max_climb_deg``)."""
    max_descent_fpa_deg: float = 8.0
    """Largest flight-path angle down."""
    climb_tau_s: float = 1.0
    """Time constant of the climb-rate response."""
    acceptance_radius_m: float = 30.0
    """Waypoint acceptance radius when a waypoint gives none."""
    loiter_radius_m: float = 80.0
    """Radius of loiter circles when none is given."""
    thrust_airspeed_mps: float | None = None
    """The fastest airspeed the engine gives in level flight, whatever is commanded (None:
    any inside the limits). PX4's SIH airplane at full throttle: 13.7 m/s against its
    15 m/s FW_AIRSPD_TRIM."""
    eas2tas: float = 1.0
    """True airspeed flown per unit of the (equivalent) airspeed commanded and reported:
    the thinner air aloft. ArduPlane SITL at 704 m AMSL: told and reporting 22.0 m/s, it
    flew 23.5 m/s over the ground in still air (1.068)."""

    def __post_init__(self) -> None:
        for name in (
            "cruise_airspeed_mps",
            "min_airspeed_mps",
            "max_airspeed_mps",
            "accel_mps2",
            "max_bank_deg",
            "roll_rate_dps",
            "max_climb_mps",
            "max_sink_mps",
            "max_climb_fpa_deg",
            "max_descent_fpa_deg",
            "climb_tau_s",
            "acceptance_radius_m",
            "loiter_radius_m",
            "eas2tas",
        ):
            value = getattr(self, name)
            _finite(name, value)
            if value <= 0:
                raise ValueError(f"aircraft: {name}: expected > 0, got {value}")
        if not self.min_airspeed_mps <= self.cruise_airspeed_mps <= self.max_airspeed_mps:
            raise ValueError(
                "aircraft: expected min_airspeed_mps <= cruise_airspeed_mps <= max_airspeed_mps, "
                f"got {self.min_airspeed_mps}, {self.cruise_airspeed_mps}, {self.max_airspeed_mps}"
            )
        thrust = self.thrust_airspeed_mps
        if thrust is not None and not (math.isfinite(thrust) and thrust > 0):
            raise ValueError(f"aircraft: thrust_airspeed_mps: expected > 0, got {thrust}")
        for name in ("max_bank_deg", "max_climb_fpa_deg", "max_descent_fpa_deg"):
            if getattr(self, name) >= 90:
                raise ValueError(f"aircraft: {name}: expected an angle below 90 degrees")

    def turn_radius_m(self, airspeed_mps: float | None = None) -> float:
        """Radius of a turn at the bank limit at ``airspeed_mps`` (default: cruise)."""
        v = self.cruise_airspeed_mps if airspeed_mps is None else airspeed_mps
        return v * v / (G_MPS2 * math.tan(math.radians(self.max_bank_deg)))


@frozen
class AircraftState:
    """A snapshot of the aircraft. ``ground_*`` are the ground velocity (air + wind)."""

    time_s: float
    east_m: float
    north_m: float
    alt_msl_m: float
    heading_deg: float
    airspeed_mps: float
    bank_deg: float = 0.0
    climb_mps: float = 0.0
    ground_east_mps: float = 0.0
    ground_north_mps: float = 0.0
    on_ground: bool = False

    def __post_init__(self) -> None:
        _finite(
            "state",
            self.time_s,
            self.east_m,
            self.north_m,
            self.alt_msl_m,
            self.heading_deg,
            self.airspeed_mps,
            self.bank_deg,
            self.climb_mps,
            self.ground_east_mps,
            self.ground_north_mps,
        )
        if self.airspeed_mps < 0:
            raise ValueError(f"aircraft: airspeed_mps: expected >= 0, got {self.airspeed_mps}")

    @property
    def ground_speed_mps(self) -> float:
        return math.hypot(self.ground_east_mps, self.ground_north_mps)

    @property
    def course_deg(self) -> float:
        """Course over ground (the heading when there is no ground speed)."""
        if self.ground_speed_mps < 1e-6:
            return self.heading_deg % 360.0
        return math.degrees(math.atan2(self.ground_east_mps, self.ground_north_mps)) % 360.0

    @property
    def flight_path_angle_deg(self) -> float:
        """Climb angle relative to the air (what the flight-path-angle limits bound)."""
        if self.airspeed_mps <= 0:
            return 0.0
        return math.degrees(math.asin(max(-1.0, min(1.0, self.climb_mps / self.airspeed_mps))))


@frozen
class RoutePoint:
    """One waypoint of a route in the aircraft's frame.

    ``speeds`` are commanded, in order, when this point becomes the target.
    ``acceptance_radius_m`` overrides the aircraft's default. ``tag`` is the caller's (the
    mission seq)."""

    east_m: float
    north_m: float
    alt_msl_m: float
    speeds: tuple[SpeedCommand, ...] = ()
    acceptance_radius_m: float | None = None
    tag: int = -1

    def __post_init__(self) -> None:
        _finite("route point", self.east_m, self.north_m, self.alt_msl_m)
        if self.acceptance_radius_m is not None:
            _finite("route point acceptance radius", self.acceptance_radius_m)
            if self.acceptance_radius_m <= 0:
                raise ValueError("aircraft: route point acceptance radius: expected > 0")


class Guidance(enum.Enum):
    """What the navigation layer is doing."""

    ROUTE = "route"
    LOITER = "loiter"
    HEADING = "heading"


class Aircraft:
    """The mutable simulated aircraft. See the module docstring for the model.

    >>> ac = Aircraft(AircraftState(time_s=0, east_m=0, north_m=0, alt_msl_m=500,
    ...                             heading_deg=0, airspeed_mps=25))
    >>> ac.fly_route([RoutePoint(east_m=0, north_m=2000, alt_msl_m=520)])
    >>> for _ in range(100):
    ...     ac.step(1.0)
    >>> ac.reached_tags()
    [-1]
    """

    __slots__ = (
        "_alt",
        "_alt_target",
        "_bank",
        "_climb",
        "_e",
        "_heading",
        "_heading_target",
        "_leg_from",
        "_leg_from_here",
        "_loiter_center",
        "_loiter_radius",
        "_min_ground_mps",
        "_mode",
        "_n",
        "_on_ground",
        "_reached",
        "_route",
        "_route_index",
        "_speed_cmd",
        "_speed_is_ground",
        "_t",
        "_v",
        "_wind_e",
        "_wind_n",
        "_wind_u",
        "limits",
        "navigation",
    )

    def __init__(
        self,
        state: AircraftState,
        limits: AircraftLimits | None = None,
        *,
        wind_enu_mps: tuple[float, float, float] = (0.0, 0.0, 0.0),
        navigation: Navigation | None = None,
    ) -> None:
        self.limits = limits or AircraftLimits()
        """The airframe (replace it to change a limit in flight, as a PARAM_SET does)."""
        self.navigation = navigation or Navigation()
        self._t = state.time_s
        self._e = state.east_m
        self._n = state.north_m
        self._alt = state.alt_msl_m
        self._heading = math.radians(state.heading_deg)
        self._v = state.airspeed_mps
        self._bank = math.radians(state.bank_deg)
        self._climb = state.climb_mps
        self._on_ground = state.on_ground
        self._speed_cmd: float | None = None
        """The commanded airspeed (or ground speed); None: the cruise airspeed."""
        self._speed_is_ground = False
        self._min_ground_mps = 0.0
        self._route: tuple[RoutePoint, ...] = ()
        self._route_index = 0
        self._leg_from = (self._e, self._n, self._alt)
        self._leg_from_here = True
        self._reached: list[int] = []
        self._loiter_center = (self._e, self._n)
        self._loiter_radius = self.limits.loiter_radius_m
        self._alt_target = self._alt
        self._heading_target = self._heading
        self._mode = Guidance.HEADING
        self.set_wind(wind_enu_mps)

    # ------------------------------------------------------------------ commands

    def set_wind(self, wind_enu_mps: tuple[float, float, float]) -> None:
        """Set the constant wind (ENU, m/s, the direction the air moves *to*)."""
        we, wn, wu = (float(v) for v in wind_enu_mps)
        _finite("wind", we, wn, wu)
        self._wind_e, self._wind_n, self._wind_u = we, wn, wu

    def set_speed(self, speed_mps: float, *, ground: bool = False) -> None:
        """Command an airspeed (or a ground speed when ``ground``), clamped to the limits."""
        self.command_speed(
            SpeedCommand(
                kind=SpeedKind.GROUND if ground else SpeedKind.AIRSPEED, speed_mps=speed_mps
            )
        )

    def command_speed(self, command: SpeedCommand) -> None:
        """Apply one speed command (see the module docstring)."""
        if command.kind is SpeedKind.MIN_GROUND:
            self._min_ground_mps = max(0.0, command.speed_mps)
        elif command.kind is SpeedKind.DEFAULT:
            self._speed_cmd = None
            self._speed_is_ground = False
        else:
            self._speed_cmd = command.speed_mps
            self._speed_is_ground = command.kind is SpeedKind.GROUND

    def launch(self) -> None:
        """Leave the ground: a catapult launch at the commanded airspeed."""
        if self._on_ground:
            self._on_ground = False
            self._v = max(self._v, min(self.commanded_speed_mps, self.limits.max_airspeed_mps))
            self._v = max(self._v, self.limits.min_airspeed_mps)

    def fly_route(self, points: Sequence[RoutePoint], index: int = 0) -> None:
        """Fly ``points`` from ``points[index]`` on; the first leg starts where the aircraft is."""
        route = tuple(points)
        if not route:
            raise ValueError("aircraft: fly_route: expected at least one route point")
        if not 0 <= index < len(route):
            raise ValueError(f"aircraft: fly_route: index {index} outside 0..{len(route) - 1}")
        self._route = route
        self._mode = Guidance.ROUTE
        self._start_leg(index, from_here=True)

    def continue_route(self, points: Sequence[RoutePoint], index: int) -> None:
        """Replace the route but keep flying the leg in progress: ``points[index]`` is the
        point being flown to (ArduPilot keeps its loaded navigation command when a new
        mission is uploaded). Without a route in progress this is :meth:`fly_route`."""
        route = tuple(points)
        if self._mode is not Guidance.ROUTE or not self._route:
            self.fly_route(route, index)
            return
        if not 0 <= index < len(route):
            raise ValueError(f"aircraft: continue_route: index {index} outside 0..{len(route) - 1}")
        self._route = route
        self._route_index = index

    def set_route_index(self, index: int) -> None:
        """Go to ``route[index]`` now, on the straight line from where the aircraft is."""
        if not self._route:
            raise ValueError("aircraft: set_route_index: no route")
        if not 0 <= index < len(self._route):
            raise ValueError(
                f"aircraft: set_route_index: index {index} outside 0..{len(self._route) - 1}"
            )
        self._mode = Guidance.ROUTE
        self._start_leg(index, from_here=True)

    def loiter(
        self,
        east_m: float | None = None,
        north_m: float | None = None,
        alt_msl_m: float | None = None,
        radius_m: float | None = None,
    ) -> None:
        """Circle clockwise around a point (default: here, at the current altitude)."""
        self._mode = Guidance.LOITER
        self._loiter_center = (
            self._e if east_m is None else float(east_m),
            self._n if north_m is None else float(north_m),
        )
        self._alt_target = self._alt if alt_msl_m is None else float(alt_msl_m)
        self._loiter_radius = self.limits.loiter_radius_m if radius_m is None else float(radius_m)
        _finite("loiter", *self._loiter_center, self._alt_target, self._loiter_radius)
        if self._loiter_radius <= 0:
            raise ValueError("aircraft: loiter radius: expected > 0")

    def hold_heading(
        self, heading_deg: float | None = None, alt_msl_m: float | None = None
    ) -> None:
        """Fly straight at a heading and altitude (default: the current ones)."""
        self._mode = Guidance.HEADING
        if heading_deg is not None:
            _finite("heading", heading_deg)
            self._heading_target = math.radians(heading_deg)
        else:
            self._heading_target = self._heading
        self._alt_target = self._alt if alt_msl_m is None else float(alt_msl_m)

    # ------------------------------------------------------------------ queries

    @property
    def time_s(self) -> float:
        return self._t

    @property
    def guidance(self) -> Guidance:
        return self._mode

    @property
    def route(self) -> tuple[RoutePoint, ...]:
        return self._route

    @property
    def route_index(self) -> int:
        """Index of the route point being flown to (meaningful in ROUTE guidance)."""
        return self._route_index

    @property
    def on_ground(self) -> bool:
        return self._on_ground

    @property
    def commanded_speed_mps(self) -> float:
        """The commanded airspeed (or ground speed), the cruise airspeed by default."""
        return self.limits.cruise_airspeed_mps if self._speed_cmd is None else self._speed_cmd

    @property
    def speed_is_ground(self) -> bool:
        """Whether ``commanded_speed_mps`` is a ground speed."""
        return self._speed_is_ground

    @property
    def min_ground_speed_mps(self) -> float:
        """The minimum ground speed in force (0: none)."""
        return self._min_ground_mps

    def reached_tags(self) -> list[int]:
        """Tags of the route points reached since the last call, in order (then cleared)."""
        out, self._reached = self._reached, []
        return out

    @property
    def state(self) -> AircraftState:
        ge, gn = self._ground_velocity()
        return AircraftState(
            time_s=self._t,
            east_m=self._e,
            north_m=self._n,
            alt_msl_m=self._alt,
            heading_deg=_deg360(self._heading),
            airspeed_mps=self._v,
            bank_deg=math.degrees(self._bank),
            climb_mps=self._climb,
            ground_east_mps=ge,
            ground_north_mps=gn,
            on_ground=self._on_ground,
        )

    # ------------------------------------------------------------------ stepping

    def step(self, dt_s: float) -> None:
        """Advance the simulation by ``dt_s`` seconds (any positive step; sub-stepped)."""
        if not dt_s > 0 or not math.isfinite(dt_s):
            raise ValueError(f"aircraft: step: expected a positive finite dt, got {dt_s!r}")
        if self._on_ground:
            self._t += dt_s
            return
        n = max(1, math.ceil(dt_s / MAX_SUBSTEP_S - 1e-9))
        h = dt_s / n
        for _ in range(n):
            self._substep(h)

    def _ground_velocity(self) -> tuple[float, float]:
        if self._on_ground:
            return 0.0, 0.0
        if self._v <= 0:
            return self._wind_e, self._wind_n
        sin_gamma = max(-1.0, min(1.0, self._climb / self._v))
        horizontal = self._v * math.sqrt(1.0 - sin_gamma * sin_gamma)
        return (
            horizontal * math.sin(self._heading) + self._wind_e,
            horizontal * math.cos(self._heading) + self._wind_n,
        )

    def _start_leg(self, index: int, *, from_here: bool) -> None:
        self._route_index = index
        point = self._route[index]
        self._leg_from_here = from_here
        if from_here:
            self._leg_from = (self._e, self._n, self._alt)
        for command in point.speeds:
            self.command_speed(command)

    def _advance(self) -> None:
        point = self._route[self._route_index]
        self._reached.append(point.tag)
        if self._route_index + 1 < len(self._route):
            self._leg_from = (point.east_m, point.north_m, point.alt_msl_m)
            self._start_leg(self._route_index + 1, from_here=False)
        else:
            self.loiter(point.east_m, point.north_m, point.alt_msl_m)

    def _route_guidance(self) -> tuple[float, float, float]:
        """Desired course (rad), target altitude and altitude-slope feed-forward (m/m)."""
        point = self._route[self._route_index]
        ae, an, aalt = self._leg_from
        be, bn = point.east_m, point.north_m
        de, dn = be - ae, bn - an
        length = math.hypot(de, dn)
        radius = point.acceptance_radius_m or self.limits.acceptance_radius_m
        to_e, to_n = be - self._e, bn - self._n
        if length < 1e-6:
            # A degenerate leg: fly straight to the point.
            if math.hypot(to_e, to_n) <= radius:
                self._advance()
                return self._guidance_for_mode()
            return math.atan2(to_e, to_n), point.alt_msl_m, 0.0
        ue, un = de / length, dn / length
        along = (self._e - ae) * ue + (self._n - an) * un
        if math.hypot(to_e, to_n) <= radius or along >= length:
            self._advance()
            return self._guidance_for_mode()
        cross = (self._e - ae) * un - (self._n - an) * ue  # > 0: right of the leg
        course = math.atan2(ue, un) - math.radians(LINE_APPROACH_DEG) * (2.0 / math.pi) * math.atan(
            LINE_GAIN_PER_M * cross
        )
        rise = point.alt_msl_m - aalt
        nav = self.navigation
        if (
            nav.altitude is AltitudeGuidance.CAPTURE
            or (nav.altitude is AltitudeGuidance.CAPTURE_FIRST and self._leg_from_here)
            or abs(rise) < nav.slope_min_m
        ):
            return course, point.alt_msl_m, 0.0
        if nav.altitude is AltitudeGuidance.CAPTURE_FIRST:
            length = max(length - radius, HOLD_DISTANCE_MIN_M)  # at altitude at the radius
        frac = min(1.0, max(0.0, along / length))
        slope = rise / length if frac < 1.0 else 0.0
        return course, aalt + frac * rise, slope

    def _guidance_for_mode(self) -> tuple[float, float, float]:
        if self._mode is Guidance.ROUTE:
            return self._route_guidance()
        if self._mode is Guidance.LOITER:
            ce, cn = self._loiter_center
            re_, rn = self._e - ce, self._n - cn
            d = math.hypot(re_, rn)
            bearing = math.atan2(re_, rn)
            r = self._loiter_radius
            course = bearing + math.pi / 2 + math.atan(ORBIT_GAIN * (d - r) / r)
            return course, self._alt_target, 0.0
        return self._heading_target, self._alt_target, 0.0

    def _airspeed_for_ground(self, ground_mps: float, course_rad: float) -> float:
        """The airspeed that makes good ``ground_mps`` along ``course_rad`` in the wind."""
        ce, cn = math.sin(course_rad), math.cos(course_rad)
        w_along = self._wind_e * ce + self._wind_n * cn
        w_cross = -self._wind_e * cn + self._wind_n * ce
        return math.sqrt(max(0.0, (ground_mps - w_along) ** 2 + w_cross**2))

    def _substep(self, h: float) -> None:
        lim = self.limits
        course_cmd, alt_cmd, slope = self._guidance_for_mode()

        # Speed: airspeed command (directly, or from a ground-speed command and the wind).
        target = self.commanded_speed_mps
        if self._speed_is_ground:
            target = self._airspeed_for_ground(target, course_cmd)
        elif self._min_ground_mps > 0:
            target = max(target, self._airspeed_for_ground(self._min_ground_mps, course_cmd))
        target = min(lim.max_airspeed_mps, max(lim.min_airspeed_mps, target))
        if lim.thrust_airspeed_mps is not None:
            target = min(target, lim.thrust_airspeed_mps)
        target *= lim.eas2tas
        dv = target - self._v
        self._v += max(-lim.accel_mps2 * h, min(lim.accel_mps2 * h, dv))
        v = self._v

        # Lateral: heading that makes good the commanded course in the wind, then a
        # bank-limited, roll-rate-limited coordinated turn toward it.
        re_, rn = math.cos(course_cmd), -math.sin(course_cmd)  # unit right of the course
        w_right = self._wind_e * re_ + self._wind_n * rn
        crab = math.asin(max(-1.0, min(1.0, w_right / v)))
        heading_cmd = course_cmd - crab
        err = _wrap_pi(heading_cmd - self._heading)
        rate_cmd = HEADING_GAIN_PER_S * err
        max_bank = math.radians(lim.max_bank_deg)
        bank_cmd = max(-max_bank, min(max_bank, math.atan(v * rate_cmd / G_MPS2)))
        roll_step = math.radians(lim.roll_rate_dps) * h
        self._bank += max(-roll_step, min(roll_step, bank_cmd - self._bank))
        self._heading = (self._heading + G_MPS2 * math.tan(self._bank) / v * h) % (2.0 * math.pi)

        # Vertical: follow the leg's slope plus an altitude correction, within the
        # climb/sink rates and the flight-path-angle limits.
        ge, gn = self._ground_velocity()
        ground_speed = math.hypot(ge, gn)
        climb_cmd = slope * ground_speed + ALTITUDE_GAIN_PER_S * (alt_cmd - self._alt)
        up = min(lim.max_climb_mps, v * math.sin(math.radians(lim.max_climb_fpa_deg)))
        down = min(lim.max_sink_mps, v * math.sin(math.radians(lim.max_descent_fpa_deg)))
        if self.navigation.climb_rate_mps is not None:
            up = min(up, self.navigation.climb_rate_mps)
        if self.navigation.sink_rate_mps is not None:
            down = min(down, self.navigation.sink_rate_mps)
        climb_cmd = max(-down, min(up, climb_cmd))
        self._climb += (climb_cmd - self._climb) * min(1.0, h / lim.climb_tau_s)
        self._climb = max(-down, min(up, self._climb))

        ge, gn = self._ground_velocity()
        self._e += ge * h
        self._n += gn * h
        self._alt += (self._climb + self._wind_u) * h
        self._t += h
