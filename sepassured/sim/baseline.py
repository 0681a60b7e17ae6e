"""A reactive ADS-B avoidance baseline modelled on ArduPilot's AP_Avoidance (Plane).

What ArduPilot does (``libraries/AP_Avoidance/AP_Avoidance.cpp`` and
``ArduPlane/avoidance_adsb.cpp``), and so what this does, every ``period_s``:

* For every obstacle heard within the last ``max_obstacle_age_s`` (its last reported
  position and velocity, *not* dead-reckoned; the horizon grows by the report's age):
  the **closest horizontal approach** over the next ``fail_time_horizon_s`` (30 s) of
  straight-line relative motion. Under ``fail_distance_xy_m`` the threat is HIGH, else
  under ``warn_distance_xy_m`` (over ``warn_time_horizon_s``) LOW. Then the vertical
  check: closest vertical approach over the horizon above ``warn_distance_z_m`` makes it
  NONE, above ``fail_distance_z_m`` at most LOW.
* The most serious threat is the one with the highest level, then the soonest closest
  approach. The state goes *up* at once and *down* no faster than every
  ``recovery_time_s`` (2 s, ``AP_AVOIDANCE_STATE_RECOVERY_TIME_MS``).
* While HIGH it acts (``F_ACTION``), re-commanding a guided target every tick:
  ``ascend_or_descend``: the target altitude 10 m above the aircraft when it is above the
  threat (so it climbs at its best rate), else 10 m below (if above ``min_alt_msl_m``);
  ``move_horizontally``: a target 10 km away perpendicular to the threat's velocity, on
  the aircraft's side of its track (straight away from it when it is slower than
  1 m/s); ``move_perpendicular``: both. The guided target starts from the mission's
  next waypoint (``next_WP_loc``).
* When the state leaves HIGH it recovers (``F_RCVRY`` = RESUME_IF_AUTO_ELSE_LOITER):
  AUTO again, flying from where it is to the mission waypoint it was flying to.

Separation minima are the fail thresholds (:meth:`BaselineConfig.from_separation`); the
warn thresholds are ``WARN_FACTOR`` times them, the ratio of ArduPlane's defaults.

Where this differs from ArduPilot, on purpose: ArduPilot's ``closest_approach_z``
compares an up-positive altitude difference with a down-positive rate difference and
looks only at the end of the horizon; here the vertical closest approach is the true
minimum of the straight-line relative altitude over ``[0, T]``. ArduPlane's descent floor
is ``RTL_ALTITUDE`` above home; here it is ``min_alt_msl_m`` (None: no floor), because
the closed loop's home sits at the cruise altitude.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Annotated, Literal

from sepassured.model.plan import Separation
from sepassured.model.tracks import Track
from sepassured.schema import Meta, check
from sepassured.sim.closedloop import ControlContext

Action = Literal["ascend_or_descend", "move_horizontally", "move_perpendicular"]
ACTIONS: tuple[Action, ...] = ("ascend_or_descend", "move_horizontally", "move_perpendicular")

WARN_FACTOR = 3.0
"""Warn distances as a multiple of the fail distances: ArduPlane's defaults are 1000 m /
300 m horizontally and 300 m / 100 m vertically, both about 3x."""


class ThreatLevel(enum.IntEnum):
    """MAV_COLLISION_THREAT_LEVEL."""

    NONE = 0
    LOW = 1
    HIGH = 2


Positive = Annotated[float, Meta(gt=0)]
"""A finite number > 0 (:mod:`sepassured.schema`)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class BaselineConfig:
    """AP_Avoidance's parameters (``AVD_*``), SI units."""

    fail_distance_xy_m: Positive
    """AVD_F_DIST_XY: closest horizontal approach that triggers the fail action."""
    fail_distance_z_m: Positive
    """AVD_F_DIST_Z."""
    warn_distance_xy_m: Positive
    """AVD_W_DIST_XY: closest horizontal approach that raises a warning (report only)."""
    warn_distance_z_m: Positive
    """AVD_W_DIST_Z."""
    fail_time_horizon_s: Positive = 30.0
    """AVD_F_TIME: how far ahead the straight-line closest approach looks (Plane: 30 s)."""
    warn_time_horizon_s: Positive = 30.0
    """AVD_W_TIME."""
    action: Action = "move_perpendicular"
    """AVD_F_ACTION (ArduPlane's default is REPORT, i.e. no manoeuvre at all)."""
    recovery_time_s: float = 2.0
    """AP_AVOIDANCE_STATE_RECOVERY_TIME_MS: the threat state never goes down faster."""
    max_obstacle_age_s: Positive = 5.0
    """MAX_OBSTACLE_AGE_MS: obstacles not heard from for this long are no threat."""
    vertical_step_m: Positive = 10.0
    """ArduPlane sets the guided altitude 10 m above/below the aircraft, every update, so
    the aircraft climbs or sinks at its best rate while the threat lasts."""
    horizontal_offset_m: Positive = 10000.0
    """ArduPlane moves the guided target 10 km along the escape direction."""
    low_velocity_threshold_mps: float = 1.0
    """Slower obstacles are fled straight away from, not perpendicular to their track."""
    min_alt_msl_m: float | None = None
    """No descent below this altitude (ArduPlane: RTL_ALTITUDE); None: no floor."""
    period_s: Positive = 0.5
    """Update period (ArduPilot runs at 10 Hz; the closed loop steps at 0.5 s)."""

    def __post_init__(self) -> None:
        check(self, "baseline")

    @classmethod
    def from_separation(cls, separation: Separation, **overrides: object) -> BaselineConfig:
        """Fail thresholds at the separation minima, warn thresholds ``WARN_FACTOR`` out."""
        values: dict[str, object] = {
            "fail_distance_xy_m": separation.horizontal_m,
            "fail_distance_z_m": separation.vertical_m,
            "warn_distance_xy_m": WARN_FACTOR * separation.horizontal_m,
            "warn_distance_z_m": WARN_FACTOR * separation.vertical_m,
        }
        values.update(overrides)
        return cls(**values)  # type: ignore[arg-type]


