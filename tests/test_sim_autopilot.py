"""The simulated autopilot on the wire: real pymavlink bytes over UDP loopback."""

from __future__ import annotations

import asyncio
import math
import struct
import time
from collections.abc import Awaitable, Callable
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sepassured.errors import InputError
from sepassured.model.missions import Flavour, Mission, Waypoint, waypoint_items
from sepassured.sim.autopilot import (
    FlightMode,
    SimAutopilot,
    SimAutopilotConfig,
    custom_mode,
    mode_from_custom,
    read_wpl,
)

HOME = (47.0, 8.0, 400.0)


class Client(asyncio.DatagramProtocol):
    """A minimal pymavlink peer on its own UDP socket (like the daemon's link)."""

    def __init__(self, sysid: int = 255, compid: int = 190) -> None:
        self.transport: Any = None
        self.remote: tuple[str, int] | None = None
        self.mav = mavlink.MAVLink(self, srcSystem=sysid, srcComponent=compid)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.msgs: list[tuple[float, Any]] = []

    def connection_made(self, transport: Any) -> None:
        self.transport = transport

    def write(self, data: bytes) -> None:  # pymavlink's file interface
        assert self.remote is not None
        self.transport.sendto(bytes(data), self.remote)

    def datagram_received(self, data: bytes, addr: Any) -> None:
        for m in self.parser.parse_buffer(data) or []:
            self.msgs.append((time.monotonic(), m))

    def of(self, kind: str) -> list[Any]:
        return [m for _, m in self.msgs if m.get_type() == kind]

    async def wait(
        self, kind: str, pred: Callable[[Any], bool] = lambda m: True, timeout_s: float = 3.0
    ) -> Any:
        deadline = time.monotonic() + timeout_s
        seen = 0
        while time.monotonic() < deadline:
            for _, m in self.msgs[seen:]:
                if m.get_type() == kind and pred(m):
                    return m
            seen = len(self.msgs)
            await asyncio.sleep(0.01)
        raise AssertionError(f"no {kind} matching within {timeout_s} s")

    def command(self, cmd: int, *params: float) -> None:
        p = [*params, *([0.0] * (7 - len(params)))]
        self.mav.command_long_send(1, 1, cmd, 0, *p)


async def _client(port: int, *, sysid: int = 255, hello: bool = True) -> Client:
    loop = asyncio.get_running_loop()
    _, client = await loop.create_datagram_endpoint(
        lambda: Client(sysid), local_addr=("127.0.0.1", 0)
    )
    client.remote = ("127.0.0.1", port)
    if hello:
        client.mav.heartbeat_send(6, 8, 0, 0, 0)  # GCS, MAV_AUTOPILOT_INVALID
    return client


def _mission(flavour: Flavour) -> tuple[Any, ...]:
    wps = [
        Waypoint(lat_deg=47.005, lon_deg=8.0, alt_msl_m=450.0),
        Waypoint(lat_deg=47.005, lon_deg=8.006, alt_msl_m=450.0),
    ]
    return Mission.of(waypoint_items(wps)).to_wire(flavour, 0)


def _cfg(flavour: Flavour, **kw: Any) -> SimAutopilotConfig:
    base: dict[str, Any] = {
        "flavour": flavour,
        "home_lat_deg": HOME[0],
        "home_lon_deg": HOME[1],
        "home_alt_msl_m": HOME[2],
        "mission": _mission(flavour),
    }
    base.update(kw)
    return SimAutopilotConfig(**base)


