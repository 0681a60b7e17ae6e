"""Mission value objects, shared by the MAVSDK adapter (sepassured.mission), the guardian
and the simulated autopilot. SI inside: latitude/longitude in degrees, altitudes in
metres; the wire's degE7 integers exist only in sepassured.mavlink.items.

Two views of one mission:
* the *wire* view: MISSION_ITEM_INT items exactly as the autopilot stores them, seq
  0..n-1. ArduPilot keeps its home at seq 0 (it always returns its live home there and
  ignores what is uploaded at seq 0); PX4 has no home item.
* the *neutral* view, ``Mission``: the operator's items with ArduPilot's home split off
  into ``Mission.home``, so index 0 is the first real item on both autopilots.
  ``Mission.to_wire`` / ``Mission.from_wire`` convert; ``wire_seq`` / ``neutral_index``
  map an item's position between the views (MISSION_CURRENT carries a wire seq).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Sequence
from typing import Annotated, Literal

from sepassured.model import finite, frozen
from sepassured.schema import NONFINITE, NULL_IS_NAN, FieldError, Meta, check

Flavour = Literal["ardupilot", "px4"]
"""Which autopilot's mission conventions apply."""
FLAVOURS: tuple[Flavour, ...] = ("ardupilot", "px4")


class MavFrame(enum.IntEnum):
    """MAVLink ``MAV_FRAME`` values a mission uses."""

    GLOBAL = 0
    """Altitude above mean sea level (ArduPilot's home item uses it)."""
    MISSION = 2
    """No position: a DO_ command."""
    GLOBAL_RELATIVE_ALT = 3
    """Altitude above home."""
    GLOBAL_INT = 5
    """Altitude above mean sea level; what sepassured uploads."""
    GLOBAL_RELATIVE_ALT_INT = 6
    """Altitude above home."""
    GLOBAL_TERRAIN_ALT = 10
    """Altitude above terrain."""
    GLOBAL_TERRAIN_ALT_INT = 11
    """Altitude above terrain."""


AMSL_FRAMES = frozenset({MavFrame.GLOBAL, MavFrame.GLOBAL_INT})
RELATIVE_FRAMES = frozenset({MavFrame.GLOBAL_RELATIVE_ALT, MavFrame.GLOBAL_RELATIVE_ALT_INT})
TERRAIN_FRAMES = frozenset({MavFrame.GLOBAL_TERRAIN_ALT, MavFrame.GLOBAL_TERRAIN_ALT_INT})


class MavCmd(enum.IntEnum):
    """MAVLink ``MAV_CMD`` values a fixed-wing mission uses."""

    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_LOITER_TURNS = 18
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    NAV_LOITER_TO_ALT = 31
    DO_JUMP = 177
    DO_CHANGE_SPEED = 178


POSITION_COMMANDS = frozenset(
    {
        MavCmd.NAV_WAYPOINT,
        MavCmd.NAV_LOITER_UNLIM,
        MavCmd.NAV_LOITER_TURNS,
        MavCmd.NAV_LOITER_TIME,
        MavCmd.NAV_LAND,
        MavCmd.NAV_TAKEOFF,
        MavCmd.NAV_LOITER_TO_ALT,
    }
)
"""Navigation commands whose x/y/z are a position to fly to."""

SPEED_TYPE_AIRSPEED = 0
"""DO_CHANGE_SPEED param1: the speed is an airspeed."""
SPEED_TYPE_GROUND_SPEED = 1
"""DO_CHANGE_SPEED param1: the speed is a ground speed."""


Param = Annotated[float, NONFINITE]
"""A MISSION_ITEM_INT param: NaN (MAVLink's "unset") and infinities allowed."""


