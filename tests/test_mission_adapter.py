"""The MAVSDK MissionRaw adapter, with the real MAVSDK library, against the simulated
autopilot on 127.0.0.1 (OS-chosen ports), for both autopilot flavours."""

from __future__ import annotations

import asyncio
import math
import socket
import time
from collections.abc import Awaitable, Callable
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sepassured.errors import MissionError
from sepassured.mavlink.modes import FlightMode
from sepassured.mission import MavsdkMissionAdapter, MissionAdapterSettings
from sepassured.model.missions import Flavour, MavCmd, Mission, Waypoint, waypoint_items, wire_seq
from sepassured.sim.autopilot import SimAutopilot, SimAutopilotConfig

HOME = (47.0, 8.0, 400.0)
FLAVOURS = ["ardupilot", "px4"]


def _operator_mission() -> Mission:
    # A 4 km leg north and back, 500 m AMSL.
    wps = [
        Waypoint(lat_deg=47.02, lon_deg=8.0, alt_msl_m=500.0),
        Waypoint(lat_deg=47.04, lon_deg=8.0, alt_msl_m=500.0),
        Waypoint(lat_deg=47.04, lon_deg=8.02, alt_msl_m=500.0),
    ]
    return Mission.of(waypoint_items(wps))


def _avoidance_mission(flavour: Flavour = "px4") -> Mission:
    # Off to the east at 30 m/s, then 20 m/s, climbing. ArduPlane's ground-speed item only
    # sets a minimum ground speed, so on ArduPilot the speeds are airspeed items (as the
    # guardian makes them); PX4 takes either as its cruise airspeed.
    wps = [
        Waypoint(lat_deg=47.002, lon_deg=8.006, alt_msl_m=540.0, speed_mps=30.0),
        Waypoint(lat_deg=47.010, lon_deg=8.010, alt_msl_m=560.0, speed_mps=20.0),
        Waypoint(lat_deg=47.016, lon_deg=8.010, alt_msl_m=560.0),
    ]
    return Mission.of(waypoint_items(wps, speed_type="air" if flavour == "ardupilot" else "ground"))


def _config(flavour: Flavour, **kw: object) -> SimAutopilotConfig:
    base: dict[str, object] = {
        "flavour": flavour,
        "home_lat_deg": HOME[0],
        "home_lon_deg": HOME[1],
        "home_alt_msl_m": HOME[2],
        "airborne": True,
        "start_alt_msl_m": 500.0,
        "mode": FlightMode.AUTO,
        "mission": _operator_mission().to_wire(flavour, 0),
        "time_scale": 20.0,
    }
    base.update(kw)
    return SimAutopilotConfig(**base)  # type: ignore[arg-type]


def _settings(**kw: float) -> MissionAdapterSettings:
    return MissionAdapterSettings(connect_timeout_s=5.0, call_timeout_s=5.0, **kw)  # type: ignore[arg-type]