@dataclass(frozen=True, slots=True, kw_only=True)
class Threat:
    """One obstacle's assessment (the fields of a MAVLink COLLISION message)."""

    icao_address: int
    level: ThreatLevel
    closest_xy_m: float
    closest_z_m: float
    time_to_closest_s: float
    position_m: tuple[float, float, float]
    """Last reported position (east, north, AMSL) in the aircraft's frame."""
    velocity_mps: tuple[float, float, float]
    """East, north, up."""


def closest_approach_xy(
    rel_pos: tuple[float, float], rel_vel: tuple[float, float], horizon_s: float
) -> float:
    """Smallest horizontal distance over ``[0, horizon_s]`` of ``rel_pos + rel_vel t``
    (ArduPilot: the distance between the radial ``rel_vel * T`` and the point)."""
    px, py = rel_pos
    vx, vy = rel_vel
    vv = vx * vx + vy * vy
    t = 0.0 if vv <= 0 else min(max(-(px * vx + py * vy) / vv, 0.0), horizon_s)
    return math.hypot(px + vx * t, py + vy * t)


def closest_approach_z(rel_alt_m: float, rel_climb_mps: float, horizon_s: float) -> float:
    """Smallest ``|rel_alt + rel_climb t|`` over ``[0, horizon_s]`` (0 if they cross)."""
    end = rel_alt_m + rel_climb_mps * horizon_s
    if rel_alt_m * end <= 0:
        return 0.0
    return min(abs(rel_alt_m), abs(end))


