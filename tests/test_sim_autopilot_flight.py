"""The simulated autopilot flies like the real ones: PX4's altitude capture against
ArduPlane's slope after an upload, each autopilot's DO_CHANGE_SPEED, wind (and its
WIND / WIND_COV and VFR_HUD), and an autopilot restart. Real bytes on 127.0.0.1."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega
from test_sim_autopilot import _client

from sepassured.mavlink.modes import FlightMode
from sepassured.mission import MavsdkMissionAdapter, MissionAdapterSettings
from sepassured.model.missions import (
    SPEED_TYPE_AIRSPEED,
    SPEED_TYPE_GROUND_SPEED,
    Flavour,
    MavCmd,
    MavFrame,
    Mission,
    MissionItem,
    Waypoint,
    waypoint_items,
)
from sepassured.sim.autopilot import (
    FlightModel,
    SimAutopilot,
    SimAutopilotConfig,
    SimState,
    wind_from,
)
from sepassured.sim.navigation import AltitudeGuidance

HOME = (47.0, 8.0, 400.0)
M_PER_DEG_LAT = 111_195.0
"""Metres per degree of latitude (spherical Earth; close enough at these distances)."""


def _north(metres: float) -> float:
    return HOME[0] + metres / M_PER_DEG_LAT


def _config(flavour: Flavour, **kw: Any) -> SimAutopilotConfig:
    base: dict[str, Any] = {
        "flavour": flavour,
        "home_lat_deg": HOME[0],
        "home_lon_deg": HOME[1],
        "home_alt_msl_m": HOME[2],
        "airborne": True,
        "start_alt_msl_m": 500.0,
        "mode": FlightMode.AUTO,
        "time_scale": 40.0,
        "record_period_s": 0.5,
    }
    base.update(kw)
    return SimAutopilotConfig(**base)


def _run(coro: Callable[[], Awaitable[None]]) -> None:
    asyncio.run(asyncio.wait_for(coro(), 90.0))


async def _fly(ap: SimAutopilot, seconds: float) -> None:
    """Until ``seconds`` more of simulated time have passed."""
    end = ap.time_s + seconds
    while ap.time_s < end:
        await asyncio.sleep(0.02)


def _alt_at(track: list[SimState], north_m: float) -> float:
    for s in track:
        if s.north_m >= north_m:
            return s.alt_msl_m
    raise AssertionError(
        f"the track ({track[0].north_m:.0f}..{track[-1].north_m:.0f} m north, "
        f"{track[0].time_s:.0f}..{track[-1].time_s:.0f} s) never got {north_m:.0f} m north"
    )


def _far_leg(flavour: Flavour) -> tuple[MissionItem, ...]:
    return Mission.of(
        waypoint_items([Waypoint(lat_deg=_north(30_000.0), lon_deg=HOME[1], alt_msl_m=500.0)])
    ).to_wire(
        flavour,
        0,
    )


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_after_an_upload_px4_captures_the_altitude_and_arduplane_slopes(flavour: Flavour) -> None:
    settings = MissionAdapterSettings(connect_timeout_s=10.0, call_timeout_s=10.0, retries=1)

    async def main() -> None:
        async with (
            SimAutopilot(_config(flavour, mission=_far_leg(flavour))) as ap,
            MavsdkMissionAdapter(ap.mavsdk_url(), settings=settings) as adapter,
        ):
            # An avoidance 150 m up: 4 km ahead of where the aircraft is, then on.
            start = ap.state.north_m
            avoid = Mission.of(
                waypoint_items(
                    [
                        Waypoint(lat_deg=_north(start + 4000.0), lon_deg=HOME[1], alt_msl_m=650.0),
                        Waypoint(lat_deg=_north(start + 8000.0), lon_deg=HOME[1], alt_msl_m=650.0),
                    ]
                )
            )
            await adapter.upload(avoid, current_index=0)
            t0 = ap.time_s
            await _fly(ap, 240.0)
            track = [s for s in ap.trajectory if s.time_s >= t0]
            climbs = [s.climb_mps for s in track]
            at_1km = _alt_at(track, start + 1000.0)
            at_2km = _alt_at(track, start + 2000.0)
            if flavour == "px4":
                # Straight to 650 m at FW_T_CLMB_R_SP (3 m/s): 150 m in 50 s, 1.25 km.
                assert ap.params.get("FW_T_CLMB_R_SP") == 3.0
                assert max(climbs) == pytest.approx(3.0, abs=0.01)
                assert at_1km == pytest.approx(500.0 + 3.0 * 1000.0 / 25.0, abs=10.0)
                assert at_2km > 645.0
            else:
                # ArduPlane slopes from where it was to the waypoint: a quarter at 1 km.
                assert at_1km == pytest.approx(537.5, abs=6.0)
                assert at_2km == pytest.approx(575.0, abs=6.0)
                assert max(climbs) < 1.6
            assert _alt_at(track, start + 5000.0) == pytest.approx(650.0, abs=2.0)

    _run(main)


@pytest.mark.fast
def test_the_ideal_flight_model_slopes_on_px4_too() -> None:
    cfg = _config("px4", flight=FlightModel.IDEAL)
    ap = SimAutopilot(cfg)
    assert ap.aircraft.navigation.altitude is AltitudeGuidance.SLOPE
    real = SimAutopilot(_config("px4", flight=FlightModel.REAL))
    assert real.aircraft.navigation.altitude is AltitudeGuidance.CAPTURE_FIRST
    assert real.aircraft.navigation.climb_rate_mps == 3.0


def _speed(kind: int, speed: float) -> MissionItem:
    return MissionItem(
        seq=0,
        command=MavCmd.DO_CHANGE_SPEED,
        frame=MavFrame.MISSION,
        param1=float(kind),
        param2=speed,
        param3=-1.0,
    )


def _wp(north_m: float) -> MissionItem:
    return MissionItem(
        seq=0, command=MavCmd.NAV_WAYPOINT, lat_deg=_north(north_m), lon_deg=HOME[1], alt_m=500.0
    )


async def _airspeed_on(ap: SimAutopilot, seq: int) -> float:
    """The airspeed, settled, on the leg to wire item ``seq``."""
    while ap.current_seq < seq:
        await asyncio.sleep(0.02)
    await _fly(ap, 25.0)
    assert ap.current_seq == seq
    return ap.state.airspeed_mps


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_speed_items_as_each_autopilot_reads_them(flavour: Flavour) -> None:
    # Legs of 1.5 km (60 s at 25 m/s) after each speed item.
    legs = [
        _speed(SPEED_TYPE_AIRSPEED, 30.0),
        _wp(1500.0),
        _speed(SPEED_TYPE_AIRSPEED, 50.0),  # above the airframe's 35 m/s
        _wp(3000.0),
        _speed(SPEED_TYPE_AIRSPEED, -2.0),  # MAVLink: back to the default
        _wp(4500.0),
        _speed(SPEED_TYPE_GROUND_SPEED, 28.0),  # ArduPlane: a minimum ground speed
        _wp(6000.0),
        _speed(SPEED_TYPE_AIRSPEED, -1.0),  # MAVLink: no change
        _wp(7500.0),
    ]
    first = 1 if flavour == "ardupilot" else 0
    home = [
        MissionItem(
            seq=0,
            command=MavCmd.NAV_WAYPOINT,
            frame=MavFrame.GLOBAL,
            lat_deg=HOME[0],
            lon_deg=HOME[1],
        )
    ]
    items = [*home[:first], *legs]
    wire = tuple(it.with_seq(i, current=i == first) for i, it in enumerate(items))

    async def main() -> None:
        async with SimAutopilot(_config(flavour, mission=wire, time_scale=60.0)) as ap:
            got = [await _airspeed_on(ap, first + k) for k in (1, 3, 5, 7, 9)]
            if flavour == "ardupilot":
                # 30; 50 is outside [AIRSPEED_MIN, AIRSPEED_MAX]: ignored (no clamp); -2: back
                # to AIRSPEED_CRUISE; ground speed 28 raises the airspeed to 28 in still
                # air; -1 is ignored.
                assert got == pytest.approx([30.0, 30.0, 25.0, 28.0, 28.0], abs=0.05)
            else:
                # PX4 ignores the type: 30; 50 clamped to FW_AIRSPD_MAX; -2 back to
                # FW_AIRSPD_TRIM; 28 as an airspeed; -1 is "<= 0": back to the trim too.
                assert got == pytest.approx([30.0, 35.0, 25.0, 28.0, 25.0], abs=0.05)

    _run(main)


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_wind_ground_speed_and_the_wind_estimate_on_the_wire(flavour: Flavour) -> None:
    wind = wind_from(8.0, 270.0)  # 8 m/s from the west, across a northbound leg

    async def main() -> None:
        cfg = _config(flavour, mission=_far_leg(flavour), wind_enu_mps=wind, time_scale=10.0)
        async with SimAutopilot(cfg) as ap:
            c = await _client(ap.ports[0])
            c.parser = ardupilotmega.MAVLink(None)  # WIND is an ardupilotmega message
            c.parser.robust_parsing = True
            try:
                await _fly(ap, 60.0)
                s = ap.state
                crab = math.sqrt(25.0**2 - 8.0**2)  # the airspeed flown, the wind across
                assert s.airspeed_mps == pytest.approx(25.0, abs=0.05)
                assert s.ground_speed_mps == pytest.approx(crab, abs=0.2)
                assert abs(s.east_m) < 3.0  # crabbed: the track stays on the leg
                hud = c.of("VFR_HUD")[-1]
                assert hud.airspeed == pytest.approx(25.0, abs=0.1)
                assert hud.groundspeed == pytest.approx(crab, abs=0.3)
                if flavour == "ardupilot":
                    est = c.of("WIND")[-1]
                    assert est.direction % 360.0 == pytest.approx(270.0, abs=1e-3)  # from the west
                    assert est.speed == pytest.approx(8.0, abs=1e-4) and est.speed_z == 0.0
                    assert not c.of("WIND_COV")
                else:
                    cov = c.of("WIND_COV")[-1]
                    assert (cov.wind_x, cov.wind_y) == pytest.approx((0.0, 8.0), abs=1e-4)
                    assert not c.of("WIND")
            finally:
                c.transport.close()

    _run(main)


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_reboot_silences_the_link_and_comes_back_with_the_stored_mission(flavour: Flavour) -> None:
    async def main() -> None:
        cfg = _config(flavour, mission=_far_leg(flavour), time_scale=4.0)
        async with SimAutopilot(cfg) as ap:
            c = await _client(ap.ports[0])
            try:
                await _fly(ap, 8.0)
                stored, boot_before = ap.mission, c.of("GLOBAL_POSITION_INT")[-1].time_boot_ms
                assert boot_before > 5000
                seq = ap.current_seq
                rebooting = asyncio.create_task(ap.reboot(downtime_s=12.0, current_seq=seq))
                await asyncio.sleep(0.3)
                n = len(c.msgs)
                c.mav.heartbeat_send(6, 8, 0, 0, 0)
                c.mav.mission_request_list_send(1, 1)  # nobody answers a rebooting autopilot
                await asyncio.sleep(1.5)  # 6 simulated seconds
                assert len(c.msgs) == n  # silent
                await rebooting
                pos = await c.wait("GLOBAL_POSITION_INT", lambda m: m.time_boot_ms < 2000)
                assert pos.time_boot_ms < 2000  # a fresh boot
                assert ap.counters["reboots"] == 1
                assert ap.mission == stored and ap.armed  # in the air it comes back armed
                assert ap.mode is FlightMode.AUTO and not ap.state.on_ground
                assert ap.current_seq == seq  # resumed where it was (a watchdog reboot)
                text = await c.wait(
                    "STATUSTEXT", lambda m: "ArduPlane" in m.text or "PX4" in m.text
                )
                assert text.get_srcSystem() == 1
                # Back on the ground after a reboot as told: disarmed, another mission.
                other = Mission.of(
                    waypoint_items([Waypoint(lat_deg=47.1, lon_deg=8.1, alt_msl_m=700.0)])
                )
                fl: Flavour = "px4" if flavour == "px4" else "ardupilot"
                await ap.reboot(
                    downtime_s=1.0,
                    armed=False,
                    mode=FlightMode.MANUAL,
                    mission=other.to_wire(fl, 0),
                )
                assert not ap.armed and ap.mode is FlightMode.MANUAL
                assert Mission.from_wire(ap.mission, fl).items == other.items
            finally:
                c.transport.close()

    _run(main)


@pytest.mark.fast
def test_arduplane_flies_its_loaded_item_while_an_upload_rewrites_the_mission() -> None:
    wps = [
        Waypoint(lat_deg=_north(4000.0 * k), lon_deg=HOME[1], alt_msl_m=500.0) for k in (1, 2, 3, 4)
    ]
    wire = Mission.of(waypoint_items(wps)).to_wire("ardupilot", 0)

    async def main() -> None:
        async with SimAutopilot(_config("ardupilot", mission=wire, time_scale=20.0)) as ap:
            c = await _client(ap.ports[0])
            try:
                await c.wait("HEARTBEAT")
                ap.set_current(3)  # flying to the third waypoint, 12 km north
                target = ap.aircraft.route[ap.aircraft.route_index]
                # A ground station starts a 2-item upload (home, one waypoint east) and
                # goes quiet after the first item: ArduPilot has truncated its mission
                # to 2 items at once and written what came, but keeps flying its loaded
                # item, in AUTO, without ending the mission.
                c.mav.mission_count_send(1, 1, 2, 0)
                await c.wait("MISSION_REQUEST_INT", lambda m: m.seq == 0)
                c.mav.mission_item_int_send(
                    1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, 470000000, 80000000, 400.0, 0
                )
                await c.wait("MISSION_REQUEST_INT", lambda m: m.seq == 1)
                assert len(ap.mission) == 2 and ap.mode is FlightMode.AUTO
                assert ap.state.mission_state == 3  # still active
                assert ap.aircraft.route[ap.aircraft.route_index] == target
                await _fly(ap, 30.0)
                assert ap.aircraft.route[ap.aircraft.route_index] == target
                # The last item completes it; the loaded item is still flown first.
                east = round((HOME[1] + 0.05) * 1e7)
                c.mav.mission_item_int_send(
                    1, 1, 1, 5, 16, 0, 1, 0, 0, 0, 0, 470500000, east, 520.0, 0
                )
                ack = await c.wait("MISSION_ACK", lambda m: m.get_srcSystem() == 1)
                assert ack.type == 0 and ap.counters["uploads_accepted"] == 1
                assert ap.aircraft.route[ap.aircraft.route_index] == target
            finally:
                c.transport.close()

    _run(main)


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_do_change_speed_command(flavour: Flavour) -> None:
    async def main() -> None:
        async with SimAutopilot(_config(flavour, mission=_far_leg(flavour), time_scale=20.0)) as ap:
            c = await _client(ap.ports[0])
            try:
                await c.wait("HEARTBEAT")
                c.command(178, 0.0, 30.0, -1.0)  # airspeed 30
                ack = await c.wait("COMMAND_ACK", lambda m: m.command == 178)
                assert ack.result == 0
                await _fly(ap, 15.0)
                assert ap.state.airspeed_mps == pytest.approx(30.0, abs=0.05)
                c.command(178, 0.0, -2.0, -1.0)  # back to the default
                await c.wait("COMMAND_ACK", lambda m: m.command == 178 and m is not ack)
                await _fly(ap, 15.0)
                assert ap.state.airspeed_mps == pytest.approx(25.0, abs=0.05)
                ap.set_mode(FlightMode.LOITER)
                n = len(c.of("COMMAND_ACK"))
                c.command(178, 0.0, 30.0, -1.0)
                await c.wait(
                    "COMMAND_ACK", lambda m: m.command == 178 and len(c.of("COMMAND_ACK")) > n
                )
                last = c.of("COMMAND_ACK")[-1]
                # ArduPlane takes it only in AUTO / GUIDED (MAV_RESULT_FAILED); PX4 accepts.
                assert last.result == (4 if flavour == "ardupilot" else 0)
            finally:
                c.transport.close()

    _run(main)
