"""Traffic injection: a scenario's intruders as ADSB_VEHICLE reports on a MAVLink link,
placed on the Earth and corrupted by the ADS-B error model (``sepassured inject`` and
``sepassured demo`` drive it; the command's docstring says how it places them).

Placement: by the scenario's ``origin``, or at the ownship (``origin_from_ownship``):
the start node where the autopilot's GLOBAL_POSITION_INT says it is, the path frame's
``y`` along the mission leg being flown (downloaded through :mod:`sepassured.mission`)
or else along the ownship's course over ground.

:class:`Injector` sends the reports; :class:`Placement`, :func:`wait_for_ownship`,
:func:`leg_course` and :func:`scenario_intruders` are the pieces it is built from.
``clock`` returns *scenario* seconds (any origin, e.g. a simulated autopilot's
``time_s``); without it scenario time is ``time_scale`` x the event loop's clock.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from sepassured.errors import InputError, LinkError, MissionError, ScenarioError
from sepassured.geo import Geodetic, PathFrame
from sepassured.leg import wait_for_leg
from sepassured.mavlink.link import Link
from sepassured.mavlink.modes import FLAVOUR_OF_AUTOPILOT
from sepassured.mavlink.url import parse_url
from sepassured.model.events import (
    GlobalPosition,
    Heartbeat,
    LinkState,
    MissionCurrent,
    TrafficReport,
)
from sepassured.model.missions import Flavour, Mission, neutral_index
from sepassured.model.plan import IntruderState
from sepassured.scenario import Scenario
from sepassured.sim.adsb import AdsbErrorModel, AdsbGenerator, default_identities
from sepassured.sim.truth import TrueTrack, scripted_track

log = logging.getLogger("sepassured.inject")

MAV_COMP_ID_ADSB = 156
"""The component id MAVLink reserves for an ADS-B receiver."""
DEFAULT_SYSTEM_ID = 1
"""Share the vehicle's system id, as a receiver wired to the companion computer does."""
DEFAULT_RATE_HZ = 1.0
"""ADS-B receivers hand on about one position per aircraft per second."""
OWNSHIP_TIMEOUT_S = 30.0
"""How long to wait for the autopilot's GLOBAL_POSITION_INT (SITL boots in ~10 s)."""
MIN_COURSE_SPEED_MPS = 2.0
"""Below this ground speed the velocity's direction is GNSS noise: use the heading."""
LINK_OPEN_TIMEOUT_S = 5.0
"""Opening a UDP socket takes milliseconds; this only catches a broken setup."""
MAVSDK_COMPONENT_ID = 190
"""MAVSDK's component id when reading the mission (MAV_COMP_ID_MISSIONPLANNER), apart
from the daemon's MAVSDK (195) so the autopilot's replies are not crossed."""
MISSION_CURRENT_WAIT_S = 2.0
"""After the first position, how long to wait for a MISSION_CURRENT (streamed at 1-2 Hz)."""
_IDLE_POLL_S = 0.05
"""With an external clock, how often to look at it while waiting for the next tick."""


@dataclass(frozen=True, slots=True, kw_only=True)
class Placement:
    """Where the scenario's path frame sits: ``frame``, and ``z_offset_m`` added to
    every scenario ``z`` (0 when the scenario's altitudes are already AMSL)."""

    frame: PathFrame
    z_offset_m: float = 0.0
    how: str = ""


@dataclass(frozen=True, slots=True, kw_only=True)
class SentReport:
    """One report as it went out: scenario time, the report, and the true intruder."""

    t_s: float
    report: TrafficReport
    intruder_id: str
    truth_time_s: float


@dataclass(slots=True, kw_only=True)
class InjectStats:
    """What has been sent so far (live while running)."""

    intruders: int = 0
    ticks: int = 0
    sent: int = 0
    dropped: int = 0
    """Reports the error model dropped (not sent on purpose)."""
    send_failed: int = 0
    """Reports the link could not send (no peer yet on ``udpin``, or a socket error)."""
    scenario_s: float = 0.0
    wall_s: float = 0.0
    per_intruder: dict[str, int] = field(default_factory=dict)

    def line(self) -> str:
        return (
            f"{self.intruders} intruders, {self.sent} reports sent"
            f" ({self.dropped} dropped by the error model"
            + (f", {self.send_failed} not sendable" if self.send_failed else "")
            + f"), scenario {self.scenario_s:.1f} s, wall {self.wall_s:.1f} s"
        )


# --------------------------------------------------------------------------- placement


