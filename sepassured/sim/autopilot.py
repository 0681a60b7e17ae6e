"""A simulated fixed-wing autopilot (ArduPilot or PX4 flavour) on asyncio over UDP.

It flies :class:`sepassured.sim.aircraft.Aircraft` and speaks real MAVLink on loopback,
so the daemon (its pymavlink link and its MAVSDK mission adapter), ``sepassured
inject`` and a ground station can talk to it as to SITL. Three parts:

* :mod:`sepassured.sim.endpoints`: the UDP sockets and the routing between the peers;
* :mod:`sepassured.sim.missionstore` and :mod:`sepassured.sim.params`: the mission and
  the parameters with their protocols, pure, as each autopilot runs them;
* the flight (:mod:`sepassured.sim.flight`: modes, arming, mission progress, flown as
  the flavour flies; :mod:`sepassured.sim.handlers`: what each message does) and this
  module's wiring: the clock, the telemetry, the lifecycle.

All of it is ours (pymavlink for the bytes; no MAVSDK server inside): every message a
client gets is the one the real autopilot would send, checked against their sources,
and what MAVSDK's client needs from an autopilot is answered here (AUTOPILOT_VERSION
with MISSION_INT, PING, the mission and parameter protocols).

Telemetry (rates in simulated seconds): HEARTBEAT (1 Hz, and at least once a wall
second so MAVSDK's wall-clock link timeout never fires), GLOBAL_POSITION_INT,
GPS_RAW_INT, MISSION_CURRENT (PX4 with its ``mission_id``), HOME_POSITION, VFR_HUD, the
wind estimate (ArduPilot WIND, PX4 WIND_COV), MISSION_ITEM_REACHED and STATUSTEXT, all
through :meth:`sepassured.mavlink.codec.MavCodec.encode`.

Clock: ``time_scale`` runs simulated time faster than the wall clock: the aircraft is
stepped by ``time_scale * wall_dt``; ``time_boot_ms`` and every telemetry rate are in
simulated seconds. The mission protocol's resends and timeouts, and the wall-second
HEARTBEAT, run on the real wall clock (``time.monotonic``: MAVSDK's timeouts do), even on
an accelerated event loop (:mod:`sepassured.sim.clock`).

Wind: ``wind_enu_mps`` (the velocity of the air; :func:`wind_from` converts a speed and
the direction it blows from). The aircraft flies its airspeed, the ground speed follows.

How it flies: ``SimAutopilotConfig.flight`` (:class:`FlightModel`): ``REAL`` like the
flavour's autopilot (:mod:`sepassured.sim.flight` has the table), ``IDEAL`` the
planner's model (as this simulator flew before); the environment variable
``SEPASSURED_SIM_FLIGHT`` (``real`` / ``ideal``) sets the default, so the end-to-end
tests run either way unchanged. The airframe's speeds, climb limits and radii are the
flavour's parameters (:mod:`sepassured.sim.params`), read and set over the parameter
protocol (MAVSDK's Param plugin works against it).

Python API
----------
``async with SimAutopilot(SimAutopilotConfig(...), listen=[("127.0.0.1", 0)]) as ap``:
``ap.ports``, ``ap.mavsdk_url()``; ``ap.state`` (true state, :class:`SimState`),
``ap.mission`` (wire items as stored), ``ap.mission_id`` (PX4's opaque id),
``ap.uploads`` (every accepted upload), ``ap.trajectory`` (true states every
``record_period_s``), ``ap.params`` (the parameter table), ``ap.counters``;
``ap.refuse_uploads = True``, ``ap.busy = True`` (every transfer answered as during
another partner's upload); local controls ``arm()``, ``set_mode()``,
``set_current()``, ``load_mission()``; ``await ap.reboot(...)``: the link goes silent
for ``downtime_s`` and the autopilot comes back with its stored mission, ``time_boot_ms``
from 0, disarmed on the ground (or as told).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Iterable, Sequence
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.mavlink.codec import MavCodec
from sepassured.mavlink.modes import FlightMode, custom_mode, mode_from_custom
from sepassured.model.events import MavEvent
from sepassured.model.missions import Flavour, MissionItem
from sepassured.sim import telemetry
from sepassured.sim.aircraft import Aircraft, AircraftState
from sepassured.sim.apconfig import (
    DEFAULT_MAX_ITEMS,
    FLIGHT_MODEL_ENV,
    SimAutopilotConfig,
    SimState,
    UploadRecord,
    default_flight_model,
)
from sepassured.sim.endpoints import Endpoints
from sepassured.sim.flight import (
    MISSION_STATE_NO_MISSION,
    MISSION_STATE_NOT_STARTED,
    Flight,
    FlightModel,
)
from sepassured.sim.handlers import Handlers
from sepassured.sim.missionstore import Change, MissionStore, home_item
from sepassured.sim.navigation import SpeedCommand, SpeedKind
from sepassured.sim.params import ParamStore, param_specs
from sepassured.sim.telemetry import wind_from
from sepassured.sim.wpl import read_wpl

__all__ = [
    "DEFAULT_MAX_ITEMS",
    "FLIGHT_MODEL_ENV",
    "FlightMode",
    "FlightModel",
    "SimAutopilot",
    "SimAutopilotConfig",
    "SimState",
    "UploadRecord",
    "custom_mode",
    "default_flight_model",
    "mode_from_custom",
    "read_wpl",
    "wall_clock_s",
    "wind_from",
]

log = logging.getLogger("sepassured.sim.autopilot")

STALL_RESET_S = 1.0
"""A loop that falls this far behind its ticks (a stalled machine) does not catch up."""
HEARTBEAT_WALL_S = 1.0
"""Longest wall-clock gap between HEARTBEATs, whatever the time scale: MAVSDK's link
timeout runs on the wall clock."""
BOOT_BANNER: dict[Flavour, str] = {"ardupilot": "ArduPlane V4.7.0-dev", "px4": "PX4 main"}
"""What each says first after a boot (the version STATUSTEXT)."""

COUNTERS = (
    "rx_datagrams",
    "rx_messages",
    "rx_bad",
    "tx_messages",
    "tx_errors",
    "forwarded",
    "adsb_in",
    "adsb_out",
    "uploads_accepted",
    "uploads_refused",
    "downloads",
    "commands",
    "reboots",
)
"""What ``SimAutopilot.counters`` counts."""


def wall_clock_s() -> float:
    """The wall clock the CLI prints with (kept apart so the core never reads a clock)."""
    return time.monotonic()


class SimAutopilot:
    """The simulated autopilot. Use ``async with`` or ``await start()`` / ``await stop()``.

    ``listen``: (host, port) pairs to bind (port 0: the OS chooses; see ``ports``).
    ``out``: (host, port) pairs to send the stream to.
    """

    def __init__(
        self,
        config: SimAutopilotConfig | None = None,
        *,
        listen: Iterable[tuple[str, int]] = (("127.0.0.1", 0),),
        out: Iterable[tuple[str, int]] = (),
    ) -> None:
        self.config = cfg = config or SimAutopilotConfig()
        self.flavour: Flavour = cfg.flavour
        self._listen, self._out = tuple(listen), tuple(out)
        if not self._listen and not self._out:
            raise ValueError("sim-autopilot: expected at least one listen or out endpoint")
        self.counters: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self._codec = MavCodec(cfg.system_id, cfg.component_id)
        self._endpoints = Endpoints(
            cfg.system_id,
            cfg.component_id,
            deliver=self._deliver,
            forwards=lambda msg: not (self.flavour == "px4" and msg.get_type() == "ADSB_VEHICLE"),
            forward=cfg.forward,
            counters=self.counters,
        )
        self._loop: asyncio.AbstractEventLoop | None = None
        self._task: asyncio.Task[None] | None = None
        self._running = False
        self._home = (cfg.home_lat_deg, cfg.home_lon_deg, cfg.home_alt_msl_m)
        self.params = ParamStore(
            cfg.flavour, param_specs(cfg.flavour, cfg.arduplane_params), cfg.tuning()
        )
        """The parameter table (served over the MAVLink parameter protocol)."""
        self.aircraft = Aircraft(self._start_state(), cfg.limits, wind_enu_mps=cfg.wind_enu_mps)
        self._wind = cfg.wind_enu_mps
        self._store = MissionStore(cfg.flavour, cfg.capacity, home_item(*self._home))
        self._store.refuse = cfg.refuse_uploads
        self._flight = Flight(
            cfg.flavour,
            cfg.flight,
            self.aircraft,
            self._store,
            self.params,
            self._home,
            rtl_alt_m=cfg.rtl_alt_m,
            mode=cfg.mode,
            armed=cfg.armed or cfg.airborne,
            say=self._say,
        )
        self._flight.retune(cfg.limits)
        self._handlers = Handlers(
            self._flight,
            self.params,
            system_id=cfg.system_id,
            say=self._say,
            send=self._send_packed,
            home=self._send_home,
            retune=lambda: self._flight.retune(cfg.limits),
            changed=self._changed,
            wall_s=self._wall_s,
            counters=self.counters,
            forwarding=cfg.forward,
        )
        self._uploads: list[UploadRecord] = []
        self._trajectory: list[SimState] = []
        self._next: dict[str, float] = {}
        self._last_hb_wall = 0.0
        self._boot_t = 0.0
        if cfg.mission:
            self.load_mission(cfg.mission, cfg.current_seq)
        self._flight.set_mode(cfg.mode, announce=False, entering=False)

    def _start_state(self) -> AircraftState:
        cfg = self.config
        if not cfg.airborne:
            return AircraftState(
                time_s=0.0,
                east_m=0.0,
                north_m=0.0,
                alt_msl_m=cfg.home_alt_msl_m,
                heading_deg=cfg.start_heading_deg,
                airspeed_mps=0.0,
                on_ground=True,
            )
        alt = cfg.start_alt_msl_m
        return AircraftState(
            time_s=0.0,
            east_m=cfg.start_east_m,
            north_m=cfg.start_north_m,
            alt_msl_m=cfg.home_alt_msl_m + cfg.rtl_alt_m if alt is None else alt,
            heading_deg=cfg.start_heading_deg,
            airspeed_mps=cfg.limits.cruise_airspeed_mps,
        )

    # ------------------------------------------------------------------ lifecycle

    async def __aenter__(self) -> SimAutopilot:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    async def start(self) -> None:
        """Bind the sockets and start the simulation loop."""
        if self._running:
            return
        self._loop = loop = asyncio.get_running_loop()
        await self._endpoints.open(self._listen, self._out)
        self._running = True
        self._task = loop.create_task(self._run(), name="sim-autopilot")
        log.info("sim-autopilot (%s) on %s", self.flavour, self.addresses)

    async def stop(self) -> None:
        """Stop the loop and close the sockets. Idempotent."""
        if not self._running:
            return
        self._running = False
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        self._endpoints.close()

    async def reboot(
        self,
        downtime_s: float = 3.0,
        *,
        armed: bool | None = None,
        mode: FlightMode | None = None,
        mission: Sequence[MissionItem] | None = None,
        current_seq: int | None = None,
    ) -> None:
        """Restart the autopilot: silent for ``downtime_s`` simulated seconds (the
        airframe flies on straight and level), then back with the mission it stored (or
        ``mission``), ``time_boot_ms`` and the MAVLink sequence from 0, no transfer in
        progress, the default speed, in ``mode`` (default: the configured start mode),
        armed if ``armed`` says so (default: still armed in the air, disarmed on the
        ground). ArduPilot restarts its mission at the first item (``current_seq``: where
        a watchdog reboot resumes, its saved waypoint); PX4 keeps its current item (stored
        with the mission in its dataman). Returns once it is back."""
        if not self._running:
            raise RuntimeError("sim-autopilot: reboot: not running")
        self._endpoints.muted = True
        self._store.reset_transfer()
        if not self.aircraft.on_ground:
            self.aircraft.hold_heading()
        back_at = self._t + downtime_s
        while self._t < back_at:
            await asyncio.sleep(0.01)
        cfg, flight = self.config, self._flight
        self._codec = MavCodec(cfg.system_id, cfg.component_id)
        self._boot_t = self._t
        self.counters["reboots"] += 1
        if mission is not None:
            self._store.load(mission)
        if current_seq is not None:
            self._store.set_current(current_seq)
        elif self.flavour == "ardupilot":
            self._store.current = self._store.first_seq
        flight.armed = (not self.aircraft.on_ground and flight.armed) if armed is None else armed
        empty = self._store.total == 0
        flight.mission_state = MISSION_STATE_NO_MISSION if empty else MISSION_STATE_NOT_STARTED
        flight.build_route()
        self.aircraft.command_speed(SpeedCommand(kind=SpeedKind.DEFAULT))
        flight.retune(cfg.limits)
        flight.mode = mode if mode is not None else cfg.mode
        self._endpoints.muted = False
        flight.status(mav.MAV_SEVERITY_INFO, BOOT_BANNER[self.flavour])
        flight.set_mode(flight.mode, announce=False, entering=False)
        self._send_telemetry_now()

    # ------------------------------------------------------------------ public API

    @property
    def addresses(self) -> tuple[tuple[str, int], ...]:
        """The bound (host, port) of each endpoint, listen endpoints first."""
        return self._endpoints.addresses

    @property
    def ports(self) -> tuple[int, ...]:
        """The bound ports of the listen endpoints (after ``start``)."""
        return self._endpoints.ports

    def mavsdk_url(self, index: int = 0) -> str:
        """The MAVSDK URL a client uses to reach listen endpoint ``index``."""
        host, port = self.addresses[index]
        host = "127.0.0.1" if host in ("0.0.0.0", "") else host
        return f"udpout://{host}:{port}"

    @property
    def time_s(self) -> float:
        """Simulated seconds since start."""
        return self._t

    @property
    def _t(self) -> float:
        return self._flight.t

    @property
    def home(self) -> tuple[float, float, float]:
        """Home as (lat_deg, lon_deg, alt_msl_m)."""
        return self._home

    @property
    def state(self) -> SimState:
        """The true state now."""
        s, lat, lon = self._flight.state_now()
        f = self._flight
        return SimState(
            time_s=self._t,
            lat_deg=lat,
            lon_deg=lon,
            alt_msl_m=s.alt_msl_m,
            relative_alt_m=s.alt_msl_m - self._home[2],
            east_m=s.east_m,
            north_m=s.north_m,
            heading_deg=s.heading_deg,
            course_deg=s.course_deg,
            airspeed_mps=s.airspeed_mps,
            ground_speed_mps=s.ground_speed_mps,
            climb_mps=s.climb_mps,
            bank_deg=s.bank_deg,
            velocity_ned_mps=(s.ground_north_mps, s.ground_east_mps, -s.climb_mps),
            armed=f.armed,
            mode=f.mode,
            on_ground=s.on_ground,
            current_seq=self._store.current,
            mission_state=f.mission_state,
        )

    @property
    def mission(self) -> tuple[MissionItem, ...]:
        """The mission as stored (wire items; ArduPilot: seq 0 is the live home)."""
        return self._store.items

    @property
    def mission_id(self) -> int:
        """The mission's opaque id as MISSION_CURRENT reports it (PX4; ArduPilot: 0)."""
        return self._store.opaque_id if self.flavour == "px4" else 0

    @property
    def uploads(self) -> tuple[UploadRecord, ...]:
        return tuple(self._uploads)

    @property
    def reached(self) -> tuple[tuple[float, int], ...]:
        """Every MISSION_ITEM_REACHED sent, as (simulated time s, wire seq)."""
        return tuple(self._flight.reached)

    @property
    def trajectory(self) -> tuple[SimState, ...]:
        return tuple(self._trajectory)

    @property
    def armed(self) -> bool:
        return self._flight.armed

    @property
    def mode(self) -> FlightMode:
        return self._flight.mode

    @property
    def current_seq(self) -> int:
        return self._store.current

    @property
    def refuse_uploads(self) -> bool:
        """Answer every MISSION_COUNT with MAV_MISSION_DENIED (a test hook)."""
        return self._store.refuse

    @refuse_uploads.setter
    def refuse_uploads(self, value: bool) -> None:
        self._store.refuse = bool(value)

    @property
    def busy(self) -> bool:
        """Answer every mission transfer as while another partner's upload is in
        progress: ArduPilot DENIED (downloads too), PX4 ERROR (a test hook)."""
        return self._store.busy

    @busy.setter
    def busy(self, value: bool) -> None:
        self._store.busy = bool(value)

    @property
    def store(self) -> MissionStore:
        """The mission store, for its test hooks (``stall_items``)."""
        return self._store

    @property
    def drop_mission_counts(self) -> int:
        """Test hook: swallow this many MISSION_COUNTs silently (a lossy link)."""
        return self._handlers.drop_mission_counts

    @drop_mission_counts.setter
    def drop_mission_counts(self, value: int) -> None:
        self._handlers.drop_mission_counts = int(value)

    def arm(self, armed: bool = True) -> None:
        """Arm or disarm (the local equivalent of MAV_CMD_COMPONENT_ARM_DISARM)."""
        self._flight.arm(armed)

    def set_mode(self, mode: FlightMode | str) -> None:
        """Change flight mode (the local equivalent of DO_SET_MODE)."""
        self._flight.set_mode(FlightMode(mode), announce=True)

    def set_current(self, seq: int) -> bool:
        """Set the current wire seq (as MISSION_SET_CURRENT); False if out of range."""
        return self._flight.set_current(seq)

    def set_wind(self, wind_enu_mps: tuple[float, float, float]) -> None:
        """Change the wind (the velocity of the air, east/north/up, m/s)."""
        self.aircraft.set_wind(wind_enu_mps)
        self._wind = (float(wind_enu_mps[0]), float(wind_enu_mps[1]), float(wind_enu_mps[2]))

    def load_mission(self, items: Sequence[MissionItem], current_seq: int | None = None) -> None:
        """Replace the mission as if uploaded (wire items), keeping flavour semantics."""
        self._store.load(items, current_seq)
        self._flight.mission_changed(Change.REPLACED)

    # ------------------------------------------------------------------ wiring

    @staticmethod
    def _wall_s() -> float:
        """The real wall clock, which MAVSDK's timeouts run on (an accelerated event
        loop's ``time()`` is not)."""
        return wall_clock_s()

    def _deliver(self, msg: Any) -> None:
        self._handlers.handle(msg)

    def _changed(self, change: Change) -> None:
        """What the mission store did, flown; a complete upload recorded."""
        self._flight.mission_changed(change)
        if change is Change.REPLACED:
            self.counters["uploads_accepted"] += 1
            self._uploads.append(
                UploadRecord(time_s=self._t, items=self.mission, current_seq=self._store.current)
            )
            log.info(
                "sim-autopilot: mission of %d items accepted, current %d",
                len(self.mission),
                self._store.current,
            )

    def _say(self, event: MavEvent) -> None:
        """Encode and send one event (dropped when not running)."""
        if not self._running:
            return
        try:
            data = self._codec.encode(event)
        except ValueError as exc:
            log.warning("sim-autopilot: not sent: %s", exc)
            return
        self.counters["tx_messages"] += 1
        self._endpoints.broadcast(data)

    def _send_packed(self, message: Any, extension: bytes) -> None:
        if not self._running:
            return
        self.counters["tx_messages"] += 1
        self._endpoints.broadcast(self._codec.pack(message, extension=extension))

    def _send_home(self) -> None:
        self._say(telemetry.home(*self._home))

    # ------------------------------------------------------------------ simulation loop

    def _tick_period_s(self) -> float:
        cfg = self.config
        return min(1.0 / cfg.physics_hz, 1.0 / (cfg.position_hz * cfg.time_scale))

    async def _run(self) -> None:
        assert self._loop is not None
        loop = self._loop
        period = self._tick_period_s()
        last = next_tick = loop.time()
        while True:
            now = loop.time()
            dt_sim = (now - last) * self.config.time_scale
            last = now
            try:
                if dt_sim > 0:
                    self._flight.step(dt_sim)
                if not self._endpoints.muted:
                    wall = self._wall_s()
                    self._handlers.run(self._store.tick(wall))
                    self._telemetry(wall)
            except Exception:  # the loop must never die of a bug in one tick
                log.exception("sim-autopilot: tick failed")
            next_tick += period
            delay = next_tick - loop.time()
            if delay < -STALL_RESET_S:  # far behind (a stalled loop): do not try to catch up
                next_tick = loop.time()
                delay = 0.0
            await asyncio.sleep(max(0.0, delay))

    def _due(self, name: str, rate_hz: float) -> bool:
        """Whether the ``name`` stream is due now (fixed rate in simulated time)."""
        t = self._t
        nxt = self._next.get(name, 0.0)
        if t + 1e-9 < nxt:
            return False
        period = 1.0 / rate_hz
        nxt += period
        self._next[name] = nxt if nxt > t else t + period  # no bursts after a stall
        return True

    def _telemetry(self, wall_now: float) -> None:
        cfg, f = self.config, self._flight
        if (
            self._due("heartbeat", cfg.heartbeat_hz)
            or wall_now - self._last_hb_wall >= HEARTBEAT_WALL_S
        ):
            self._say(telemetry.heartbeat(self.flavour, f.mode, f.armed))
            self._last_hb_wall = wall_now
        position = self._due("position", cfg.position_hz)
        fix = self._due("gps", cfg.gps_hz)
        hud = self._due("vfr_hud", cfg.vfr_hud_hz)
        if position or fix or hud:
            s, lat, lon = f.state_now()
            if position:
                boot_ms = int((self._t - self._boot_t) * 1000)
                self._say(telemetry.position(s, lat, lon, self._home[2], boot_ms))
            if fix:
                self._say(telemetry.gps(s, lat, lon))
            if hud:
                self._say(telemetry.vfr_hud(s, f.armed, cfg.limits.eas2tas))
        if self._due("mission_current", cfg.mission_current_hz):
            self._say(f.mission_current())
        if self._due("home", cfg.home_hz):
            self._send_home()
        if self._due("wind", cfg.wind_hz):
            self._say(telemetry.wind(self.flavour, self._wind))
        if cfg.record_period_s > 0 and self._due("record", 1.0 / cfg.record_period_s):
            self._trajectory.append(self.state)

    def _send_telemetry_now(self) -> None:
        """Everything at once (after a boot), then on the usual rates."""
        self._next.clear()
        self._telemetry(self._wall_s())
