"""Raw MAVLink for the SITL evaluation's ground station and taps: mission items to and
from MISSION_ITEM_INT, the MAVLink 2 extension fields pymavlink 2.4 does not generate
(MISSION_COUNT / MISSION_ACK ``opaque_id``), and PARAM_VALUE as each autopilot encodes
it. The daemon's own codec (:mod:`sepassured.mavlink.codec`) decodes the typed events;
these are the mission and parameter protocols a ground station speaks besides.
"""

from __future__ import annotations

import math
import struct
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.mavlink.items import int_coordinates, item_from_fields
from sepassured.model.missions import Flavour, MissionItem

_COUNT_EXTENDED = struct.Struct("<HBBBI")
"""MISSION_COUNT payload with its extensions: count, target system and component, then
mission_type and opaque_id (MAVLink 2 puts the base fields by size, extensions after)."""
_ACK_EXTENDED = struct.Struct("<BBBBI")
"""MISSION_ACK payload: target system and component, type, then mission_type, opaque_id."""


_V1, _V2 = 0xFE, 0xFD
"""MAVLink 1 and 2 frame start markers."""
_V2_SIGNED = 0x01
"""MAVLink 2 incompat flag: the frame carries a 13-byte signature."""


def message_ids(data: bytes) -> set[int]:
    """The message ids of the frames in one datagram, read from their headers without
    parsing (so a busy link's uninteresting traffic costs next to nothing); bytes that do
    not start a frame end the scan."""
    ids: set[int] = set()
    i, n = 0, len(data)
    while i + 8 <= n:
        if data[i] == _V2 and i + 10 <= n:
            length, flags = data[i + 1], data[i + 2]
            ids.add(data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16)
            i += 12 + length + (13 if flags & _V2_SIGNED else 0)
        elif data[i] == _V1:
            ids.add(data[i + 5])
            i += 8 + data[i + 1]
        else:
            break
    return ids


def parser(system_id: int, component_id: int) -> mav.MAVLink:
    """A pymavlink MAVLink 2 object that parses without raising and packs as ``system_id``."""
    m = mav.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    m.robust_parsing = True
    return m


def parse(m: mav.MAVLink, data: bytes) -> list[Any]:
    """The messages of one datagram (bad frames come back as MAVLink_bad_data: dropped)."""
    try:
        msgs = m.parse_buffer(data) or []
    except Exception:  # pymavlink's parser state after garbage: start afresh
        m.buf = bytearray()
        m.buf_index = 0
        return []
    return [msg for msg in msgs if msg.get_type() != "BAD_DATA"]


def _payload(msg: Any, size: int) -> bytes:
    buf = bytes(msg.get_msgbuf())
    if len(buf) < 10 or buf[0] != mav.PROTOCOL_MARKER_V2:
        return b""
    return buf[10 : 10 + buf[1]].ljust(size, b"\0")


def opaque_id(msg: Any) -> int | None:
    """MISSION_COUNT's or MISSION_ACK's ``opaque_id`` (0 or absent: None)."""
    kind = msg.get_type()
    layout = _COUNT_EXTENDED if kind == "MISSION_COUNT" else _ACK_EXTENDED
    if kind not in ("MISSION_COUNT", "MISSION_ACK"):
        return None
    payload = _payload(msg, layout.size)
    if not payload:
        return None
    return int(layout.unpack_from(payload)[4]) or None


def item_from_msg(msg: Any) -> MissionItem:
    """A MISSION_ITEM_INT as the neutral-unit :class:`MissionItem` (wire seq kept)."""
    return item_from_fields(msg)


def item_to_msg(item: MissionItem, target_system: int, target_component: int) -> Any:
    """The MISSION_ITEM_INT that uploads ``item`` at its seq."""
    return mav.MAVLink_mission_item_int_message(
        target_system,
        target_component,
        item.seq,
        item.frame,
        item.command,
        int(item.current),
        int(item.autocontinue),
        item.param1,
        item.param2,
        item.param3,
        item.param4,
        *int_coordinates(item),
        item.alt_m,
        item.mission_type,
    )


def param_value(msg: Any, flavour: Flavour) -> float:
    """PARAM_VALUE's value: PX4 sends integer parameters byte-wise in the float's four
    bytes (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE); ArduPilot casts them."""
    value = float(msg.param_value)
    if flavour == "px4" and msg.param_type in (mav.MAV_PARAM_TYPE_INT32, mav.MAV_PARAM_TYPE_UINT32):
        (value,) = struct.unpack("<i", struct.pack("<f", value))
        return float(value)
    return value


def param_name(msg: Any) -> str:
    """PARAM_VALUE's name (pymavlink gives str or bytes, NUL-padded)."""
    name = msg.param_id
    if isinstance(name, bytes):
        name = name.decode("ascii", "replace")
    return str(name).rstrip("\0")


def command_params(msg: Any) -> tuple[float, ...]:
    """COMMAND_LONG's param1..7, or COMMAND_INT's param1..4, x, y, z (x/y as sent)."""
    if msg.get_type() == "COMMAND_INT":
        return (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
    return tuple(float(getattr(msg, f"param{i}")) for i in range(1, 8))


def finite_or_none(value: float) -> float | None:
    """NaN (MAVLink's "unset") as None, for JSON."""
    return None if math.isnan(value) else value