def assess(
    icao_address: int,
    own_position_m: tuple[float, float, float],
    own_velocity_mps: tuple[float, float, float],
    position_m: tuple[float, float, float],
    velocity_mps: tuple[float, float, float],
    age_s: float,
    config: BaselineConfig,
) -> Threat:
    """``AP_Avoidance::update_threat_level`` for one obstacle (pure).

    Positions east/north/AMSL and velocities east/north/up, in one local frame.
    """
    rel_p = tuple(p - o for p, o in zip(position_m, own_position_m, strict=True))
    rel_v = tuple(v - o for v, o in zip(velocity_mps, own_velocity_mps, strict=True))
    age = max(age_s, 0.0)
    level = ThreatLevel.NONE
    fail_t = config.fail_time_horizon_s + age
    warn_t = config.warn_time_horizon_s + age
    xy = closest_approach_xy((rel_p[0], rel_p[1]), (rel_v[0], rel_v[1]), fail_t)
    if xy < config.fail_distance_xy_m:
        level = ThreatLevel.HIGH
    else:
        xy = closest_approach_xy((rel_p[0], rel_p[1]), (rel_v[0], rel_v[1]), warn_t)
        if xy < config.warn_distance_xy_m:
            level = ThreatLevel.LOW
    z = closest_approach_z(rel_p[2], rel_v[2], warn_t)
    if level != ThreatLevel.NONE:
        if z > config.warn_distance_z_m:
            level = ThreatLevel.NONE
        else:
            z = closest_approach_z(rel_p[2], rel_v[2], fail_t)
            if z > config.fail_distance_z_m:
                level = ThreatLevel.LOW
    if age > config.max_obstacle_age_s:
        level = ThreatLevel.NONE
    distance = math.dist(position_m, own_position_m)
    closing = math.hypot(rel_v[0], rel_v[1])
    ttca = (distance - xy) / closing if closing > 0 and distance != xy else 0.0
    return Threat(
        icao_address=icao_address,
        level=level,
        closest_xy_m=xy,
        closest_z_m=z,
        time_to_closest_s=ttca,
        position_m=position_m,
        velocity_mps=velocity_mps,
    )


def most_serious(threats: list[Threat]) -> Threat | None:
    """Highest level first, then the soonest closest approach (ArduPilot's order)."""
    best: Threat | None = None
    for th in threats:
        if (
            best is None
            or th.level > best.level
            or (th.level == best.level and th.time_to_closest_s < best.time_to_closest_s)
        ):
            best = th
    return best


def escape_direction(
    threat: Threat, own_position_m: tuple[float, float, float], low_velocity_mps: float
) -> tuple[float, float] | None:
    """Unit horizontal vector away from ``threat``: perpendicular to its velocity, on the
    aircraft's side of its track (straight away from it when it is nearly still);
    None when there is no direction (the aircraft is on the threat's track line)."""
    d = [o - p for o, p in zip(own_position_m, threat.position_m, strict=True)]
    v = threat.velocity_mps
    if math.sqrt(sum(c * c for c in v)) >= low_velocity_mps:
        vv = sum(c * c for c in v)
        k = sum(a * b for a, b in zip(d, v, strict=True)) / vv
        d = [a - k * b for a, b in zip(d, v, strict=True)]
    norm = math.hypot(d[0], d[1])
    if norm < 1e-6:
        return None
    return d[0] / norm, d[1] / norm


