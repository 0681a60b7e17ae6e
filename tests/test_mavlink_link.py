"""The asyncio link over real loopback UDP sockets and a real pseudo-terminal, with
frames packed and checked by plain pymavlink on the other side."""

from __future__ import annotations

import asyncio
import os
import random
import socket
from typing import Any

import pytest
from mavpeer import KEY, Peer, next_event, run
from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.errors import LinkError
from sepassured.mavlink.link import Link
from sepassured.model.events import (
    GlobalPosition,
    Heartbeat,
    HomePosition,
    LinkState,
    StatusText,
    TrafficReport,
)

pytestmark = pytest.mark.fast


def test_udpin_both_directions_and_autopilot_pick() -> None:
    ap, rx, other = Peer(1, 1), Peer(42, 156), Peer(7, 1)

    async def body(link: Link) -> None:
        assert link.local_address is not None
        to = link.local_address
        # Before any autopilot heartbeat, ownship messages do not count.
        ap.send(to, ap.position())
        # ADS-B from a receiver that is its own system is taken at once.
        rx.send(to, rx.adsb())
        sent_at = asyncio.get_running_loop().time()
        arrived, r = await asyncio.wait_for(link.recv_timed(), 2.0)
        assert isinstance(r, TrafficReport) and r.system_id == 42 and r.icao_address == 0xA1B2C3
        assert 0 <= arrived - sent_at < 1.0
        ap.send(to, ap.heartbeat())
        await link.wait_state(LinkState.CONNECTED, timeout_s=2.0)
        assert link.autopilot_system_id == 1
        hb = await next_event(link, Heartbeat)
        assert isinstance(hb, Heartbeat) and hb.armed
        # Another autopilot-looking system later: its heartbeat and positions are ignored.
        other.send(to, other.heartbeat(), other.position())
        ap.send(to, ap.position())
        pos = await next_event(link, GlobalPosition)
        assert isinstance(pos, GlobalPosition) and pos.system_id == 1
        assert pos.lat_deg == pytest.approx(47.1) and pos.heading_deg == pytest.approx(90.0)
        assert link.autopilot_system_id == 1
        # Our direction: to the autopilot's address, even when a receiver spoke last.
        rx.send(to, rx.adsb(0x777777))
        last = await next_event(link, TrafficReport)
        assert isinstance(last, TrafficReport) and last.icao_address == 0x777777
        assert await link.send(StatusText(severity=6, text="sepassured up"))
        got: list[Any] = []
        while not any(m.get_type() == "STATUSTEXT" for m in got):
            got += await ap.recv()
        (text,) = [m for m in got if m.get_type() == "STATUSTEXT"]
        assert (
            text.text == "sepassured up"
            and text.get_srcSystem() == 1
            and text.get_srcComponent() == 191
        )

    link = run(body, heartbeat_period_s=None)
    c = link.counters
    assert c["no_autopilot_yet"] == 1 and c["other_system"] == 2
    with pytest.raises(TimeoutError):  # the receiver got nothing of ours
        asyncio.run(rx.recv(timeout_s=0.2))
    for p in (ap, rx, other):
        p.close()


def test_udpout_sends_heartbeats_and_hears_replies() -> None:
    ap = Peer(1, 1)

    async def body(link: Link) -> None:
        (hb,) = [m for m in await ap.recv() if m.get_type() == "HEARTBEAT"]
        assert (
            hb.type == mav.MAV_TYPE_ONBOARD_CONTROLLER and hb.autopilot == mav.MAV_AUTOPILOT_INVALID
        )
        assert link.local_address is not None
        ap.send(link.local_address, ap.heartbeat(), ap.adsb(0x123456))
        r = await next_event(link, TrafficReport)
        assert isinstance(r, TrafficReport) and r.icao_address == 0x123456
        assert link.send_nowait(
            TrafficReport(
                icao_address=0xABCDEF,
                lat_deg=1.0,
                lon_deg=2.0,
                altitude_m=3.0,
                callsign="INJ1",
                flags=0x43,
            )
        )
        msgs: list[Any] = []  # pymavlink messages (untyped)
        while not any(m.get_type() == "ADSB_VEHICLE" for m in msgs):
            msgs += await ap.recv()
        (adsb,) = [m for m in msgs if m.get_type() == "ADSB_VEHICLE"]
        assert adsb.ICAO_address == 0xABCDEF and adsb.callsign == "INJ1" and adsb.flags & 64

    run(body, url=f"udpout:127.0.0.1:{ap.addr[1]}", heartbeat_period_s=0.1)
    ap.close()


