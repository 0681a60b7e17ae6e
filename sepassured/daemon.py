"""The daemon: the pure pieces wired together on a real clock, in one asyncio TaskGroup.

    telemetry link ──► link-reader ──► ownship, traffic, wind, armed/mode, MISSION_CURRENT
         ▲                                       │
         │ STATUSTEXT, COLLISION, COMMAND_LONG   │ replan timer: Guardian.tick off the loop
         │                                       ▼
    gcs / command tasks ◄── alerts, threats ── Decision ──► mission keeper (MAVSDK):
                                                            download/reconcile, upload

Tasks (named): ``link``, ``link-reader``, ``startup`` (waits for the autopilot's
HEARTBEAT, builds and connects the MAVSDK adapter, reads the airframe's parameters,
first mission download, READY), ``replan``, ``mission`` (:mod:`sepassured.missionkeeper`),
``command`` (fallback and speed-reset COMMAND_LONGs), ``gcs`` (STATUSTEXT,
:mod:`sepassured.alerts`, :mod:`sepassured.groundstation`), ``watchdog``, ``status``, ``shutdown``.

Rules
-----
* **Acting**: a decision is carried out only when ``guardian.act_when`` allows
  (``always``; ``never``: advisory; ``armed-in-mission``: armed in the mission mode, link
  connected), and never while a download or upload is in progress, while the state
  cannot be saved. **A second sender claiming to be the autopilot** is never obeyed: the
  link delivers only the bound source's frames (:mod:`sepassured.mavlink.binding`), so
  the daemon goes on acting through the autopilot it is bound to and alerts the ground
  station while the impostor sends (a spoofer must not be able to switch avoidance off).
* **The airframe** (airspeeds, climb/sink limits, waypoint radius) is read from the
  autopilot's parameters at start (:mod:`sepassured.airframe`), the config filling gaps.
* **Wind** comes from the autopilot's estimate or VFR_HUD (:mod:`sepassured.wind`).
* **The autopilot's mission** is followed by the mission keeper; an autopilot restart
  (its boot time going back) or a link recovery is a reason to download it again.
* **Shutdown**: the operator's mission is put back only when its route is clear
  (:mod:`sepassured.shutdown`); the restore is retried until ``SHUTDOWN_BUDGET_S``, inside
  systemd's stop timeout. Otherwise the avoidance stays, and the log and the ground
  station say so.
* **Clock**: ``now_s`` is ``loop.time()``; tests run the whole daemon on
  :class:`sepassured.testing.VirtualTimeLoop`.

Public API: ``Daemon(config, *, link=None, uploader=None, notifier=None,
state_file=None, journal=None, offload=None)``, ``await run(install_signal_handlers=False)``
until :meth:`Daemon.stop`; ``ready``, ``status()``, ``counters``, ``history``
(:class:`TickRecord`), ``uploads``, ``commands_sent``, ``guardian``, ``operator_mission``;
``run_daemon(config) -> int`` for the CLI.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import signal
import time
from collections import Counter, deque
from collections.abc import Awaitable, Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.alerts import AlertQueue, collisions
from sepassured.command import (
    CommandExchange,
    CommandQueue,
    CommandRecord,
    default_speed_command,
)
from sepassured.config import Config
from sepassured.connect import (
    TelemetryLink,
    build_link,
    build_uploader,
    connect,
    read_airframe,
    wait_for_heartbeat,
)
from sepassured.decision import Decision
from sepassured.errors import MissionError
from sepassured.flightpath import airspeed_in_force
from sepassured.groundstation import flush_alerts, send_alerts
from sepassured.guardian import Guardian
from sepassured.journal import Journal
from sepassured.mavlink.modes import loiter_command
from sepassured.mission import MissionUploader
from sepassured.missionkeeper import MissionKeeper, UploadRecord, kv
from sepassured.model.events import (
    CommandAck,
    GlobalPosition,
    GnssFix,
    Heartbeat,
    HomePosition,
    LinkState,
    MavEvent,
    MissionCurrent,
    StatusText,
    TrafficReport,
    VfrHud,
    WindEstimate,
)
from sepassured.model.missions import Flavour, Mission
from sepassured.notify import Notifier
from sepassured.shutdown import SHUTDOWN_BUDGET_S, leave_on_shutdown
from sepassured.statefile import StateFile
from sepassured.status import drop_counters, status_line
from sepassured.ticklog import TickRecord, log_tick
from sepassured.traffic import DropReason, TrackTable
from sepassured.vehicle import Vehicle

log = logging.getLogger("sepassured.daemon")

HISTORY_LEN = 2000
"""Tick records kept in memory (for tests and ``status``): half an hour at 1 Hz."""
COUNTERS_LOG_PERIOD_S = 60.0
"""Dropped-report counters are logged once a minute (when they changed)."""
STATUS_PERIOD_S = 5.0
"""How often the systemd STATUS line is refreshed."""
SYNC_DEDUPE_S = 2.0
"""An arming edge within 2 s of a download does not download the mission a second time."""
STALL_FACTOR = 3.0
"""The replan loop is unhealthy (no systemd watchdog ping) when no tick ended within
this many replan periods (plus ``STALL_SLACK_S``) ..."""
STALL_SLACK_S = 2.0
MAX_TICK_S = 30.0
"""... or one tick has run this long (a planner that hangs)."""
TICK_ERROR_LOG_S = 10.0
"""A failing tick is logged with its traceback at most every 10 s (the count always)."""
ALERT_REPEAT_S = 10.0
"""The same kind of alert goes to the ground station at most every 10 s."""


IMPOSTOR_ALERT = "DAA: 2nd autopilot on link ignored"
"""Repeated (``ALERT_REPEAT_S``) while a second sender claims the autopilot's ids."""


