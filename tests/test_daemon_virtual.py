"""The daemon in virtual time: the real Daemon, Guardian, planner, track table and ownship
tracker, against a scripted telemetry link (a simulated aircraft flying what the fake
mission uploader holds) and ``FakeMissionUploader``, on an event loop whose clock jumps
to the next timer (a minute of flight takes a fraction of a wall second)."""

from __future__ import annotations

import asyncio
import json
import math
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sepassured.config import Config, parse_config
from sepassured.daemon import IMPOSTOR_ALERT, Daemon
from sepassured.geo import Geodetic, displace, geodetic_to_enu
from sepassured.model.events import (
    Collision,
    CommandAck,
    GlobalPosition,
    GnssFix,
    Heartbeat,
    HomePosition,
    LinkState,
    MissionCurrent,
    StatusText,
)
from sepassured.model.missions import MavCmd, Mission, Waypoint, waypoint_items, wire_seq
from sepassured.notify import Notifier
from sepassured.statefile import StateFile
from sepassured.testing import FakeMissionUploader, ScriptedLink, VirtualTimeLoop, inline_offload
from sepassured.traffic import report_from_state

pytestmark = pytest.mark.fast

HOME = Geodetic(47.0, 8.0, 400.0)
START = Geodetic(47.0, 8.0, 500.0)
SPEED_MPS = 25.0
ICAO = 0xABC123


def _wp(north_m: float, alt_m: float = 500.0) -> Waypoint:
    lat, lon, alt = displace(START.lat_deg, START.lon_deg, alt_m, north_m, 0.0, 0.0)
    return Waypoint(lat_deg=lat, lon_deg=lon, alt_msl_m=alt)


def operator_mission() -> Mission:
    """Behind the start, 12 km north, 20 km north; the aircraft flies to index 1."""
    return Mission.of(waypoint_items([_wp(-2000.0), _wp(12000.0), _wp(20000.0)]))


def make_config(tmp_path: Path, **sections: dict[str, Any]) -> Config:
    doc: dict[str, Any] = {
        "separation": {"preset": "f3442"},
        "planner": {"nodes": 30},
        "guardian": {"fallback": "loiter"},
        "service": {"state_dir": str(tmp_path / "state")},
    }
    for name, values in sections.items():
        doc.setdefault(name, {}).update(values)
    return parse_config(doc, "test.yaml")


@dataclass
class Intruder:
    """Straight-line traffic reported at 1 Hz from ``on_s`` to ``off_s`` (daemon time
    after start), ``north_m``/``east_m`` of the ownship's start at ``on_s``."""

    north_m: float
    east_m: float = 0.0
    alt_m: float = 500.0
    v_north_mps: float = -30.0
    v_east_mps: float = 0.0
    on_s: float = 2.0
    off_s: float = math.inf
    icao: int = ICAO


