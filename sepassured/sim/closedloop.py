"""Fast-time closed loop: the daemon's own pieces on a virtual clock, with no sockets.

True intruders fly piecewise-linear tracks (:mod:`sepassured.sim.truth`): the
scenario's constant velocities with optional scripted manoeuvres (turns, climbs,
descents), or tracks given outright (e.g. sampled from an encounter model). Every
``1 / adsb.rate`` seconds each produces an ADS-B report, exact
or corrupted by the error model (:mod:`sepassured.sim.adsb`); the reports go through the
real track table (:class:`sepassured.traffic.TrackTable`); every replan period the real
guardian (:class:`sepassured.guardian.Guardian`, which runs the real planner) decides;
an uploaded mission takes effect after ``upload_latency_s`` and the simulated fixed-wing
(:mod:`sepassured.sim.aircraft`) flies it, at its airspeed in the wind (``SimOptions.wind``:
the ground speed follows the wind). Separation is measured against the *true*
intruder tracks, in continuous time, by :mod:`sepassured.separation`.

The scenario's path frame is put on the Earth at its ``origin`` (default
``DEFAULT_ORIGIN``); the scenario's ``z`` values are altitudes above mean sea level (as
``sepassured inject`` reads them) and ``origin.alt_msl_m`` is the frame's reference height,
the ground: home is there, below the start.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from sepassured import separation
from sepassured.airframe import Airframe, ground_speed_mps
from sepassured.config import GuardianConfig
from sepassured.decision import Decision
from sepassured.geo import PathFrame, displace
from sepassured.guardian import Guardian
from sepassured.model.events import HomePosition, TrafficReport
from sepassured.model.missions import SPEED_TYPE_AIRSPEED, MavCmd, Mission
from sepassured.model.plan import IntruderState, Node, PlannerSettings
from sepassured.model.tracks import OwnshipState, TrafficConfig
from sepassured.model.wind import CALM, Wind
from sepassured.scenario import Origin, Scenario
from sepassured.sim.adsb import AdsbErrorModel, AdsbGenerator
from sepassured.sim.aircraft import Aircraft, AircraftLimits, AircraftState
from sepassured.sim.clairvoyant import ClairvoyantTable
from sepassured.sim.route import LEG_WAYPOINT_INDEX, leg_mission, mission_route
from sepassured.sim.truth import Manoeuvre, TrueTrack, scripted_track
from sepassured.traffic import TrackTable

__all__ = [
    "DEFAULT_ORIGIN",
    "END_RADIUS_M",
    "ControlContext",
    "Controller",
    "Manoeuvre",
    "SimOptions",
    "SimResult",
    "TrueTrack",
    "run",
]

DEFAULT_ORIGIN = Origin(lat_deg=40.2518, lon_deg=-111.6493, alt_msl_m=0.0, course_deg=0.0)
"""Where a scenario without ``origin`` is flown: Provo, Utah (BYU), course north."""
STEP_S = 0.5
"""Aircraft and truth integration step; the aircraft sub-steps internally. The flown
track is logged at this step and scored as straight between samples."""
UPLOAD_LATENCY_S = 1.0
"""From the guardian's decision to the new mission flying (compute + MAVLink upload)."""
END_RADIUS_M = 60.0
"""The flight ends when the aircraft is this close to the end waypoint."""
TIMEOUT_FACTOR = 2.0
"""...or after twice the straight-line flight time (at the ground speed the wind gives)."""
MIN_GROUND_SPEED_FRACTION = 0.2
"""A wind that leaves less than a fifth of the airspeed along the leg is refused: the
flight would take five times as long as planned, and the leg is not what was meant."""


Reporter = Callable[[Sequence[IntruderState], float], list[TrafficReport]]
"""(truths at t, t) -> the ADS-B reports received at t, dropouts simply missing: the
shape of :meth:`sepassured.sim.adsb.AdsbGenerator.reports`."""


@dataclass(frozen=True, slots=True, kw_only=True)
class SimResult:
    scenario: str
    los_seconds: float
    min_separation_ratio: float
    max_elevation_change_m: float
    max_climb_angle_deg: float
    path_length_m: float
    replans: int
    uploads: int
    wall_s: float
    sim_s: float
    reached_end: bool
    remaining_m: float
    """Straight-line distance from where the flight stopped to the end waypoint."""
    flown: tuple[Node, ...]
    truth: dict[str, np.ndarray]
    """Each true intruder's positions (path frame, AMSL z) at the times of ``flown``."""
    decisions: tuple[str, ...] = ()
    plan_ms: tuple[float, ...] = ()


