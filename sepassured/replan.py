"""The replan: from a conflict on the flight ahead to an avoidance the autopilot can fly.

:class:`Replanner` holds what the guardian plans with (its config, the minima, the
planner's settings, the airframe, the autopilot's flavour) and no state of its own: the
guardian hands it one tick's inputs (:class:`Now`) and what it knows of the operator's
mission and the avoidance being flown. It works out the leg to plan (:meth:`Replanner.leg`:
from where a new mission takes effect to the rejoin point, inside the floor and ceiling),
plans it (the planner's stages, the buffered volumes before the bare minima), and turns the
nodes into a spliced mission whose predicted flight, *as this autopilot flies it*, is safe
(:meth:`Replanner.avoid`; cut into pieces for an autopilot that captures altitudes), or a
best effort that is safer than what is flown. When nothing is, :class:`Attempt` says why,
and the guardian decides what to keep.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

from sepassured import separation
from sepassured.airframe import THRUST_LIMITED_RATIO, Airframe, ground_speed_mps
from sepassured.config import GuardianConfig
from sepassured.decision import Alert, Avoidance, Decision, TickStats, Traffic
from sepassured.flightpath import (
    RoutePoint,
    airspeed_in_force,
    point_along,
    predicted_nodes,
    route_ahead,
)
from sepassured.geo import Geodetic, PathFrame
from sepassured.model.missions import Flavour, Mission
from sepassured.model.plan import (
    IntruderState,
    Node,
    Plan,
    PlannerSettings,
    PlanRequest,
    Separation,
)
from sepassured.model.tracks import OwnshipState
from sepassured.planner import plan
from sepassured.planner.core import best_effort
from sepassured.splice import avoidance_waypoints, densify, simplify, splice

PLAN_MARGIN = 1.03
"""Plans are made against 1.03x the minima (plus the planner's uncertainty buffers) and
checked against 1x: the aircraft's few metres of tracking error then do not count as a
broken plan, instead of every tick re-planning a path that grazes the volume."""
MIN_PLAN_LENGTH_FACTOR = 2.0
"""A leg shorter than 2 R_h to its rejoin point leaves no room to manoeuvre: plan to the
waypoint after it instead."""
MIN_FINAL_LEG_M = 300.0
"""...unless it is the last waypoint: then plan to it from as close as 300 m (a few
seconds of flight, room for a climb of a few hundred feet), rather than not at all."""
DENSIFY_STEPS_M = (40.0, 20.0, 10.0, 5.0, 2.5)
"""Altitude change per piece when an altitude-capturing autopilot's staircase must follow
a planned slope: tried coarse to fine until the predicted flight is safe."""


@dataclass(frozen=True, slots=True)
class Now:
    """One tick's inputs, worked out once."""

    now_s: float
    ownship: OwnshipState
    traffic: Traffic
    current_index: int
    wind_en_mps: tuple[float, float]
    airspeed_ratio: float
    """The airspeed the autopilot holds over the one commanded (1: as told)."""
    here: Geodetic
    home_alt_m: float
    frame: PathFrame
    """The frame the flight ahead is checked in (origin here, north up)."""
    intruders: tuple[IntruderState, ...]
    """The tracks in ``frame``."""
    advisory: bool
    fresh: bool
    """Whether the leg being flown is the first since the last upload made it current
    (PX4 captures its altitude)."""


@dataclass(frozen=True, slots=True)
class Leg:
    """What one replan plans: in ``frame`` to the operator's item ``rejoin`` (or short of
    it, at the horizon)."""

    frame: PathFrame
    end_is_target: bool
    rejoin: int
    request: PlanRequest


@dataclass(frozen=True, slots=True)
class Attempt:
    """What a replan came to: an upload (``decision``), or why there is none."""

    decision: Decision | None
    why: str
    stats: TickStats
    plan: Plan | None = None


@dataclass(frozen=True, slots=True)
class Replanner:
    """The guardian's planning rules (module docstring); stateless."""

    config: GuardianConfig
    separation: Separation
    settings: PlannerSettings
    airframe: Airframe
    flavour: Flavour

    def nodes(self, n: Now, route: Sequence[RoutePoint], *, fresh: bool = True) -> tuple[Node, ...]:
        """The predicted flight along ``route``; ``fresh``: its first leg is the first
        after a new current item (an upload), which PX4 captures."""
        if len(route) < 2:
            return ()
        return predicted_nodes(
            n.frame,
            route,
            n.now_s,
            self.config.horizon_m,
            self.airframe,
            n.wind_en_mps,
            captured_first=fresh,
            airspeed_ratio=n.airspeed_ratio,
        )

    def minima(self, scale: float, intruders: Sequence[IntruderState] = ()) -> Separation:
        """``scale`` x the minima, plus the largest uncertainty buffer of ``intruders``
        (the planner's ``k * (sigma_pos + sigma_vel * sigma_horizon)``)."""
        k, ahead = self.settings.sigma_k, self.settings.sigma_horizon_s
        buf_h = max((i.pos_sigma_h_m + i.vel_sigma_h_mps * ahead for i in intruders), default=0.0)
        buf_v = max((i.pos_sigma_v_m + i.vel_sigma_v_mps * ahead for i in intruders), default=0.0)
        return Separation(
            horizontal_m=self.separation.horizontal_m * scale + k * buf_h,
            vertical_m=self.separation.vertical_m * scale + k * buf_v,
        )

    def leg(
        self,
        n: Now,
        flown: list[RoutePoint],
        operator: Mission,
        index: int,
        avoidance: Avoidance | None,
    ) -> Leg | None:
        """What to plan: from where the aircraft is when a new mission takes effect to the
        rejoin point, at or after ``operator``'s item ``index`` (None: no operator waypoint
        ahead to rejoin); the sides of ``avoidance`` (being flown) are kept."""
        latency = self.config.latency_allowance_s
        here_then = self.airframe.cruise_airspeed_mps * latency
        start = point_along(
            flown,
            here_then,
            self.airframe,
            n.wind_en_mps,
            captured_first=n.fresh,
            airspeed_ratio=n.airspeed_ratio,
        )
        min_m = MIN_PLAN_LENGTH_FACTOR * self.separation.horizontal_m
        rejoin = _far_enough(operator, start, index, n.home_alt_m, min_m)
        if rejoin is None:
            return None
        target = operator.items[rejoin]
        target_pt = Geodetic(target.lat_deg, target.lon_deg, target.alt_msl_m(n.home_alt_m))
        frame = PathFrame.from_waypoints(start, target_pt)
        end_is_target = frame.length_m <= self.config.horizon_m
        end = target_pt if end_is_target else _towards(frame, self.config.horizon_m)
        frame = PathFrame.from_waypoints(start, end)
        request = PlanRequest(
            start_m=frame.start_m,
            end_m=frame.end_m,
            speed_mps=_plan_speed_mps(self.airframe, frame, n.wind_en_mps, n.airspeed_ratio),
            separation=self.minima(PLAN_MARGIN),
            intruders=n.traffic.intruders(frame, n.now_s, n.ownship, time_s=n.now_s),
            depart_s=n.now_s + latency,
            settings=floor_and_ceiling(
                _reachable_speeds(self.settings, n.airspeed_ratio),
                self.config,
                n.home_alt_m,
                start,
                end,
            ),
            keep_sides=avoidance.sides if avoidance is not None else (),
        )
        return Leg(frame=frame, end_is_target=end_is_target, rejoin=rejoin, request=request)

    def replan(
        self,
        n: Now,
        flown: list[RoutePoint],
        flown_nodes: tuple[Node, ...],
        stats: TickStats,
        operator: Mission,
        index: int,
        avoidance: Avoidance | None,
        *,
        hedge_only: bool = False,
    ) -> Attempt:
        """Plan the leg (:meth:`leg`) and make the avoidance (:meth:`avoid`); failing that,
        one clear of the intruders flying straight on (their hypotheses dropped), or a best
        effort safer than ``flown_nodes`` when ``fallback`` is ``none``. ``hedge_only``: the
        route flown is clear of them straight on, so only a path clear of every hypothesis
        is worth an upload (no other is tried)."""
        leg = self.leg(n, flown, operator, index, avoidance)
        if leg is None:
            return Attempt(None, "no operator waypoint ahead to rejoin", stats)
        bare = _bare(leg.request, self.separation)
        # the buffers are a margin, not a requirement: a path clear of the bare minima
        # beats keeping a mission that is predicted to lose separation (the planner tries
        # the bare minima after the buffered ones at each of its stages)
        looser = leg.request.settings.sigma_k > 0 or PLAN_MARGIN > 1
        result = plan(leg.request, relaxed=bare if looser else None, relaxed_label="bare")
        note = None
        if result.chosen is not None and "~bare" in result.chosen:
            note = "buffers dropped: infeasible with them"
        stats = replace(
            stats,
            chosen=result.chosen,
            solve_ms=round(result.solve_ms, 2),
            plan_ms=round(result.total_ms, 2),
            plan_status=result.status,
            note=note,
        )
        if result.ok:
            decision = self.avoid(
                n,
                leg,
                operator,
                result.nodes,
                leg.request,
                result.chosen or "",
                result.sides,
                stats,
            )
            if decision is not None:
                return Attempt(replace(decision, plan=result), "", stats, result)
            why = "no flyable version of the plan is safe on this autopilot"
        else:
            why = result.reason
        if hedge_only:
            return Attempt(None, why, stats, result)
        if any(i.hedged for i in leg.request.intruders):
            attempt = self._nominal(n, leg, operator, stats, why)
            if attempt is not None:
                return attempt
        # the least bad path against the likeliest motions, the hypotheses dropped
        likeliest = replace(bare, intruders=nominal(bare.intruders))
        effort = best_effort(likeliest) if self.config.fallback == "none" else None
        if effort is not None:
            nodes, name, _violation = effort
            effort_stats = replace(stats, note=f"best effort {name}")
            decision = self.avoid(
                n,
                leg,
                operator,
                nodes,
                likeliest,
                name,
                (),
                effort_stats,
                best=flown_nodes,
                intruders=nominal(n.intruders),
            )
            if decision is not None:
                alert = Alert(severity=2, text=f"DAA: no safe path, best effort {name}")
                decision = replace(
                    decision,
                    reason=f"no safe path ({why}); best effort with {name}",
                    alerts=(alert,),
                    plan=result,
                    best_effort=True,
                )
                return Attempt(decision, why, stats, result)
        return Attempt(None, why, stats, result)

    def _nominal(
        self, n: Now, leg: Leg, operator: Mission, stats: TickStats, why: str
    ) -> Attempt | None:
        """Against the intruders flying straight on, their hypotheses dropped (as the
        buffers are, a margin when it can be had): a path clear of the likeliest motions
        beats a best effort (None when there is none either)."""
        request = replace(leg.request, intruders=nominal(leg.request.intruders))
        result = plan(request, relaxed=_bare(request, self.separation), relaxed_label="bare")
        if not result.ok:
            return None
        stats = replace(
            stats,
            chosen=result.chosen,
            plan_ms=round((stats.plan_ms or 0.0) + result.total_ms, 2),
            plan_status=result.status,
            note=f"straight-on tracks only: {why}",
        )
        decision = self.avoid(
            n,
            leg,
            operator,
            result.nodes,
            request,
            f"{result.chosen}~nominal",
            result.sides,
            stats,
            intruders=nominal(n.intruders),
        )
        if decision is None:
            return None
        return Attempt(replace(decision, plan=result), "", stats, result)

    def avoid(
        self,
        n: Now,
        leg: Leg,
        operator: Mission,
        nodes: tuple[Node, ...],
        request: PlanRequest,
        name: str,
        sides: tuple[tuple[str, str], ...],
        stats: TickStats,
        *,
        best: tuple[Node, ...] | None = None,
        intruders: Sequence[IntruderState] | None = None,
    ) -> Decision | None:
        """The planned nodes as a spliced mission whose predicted flight, as this
        autopilot flies it, is safe at 1x the minima from ``intruders`` (default: the
        tick's, every hypothesis); or, with ``best`` (a best effort), safer than the
        flight ``best``. None when no version of it is."""
        against = n.intruders if intruders is None else intruders
        nodes = simplify(
            nodes,
            request.intruders,
            request.separation,
            min_spacing_m=2.0 * self.airframe.waypoint_radius_m,
        )
        steps: tuple[float | None, ...] = (None,)
        if self.airframe.vertical == "capture":
            steps += DENSIFY_STEPS_M
        baseline = None if best is None else check(best, against, self.separation, True)
        for step in steps:
            pieces = nodes if step is None else densify(nodes, step)
            spliced, first = self.splice(n, leg, operator, pieces)
            if spliced == operator:
                return None
            route = route_ahead(n.here, spliced, first, n.home_alt_m, self.airframe, self.flavour)
            report = check(self.nodes(n, route), against, self.separation, baseline is not None)
            if report.safe or (baseline is not None and safer(report, baseline)):
                waypoints = len(spliced.items) - len(operator.items)
                note = stats.note if step is None else f"{stats.note or ''} densified to {step:g} m"
                return Decision(
                    action="upload",
                    reason=f"avoiding with {name}",
                    mission=spliced,
                    current_index=first,
                    stats=replace(stats, waypoints=waypoints, note=note),
                    avoidance=Avoidance(
                        mission=spliced,
                        first_index=first,
                        count=waypoints,
                        rejoin_operator_index=leg.rejoin,
                        sides=sides,
                        heuristic=name,
                    ),
                )
        return None

    def splice(
        self, n: Now, leg: Leg, operator: Mission, nodes: tuple[Node, ...]
    ) -> tuple[Mission, int]:
        """``nodes`` as waypoints spliced into ``operator`` before the rejoin item."""
        waypoints = avoidance_waypoints(
            nodes, leg.frame, self.airframe, n.wind_en_mps, n.airspeed_ratio
        )
        if leg.end_is_target:
            waypoints = waypoints[:-1]  # the operator's own item is the last node
        in_force = airspeed_in_force(operator, leg.rejoin, self.airframe, self.flavour)
        return splice(operator, leg.rejoin, waypoints, in_force, self.flavour)


def floor_and_ceiling(
    settings: PlannerSettings,
    config: GuardianConfig,
    home_alt_m: float,
    start: Geodetic,
    end: Geodetic,
) -> PlannerSettings:
    """``settings`` with the floor (home + ``floor_agl``, and ``planner.floor_msl``) and
    the ceiling applied: never above the lower end of the leg (the operator's own altitude
    is not refused), and a ceiling never below the higher end."""
    low, high = min(start.alt_msl_m, end.alt_msl_m), max(start.alt_msl_m, end.alt_msl_m)
    floor = min(home_alt_m + config.floor_agl_m, low)
    if settings.floor_m is not None:
        floor = max(floor, min(settings.floor_m, low))
    ceiling = settings.ceiling_m
    if config.ceiling_agl_m is not None:
        mine = max(home_alt_m + config.ceiling_agl_m, high)
        ceiling = mine if ceiling is None else min(ceiling, mine)
    if ceiling is not None and ceiling <= floor:
        ceiling = None
    return replace(settings, floor_m=floor, ceiling_m=ceiling)


def _reachable_speeds(settings: PlannerSettings, airspeed_ratio: float) -> PlannerSettings:
    """``settings`` without the faster speed factors when the aircraft already holds less
    than it is commanded (``airspeed_ratio`` under ``THRUST_LIMITED_RATIO``): at its
    thrust limit, a faster leg would be predicted at the ratio times a command it cannot
    reach (PX4's SIH plane: 13.7 m/s at full throttle, so a 1.2x leg flew 0.7x of it)."""
    if airspeed_ratio >= THRUST_LIMITED_RATIO:
        return settings
    return replace(settings, speed_factors=tuple(f for f in settings.speed_factors if f <= 1.0))


def _plan_speed_mps(
    airframe: Airframe, frame: PathFrame, wind_en_mps: tuple[float, float], ratio: float
) -> float:
    """Ground speed along ``frame``'s path at the cruise airspeed (as the autopilot holds
    it) in the wind."""
    course = math.radians(frame.course_deg)
    airspeed = airframe.cruise_airspeed_mps * ratio
    return max(ground_speed_mps(airspeed, course, wind_en_mps), 1.0)


def _far_enough(
    operator: Mission, start: Geodetic, index: int, home_alt_m: float, min_m: float
) -> int | None:
    """The first positional operator item from ``index`` on at least ``min_m`` away, or
    else the last one if it is at least ``MIN_FINAL_LEG_M`` away."""
    last: int | None = None
    for k in range(index, len(operator.items)):
        item = operator.items[k]
        if not item.has_position:
            continue
        frame = PathFrame.from_waypoints(
            start, Geodetic(item.lat_deg, item.lon_deg, item.alt_msl_m(home_alt_m))
        )
        if frame.length_m >= min_m:
            return k
        last = k if frame.length_m >= MIN_FINAL_LEG_M else None
    return last  # the final waypoint, however close: there is nothing after it


def check(
    nodes: tuple[Node, ...],
    intruders: Sequence[IntruderState],
    minima: Separation,
    min_ratio: bool = False,
) -> separation.SeparationReport:
    """The continuous-time check of ``nodes`` (safe when there are fewer than two)."""
    if len(nodes) < 2:
        return separation.SeparationReport(
            min_ratio=math.inf, worst_intruder=None, worst_time_s=None, losses=()
        )
    return separation.check(nodes, intruders, minima, min_ratio=min_ratio)


def nominal(intruders: Sequence[IntruderState]) -> tuple[IntruderState, ...]:
    """``intruders`` flying straight on (:meth:`IntruderState.nominal`)."""
    return tuple(i.nominal() for i in intruders)


def _bare(request: PlanRequest, minima: Separation) -> PlanRequest:
    """The request against the bare minima, without uncertainty buffers."""
    return replace(request, separation=minima, settings=replace(request.settings, sigma_k=0.0))


def _towards(frame: PathFrame, distance_m: float) -> Geodetic:
    """The point ``distance_m`` along ``frame``'s path, on its straight altitude profile."""
    z0, z1 = frame.start_m[2], frame.end_m[2]
    alt = z0 + (z1 - z0) * distance_m / frame.length_m
    lat, lon, alt = frame.to_geodetic(0.0, distance_m, alt)
    return Geodetic(float(lat), float(lon), float(alt))


def _first_loss(report: separation.SeparationReport) -> float:
    return min((loss.start_s for loss in report.losses), default=math.inf)


def safer(a: separation.SeparationReport, b: separation.SeparationReport) -> bool:
    """Whether route ``a`` is safer than ``b``: no predicted loss beats one; between two
    losses the larger smallest separation ratio (a graze beats a fly-through), then fewer
    seconds in loss, then the later first loss."""
    if a.safe != b.safe:
        return a.safe
    if a.safe:
        return False
    if abs(a.min_ratio - b.min_ratio) > 0.01:
        return a.min_ratio > b.min_ratio
    if abs(a.los_seconds - b.los_seconds) > 1e-6:
        return a.los_seconds < b.los_seconds
    return _first_loss(a) > _first_loss(b)
