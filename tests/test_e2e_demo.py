"""End to end, both autopilot flavours: the simulated autopilot, the real daemon (real
pymavlink link, real MAVSDK mission adapter) and injected paper_table3 traffic, all on
127.0.0.1, on an accelerated event loop. Bad input on the wire during the run changes
nothing but the counters."""

from __future__ import annotations

import asyncio
import os

import pytest

from sepassured.daemon import Daemon
from sepassured.mavlink.codec import MavCodec
from sepassured.model.events import AdsbFlag
from sepassured.model.missions import Flavour
from sepassured.scenario import bundled_scenario_path, load_scenario
from sepassured.sim.autopilot import SimAutopilot
from sepassured.sim.clock import run_scaled
from sepassured.traffic import report_from_state
from sepassured.traffic.predict import position_at

TIME_SCALE = float(os.environ.get("SEPASSURED_E2E_TIME_SCALE", "40"))
TABLE3 = load_scenario(bundled_scenario_path("paper_table3"))


async def _bad_input(ap: SimAutopilot, daemon: Daemon, seen: dict[str, int]) -> None:
    """Garbage datagrams, an ADSB_VEHICLE without valid coordinates, and every live track
    re-sent from a second system (a receiver that re-streams): from another peer."""
    loop = asyncio.get_running_loop()
    tx, _ = await loop.create_datagram_endpoint(
        asyncio.DatagramProtocol, remote_addr=("127.0.0.1", ap.ports[0])
    )
    other = MavCodec(system_id=77, component_id=156)
    try:
        while True:
            await asyncio.sleep(20.0)
            tx.sendto(b"\xfd\x09\x00\x00garbage that is not MAVLink" * 3)
            tx.sendto(bytes(range(256)))
            bad = report_from_state(
                icao_address=0xBAD001,
                lat_deg=47.0,
                lon_deg=8.0,
                alt_msl_m=2500.0,
                velocity_ned_mps=(0.0, 0.0, 0.0),
            )
            bad = type(bad)(
                **{
                    **{f: getattr(bad, f) for f in bad.__dataclass_fields__},
                    "flags": int(AdsbFlag.VALID_ALTITUDE),
                }
            )
            tx.sendto(other.encode(bad))
            for track in daemon.traffic.prune(loop.time()):
                # re-streamed as a receiver would: the track where it is now
                lat, lon, alt = position_at(track, loop.time())
                twin = report_from_state(
                    icao_address=track.icao_address,
                    lat_deg=lat,
                    lon_deg=lon,
                    alt_msl_m=alt,
                    velocity_ned_mps=track.velocity_ned_mps,
                    callsign=track.callsign,
                )
                tx.sendto(other.encode(twin))
            seen["max_tracks"] = max(seen.get("max_tracks", 0), len(daemon.traffic))
    finally:
        tx.close()


@pytest.mark.slow
@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_demo_end_to_end(flavour: Flavour) -> None:
    from sepassured.demo import run_demo

    seen: dict[str, int] = {}
    result = run_scaled(
        run_demo(TABLE3, flavour=flavour, seed=5, alongside=lambda ap, d: _bad_input(ap, d, seen)),
        TIME_SCALE,
    )
    assert result.reached_end
    assert result.uploads - result.restores >= 1  # an avoidance was uploaded and flown
    assert result.los_seconds == 0.0, result
    assert result.min_separation_ratio >= 1.0
    assert result.operator_restored
    # bad input: counted, never a track
    assert result.drops.get("no_coords", 0) >= 1
    if flavour == "ardupilot":  # forwards the second system's reports unchanged: merged
        assert result.drops.get("merged_source", 0) >= 1
    assert seen["max_tracks"] == 3