@frozen
class MissionItem:
    """One ``MISSION_ITEM_INT``, in degrees and metres.

    ``alt_m`` is in the *frame's* datum: above mean sea level for ``MavFrame.GLOBAL`` and
    ``GLOBAL_INT``, above home for the ``*_RELATIVE_ALT*`` frames, above terrain for the
    terrain frames (use :meth:`alt_msl_m`). Params may be NaN (MAVLink's "unset").
    """

    seq: Annotated[int, Meta(ge=0, le=0xFFFF)]
    command: Annotated[int, Meta(ge=0, le=0xFFFF)]
    frame: Annotated[int, Meta(ge=0, le=0xFF)] = MavFrame.GLOBAL_INT
    current: bool = False
    autocontinue: bool = True
    param1: Param = 0.0
    param2: Param = 0.0
    param3: Param = 0.0
    param4: Param = 0.0
    lat_deg: Annotated[float, Meta(ge=-90, le=90)] = 0.0
    lon_deg: Annotated[float, Meta(ge=-180, le=180)] = 0.0
    alt_m: float = 0.0
    mission_type: Annotated[int, Meta(ge=0, le=0xFF)] = 0

    def __post_init__(self) -> None:
        for name in ("frame", "command"):  # IntEnum members as plain ints
            value = getattr(self, name)
            if type(value) is not int and isinstance(value, int) and not isinstance(value, bool):
                object.__setattr__(self, name, int(value))
        check(self, f"mission item {self.seq}")

    @property
    def has_position(self) -> bool:
        """Whether x/y/z are a position to fly to (a positional NAV command)."""
        return self.command in POSITION_COMMANDS

    def alt_msl_m(self, home_alt_msl_m: float | None = None) -> float:
        """The altitude above mean sea level (relative frames need the home's altitude)."""
        if self.frame in AMSL_FRAMES:
            return self.alt_m
        if self.frame in RELATIVE_FRAMES:
            if home_alt_msl_m is None:
                raise ValueError(
                    f"mission item {self.seq}: altitude is relative to home; home altitude unknown"
                )
            return home_alt_msl_m + self.alt_m
        raise ValueError(
            f"mission item {self.seq}: frame {self.frame} has no altitude above mean sea level"
        )

    def with_seq(self, seq: int, *, current: bool = False) -> MissionItem:
        """The same item at another seq, with its ``current`` flag set as given."""
        return MissionItem(
            seq=seq,
            command=self.command,
            frame=self.frame,
            current=current,
            autocontinue=self.autocontinue,
            param1=self.param1,
            param2=self.param2,
            param3=self.param3,
            param4=self.param4,
            lat_deg=self.lat_deg,
            lon_deg=self.lon_deg,
            alt_m=self.alt_m,
            mission_type=self.mission_type,
        )

    def as_dict(self) -> dict[str, float | int | bool | None]:
        """A JSON-ready dict (NaN params become None); :meth:`from_dict` reads it back."""
        out: dict[str, float | int | bool | None] = {}
        for name in MissionItem.__dataclass_fields__:
            value = getattr(self, name)
            out[name] = None if isinstance(value, float) and math.isnan(value) else value
        return out

    @classmethod
    def from_dict(cls, data: object, *, source: str = "mission") -> MissionItem:
        """Read :meth:`as_dict` output (null params are NaN); a bad one raises
        :class:`~sepassured.schema.FieldError` (a ``ValueError``) naming ``source`` and
        the key."""
        if not isinstance(data, dict):
            raise FieldError(source, "", f"expected a mapping, got {type(data).__name__}")
        unknown = sorted(str(k) for k in set(data) - set(cls.__dataclass_fields__))
        if unknown:
            raise FieldError(source, "", f"unknown keys {unknown}")
        for name in ("seq", "command"):
            if name not in data:
                raise FieldError(source, name, "missing")
        kwargs = {k: NULL_IS_NAN.read(v) if k.startswith("param") else v for k, v in data.items()}
        try:
            return cls(**kwargs)  # type: ignore[arg-type]  # check() judges them
        except FieldError as exc:
            raise FieldError(source, exc.field, exc.problem) from None


def wire_seq(index: int, flavour: Flavour) -> int:
    """The wire seq of neutral item ``index`` (ArduPilot: +1 for its home at seq 0)."""
    return index + 1 if flavour == "ardupilot" else index


def neutral_index(seq: int, flavour: Flavour) -> int | None:
    """The neutral index of wire ``seq``; None for ArduPilot's home (seq 0)."""
    if flavour == "ardupilot":
        return seq - 1 if seq >= 1 else None
    return seq


@frozen
class Mission:
    """A mission in the neutral view: ``items[i].seq == i``; ArduPilot's home apart.

    ``home`` is ArduPilot's seq-0 item as downloaded (None on PX4, or not known yet).
    """

    items: tuple[MissionItem, ...] = ()
    home: MissionItem | None = None

    def __post_init__(self) -> None:
        items = tuple(self.items)
        object.__setattr__(self, "items", items)
        for i, item in enumerate(items):
            if item.seq != i:
                raise ValueError(f"mission: item {i} has seq {item.seq}; expected {i}")

    @classmethod
    def of(cls, items: Iterable[MissionItem], home: MissionItem | None = None) -> Mission:
        """A mission of ``items`` renumbered 0..n-1 (their ``current`` flags cleared)."""
        return cls(items=tuple(it.with_seq(i) for i, it in enumerate(items)), home=home)

    @classmethod
    def from_wire(cls, items: Sequence[MissionItem], flavour: Flavour) -> Mission:
        """The neutral view of the items an autopilot holds (as downloaded)."""
        ordered = sorted(items, key=lambda it: it.seq)
        for i, item in enumerate(ordered):
            if item.seq != i:
                raise ValueError(f"mission: wire items are not seq 0..{len(ordered) - 1}")
        if flavour == "ardupilot" and ordered:
            return cls.of(ordered[1:], home=ordered[0].with_seq(0))
        return cls.of(ordered)

    def to_wire(self, flavour: Flavour, current_index: int | None = 0) -> tuple[MissionItem, ...]:
        """The MISSION_ITEM_INT list to upload, with exactly one ``current`` item.

        ``current_index`` is the neutral index to fly to first (None: no current flag).
        ArduPilot gets its home at seq 0: ``self.home``, or, when unknown, a placeholder
        at the first item's position (ArduPilot ignores what is uploaded at seq 0 and
        keeps its live home, so the placeholder changes nothing).
        """
        if current_index is not None and not 0 <= current_index < len(self.items):
            raise ValueError(
                f"mission: current index {current_index} outside 0..{len(self.items) - 1}"
            )
        cur = None if current_index is None else wire_seq(current_index, flavour)
        out: list[MissionItem] = []
        if flavour == "ardupilot":
            home = self.home
            if home is None:
                first = next((it for it in self.items if it.has_position), None)
                home = MissionItem(
                    seq=0,
                    command=MavCmd.NAV_WAYPOINT,
                    frame=MavFrame.GLOBAL,
                    lat_deg=first.lat_deg if first else 0.0,
                    lon_deg=first.lon_deg if first else 0.0,
                    alt_m=0.0,
                )
            out.append(home.with_seq(0, current=cur == 0))
        for item in self.items:
            seq = wire_seq(item.seq, flavour)
            out.append(item.with_seq(seq, current=seq == cur))
        return tuple(out)

    @property
    def waypoints(self) -> tuple[MissionItem, ...]:
        """The items that are positions to fly to."""
        return tuple(it for it in self.items if it.has_position)


