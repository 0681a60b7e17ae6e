"""The rig of the fail-safe tests (``tests/test_failsafe_*.py``, issue 10): the real
daemon against the simulated autopilot on 127.0.0.1, with real pymavlink bytes and real
MAVSDK, flying a SITL-sized head-on (``sitl/scenarios/sitl_head_on.yaml``: one intruder
6 km ahead at the ownship's altitude, closing at 52 m/s) on an accelerated clock.

* :class:`Rig` (``async with``): the simulated autopilot flying the operator's one-leg
  mission, a ground station peer that hears what the daemon says (:class:`GroundStation`),
  the daemon (started, stopped, crashed and started again as a test needs), the
  scenario's intruder injected with the 91.227 error model, and the score of the true
  flight against the true intruder track (``sepassured.demo.score_flight``).
* :class:`Figures`: what an attack measured (ticks, RSS, uploads, messages to the ground
  station, recovery times); :func:`table` prints them (``tests/failsafe_table.py``).

Times are the autopilot's simulated seconds (the event loop's clock runs ``TIME_SCALE``
times the wall clock); tick times are wall milliseconds, as the daemon measures them.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import math
import os
import socket
import statistics
import time
from collections.abc import Awaitable, Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar, cast

from sepassured.config import Config
from sepassured.daemon import Daemon
from sepassured.demo import Encounter, FlightScore, demo_config, place_encounter, score_flight
from sepassured.inject import Injector, placement_from_origin, scenario_intruders
from sepassured.mavlink.codec import MavCodec
from sepassured.model.events import Collision, Heartbeat, StatusText
from sepassured.model.missions import Flavour, Mission
from sepassured.model.plan import IntruderState
from sepassured.reconcile import missions_match
from sepassured.scenario import Scenario, load_scenario
from sepassured.sim.adsb import AdsbErrorModel, AdsbGenerator, IntruderIdentity, default_identities
from sepassured.sim.autopilot import SimAutopilot
from sepassured.sim.clock import run_scaled

T = TypeVar("T")
ROOT = Path(__file__).resolve().parent.parent
HEAD_ON = load_scenario(ROOT / "sitl" / "scenarios" / "sitl_head_on.yaml")
TIME_SCALE = float(os.environ.get("SEPASSURED_FAILSAFE_TIME_SCALE", "20"))
"""Simulated seconds per wall second. At x40 a replan tick of 75 ms wall is 3 s of the
daemon's clock, which its 3-s grace for MISSION_CURRENT after an upload does not
survive (it then downloads again and again, and acts late); x20 keeps it honest."""
DAEMON_COMPONENT = 191
"""The daemon's MAVLink component (MAV_COMP_ID_ONBOARD_COMPUTER)."""
GCS_IDS = (255, 190)
"""The ground station's system and component (QGroundControl's)."""
CPA_S = 115.0
"""Scenario seconds to the head-on's closest approach without avoidance."""
READY_S = 120.0
"""Simulated seconds a daemon gets to connect and download the mission (MAVSDK's
connection takes about a wall second: 40 at x40)."""


def run(main: Awaitable[Any], scale: float = TIME_SCALE) -> Any:
    """Run ``main`` on the accelerated loop."""
    return run_scaled(main, scale)


def on_a_rig(
    flavour: Flavour,
    state_dir: Path,
    attack: Callable[[Rig], Awaitable[T]],
    scale: float = TIME_SCALE,
) -> T:
    """``attack`` on a fresh :class:`Rig` (its result: the figures, or what holds them)."""

    async def main() -> T:
        async with Rig(flavour, state_dir) as rig:
            return await attack(rig)

    result: T = run(main(), scale)
    return result


@dataclass(frozen=True, slots=True, kw_only=True)
class Heard:
    t_s: float
    """The autopilot's clock when it arrived."""
    event: StatusText | Collision


