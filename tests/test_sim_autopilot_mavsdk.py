"""The simulated autopilot through the real MAVSDK library on 127.0.0.1: the airframe's
parameters read and set with MAVSDK's Param plugin, and the mission opaque ids each
autopilot sends, decoded by MAVSDK's own MAVLink definitions (MavlinkDirect)."""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import AsyncIterator, Awaitable, Callable
from typing import Any

import pytest
from test_sim_autopilot_flight import _config as flight_config

from sepassured.mission import MavsdkMissionAdapter, MissionAdapterSettings, to_mavsdk_item
from sepassured.model.missions import Flavour, Mission, Waypoint, waypoint_items
from sepassured.sim.autopilot import SimAutopilot, SimAutopilotConfig
from sepassured.sim.missionstore import px4_mission_id

HOME = (47.0, 8.0, 400.0)
FLAVOURS = ["ardupilot", "px4"]


def _mission(alt: float = 500.0) -> Mission:
    return Mission.of(
        waypoint_items(
            [
                Waypoint(lat_deg=47.02, lon_deg=8.0, alt_msl_m=alt),
                Waypoint(lat_deg=47.04, lon_deg=8.0, alt_msl_m=alt),
                Waypoint(lat_deg=47.04, lon_deg=8.02, alt_msl_m=alt),
            ]
        )
    )


def _config(flavour: Flavour, **kw: Any) -> SimAutopilotConfig:
    """The flight tests' autopilot, flying the operator's mission, on a 10x clock."""
    mission = _mission().to_wire(flavour, 0)
    return flight_config(flavour, **{"mission": mission, "time_scale": 10.0, **kw})


def _run(coro: Callable[[], Awaitable[None]]) -> None:
    asyncio.run(asyncio.wait_for(coro(), 60.0))


@contextlib.asynccontextmanager
async def _system(url: str) -> AsyncIterator[Any]:
    """A ground station's MAVSDK instance connected to the autopilot at ``url``."""
    from mavsdk import ComponentType, Configuration, Mavsdk

    loop = asyncio.get_running_loop()
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await loop.run_in_executor(None, sdk.add_any_connection_with_handle, url)
        system = await loop.run_in_executor(None, sdk.first_autopilot, 10.0)
        assert system is not None, "MAVSDK found no autopilot"
        yield system
    finally:
        sdk.destroy()


async def _blocking(fn: Callable[..., Any], *args: Any) -> Any:
    return await asyncio.get_running_loop().run_in_executor(None, fn, *args)


EXPECTED = {
    # name: (MAVSDK getter, value) for the default airframe (AircraftLimits())
    "ardupilot": {
        "AIRSPEED_CRUISE": ("float", 25.0),
        "AIRSPEED_MIN": ("int", 15),
        "AIRSPEED_MAX": ("int", 35),
        "TECS_CLMB_MAX": ("float", 5.0),
        "TECS_SINK_MAX": ("float", 5.0),
        "WP_RADIUS": ("int", 30),
        "MAV_SYSID": ("int", 1),
    },
    "px4": {
        "FW_AIRSPD_TRIM": ("float", 25.0),
        "FW_AIRSPD_MIN": ("float", 15.0),
        "FW_AIRSPD_MAX": ("float", 35.0),
        "FW_T_CLMB_MAX": ("float", 5.0),
        "FW_T_SINK_MAX": ("float", 5.0),
        "FW_T_CLMB_R_SP": ("float", 3.0),
        "NAV_ACC_RAD": ("float", 30.0),
        "MAV_SYS_ID": ("int", 1),
    },
}
CRUISE = {"ardupilot": "AIRSPEED_CRUISE", "px4": "FW_AIRSPD_TRIM"}