@frozen
class Waypoint:
    """A point the aircraft should fly to, AMSL, and the speed of the leg *to* it.

    ``speed_mps`` None keeps the speed of the previous leg. ``acceptance_radius_m`` None
    leaves the autopilot's default.
    """

    lat_deg: float
    lon_deg: float
    alt_msl_m: float
    speed_mps: float | None = None
    acceptance_radius_m: float | None = None

    def __post_init__(self) -> None:
        finite("waypoint", self.lat_deg, self.lon_deg, self.alt_msl_m)
        if not -90.0 <= self.lat_deg <= 90.0 or not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(
                f"waypoint: latitude/longitude out of range: {self.lat_deg}, {self.lon_deg}"
            )
        if self.speed_mps is not None:
            finite("waypoint.speed", self.speed_mps)
            if self.speed_mps <= 0:
                raise ValueError(f"waypoint.speed: expected > 0, got {self.speed_mps}")
        if self.acceptance_radius_m is not None:
            finite("waypoint.acceptance_radius", self.acceptance_radius_m)
            if self.acceptance_radius_m <= 0:
                raise ValueError("waypoint.acceptance_radius: expected > 0")


def change_speed_item(speed_type: int, speed_mps: float, seq: int = 0) -> MissionItem:
    """A DO_CHANGE_SPEED item: param1 the speed type (:data:`SPEED_TYPE_AIRSPEED` or
    :data:`SPEED_TYPE_GROUND_SPEED`), param2 the speed (:data:`SPEED_DEFAULT`: the
    autopilot's default), param3 -1 (throttle unchanged)."""
    return MissionItem(
        seq=seq,
        command=MavCmd.DO_CHANGE_SPEED,
        frame=MavFrame.MISSION,
        param1=float(speed_type),
        param2=speed_mps,
        param3=-1.0,
    )


def waypoint_items(
    waypoints: Iterable[Waypoint],
    *,
    speed_type: Literal["ground", "air"] = "ground",
    previous_speed_mps: float | None = None,
) -> tuple[MissionItem, ...]:
    """MISSION_ITEM_INT items (neutral seqs from 0) flying ``waypoints`` in order.

    Each waypoint becomes a NAV_WAYPOINT in MAV_FRAME_GLOBAL_INT (AMSL). A waypoint whose
    ``speed_mps`` differs from the speed in force (``previous_speed_mps`` at the start)
    is preceded by a DO_CHANGE_SPEED (param1 speed type, param2 the speed, param3 -1:
    throttle unchanged), so the autopilot flies the leg to it at that speed.
    """
    items: list[MissionItem] = []
    speed = previous_speed_mps
    kind = SPEED_TYPE_GROUND_SPEED if speed_type == "ground" else SPEED_TYPE_AIRSPEED
    for wp in waypoints:
        if wp.speed_mps is not None and (speed is None or abs(wp.speed_mps - speed) > 1e-3):
            items.append(change_speed_item(kind, wp.speed_mps, len(items)))
            speed = wp.speed_mps
        items.append(
            MissionItem(
                seq=len(items),
                command=MavCmd.NAV_WAYPOINT,
                frame=MavFrame.GLOBAL_INT,
                param2=wp.acceptance_radius_m or 0.0,
                lat_deg=wp.lat_deg,
                lon_deg=wp.lon_deg,
                alt_m=wp.alt_msl_m,
            )
        )
    return tuple(items)