def placement_from_origin(scenario: Scenario) -> Placement:
    """The scenario's own ``origin`` (its frame's (0, 0) and ``y`` course on the Earth),
    moved to the start node and turned toward the end; ScenarioError if it has none."""
    o = scenario.origin
    if o is None:
        raise ScenarioError(
            scenario.source,
            "origin",
            "missing: give the scenario an origin (lat_deg, lon_deg, alt_msl_m, course_deg) "
            "or inject with --origin-from-ownship",
        )
    frame = PathFrame.from_origin(o.lat_deg, o.lon_deg, o.alt_msl_m, o.course_deg)
    (sx, sy, _), (ex, ey, _) = scenario.start_m, scenario.end_m
    if sx != 0.0 or sy != 0.0 or ex != 0.0:
        s_lat, s_lon, _ = frame.to_geodetic(sx, sy, o.alt_msl_m)
        e_lat, e_lon, _ = frame.to_geodetic(ex, ey, o.alt_msl_m)
        frame = PathFrame.from_waypoints(
            Geodetic(s_lat, s_lon, o.alt_msl_m), Geodetic(e_lat, e_lon, o.alt_msl_m)
        )
    return Placement(frame=frame, z_offset_m=0.0, how="the scenario's origin")


def placement_from_ownship(
    scenario: Scenario, position: GlobalPosition, course_deg: float
) -> Placement:
    """Start node at the ownship, ``y`` along ``course_deg``, altitudes shifted so the
    start node's ``z`` is the ownship's altitude."""
    frame = PathFrame.from_origin(
        position.lat_deg, position.lon_deg, position.alt_msl_m, course_deg
    )
    return Placement(
        frame=frame,
        z_offset_m=position.alt_msl_m - scenario.start_m[2],
        how=f"the ownship (system {position.system_id})",
    )


def ownship_course(position: GlobalPosition) -> float | None:
    """Course over ground (degrees), or the heading when slow; None if neither is known."""
    v_n, v_e, _ = position.velocity_ned_mps
    if math.hypot(v_n, v_e) >= MIN_COURSE_SPEED_MPS:
        return math.degrees(math.atan2(v_e, v_n)) % 360.0
    return position.heading_deg


@dataclass(frozen=True, slots=True, kw_only=True)
class OwnshipFix:
    """The ownship as first heard: position, the course the frame will take, and the
    latest MISSION_CURRENT heard by then (None if none)."""

    position: GlobalPosition
    course_deg: float
    course_from: str
    mission_current: MissionCurrent | None = None
    flavour: Flavour | None = None
    """From the autopilot's HEARTBEAT (MAV_AUTOPILOT 3 ArduPilot, 12 PX4), if heard."""


async def wait_for_ownship(
    link: Link, timeout_s: float, *, mission_current_wait_s: float = 0.0
) -> OwnshipFix:
    """The autopilot's first GLOBAL_POSITION_INT with a usable course (see
    :func:`ownship_course`); positions at exactly 0°, 0° (no fix yet) are skipped.
    With ``mission_current_wait_s`` > 0 it then listens that much longer for a
    MISSION_CURRENT if none came yet (autopilots stream it at 1-2 Hz).

    ``LinkError`` if no position arrives within ``timeout_s``.
    """
    last: GlobalPosition | None = None
    current: MissionCurrent | None = None
    flavour: Flavour | None = None
    fix: OwnshipFix | None = None
    no_fix = False
    try:
        async with asyncio.timeout(timeout_s):
            while fix is None:
                event = await link.recv()
                if isinstance(event, Heartbeat):
                    flavour = FLAVOUR_OF_AUTOPILOT.get(event.autopilot, flavour)
                elif isinstance(event, MissionCurrent):
                    current = event
                elif isinstance(event, GlobalPosition):
                    if event.lat_deg == 0.0 and event.lon_deg == 0.0:
                        no_fix = True  # what autopilots send before their GNSS fix
                        continue
                    last = event
                    course = ownship_course(event)
                    if course is not None:
                        v_n, v_e, _ = event.velocity_ned_mps
                        how = (
                            "its ground track"
                            if math.hypot(v_n, v_e) >= MIN_COURSE_SPEED_MPS
                            else "its heading"
                        )
                        fix = OwnshipFix(position=event, course_deg=course, course_from=how)
    except TimeoutError:
        what = (
            "the ownship neither moves nor reports a heading"
            if last is not None
            else "only 0°, 0° positions (no GNSS fix yet)"
            if no_fix
            else "no GLOBAL_POSITION_INT from an autopilot"
        )
        raise LinkError(
            f"{link.url_text}: {what} within {timeout_s:g} s "
            f"(autopilot system: {link.autopilot_system_id}); cannot place the scenario"
        ) from None
    if current is None and mission_current_wait_s > 0:
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(mission_current_wait_s):
                while current is None:
                    event = await link.recv()
                    if isinstance(event, MissionCurrent):
                        current = event
    return dataclasses.replace(fix, mission_current=current, flavour=flavour)


