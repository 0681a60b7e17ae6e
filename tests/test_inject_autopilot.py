"""The injector in-process against the simulated autopilot on loopback (what ``sepassured
demo`` does): origin from the live ownship, y along the mission leg read through
MAVSDK, the autopilot's clock, and the reports re-streamed to another peer."""

from __future__ import annotations

import asyncio
import dataclasses
import math
from typing import cast

import pytest

from sepassured.geo import Geodetic, PathFrame
from sepassured.inject import Injector, leg_course
from sepassured.mavlink.codec import MavCodec
from sepassured.mavlink.modes import FlightMode
from sepassured.model.events import GlobalPosition, Heartbeat, TrafficReport
from sepassured.model.missions import Flavour, Mission, Waypoint, waypoint_items, wire_seq
from sepassured.scenario import parse_scenario
from sepassured.sim.autopilot import SimAutopilot, SimAutopilotConfig

HOME = (47.0, 8.0, 400.0)
WP1 = Waypoint(lat_deg=47.02, lon_deg=8.0, alt_msl_m=450.0)
WP2 = Waypoint(lat_deg=47.02, lon_deg=8.03, alt_msl_m=450.0)

SCENARIO = """
name: inject-ap
units: {length: m, speed: m/s, vertical_speed: m/s, time: s}
separation: {horizontal: 1200, vertical: 150}
ownship: {start: [0, 0, 1000], end: [0, 10000, 1000], speed: 25}
planner: {nodes: 20}
intruders:
  - {id: head-on, position: [0, 9000, 1000], velocity: [0, -30, 0]}
  - {id: crossing, position: [4000, 5000, 1100], velocity: [-40, 0, 0]}
"""


class Peer(asyncio.DatagramProtocol):
    """Another MAVLink peer of the autopilot (a ground station, the daemon)."""

    def __init__(self) -> None:
        self.codec = MavCodec(system_id=255, component_id=190)
        self.reports: list[TrafficReport] = []
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)  # a datagram endpoint's

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.reports += [
            e for e in self.codec.feed(data, datagram=True) if isinstance(e, TrafficReport)
        ]


def _where(r: TrafficReport) -> tuple[int, float, float]:
    """A report's address and position, to 1e-7 degrees (the wire's resolution)."""
    assert r.lat_deg is not None and r.lon_deg is not None
    return r.icao_address, round(r.lat_deg, 7), round(r.lon_deg, 7)


def _config(flavour: Flavour) -> SimAutopilotConfig:
    wire = Mission.of(waypoint_items([WP1, WP2])).to_wire(flavour, 1)
    return SimAutopilotConfig(
        flavour=flavour,
        home_lat_deg=HOME[0],
        home_lon_deg=HOME[1],
        home_alt_msl_m=HOME[2],
        airborne=True,
        start_alt_msl_m=450.0,
        mode=FlightMode.AUTO,
        mission=wire,
        current_seq=wire_seq(1, flavour),
        time_scale=4.0,
    )


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_injector_places_traffic_on_the_live_mission_leg(flavour: Flavour) -> None:
    async def main() -> None:
        async with SimAutopilot(_config(flavour)) as ap:
            loop = asyncio.get_running_loop()
            transport, peer = await loop.create_datagram_endpoint(Peer, local_addr=("127.0.0.1", 0))
            gcs = ("127.0.0.1", ap.ports[0])
            hb = peer.codec.encode(
                Heartbeat(vehicle_type=6, autopilot=8, base_mode=0, custom_mode=0, system_status=4)
            )
            transport.sendto(hb, gcs)  # become a peer of the autopilot
            t_start = ap.time_s
            inj = Injector(
                parse_scenario(SCENARIO, "inject-ap.yaml"),
                f"udpout:127.0.0.1:{ap.ports[0]}",
                origin_from_ownship=True,
                mission_url=ap.mavsdk_url(),
                perfect=True,
                duration_s=8.0,
                time_scale=4.0,
                clock=lambda: ap.time_s,
                record=True,
                ownship_timeout_s=10.0,
            )
            await inj.run()
            await asyncio.sleep(0.1)
            transport.close()
            placement = inj.placement
            assert placement is not None
            # y along the leg WP1 -> WP2 (due east), not the track from home toward WP2
            want = PathFrame.from_waypoints(
                Geodetic(WP1.lat_deg, WP1.lon_deg, 0.0), Geodetic(WP2.lat_deg, WP2.lon_deg, 0.0)
            ).course_deg
            assert placement.frame.course_deg == pytest.approx(want, abs=1e-6)
            assert "mission leg to item 1" in placement.how
            # the start node is where the ownship was when injection began
            rec = [s for s in ap.trajectory if s.time_s >= t_start]
            assert rec, "the autopilot records its true track"
            o = placement.frame.origin
            dist = min(
                math.hypot(*placement.frame.to_path(s.lat_deg, s.lon_deg, s.alt_msl_m)[:2])
                for s in rec[:10]
            )
            assert dist < 100.0  # within a few seconds of flight at 25 m/s
            assert placement.z_offset_m == pytest.approx(o.alt_msl_m - 1000.0)
            assert inj.stats.per_intruder == {"head-on": 9, "crossing": 9}
            # the autopilot re-streamed them to the other peer, at the right places
            assert ap.counters["adsb_in"] >= 18
            got = {_where(r) for r in peer.reports}
            sent = {_where(s.report) for s in inj.history}
            assert len(sent & got) >= 16  # loopback loses nothing in practice
            scn = {"head-on": ((0, 9000), (0, -30)), "crossing": ((4000, 5000), (-40, 0))}
            for s in inj.history:
                (x0, y0), (vx, vy) = scn[s.intruder_id]
                x, y, _z = placement.frame.to_path(s.report.lat_deg, s.report.lon_deg, 0.0)
                assert math.hypot(x - (x0 + vx * s.t_s), y - (y0 + vy * s.t_s)) < 1e-3
            if flavour == "px4":  # PX4 re-encodes from its own system id
                assert all(r.system_id == 1 for r in peer.reports)

    asyncio.run(asyncio.wait_for(main(), 60.0))


@pytest.mark.fast
def test_leg_course_picks_the_leg_being_flown() -> None:
    mission = Mission.of(waypoint_items([WP1, WP2]))
    here = GlobalPosition(
        time_boot_ms=0,
        lat_deg=47.0,
        lon_deg=8.0,
        alt_msl_m=450.0,
        relative_alt_m=50.0,
        velocity_ned_mps=(25.0, 0.0, 0.0),
        heading_deg=0.0,
    )
    east = leg_course(mission, 1, here)
    assert east == pytest.approx(90.0, abs=0.02)
    north = leg_course(mission, 0, here)  # the first leg starts at the ownship
    assert north is not None and (north + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1e-6)
    assert leg_course(mission, None, here) is None
    assert leg_course(mission, 5, here) is None
    assert leg_course(Mission(), 0, here) is None
    same = dataclasses.replace(here, lat_deg=WP1.lat_deg, lon_deg=WP1.lon_deg)
    assert leg_course(mission, 0, same) is None  # no leg: the ownship is on the target