@pytest.mark.fast
@pytest.mark.parametrize("flavour", FLAVOURS)
def test_mavsdk_param_plugin_reads_the_airframe_and_a_set_changes_the_flight(
    flavour: Flavour,
) -> None:
    from mavsdk.plugins.param import Param

    async def main() -> None:
        async with SimAutopilot(_config(flavour)) as ap, _system(ap.mavsdk_url()) as system:
            param = Param(system)
            try:
                for name, (kind, value) in EXPECTED[flavour].items():
                    getter = param.get_param_int if kind == "int" else param.get_param_float
                    assert await _blocking(getter, name) == value, name
                everything = await _blocking(param.get_all_params)
                names = {p.name for p in [*everything.int_params, *everything.float_params]}
                assert names == set(ap.params.names)
                # A new default cruise airspeed: the aircraft (flying its default) follows.
                await _blocking(param.set_param_float, CRUISE[flavour], 20.0)
                assert ap.params.get(CRUISE[flavour]) == 20.0
                assert ap.aircraft.limits.cruise_airspeed_mps == 20.0
                for _ in range(300):
                    if abs(ap.state.airspeed_mps - 20.0) < 0.05:
                        break
                    await asyncio.sleep(0.02)
                assert ap.state.airspeed_mps == pytest.approx(20.0, abs=0.05)
            finally:
                param.destroy()

    _run(main)


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_mission_opaque_ids_as_each_autopilot_sends_them(flavour: Flavour) -> None:
    from mavsdk.plugins.mavlink_direct import MavlinkDirect
    from mavsdk.plugins.mission_raw import MissionRaw

    async def main() -> None:
        async with SimAutopilot(_config(flavour)) as ap, _system(ap.mavsdk_url()) as system:
            direct, raw = MavlinkDirect(system), MissionRaw(system)
            seen: dict[str, list[dict[str, Any]]] = {
                "MISSION_ACK": [],
                "MISSION_COUNT": [],
                "MISSION_CURRENT": [],
            }

            def keep(msg: Any, _ud: Any) -> None:
                if msg.system_id == 1:
                    seen[msg.message_name].append(json.loads(msg.fields_json))

            handles = [direct.subscribe_message(name, keep) for name in seen]
            try:
                wire = _mission(alt=650.0).to_wire(flavour, 0)
                await _blocking(raw.upload_mission, [to_mavsdk_item(it) for it in wire])
                downloaded = await _blocking(raw.download_mission)
                assert len(downloaded) == len(wire)
                await asyncio.sleep(1.0)  # MISSION_CURRENT at 2 Hz (simulated)
                acks = [a for a in seen["MISSION_ACK"] if a["type"] == 0]
                assert acks and seen["MISSION_COUNT"] and seen["MISSION_CURRENT"], seen
                if flavour == "px4":
                    # PX4: the CRC32 of the items, in MISSION_ACK, MISSION_COUNT and
                    # MISSION_CURRENT.mission_id alike.
                    expected = px4_mission_id(wire)
                    assert ap.mission_id == expected != 0
                    assert acks[-1]["opaque_id"] == expected
                    assert seen["MISSION_COUNT"][-1]["opaque_id"] == expected
                    assert seen["MISSION_CURRENT"][-1]["mission_id"] == expected
                else:
                    # ArduPilot's MAVLink stops before these extensions: none, ever.
                    assert ap.mission_id == 0
                    assert {a.get("opaque_id", 0) for a in acks} == {0}
                    assert {c.get("opaque_id", 0) for c in seen["MISSION_COUNT"]} == {0}
                    assert {c.get("mission_id", 0) for c in seen["MISSION_CURRENT"]} == {0}
            finally:
                for handle in handles:
                    direct.unsubscribe_message(handle)
                direct.destroy()
                raw.destroy()

    _run(main)


def test_px4_ignores_an_upload_of_the_mission_it_has() -> None:
    settings = MissionAdapterSettings(connect_timeout_s=10.0, call_timeout_s=10.0, retries=1)

    async def main() -> None:
        async with (
            SimAutopilot(_config("px4")) as ap,
            MavsdkMissionAdapter(ap.mavsdk_url(), settings=settings) as adapter,
        ):
            mission_id, uploads = ap.mission_id, len(ap.uploads)
            # The operator's mission again, flagged at its last item: PX4 sees the same
            # CRC, changes nothing (not even the current item), and ACKs it; the adapter
            # then has to move the current item with MISSION_SET_CURRENT.
            report = await adapter.upload(_mission(), current_index=2)
            assert ap.mission_id == mission_id and len(ap.uploads) == uploads
            assert report.verified and ap.current_seq == 2

    _run(main)