def test_configured_autopilot_system_id() -> None:
    one, five = Peer(1, 1), Peer(5, 1)

    async def body(link: Link) -> None:
        to = link.local_address
        assert to is not None
        one.send(to, one.heartbeat(), one.position())
        five.send(to, five.heartbeat(), five.position())
        pos = await next_event(link, GlobalPosition)
        assert isinstance(pos, GlobalPosition) and pos.system_id == 5
        assert link.state is LinkState.CONNECTED and link.autopilot_system_id == 5

    link = run(body, autopilot_system_id=5, heartbeat_period_s=None)
    assert link.counters["other_system"] == 2
    one.close()
    five.close()


def test_heartbeat_loss_makes_the_link_stale_and_recovers() -> None:
    ap = Peer()

    async def body(link: Link) -> None:
        assert link.local_address is not None
        ap.send(link.local_address, ap.heartbeat())
        await link.wait_state(LinkState.CONNECTED, timeout_s=2.0)
        await link.wait_state(LinkState.STALE, timeout_s=2.0)
        ap.send(link.local_address, ap.heartbeat())
        await link.wait_state(LinkState.CONNECTED, timeout_s=2.0)

    run(body, heartbeat_timeout_s=0.3, heartbeat_period_s=None)
    ap.close()


def test_signing_link_drops_unsigned_and_wrong_and_signs_its_own() -> None:
    good, plain, wrong = Peer(1, 1, key=KEY), Peer(1, 1), Peer(1, 1, key=bytes(32))

    async def body(link: Link) -> None:
        to = link.local_address
        assert to is not None
        plain.send(to, plain.adsb(1))
        wrong.send(to, wrong.adsb(2))
        good.send(to, good.heartbeat(), good.adsb(3))
        r = await next_event(link, TrafficReport)
        assert isinstance(r, TrafficReport) and r.icao_address == 3
        # Our heartbeat goes to the last sender, signed with the key.
        msgs = [m for m in await good.recv() if m.get_type() == "HEARTBEAT"]
        assert msgs and msgs[0]._signed

    link = run(body, signing_key=KEY, heartbeat_period_s=0.05)
    c = link.counters
    assert c["unsigned"] == 1 and c["bad_signature"] == 1
    for p in (good, plain, wrong):
        p.close()


def test_signing_key_file(tmp_path: object) -> None:
    from pathlib import Path

    path = Path(str(tmp_path)) / "key"
    path.write_text(KEY.hex())
    assert Link("udpin:127.0.0.1:0", signing_key_file=path).codec.signing
    path.write_text("nope")
    with pytest.raises(LinkError, match="key"):
        Link("udpin:127.0.0.1:0", signing_key_file=path)


def test_reopens_with_jittered_backoff_after_an_open_error() -> None:
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("127.0.0.1", 0))
    port = blocker.getsockname()[1]
    states: list[LinkState] = []

    async def main() -> Link:
        link = Link(
            f"udpin:127.0.0.1:{port}",
            backoff_initial_s=0.02,
            backoff_max_s=0.1,
            rng=random.Random(1),
            heartbeat_period_s=None,
        )
        link.on_state = states.append
        task = asyncio.create_task(link.run())
        await asyncio.sleep(0.3)  # several failed attempts: the port is taken
        assert link.state in (LinkState.BACKOFF, LinkState.OPENING)
        assert "Address already in use" in link.last_error or "98" in link.last_error
        blocker.close()
        await link.wait_state(LinkState.WAITING, timeout_s=2.0)
        link.close()
        await asyncio.wait_for(task, 2.0)
        return link

    asyncio.run(main())
    assert states[0] is LinkState.OPENING and states[1] is LinkState.BACKOFF
    assert states.count(LinkState.BACKOFF) >= 3
    assert states[-2:] == [LinkState.WAITING, LinkState.CLOSED]