def leg_course(
    mission: Mission, current_index: int | None, position: GlobalPosition
) -> float | None:
    """The course (degrees) of the mission leg being flown: from the positional item
    before the current target (or from the ownship, when the target is the first) to
    the target, the first positional item at or after neutral ``current_index``.
    None when there is no such target or the leg has no length."""
    if current_index is None:
        return None
    target = next((it for it in mission.items[current_index:] if it.has_position), None)
    if target is None:
        return None
    before = [it for it in mission.items[: target.seq] if it.has_position]
    start = (
        Geodetic(before[-1].lat_deg, before[-1].lon_deg, 0.0)
        if before
        else Geodetic(position.lat_deg, position.lon_deg, 0.0)
    )
    try:
        frame = PathFrame.from_waypoints(start, Geodetic(target.lat_deg, target.lon_deg, 0.0))
    except ValueError:  # start and target coincide
        return None
    return frame.course_deg


async def mission_leg_course(
    url: str, fix: OwnshipFix, timeout_s: float
) -> tuple[float | None, str]:
    """Download the mission through MAVSDK at ``url`` and return the current leg's
    course (None if it cannot be had) and a sentence saying why not / which leg."""
    from sepassured.mission import MavsdkMissionAdapter, MissionAdapterSettings

    settings = MissionAdapterSettings(
        connect_timeout_s=timeout_s, call_timeout_s=timeout_s, component_id=MAVSDK_COMPONENT_ID
    )
    adapter = MavsdkMissionAdapter(url, flavour=fix.flavour, settings=settings)
    try:
        await adapter.connect()
        mission = await adapter.download()
        if fix.mission_current is not None:
            index = neutral_index(fix.mission_current.seq, adapter.flavour)
        else:
            index = await adapter.current_index()
    except MissionError as exc:
        return None, f"no mission leg ({exc})"
    finally:
        await adapter.close()
    course = leg_course(mission, index, fix.position)
    if course is None:
        return None, f"no mission leg to fly (current item {index}, {len(mission.items)} items)"
    return course, f"its mission leg to item {index}"


def scenario_intruders(scenario: Scenario, placement: Placement) -> tuple[IntruderState, ...]:
    """The scenario's intruders in the path frame (start node at the origin, ``y``
    toward the end), altitudes shifted by the placement's ``z_offset_m``."""
    out = []
    for i in scenario.to_request().intruders:
        x, y, z = i.position_m
        out.append(dataclasses.replace(i, position_m=(x, y, z + placement.z_offset_m)))
    return tuple(out)


MANOEUVRE_STEP_S = 0.1
"""Integration step of a scripted manoeuvre (0.05 m of a standard-rate turn at 250 kt)."""


def scenario_truths(scenario: Scenario, intruders: Sequence[IntruderState]) -> dict[str, TrueTrack]:
    """The true tracks of the ``intruders`` (``scenario_intruders``) that the scenario
    scripts manoeuvres for (the others fly straight on); after the last manoeuvre each
    flies straight on."""
    out = {}
    for i in intruders:
        mine = [m for m in scenario.manoeuvres if m.intruder == i.id]
        if mine:
            until = max(m.start_s + m.duration_s for m in mine) + 1.0
            out[i.id] = scripted_track(i, mine, until, MANOEUVRE_STEP_S)
    return out


def true_states(
    intruders: Sequence[IntruderState], truths: Mapping[str, TrueTrack], t_s: float
) -> list[IntruderState]:
    """Each intruder's true state at scenario time ``t_s``."""
    return [truths[i.id].state(t_s) if i.id in truths else i for i in intruders]


def true_positions(
    intruder: IntruderState, truths: Mapping[str, TrueTrack], t_s: np.ndarray
) -> np.ndarray:
    """``intruder``'s true positions (len, 3) at the scenario times ``t_s``: on its
    scripted track (``scenario_truths``), else straight on."""
    if intruder.id in truths:
        return truths[intruder.id].positions(t_s)
    p, v = np.array(intruder.position_m), np.array(intruder.velocity_mps)
    out: np.ndarray = p[None, :] + v[None, :] * (t_s - intruder.time_s)[:, None]
    return out