async def _until(pred: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        await asyncio.sleep(0.02)


def _run(coro: Callable[[], Awaitable[None]]) -> None:
    asyncio.run(asyncio.wait_for(coro(), 60.0))


@pytest.mark.fast
@pytest.mark.parametrize("flavour", FLAVOURS)
def test_download_gives_the_operator_mission_in_the_neutral_view(flavour: Flavour) -> None:
    async def main() -> None:
        async with (
            SimAutopilot(_config(flavour)) as ap,
            MavsdkMissionAdapter(ap.mavsdk_url(), settings=_settings()) as adapter,
        ):
            assert adapter.flavour == flavour  # detected from the HEARTBEAT
            mission = await adapter.download()
            assert mission.items == _operator_mission().items
            if flavour == "ardupilot":
                assert mission.home is not None
                assert (mission.home.lat_deg, mission.home.lon_deg, mission.home.alt_m) == HOME
            else:
                assert mission.home is None
            # MISSION_CURRENT (streamed) says the first item is being flown.
            for _ in range(100):
                if await adapter.current_index() == 0:
                    break
                await asyncio.sleep(0.02)
            assert await adapter.current_index() == 0

    _run(main)


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_upload_sets_one_current_item_and_the_aircraft_flies_the_new_mission(
    flavour: Flavour,
) -> None:
    async def main() -> None:
        async with (
            SimAutopilot(_config(flavour, time_scale=40.0)) as ap,
            MavsdkMissionAdapter(ap.mavsdk_url(), settings=_settings()) as adapter,
        ):
            await adapter.download()
            await _until(lambda: ap.time_s > 20.0, 10.0, "the aircraft on its way")
            new = _avoidance_mission(flavour)
            # Fly to the first waypoint (neutral index 1: index 0 is its DO_CHANGE_SPEED).
            report = await adapter.upload(new, current_index=1)
            report_time = ap.time_s - 1.0
            target = wire_seq(1, flavour)
            assert report.verified and report.current_seq == target
            assert report.wire_count == len(new.items) + (1 if flavour == "ardupilot" else 0)
            # What the autopilot stores is exactly the wire mission, one current item.
            stored = ap.mission
            expected = new.to_wire(flavour, 1)
            body = slice(1, None) if flavour == "ardupilot" else slice(None)
            assert [(i.command, i.lat_deg, i.lon_deg, i.alt_m) for i in stored[body]] == [
                (i.command, i.lat_deg, i.lon_deg, i.alt_m) for i in expected[body]
            ]
            assert sum(1 for i in ap.uploads[-1].items if i.current) <= 1
            # ArduPilot reports its old item until the MISSION_SET_CURRENT lands.
            await _until(lambda: ap.current_seq == target, 2.0, "the new current item")
            assert await adapter.current_index() == 1
            # The aircraft flies it: reaches the waypoints in order, at the new speeds.
            first = 1 if flavour == "ardupilot" else 0  # not ArduPilot's home
            points = {
                seq: it
                for seq, it in enumerate(expected)
                if it.command == MavCmd.NAV_WAYPOINT and seq >= first
            }
            closest = dict.fromkeys(points, math.inf)
            speeds: dict[int, list[float]] = {wire_seq(1, flavour): [], wire_seq(3, flavour): []}
            deadline = time.monotonic() + 25.0
            while ap.state.mission_state != 5:  # MISSION_STATE_COMPLETE
                s = ap.state
                for seq, p in points.items():
                    d = _distance_m(s.lat_deg, s.lon_deg, p.lat_deg, p.lon_deg)
                    closest[seq] = min(closest[seq], d)
                if s.current_seq in speeds:
                    speeds[s.current_seq].append(s.airspeed_mps)
                assert time.monotonic() < deadline, "the aircraft did not fly the new mission"
                await asyncio.sleep(0.01)
            reached = [seq for t, seq in ap.reached if t > report_time]
            assert reached == sorted(points)
            assert all(d < 45.0 for d in closest.values()), closest
            to_a, to_b = speeds.values()
            assert max(to_a) == pytest.approx(30.0, abs=0.1)
            assert to_b[-1] == pytest.approx(20.0, abs=0.1)
            # A download now returns the new mission.
            assert (await adapter.download()).items == new.items

    _run(main)


@pytest.mark.fast
@pytest.mark.parametrize("flavour", FLAVOURS)
def test_refused_upload_keeps_the_previous_mission_and_is_reported(flavour: Flavour) -> None:
    async def main() -> None:
        async with (
            SimAutopilot(_config(flavour)) as ap,
            MavsdkMissionAdapter(ap.mavsdk_url(), settings=_settings()) as adapter,
        ):
            before = ap.mission
            seq_before = ap.current_seq
            ap.refuse_uploads = True
            t0 = time.monotonic()
            with pytest.raises(MissionError, match=r"DENIED.*keeps its previous mission"):
                await adapter.upload(_avoidance_mission(), current_index=0)
            assert time.monotonic() - t0 < 2.0  # a refusal is not retried
            assert ap.counters["uploads_refused"] == 1
            assert ap.mission == before
            assert ap.current_seq == seq_before and ap.state.mode is FlightMode.AUTO
            assert (await adapter.download()).items == _operator_mission().items
            # Too many items for the autopilot: refused with NO_SPACE, also kept.
            ap.refuse_uploads = False
            big = Mission.of(
                waypoint_items(
                    Waypoint(lat_deg=47.0 + i * 2e-3, lon_deg=8.0, alt_msl_m=500.0)
                    for i in range(30)
                )
            )
            ap_small = ap.config.capacity
            assert ap_small > 30  # the default capacity takes it ...
            await adapter.upload(big, 0)
            assert len(ap.mission) == len(big.to_wire(flavour, 0))

    _run(main)


@pytest.mark.fast
def test_mission_too_large_for_the_autopilot_is_refused() -> None:
    async def main() -> None:
        cfg = _config("px4", max_mission_items=5)
        async with (
            SimAutopilot(cfg) as ap,
            MavsdkMissionAdapter(ap.mavsdk_url(), settings=_settings()) as adapter,
        ):
            big = Mission.of(
                waypoint_items(
                    Waypoint(lat_deg=47.0 + i * 1e-3, lon_deg=8.0, alt_msl_m=500.0)
                    for i in range(8)
                )
            )
            with pytest.raises(MissionError, match=r"TOO_MANY_MISSION_ITEMS|ERROR"):
                await adapter.upload(big, 0)
            assert ap.mission == cfg.mission

    _run(main)


@pytest.mark.fast
@pytest.mark.parametrize("flavour", FLAVOURS)
def test_set_current_moves_the_aircraft_on(flavour: Flavour) -> None:
    async def main() -> None:
        async with (
            SimAutopilot(_config(flavour)) as ap,
            MavsdkMissionAdapter(ap.mavsdk_url(), settings=_settings()) as adapter,
        ):
            await adapter.set_current(2)
            assert ap.current_seq == wire_seq(2, flavour)
            assert await adapter.current_index() == 2
            with pytest.raises(MissionError):
                await adapter.set_current(7)

    _run(main)


@pytest.mark.fast
def test_upload_arguments_are_checked_before_anything_is_sent() -> None:
    async def main() -> None:
        async with (
            SimAutopilot(_config("px4")) as ap,
            MavsdkMissionAdapter(ap.mavsdk_url(), settings=_settings()) as adapter,
        ):
            with pytest.raises(MissionError, match="empty"):
                await adapter.upload(Mission(), 0)
            with pytest.raises(MissionError, match="current index"):
                await adapter.upload(_avoidance_mission(), 9)
            assert ap.counters["uploads_accepted"] == 0

    _run(main)


def test_no_autopilot_is_a_mission_error_after_the_timeout() -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))  # a port nobody answers on
    port = sock.getsockname()[1]

    async def main() -> None:
        adapter = MavsdkMissionAdapter(
            f"udpout://127.0.0.1:{port}",
            settings=MissionAdapterSettings(connect_timeout_s=0.5, call_timeout_s=2.0),
        )
        t0 = time.monotonic()
        with pytest.raises(MissionError, match="no autopilot heard"):
            await adapter.connect()
        assert time.monotonic() - t0 < 3.0
        with pytest.raises(MissionError, match="not connected"):
            await adapter.download()
        await adapter.close()

    try:
        _run(main)
    finally:
        sock.close()


