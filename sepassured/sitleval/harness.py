"""One unattended evaluation run against a real SITL, start to finish (real time).

1. Start the SITL headless (:mod:`~sepassured.sitleval.autopilots`), its links going to
   the ground station, through the taps to the daemon, and to the injector.
2. Be the ground station (:mod:`~sepassured.sitleval.gcs`): stream rates, home, the
   airframe's parameters; upload the operator's mission (:mod:`~sepassured.sitleval.operator`),
   read it back, arm, AUTO / mission.
3. Once the aircraft flies level on the long leg, start the daemon (``python -m
   sepassured run --config RUN/daemon.yaml --log-format json``, the package this module
   belongs to) and, when it logs ``ready``, inject the scenario at the live aircraft,
   ``y`` along the leg, through the autopilot (the library :class:`Injector`).
4. Record until the encounter is over: every intruder clear for good (its true track
   against the ownship flying on as it flies now stays beyond ``DONE_RATIO`` over the
   next ``DONE_LOOKAHEAD_S``) and the daemon's restore in force for ``SETTLE_S``, or
   no avoidance at all, or ``RESTORE_WAIT_S`` of waiting for a restore; at most
   ``timeout_s`` for the whole run.
5. Stop the injector, SIGTERM the daemon (and record what it does on the way out),
   download the autopilot's mission, stop the SITL.

Everything is kept in a :class:`~sepassured.sitleval.recording.Recording`, also when a
step fails (its ``notes`` say which and why). Each process runs in its own process group
and is stopped on every way out. The caller chooses the network namespace
(:mod:`~sepassured.sitleval.netns`).
"""

from __future__ import annotations

import asyncio
import contextlib
import sys
import time
from collections.abc import Callable
from dataclasses import field
from pathlib import Path
from typing import Any

import yaml
from pymavlink.dialects.v20 import ardupilotmega as mav

import sepassured
from sepassured.airframe import parameter_names
from sepassured.config import load_config
from sepassured.errors import SepAssuredError, SitlError
from sepassured.inject import Injector, InjectStats, placement_from_ownship
from sepassured.mavlink.modes import FlightMode
from sepassured.model import frozen
from sepassured.model.missions import Flavour, wire_seq
from sepassured.scenario import Scenario, load_scenario
from sepassured.sitleval import autopilots, operator, processes
from sepassured.sitleval.autopilots import Home, Launch, Ports, Wind
from sepassured.sitleval.gcs import GroundStation
from sepassured.sitleval.processes import JsonLog, Proc
from sepassured.sitleval.recording import PlacementRecord, Recording
from sepassured.sitleval.report import log_time
from sepassured.sitleval.tap import Tap
from sepassured.sitleval.track import clear_ahead

BOOT_TIMEOUT_S = 120.0
"""SITL boots in 5-20 s; on a loaded machine give it minutes."""
HOME_TIMEOUT_S = 180.0
"""Until the autopilot has a GNSS fix and a home (ArduPlane's EKF takes ~30 s)."""
ARM_TIMEOUT_S = 180.0
"""Until the pre-arm checks pass (EKF aligned, GNSS good)."""
ON_LEG_TIMEOUT_S = 480.0
"""Take-off and climb-out to level flight on the leg (PX4's SIH plane: ~3 minutes)."""
ON_LEG_HOLD_S = 5.0
"""The aircraft must be level on the leg this long before the daemon starts."""
DAEMON_READY_TIMEOUT_S = 90.0
"""The daemon connects, reads the airframe and downloads the mission in a few seconds."""
POLL_S = 0.5
"""How often the harness looks at the flight."""
DONE_RATIO = 1.5
"""An intruder is done with once past its closest approach and this far (separation
ratio) from the ownship, both flying on as they fly now ..."""
FAR_RATIO = 3.0
"""... or when it never comes closer than this over the look-ahead (an intruder far above
that overtakes slowly)."""
DONE_LOOKAHEAD_S = 240.0
"""The look-ahead of those two tests."""
MIN_ENCOUNTER_S = 60.0
"""Record at least this long after the injection (the daemon sees traffic in seconds)."""
SETTLE_S = 30.0
"""After the restore, record this long more (the airspeed back to default, no new
avoidance)."""
RESTORE_WAIT_S = 150.0
"""With every intruder clear but the avoidance still in force, wait this long for the
daemon's restore before ending the run."""
MESSAGE_RATES_HZ: dict[int, float] = {
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    mav.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    mav.MAVLINK_MSG_ID_MISSION_CURRENT: 2.0,
    mav.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
}
"""What the ground station streams: positions at 10 Hz for the flown track."""
WIND_MESSAGE: dict[Flavour, int] = {
    "ardupilot": mav.MAVLINK_MSG_ID_WIND,
    "px4": mav.MAVLINK_MSG_ID_WIND_COV,
}
EXTRA_PARAMS: dict[Flavour, tuple[str, ...]] = {
    "ardupilot": ("SIM_WIND_SPD", "SIM_WIND_DIR", "ARSPD_USE", "ADSB_TYPE", "AVD_ENABLE"),
    "px4": ("FW_AIRSPD_STALL", "NAV_TRAFF_AVOID", "MIS_TKO_LAND_REQ", "FW_T_CLMB_MAX"),
}
"""Parameters read for the report besides the airframe's."""