# --------------------------------------------------------------------------- injector


class Injector:
    """Sends a scenario's intruders as ADSB_VEHICLE (see the module docstring)."""

    def __init__(
        self,
        scenario: Scenario,
        to_url: str,
        *,
        placement: Placement | None = None,
        origin_from_ownship: bool = False,
        from_url: str | None = None,
        mission_url: str | None = None,
        rate_hz: float | None = None,
        seed: int | None = None,
        perfect: bool = False,
        model: AdsbErrorModel | None = None,
        duration_s: float | None = None,
        time_scale: float = 1.0,
        simulated: bool = True,
        clock: Callable[[], float] | None = None,
        system_id: int = DEFAULT_SYSTEM_ID,
        component_id: int = MAV_COMP_ID_ADSB,
        ownship_timeout_s: float = OWNSHIP_TIMEOUT_S,
        wait_leg: bool = False,
        record: bool = False,
        on_progress: Callable[[InjectStats], None] | None = None,
        progress_period_s: float = 1.0,
    ) -> None:
        for name, url in (("--to", to_url), ("--from", from_url)):
            if url is not None:
                try:
                    parse_url(url)
                except ValueError as exc:
                    raise InputError(name, "", str(exc)) from exc
        rate = (
            rate_hz
            if rate_hz is not None
            else (scenario.adsb.rate_hz if scenario.adsb is not None else DEFAULT_RATE_HZ)
        )
        if not (math.isfinite(rate) and rate > 0):
            raise InputError("--rate", "", f"expected a rate > 0 Hz, got {rate!r}")
        if not (math.isfinite(time_scale) and time_scale > 0):
            raise InputError("--time-scale", "", f"expected a factor > 0, got {time_scale!r}")
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s >= 0):
            raise InputError("--duration", "", f"expected seconds >= 0, got {duration_s!r}")
        if placement is None and not origin_from_ownship:
            placement = placement_from_origin(scenario)  # fails early without an origin
        self.scenario = scenario
        self.to_url = to_url
        self.from_url = from_url if from_url is not None else to_url
        self.mission_url = mission_url
        self.placement = placement
        self.origin_from_ownship = origin_from_ownship and placement is None
        self.rate_hz = float(rate)
        self.seed = seed
        if model is None:
            model = (
                AdsbErrorModel.perfect() if perfect else AdsbErrorModel.from_quality(scenario.adsb)
            )
        self.model = model
        self.duration_s = duration_s
        self.time_scale = float(time_scale)
        self.simulated = simulated
        self.clock = clock
        self.system_id = system_id
        self.component_id = component_id
        self.ownship_timeout_s = ownship_timeout_s
        self.wait_leg = wait_leg
        self.record = record
        self.on_progress = on_progress
        self.progress_period_s = progress_period_s
        self.history: list[SentReport] = []
        self.stats = InjectStats(intruders=len(scenario.intruders))
        try:
            self.link = Link(
                to_url, system_id=system_id, component_id=component_id, heartbeat_period_s=1.0
            )
        except ValueError as exc:  # a URL the link cannot serve (TCP, for now)
            raise InputError("--to", "", str(exc)) from exc
        self.ownship_link: Link | None = None
        self._by_icao: dict[int, str] = {}
        self._stop = asyncio.Event()

    def stop(self) -> None:
        """End ``run`` at the next tick (it returns the stats)."""
        self._stop.set()

    async def run(self) -> InjectStats:
        """Place the scenario (waiting for the ownship if asked), then send until the
        duration is reached or :meth:`stop`; links are closed on the way out.

        ``LinkError`` if a link cannot be opened or the ownship is not heard."""
        tasks = [asyncio.create_task(self.link.run(), name="inject-link")]
        if self.origin_from_ownship and self.from_url != self.to_url:
            self.ownship_link = Link(
                self.from_url,
                system_id=self.system_id,
                component_id=self.component_id,
                heartbeat_period_s=1.0,
            )
            tasks.append(asyncio.create_task(self.ownship_link.run(), name="inject-ownship"))
        try:
            await self._open(self.link)
            if self.origin_from_ownship:
                own = self.ownship_link or self.link
                await self._open(own)
                if self.wait_leg:
                    await wait_for_leg(own, self.ownship_timeout_s)
                fix = await wait_for_ownship(
                    own,
                    self.ownship_timeout_s,
                    mission_current_wait_s=MISSION_CURRENT_WAIT_S if self.mission_url else 0.0,
                )
                course, how = fix.course_deg, fix.course_from
                if self.mission_url is not None:
                    leg, why = await mission_leg_course(
                        self.mission_url, fix, self.ownship_timeout_s
                    )
                    if leg is None:
                        log.warning("inject: %s; using %s", why, how)
                    else:
                        course, how = leg, why
                self.placement = placement_from_ownship(self.scenario, fix.position, course)
                self.placement = dataclasses.replace(
                    self.placement, how=f"{self.placement.how}, course from {how}"
                )
                log.info("inject: placed at %s", self.placement)
                if self.ownship_link is not None:
                    self.ownship_link.close()
            await self._inject()
        finally:
            self.link.close()
            if self.ownship_link is not None:
                self.ownship_link.close()
            for t in tasks:
                # Link.run returns promptly after close(); cancel it only if it does not.
                with contextlib.suppress(TimeoutError, asyncio.CancelledError, Exception):
                    async with asyncio.timeout(1.0):
                        await asyncio.shield(t)
                t.cancel()
        return self.stats

    async def _open(self, link: Link) -> None:
        try:
            await link.wait_state(
                LinkState.WAITING,
                LinkState.CONNECTED,
                LinkState.STALE,
                timeout_s=LINK_OPEN_TIMEOUT_S,
            )
        except TimeoutError:
            raise LinkError(f"{link.url_text}: could not open: {link.last_error}") from None

    async def _inject(self) -> None:
        assert self.placement is not None
        loop = asyncio.get_running_loop()
        intruders = scenario_intruders(self.scenario, self.placement)
        truths = scenario_truths(self.scenario, intruders)
        gen = AdsbGenerator(
            self.placement.frame,
            self.model,
            seed=self.seed,
            simulated=self.simulated,
            identities=default_identities(i.id for i in intruders),
            system_id=self.system_id,
            component_id=self.component_id,
        )
        self.stats.per_intruder = {i.id: 0 for i in intruders}
        self._by_icao = {gen.identity(i.id).icao_address: i.id for i in intruders}
        wall0 = loop.time()
        clock0 = self.clock() if self.clock is not None else 0.0

        def now_s() -> float:
            if self.clock is not None:
                return self.clock() - clock0
            return (loop.time() - wall0) * self.time_scale

        period = 1.0 / self.rate_hz
        next_progress = 0.0
        k = 0
        while not self._stop.is_set():
            t_k = k * period
            if self.duration_s is not None and t_k > self.duration_s + 1e-9:
                break
            while (lag := t_k - now_s()) > 0 and not self._stop.is_set():
                wait = lag / self.time_scale
                if self.clock is not None:
                    wait = min(wait, _IDLE_POLL_S)
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(wait):
                        await self._stop.wait()
            if self._stop.is_set():
                break
            sample_reports = gen.reports(true_states(intruders, truths, t_k), t_k)
            self._send(sample_reports, t_k, gen)
            self.stats.ticks += 1
            self.stats.dropped = gen.counters["dropped"]
            self.stats.scenario_s = t_k
            self.stats.wall_s = loop.time() - wall0
            if self.on_progress is not None and self.stats.wall_s >= next_progress:
                next_progress = self.stats.wall_s + self.progress_period_s
                self.on_progress(self.stats)
            k += 1
        self.stats.wall_s = loop.time() - wall0

    def _send(self, reports: list[TrafficReport], t_s: float, gen: AdsbGenerator) -> None:
        sample = gen.last_sample
        truth = (
            dict(zip(sample.ids, sample.truth_time_s.tolist(), strict=True))
            if sample is not None
            else {}
        )
        for report in reports:
            ident = self._by_icao[report.icao_address]
            try:
                ok = self.link.send_nowait(report)
            except ValueError as exc:  # a value the wire cannot hold: say so, keep going
                log.warning("intruder %s: cannot encode its report: %s", ident, exc)
                ok = False
            if not ok:
                self.stats.send_failed += 1
                continue
            self.stats.sent += 1
            self.stats.per_intruder[ident] += 1
            if self.record:
                self.history.append(
                    SentReport(
                        t_s=t_s,
                        report=report,
                        intruder_id=ident,
                        truth_time_s=truth.get(ident, t_s),
                    )
                )


# --------------------------------------------------------------------------- CLI