def _run(coro: Callable[[], Awaitable[None]]) -> None:
    asyncio.run(asyncio.wait_for(coro(), 60.0))


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_telemetry_streams_at_realistic_rates_in_the_flavours_format(flavour: Flavour) -> None:
    async def main() -> None:
        cfg = _cfg(flavour, airborne=True, start_alt_msl_m=450.0, mode=FlightMode.AUTO)
        async with SimAutopilot(cfg) as ap:
            c = await _client(ap.ports[0])
            await asyncio.sleep(2.05)
            hb = c.of("HEARTBEAT")
            assert 2 <= len(hb) <= 4
            assert hb[-1].type == 1  # MAV_TYPE_FIXED_WING
            assert hb[-1].autopilot == (3 if flavour == "ardupilot" else 12)
            assert hb[-1].base_mode & 128  # armed
            assert hb[-1].custom_mode == custom_mode(flavour, FlightMode.AUTO)
            assert mode_from_custom(flavour, hb[-1].custom_mode) is FlightMode.AUTO
            assert all(m.get_srcSystem() == 1 and m.get_srcComponent() == 1 for m in hb)
            pos = c.of("GLOBAL_POSITION_INT")
            assert 14 <= len(pos) <= 24  # 10 Hz (a loaded machine may lose a few ticks)
            last = pos[-1]
            s = ap.state
            assert abs(last.alt / 1000.0 - s.alt_msl_m) < 2.0
            assert abs(last.relative_alt / 1000.0 - (s.alt_msl_m - HOME[2])) < 2.0
            assert abs(last.lat / 1e7 - s.lat_deg) < 1e-4
            assert math.hypot(last.vx, last.vy) / 100.0 == pytest.approx(25.0, abs=1.0)
            home = c.of("HOME_POSITION")[-1]
            assert (home.latitude, home.longitude, home.altitude) == (470000000, 80000000, 400000)
            gps = c.of("GPS_RAW_INT")[-1]
            assert gps.fix_type == 3
            mc = c.of("MISSION_CURRENT")
            assert len(mc) >= 3
            # total excludes ArduPilot's home item (MAVLink MISSION_CURRENT.total).
            assert mc[-1].total == len(cfg.mission) - (1 if flavour == "ardupilot" else 0)
            assert mc[-1].seq == (1 if flavour == "ardupilot" else 0)
            assert mc[-1].mission_mode == 1 and mc[-1].mission_state == 3  # active
            # The simulated clock stamps time_boot_ms.
            assert abs(last.time_boot_ms / 1000.0 - ap.time_s) < 0.5
            c.transport.close()

    _run(main)


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_arm_mode_and_mission_start_fly_the_mission_from_the_ground(flavour: Flavour) -> None:
    async def main() -> None:
        cfg = _cfg(flavour, time_scale=30.0)
        async with SimAutopilot(cfg) as ap:
            assert ap.state.on_ground and not ap.armed
            c = await _client(ap.ports[0])
            await c.wait("HEARTBEAT")
            # Mission start while disarmed: the mode changes, nothing flies.
            c.command(400, 1.0)  # arm
            ack = await c.wait("COMMAND_ACK", lambda m: m.command == 400)
            assert ack.result == 0 and ap.armed
            await c.wait("HEARTBEAT", lambda m: m.base_mode & 128)
            # LOITER by DO_SET_MODE in the flavour's encoding.
            if flavour == "ardupilot":
                c.command(176, 1.0, 12.0)
            else:
                c.command(176, 1.0, 4.0, 3.0)
            ack = await c.wait("COMMAND_ACK", lambda m: m.command == 176)
            assert ack.result == 0 and ap.mode is FlightMode.LOITER
            assert ap.state.on_ground  # loiter on the ground does not launch
            c.command(300)  # MAV_CMD_MISSION_START
            ack = await c.wait("COMMAND_ACK", lambda m: m.command == 300)
            assert ack.result == 0 and ap.mode is FlightMode.AUTO
            await c.wait(
                "HEARTBEAT",
                lambda m: m.custom_mode == custom_mode(flavour, FlightMode.AUTO),
            )
            # Airborne and on its way to the first waypoint.
            await asyncio.sleep(0.5)
            s = ap.state
            assert not s.on_ground and s.north_m > 100.0 and s.alt_msl_m > HOME[2] + 5.0
            # No disarming in flight (unless forced).
            c.command(400, 0.0)
            ack = await c.wait("COMMAND_ACK", lambda m: m.command == 400 and m.result != 0)
            assert ack.result == 2 and ap.armed
            # Both waypoints reached, then the flavour's mission end.
            first = 1 if flavour == "ardupilot" else 0
            await c.wait("MISSION_ITEM_REACHED", lambda m: m.seq == first + 1, timeout_s=10.0)
            if flavour == "ardupilot":
                await c.wait("HEARTBEAT", lambda m: m.custom_mode == 11, timeout_s=3.0)  # RTL
                assert ap.mode is FlightMode.RTL
            else:
                await c.wait("MISSION_CURRENT", lambda m: m.mission_state == 5)  # complete
                assert ap.mode is FlightMode.AUTO
            assert [seq for _, seq in ap.reached] == [first, first + 1]
            c.transport.close()

    _run(main)


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_injected_adsb_is_restreamed_to_the_clients(flavour: Flavour) -> None:
    async def main() -> None:
        listen = [("127.0.0.1", 0), ("127.0.0.1", 0)]  # telemetry, ADS-B in
        async with SimAutopilot(_cfg(flavour), listen=listen) as ap:
            daemon = await _client(ap.ports[0])
            injector = await _client(ap.ports[1], sysid=77, hello=False)
            await daemon.wait("HEARTBEAT")
            injector.mav.adsb_vehicle_send(
                0xABCDEF,
                470100000,
                80100000,
                1,
                600000,
                9000,
                5000,
                100,
                b"TEST1234",
                14,
                1,
                0x1FF & ~0x40 | 0x40,
                1200,
            )
            msg = await daemon.wait("ADSB_VEHICLE")
            assert (msg.ICAO_address, msg.lat, msg.lon, msg.altitude) == (
                0xABCDEF,
                470100000,
                80100000,
                600000,
            )
            assert msg.callsign == "TEST1234"
            # ArduPilot forwards it unchanged; PX4 re-encodes it as its own, keeping only
            # the six VALID_* flags its transponder report maps (SIMULATED and the
            # vertical-velocity / baro / UAT bits are lost).
            assert msg.get_srcSystem() == (77 if flavour == "ardupilot" else 1)
            assert msg.flags == (0x1FF if flavour == "ardupilot" else 0x3F)
            assert ap.counters["adsb_in"] == 1 and ap.counters["adsb_out"] == 1
            daemon.transport.close()
            injector.transport.close()

    _run(main)