class GroundStation(asyncio.DatagramProtocol):
    """A ground station: a UDP peer of the autopilot that sends its HEARTBEAT every second
    and keeps every STATUSTEXT and COLLISION it hears (the autopilot forwards the
    daemon's), with the autopilot's time."""

    def __init__(self, clock: Callable[[], float]) -> None:
        self.clock = clock
        self.codec = MavCodec(*GCS_IDS)
        self.heard: list[Heard] = []
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)  # a datagram endpoint's

    def datagram_received(self, data: bytes, addr: tuple[Any, ...]) -> None:
        for event in self.codec.feed(data, datagram=True):
            if isinstance(event, StatusText | Collision):
                self.heard.append(Heard(t_s=self.clock(), event=event))

    def send(self, raw: bytes) -> None:
        if self.transport is not None and not self.transport.is_closing():
            self.transport.sendto(raw)

    def texts(self, since_s: float = -math.inf) -> list[str]:
        """What the daemon said (its STATUSTEXT, all ``DAA:``)."""
        return [
            h.event.text
            for h in self.heard
            if isinstance(h.event, StatusText)
            and h.event.component_id == DAEMON_COMPONENT
            and h.t_s >= since_s
        ]

    def mark(self) -> int:
        """How much has been heard so far (for ``first(after=...)``)."""
        return len(self.heard)

    def first(self, part: str, since_s: float = -math.inf, after: int = 0) -> float | None:
        """When the daemon first said something containing ``part`` (at or after the
        autopilot's time ``since_s``, and after the ``after`` first messages heard: the
        autopilot's clock moves in steps, so a message heard in the step a test acts in
        has that step's time too)."""
        return next(
            (
                h.t_s
                for h in self.heard[after:]
                if isinstance(h.event, StatusText)
                and h.event.component_id == DAEMON_COMPONENT
                and part in h.event.text
                and h.t_s >= since_s
            ),
            None,
        )

    def collisions(self) -> list[Collision]:
        return [
            h.event
            for h in self.heard
            if isinstance(h.event, Collision) and h.event.component_id == DAEMON_COMPONENT
        ]


class LogTail(logging.Handler):
    """The ``sepassured`` log lines, stamped with the autopilot's clock (for the
    assertions' messages and the bug reports)."""

    def __init__(self, clock: Callable[[], float]) -> None:
        super().__init__(logging.INFO)
        self.clock = clock
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        with contextlib.suppress(Exception):
            stamp = f"{self.clock():7.1f}"
            self.lines.append(f"{stamp} {record.levelname} {record.name}: {record.getMessage()}")

    def having(self, part: str) -> list[str]:
        return [line for line in self.lines if part in line]

    def tail(self, n: int = 40) -> str:
        return "\n".join(self.lines[-n:])


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing uses now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


class Emitter:
    """One transponder as a receiver hears it: ADSB_VEHICLE of ``truth(t)`` (the path
    frame's state at scenario time ``t``) at ``rate_hz`` with the 91.227 error model,
    from its own UDP socket into the autopilot, which forwards it to the daemon.
    ``sent`` counts the reports."""

    def __init__(
        self,
        rig: Rig,
        truth: Callable[[float], IntruderState],
        ident: IntruderIdentity,
        *,
        rate_hz: float = 1.0,
        start_s: float = 0.0,
        stop_s: float = math.inf,
        system_id: int = 77,
        seed: int = 7,
    ) -> None:
        self.rig = rig
        self.truth = truth
        self.rate_hz = rate_hz
        self.start_s, self.stop_s = start_s, stop_s
        self.gen = AdsbGenerator(
            rig.encounter.frame,
            AdsbErrorModel.from_quality(rig.encounter.scenario.adsb),
            seed=seed,
            identities={"emitter": ident},
        )
        self.codec = MavCodec(system_id=system_id, component_id=156)
        self.sent = 0

    async def run(self) -> None:
        rig = self.rig
        loop = asyncio.get_running_loop()
        tx, _ = await loop.create_datagram_endpoint(
            asyncio.DatagramProtocol, remote_addr=("127.0.0.1", rig.ap.ports[0])
        )
        try:
            await rig.fly_until(self.start_s)
            next_t = rig.t
            while rig.t < self.stop_s:
                state = dataclasses.replace(self.truth(rig.t), id="emitter")
                for report in self.gen.reports([state], rig.t):
                    tx.sendto(self.codec.encode(report))
                    self.sent += 1
                next_t += 1.0 / self.rate_hz
                await asyncio.sleep(max(0.0, next_t - rig.t))
        finally:
            tx.close()