@dataclass(frozen=True, slots=True, kw_only=True)
class ControlContext:
    """What an alternative controller (:class:`Controller`) sees at one of its ticks."""

    now_s: float
    aircraft: Aircraft
    """The simulated aircraft, to command directly (``hold_heading``, ``fly_route``, ...)."""
    table: TrackTable
    """The track table fed by the ADS-B reports (what the aircraft knows of the traffic)."""
    ownship_fn: Callable[[], OwnshipState]
    frame: PathFrame
    """The aircraft's own frame: x east, y north of home, z AMSL (``frame.to_path``)."""
    mission_item: int
    """The operator mission item being flown (its current waypoint)."""
    resume: Callable[[], None]
    """Fly the operator's mission again from ``mission_item`` (AUTO resumed from here)."""

    @property
    def ownship(self) -> OwnshipState:
        """The ownship as the autopilot reports it (made on demand: a geodetic fix)."""
        return self.ownship_fn()


class Controller(Protocol):
    """An avoidance controller run instead of the guardian (e.g. the reactive baseline of
    :mod:`sepassured.sim.baseline`): ``tick`` every ``period_s`` of sim time; it returns a
    line saying what it commanded (counted as an upload), or None when it did nothing."""

    @property
    def period_s(self) -> float: ...

    def tick(self, ctx: ControlContext) -> str | None: ...


@dataclass(slots=True, kw_only=True)
class SimOptions:
    seed: int = 0
    perfect: bool = False
    replan_period_s: float | None = None
    """None: the scenario's ``planner.replan_period``."""
    sigma_k: float | None = None
    """k-sigma uncertainty buffer of the planner; None: the default below."""
    guardian: GuardianConfig = field(default_factory=GuardianConfig)
    manoeuvres: Sequence[Manoeuvre] = ()
    reporter: Reporter | None = None
    """None: the ADS-B error model at the scenario's NACp/NACv (or exact when perfect)."""
    avoid: bool = True
    """False: fly the operator's mission with no avoidance (the 'no avoidance' baseline)."""
    controller: Controller | None = None
    """Run this instead of the guardian (when ``avoid``); ``plan_ms`` then holds its tick
    times and ``replans`` stays 0."""
    tracks: Mapping[str, TrueTrack] = field(default_factory=dict)
    """True tracks (scenario path frame, z AMSL) of intruders, by id: each replaces the
    scenario intruder's straight flight and manoeuvres. Their sample times should be on
    the ``step_s`` grid, so the scoring's straight pieces between samples are exact."""
    wind: Wind = CALM
    """Constant wind: the aircraft flies its airspeed, its ground velocity is the air's
    plus the wind (intruders fly what their tracks say)."""
    step_s: float = STEP_S
    """Integration and logging step (an ADS-B period should be a whole number of them)."""
    until_s: float | None = None
    """Stop the flight at this time (the encounter is over) instead of at the end
    waypoint; ``SimResult.remaining_m`` says how far the end waypoint still was."""
    clairvoyant: bool = False
    """Perfect reports, and the guardian plans against every intruder's true future
    (:mod:`sepassured.sim.clairvoyant`): the bound that prediction error keeps us from."""
    watch: bool = True
    """Between replan ticks, check the route being flown at every ADS-B report
    (:meth:`Guardian.conflicts`) and tick at once when a conflict appears that the last
    tick did not know of; False: tick on the timer only (the paper)."""


WATCH_LEAD_S = 120.0
"""Between ticks only a new conflict that starts within two minutes makes the guardian
tick at once: one further ahead can wait for the timer (ADS-B noise makes grazes far
ahead flicker in and out, and ticking on each would replan at every report)."""

DEFAULT_SIGMA_K = 2.0
"""Closed loop default buffer: 2 sigma of position and velocity error, grown with
look-ahead time, covers ~95 % of ADS-B error at the 91.227 minimums per axis."""


def _generator(scenario: Scenario, frame: PathFrame, seed: int, perfect: bool) -> AdsbGenerator:
    model = AdsbErrorModel.perfect() if perfect else AdsbErrorModel.from_quality(scenario.adsb)
    return AdsbGenerator(frame, model, seed=seed)