Offload = Callable[..., Awaitable[Any]]
"""``await offload(fn, *args, **kwargs)``: run CPU-bound ``fn`` off the event loop."""


class _Shutdown(Exception):
    """Raised by the ``shutdown`` task to end the TaskGroup."""


class Daemon:
    """The separation-assurance daemon (see the module docstring)."""

    def __init__(
        self,
        config: Config,
        *,
        link: TelemetryLink | None = None,
        uploader: MissionUploader | None = None,
        notifier: Notifier | None = None,
        state_file: StateFile | None = None,
        journal: Journal | None = None,
        offload: Offload | None = None,
    ) -> None:
        self.config = config
        self.link: TelemetryLink = link if link is not None else build_link(config)
        self.notifier = notifier if notifier is not None else Notifier.from_environ(unset=True)
        self._offload: Offload = offload if offload is not None else asyncio.to_thread
        self.vehicle = Vehicle(config.ownship, system_id=config.mavlink.autopilot_system_id)
        self.traffic = TrackTable(config.traffic)
        self.counters: Counter[str] = Counter()
        self.history: deque[TickRecord] = deque(maxlen=HISTORY_LEN)
        self.alerts = AlertQueue(
            min_interval_s=config.guardian.statustext_min_interval_s, repeat_s=ALERT_REPEAT_S
        )
        self.commands = CommandExchange(self.link)
        self.command_queue = CommandQueue(self.commands, self.counters, self._alert)
        state_dir = config.service.state_dir
        self.keeper = MissionKeeper(
            config,
            state_file=state_file if state_file is not None else StateFile.in_dir(state_dir),
            journal=journal if journal is not None else Journal.in_dir(state_dir),
            alert=self._alert,
            counters=self.counters,
            after_restore=self._reset_speed,
        )
        self.keeper.uploader = uploader
        self.guardian: Guardian | None = None
        self.flavour: Flavour | None = None
        self.ready = asyncio.Event()
        self._stop = asyncio.Event()
        self._stop_reason = ""
        self._autopilot_heard = asyncio.Event()
        self._alert_wake = asyncio.Event()
        self._tick_started_s: float | None = None
        self._tick_ended_s: float | None = None
        self._tick_error_logged_s = -math.inf
        self._link_was_connected = False
        self._conflicted = False
        self._last_status = ""
        self._tg: asyncio.TaskGroup | None = None
        self._replan_task: asyncio.Task[None] | None = None
        self._worker: asyncio.Task[None] | None = None
        self.link.on_state = self._on_link_state

    # ---------------------------------------------------------------- public

    @property
    def uploader(self) -> MissionUploader:
        """The mission adapter (built at start-up when none was given)."""
        if self.keeper.uploader is None:
            raise MissionError("mission adapter: not built yet (no autopilot HEARTBEAT)")
        return self.keeper.uploader

    @property
    def uploads(self) -> list[UploadRecord]:
        return self.keeper.uploads

    @property
    def commands_sent(self) -> list[CommandRecord]:
        return self.command_queue.sent

    @property
    def operator_mission(self) -> Mission | None:
        return None if self.guardian is None else self.guardian.operator

    def stop(self, reason: str = "stop requested") -> None:
        """Begin a clean shutdown (safe to call from a signal handler)."""
        if not self._stop.is_set():
            self._stop_reason = reason
            self._stop.set()

    def status(self) -> dict[str, Any]:
        """A snapshot for people and tests."""
        g = self.guardian
        return {
            "link": self.link.state.value,
            "flavour": self.flavour,
            "armed": self.vehicle.armed,
            "mission_mode": self.vehicle.mission_mode,
            "mode": self.vehicle.mode_name(),
            "tracks": len(self.traffic),
            "avoiding": bool(g and g.avoiding),
            "current_index": self.keeper.current_index,
            "operator_items": None if g is None or g.operator is None else len(g.operator.items),
            "uploads_ok": self.counters["uploads_ok"],
            "uploads_failed": self.counters["uploads_failed"],
            "autopilot_conflict": self._conflict() is not None,
            "storage_ok": self.keeper.storage_ok,
            "ready": self.ready.is_set(),
        }

    async def run(self, *, install_signal_handlers: bool = False) -> None:
        """Run until :meth:`stop` (or SIGTERM/SIGINT when ``install_signal_handlers``)."""
        loop = asyncio.get_running_loop()
        if install_signal_handlers:
            for sig in (signal.SIGTERM, signal.SIGINT):
                loop.add_signal_handler(sig, self.stop, f"signal {sig.name}")
        log.info(
            "sepassured daemon starting: telemetry %s, missions %s, act_when %s, replan every %g s",
            self.config.mavlink.url,
            self.config.mavsdk.url,
            self.config.guardian.act_when,
            self.config.guardian.replan_period_s,
        )
        self.keeper.load_state()
        crashed: BaseExceptionGroup[Exception] | None = None
        try:
            try:
                async with asyncio.TaskGroup() as tg:
                    self._tg = tg
                    tg.create_task(self.link.run(), name="link")
                    tg.create_task(self._reader(), name="link-reader")
                    tg.create_task(self._startup(), name="startup")
                    self._worker = tg.create_task(self.keeper.run(), name="mission")
                    tg.create_task(self.command_queue.run(), name="command")
                    tg.create_task(
                        send_alerts(self.alerts, self.link, self._alert_wake, self.counters),
                        name="gcs",
                    )
                    tg.create_task(self._status_loop(), name="status")
                    tg.create_task(self._shutdown_watch(), name="shutdown")
            except* _Shutdown:
                pass
            except* Exception as group:
                # A bug of ours ended a task: still decide what to leave on the autopilot,
                # then fail (systemd's Restart=on-failure starts us again).
                crashed = group
                self._stop_reason = f"internal error: {group.exceptions[0]!r}"
                log.critical("a daemon task failed", exc_info=group.exceptions[0])
            finally:
                self._tg = None
            if crashed is not None:  # the tasks are gone: leave what can be left, then fail
                await self._leave_on_shutdown()
                raise crashed
        finally:
            self.link.close()
            if self.keeper.uploader is not None:
                with contextlib.suppress(Exception):
                    await self.keeper.uploader.close()
            if install_signal_handlers:
                for sig in (signal.SIGTERM, signal.SIGINT):
                    loop.remove_signal_handler(sig)
            self.notifier.close()
            log.info("sepassured daemon stopped")

    # ---------------------------------------------------------------- link

    def _conflict(self) -> object | None:
        """What the link says of a second sender claiming the autopilot's ids (None: no)."""
        return self.link.conflict

    def _on_link_state(self, state: LinkState) -> None:
        self.counters[f"link_{state.value}"] += 1
        if state is LinkState.CONNECTED:
            if self._link_was_connected:
                log.warning("telemetry link recovered (connected)")
                self.keeper.request_sync("link recovered")
            self._link_was_connected = True
        elif self._link_was_connected and state in (LinkState.STALE, LinkState.BACKOFF):
            log.warning("telemetry link lost (%s): no acting until it is back", state.value)
            self.vehicle.lost()
        if not self._stop.is_set():  # after STOPPING=1 the status line stays the last word
            self._refresh_status()

    async def _reader(self) -> None:
        while True:
            now, event = await self.link.recv_timed()
            try:
                self._handle(event, now)
            except Exception:  # a bug of ours must not stop the reader
                self.counters["reader_error"] += 1
                log.exception("error handling %s", type(event).__name__)

    def _handle(self, event: MavEvent, now: float) -> None:
        if isinstance(event, TrafficReport):
            result = self.traffic.update(event, now, self.vehicle.ownship.snapshot(now).state)
            if isinstance(result, DropReason):
                self.counters["traffic_dropped"] += 1
        elif isinstance(event, MissionCurrent):
            self.keeper.on_mission_current(event, now)
        elif isinstance(event, CommandAck):
            self.commands.ack(event)
        elif isinstance(
            event, GlobalPosition | GnssFix | HomePosition | Heartbeat | VfrHud | WindEstimate
        ):
            change = self.vehicle.update(event, now)
            if self.vehicle.heard and not self._autopilot_heard.is_set():
                self._autopilot_heard.set()
            if change == "restarted":
                self.keeper.request_sync("autopilot restarted")
            elif change == "armed" and self.guardian is not None:
                recent = now - self.keeper.last_sync_s < SYNC_DEDUPE_S
                if not (self.keeper.busy or recent):
                    self.keeper.request_sync("armed")
        elif not isinstance(event, StatusText):
            self.counters["ignored_events"] += 1

    # ---------------------------------------------------------------- startup

    async def _startup(self) -> None:
        cfg = self.config
        if self.keeper.uploader is None:
            await wait_for_heartbeat(self._autopilot_heard, cfg, self.link, self._refresh_status)
            self.keeper.uploader = build_uploader(cfg, self.vehicle.heard_flavour)
        await connect(self.uploader, cfg, self.counters, self._refresh_status)
        self.flavour = self.vehicle.flavour = flavour = self.uploader.flavour
        airframe = await read_airframe(self.uploader, flavour, cfg)
        self.guardian = Guardian(
            config=cfg.guardian,
            separation_minima=cfg.separation.minima,
            planner=cfg.planner,
            airframe=airframe,
            flavour=flavour,
        )
        self.keeper.guardian, self.keeper.flavour = self.guardian, flavour
        saved = self.keeper.saved
        if saved is not None and saved.flavour != flavour:
            log.warning(
                "state file is for %s, the autopilot is %s: not using it", saved.flavour, flavour
            )
            self.keeper.saved = None
        await self.keeper.sync("start")
        self.notifier.ready(self._status_text())
        self.ready.set()
        log.info("ready (%s autopilot, %s)", flavour, self._status_text())
        assert self._tg is not None
        self._replan_task = self._tg.create_task(self._replan_loop(), name="replan")
        self._tg.create_task(self.notifier.run_watchdog(self._healthy), name="watchdog")

    # ---------------------------------------------------------------- replan

    def _may_act(self) -> bool:
        when = self.config.guardian.act_when
        if when == "never" or self.link.state is not LinkState.CONNECTED:
            return False
        if not self.keeper.storage_ok or not self.keeper.idle:
            return False
        return when == "always" or (self.vehicle.armed and self.vehicle.mission_mode)

    def _healthy(self) -> bool:
        now = asyncio.get_running_loop().time()
        if self._tick_started_s is not None:
            return now - self._tick_started_s < MAX_TICK_S
        if self._tick_ended_s is None:
            return True
        period = self.config.guardian.replan_period_s
        return now - self._tick_ended_s < STALL_FACTOR * period + STALL_SLACK_S

    async def _replan_loop(self) -> None:
        loop = asyncio.get_running_loop()
        period = self.config.guardian.replan_period_s
        next_t = loop.time()
        while True:
            await self._tick()
            next_t += period
            now = loop.time()
            if now > next_t + period:
                self.counters["replan_overrun"] += 1
                next_t = now  # missed ticks are skipped, not made up
            await asyncio.sleep(max(0.0, next_t - now))

    async def _tick(self) -> None:
        loop = asyncio.get_running_loop()
        g = self.guardian
        assert g is not None
        now = loop.time()
        self._tick_started_s = now
        conflict = self._conflict()
        if (conflict is not None) != self._conflicted:
            self._conflicted = conflict is not None
            if conflict is not None:
                log.error(
                    "a second sender claims the autopilot's system and component (%s): "
                    "its frames are ignored; acting through the bound autopilot",
                    conflict,
                )
            else:
                log.warning("the second sender claiming the autopilot's ids is gone")
        if conflict is not None:
            self._alert(mav.MAV_SEVERITY_CRITICAL, IMPOSTOR_ALERT)
        try:
            act = self._may_act()
            own = self.vehicle.ownship.snapshot(now)
            traffic = self.traffic.picture(now, own.state)  # immutable: safe in the worker
            for alert in self.traffic.drain_alerts():
                self._alert(alert.severity, alert.text)
            current = self.keeper.current_index
            wind, _source = self.vehicle.wind.estimate(now)
            mission = g.on_autopilot
            commanded = (
                None
                if mission is None or current is None
                else airspeed_in_force(mission, current, g.airframe, g.flavour)
            )
            ratio = self.vehicle.airspeed_ratio(commanded, now)
            t0 = time.perf_counter()
            try:
                async with self.keeper.lock:
                    decision: Decision = await self._offload(
                        g.tick,
                        now,
                        own.state,
                        traffic,
                        current,
                        act=act,
                        wind_en_mps=wind,
                        airspeed_ratio=ratio,
                    )
            except Exception as exc:  # a guardian/planner bug: report it, keep guarding
                self.counters["tick_error"] += 1
                if now - self._tick_error_logged_s >= TICK_ERROR_LOG_S:
                    self._tick_error_logged_s = now
                    log.error(
                        "replan tick failed (%d so far)", self.counters["tick_error"], exc_info=exc
                    )
                return
            tick_ms = (time.perf_counter() - t0) * 1000.0
        finally:
            self._tick_started_s = None
            self._tick_ended_s = loop.time()
        self.counters["ticks"] += 1
        acted = self._carry_out(decision, now)
        reason = decision.reason if own.ok else f"{decision.reason} ({own.reason})"
        self.history.append(log_tick(decision, now, reason, acted, tick_ms, current, wind))

    def _carry_out(self, decision: Decision, now: float) -> bool:
        """Alerts, COLLISION messages, and the upload or fallback when acting."""
        for alert in decision.alerts:
            self._alert(alert.severity, alert.text)
        g = self.guardian
        for message in collisions(decision.watch, g.avoidance if g else None, now):
            if self.link.send_nowait(message):
                self.counters["collision_sent"] += 1
        if decision.advisory:
            if decision.action in ("upload", "restore"):
                what = "avoid" if decision.action == "upload" else "restore the mission"
                self._alert(mav.MAV_SEVERITY_NOTICE, f"DAA: advisory: would {what}")
            return False
        if decision.uploads and decision.mission is not None:
            self.keeper.submit(decision)
            return True
        if decision.action == "fallback" and decision.fallback not in (None, "none"):
            hb = self.vehicle.heartbeat
            vehicle = hb.vehicle_type if hb else 1
            params: tuple[float, ...] = ()
            if decision.fallback == "rtl":
                command = int(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH)
            else:
                command, params = loiter_command(self.flavour or "ardupilot", vehicle)
            return self.command_queue.put(decision.fallback or "", command, params)
        return False

    # ---------------------------------------------------------------- commands

    def _reset_speed(self) -> None:
        """After a restore: back to the autopilot's own default speed."""
        self.command_queue.put("default speed", *default_speed_command())

    # ---------------------------------------------------------------- ground station

    def _alert(self, severity: int, text: str) -> None:
        self.alerts.push(severity, text, asyncio.get_running_loop().time())
        self._alert_wake.set()

    # ---------------------------------------------------------------- status

    def _status_text(self) -> str:
        return status_line(self.status(), advisory=self.config.guardian.act_when == "never")

    def _refresh_status(self, text: str | None = None) -> None:
        line = text or self._status_text()
        if line != self._last_status:
            self._last_status = line
            self.notifier.status(line)

    async def _status_loop(self) -> None:
        loop = asyncio.get_running_loop()
        next_counters = loop.time() + COUNTERS_LOG_PERIOD_S
        last: dict[str, int] = {}
        while True:
            await asyncio.sleep(STATUS_PERIOD_S)
            self._refresh_status()
            if loop.time() >= next_counters:
                next_counters += COUNTERS_LOG_PERIOD_S
                drops = self.drop_counters()
                if drops != last:
                    last = drops
                    log.info(
                        "dropped reports: %s",
                        kv(dict(drops)) or "none",
                        extra={"fields": {"event": "counters", **drops}},
                    )

    def drop_counters(self) -> dict[str, int]:
        """Reports dropped so far, by reason (:func:`sepassured.status.drop_counters`)."""
        return drop_counters(self.link.counters, self.traffic.counters)

    # ---------------------------------------------------------------- shutdown

    async def _leave_on_shutdown(self) -> None:
        await leave_on_shutdown(
            self.guardian,
            self.keeper,
            self.vehicle,
            self.traffic,
            self.link,
            self.command_queue,
            restore=self.config.service.restore_mission_on_shutdown,
        )

    async def _shutdown_watch(self) -> None:
        """On stop: no more ticks or queued uploads; decide what to leave on the autopilot
        while the telemetry link still carries the alert and the speed reset; then end."""
        await self._stop.wait()
        log.info("shutting down (%s)", self._stop_reason)
        self.notifier.stopping(f"stopping: {self._stop_reason}")
        for task in (self._replan_task, self._worker):
            if task is not None:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task
        await self._leave_on_shutdown()
        flush_alerts(self.alerts, self.link)
        raise _Shutdown


def run_daemon(config: Config) -> int:
    """Run the daemon from ``config`` until SIGTERM/SIGINT (the ``sepassured run`` entry)."""

    async def main() -> None:
        daemon = Daemon(config)
        await daemon.run(install_signal_handlers=True)

    asyncio.run(main())
    return 0


__all__ = [
    "SHUTDOWN_BUDGET_S",
    "CommandRecord",
    "Daemon",
    "TelemetryLink",
    "TickRecord",
    "build_link",
    "build_uploader",
    "run_daemon",
]
