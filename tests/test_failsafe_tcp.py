"""Issue 10, TCP endpoints end to end (item 15): the real daemon's telemetry link runs
over TCP to the simulated autopilot through a TCP-to-UDP bridge on 127.0.0.1 (as
mavlink-router's TCP server, or SITL's 5760): ``tcp:HOST:PORT`` with the daemon as the
client, the bridge dropping the connection mid-avoidance once (a router restart), and
``tcpin:HOST:PORT`` with the daemon as the server. MAVSDK keeps its UDP link.

What the pilot sees: the head-on is avoided and the mission restored over either, the
ground station hears the daemon, and a dropped connection is taken up again."""

from __future__ import annotations

import asyncio
import socket
from pathlib import Path
from typing import Any, cast

import pytest
from failsafe import Figures, Rig, run
from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.mavlink.link import Link
from sepassured.model.events import LinkState
from sepassured.model.missions import Flavour

DROP_AT_S = 30.0
"""Scenario time the ``tcp:`` bridge drops the daemon's connection (mid-avoidance)."""


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


BRIDGE_SYSTEM_ID = 42
"""The bridge's own MAVLink system (its one HEARTBEAT)."""


class TcpBridge(asyncio.DatagramProtocol):
    """One UDP peer of the autopilot relayed to TCP connections, frame by frame (each
    TCP-received MAVLink frame goes to the autopilot in a datagram of its own)."""

    def __init__(self, ap_port: int) -> None:
        self.ap_port = ap_port
        self.udp: asyncio.DatagramTransport | None = None
        self.writers: list[asyncio.StreamWriter] = []
        self.connections = 0
        self.server: asyncio.Server | None = None
        self.tasks: list[asyncio.Future[None]] = []

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.udp = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: tuple[Any, ...]) -> None:
        for w in self.writers:
            if not w.is_closing():
                w.write(data)

    async def open_udp(self) -> None:
        """The UDP side; one HEARTBEAT of the bridge's own makes it the autopilot's peer
        (as a router's endpoint announces itself), whatever the TCP side says first."""
        loop = asyncio.get_running_loop()
        await loop.create_datagram_endpoint(
            lambda: self, remote_addr=("127.0.0.1", self.ap_port), local_addr=("127.0.0.1", 0)
        )
        link = mav.MAVLink(None, srcSystem=BRIDGE_SYSTEM_ID, srcComponent=0)
        hb = link.heartbeat_encode(
            mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0
        )
        assert self.udp is not None
        self.udp.sendto(hb.pack(link))

    async def serve(self) -> int:
        """Listen on 127.0.0.1 (the daemon is the ``tcp:`` client); the port."""
        await self.open_udp()
        self.server = await asyncio.start_server(self._relay, "127.0.0.1", 0)
        return int(self.server.sockets[0].getsockname()[1])

    async def connect(self, port: int, within_s: float = 30.0) -> None:
        """Connect to the daemon's ``tcpin:`` server (retrying until it listens)."""
        await self.open_udp()
        loop = asyncio.get_running_loop()
        deadline = loop.time() + within_s
        while True:
            try:
                reader, writer = await asyncio.open_connection("127.0.0.1", port)
                break
            except OSError:
                if loop.time() > deadline:
                    raise
                await asyncio.sleep(0.5)
        self.tasks.append(asyncio.ensure_future(self._relay(reader, writer)))

    async def _relay(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.connections += 1
        self.writers.append(writer)
        parser = mav.MAVLink(None)
        parser.robust_parsing = True
        try:
            while data := await reader.read(4096):
                for msg in parser.parse_buffer(data) or ():
                    if self.udp is not None and not isinstance(msg, mav.MAVLink_bad_data):
                        self.udp.sendto(msg.get_msgbuf())
        except (ConnectionError, OSError):
            pass
        finally:
            self.writers.remove(writer)
            writer.close()

    def drop(self) -> None:
        """Close every TCP connection (the daemon must connect again)."""
        for w in list(self.writers):
            w.close()

    def close(self) -> None:
        self.drop()
        if self.server is not None:
            self.server.close()
        if self.udp is not None:
            self.udp.close()


async def over_tcp(rig: Rig, mode: str) -> Figures:
    """The head-on with the telemetry link over TCP (``mode``: ``tcp`` or ``tcpin``)."""
    assert rig.daemon_ports is not None
    bridge = TcpBridge(rig.ap.ports[0])
    try:
        if mode == "tcp":
            port = await bridge.serve()
            daemon = await rig.start_daemon(rig.config(mavlink={"url": f"tcp:127.0.0.1:{port}"}))
        else:
            port = free_tcp_port()
            starting = asyncio.ensure_future(
                rig.start_daemon(rig.config(mavlink={"url": f"tcpin:127.0.0.1:{port}"}))
            )
            await bridge.connect(port)
            daemon = await starting
        await rig.until(
            lambda: daemon.link.state is LinkState.CONNECTED, 30.0, "the link connected"
        )
        assert isinstance(daemon.link, Link)
        source = daemon.link.autopilot_source
        assert source is not None and source.transport == "tcp", source
        rig.start_traffic()
        await rig.until(rig.avoidances, 60.0, "avoidance upload")
        notes: dict[str, object] = {}
        if mode == "tcp":
            await rig.fly_until(DROP_AT_S)
            t_drop = rig.ap.time_s
            bridge.drop()
            await rig.until(lambda: bridge.connections >= 2, 30.0, "a new TCP connection")
            await rig.until(
                lambda: daemon.link.state is LinkState.CONNECTED, 30.0, "the link connected"
            )
            notes["reconnected_s"] = f"{rig.ap.time_s - t_drop:.1f}"
        score = await rig.fly_encounter()
        notes["connections"] = bridge.connections
        return rig.figures(f"telemetry over {mode}:", score, **notes)
    finally:
        bridge.close()


@pytest.mark.parametrize(("mode", "flavour"), [("tcp", "ardupilot"), ("tcpin", "px4")])
def test_the_telemetry_link_over_tcp_avoids_and_restores(
    tmp_path: Path, mode: str, flavour: Flavour
) -> None:
    """Item 15: ``tcp:`` (through a dropped connection) and ``tcpin:``, end to end."""

    async def main() -> None:
        async with Rig(flavour, tmp_path) as rig:
            figures = await over_tcp(rig, mode)
            assert figures.los_s == 0.0 and figures.min_ratio >= 1.1, figures
            assert len(rig.ap.uploads) == 2, rig.log.having("upload")  # avoid, restore
            assert rig.holds(rig.operator)
            texts = rig.gcs.texts()
            assert texts[0].startswith("DAA: conflict") and "DAA: avoiding F10000" in texts
            assert texts[-1] == "DAA: clear of traffic, mission restored", texts
            if mode == "tcp":
                assert int(figures.notes["connections"]) >= 2, figures  # it came back
                assert float(figures.notes["reconnected_s"]) < 20.0, figures

    run(main())
