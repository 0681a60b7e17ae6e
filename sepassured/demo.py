"""``sepassured demo``: the real daemon, the simulated autopilot and injected traffic.

Everything talks real MAVLink over UDP on 127.0.0.1 (OS-chosen ports): the simulated
autopilot (:mod:`sepassured.sim.autopilot`) flies the operator's mission (start node to
end node of the scenario, placed on the Earth at its ``origin`` or at
:data:`sepassured.sim.closedloop.DEFAULT_ORIGIN`); the daemon (:mod:`sepassured.daemon`)
connects to it with its pymavlink link and its MAVSDK mission adapter; the injector
(:mod:`sepassured.inject`) sends the scenario's intruders as ADSB_VEHICLE with
the 91.227 error model into the autopilot, which forwards them to the daemon, as
PX4/ArduPilot do. All three run on one :class:`~sepassured.sim.clock.ScaledTimeLoop`, so
the flight can run faster than life.

The summary scores the *true* flight (the autopilot's recorded states) against the
*true* intruder tracks (the scenario's constant-velocity intruders) in continuous time
(:func:`sepassured.separation.check_tracks`).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import tempfile
import time
from collections.abc import Callable, Coroutine, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from sepassured import separation
from sepassured.config import Config, parse_config
from sepassured.daemon import Daemon
from sepassured.geo import PathFrame
from sepassured.inject import Injector, placement_from_origin, scenario_intruders
from sepassured.mavlink.modes import FlightMode
from sepassured.model.missions import Flavour, Mission
from sepassured.model.plan import Node
from sepassured.model.wind import CALM, Wind
from sepassured.scenario import Scenario
from sepassured.sim.aircraft import AircraftLimits
from sepassured.sim.autopilot import SimAutopilot, SimAutopilotConfig, SimState
from sepassured.sim.closedloop import DEFAULT_ORIGIN, END_RADIUS_M
from sepassured.sim.route import LEG_WAYPOINT_INDEX, leg_mission

log = logging.getLogger(__name__)

START_GRACE_S = 5.0
"""Loop seconds the daemon gets to connect and download the mission before traffic."""
POLL_S = 1.0
"""How often (loop seconds) the demo looks at the flight."""


@dataclass(frozen=True, slots=True, kw_only=True)
class DemoResult:
    scenario: str
    flavour: str
    los_seconds: float
    min_separation_ratio: float
    max_elevation_change_m: float
    uploads: int
    restores: int
    replans: int
    reports_sent: int
    operator_restored: bool
    reached_end: bool
    sim_s: float
    wall_s: float
    drops: dict[str, int]
    flown: tuple[Node, ...]
    truth: dict[str, np.ndarray]


def _operator_mission(
    scenario: Scenario, origin_scenario: Scenario
) -> tuple[Mission, tuple[Any, Any, PathFrame]]:
    frame = placement_from_origin(origin_scenario).frame
    request = scenario.to_request()
    start = frame.to_geodetic(0.0, 0.0, request.start_m[2])
    end = frame.to_geodetic(0.0, request.end_m[1], request.end_m[2])
    return leg_mission(end, request.speed_mps), (start, end, frame)


WALL_TIMEOUTS_S = {"connect_timeout_s": 10.0, "call_timeout_s": 10.0, "verify_timeout_s": 3.0}
"""MAVSDK's calls take wall time: their timeouts, in loop seconds, grow with the time scale."""


def demo_config(
    port: int,
    scenario: Scenario,
    state_dir: Path,
    *,
    replan_period_s: float,
    flavour: Flavour,
    time_scale: float = 1.0,
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
) -> Config:
    """The daemon's configuration for the demo: both links to the autopilot's port.
    ``overrides``: config sections whose keys replace (or add to) the demo's."""
    sep = scenario.separation
    request = scenario.to_request()
    timeouts = {k: min(v * time_scale, 600.0) for k, v in WALL_TIMEOUTS_S.items()}
    doc: dict[str, dict[str, Any]] = {
        # loop seconds: on a fast loop a GIL-held planning tick is many of them
        "mavlink": {
            "url": f"udpout:127.0.0.1:{port}",
            "heartbeat_timeout_s": min(10.0 * max(time_scale / 10, 1.0), 600.0),
        },
        "mavsdk": {"url": f"udpout://127.0.0.1:{port}", "autopilot": flavour, **timeouts},
        "separation": {
            "preset": "custom",
            "horizontal": f"{sep.horizontal_m} m",
            "vertical": f"{sep.vertical_m} m",
        },
        "planner": {"nodes": scenario.settings.nodes},
        "guardian": {
            "replan_period_s": replan_period_s,
            "horizon": f"{1.05 * request.end_m[1]:.0f} m",
            "min_upload_interval_s": 5.0,
        },
        "traffic": {"max_range": "60 nmi"},
        "service": {"state_dir": str(state_dir), "restore_mission_on_shutdown": True},
    }
    for section, values in (overrides or {}).items():
        doc[section] = {**doc.get(section, {}), **values}
    return parse_config(doc, "demo")