class FakeAutopilot:
    """Flies the mission the fake uploader holds (point mass, instant turns) and streams
    its telemetry into the scripted link like an autopilot: HEARTBEAT, GPS_RAW_INT and
    MISSION_CURRENT at 1 Hz, GLOBAL_POSITION_INT at 5 Hz, HOME_POSITION every 5 s; it
    answers COMMAND_LONG (DO_SET_MODE, RTL) with COMMAND_ACK and changes mode."""

    def __init__(
        self,
        link: ScriptedLink,
        uploader: FakeMissionUploader,
        *,
        armed: bool = True,
        mode: str = "auto",
        intruders: tuple[Intruder, ...] = (),
    ) -> None:
        self.link = link
        self.up = uploader
        self.flavour = uploader.flavour
        self.armed = armed
        self.mode = mode
        self.intruders = intruders
        self.e, self.n, self.alt = 0.0, 0.0, START.alt_msl_m
        self.v = (SPEED_MPS, 0.0, 0.0)
        self.speed = SPEED_MPS
        self.t0 = 0.0
        self.commands: list[tuple[int, tuple[float, ...]]] = []
        self.parser = mavlink.MAVLink(None)
        link.on_send_bytes = self._on_bytes

    def _custom_mode(self) -> int:
        if self.flavour == "ardupilot":
            return {"auto": 10, "loiter": 12, "rtl": 11, "manual": 0}[self.mode]
        sub = {"auto": 4, "loiter": 3, "rtl": 5}.get(self.mode)
        return (1 << 16) if sub is None else (4 << 16) | (sub << 24)

    def _on_bytes(self, raw: bytes) -> None:
        for msg in self.parser.parse_buffer(raw) or []:
            if msg.get_type() != "COMMAND_LONG":
                continue
            params = (msg.param1, msg.param2, msg.param3)
            self.commands.append((msg.command, params))
            if msg.command == 176:
                self.mode = "loiter"
            elif msg.command == 20:
                self.mode = "rtl"
            elif msg.command == 178 and msg.param2 == -2:  # DO_CHANGE_SPEED: the default
                self.speed = SPEED_MPS
            self.link.push(CommandAck(system_id=1, component_id=1, command=msg.command, result=0))

    def _geodetic(self, e: float, n: float, alt: float) -> tuple[float, float, float]:
        return displace(START.lat_deg, START.lon_deg, alt, n, e, 0.0)

    def _fly(self, dt: float) -> None:
        if self.mode != "auto":
            return  # loiter/RTL: circling where it is (for these tests: standing)
        items = self.up.mission.items
        budget = self.speed * dt
        while budget > 0 and self.up.current is not None and self.up.current < len(items):
            item = items[self.up.current]
            if item.command == MavCmd.DO_CHANGE_SPEED:
                # -2: back to the default speed (MAVLink); no wind: airspeed = ground speed
                self.speed = SPEED_MPS if item.param2 == -2 else item.param2 or self.speed
                self.up.current += 1
                continue
            if not item.has_position:
                self.up.current += 1
                continue
            te, tn, tu = geodetic_to_enu(
                item.lat_deg, item.lon_deg, item.alt_m, Geodetic(START.lat_deg, START.lon_deg, 0.0)
            )
            de, dn, du = te - self.e, tn - self.n, tu - self.alt
            dist = math.sqrt(de * de + dn * dn + du * du)
            if dist <= budget or dist < 1.0:
                self.e, self.n, self.alt = float(te), float(tn), float(tu)
                budget -= dist
                if self.up.current < len(items) - 1:
                    self.up.current += 1
                else:
                    break
                continue
            f = budget / dist
            self.v = (
                float(dn) / dist * self.speed,
                float(de) / dist * self.speed,
                -float(du) / dist * self.speed,
            )
            self.e += float(de) * f
            self.n += float(dn) * f
            self.alt += float(du) * f
            budget = 0.0

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        self.t0 = loop.time()
        step = 0.2
        k = 0
        while True:
            t = k * step
            if k % 5 == 0:
                self._slow(t)
            lat, lon, alt = self._geodetic(self.e, self.n, self.alt)
            self.link.push(
                GlobalPosition(
                    system_id=1,
                    component_id=1,
                    time_boot_ms=int(t * 1000),
                    lat_deg=lat,
                    lon_deg=lon,
                    alt_msl_m=alt,
                    relative_alt_m=alt - HOME.alt_msl_m,
                    velocity_ned_mps=self.v,
                    heading_deg=0.0,
                )
            )
            await asyncio.sleep(step)
            self._fly(step)
            k += 1

    def _slow(self, t: float) -> None:
        base = 1 | (128 if self.armed else 0)
        ap = 3 if self.flavour == "ardupilot" else 12
        self.link.push(
            Heartbeat(
                system_id=1,
                component_id=1,
                vehicle_type=1,
                autopilot=ap,
                base_mode=base,
                custom_mode=self._custom_mode(),
                system_status=4,
            )
        )
        lat, lon, alt = self._geodetic(self.e, self.n, self.alt)
        self.link.push(
            GnssFix(
                system_id=1,
                component_id=1,
                fix_type=3,
                satellites_visible=12,
                lat_deg=lat,
                lon_deg=lon,
                alt_msl_m=alt,
                eph=0.8,
                epv=1.2,
                ground_speed_mps=self.speed,
                course_deg=0.0,
            )
        )
        if int(t) % 5 == 0:
            self.link.push(
                HomePosition(
                    system_id=1,
                    component_id=1,
                    lat_deg=HOME.lat_deg,
                    lon_deg=HOME.lon_deg,
                    alt_msl_m=HOME.alt_msl_m,
                )
            )
        if self.up.current is not None:
            self.link.push(
                MissionCurrent(
                    system_id=1,
                    component_id=1,
                    seq=wire_seq(self.up.current, self.flavour),
                    total=len(self.up.mission.items),  # home excluded, as ArduPilot sends
                    mission_state=3,
                    mission_mode=1,
                )
            )
        for intr in self.intruders:
            if intr.on_s <= t < intr.off_s:
                dt = t - intr.on_s
                lat, lon, alt = displace(
                    START.lat_deg,
                    START.lon_deg,
                    intr.alt_m,
                    intr.north_m + intr.v_north_mps * dt,
                    intr.east_m + intr.v_east_mps * dt,
                    0.0,
                )
                self.link.push(
                    report_from_state(
                        icao_address=intr.icao,
                        lat_deg=lat,
                        lon_deg=lon,
                        alt_msl_m=alt,
                        velocity_ned_mps=(intr.v_north_mps, intr.v_east_mps, 0.0),
                    )
                )