@frozen
class EvalOptions:
    flavour: Flavour
    sitl: Path
    scenario: Path
    run_dir: Path
    wind: Wind | None = None
    seed: int | None = None
    timeout_s: float = 1200.0
    ports: Ports = field(default_factory=Ports)
    home: Home | None = None


def _package_root() -> Path:
    """The directory holding this ``sepassured`` package (the daemon runs from it)."""
    return Path(sepassured.__file__).resolve().parent.parent


class Harness:
    """One run (module docstring). ``say`` gets a line per milestone for a person."""

    def __init__(self, opts: EvalOptions, say: Callable[[str], None] | None = None) -> None:
        self.opts = opts
        self.say = say or (lambda _text: None)
        self.scenario: Scenario = load_scenario(opts.scenario)
        self.loop_t0 = time.monotonic()
        self.unix_offset = time.time() - time.monotonic()
        self.procs: list[Proc] = []
        self.phases: dict[str, float] = {}
        self.notes: list[str] = []
        self.gcs = GroundStation(opts.ports.gcs)
        self.taps = [
            Tap(
                "telemetry", opts.ports.telemetry, opts.ports.daemon_telemetry, flavour=opts.flavour
            ),
            Tap("mavsdk", opts.ports.mavsdk, opts.ports.daemon_mavsdk, flavour=opts.flavour),
        ]
        self.home: Home | None = None
        self.params: dict[str, float] = {}
        self.version = ""
        self.operator_wire: tuple[Any, ...] = ()
        self.leg: operator.Leg | None = None
        self.placement: PlacementRecord | None = None
        self.t_inject: float | None = None
        self.injector: Injector | None = None
        self.inject_task: asyncio.Task[InjectStats] | None = None
        self.daemon: Proc | None = None
        self.daemon_exit: int | None = None
        self.daemon_log = JsonLog(opts.run_dir / "daemon.log")
        self.final: tuple[Any, ...] | None = None
        self.floor_agl_m = 30.0
        self.margins_m = (0.0, 0.0)
        self.probe_steps: list[dict[str, Any]] = []
        """What :class:`~sepassured.sitleval.probe.Probe` did, step by step."""

    def _phase(self, name: str) -> None:
        self.phases[name] = time.monotonic()
        self.say(f"{time.monotonic() - self.loop_t0:7.1f} s  {name}")

    # ----------------------------------------------------------------------- run

    async def run(self) -> Recording:
        """SITL up, the ground station on it, the aircraft on its leg, then
        :meth:`_on_the_leg`; whatever happens, everything stopped and recorded."""
        self.opts.run_dir.mkdir(parents=True, exist_ok=True)
        try:
            await self._start_sitl()
            await self._ground_station()
            await self._fly_to_leg()
            await self._on_the_leg()
        except SepAssuredError as exc:
            self.notes.append(str(exc))
            self.say(f"error: {exc}")
        except asyncio.CancelledError:
            self.notes.append("interrupted")
            self.say("interrupted: cleaning up")
        finally:
            await asyncio.shield(self._shutdown())
        return self._recording()

    async def _on_the_leg(self) -> None:
        """The evaluation: the daemon started, the traffic injected, the encounter watched."""
        await self._start_daemon()
        await self._inject()
        await self._watch()

    async def _start_sitl(self) -> None:
        o = self.opts
        home = o.home or autopilots.HOMES[o.flavour]
        launch: Launch
        if o.flavour == "ardupilot":
            launch = autopilots.ardupilot_launch(o.sitl, o.run_dir, o.ports, home, o.wind)
        else:
            if o.wind is not None:
                raise SitlError("--wind: PX4's SIH simulator has no wind parameter")
            launch = autopilots.px4_launch(o.sitl, o.run_dir, o.ports, home)
        for tap in self.taps:
            await tap.open()
        await self.gcs.open()
        sitl = self._spawn("sitl", list(launch.argv), launch.cwd, launch.env)
        self._phase("sitl started")
        if launch.ready:
            await processes.wait_log(sitl, launch.ready, BOOT_TIMEOUT_S)
            for argv in launch.setup:
                await self._setup_command(argv)
        await self.gcs.wait_heartbeat(BOOT_TIMEOUT_S)
        self._phase("sitl up")

    async def _setup_command(self, argv: tuple[str, ...]) -> None:
        out = self.opts.run_dir / "sitl-setup.log"
        code = await processes.run_command(argv, self.opts.run_dir, out)
        if code != 0 and "stop" not in argv:
            raise SitlError(f"{' '.join(argv)}: exit {code} (see {out})")

    async def _ground_station(self) -> None:
        o, g = self.opts, self.gcs
        self.version = await g.autopilot_version()
        rates = dict(MESSAGE_RATES_HZ)
        rates[WIND_MESSAGE[o.flavour]] = 1.0
        for msg_id, hz in rates.items():
            result = await g.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, (float(msg_id), 1e6 / hz))
            if result != mav.MAV_RESULT_ACCEPTED:
                self.notes.append(f"message {msg_id} at {hz:g} Hz refused (MAV_RESULT {result})")
        deadline = time.monotonic() + HOME_TIMEOUT_S
        while not g.record.home:
            if time.monotonic() > deadline:
                raise SitlError(f"no HOME_POSITION within {HOME_TIMEOUT_S:g} s (no GNSS fix?)")
            await asyncio.sleep(POLL_S)
        h = g.record.home[-1][1]
        nominal = o.home or autopilots.HOMES[o.flavour]
        self.home = Home(
            lat_deg=h.lat_deg,
            lon_deg=h.lon_deg,
            alt_msl_m=h.alt_msl_m,
            heading_deg=nominal.heading_deg,
        )
        names = (*parameter_names(o.flavour), *EXTRA_PARAMS[o.flavour])
        self.params = await g.read_params(names, o.flavour)
        self._phase(
            f"home {h.lat_deg:.6f} {h.lon_deg:.6f} {h.alt_msl_m:.1f} m; "
            f"{len(self.params)} parameters; autopilot {self.version}"
        )

    async def _fly_to_leg(self) -> None:
        o, g = self.opts, self.gcs
        assert self.home is not None
        mission, self.leg = operator.operator_mission(self.home)
        result = await g.upload_mission(operator.wire_items(mission, o.flavour))
        if result != 0:
            raise SitlError(f"the operator's mission was refused (MAV_MISSION_RESULT {result})")
        self.operator_wire = await g.download_mission()
        self._phase(f"operator's mission uploaded ({len(mission.items)} items)")
        if o.flavour == "ardupilot":
            await g.set_mode(o.flavour, FlightMode.AUTO)
            await g.arm(ARM_TIMEOUT_S)
        else:
            await g.arm(ARM_TIMEOUT_S)
            await g.set_mode(o.flavour, FlightMode.AUTO)
        self._phase("armed, mission started")
        target = wire_seq(operator.LEG_INDEX, o.flavour)
        deadline = time.monotonic() + ON_LEG_TIMEOUT_S
        since: float | None = None
        while True:
            now = time.monotonic()
            self._check_alive()
            pos = g.record.positions[-1][1] if g.record.positions else None
            current = g.record.mission_current[-1][1].seq if g.record.mission_current else None
            if pos is not None and current == target and self.leg.flying(pos):
                since = now if since is None else since
                if now - since >= ON_LEG_HOLD_S:
                    break
            else:
                since = None
            if now > deadline:
                raise SitlError(
                    f"the aircraft was not level on its leg within {ON_LEG_TIMEOUT_S:g} s "
                    f"(mission item {current}, position {pos})"
                )
            await asyncio.sleep(POLL_S)
        self._phase("on the leg")

    async def _start_daemon(self) -> None:
        o = self.opts
        base = autopilots.kit_file("ardupilot.yaml" if o.flavour == "ardupilot" else "px4.yaml")
        doc = yaml.safe_load(base.read_text(encoding="utf-8"))
        doc["mavlink"]["url"] = f"udpin:127.0.0.1:{o.ports.daemon_telemetry}"
        doc["mavsdk"]["url"] = f"udpin://127.0.0.1:{o.ports.daemon_mavsdk}"
        doc.setdefault("service", {})["state_dir"] = str(o.run_dir / "state")
        path = o.run_dir / "daemon.yaml"
        path.write_text(
            f"# sitl-eval: {base} with the run's ports and state directory\n"
            + yaml.safe_dump(doc, sort_keys=False),
            encoding="utf-8",
        )
        cfg = load_config(path)
        self.floor_agl_m = cfg.guardian.floor_agl_m
        k = cfg.planner.sigma_k
        self.margins_m = (k * cfg.traffic.position_sigma_h_m, k * cfg.traffic.position_sigma_v_m)
        argv = [
            sys.executable,
            "-m",
            "sepassured",
            "run",
            "--config",
            str(path),
            "--log-format",
            "json",
        ]
        env = {"PYTHONPATH": str(_package_root())}
        self.daemon = self._spawn("daemon", argv, _package_root(), env)
        self._phase("daemon started")
        deadline = time.monotonic() + DAEMON_READY_TIMEOUT_S
        while not any(str(ln.get("msg", "")).startswith("ready") for ln in self.daemon_log.lines):
            self._check_alive()
            self.daemon_log.read()
            if time.monotonic() > deadline:
                raise SitlError(
                    f"the daemon did not log 'ready' within {DAEMON_READY_TIMEOUT_S:g} s"
                )
            await asyncio.sleep(POLL_S)
        self._phase("daemon ready")

    async def _inject(self) -> None:
        o, g = self.opts, self.gcs
        assert self.leg is not None
        pos = g.record.positions[-1][1]
        placement = placement_from_ownship(self.scenario, pos, self.leg.frame.course_deg)
        origin = placement.frame.origin
        self.placement = PlacementRecord(
            lat_deg=origin.lat_deg,
            lon_deg=origin.lon_deg,
            alt_msl_m=origin.alt_msl_m,
            course_deg=placement.frame.course_deg,
            z_offset_m=placement.z_offset_m,
        )

        def progress(stats: InjectStats) -> None:
            if stats.ticks == 1 and self.t_inject is None:
                self.t_inject = time.monotonic() - stats.wall_s

        self.injector = Injector(
            self.scenario,
            f"udpin:127.0.0.1:{o.ports.inject}",
            placement=placement,
            seed=o.seed,
            on_progress=progress,
            progress_period_s=0.0,
        )
        self.inject_task = asyncio.create_task(self.injector.run(), name="inject")
        deadline = time.monotonic() + 30.0
        while self.t_inject is None:
            if self.inject_task.done():
                self.inject_task.result()  # raises what stopped it
                raise SitlError("the injector stopped before its first report")
            if time.monotonic() > deadline:
                raise SitlError("the injector sent nothing within 30 s")
            await asyncio.sleep(0.05)
        self.phases["inject"] = self.t_inject
        self.say(f"{self.t_inject - self.loop_t0:7.1f} s  injecting {self.scenario.name}")

    # ----------------------------------------------------------------------- watching

    async def _watch(self) -> None:
        assert self.t_inject is not None
        deadline = self.loop_t0 + self.opts.timeout_s
        clear_since: float | None = None
        seen = 0
        while True:
            now = time.monotonic()
            self._check_alive()
            self.daemon_log.read()
            seen = self._say_uploads(seen)
            uploads = [
                ln
                for ln in self.daemon_log.lines
                if ln.get("event") == "upload" and ln.get("result") == "ok"
            ]
            last_restore = max(
                (self._log_t(ln) for ln in uploads if ln.get("action") == "restore"), default=None
            )
            avoided = any(ln.get("action") == "upload" for ln in uploads)
            clear = now - self.t_inject >= MIN_ENCOUNTER_S and self._all_clear()
            clear_since = (clear_since or now) if clear else None
            if clear and not avoided:
                self.notes.append("the daemon uploaded no avoidance")
                break
            if clear and last_restore is not None and now - last_restore >= SETTLE_S:
                break
            if clear_since is not None and now - clear_since >= RESTORE_WAIT_S:
                self.notes.append(f"no restore within {RESTORE_WAIT_S:g} s of the traffic clearing")
                break
            if now > deadline:
                self.notes.append(f"timed out after {self.opts.timeout_s:g} s")
                break
            await asyncio.sleep(POLL_S)
        self._phase("encounter over")

    def _log_t(self, line: dict[str, Any]) -> float:
        t = log_time(line, self.unix_offset)
        return t if t is not None else time.monotonic()

    def _say_uploads(self, seen: int) -> int:
        ups = [u for tap in self.taps for u in tap.record.uploads]
        for u in sorted(ups, key=lambda u: u.t_s)[seen:]:
            assert self.t_inject is not None
            self.say(
                f"{u.t_s - self.loop_t0:7.1f} s  upload on {u.link}: {u.count} items, "
                f"result {u.result} (t = {u.t_s - self.t_inject:.1f} s)"
            )
        return len(ups)

    def _all_clear(self) -> bool:
        """Every intruder done with (DONE_RATIO, FAR_RATIO) and no conflict in the
        daemon's last replan."""
        assert self.placement is not None and self.t_inject is not None
        if not self.gcs.record.positions:
            return False
        t, pos = self.gcs.record.positions[-1]
        if not clear_ahead(
            self.scenario,
            self.placement,
            self.t_inject,
            t,
            pos,
            DONE_LOOKAHEAD_S,
            DONE_RATIO,
            FAR_RATIO,
        ):
            return False
        # and the daemon, whose volumes are larger by its buffers, sees no conflict either
        ticks = [ln for ln in self.daemon_log.lines if ln.get("event") == "replan"]
        return not ticks or not ticks[-1].get("conflicts")

    def _check_alive(self) -> None:
        for p in self.procs:
            code = p.popen.poll()
            if code is not None and p.name == "sitl":
                raise SitlError(f"the SITL exited (code {code}); see {p.log_path}")
            if code is not None and p is self.daemon and self.daemon_exit is None:
                self.daemon_exit = code
                raise SitlError(f"the daemon exited early (code {code}); see {p.log_path}")

    # ----------------------------------------------------------------------- processes

    def _spawn(self, name: str, argv: list[str], cwd: Path, env: dict[str, str]) -> Proc:
        proc = processes.spawn(self.opts.run_dir, name, argv, cwd, env)
        self.procs.append(proc)
        return proc

    async def _shutdown(self) -> None:
        if self.injector is not None:
            self.injector.stop()
        if self.inject_task is not None:
            with contextlib.suppress(Exception, asyncio.CancelledError):
                async with asyncio.timeout(5):
                    await self.inject_task
        self.phases.setdefault("stop", time.monotonic())
        if self.daemon is not None:
            code = await processes.stop(self.daemon)
            self.daemon_exit = code if self.daemon_exit is None else self.daemon_exit
            self.daemon_log.read()
            self._phase(f"daemon stopped (exit {code})")
            await asyncio.sleep(2.0)  # the autopilot settles what the daemon left
        if self.gcs.last_heartbeat is not None:
            try:
                self.final = await self.gcs.download_mission()
            except SitlError as exc:
                self.notes.append(f"final mission download: {exc}")
        for p in reversed(self.procs):
            if p is not self.daemon:
                await processes.stop(p)
        for tap in self.taps:
            tap.close()
        self.gcs.close()
        self._phase("stopped")

    # ----------------------------------------------------------------------- result

    def _recording(self) -> Recording:
        g = self.gcs.record
        return Recording(
            flavour=self.opts.flavour,
            sitl=str(self.opts.sitl),
            scenario_path=str(self.opts.scenario),
            seed=self.opts.seed,
            wind=self.opts.wind.text() if self.opts.wind else None,
            autopilot_version=self.version,
            unix_offset_s=self.unix_offset,
            wall_s=time.monotonic() - self.loop_t0,
            t_inject_s=self.t_inject,
            placement=self.placement,
            home=g.home[-1][1] if g.home else None,
            params=self.params,
            floor_agl_m=self.floor_agl_m,
            margins_m=self.margins_m,
            operator=self.operator_wire,
            leg_index=operator.LEG_INDEX,
            final_mission=self.final,
            positions=tuple(g.positions),
            vfr_hud=tuple(g.vfr_hud),
            wind_estimates=tuple(g.wind),
            mission_current=tuple(g.mission_current),
            modes=tuple(g.modes),
            statustext=tuple(g.statustext),
            collisions=tuple(g.collisions),
            adsb_senders=dict(g.adsb_senders),
            uploads=tuple(
                sorted((u for t in self.taps for u in t.record.uploads), key=lambda u: u.t_s)
            ),
            commands=tuple(
                sorted((c for t in self.taps for c in t.record.commands), key=lambda c: c.t_s)
            ),
            set_current=tuple(
                sorted((s for t in self.taps for s in t.record.set_current), key=lambda s: s.t_s)
            ),
            daemon_downloads=tuple(sorted(d for t in self.taps for d in t.record.downloads)),
            daemon_mission_current=tuple(self.taps[1].record.mission_current),
            daemon_params={k: v for t in self.taps for k, v in t.record.params.items()},
            daemon_log=tuple(self.daemon_log.lines),
            daemon_exit=self.daemon_exit,
            phases=self.phases,
            notes=tuple(self.notes),
            probe_steps=tuple(self.probe_steps),
        )
