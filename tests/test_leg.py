"""``sepassured.leg``: when the aircraft flies a leg of its mission (armed, in its mission
mode, past the take-off, level, moving, for a while): the pure watch, then the real
``inject --wait-leg`` against the simulated autopilot over loopback UDP."""

from __future__ import annotations

import asyncio
import socket
import subprocess
import sys
import time

import pytest

from sepassured.errors import LinkError
from sepassured.leg import LegWatch, wait_for_leg
from sepassured.mavlink.link import Link
from sepassured.mavlink.modes import FlightMode, custom_mode
from sepassured.model.events import GlobalPosition, Heartbeat, MissionCurrent
from sepassured.model.missions import Mission, Waypoint, waypoint_items, wire_seq
from sepassured.sim.autopilot import SimAutopilot, SimAutopilotConfig

ARMED_AUTO = Heartbeat(system_id=1, component_id=1, vehicle_type=1, autopilot=3,
                       base_mode=128 | 1, custom_mode=custom_mode("ardupilot", FlightMode.AUTO),
                       system_status=4)  # fmt: skip


def _pos(vd: float, speed: float = 20.0) -> GlobalPosition:
    return GlobalPosition(system_id=1, time_boot_ms=0, lat_deg=47.0, lon_deg=8.0,
                          alt_msl_m=500.0, relative_alt_m=100.0,
                          velocity_ned_mps=(speed, 0.0, vd), heading_deg=0.0)  # fmt: skip


def _fly(watch: LegWatch, seconds: float, *, vd: float = 0.0, t0: float = 0.0) -> float:
    t = t0
    while t < t0 + seconds:
        watch.feed(_pos(vd), t)
        t += 0.5
    return t


@pytest.mark.fast
def test_level_past_the_take_off_for_the_hold_time_is_on_the_leg() -> None:
    w = LegWatch(hold_s=10.0)
    w.feed(ARMED_AUTO, 0.0)
    w.feed(MissionCurrent(system_id=1, seq=2), 0.0)  # ArduPilot seq 2: neutral item 1
    t = _fly(w, 9.0)
    assert not w.on_leg(t - 0.5)
    t = _fly(w, 2.0, t0=t)
    assert w.on_leg(t - 0.5)


@pytest.mark.fast
@pytest.mark.parametrize(
    "heartbeat,seq,vd,speed",
    [
        (ARMED_AUTO, 1, 0.0, 20.0),  # still on the take-off item (seq 1 = neutral 0)
        (ARMED_AUTO, 2, -4.0, 20.0),  # climbing out
        (ARMED_AUTO, 2, 0.0, 0.0),  # on the runway
        (Heartbeat(system_id=1, component_id=1, vehicle_type=1, autopilot=3,
                                  base_mode=128 | 1, custom_mode=5, system_status=4), 2, 0.0, 20.0),
        (Heartbeat(system_id=1, component_id=1, vehicle_type=1, autopilot=3, base_mode=1,
                   custom_mode=10, system_status=3), 2, 0.0, 20.0),  # disarmed
    ],
)  # fmt: skip
def test_not_on_a_leg(heartbeat: Heartbeat, seq: int, vd: float, speed: float) -> None:
    w = LegWatch(hold_s=1.0)
    w.feed(heartbeat, 0.0)
    w.feed(MissionCurrent(system_id=1, seq=seq), 0.0)
    for k in range(20):
        w.feed(_pos(vd, speed), k * 0.5)
    assert not w.on_leg(10.0)


@pytest.mark.fast
def test_a_climb_in_between_starts_the_hold_again() -> None:
    w = LegWatch(hold_s=5.0)
    w.feed(ARMED_AUTO, 0.0)
    w.feed(MissionCurrent(system_id=1, seq=3), 0.0)
    t = _fly(w, 4.0)
    t = _fly(w, 1.0, vd=-3.0, t0=t)
    t = _fly(w, 4.0, t0=t)
    assert not w.on_leg(t - 0.5)
    t = _fly(w, 2.0, t0=t)
    assert w.on_leg(t - 0.5)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


WP1 = Waypoint(lat_deg=47.02, lon_deg=8.0, alt_msl_m=450.0)
WP2 = Waypoint(lat_deg=47.02, lon_deg=8.03, alt_msl_m=450.0)


def _config(**kw: object) -> SimAutopilotConfig:
    wire = Mission.of(waypoint_items([WP1, WP2])).to_wire("ardupilot", 1)
    base: dict[str, object] = dict(
        home_lat_deg=47.0, home_lon_deg=8.0, home_alt_msl_m=400.0, mission=wire,
        airborne=True, start_alt_msl_m=450.0, mode=FlightMode.AUTO,
        current_seq=wire_seq(1, "ardupilot"), time_scale=2.0,
    )  # fmt: skip
    base.update(kw)
    return SimAutopilotConfig(**base)  # type: ignore[arg-type]


def test_wait_for_leg_over_real_mavlink() -> None:
    async def main() -> None:
        async with SimAutopilot(_config()) as ap:
            link = Link(f"udpout:127.0.0.1:{ap.ports[0]}", heartbeat_period_s=0.5)
            task = asyncio.create_task(link.run())
            try:
                t0 = time.monotonic()
                await wait_for_leg(link, 20.0, hold_s=1.0)
                assert time.monotonic() - t0 < 10.0
            finally:
                link.close()
                await asyncio.wait_for(task, 5)
        async with SimAutopilot(_config(airborne=False, mode=FlightMode.MANUAL)) as ap:
            link = Link(f"udpout:127.0.0.1:{ap.ports[0]}", heartbeat_period_s=0.5)
            task = asyncio.create_task(link.run())
            try:
                with pytest.raises(LinkError, match="did not fly a mission leg"):
                    await wait_for_leg(link, 3.0, hold_s=1.0)
            finally:
                link.close()
                await asyncio.wait_for(task, 5)

    asyncio.run(main())


def test_inject_wait_leg_holds_the_traffic_until_the_aircraft_flies_its_leg() -> None:
    """The real CLI against a simulated autopilot still on the ground: nothing is sent."""

    async def main() -> str:
        async with SimAutopilot(_config(airborne=False, mode=FlightMode.MANUAL)) as ap:
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "sepassured", "inject", "sitl/scenarios/sitl_head_on.yaml",
                "--to", f"udpout:127.0.0.1:{ap.ports[0]}", "--origin-from-ownship",
                "--wait-leg", "--ownship-timeout", "4",
                stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            )  # fmt: skip
            _, err = await asyncio.wait_for(proc.communicate(), 30)
            assert ap.counters["adsb_in"] == 0
            assert proc.returncode == 1
            return err.decode()

    err = asyncio.run(main())
    assert "did not fly a mission leg" in err and "Traceback" not in err