def test_serial_over_a_pseudo_terminal_and_reopen_when_it_vanishes() -> None:
    master, slave = os.openpty()
    path = os.ttyname(slave)
    ap = Peer()

    async def main() -> Link:
        link = Link(
            f"{path}:921600",
            heartbeat_period_s=0.05,
            backoff_initial_s=0.05,
            backoff_max_s=0.1,
            rng=random.Random(2),
        )
        task = asyncio.create_task(link.run())
        await link.wait_state(LinkState.WAITING, timeout_s=2.0)
        frame = ap.frame(ap.heartbeat()) + ap.frame(ap.adsb(0x654321))
        os.write(master, frame[:7])  # a byte stream: pieces join up
        await asyncio.sleep(0.05)
        os.write(master, frame[7:])
        r = await next_event(link, TrafficReport)
        assert isinstance(r, TrafficReport) and r.icao_address == 0x654321
        assert link.state is LinkState.CONNECTED
        # And out: our heartbeat arrives on the other end of the wire.
        loop = asyncio.get_running_loop()
        data = await loop.run_in_executor(None, os.read, master, 4096)
        parser = mav.MAVLink(None, 255, 0)
        assert any(m.get_type() == "HEARTBEAT" for m in parser.parse_buffer(data) or [])
        os.close(master)  # the cable is pulled: reads fail, the link backs off and retries
        await link.wait_state(LinkState.BACKOFF, timeout_s=2.0)
        link.close()
        await asyncio.wait_for(task, 2.0)
        return link

    link = asyncio.run(main())
    assert link.state is LinkState.CLOSED
    assert link.last_error
    os.close(slave)
    ap.close()


def test_queue_overflow_drops_the_oldest() -> None:
    rx = Peer(42, 156)

    async def body(link: Link) -> None:
        assert link.local_address is not None
        rx.send(link.local_address, *[rx.adsb(i + 1) for i in range(5)])
        await asyncio.sleep(0.3)
        got = [await link.recv(), await link.recv()]
        assert [g.icao_address if isinstance(g, TrafficReport) else g for g in got] == [4, 5]

    link = run(body, queue_size=2, heartbeat_period_s=None)
    assert link.counters["queue_overflow"] == 3
    rx.close()


def test_serial_burst_larger_than_the_tty_buffer_arrives_whole() -> None:
    master, slave = os.openpty()
    path = os.ttyname(slave)

    async def main() -> None:
        link = Link(path, heartbeat_period_s=None)
        task = asyncio.create_task(link.run())
        await link.wait_state(LinkState.WAITING, timeout_s=2.0)
        for i in range(300):  # ~20 kB at once: more than a pty holds
            assert link.send_nowait(StatusText(severity=6, text=f"burst {i:03d} " + "x" * 30))
        parser = mav.MAVLink(None, 255, 0)
        texts: list[str] = []
        loop = asyncio.get_running_loop()
        async with asyncio.timeout(5.0):
            while len(texts) < 300:
                data = await loop.run_in_executor(None, os.read, master, 65536)
                texts += [m.text for m in parser.parse_buffer(data) or []]
        assert texts == [f"burst {i:03d} " + "x" * 30 for i in range(300)]
        link.close()
        await asyncio.wait_for(task, 2.0)

    try:
        asyncio.run(main())
    finally:
        os.close(master)
        os.close(slave)


def test_asks_the_autopilot_for_home_until_it_arrives() -> None:
    ap = Peer(3, 1)

    async def body(link: Link) -> None:
        assert link.local_address is not None
        ap.send(link.local_address, ap.heartbeat())
        await link.wait_state(LinkState.CONNECTED, timeout_s=2.0)
        requests = 0
        async with asyncio.timeout(2.0):
            while requests < 2:
                for m in await ap.recv():
                    if m.get_type() == "COMMAND_LONG":
                        assert m.command == mav.MAV_CMD_REQUEST_MESSAGE and m.param1 == 242
                        assert m.target_system == 3 and m.target_component == 1
                        requests += 1
        home = ap.mav.home_position_encode(
            471000000, 85000000, 500000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0
        )
        ap.send(link.local_address, home)
        await next_event(link, HomePosition)
        await asyncio.sleep(0.3)
        while True:  # drain what was sent before home arrived
            try:
                ap.sock.recvfrom(65535)
            except BlockingIOError:
                break
        await asyncio.sleep(0.3)
        with pytest.raises(TimeoutError):
            await ap.recv(timeout_s=0.2)

    run(body, heartbeat_period_s=None, home_request_period_s=0.1)
    ap.close()