@dataclass
class Run:
    daemon: Daemon
    link: ScriptedLink
    up: FakeMissionUploader
    ap: FakeAutopilot


Script = Callable[[Run], Awaitable[None]]


def run_daemon(
    config: Config,
    script: Script,
    *,
    uploader: FakeMissionUploader | None = None,
    armed: bool = True,
    mode: str = "auto",
    intruders: tuple[Intruder, ...] = (),
) -> Run:
    """Run the daemon on the virtual clock while ``script`` plays, then stop it cleanly."""
    up = uploader or FakeMissionUploader("ardupilot", operator_mission(), current_index=1)

    async def main() -> Run:
        link = ScriptedLink()
        ap = FakeAutopilot(link, up, armed=armed, mode=mode, intruders=intruders)
        daemon = Daemon(
            config,
            link=link,
            uploader=up,
            notifier=Notifier(None),
            state_file=StateFile.in_dir(config.service.state_dir),
            offload=inline_offload,
        )
        run = Run(daemon, link, up, ap)
        task = asyncio.create_task(daemon.run(), name="daemon")
        fly = asyncio.create_task(ap.run(), name="autopilot")
        try:
            await asyncio.wait_for(daemon.ready.wait(), 30.0)
            await script(run)
            daemon.stop("test over")
            await asyncio.wait_for(task, 60.0)
        finally:
            fly.cancel()
            task.cancel()
        return run

    with asyncio.Runner(loop_factory=VirtualTimeLoop) as runner:
        return runner.run(main())


def _texts(link: ScriptedLink) -> list[str]:
    return [e.text for _, e in link.sent if isinstance(e, StatusText)]


def _collisions(link: ScriptedLink) -> list[Collision]:
    return [e for _, e in link.sent if isinstance(e, Collision)]


def _timed_collisions(link: ScriptedLink) -> list[tuple[float, Collision]]:
    return [(t, e) for t, e in link.sent if isinstance(e, Collision)]


# --------------------------------------------------------------------------- tests

HEAD_ON = Intruder(north_m=6000.0)
"""Same altitude, closing at 55 m/s from 6 km: a loss of separation in about 100 s."""


def _ok(r: Run) -> list[str]:
    return [u.action for u in r.daemon.uploads if u.ok]