def run(scenario: Scenario, options: SimOptions | None = None) -> SimResult:
    """Fly ``scenario`` in closed loop (see the module docstring)."""
    opt = options or SimOptions()
    wall0 = time.perf_counter()
    origin = scenario.origin or replace(DEFAULT_ORIGIN)
    request = scenario.to_request()
    step = opt.step_s
    if not 0 < step <= 1.0:
        raise ValueError(f"closed loop: step {step} s: expected 0 < step <= 1")
    # the scenario's path frame on the Earth (z is AMSL: origin altitude + scenario z)
    frame = PathFrame.from_origin(
        origin.lat_deg, origin.lon_deg, origin.alt_msl_m, origin.course_deg
    )
    start = frame.to_geodetic(0.0, 0.0, request.start_m[2])
    end = frame.to_geodetic(0.0, request.end_m[1], request.end_m[2])
    # home is on the ground below the start (the frame's origin altitude, or the start's
    # if that is lower): the guardian's floor is counted from it
    ground = min(origin.alt_msl_m, float(start[2]))
    home = HomePosition(
        system_id=1, lat_deg=float(start[0]), lon_deg=float(start[1]), alt_msl_m=ground
    )
    local = PathFrame.from_origin(home.lat_deg, home.lon_deg, float(start[2]), 0.0)

    def to_local(lat: float, lon: float, alt: float) -> tuple[float, float]:
        e, n, _ = local.to_path(lat, lon, alt)
        return float(e), float(n)

    speed = request.speed_mps
    limits = AircraftLimits(
        cruise_airspeed_mps=speed,
        min_airspeed_mps=0.6 * speed,
        max_airspeed_mps=1.5 * speed,
        max_climb_fpa_deg=request.settings.max_climb_deg,
        max_descent_fpa_deg=request.settings.max_descent_deg,
    )
    aircraft = Aircraft(
        _start_state(origin.course_deg, float(start[2]), speed, opt.wind),
        limits,
        wind_enu_mps=opt.wind.enu_mps,
    )
    aircraft.set_speed(speed)
    operator = _airspeed_mission(leg_mission(end, speed))
    end_index = LEG_WAYPOINT_INDEX

    def fly(mission: Mission, current: int) -> None:
        route = mission_route(mission.items, home.alt_msl_m, to_local)
        idx = route.index_for(current)
        aircraft.fly_route(route.points, 0 if idx is None else idx)
        state["route"] = route

    state: dict[str, Any] = {}
    fly(operator, end_index)
    k = opt.sigma_k if opt.sigma_k is not None else DEFAULT_SIGMA_K
    exact = opt.perfect or opt.clairvoyant
    settings: PlannerSettings = replace(request.settings, sigma_k=0.0 if exact else k)
    # the paper plans the whole leg: look ahead at least to the end waypoint
    gcfg = replace(
        opt.guardian,
        horizon_m=max(opt.guardian.horizon_m, 1.05 * request.end_m[1]),
        replan_period_s=opt.replan_period_s or scenario.replan_period_s,
    )
    airframe = Airframe(
        cruise_airspeed_mps=speed,
        min_airspeed_mps=limits.min_airspeed_mps,
        max_airspeed_mps=limits.max_airspeed_mps,
        max_climb_mps=min(
            limits.max_climb_mps, speed * math.sin(math.radians(limits.max_climb_fpa_deg))
        ),
        max_sink_mps=min(
            limits.max_sink_mps, speed * math.sin(math.radians(limits.max_descent_fpa_deg))
        ),
        waypoint_radius_m=limits.acceptance_radius_m,
    )
    guardian = Guardian(
        config=gcfg, separation_minima=request.separation, planner=settings, airframe=airframe
    )
    guardian.set_operator_mission(operator)
    perfect = opt.perfect or opt.clairvoyant
    generator = _generator(scenario, frame, opt.seed, perfect)
    model = generator.model
    ground = ground_speed_mps(speed, math.radians(origin.course_deg), opt.wind.enu_mps[:2])
    if ground < MIN_GROUND_SPEED_FRACTION * speed:
        raise ValueError(
            f"closed loop: wind {opt.wind}: ground speed {ground:.1f} m/s along the leg at "
            f"{speed:.1f} m/s airspeed; expected >= {MIN_GROUND_SPEED_FRACTION:g} of it"
        )
    duration = request.end_m[1] / ground
    t_end = TIMEOUT_FACTOR * duration + 60.0
    if opt.until_s is not None:
        t_end = min(t_end, opt.until_s)
    truths = [
        opt.tracks.get(i.id)
        or scripted_track(i, (*scenario.manoeuvres, *opt.manoeuvres), t_end, step)
        for i in request.intruders
    ]
    # the track table believes the reports are as good as the error model makes them
    traffic = TrafficConfig(
        max_range_m=None,
        max_relative_alt_m=None,
        position_sigma_h_m=model.position_sigma_h_m,
        velocity_sigma_h_mps=model.velocity_sigma_h_mps,
        position_sigma_v_m=model.position_sigma_v_m,
        velocity_sigma_v_mps=model.vertical_rate_sigma,
    )
    table = (
        ClairvoyantTable(traffic, truths, frame, t_end) if opt.clairvoyant else TrackTable(traffic)
    )
    report_fn: Reporter = opt.reporter or generator.reports
    rate = scenario.adsb.rate_hz if scenario.adsb else 1.0
    controller = opt.controller
    replan = controller.period_s if controller is not None else gcfg.replan_period_s
    if replan <= 0:
        raise ValueError(f"closed loop: controller period {replan}: expected > 0")
    end_e, end_n = to_local(*end)
    flown_local: list[tuple[float, float, float, float]] = []
    next_report, next_tick = 0.0, 0.0
    pending: tuple[float, Decision] | None = None
    replans = uploads = 0
    decisions: list[str] = []
    plan_ms: list[float] = []
    current = end_index
    known: frozenset[str] = frozenset()  # the intruders the last tick saw in conflict
    # the guardian is told the wind (a real one reads the autopilot's estimate)
    wind_en = (opt.wind.enu_mps[0], opt.wind.enu_mps[1])
    t = 0.0
    reached = False
    max_fpa = 0.0
    while t <= t_end:
        st = aircraft.state
        flown_local.append((t, st.east_m, st.north_m, st.alt_msl_m))
        if st.ground_speed_mps > 1:
            max_fpa = max(max_fpa, abs(math.degrees(math.atan2(st.climb_mps, st.ground_speed_mps))))
        if math.hypot(st.east_m - end_e, st.north_m - end_n) < END_RADIUS_M:
            reached = True
            break
        # with no avoidance nothing listens to the traffic: no reports to make
        reporting = opt.avoid and t >= next_report - 1e-9
        ticking = opt.avoid and t >= next_tick - 1e-9

        def ownship(t: float = t, st: AircraftState = st) -> OwnshipState:
            lat, lon = _geodetic(local, st.east_m, st.north_m)
            alt = st.alt_msl_m
            return OwnshipState(
                system_id=1,
                time_s=t,
                lat_deg=float(lat),
                lon_deg=float(lon),
                alt_msl_m=float(alt),
                relative_alt_m=float(alt - home.alt_msl_m),
                velocity_ned_mps=(st.ground_north_mps, st.ground_east_mps, -st.climb_mps),
                heading_deg=st.heading_deg,
                home=home,
                fix_type=3,
                armed=True,
            )

        if reporting:
            next_report += 1.0 / rate
            # the table has no range or altitude gates here (it hears every intruder), so
            # it needs no ownship to admit a report: one geodetic fix less per report
            for report in report_fn([tr.state(t) for tr in truths], t):
                table.update(report, t)
        if pending is not None and t >= pending[0] - 1e-9:
            decision = pending[1]
            pending = None
            assert decision.mission is not None and decision.current_index is not None
            fly(decision.mission, decision.current_index)
            current = decision.current_index
            guardian.confirm(decision, True, t)
            uploads += 1
        watching = reporting and opt.watch and controller is None and pending is None
        if ticking or (opt.avoid and watching):
            route = state["route"]
            if aircraft.route and route.tags:
                current = route.tags[min(aircraft.route_index, len(route.tags) - 1)]
        if (
            opt.avoid
            and watching
            and not ticking
            and guardian.conflicts(
                t,
                ownship(),
                table.picture(t),
                current,
                within_s=WATCH_LEAD_S,
                wind_en_mps=wind_en,
            )
            - known
        ):
            ticking = True  # a new conflict: replan now, and the timer restarts from here
            next_tick = t
        if ticking:
            next_tick += replan
            if controller is not None:
                item = current
                ctx = ControlContext(
                    now_s=t,
                    aircraft=aircraft,
                    table=table,
                    ownship_fn=ownship,
                    frame=local,
                    mission_item=item,
                    resume=lambda item=item: fly(operator, item),  # type: ignore[misc]
                )
                tick0 = time.perf_counter()
                note = controller.tick(ctx)
                plan_ms.append((time.perf_counter() - tick0) * 1e3)
                if note is not None:
                    uploads += 1
                    decisions.append(f"{t:.0f}s {note}")
            else:
                decision = guardian.tick(
                    t, ownship(), table.picture(t), current, wind_en_mps=wind_en
                )
                known = frozenset(th.intruder for th in decision.threats)
                if decision.plan is not None:
                    replans += 1
                    plan_ms.append(decision.plan.total_ms)
                if decision.action != "keep" or decision.plan is not None:
                    decisions.append(f"{t:.0f}s {decision.action}: {decision.reason}")
                if decision.uploads and pending is None:
                    pending = (t + UPLOAD_LATENCY_S, decision)
        aircraft.step(step)
        t += step
    arr = np.array(flown_local)
    lat, lon, alt = local.to_geodetic(arr[:, 1], arr[:, 2], arr[:, 3])
    px, py, pz = frame.to_path(lat, lon, alt)
    flown_local = list(zip(arr[:, 0], px, py, pz, strict=True))
    flown = tuple(Node(t_s=a, x_m=b, y_m=c, z_m=d) for a, b, c, d in flown_local)
    truth = {tr.id: tr.positions(arr[:, 0]) for tr in truths}
    los, ratio = _true_separation(flown, truth, request.separation)
    zs = np.array([n.z_m for n in flown])
    length = float(sum(math.dist(a.position_m, b.position_m) for a, b in itertools.pairwise(flown)))
    return SimResult(
        scenario=scenario.name,
        los_seconds=los,
        min_separation_ratio=ratio,
        max_elevation_change_m=float(np.max(np.abs(zs - (request.start_m[2])))),
        max_climb_angle_deg=max_fpa,
        path_length_m=length,
        replans=replans,
        uploads=uploads,
        wall_s=time.perf_counter() - wall0,
        sim_s=float(arr[-1, 0]),
        reached_end=reached,
        remaining_m=math.dist(flown[-1].position_m, request.end_m),
        flown=flown,
        truth=truth,
        decisions=tuple(decisions),
        plan_ms=tuple(plan_ms),
    )


