"""The SITL evaluation's MAVLink pieces over real loopback UDP: the tap relays every
datagram unchanged both ways and records the mission uploads, commands and set-currents
passing through; the ground station uploads, downloads, reads parameters, arms and sets
modes against sepassured's simulated autopilot, which speaks real MAVLink."""

from __future__ import annotations

import asyncio
import socket
import struct
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.mavlink.modes import FlightMode
from sepassured.model.missions import FLAVOURS, Flavour, MavCmd, Mission
from sepassured.sim.autopilot import SimAutopilot, SimAutopilotConfig
from sepassured.sitleval import wire
from sepassured.sitleval.autopilots import ARDUPLANE_HOME
from sepassured.sitleval.gcs import GroundStation
from sepassured.sitleval.operator import operator_mission, same_items, wire_items
from sepassured.sitleval.tap import Tap


def _free_ports(n: int) -> list[int]:
    """``n`` different free UDP ports (held open together, so none comes twice)."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [int(s.getsockname()[1]) for s in socks]
    finally:
        for s in socks:
            s.close()


class _Peer(asyncio.DatagramProtocol):
    """One end (an 'autopilot' or a 'daemon'): records what it receives."""

    def __init__(self) -> None:
        self.got: list[tuple[bytes, tuple[str, int]]] = []
        self.event = asyncio.Event()
        self.peer: tuple[str, int] = ("127.0.0.1", 0)
        """Who spoke last: where a reply goes (as the daemon's udpin answers)."""

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.got.append((data, addr))
        self.peer = addr
        self.event.set()

    async def next(self) -> bytes:
        while not self.got:
            self.event.clear()
            async with asyncio.timeout(5):
                await self.event.wait()
        return self.got.pop(0)[0]


def _ack_with_opaque_id(m: Any, result: int, opaque: int) -> bytes:
    """A MISSION_ACK carrying the opaque_id extension (pymavlink 2.4 does not know it)."""
    msg = mav.MAVLink_mission_ack_message(255, 190, result, 0)
    payload = struct.pack("<BBBBI", 255, 190, result, 0, opaque)
    return bytes(msg._pack(m, msg.crc_extra, payload))


async def _tap_run() -> None:
    loop = asyncio.get_running_loop()
    listen, forward = _free_ports(2)
    tap = Tap("mavsdk", listen, forward, flavour="ardupilot")
    await tap.open()
    ap_t, ap = await loop.create_datagram_endpoint(_Peer, local_addr=("127.0.0.1", 0))
    dm_t, dm = await loop.create_datagram_endpoint(_Peer, local_addr=("127.0.0.1", forward))
    ap_m = wire.parser(1, 1)
    dm_m = wire.parser(255, 190)
    try:
        # the autopilot speaks first (udpclient); the daemon then answers the tap
        hb = mav.MAVLink_heartbeat_message(1, 3, 0, 0, 0, 3).pack(ap_m)
        ap_t.sendto(hb, ("127.0.0.1", listen))
        assert await dm.next() == hb  # unchanged
        mission, _ = operator_mission(ARDUPLANE_HOME)
        items = wire_items(mission, "ardupilot")
        count = mav.MAVLink_mission_count_message(1, 1, len(items), 0).pack(dm_m)
        dm_t.sendto(count, dm.peer)
        assert await ap.next() == count
        for item in items:
            # the first item goes twice, as after a lost request: the last copy counts
            for _ in range(2 if item.seq == 0 else 1):
                raw = wire.item_to_msg(item, 1, 1).pack(dm_m)
                dm_t.sendto(raw, dm.peer)
                assert await ap.next() == raw
        # an item it did not ask for: ArduPilot says INVALID_SEQUENCE and waits on
        ap_t.sendto(_ack_with_opaque_id(ap_m, 13, 0), ("127.0.0.1", listen))
        await dm.next()
        ap_t.sendto(_ack_with_opaque_id(ap_m, 0, 0xDEADBEEF), ("127.0.0.1", listen))
        await dm.next()
        # a transfer started and given up on: recorded when the next one starts
        for _ in range(2):
            dm_t.sendto(count, dm.peer)
            await ap.next()
        setc = mav.MAVLink_mission_set_current_message(1, 1, 3).pack(dm_m)
        cmd = mav.MAVLink_command_long_message(
            1, 1, MavCmd.DO_CHANGE_SPEED, 0, 0, -2, -1, 0, 0, 0, 0
        ).pack(dm_m)
        for raw in (setc, cmd):
            dm_t.sendto(raw, dm.peer)
            await ap.next()
        ack = mav.MAVLink_command_ack_message(MavCmd.DO_CHANGE_SPEED, 0).pack(ap_m)
        ap_t.sendto(ack, ("127.0.0.1", listen))
        await dm.next()
    finally:
        tap.close()
        ap_t.close()
        dm_t.close()
    up, abandoned, last = tap.record.uploads  # the last one ended by close()
    assert up.result == 0 and up.opaque_id == 0xDEADBEEF and up.count == len(items)
    assert up.refusals == (13,)
    assert abandoned.result == -1 and abandoned.items == () and last.result == -1
    assert same_items(up.items, items) == [] and [i.seq for i in up.items] == list(
        range(len(items))
    )
    assert up.items[1].current is True  # the current flag as the daemon sent it
    (sc,) = tap.record.set_current
    assert sc.seq == 3 and sc.t_s >= up.t_s
    (c,) = tap.record.commands
    assert c.command == MavCmd.DO_CHANGE_SPEED and c.params[:3] == (0.0, -2.0, -1.0)
    assert c.result == 0 and c.via == "COMMAND_LONG"
    assert tap.record.frames[f"down:{mav.MAVLINK_MSG_ID_MISSION_ITEM_INT}"] == len(items) + 1
    assert tap.record.frames[f"up:{mav.MAVLINK_MSG_ID_HEARTBEAT}"] == 1


@pytest.mark.fast
def test_the_tap_relays_unchanged_and_records_what_the_daemon_asks() -> None:
    asyncio.run(_tap_run())


@pytest.mark.fast
def test_message_ids_are_read_from_the_frame_headers() -> None:
    v2 = wire.parser(1, 1)
    att = mav.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0, 0, 0).pack(v2)
    hb = mav.MAVLink_heartbeat_message(1, 3, 0, 0, 0, 3).pack(v2, force_mavlink1=True)
    ack = _ack_with_opaque_id(v2, 0, 5)
    assert wire.message_ids(att + hb + ack) == {30, 0, 47}
    signed = bytearray(att)
    signed[2] |= 0x01  # a signed frame: 13 more bytes before the next frame
    assert wire.message_ids(bytes(signed) + b"\0" * 13 + ack) == {30, 47}
    assert wire.message_ids(b"junk" + att) == set()
    assert wire.message_ids(b"") == set()