def test_two_clients_on_one_port_and_forwarding_between_them() -> None:
    async def main() -> None:
        async with SimAutopilot(_cfg("ardupilot")) as ap:
            a = await _client(ap.ports[0], sysid=201)
            b = await _client(ap.ports[0], sysid=202)
            await a.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1)
            await b.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1)
            a.mav.statustext_send(4, b"hello from a")
            got = await b.wait("STATUSTEXT", lambda m: m.get_srcSystem() == 201)
            assert got.text == "hello from a"
            assert not [m for m in a.of("STATUSTEXT") if m.get_srcSystem() == 201]  # not echoed
            a.transport.close()
            b.transport.close()

    _run(main)


@pytest.mark.fast
def test_out_endpoint_streams_to_a_listening_client() -> None:
    async def main() -> None:
        loop = asyncio.get_running_loop()
        _, listener = await loop.create_datagram_endpoint(Client, local_addr=("127.0.0.1", 0))
        port = listener.transport.get_extra_info("sockname")[1]
        async with SimAutopilot(_cfg("px4"), listen=[], out=[("127.0.0.1", port)]):
            hb = await listener.wait("HEARTBEAT")
            assert hb.autopilot == 12
        listener.transport.close()

    _run(main)


def test_garbage_and_malformed_messages_change_only_counters() -> None:
    async def main() -> None:
        async with SimAutopilot(_cfg("ardupilot", airborne=True, mode=FlightMode.AUTO)) as ap:
            c = await _client(ap.ports[0])
            await c.wait("HEARTBEAT")
            before = ap.mission
            c.transport.sendto(b"\x00garbage\xfd\x09\x00\x00", c.remote)
            c.transport.sendto(bytes(range(256)), c.remote)
            good = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(c.mav)
            c.transport.sendto(good[:-3], c.remote)  # truncated
            bad_crc = bytearray(good)
            bad_crc[-1] ^= 0xFF
            c.transport.sendto(bytes(bad_crc), c.remote)
            c.mav.mission_set_current_send(1, 1, 999)  # out of range
            c.command(176, 1.0, 99.0)  # an ArduPlane mode that does not exist
            c.command(31000, float("nan"))  # an unknown command
            await c.wait("COMMAND_ACK", lambda m: m.command == 176 and m.result == 2)
            await c.wait("COMMAND_ACK", lambda m: m.command == 31000 and m.result == 3)
            await c.wait("STATUSTEXT", lambda m: "out of range" in m.text)
            assert ap.counters["rx_bad"] >= 3
            assert ap.mission == before and ap.current_seq == 1 and ap.mode is FlightMode.AUTO
            n = len(c.of("GLOBAL_POSITION_INT"))
            await asyncio.sleep(0.3)
            assert len(c.of("GLOBAL_POSITION_INT")) > n  # still streaming
            c.transport.close()

    _run(main)