@dataclass(frozen=True, slots=True, kw_only=True)
class Encounter:
    """A scenario placed on the Earth for a flight with the simulated autopilot: the
    autopilot's configuration (airborne at the start node, armed in AUTO, flying the
    operator's one-leg mission to the end node), the path frame and the end node."""

    scenario: Scenario
    """The scenario with its origin (``DEFAULT_ORIGIN`` when it had none)."""
    autopilot: SimAutopilotConfig
    operator: Mission
    frame: PathFrame
    end: tuple[float, float, float]
    """The end node (lat_deg, lon_deg, alt_msl_m)."""


def place_encounter(scenario: Scenario, flavour: Flavour, wind: Wind = CALM) -> Encounter:
    """``scenario`` placed at its origin (or ``DEFAULT_ORIGIN``), with the autopilot that
    flies it in ``wind`` (see :class:`Encounter`)."""
    origin_scenario = scenario if scenario.origin else replace(scenario, origin=DEFAULT_ORIGIN)
    operator, (start, end, frame) = _operator_mission(scenario, origin_scenario)
    request = scenario.to_request()
    speed = request.speed_mps
    course = origin_scenario.origin.course_deg if origin_scenario.origin else 0.0
    ap_cfg = SimAutopilotConfig(
        flavour=flavour,
        home_lat_deg=float(start[0]),
        home_lon_deg=float(start[1]),
        home_alt_msl_m=float(start[2]),
        airborne=True,
        start_alt_msl_m=float(start[2]),
        start_heading_deg=course,
        armed=True,
        mode=FlightMode.AUTO,
        mission=operator.to_wire(flavour, LEG_WAYPOINT_INDEX),
        limits=AircraftLimits(
            cruise_airspeed_mps=speed,
            min_airspeed_mps=0.6 * speed,
            max_airspeed_mps=1.5 * speed,
            max_climb_fpa_deg=request.settings.max_climb_deg,
            max_descent_fpa_deg=request.settings.max_descent_deg,
        ),
        physics_hz=10.0,
        position_hz=5.0,
        record_period_s=1.0,
        wind_enu_mps=wind.enu_mps,
    )
    return Encounter(
        scenario=origin_scenario,
        autopilot=ap_cfg,
        operator=operator,
        frame=frame,
        end=(float(end[0]), float(end[1]), float(end[2])),
    )


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightScore:
    """The true flight scored against the true intruder tracks."""

    report: separation.SeparationReport
    flown: tuple[Node, ...]
    truth: dict[str, np.ndarray]
    max_elevation_change_m: float


def score_flight(encounter: Encounter, trajectory: Sequence[SimState], t0_s: float) -> FlightScore:
    """Score the autopilot's recorded states from ``t0_s`` (its clock, when the scenario's
    intruders are at their t = 0 positions) against the scenario's constant-velocity
    intruders, in continuous time (:func:`sepassured.separation.check_tracks`)."""
    frame = encounter.frame
    states = [s for s in trajectory if s.time_s >= t0_s]
    t = np.array([s.time_s - t0_s for s in states])
    lat = np.array([s.lat_deg for s in states])
    lon = np.array([s.lon_deg for s in states])
    alt = np.array([s.alt_msl_m for s in states])
    x, y, z = frame.to_path(lat, lon, alt)
    own = np.stack([x, y, z], axis=1)
    placement = placement_from_origin(encounter.scenario)
    truth = {
        i.id: np.array(i.position_m)[None, :] + np.array(i.velocity_mps)[None, :] * t[:, None]
        for i in scenario_intruders(encounter.scenario, placement)
    }
    report = separation.check_tracks(t, own, truth, encounter.scenario.separation)
    flown = tuple(
        Node(t_s=float(a), x_m=float(b), y_m=float(c), z_m=float(d))
        for a, b, c, d in zip(t, x, y, z, strict=True)
    )
    start_z = encounter.scenario.to_request().start_m[2]
    return FlightScore(
        report=report,
        flown=flown,
        truth=truth,
        max_elevation_change_m=float(np.max(np.abs(z - start_z))) if z.size else 0.0,
    )