def test_conflict_appears_avoidance_uploaded_then_kept_and_left_in_place_on_exit(
    tmp_path: Path,
) -> None:
    """The daemon stops while the intruder is still closing: putting the operator's
    mission back would turn into it, so the avoidance stays and the ground station is
    told (SIGTERM restored it straight into the head-on intruder before)."""

    async def script(r: Run) -> None:
        await asyncio.sleep(30.0)
        # Still avoiding when the daemon is told to stop: the file says so.
        saved = StateFile.in_dir(tmp_path / "state").load()
        assert saved is not None and saved.uploaded is not None
        assert saved.uploaded.items == r.up.mission.items

    r = run_daemon(make_config(tmp_path), script, intruders=(HEAD_ON,))
    # One avoidance while the conflict lasts (the plan stays valid: nothing more is
    # uploaded), left on the autopilot at exit.
    assert _ok(r) == ["upload"]
    avoid = r.daemon.uploads[0]
    op = operator_mission()
    assert len(avoid.mission.items) > len(op.items)
    # The operator's remaining waypoints follow the spliced avoidance items.
    tail = avoid.mission.items[-2:]
    assert [(it.lat_deg, it.lon_deg, it.alt_m) for it in tail] == [
        (it.lat_deg, it.lon_deg, it.alt_m) for it in op.items[1:]
    ]
    assert r.up.mission.items == avoid.mission.items
    tick = next(h for h in r.daemon.history if h.action == "upload")
    assert tick.conflicts == 1 and tick.tracks == 1 and tick.chosen and tick.acted
    later = [h for h in r.daemon.history if h.time_s > tick.time_s]
    assert len(later) >= 20 and all(h.action == "keep" for h in later)
    texts = _texts(r.link)
    assert any(t.startswith("DAA: conflict") for t in texts)
    assert "DAA: avoiding ABC123" in texts  # the upload happened: then it is said
    assert texts[-1] == "DAA: exiting, avoidance left in place"
    coll = _collisions(r.link)
    assert coll[0].threat_id == ICAO and coll[0].threat_level == 2  # high: before the upload
    after = [c for t_s, c in _timed_collisions(r.link) if t_s > avoid.time_s + 1.0]
    # flown: low (the avoidance handles it), action up/down, real miss distances
    assert after and all(c.threat_level == 1 for c in after)
    assert all(c.action == 2 for c in after)  # MAV_COLLISION_ACTION_ASCEND_OR_DESCEND
    assert all(c.altitude_minimum_delta_m >= 0.9 * 76.2 for c in after)  # f3442: 250 ft
    assert after[-1].time_to_minimum_delta_s > 0  # still closing at exit: never "none"
    saved = StateFile.in_dir(tmp_path / "state").load()
    assert saved is not None and saved.operator.items == op.items
    assert saved.uploaded is not None and saved.uploaded.items == avoid.mission.items


def test_plan_still_valid_nothing_uploaded(tmp_path: Path) -> None:
    # Traffic 3 km to the east, flying north beside us: a track, no conflict.
    beside = Intruder(north_m=0.0, east_m=3000.0, v_north_mps=25.0)

    async def script(r: Run) -> None:
        await asyncio.sleep(30.0)

    r = run_daemon(make_config(tmp_path), script, intruders=(beside,))
    assert r.daemon.uploads == [] and r.up.uploads == []
    ticks = [h for h in r.daemon.history if h.action != "idle"]
    assert len(ticks) >= 20
    assert all(h.action == "keep" and h.conflicts == 0 and h.tracks == 1 for h in ticks)
    assert _collisions(r.link) == [] and _texts(r.link) == []