@pytest.mark.fast
def test_time_scale_runs_the_simulated_clock_faster() -> None:
    async def main() -> None:
        async with SimAutopilot(_cfg("px4", airborne=True, time_scale=10.0)) as ap:
            c = await _client(ap.ports[0])
            t0 = time.monotonic()
            await asyncio.sleep(1.0)
            wall = time.monotonic() - t0
            assert ap.time_s == pytest.approx(10.0 * wall, rel=0.15)
            pos = c.of("GLOBAL_POSITION_INT")
            # 10 Hz in simulated time: about 100 a wall second.
            assert len(pos) >= 50
            assert len(c.of("HEARTBEAT")) >= 8
            c.transport.close()

    _run(main)


@pytest.mark.fast
def test_config_and_input_errors_are_clear() -> None:
    with pytest.raises(ValueError, match="flavour"):
        SimAutopilotConfig(flavour="inav")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="time_scale"):
        SimAutopilotConfig(time_scale=0.0)
    text = (
        "QGC WPL 110\n"
        "0\t1\t0\t16\t0\t0\t0\t0\t47.0\t8.0\t400.0\t1\n"
        "1\t0\t3\t16\t0\t0\t0\t0\t47.01\t8.0\t100.0\t1\n"
    )
    items = read_wpl(text, source="m.waypoints")
    assert [(i.seq, i.frame, i.alt_m) for i in items] == [(0, 0, 400.0), (1, 3, 100.0)]
    with pytest.raises(InputError, match=r"m\.waypoints: line 2"):
        read_wpl("QGC WPL 110\n0 1 0 16\n", source="m.waypoints")


@pytest.mark.parametrize(
    ("flavour", "names", "name", "value"),
    [
        ("ardupilot", "4.7", "AVD_ENABLE", 0.0),
        ("ardupilot", "4.7", "MAV_SYSID", 1.0),  # 4.7 renamed SYSID_THISMAV
        ("ardupilot", "4.5", "SYSID_THISMAV", 1.0),
        ("ardupilot", "4.5", "AIRSPEED_CRUISE", 25.0),
        ("ardupilot", "4.4", "TRIM_ARSPD_CM", 2500.0),  # before 4.5: cm/s
        ("ardupilot", "4.4", "ARSPD_FBW_MIN", 15.0),
        ("px4", "4.7", "NAV_TRAFF_AVOID", 0.0),
        ("px4", "4.7", "FW_T_SINK_R_SP", 2.0),
    ],
)
def test_parameters_are_served_by_name(flavour: Flavour, names: str, name: str, value: int) -> None:
    async def main() -> None:
        async with SimAutopilot(_cfg(flavour, arduplane_params=names)) as ap:
            c = await _client(ap.ports[0])
            try:
                await c.wait("HEARTBEAT")
                c.mav.param_request_read_send(1, 1, name.encode(), -1)
                got = await c.wait("PARAM_VALUE", lambda m: m.param_id == name)
                if (
                    flavour == "px4" and got.param_type != mavlink.MAV_PARAM_TYPE_REAL32
                ):  # INT32 bits
                    (number,) = struct.unpack("<i", struct.pack("<f", got.param_value))
                else:  # ArduPilot sends every value as a float
                    number = got.param_value
                assert number == value
            finally:
                c.transport.close()

    _run(main)