LOCAL_FIX_STEPS = 2
"""Corrections of :func:`_geodetic`: the first guess is metres off at 10 km, each step
squares the relative error (1e-5 m after two at 20 km)."""


def _geodetic(local: PathFrame, east_m: float, north_m: float) -> tuple[float, float]:
    """Latitude and longitude of a point of the aircraft's ``local`` frame: a guess from
    the local radii of curvature, corrected through the exact forward transform (one
    pymap3d call each, where the exact inverse iterates its own: ~10x cheaper, and the
    ownship is fixed once a second for the guardian's watch)."""
    o = local.origin
    lat, lon, _ = displace(o.lat_deg, o.lon_deg, o.alt_msl_m, north_m, east_m, 0.0)
    for _ in range(LOCAL_FIX_STEPS):
        x, y, _ = local.to_path(lat, lon, o.alt_msl_m)
        lat, lon, _ = displace(lat, lon, o.alt_msl_m, north_m - float(y), east_m - float(x), 0.0)
    return lat, lon


def _start_state(
    course_deg: float, alt_msl_m: float, airspeed_mps: float, wind: Wind
) -> AircraftState:
    """Flying the course at the start, crabbed into the wind (so it starts on the line)."""
    course = math.radians(course_deg)
    we, wn, _ = wind.enu_mps
    right = we * math.cos(course) - wn * math.sin(course)
    heading = course - math.asin(max(-1.0, min(1.0, right / airspeed_mps)))
    return AircraftState(
        time_s=0.0,
        east_m=0.0,
        north_m=0.0,
        alt_msl_m=alt_msl_m,
        heading_deg=math.degrees(heading) % 360.0,
        airspeed_mps=airspeed_mps,
        ground_east_mps=airspeed_mps * math.sin(heading) + we,
        ground_north_mps=airspeed_mps * math.cos(heading) + wn,
    )


def _airspeed_mission(mission: Mission) -> Mission:
    """The operator's leg at its cruise *airspeed* (as a fixed-wing mission flies): in
    calm air the same flight as a ground-speed item, in wind the ground speed follows it."""
    items = tuple(
        replace(it, param1=float(SPEED_TYPE_AIRSPEED))
        if it.command == MavCmd.DO_CHANGE_SPEED
        else it
        for it in mission.items
    )
    return replace(mission, items=items)


def _true_separation(
    flown: tuple[Node, ...], truth: dict[str, np.ndarray], minima: Any
) -> tuple[float, float]:
    """LOS seconds and the smallest ratio against the true (piecewise-linear) tracks."""
    if len(flown) < 2 or not truth:
        return 0.0, math.inf
    t = np.array([node.t_s for node in flown])
    own = np.array([node.position_m for node in flown])
    report = separation.check_tracks(t, own, truth, minima)
    return report.los_seconds, report.min_ratio