def test_conflict_clears_operator_mission_restored(tmp_path: Path) -> None:
    gone = Intruder(north_m=6000.0, off_s=15.0)  # stops reporting: the track times out

    async def script(r: Run) -> None:
        await asyncio.sleep(40.0)

    cfg = make_config(tmp_path, service={"restore_mission_on_shutdown": False})
    r = run_daemon(cfg, script, intruders=(gone,))
    assert _ok(r) == ["upload", "restore"]
    restore = r.daemon.uploads[1]
    assert restore.mission.items == operator_mission().items
    assert r.up.mission.items == operator_mission().items
    # Restored with the operator's waypoint the avoidance rejoined as the current item.
    assert restore.current_index == 1
    tick = next(h for h in r.daemon.history if h.action == "restore")
    assert tick.time_s - r.daemon.uploads[0].time_s >= 5.0  # upload rate limit
    assert "DAA: clear of traffic, mission restored" in _texts(r.link)


def test_infeasible_takes_the_fallback_over_the_link(tmp_path: Path) -> None:
    # No room: a 10 m altitude band and a 20 m corridor, minima of 610 m / 76 m.
    cfg = make_config(
        tmp_path,
        planner={"floor_msl": "495 m", "ceiling_msl": "505 m", "corridor_half_width": "20 m"},
    )

    async def script(r: Run) -> None:
        await asyncio.sleep(12.0)

    r = run_daemon(cfg, script, intruders=(HEAD_ON,))
    assert r.daemon.uploads == []
    tick = next(h for h in r.daemon.history if h.action == "fallback")
    assert tick.acted and tick.reason.startswith("infeasible")
    # ArduPlane LOITER (12) by MAV_CMD_DO_SET_MODE, acknowledged.
    assert r.ap.commands == [(176, (1.0, 12.0, 0.0))]
    assert [(c.action, c.result.ok) for c in r.daemon.commands_sent] == [("loiter", True)]
    assert r.ap.mode == "loiter"
    texts = _texts(r.link)
    assert "DAA: no safe avoidance path" in texts and "DAA: fallback LOITER" in texts


@pytest.mark.parametrize("act_when", ["never", "disarmed"])
def test_advisory_alerts_but_uploads_nothing(tmp_path: Path, act_when: str) -> None:
    async def script(r: Run) -> None:
        await asyncio.sleep(12.0)

    if act_when == "never":
        r = run_daemon(
            make_config(tmp_path, guardian={"act_when": "never"}), script, intruders=(HEAD_ON,)
        )
    else:
        r = run_daemon(make_config(tmp_path), script, intruders=(HEAD_ON,), armed=False)
    assert r.daemon.uploads == [] and r.up.uploads == []
    advisory = [h for h in r.daemon.history if h.conflicts]
    assert advisory and all(h.advisory and not h.acted for h in advisory)
    assert any(t.startswith("DAA: conflict") for t in _texts(r.link))
    assert _collisions(r.link)


def test_upload_refused_keeps_the_previous_mission_reports_and_retries(tmp_path: Path) -> None:
    up = FakeMissionUploader("ardupilot", operator_mission(), current_index=1)
    up.refuse_next = 1

    async def script(r: Run) -> None:
        await asyncio.sleep(4.5)  # the first upload is refused at t = 6 s
        await asyncio.sleep(2.0)
        assert [u.ok for u in r.daemon.uploads] == [False]
        assert r.up.mission.items == operator_mission().items  # unchanged
        saved = StateFile.in_dir(tmp_path / "state").load()
        assert saved is not None and saved.uploaded is None  # the file says the same
        await asyncio.sleep(10.0)

    cfg = make_config(tmp_path, service={"restore_mission_on_shutdown": False})
    r = run_daemon(cfg, script, uploader=up, intruders=(HEAD_ON,))
    assert [u.ok for u in r.daemon.uploads] == [False, True]
    assert "DENIED" in r.daemon.uploads[0].detail
    assert r.daemon.uploads[1].time_s - r.daemon.uploads[0].time_s >= 5.0  # rate limit
    assert len(up.refused) == 1 and len(up.uploads) == 1
    assert "DAA: avoidance upload failed" in _texts(r.link)
    said = [t for t, e in r.link.sent if isinstance(e, StatusText) and "avoiding" in e.text]
    assert said and min(said) >= r.daemon.uploads[1].time_s  # only once it was uploaded
    assert r.daemon.counters["uploads_failed"] == 1