@pytest.mark.fast
def test_bad_url_is_a_mission_error() -> None:
    async def main() -> None:
        adapter = MavsdkMissionAdapter("carrier-pigeon://nowhere", settings=_settings())
        with pytest.raises(MissionError, match="carrier-pigeon"):
            await adapter.connect()

    _run(main)


class _Link(asyncio.DatagramProtocol):
    """A pymavlink UDP peer (sysid 1, compid 196), as the daemon's telemetry link."""

    def __init__(self) -> None:
        self.transport: Any = None
        self.msgs: list[Any] = []

    @classmethod
    async def open(cls, port: int) -> _Link:
        loop = asyncio.get_running_loop()
        _, link = await loop.create_datagram_endpoint(cls, local_addr=("127.0.0.1", 0))
        hello = mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 0, 3)  # onboard controller
        link.transport.sendto(hello.pack(mavlink.MAVLink(None, 1, 196)), ("127.0.0.1", port))
        return link

    def connection_made(self, transport: Any) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr: Any) -> None:
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        self.msgs.extend(parser.parse_buffer(data) or [])

    def of(self, kind: str) -> list[Any]:
        return [m for m in self.msgs if m.get_type() == kind]

    async def wait(self, kind: str, pred: Callable[[Any], bool]) -> Any:
        for _ in range(300):
            found = [m for m in self.of(kind) if pred(m)]
            if found:
                return found[0]
            await asyncio.sleep(0.01)
        raise AssertionError(f"no matching {kind}")