@pytest.mark.fast
def test_opaque_id_absent_or_zero_is_none() -> None:
    m = wire.parser(1, 1)
    plain = mav.MAVLink_mission_ack_message(255, 190, 0, 0)
    parsed = wire.parse(wire.parser(2, 2), plain.pack(m))
    assert [wire.opaque_id(x) for x in parsed] == [None]
    parsed = wire.parse(wire.parser(2, 2), _ack_with_opaque_id(m, 0, 7))
    assert [wire.opaque_id(x) for x in parsed] == [7]
    assert wire.parse(wire.parser(2, 2), b"\xfd\x00garbage") == []


@pytest.mark.fast
def test_px4_integer_parameters_come_bytewise() -> None:
    m = wire.parser(1, 1)
    as_float = struct.unpack("<f", struct.pack("<i", 3))[0]
    msg = mav.MAVLink_param_value_message(b"NAV_DLL_ACT", as_float, mav.MAV_PARAM_TYPE_INT32, 1, 0)
    (parsed,) = wire.parse(wire.parser(2, 2), msg.pack(m))
    assert wire.param_value(parsed, "px4") == 3.0
    assert wire.param_name(parsed) == "NAV_DLL_ACT"
    msg = mav.MAVLink_param_value_message(b"WP_RADIUS", 50.0, mav.MAV_PARAM_TYPE_INT16, 1, 0)
    (parsed,) = wire.parse(wire.parser(2, 2), msg.pack(m))
    assert wire.param_value(parsed, "ardupilot") == 50.0


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_the_ground_station_flies_the_simulated_autopilot(flavour: Flavour) -> None:
    async def run() -> None:
        (port,) = _free_ports(1)
        cfg = SimAutopilotConfig(
            flavour=flavour,
            home_lat_deg=ARDUPLANE_HOME.lat_deg,
            home_lon_deg=ARDUPLANE_HOME.lon_deg,
            home_alt_msl_m=ARDUPLANE_HOME.alt_msl_m,
        )
        gcs = GroundStation(port)
        await gcs.open()
        async with SimAutopilot(cfg, listen=[], out=[("127.0.0.1", port)]) as ap:
            try:
                await gcs.wait_heartbeat(10)
                mission, _ = operator_mission(ARDUPLANE_HOME)
                assert await gcs.upload_mission(wire_items(mission, flavour)) == 0
                back = await gcs.download_mission()
                assert len(ap.mission) == len(back)
                assert same_items(Mission.from_wire(back, flavour).items, mission.items) == []
                name = "WP_RADIUS" if flavour == "ardupilot" else "NAV_ACC_RAD"
                params = await gcs.read_params([name, "NO_SUCH_PARAM"], flavour)
                assert set(params) == {name} and params[name] > 0
                await gcs.set_mode(flavour, FlightMode.AUTO)
                await gcs.arm(10)
                assert ap.armed and ap.mode == FlightMode.AUTO
                for _ in range(40):
                    if gcs.record.positions and gcs.record.modes:
                        break
                    await asyncio.sleep(0.1)
                assert gcs.record.positions and gcs.record.modes
                assert gcs.record.home[-1][1].alt_msl_m == pytest.approx(ARDUPLANE_HOME.alt_msl_m)
            finally:
                gcs.close()

    asyncio.run(run())