def test_link_loss_stops_acting_and_recovery_resyncs_and_acts(tmp_path: Path) -> None:
    late = Intruder(north_m=6000.0, on_s=14.0)  # appears while the link is down

    async def script(r: Run) -> None:
        await asyncio.sleep(6.0)
        r.link.set_state(LinkState.STALE)
        await asyncio.sleep(15.0)
        down = r.daemon.status()
        assert down["link"] == "stale" and not down["armed"]
        assert r.daemon.uploads == []
        downloads = r.up.calls.count("download")
        r.link.set_state(LinkState.CONNECTED)
        await asyncio.sleep(12.0)
        assert r.up.calls.count("download") == downloads + 1  # re-synced on recovery

    cfg = make_config(tmp_path, service={"restore_mission_on_shutdown": False})
    r = run_daemon(cfg, script, intruders=(late,))
    # While the link was down: no valid ownship, nothing done; after: the avoidance.
    assert _ok(r) == ["upload"]
    assert r.daemon.uploads[0].time_s > 1000.0 + 21.0
    during = [h for h in r.daemon.history if 1008.5 < h.time_s < 1021.0]
    assert during and all(h.action == "idle" for h in during)
    assert r.daemon.counters["link_stale"] == 1
    assert r.link.counters["lost_while_down"] > 0


def test_restart_mid_avoidance_resumes_it_and_restores_only_when_clear(tmp_path: Path) -> None:
    """A daemon restart during an avoidance: the autopilot's download is our avoidance,
    not the operator's mission. With the intruder still there it is flown on (no restore
    first, no gap on the conflicting route); once the traffic is gone the operator's
    mission comes back, with the rejoin waypoint current and the default speed."""
    cfg = make_config(tmp_path, service={"restore_mission_on_shutdown": False})
    up = FakeMissionUploader("ardupilot", operator_mission(), current_index=1)

    async def avoid(r: Run) -> None:
        await asyncio.sleep(10.0)

    first = run_daemon(cfg, avoid, uploader=up, intruders=(HEAD_ON,))
    assert _ok(first) == ["upload"]
    avoidance = up.mission
    assert avoidance.items != operator_mission().items  # left on the autopilot
    on_disk = json.loads((tmp_path / "state" / "operator-mission.json").read_text())
    assert len(on_disk["operator"]["items"]) == 3 and on_disk["uploaded"] is not None

    # restarted while the intruder still closes (it is 6 km out again at the restart)
    up2 = FakeMissionUploader("ardupilot", avoidance, current_index=2)
    second = run_daemon(cfg, avoid, uploader=up2, intruders=(Intruder(north_m=5500.0),))
    assert second.daemon.operator_mission is not None
    assert second.daemon.operator_mission.items == operator_mission().items
    assert "restore" not in _ok(second)
    assert second.daemon.guardian is not None and second.daemon.guardian.avoiding
    assert "DAA: avoidance resumed" in _texts(second.link)

    # restarted with the traffic gone: restored once the route has been clear 5 s
    up3 = FakeMissionUploader("ardupilot", up2.mission, current_index=2)

    async def wait(r: Run) -> None:
        await asyncio.sleep(12.0)

    third = run_daemon(cfg, wait, uploader=up3)
    assert _ok(third) == ["restore"]
    assert up3.mission.items == operator_mission().items and up3.current == 1
    assert [c.action for c in third.daemon.commands_sent] == ["default speed"]
    assert third.ap.commands[-1] == (178, (0.0, -2.0, -1.0))  # DO_CHANGE_SPEED -2
    saved = StateFile.in_dir(tmp_path / "state").load()
    assert saved is not None and saved.uploaded is None
    assert saved.operator.items == operator_mission().items