def rss_mb() -> float:
    """This process's resident set size (VmRSS), MB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return math.nan


@dataclass(frozen=True, slots=True, kw_only=True)
class Figures:
    """What one attack measured."""

    attack: str
    flavour: str
    los_s: float
    min_ratio: float
    ticks: int
    tick_p50_ms: float
    tick_p99_ms: float
    rss_growth_mb: float
    uploads: int
    """Missions the autopilot accepted (avoidances, restores, repairs)."""
    gcs_texts: int
    """DAA STATUSTEXT the ground station heard."""
    collisions: int
    """COLLISION messages the ground station heard."""
    notes: Mapping[str, str] = field(default_factory=dict)
    """Attack-specific figures (recovery times, counters)."""


def percentile(values: list[float], q: float) -> float:
    if not values:
        return math.nan
    if len(values) == 1:
        return values[0]
    return float(statistics.quantiles(values, n=100, method="inclusive")[round(q) - 1])


class Rig:
    """The simulated autopilot, a ground station, the daemon(s) and the intruder."""

    def __init__(
        self,
        flavour: Flavour,
        state_dir: Path,
        *,
        scenario: Scenario = HEAD_ON,
        seed: int = 1,
        daemon_listens: bool = True,
        **overrides: Mapping[str, Any],
    ) -> None:
        self.flavour: Flavour = flavour
        self.state_dir = state_dir
        self.scenario = scenario
        self.seed = seed
        self.overrides = overrides
        self.encounter: Encounter = place_encounter(scenario, flavour)
        self.daemon_ports: tuple[int, int] | None = None
        """With ``daemon_listens`` (the shipped configuration's layout, as behind
        mavlink-router): the daemon's telemetry and MAVSDK ports on 127.0.0.1, which the
        autopilot sends its stream to; otherwise both links send to the autopilot's port
        (``udpout``, as the demo)."""
        out: list[tuple[str, int]] = []
        if daemon_listens:
            self.daemon_ports = (free_udp_port(), free_udp_port())
            out = [("127.0.0.1", p) for p in self.daemon_ports]
        self.ap = SimAutopilot(self.encounter.autopilot, listen=[("127.0.0.1", 0)], out=out)
        self.gcs = GroundStation(lambda: self.ap.time_s)
        self.log = LogTail(lambda: self.ap.time_s)
        self.daemon: Daemon | None = None
        self.daemons: list[Daemon] = []
        self.injector: Injector | None = None
        self.t0: float | None = None
        self._daemon_task: asyncio.Task[None] | None = None
        self._tasks: list[asyncio.Task[Any]] = []
        self._rss0 = math.nan
        self._log_level = logging.NOTSET

    # ------------------------------------------------------------------ lifecycle

    async def __aenter__(self) -> Rig:
        logger = logging.getLogger("sepassured")
        self._log_level = logger.level
        logger.setLevel(logging.INFO)
        logger.addHandler(self.log)
        await self.ap.start()
        loop = asyncio.get_running_loop()
        await loop.create_datagram_endpoint(
            lambda: self.gcs, remote_addr=("127.0.0.1", self.ap.ports[0])
        )
        self.background(self._gcs_heartbeat(), "gcs-heartbeat")
        return self

    async def __aexit__(self, *exc: object) -> None:
        try:
            if self.injector is not None:
                self.injector.stop()
            if self._daemon_task is not None and not self._daemon_task.done():
                await self.stop_daemon("test over")
            for task in self._tasks:
                task.cancel()
            for task in self._tasks:
                with contextlib.suppress(BaseException):
                    await task
            if self.gcs.transport is not None:
                self.gcs.transport.close()
            await self.ap.stop()
        finally:
            logger = logging.getLogger("sepassured")
            logger.removeHandler(self.log)
            logger.setLevel(self._log_level)

    def background(self, coro: Awaitable[Any], name: str) -> asyncio.Task[Any]:
        """Run ``coro`` until the rig closes."""
        task = asyncio.ensure_future(coro)
        task.set_name(name)
        self._tasks.append(task)
        return task

    async def _gcs_heartbeat(self) -> None:
        hb = Heartbeat(
            system_id=GCS_IDS[0],
            component_id=GCS_IDS[1],
            vehicle_type=6,  # MAV_TYPE_GCS
            autopilot=8,  # MAV_AUTOPILOT_INVALID
            base_mode=0,
            custom_mode=0,
            system_status=4,
        )
        while True:
            self.gcs.send(self.gcs.codec.encode(hb))
            await asyncio.sleep(1.0)

    # ------------------------------------------------------------------ the daemon

    def config(self, **sections: Mapping[str, Any]) -> Config:
        """The demo's daemon configuration for this autopilot, with the rig's overrides
        and then ``sections``."""
        merged: dict[str, dict[str, Any]] = {}
        if self.daemon_ports is not None:
            telemetry, missions = self.daemon_ports
            merged["mavlink"] = {"url": f"udpin:127.0.0.1:{telemetry}"}
            merged["mavsdk"] = {"url": f"udpin://127.0.0.1:{missions}"}
        for name, values in [*self.overrides.items(), *sections.items()]:
            merged[name] = {**merged.get(name, {}), **values}
        return demo_config(
            self.ap.ports[0],
            self.scenario,
            self.state_dir,
            replan_period_s=self.scenario.replan_period_s,
            flavour=self.flavour,
            time_scale=TIME_SCALE,
            overrides=merged,
        )

    async def start_daemon(
        self, config: Config | None = None, *, signals: bool = False, **kw: Any
    ) -> Daemon:
        """A new daemon (the previous one must be gone), ready: it has downloaded the
        autopilot's mission."""
        assert self._daemon_task is None or self._daemon_task.done(), "a daemon is running"
        daemon = Daemon(config or self.config(), **kw)
        self.daemon = daemon
        self.daemons.append(daemon)
        self._daemon_task = asyncio.create_task(
            daemon.run(install_signal_handlers=signals), name="daemon"
        )
        ready = asyncio.create_task(daemon.ready.wait())
        await asyncio.wait(
            {ready, self._daemon_task}, timeout=READY_S, return_when="FIRST_COMPLETED"
        )
        ready.cancel()
        if self._daemon_task.done():
            self._daemon_task.result()  # its exception, if it failed
            raise AssertionError(f"the daemon ended before it was ready:\n{self.log.tail()}")
        if not daemon.ready.is_set():
            raise AssertionError(f"the daemon was not ready in {READY_S} s:\n{self.log.tail()}")
        if self._rss0 != self._rss0:  # NaN: the first daemon
            self._rss0 = rss_mb()
        return daemon

    async def stop_daemon(self, reason: str = "test over", timeout_s: float = 60.0) -> float:
        """A clean stop (as SIGTERM); returns the simulated seconds it took."""
        assert self.daemon is not None and self._daemon_task is not None
        t = self.ap.time_s
        self.daemon.stop(reason)
        await self.wait_daemon(timeout_s)
        return self.ap.time_s - t

    async def wait_daemon(self, timeout_s: float = 60.0) -> None:
        """Until the daemon's task has ended (its exception, if it failed)."""
        assert self._daemon_task is not None
        done, _ = await asyncio.wait({self._daemon_task}, timeout=timeout_s)
        if not done:
            raise AssertionError(f"the daemon did not end within {timeout_s} s:\n{self.log.tail()}")
        self._daemon_task.result()

    async def crash_daemon(self) -> None:
        """The daemon dies on the spot (its tasks cancelled: no restore, nothing said),
        as from SIGKILL or a power cut of the companion computer."""
        assert self._daemon_task is not None
        self._daemon_task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await self._daemon_task

    @property
    def daemon_task(self) -> asyncio.Task[None] | None:
        return self._daemon_task

    # ------------------------------------------------------------------ the traffic

    def start_traffic(self, **injector: Any) -> Injector:
        """The scenario's intruder from now (scenario time 0), as ADSB_VEHICLE through the
        autopilot, with the 91.227 error model."""
        origin = self.encounter.scenario
        self.t0 = t0 = self.ap.time_s
        self.injector = Injector(
            origin,
            f"udpout:127.0.0.1:{self.ap.ports[0]}",
            placement=placement_from_origin(origin),
            seed=self.seed,
            clock=lambda: self.ap.time_s - t0,
            **injector,
        )
        self.background(self.injector.run(), "inject")
        return self.injector

    @property
    def t(self) -> float:
        """Scenario seconds since the traffic started (the autopilot's clock before)."""
        return self.ap.time_s - (self.t0 if self.t0 is not None else 0.0)

    def intruder_icao(self, index: int = 0) -> int:
        ids = [i.id for i in self.encounter.scenario.intruders]
        return default_identities(ids)[ids[index]].icao_address

    def intruder(self, index: int = 0) -> IntruderState:
        """The scenario's intruder in the path frame (its position at scenario time 0)."""
        origin = self.encounter.scenario
        return scenario_intruders(origin, placement_from_origin(origin))[index]

    def ownship_truth(self, t_s: float) -> IntruderState:
        """The ownship's true state now, as a path-frame state (``t_s`` its time)."""
        s = self.ap.state
        frame = self.encounter.frame
        x, y, z = frame.to_path(s.lat_deg, s.lon_deg, s.alt_msl_m)
        north, east, down = s.velocity_ned_mps
        vx, vy, vz = frame.velocity_to_path(s.lat_deg, s.lon_deg, north, east, -down)
        return IntruderState(
            id="ownship",
            position_m=(float(x), float(y), float(z)),
            velocity_mps=(float(vx), float(vy), float(vz)),
            time_s=t_s,
        )

    def emit(
        self, truth: Callable[[float], IntruderState], ident: IntruderIdentity, **kw: Any
    ) -> Emitter:
        """Start an :class:`Emitter` (until the rig closes)."""
        emitter = Emitter(self, truth, ident, **kw)
        self.background(emitter.run(), f"emit-{ident.icao_address:06X}")
        return emitter

    # ------------------------------------------------------------------ waiting, looking

    async def until(self, pred: Callable[[], object], within_s: float, what: str) -> float:
        """Wait (simulated seconds) until ``pred()``; the autopilot's time then."""
        deadline = self.ap.time_s + within_s
        while not pred():
            if self.ap.time_s > deadline:
                raise AssertionError(f"no {what} within {within_s:g} s:\n{self.log.tail()}")
            task = self._daemon_task
            if task is not None and task.done() and not task.cancelled() and task.exception():
                raise AssertionError(f"the daemon failed:\n{self.log.tail()}")
            await asyncio.sleep(0.25)
        return self.ap.time_s

    async def told(
        self, part: str, within_s: float, since_s: float = -math.inf, after: int = 0
    ) -> float:
        """Wait until the ground station heard the daemon say ``part`` (at or after the
        autopilot's time ``since_s``, after ``after`` messages: ``GroundStation.mark``);
        when it did."""
        await self.until(
            lambda: self.gcs.first(part, since_s, after) is not None, within_s, repr(part)
        )
        heard = self.gcs.first(part, since_s, after)
        assert heard is not None
        return heard

    async def fly_until(self, t_s: float) -> None:
        """Until scenario time ``t_s``."""
        while self.t < t_s:
            await asyncio.sleep(0.5)

    def avoidances(self) -> list[Any]:
        """Every avoidance accepted, of every daemon so far."""
        return [u for d in self.daemons for u in d.uploads if u.ok and u.action == "upload"]

    def restores(self) -> list[Any]:
        return [u for d in self.daemons for u in d.uploads if u.ok and u.action == "restore"]

    def held(self) -> Mission:
        """The mission the autopilot holds (neutral view)."""
        return Mission.from_wire(self.ap.mission, self.flavour)

    def holds(self, mission: Mission) -> bool:
        return missions_match(self.held(), mission)

    @property
    def operator(self) -> Mission:
        """The operator's mission the autopilot started with."""
        return self.encounter.operator

    def score(self) -> FlightScore:
        assert self.t0 is not None, "no traffic was started"
        return score_flight(self.encounter, self.ap.trajectory, self.t0)

    async def fly_encounter(self, *, restore_within_s: float = 150.0) -> FlightScore:
        """Fly past the closest approach until the daemon has restored the operator's
        mission and the ground station has heard it (the alert goes out after the
        upload, at the STATUSTEXT rate); the score of the flight."""
        await self.fly_until(CPA_S + 20.0)
        await self.until(lambda: self.restores(), restore_within_s, "restore")
        said = "DAA: clear of traffic, mission restored"
        await self.until(
            lambda: self.gcs.texts().count(said) >= len(self.restores()), 10.0, repr(said)
        )
        return self.score()

    def figures(self, attack: str, score: FlightScore | None = None, **notes: object) -> Figures:
        ticks = [r.tick_ms for d in self.daemons for r in d.history]
        s = score if score is not None else (self.score() if self.t0 is not None else None)
        return Figures(
            attack=attack,
            flavour=self.flavour,
            los_s=s.report.los_seconds if s else math.nan,
            min_ratio=s.report.min_ratio if s else math.nan,
            ticks=len(ticks),
            tick_p50_ms=percentile(ticks, 50),
            tick_p99_ms=percentile(ticks, 99),
            rss_growth_mb=rss_mb() - self._rss0,
            uploads=len(self.ap.uploads),
            gcs_texts=len(self.gcs.texts()),
            collisions=len(self.gcs.collisions()),
            notes={k: str(v) for k, v in notes.items()},
        )


def table(rows: Iterable[Figures]) -> str:
    """The attacks and their figures, as a Markdown table."""
    head = (
        "| attack | autopilot | LOS s | min sep. ratio | ticks | tick p50 / p99 ms | RSS +MB "
        "| uploads | GCS texts / COLLISION | measured |"
    )
    out = [head, "|" + "---|" * 10]
    for f in rows:
        notes = "; ".join(f"{k} {v}" for k, v in f.notes.items())
        ratio = "inf" if math.isinf(f.min_ratio) else f"{f.min_ratio:.2f}"
        out.append(
            f"| {f.attack} | {f.flavour} | {f.los_s:.1f} | {ratio} | {f.ticks} "
            f"| {f.tick_p50_ms:.1f} / {f.tick_p99_ms:.1f} | {f.rss_growth_mb:+.1f} "
            f"| {f.uploads} | {f.gcs_texts} / {f.collisions} | {notes} |"
        )
    return "\n".join(out)


def wall_s() -> float:
    return time.monotonic()
