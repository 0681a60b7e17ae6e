"""The link over TCP on 127.0.0.1, both ways, against real asyncio TCP peers speaking
pymavlink: a server like SITL's 5760 or mavlink-router's, and clients of our server."""

from __future__ import annotations

import asyncio
import random
import socket
from typing import Any

import pytest
from mavpeer import Packer, next_event, pending, run, types

from sepassured.mavlink.binding import Source
from sepassured.mavlink.link import Link
from sepassured.mavlink.transport import MAX_TCP_CLIENTS
from sepassured.model.events import GlobalPosition, Heartbeat, LinkState, StatusText, TrafficReport


class Client(Packer):
    """A pymavlink endpoint on one TCP connection (an autopilot or a spoofer)."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        super().__init__(1, 1)
        self.reader, self.writer = reader, writer
        self.port: int = writer.get_extra_info("sockname")[1]
        self.received: list[Any] = []
        self._pump = asyncio.create_task(self._read())

    @classmethod
    async def connect(cls, port: int) -> Client:
        return cls(*await asyncio.open_connection("127.0.0.1", port))

    async def _read(self) -> None:
        while data := await self.reader.read(4096):
            self.received += self.parser.parse_buffer(data) or []

    def send(self, *msgs: Any) -> None:
        for msg in msgs:
            self.writer.write(self.frame(msg))

    async def closed(self, timeout_s: float = 2.0) -> bool:
        """True once the other end has closed the connection."""
        await asyncio.wait_for(asyncio.shield(self._pump), timeout_s)
        return True

    async def close(self) -> None:
        self.writer.close()
        self._pump.cancel()
        await asyncio.gather(self._pump, return_exceptions=True)


class Server:
    """A TCP server speaking pymavlink as an autopilot (SITL's 5760)."""

    def __init__(self) -> None:
        self.clients: list[Client] = []
        self.server: asyncio.Server | None = None
        self.port = 0
        self.accepted = asyncio.Event()

    async def start(self, port: int = 0) -> Server:
        self.server = await asyncio.start_server(self._accept, "127.0.0.1", port)
        self.port = self.server.sockets[0].getsockname()[1]
        return self

    def _accept(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.clients.append(Client(reader, writer))
        self.accepted.set()

    async def next_client(self, timeout_s: float = 3.0) -> Client:
        async with asyncio.timeout(timeout_s):
            await self.accepted.wait()
        self.accepted.clear()
        return self.clients[-1]

    async def close(self) -> None:
        for c in self.clients:
            await c.close()
        if self.server is not None:
            self.server.close()
            await self.server.wait_closed()


async def wait_for(cond: Any, timeout_s: float = 2.0) -> None:
    async with asyncio.timeout(timeout_s):
        while not cond():
            await asyncio.sleep(0.01)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@pytest.mark.fast
def test_tcp_client_both_directions_and_reconnect_after_the_peer_drops() -> None:
    async def main() -> Link:
        ap = await Server().start()
        link = Link(
            f"tcp:127.0.0.1:{ap.port}",
            heartbeat_period_s=0.05,
            home_request_period_s=None,
            backoff_initial_s=0.05,
            backoff_max_s=0.1,
            rng=random.Random(3),
        )
        task = asyncio.create_task(link.run())
        try:
            first = await ap.next_client()
            frame = first.frame(first.heartbeat()) + first.frame(first.adsb(0x4242))
            first.writer.write(frame[:5])  # a byte stream: pieces join up
            await asyncio.sleep(0.05)
            first.writer.write(frame[5:])
            r = await next_event(link, TrafficReport)
            assert isinstance(r, TrafficReport) and r.icao_address == 0x4242
            assert link.state is LinkState.CONNECTED
            assert link.autopilot_source == Source(
                transport="tcp", address="127.0.0.1", port=ap.port
            )
            assert link.local_address == ("127.0.0.1", first.writer.get_extra_info("peername")[1])
            await wait_for(lambda: "HEARTBEAT" in types(first.received))
            assert link.send_nowait(StatusText(severity=6, text="over tcp"))
            await wait_for(lambda: "STATUSTEXT" in types(first.received))
            # The server drops us: the link backs off, reconnects, and the autopilot (the
            # same server address) is the same source.
            await first.close()
            await link.wait_state(LinkState.BACKOFF, timeout_s=2.0)
            second = await ap.next_client()
            second.send(second.heartbeat(), second.position())
            pos = await next_event(link, GlobalPosition)
            assert isinstance(pos, GlobalPosition) and link.state is LinkState.CONNECTED
            assert link.conflict is None and link.autopilot_source is not None
            assert link.autopilot_source.port == ap.port
            await wait_for(lambda: "HEARTBEAT" in types(second.received))
        finally:
            link.close()
            await asyncio.wait_for(task, 3.0)
            await ap.close()
        return link

    link = asyncio.run(main())
    assert link.counters["reopened"] == 1 and "closed by the peer" in link.last_error


@pytest.mark.fast
def test_tcp_client_retries_until_the_server_is_there() -> None:
    port = free_port()

    async def main() -> None:
        states: list[LinkState] = []
        link = Link(
            f"tcp:127.0.0.1:{port}",
            heartbeat_period_s=0.05,
            backoff_initial_s=0.02,
            backoff_max_s=0.05,
            rng=random.Random(4),
        )
        link.on_state = states.append
        task = asyncio.create_task(link.run())
        await asyncio.sleep(0.3)
        assert states.count(LinkState.BACKOFF) >= 2 and "Connect call failed" in link.last_error
        ap = await Server().start(port)
        try:
            client = await ap.next_client()
            await wait_for(lambda: "HEARTBEAT" in types(client.received))
            assert link.state is LinkState.WAITING
        finally:
            link.close()
            await asyncio.wait_for(task, 3.0)
            await ap.close()

    asyncio.run(main())


def test_tcp_server_binds_one_connection_and_answers_only_it() -> None:
    async def body(link: Link) -> None:
        assert link.local_address is not None
        port = link.local_address[1]
        ap = await Client.connect(port)
        spoofer = await Client.connect(port)
        try:
            ap.send(ap.heartbeat())
            await link.wait_state(LinkState.CONNECTED, timeout_s=2.0)
            assert link.autopilot_source == Source(
                transport="tcp", address="127.0.0.1", port=ap.port
            )
            # Half a frame on one connection, a whole one on the other, then the rest:
            # each connection is its own stream.
            half = ap.frame(ap.position())
            ap.writer.write(half[:10])
            await asyncio.sleep(0.05)
            spoofer.send(spoofer.heartbeat(armed=False), spoofer.position(481000000))
            await asyncio.sleep(0.05)
            ap.writer.write(half[10:])
            events = await pending(link, quiet_s=0.2)
            assert [type(e) for e in events] == [Heartbeat, GlobalPosition]
            pos = events[1]
            assert isinstance(pos, GlobalPosition) and abs(pos.lat_deg - 47.1) < 1e-9
            c = link.conflict
            assert c is not None and c.source.port == spoofer.port and c.frames == 2
            assert link.send_nowait(StatusText(severity=2, text="DAA: conflict"))
            await wait_for(lambda: "STATUSTEXT" in types(ap.received))
            await asyncio.sleep(0.2)
            assert spoofer.received == []  # not even our heartbeats
            # The autopilot reconnects from a new port once both have been silent.
            await ap.close()
            await spoofer.close()
            await link.wait_state(LinkState.STALE, timeout_s=2.0)
            back = await Client.connect(port)
            try:
                back.send(back.heartbeat())
                await link.wait_state(LinkState.CONNECTED, timeout_s=2.0)
                assert link.autopilot_source is not None
                assert link.autopilot_source.port == back.port and link.conflict is None
                await wait_for(lambda: "HEARTBEAT" in types(back.received))
            finally:
                await back.close()
        finally:
            await ap.close()
            await spoofer.close()

    link = run(
        body,
        url="tcpin:127.0.0.1:0",
        heartbeat_period_s=0.05,
        heartbeat_timeout_s=0.3,
        home_request_period_s=None,
    )
    assert link.counters["conflicting_autopilot"] == 2


@pytest.mark.fast
def test_tcp_server_refuses_connections_over_its_limit() -> None:
    async def body(link: Link) -> None:
        assert link.local_address is not None
        port = link.local_address[1]
        clients = [await Client.connect(port) for _ in range(MAX_TCP_CLIENTS)]
        try:
            extra = await Client.connect(port)
            assert await extra.closed()
            await extra.close()
            clients[0].send(clients[0].heartbeat())
            await link.wait_state(LinkState.CONNECTED, timeout_s=2.0)
            # A slot frees when a connection closes.
            await clients[-1].close()
            await asyncio.sleep(0.1)
            clients[-1] = await Client.connect(port)
            clients[-1].send(clients[-1].adsb(0x99))
            r = await next_event(link, TrafficReport)
            assert isinstance(r, TrafficReport) and r.icao_address == 0x99
        finally:
            for c in clients:
                await c.close()

    link = run(body, url="tcpin:127.0.0.1:0", heartbeat_period_s=None)
    assert link.counters["tcp_refused"] == 1