async def run_demo(
    scenario: Scenario,
    *,
    flavour: Flavour = "ardupilot",
    seed: int = 0,
    replan_period_s: float | None = None,
    wind: Wind = CALM,
    progress: Callable[[str], None] | None = None,
    state_dir: Path | None = None,
    max_sim_s: float | None = None,
    alongside: Callable[[SimAutopilot, Daemon], Coroutine[Any, Any, None]] | None = None,
) -> DemoResult:
    """Fly ``scenario`` with the real daemon in the loop (run on a scaled loop to go fast).

    ``alongside(autopilot, daemon)`` runs next to the flight (tests use it to put bad
    input on the wire) and is cancelled when the flight ends."""
    asyncio.get_running_loop()
    wall0 = time.monotonic()
    encounter = place_encounter(scenario, flavour, wind)
    origin_scenario, frame, end = encounter.scenario, encounter.frame, encounter.end
    request = scenario.to_request()
    speed = request.speed_mps
    say = progress or (lambda _s: None)
    tmp = None
    if state_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="sepassured-demo-")
        state_dir = Path(tmp.name)
    try:
        async with SimAutopilot(encounter.autopilot, listen=[("127.0.0.1", 0)]) as ap:
            port = ap.ports[0]
            config = demo_config(
                port,
                scenario,
                state_dir,
                replan_period_s=replan_period_s or scenario.replan_period_s,
                flavour=flavour,
                time_scale=getattr(asyncio.get_running_loop(), "scale", 1.0),
            )
            daemon = Daemon(config)
            daemon_task = asyncio.create_task(daemon.run(), name="daemon")
            await asyncio.wait_for(daemon.ready.wait(), 60.0)
            say(f"daemon ready ({flavour}); autopilot on 127.0.0.1:{port}")
            t_inject = ap.time_s
            injector = Injector(
                origin_scenario,
                f"udpout:127.0.0.1:{port}",
                placement=placement_from_origin(origin_scenario),
                seed=seed,
                clock=lambda: ap.time_s - t_inject,
            )
            inject_task = asyncio.create_task(injector.run(), name="inject")
            side = (
                asyncio.create_task(alongside(ap, daemon), name="alongside")
                if alongside is not None
                else None
            )
            limit = max_sim_s or 2.0 * request.end_m[1] / speed + 120.0
            reached = False
            last_say = -math.inf
            try:
                while ap.time_s - t_inject < limit:
                    await asyncio.sleep(POLL_S)
                    st = ap.state
                    ex, ey, _ = frame.to_path(*end)
                    px, py, _ = frame.to_path(st.lat_deg, st.lon_deg, st.alt_msl_m)
                    if ap.time_s - last_say >= 120.0:
                        last_say = ap.time_s
                        say(
                            f"t = {ap.time_s - t_inject:6.0f} s  along {py:8.0f} m  alt "
                            f"{st.alt_msl_m:7.1f} m  tracks {len(daemon.traffic)}  uploads "
                            f"{len(daemon.uploads)}"
                        )
                    if math.hypot(px - ex, py - ey) < END_RADIUS_M:
                        reached = True
                        break
                    if inject_task.done() and inject_task.exception() is not None:
                        raise inject_task.exception()  # type: ignore[misc]
            finally:
                if side is not None:
                    side.cancel()
                    with contextlib.suppress(BaseException):
                        await side
                injector.stop()
                with contextlib.suppress(Exception):
                    await asyncio.wait_for(inject_task, 10.0)
                daemon.stop()
                with contextlib.suppress(Exception):
                    await asyncio.wait_for(daemon_task, 30.0)
            uploads = [u for u in daemon.uploads if u.ok]
            restores = sum(1 for u in uploads if u.action == "restore")
            replans = sum(1 for r in daemon.history if r.solve_ms is not None)
            restored = bool(uploads and uploads[-1].action == "restore") or not any(
                u.action == "upload" for u in uploads
            )
            trajectory = [s for s in ap.trajectory if s.time_s >= t_inject]
            sim_s = ap.time_s - t_inject
            drops = daemon.traffic.counters
    finally:
        if tmp is not None:
            tmp.cleanup()
    scored = score_flight(encounter, trajectory, t_inject)
    report = scored.report
    return DemoResult(
        scenario=scenario.name,
        flavour=flavour,
        los_seconds=report.los_seconds,
        min_separation_ratio=report.min_ratio,
        max_elevation_change_m=scored.max_elevation_change_m,
        uploads=len(uploads),
        restores=restores,
        replans=replans,
        reports_sent=injector.stats.sent,
        operator_restored=restored,
        reached_end=reached,
        sim_s=sim_s,
        wall_s=time.monotonic() - wall0,
        drops=dict(drops),
        flown=scored.flown,
        truth=scored.truth,
    )
