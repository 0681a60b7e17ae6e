"""Everything one SITL evaluation run recorded, as one frozen value that goes to JSON and
back: the report (:mod:`sepassured.sitleval.report`) is built from it alone, so a kept
recording can be scored again without flying again (``sitl-eval --rescore FILE``).

Times are seconds on the harness's monotonic clock (the event loop's); ``t_inject_s``
is scenario time 0 (the injector's first report), and ``unix_offset_s`` turns a
monotonic time into Unix time (for the daemon's log lines, stamped in UTC).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, TypeVar

from sepassured.errors import InputError
from sepassured.geo import PathFrame
from sepassured.model import frozen
from sepassured.model.events import (
    Collision,
    GlobalPosition,
    Heartbeat,
    HomePosition,
    MissionCurrent,
    StatusText,
    VfrHud,
    WindEstimate,
)
from sepassured.model.missions import Flavour, MissionItem
from sepassured.sitleval.tap import TapCommand, TapSetCurrent, TapUpload

FORMAT = "sepassured-sitl-recording"
VERSION = 1

_E = TypeVar("_E")


@frozen
class PlacementRecord:
    """Where the scenario was placed: its path frame and the altitude shift of its ``z``."""

    lat_deg: float
    lon_deg: float
    alt_msl_m: float
    course_deg: float
    z_offset_m: float

    @property
    def frame(self) -> PathFrame:
        return PathFrame.from_origin(self.lat_deg, self.lon_deg, self.alt_msl_m, self.course_deg)


@frozen
class Recording:
    """One run (see the module docstring)."""

    flavour: Flavour
    sitl: str
    scenario_path: str
    seed: int | None = None
    wind: str | None = None
    """``SPEED@FROM_DEG`` as asked (ArduPlane SIM_WIND_SPD / SIM_WIND_DIR), or None."""
    autopilot_version: str = ""
    unix_offset_s: float = 0.0
    wall_s: float = 0.0
    t_inject_s: float | None = None
    placement: PlacementRecord | None = None
    home: HomePosition | None = None
    params: dict[str, float] = dataclasses.field(default_factory=dict)
    """The autopilot's parameters, read by the ground station before take-off."""
    floor_agl_m: float = 30.0
    """The daemon config's ``guardian.floor_agl``."""
    margins_m: tuple[float, float] = (0.0, 0.0)
    """The planner's smallest buffer around an intruder (horizontal, vertical):
    ``sigma_k`` times the configured 1-sigma position errors."""
    operator: tuple[MissionItem, ...] = ()
    """The operator's mission as the ground station uploaded it (wire view)."""
    leg_index: int = 0
    """Neutral index of the operator's item that ends the leg the encounter is flown on."""
    final_mission: tuple[MissionItem, ...] | None = None
    """What the autopilot held at the end (wire view), downloaded by the ground station."""
    positions: tuple[tuple[float, GlobalPosition], ...] = ()
    vfr_hud: tuple[tuple[float, VfrHud], ...] = ()
    wind_estimates: tuple[tuple[float, WindEstimate], ...] = ()
    mission_current: tuple[tuple[float, MissionCurrent], ...] = ()
    modes: tuple[tuple[float, Heartbeat], ...] = ()
    statustext: tuple[tuple[float, StatusText], ...] = ()
    collisions: tuple[tuple[float, Collision], ...] = ()
    adsb_senders: dict[str, int] = dataclasses.field(default_factory=dict)
    """ADSB_VEHICLE reports at the ground station, by ``system/component``."""
    uploads: tuple[TapUpload, ...] = ()
    commands: tuple[TapCommand, ...] = ()
    set_current: tuple[TapSetCurrent, ...] = ()
    daemon_downloads: tuple[float, ...] = ()
    daemon_mission_current: tuple[tuple[float, MissionCurrent], ...] = ()
    """MISSION_CURRENT changes on the daemon's mission link (through the tap)."""
    daemon_params: dict[str, float] = dataclasses.field(default_factory=dict)
    daemon_log: tuple[dict[str, Any], ...] = ()
    """The daemon's JSON log lines, parsed."""
    daemon_exit: int | None = None
    phases: dict[str, float] = dataclasses.field(default_factory=dict)
    """Milestones (``sitl``, ``armed``, ``on_leg``, ``daemon_ready``, ``inject``,
    ``stop``, ...) at their monotonic times."""
    notes: tuple[str, ...] = ()
    """What did not go to plan, in words."""
    probe_steps: tuple[dict[str, Any], ...] = ()
    """``sitl-eval --probe``: each step, its window and what was sent and seen."""