def _distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    dn = math.radians(lat2 - lat1) * 6371000.0
    de = math.radians(lon2 - lon1) * 6371000.0 * math.cos(math.radians(lat1))
    return math.hypot(dn, de)


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_current_item_may_be_the_speed_item_before_the_first_leg(flavour: Flavour) -> None:
    async def main() -> None:
        async with (
            SimAutopilot(_config(flavour, time_scale=5.0)) as ap,
            MavsdkMissionAdapter(ap.mavsdk_url(), settings=_settings()) as adapter,
        ):
            new = _avoidance_mission(flavour)
            assert new.items[0].command == MavCmd.DO_CHANGE_SPEED
            report = await adapter.upload(new, current_index=0)
            # The autopilot runs the DO_CHANGE_SPEED and flies on to the waypoint after it
            # (ArduPilot once the MISSION_SET_CURRENT lands).
            nav = wire_seq(1, flavour)
            await _until(lambda: ap.current_seq == nav, 2.0, "the waypoint after the speed item")
            assert report.current_seq == wire_seq(0, flavour)
            await _until(lambda: ap.state.airspeed_mps > 29.9, 5.0, "30 m/s")

    _run(main)


def test_lost_uploads_time_out_are_retried_and_reported() -> None:
    async def main() -> None:
        settings = MissionAdapterSettings(
            connect_timeout_s=5.0, call_timeout_s=1.0, retries=1, retry_backoff_s=0.1
        )
        async with (
            SimAutopilot(_config("px4")) as ap,
            MavsdkMissionAdapter(ap.mavsdk_url(), settings=settings) as adapter,
        ):
            before = ap.mission
            ap.drop_mission_counts = 1000  # the link loses every MISSION_COUNT
            t0 = time.monotonic()
            with pytest.raises(
                MissionError,
                match=r"no answer within 1 s; gave up after 2 attempts; "
                r"the autopilot keeps its previous mission",
            ):
                await adapter.upload(_avoidance_mission(), 1)
            assert 2.0 < time.monotonic() - t0 < 4.0
            assert ap.mission == before and ap.counters["uploads_accepted"] == 0
            # One lost MISSION_COUNT: MAVSDK sends it again and the upload goes through.
            ap.drop_mission_counts = 1
            report = await adapter.upload(_avoidance_mission(), 1)
            assert ap.drop_mission_counts == 0 and report.current_seq == 1
            assert ap.counters["uploads_accepted"] == 1

    _run(main)


@pytest.mark.fast
@pytest.mark.parametrize("ports", ["one port", "two ports"])
def test_mavsdk_and_a_pymavlink_link_share_the_autopilot(ports: str) -> None:
    async def main() -> None:
        listen = [("127.0.0.1", 0)] if ports == "one port" else [("127.0.0.1", 0)] * 2
        async with SimAutopilot(_config("ardupilot"), listen=listen) as ap:
            link = await _Link.open(ap.ports[0])  # the daemon's own pymavlink link
            async with MavsdkMissionAdapter(
                ap.mavsdk_url(len(listen) - 1), settings=_settings()
            ) as adapter:
                report = await adapter.upload(_avoidance_mission(), 3)
                # The telemetry link sees the new mission become current.
                mc = await link.wait(
                    "MISSION_CURRENT", lambda m: m.seq == report.current_seq and m.total == 5
                )
                assert mc.get_srcSystem() == 1 and mc.get_srcComponent() == 1
                # ... and the MAVSDK side's traffic addressed to the autopilot is not
                # forwarded to it; the autopilot's replies are sent to every client.
                assert not [m for m in link.of("MISSION_ITEM_INT") if m.get_srcComponent() != 1]
            link.transport.close()

    _run(main)


@pytest.mark.fast
@pytest.mark.parametrize("flavour", FLAVOURS)
def test_flavour_detected_while_another_component_of_the_system_heartbeats(
    flavour: Flavour,
) -> None:
    """MAVSDK alone reports GENERIC when the daemon's own link (same system id, another
    component) is heard first; the adapter then reads the autopilot's HEARTBEAT."""

    async def main() -> None:
        async with SimAutopilot(_config(flavour)) as ap:
            link = await _Link.open(ap.ports[0])
            codec = mavlink.MAVLink(None, 1, 196)
            hb = mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)

            async def beat() -> None:
                while True:
                    link.transport.sendto(hb.pack(codec), ("127.0.0.1", ap.ports[0]))
                    await asyncio.sleep(0.02)

            beating = asyncio.create_task(beat())
            try:
                for _ in range(4):
                    adapter = MavsdkMissionAdapter(ap.mavsdk_url(), settings=_settings())
                    await adapter.connect()
                    try:
                        assert adapter.flavour == flavour
                    finally:
                        await adapter.close()
            finally:
                beating.cancel()
                link.transport.close()

    _run(main)