def test_new_mission_from_the_operator_replaces_the_saved_one(tmp_path: Path) -> None:
    cfg = make_config(tmp_path)
    other = Mission.of(waypoint_items([_wp(-1000.0), _wp(5000.0)]))

    async def idle(r: Run) -> None:
        await asyncio.sleep(2.0)

    run_daemon(cfg, idle)
    second = run_daemon(
        cfg, idle, uploader=FakeMissionUploader("ardupilot", other, current_index=1)
    )
    assert second.daemon.operator_mission is not None
    assert second.daemon.operator_mission.items == other.items
    assert second.daemon.uploads == []
    saved = StateFile.in_dir(tmp_path / "state").load()
    assert saved is not None and saved.operator.items == other.items


def test_corrupt_state_file_is_moved_aside_not_lost(tmp_path: Path) -> None:
    state = tmp_path / "state"
    state.mkdir()
    (state / "operator-mission.json").write_text('{"format": "sepassured-state", "vers')

    async def idle(r: Run) -> None:
        await asyncio.sleep(2.0)

    r = run_daemon(make_config(tmp_path), idle)
    kept = list(state.glob("operator-mission.json.bad-*"))
    assert len(kept) == 1 and kept[0].read_text().startswith('{"format"')
    saved = StateFile.in_dir(state).load()  # a good one was written from the download
    assert saved is not None and saved.operator.items == operator_mission().items
    assert r.daemon.ready.is_set()


def test_a_mission_uploaded_by_the_operator_in_flight_is_downloaded(tmp_path: Path) -> None:
    new = Mission.of(waypoint_items([_wp(-2000.0), _wp(8000.0), _wp(15000.0), _wp(20000.0)]))

    async def script(r: Run) -> None:
        await asyncio.sleep(8.0)
        r.up.mission, r.up.current = new, 1  # the ground station uploads another mission
        await asyncio.sleep(8.0)

    r = run_daemon(make_config(tmp_path), script)
    assert r.daemon.operator_mission is not None
    assert r.daemon.operator_mission.items == new.items
    assert r.daemon.uploads == []
    saved = StateFile.in_dir(tmp_path / "state").load()
    assert saved is not None and saved.operator.items == new.items


def test_act_when_always_uploads_even_disarmed_in_manual(tmp_path: Path) -> None:
    async def script(r: Run) -> None:
        await asyncio.sleep(10.0)

    cfg = make_config(
        tmp_path,
        guardian={"act_when": "always"},
        service={"restore_mission_on_shutdown": False},
    )
    r = run_daemon(cfg, script, intruders=(HEAD_ON,), armed=False)
    assert _ok(r) == ["upload"]
    assert not r.daemon.status()["armed"]


def test_a_second_autopilot_on_the_link_is_ignored_and_the_conflict_still_avoided(
    tmp_path: Path,
) -> None:
    """While the link reports a second sender claiming the autopilot's ids (a spoofed
    "disarmed" HEARTBEAT, or two vehicles on one system id; the link never delivers its
    frames) the ground station is told, and the conflict is avoided through the bound
    autopilot all the same: an impostor cannot switch avoidance off."""

    async def script(r: Run) -> None:
        r.link.conflict = "udp 127.0.0.1:40001 claims system 1 / component 1"
        await asyncio.sleep(20.0)
        assert r.daemon.status()["autopilot_conflict"]
        assert "TWO AUTOPILOTS" in r.daemon._status_text()
        r.link.conflict = None
        await asyncio.sleep(10.0)
        assert not r.daemon.status()["autopilot_conflict"]

    cfg = make_config(tmp_path, service={"restore_mission_on_shutdown": False})
    r = run_daemon(cfg, script, intruders=(HEAD_ON,))
    assert _ok(r) == ["upload"] and r.daemon.uploads[0].time_s < 1000.0 + 20.0
    assert IMPOSTOR_ALERT in _texts(r.link)
    during = [h for h in r.daemon.history if h.time_s < 1019.0 and h.conflicts]
    assert during and any(h.acted for h in during)