class ReactiveBaseline:
    """AP_Avoidance_Plane as a closed-loop :class:`~sepassured.sim.closedloop.Controller`.

    Counts: ``engagements`` (times the fail action started), ``warnings`` (ticks at LOW),
    ``recoveries`` (returns to the mission).
    """

    def __init__(self, config: BaselineConfig) -> None:
        self.config = config
        self.level = ThreatLevel.NONE
        self._last_change_s = -math.inf
        self._target: tuple[float, float] | None = None
        self._acting = False
        self.engagements = 0
        self.recoveries = 0
        self.warnings = 0

    @property
    def period_s(self) -> float:
        return self.config.period_s

    def threats(self, ctx: ControlContext) -> list[Threat]:
        """Every live track of the table, assessed."""
        st = ctx.aircraft.state
        own_p = (st.east_m, st.north_m, st.alt_msl_m)
        own_v = (st.ground_east_mps, st.ground_north_mps, st.climb_mps)
        out = []
        for tr in ctx.table.prune(ctx.now_s):
            out.append(self._assess(tr, ctx, own_p, own_v))
        return out

    def _assess(
        self,
        tr: Track,
        ctx: ControlContext,
        own_p: tuple[float, float, float],
        own_v: tuple[float, float, float],
    ) -> Threat:
        e, n, alt = ctx.frame.to_path(tr.lat_deg, tr.lon_deg, tr.alt_msl_m)
        v_n, v_e, v_d = tr.velocity_ned_mps
        return assess(
            tr.icao_address,
            own_p,
            own_v,
            (float(e), float(n), float(alt)),
            (v_e, v_n, -v_d),
            ctx.now_s - tr.time_s,
            self.config,
        )

    def tick(self, ctx: ControlContext) -> str | None:
        """One ``AP_Avoidance::update``: assess, change state, act or recover."""
        cfg = self.config
        threat = most_serious(self.threats(ctx))
        new = threat.level if threat is not None else ThreatLevel.NONE
        note: str | None = None
        if new == ThreatLevel.LOW:
            self.warnings += 1
        if new != self.level and (
            ctx.now_s - self._last_change_s > cfg.recovery_time_s or new > self.level
        ):
            if self.level == ThreatLevel.HIGH and self._acting:
                ctx.resume()
                self.recoveries += 1
                self._acting = False
                self._target = None
                note = f"recover: resume the mission at item {ctx.mission_item}"
            self.level = new
            self._last_change_s = ctx.now_s
        if threat is not None and self.level == ThreatLevel.HIGH and new == ThreatLevel.HIGH:
            started = self._act(ctx, threat)
            if started:
                self.engagements += 1
                note = (
                    f"avoid {threat.icao_address:06X}: {cfg.action} (closest "
                    f"{threat.closest_xy_m:.0f} m / {threat.closest_z_m:.0f} m in "
                    f"{threat.time_to_closest_s:.0f} s)"
                )
        return note

    def _act(self, ctx: ControlContext, threat: Threat) -> bool:
        """Command the guided target; True when this starts an avoidance manoeuvre."""
        cfg = self.config
        ac = ctx.aircraft
        st = ac.state
        own_p = (st.east_m, st.north_m, st.alt_msl_m)
        if self._target is None:
            # the guided target starts at the mission's next waypoint (next_WP_loc)
            if ac.route:
                wp = ac.route[min(ac.route_index, len(ac.route) - 1)]
                self._target = (wp.east_m, wp.north_m)
            else:
                course = math.radians(st.course_deg)
                self._target = (
                    st.east_m + cfg.horizontal_offset_m * math.sin(course),
                    st.north_m + cfg.horizontal_offset_m * math.cos(course),
                )
        alt: float | None = None
        moved = False
        if cfg.action in ("ascend_or_descend", "move_perpendicular"):
            if st.alt_msl_m > threat.position_m[2]:
                alt = st.alt_msl_m + cfg.vertical_step_m
            elif cfg.min_alt_msl_m is None or st.alt_msl_m > cfg.min_alt_msl_m:
                alt = st.alt_msl_m - cfg.vertical_step_m
        if cfg.action in ("move_horizontally", "move_perpendicular"):
            away = escape_direction(threat, own_p, cfg.low_velocity_threshold_mps)
            if away is not None:
                self._target = (
                    self._target[0] + cfg.horizontal_offset_m * away[0],
                    self._target[1] + cfg.horizontal_offset_m * away[1],
                )
                moved = True
        if alt is None and not moved:
            return False  # ArduPilot: the action fails, nothing is commanded
        heading = math.degrees(
            math.atan2(self._target[0] - st.east_m, self._target[1] - st.north_m)
        )
        ac.hold_heading(heading % 360.0, st.alt_msl_m if alt is None else alt)
        started = not self._acting
        self._acting = True
        return started