# --------------------------------------------------------------------------- JSON

_TIMED: dict[str, type[Any]] = {
    "positions": GlobalPosition,
    "vfr_hud": VfrHud,
    "wind_estimates": WindEstimate,
    "mission_current": MissionCurrent,
    "modes": Heartbeat,
    "statustext": StatusText,
    "collisions": Collision,
    "daemon_mission_current": MissionCurrent,
}
_ITEMS = ("operator", "final_mission")
_RECORDS: dict[str, type[Any]] = {
    "uploads": TapUpload,
    "commands": TapCommand,
    "set_current": TapSetCurrent,
}


def _plain(value: Any) -> Any:
    if isinstance(value, MissionItem):
        return value.as_dict()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def to_json(recording: Recording) -> dict[str, Any]:
    out: dict[str, Any] = {"format": FORMAT, "version": VERSION}
    out.update(_plain(recording))
    return out


def _value(cls: type[_E], data: Any) -> _E:
    """A frozen dataclass from its plain dict (lists back to tuples, items rebuilt)."""
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        if f.name not in data:
            continue
        v = data[f.name]
        if f.name == "items":
            v = tuple(MissionItem.from_dict(i, source="recording") for i in v)
        elif f.name == "params":
            v = tuple(math.nan if p is None else float(p) for p in v)
        elif isinstance(v, list):
            v = tuple(v)
        elif v is None and f.name.startswith("param"):
            v = math.nan
        kwargs[f.name] = v
    return cls(**kwargs)


def from_json(data: Any, source: str = "recording") -> Recording:
    """The recording :func:`to_json` wrote; ``InputError`` naming ``source`` if not."""
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise InputError(source, "format", f"expected {FORMAT!r}: not a sitl-eval recording")
    if data.get("version") != VERSION:
        raise InputError(source, "version", f"expected {VERSION}, got {data.get('version')!r}")
    kwargs: dict[str, Any] = {}
    names = {f.name for f in dataclasses.fields(Recording)}
    try:
        for key, value in data.items():
            if key in ("format", "version"):
                continue
            if key not in names:
                raise InputError(source, key, "unknown key")
            if key in _TIMED:
                value = tuple((float(t), _value(_TIMED[key], e)) for t, e in value)
            elif key in _RECORDS:
                value = tuple(_value(_RECORDS[key], e) for e in value)
            elif key in _ITEMS:
                value = (
                    None
                    if value is None
                    else tuple(MissionItem.from_dict(i, source=f"{source}: {key}") for i in value)
                )
            elif key == "placement" and value is not None:
                value = _value(PlacementRecord, value)
            elif key == "home" and value is not None:
                value = _value(HomePosition, value)
            elif key in ("daemon_log", "daemon_downloads", "notes", "margins_m", "probe_steps"):
                value = tuple(value)
            kwargs[key] = value
        return Recording(**kwargs)
    except InputError:
        raise
    except (TypeError, ValueError, KeyError, AttributeError) as exc:
        raise InputError(source, "", f"not a readable recording: {exc}") from exc


def save(recording: Recording, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(to_json(recording)) + "\n", encoding="utf-8")


def load(path: Path) -> Recording:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError) as exc:
        raise InputError(str(path), "", f"cannot read: {exc}") from exc
    return from_json(data, str(path))
