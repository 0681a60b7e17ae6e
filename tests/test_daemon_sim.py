"""The real daemon (real pymavlink link, real MAVSDK mission adapter, real sd_notify
datagrams, the worker-thread planner) against the simulated autopilot on 127.0.0.1
(OS-chosen ports, real time): it downloads the operator's mission, hears ADS-B traffic
sent as real ADSB_VEHICLE bytes, uploads an avoidance the autopilot then flies, and on
shutdown puts the operator's mission back."""

from __future__ import annotations

import asyncio
import contextlib
import socket
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from sepassured.config import parse_config
from sepassured.daemon import Daemon
from sepassured.geo import displace
from sepassured.mavlink.codec import MavCodec
from sepassured.mavlink.modes import FlightMode
from sepassured.model.events import Collision, StatusText
from sepassured.model.missions import Flavour, Mission, Waypoint, waypoint_items, wire_seq
from sepassured.notify import Notifier
from sepassured.reconcile import missions_match
from sepassured.sim.autopilot import SimAutopilot, SimAutopilotConfig
from sepassured.traffic import report_from_state

HOME = (47.0, 8.0, 400.0)
ALT = 500.0
ICAO = 0xC0FFEE


def _north(n_m: float) -> Waypoint:
    lat, lon, alt = displace(HOME[0], HOME[1], ALT, n_m, 0.0, 0.0)
    return Waypoint(lat_deg=lat, lon_deg=lon, alt_msl_m=alt)


OPERATOR = Mission.of(waypoint_items([_north(6000.0), _north(12000.0)]))


async def _until(pred: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        await asyncio.sleep(0.05)


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_daemon_against_the_sim_autopilot_avoids_and_restores(
    tmp_path: Path, flavour: Flavour
) -> None:
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(tmp_path / "notify.sock"))
    notify.setblocking(False)

    sent: list[str] = []

    async def collect() -> None:  # the socket queues only ~10 datagrams: read as they come
        while True:
            with contextlib.suppress(BlockingIOError):
                while True:
                    sent.append(notify.recv(4096).decode())
            await asyncio.sleep(0.02)

    async def main() -> None:
        ap_cfg = SimAutopilotConfig(
            flavour=flavour,
            home_lat_deg=HOME[0],
            home_lon_deg=HOME[1],
            home_alt_msl_m=HOME[2],
            airborne=True,
            start_alt_msl_m=ALT,
            mode=FlightMode.AUTO,
            mission=OPERATOR.to_wire(flavour, 0),
        )
        collector = asyncio.create_task(collect())
        async with SimAutopilot(ap_cfg) as ap:
            port = ap.ports[0]
            cfg = parse_config(
                {
                    "mavlink": {"url": f"udpout:127.0.0.1:{port}"},
                    "mavsdk": {
                        "url": f"udpout://127.0.0.1:{port}",
                        "connect_timeout_s": 5.0,
                        "call_timeout_s": 5.0,
                    },
                    "separation": {"preset": "f3442"},
                    "planner": {"nodes": 30},
                    "service": {"state_dir": str(tmp_path / "state")},
                },
                "sim-test.yaml",
            )
            daemon = Daemon(
                cfg,
                notifier=Notifier(str(tmp_path / "notify.sock"), watchdog_interval_s=1.0),
            )
            task = asyncio.create_task(daemon.run(), name="daemon")
            await asyncio.wait_for(daemon.ready.wait(), 20.0)
            assert daemon.operator_mission is not None
            assert missions_match(daemon.operator_mission, OPERATOR)  # downloaded
            assert daemon.flavour == flavour
            # Traffic 4 km ahead at our altitude, head-on: real ADSB_VEHICLE datagrams
            # from another peer of the autopilot, which forwards them to the daemon.
            loop = asyncio.get_running_loop()
            codec = MavCodec(system_id=42, component_id=156)
            heard: list[object] = []

            class GroundStation(asyncio.DatagramProtocol):
                def datagram_received(self, data: bytes, addr: object) -> None:
                    heard.extend(codec.feed(data, datagram=True))

            tx, _ = await loop.create_datagram_endpoint(
                GroundStation, remote_addr=("127.0.0.1", port)
            )
            t0 = time.monotonic()

            async def traffic() -> None:
                while True:
                    s = ap.state
                    dt = time.monotonic() - t0
                    lat, lon, alt = displace(
                        HOME[0], HOME[1], ALT, s.north_m + 4000.0 - 30.0 * dt, 0.0, 0.0
                    )
                    report = report_from_state(
                        icao_address=ICAO, lat_deg=lat, lon_deg=lon, alt_msl_m=alt,
                        velocity_ned_mps=(-30.0, 0.0, 0.0), callsign="TEST1",
                    )  # fmt: skip
                    tx.sendto(codec.encode(report))
                    await asyncio.sleep(1.0)

            sender = asyncio.create_task(traffic())
            try:
                await _until(lambda: bool(ap.uploads), 20.0, "an avoidance upload")
                await _until(lambda: bool(daemon.uploads), 5.0, "the daemon's upload record")
                # What the daemon told the ground station, forwarded by the autopilot.
                await _until(
                    lambda: any(isinstance(e, StatusText) and e.component_id == 191
                                and e.text.startswith("DAA: avoiding") for e in heard),
                    5.0,
                    "a DAA STATUSTEXT",
                )  # fmt: skip
                coll = [e for e in heard if isinstance(e, Collision)]
                assert coll and coll[0].threat_id == ICAO and coll[0].threat_level == 2
                rec = daemon.uploads[0]
                assert rec.ok and rec.action == "upload"
                # The autopilot stores exactly the avoidance, with its first item current.
                stored = ap.mission
                expected = rec.mission.to_wire(flavour, rec.current_index)
                assert len(stored) == len(expected)
                assert [it.command for it in stored] == [it.command for it in expected]
                first = wire_seq(rec.current_index or 0, flavour)
                await _until(lambda: ap.current_seq >= first, 5.0, "the avoidance being flown")
                assert ap.current_seq < len(stored) - 1  # not yet back on the operator's leg
                assert daemon.status()["avoiding"]
            finally:
                sender.cancel()
            # The traffic is gone (its track times out): once the operator's route has been
            # clear for the hold time, the operator's mission is put back and the autopilot
            # returned to its default speed.
            await _until(lambda: len(daemon.uploads) >= 2, 30.0, "the restore")
            assert [u.action for u in daemon.uploads if u.ok] == ["upload", "restore"]
            back = Mission.from_wire(ap.mission, flavour)
            assert missions_match(back, OPERATOR)
            await _until(lambda: bool(daemon.commands_sent), 10.0, "the speed reset")
            assert [c.action for c in daemon.commands_sent] == ["default speed"]
            assert daemon.commands_sent[0].result.command == 178  # DO_CHANGE_SPEED -2
            await _until(
                lambda: any(isinstance(e, StatusText) and "mission restored" in e.text
                            for e in heard), 5.0, "the restore STATUSTEXT",
            )  # fmt: skip
            tx.close()
            daemon.stop("test over")
            await asyncio.wait_for(task, 30.0)
        await asyncio.sleep(0.1)
        collector.cancel()

    try:
        asyncio.run(asyncio.wait_for(main(), 90.0))
    finally:
        notify.close()
    ready = [m for m in sent if "READY=1" in m]
    assert len(ready) == 1 and "STATUS=" in ready[0]
    assert any(m == "WATCHDOG=1" for m in sent)
    assert any(m.startswith("STOPPING=1") for m in sent)
    assert sent.index(ready[0]) < sent.index("WATCHDOG=1")
