"""Mission items in the wire's units: MISSION_ITEM_INT's fields, latitude and longitude in
degrees x 10^7, to and from the SI :class:`sepassured.model.missions.MissionItem`.

One conversion for every side that meets the wire: the mission adapter (MAVSDK's
MissionRaw items have the MISSION_ITEM_INT field names), the simulated autopilot and the
SITL ground station (pymavlink MISSION_ITEM_INT and MISSION_ITEM messages).
"""

from __future__ import annotations

from typing import Any

from sepassured.model.missions import MissionItem

DEG_E7 = 1e7
"""MISSION_ITEM_INT carries latitude and longitude in degrees x 10^7."""


def item_from_fields(raw: Any, *, int_coordinates: bool = True) -> MissionItem:
    """The item whose MISSION_ITEM_INT fields (``seq``, ``frame``, ``command``,
    ``current``, ``autocontinue``, ``param1``-``param4``, ``x``, ``y``, ``z`` and, if it
    has one, ``mission_type``) ``raw`` carries; ``int_coordinates`` False: ``x`` and ``y``
    are degrees already (MISSION_ITEM). Raises ValueError, TypeError or AttributeError
    when a field is missing or unusable."""
    scale = DEG_E7 if int_coordinates else 1.0
    return MissionItem(
        seq=int(raw.seq),
        frame=int(raw.frame),
        command=int(raw.command),
        current=bool(raw.current),
        autocontinue=bool(raw.autocontinue),
        param1=float(raw.param1),
        param2=float(raw.param2),
        param3=float(raw.param3),
        param4=float(raw.param4),
        lat_deg=float(raw.x) / scale,
        lon_deg=float(raw.y) / scale,
        alt_m=float(raw.z),
        mission_type=int(getattr(raw, "mission_type", 0) or 0),
    )


def int_coordinates(item: MissionItem) -> tuple[int, int]:
    """``item``'s latitude and longitude as MISSION_ITEM_INT's ``x`` and ``y``."""
    return round(item.lat_deg * DEG_E7), round(item.lon_deg * DEG_E7)
