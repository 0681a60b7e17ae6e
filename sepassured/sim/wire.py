"""The simulated autopilot's protocol messages on the wire: mission items and the
mission, parameter and version answers, to and from pymavlink messages.

The only place in :mod:`sepassured.sim` with the wire's degE7 integers. Outgoing
messages are framed by :meth:`sepassured.mavlink.codec.MavCodec.pack` (one sequence
with the telemetry events), with PX4's ``opaque_id`` appended as the MAVLink 2
extension pymavlink's dialect lacks (MISSION_ACK and MISSION_COUNT: ``mission_type``
then ``opaque_id`` uint32, MAVLink common.xml).
"""

from __future__ import annotations

import struct
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.mavlink.items import int_coordinates, item_from_fields
from sepassured.model.missions import Flavour, MissionItem
from sepassured.sim.missionstore import Ack, Count, Item, Outgoing, Request
from sepassured.sim.params import ParamValue

FLIGHT_SW_VERSION: dict[Flavour, int] = {
    "ardupilot": (4 << 24) | (7 << 16) | (0 << 8) | mav.FIRMWARE_VERSION_TYPE_DEV,
    "px4": (1 << 24) | (17 << 16) | (0 << 8) | mav.FIRMWARE_VERSION_TYPE_DEV,
}
"""AUTOPILOT_VERSION.flight_sw_version: ArduPlane 4.7.0-dev, PX4 main (1.17 dev)."""

_COMMON_CAPABILITIES = (
    mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
CAPABILITIES: dict[Flavour, int] = {
    "ardupilot": _COMMON_CAPABILITIES | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
    "px4": _COMMON_CAPABILITIES | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
}
"""What each says it can do (MISSION_INT: MAVSDK's MissionRaw needs it)."""


def mission_item(msg: Any) -> tuple[MissionItem | None, bool]:
    """A received MISSION_ITEM_INT / MISSION_ITEM as a :class:`MissionItem` (None when its
    values are unusable), and whether it came as MISSION_ITEM_INT."""
    as_int = msg.get_type() == "MISSION_ITEM_INT"
    try:
        item = item_from_fields(msg, int_coordinates=as_int)
    except ValueError:
        return None, as_int
    return item, as_int


def outgoing(out: Outgoing) -> tuple[Any, bytes]:
    """The pymavlink message (and extension bytes) for one mission-store answer."""
    if isinstance(out, Ack):
        ext = struct.pack("<I", out.opaque_id) if out.opaque_id else b""
        msg = mav.MAVLink_mission_ack_message(*out.target, out.result, out.mission_type)
        return msg, ext
    if isinstance(out, Count):
        ext = struct.pack("<I", out.opaque_id) if out.opaque_id else b""
        return mav.MAVLink_mission_count_message(*out.target, out.count, out.mission_type), ext
    if isinstance(out, Request):
        return mav.MAVLink_mission_request_int_message(*out.target, out.seq, out.mission_type), b""
    if isinstance(out, Item):
        it = out.item
        fields = (it.frame, it.command, int(it.current), int(it.autocontinue))
        params = (it.param1, it.param2, it.param3, it.param4)
        head = (*out.target, it.seq, *fields, *params)
        if out.as_int:
            lat, lon = int_coordinates(it)
            msg = mav.MAVLink_mission_item_int_message(*head, lat, lon, it.alt_m, it.mission_type)
            return msg, b""
        msg = mav.MAVLink_mission_item_message(
            *head, it.lat_deg, it.lon_deg, it.alt_m, it.mission_type
        )
        return msg, b""
    raise TypeError(f"sim-autopilot: no wire form for {type(out).__name__}")


def param_value(pv: ParamValue) -> Any:
    return mav.MAVLink_param_value_message(pv.name.encode(), pv.wire, pv.type, pv.count, pv.index)


def autopilot_version(flavour: Flavour, system_id: int) -> Any:
    """AUTOPILOT_VERSION (MAVSDK asks for it on connecting)."""
    return mav.MAVLink_autopilot_version_message(
        CAPABILITIES[flavour],
        FLIGHT_SW_VERSION[flavour],
        0,
        0,
        0,
        [0] * 8,
        [0] * 8,
        [0] * 8,
        0,
        0,
        system_id,
        [0] * 18,
    )
