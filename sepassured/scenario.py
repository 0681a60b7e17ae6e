"""Scenario files (YAML, the contract of DESIGN.md) into validated model objects.

Keys: ``name``, ``units`` (``length`` ft|m, ``speed`` kt|m/s, ``vertical_speed``
ft/min|m/s, ``time`` s), ``separation`` (``horizontal``, ``vertical``), ``ownship``
(``start``, ``end``, ``speed``), ``planner`` (``nodes``, optional ``replan_period``,
``max_climb_deg``, ``max_descent_deg``, ``max_lateral_deg``; sepassured also reads the
optional ``floor``, ``ceiling`` and ``corridor`` (lengths) and ``extended`` (bool)),
optional ``adsb`` (``rate``, ``nacp``, ``nacv``), optional ``origin`` (``lat_deg``,
``lon_deg``, ``alt_msl_m``, ``course_deg``), and ``intruders``: a list of
``{id, position: [x, y, z], velocity: [vx, vy, vz]}`` at t = 0, ``vx, vy`` in the speed
unit and ``vz`` in the vertical-speed unit, each with optional ``manoeuvres``: a list of
``{start, duration, turn_rate, vertical_speed}`` (seconds; degrees per second, clockwise
seen from above; the vertical speed flown during it, in the vertical-speed unit, default
0: level), after which it flies straight on, and level after a climb or descent
(:class:`~sepassured.model.plan.Manoeuvre`; ``sim``, ``sitl-eval`` and ``inject`` fly
them). Unknown and repeated keys are errors, and
every error names the file, the key and the problem. The ranges are the model's own
(:mod:`sepassured.schema`): a scenario may say what code may build, no more.

The scenario frame has its origin at the start node, ``y`` along the nominal path and
``x`` to its right; a file whose start and end are elsewhere is rotated into that frame
for planning and the results rotated back (:class:`Scenario` ``to_request`` /
``to_scenario_frame``).
"""

from __future__ import annotations

import math
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

from sepassured.documents import (
    SectionReader,
    load_yaml,
    mapping,
    quantity_scaled,
    read_text,
    reject_unknown,
)
from sepassured.errors import ScenarioError
from sepassured.model import Vec3, frozen
from sepassured.model.plan import (
    IntruderState,
    Manoeuvre,
    Node,
    PlannerSettings,
    PlanRequest,
    Separation,
)
from sepassured.schema import LENGTH, SPEED, FieldError, Meta, check
from sepassured.units import LENGTH_UNITS_M, SPEED_UNITS_MPS, VERTICAL_SPEED_UNITS_MPS

DEFAULT_REPLAN_PERIOD_S = 1.0
"""Replan at the ADS-B report rate unless the scenario says otherwise (the paper: 10 s)."""


@frozen
class Units:
    """The units a scenario file writes its numbers in."""

    length: Literal["m", "ft", "nmi"] = "m"
    speed: Literal["m/s", "kt"] = "m/s"
    vertical_speed: Literal["m/s", "ft/min"] = "m/s"
    time: Literal["s"] = "s"

    def __post_init__(self) -> None:
        check(self, "units")

    @property
    def length_m(self) -> float:
        return LENGTH_UNITS_M[self.length]

    @property
    def names(self) -> dict[str, str]:
        """Dimension -> the unit this file writes it in (for error messages)."""
        return {"length": self.length, "speed": self.speed, "vertical speed": self.vertical_speed}


@frozen
class AdsbQuality:
    """The ADS-B the scenario's intruders broadcast (14 CFR 91.227 categories)."""

    rate_hz: Annotated[float, Meta(gt=0, le=100)] = 1.0
    nacp: Annotated[int, Meta(ge=0, le=11)] = 8
    nacv: Annotated[int, Meta(ge=0, le=4)] = 1

    def __post_init__(self) -> None:
        check(self, "adsb")


@frozen
class Origin:
    """Where the scenario frame sits on the Earth: its start node and the nominal course."""

    lat_deg: Annotated[float, Meta(gt=-90, lt=90)]
    lon_deg: Annotated[float, Meta(ge=-180, le=180)]
    alt_msl_m: float
    course_deg: float

    def __post_init__(self) -> None:
        check(self, "origin")
        object.__setattr__(self, "course_deg", self.course_deg % 360.0)


@frozen
class OwnshipLeg:
    """The ownship's nominal leg: straight from ``start_m`` to ``end_m`` at ``speed_mps``."""

    start_m: Annotated[Vec3, LENGTH]
    end_m: Annotated[Vec3, LENGTH]
    speed_mps: Annotated[float, Meta(gt=0), SPEED]

    def __post_init__(self) -> None:
        check(self, "ownship")
        s, e = self.start_m, self.end_m
        if math.hypot(e[0] - s[0], e[1] - s[1]) < 1e-6:
            raise FieldError("ownship", "end_m", "must differ horizontally from ownship.start")


@frozen
class _Replan:
    replan_period: Annotated[float, Meta(gt=0, le=3600)] = DEFAULT_REPLAN_PERIOD_S

    def __post_init__(self) -> None:
        check(self, "planner")


@frozen
class Scenario:
    """A validated scenario, SI inside, in the scenario's own (x right, y along) frame."""

    name: str
    source: str
    units: Units
    separation: Separation
    start_m: Vec3
    end_m: Vec3
    speed_mps: float
    settings: PlannerSettings
    replan_period_s: float
    adsb: AdsbQuality | None
    origin: Origin | None
    intruders: tuple[IntruderState, ...]
    manoeuvres: tuple[Manoeuvre, ...] = ()
    """Scripted turns and climbs of the intruders (``intruders[i].manoeuvres``)."""

    # -- the path frame: start at the origin, end on +y -----------------------------
    @property
    def _axes(self) -> tuple[float, float]:
        dx = self.end_m[0] - self.start_m[0]
        dy = self.end_m[1] - self.start_m[1]
        theta = math.atan2(dx, dy)
        return math.sin(theta), math.cos(theta)

    def _to_path(self, x: float, y: float) -> tuple[float, float]:
        s, c = self._axes
        dx, dy = x - self.start_m[0], y - self.start_m[1]
        return c * dx - s * dy, s * dx + c * dy

    def to_request(self, depart_s: float = 0.0) -> PlanRequest:
        """The planning problem in the path frame."""
        s, c = self._axes
        length = math.hypot(self.end_m[0] - self.start_m[0], self.end_m[1] - self.start_m[1])
        intruders = []
        for i in self.intruders:
            px, py = self._to_path(i.position_m[0], i.position_m[1])
            vx, vy = (
                c * i.velocity_mps[0] - s * i.velocity_mps[1],
                s * i.velocity_mps[0] + c * i.velocity_mps[1],
            )
            intruders.append(
                replace(
                    i,
                    position_m=(px, py, i.position_m[2]),
                    velocity_mps=(vx, vy, i.velocity_mps[2]),
                )
            )
        return PlanRequest(
            start_m=(0.0, 0.0, self.start_m[2]),
            end_m=(0.0, length, self.end_m[2]),
            speed_mps=self.speed_mps,
            separation=self.separation,
            intruders=tuple(intruders),
            depart_s=depart_s,
            settings=self.settings,
        )

    def to_scenario_frame(self, nodes: tuple[Node, ...]) -> tuple[Node, ...]:
        """Path-frame nodes back into the scenario's frame."""
        s, c = self._axes
        return tuple(
            Node(
                t_s=n.t_s,
                x_m=self.start_m[0] + c * n.x_m + s * n.y_m,
                y_m=self.start_m[1] - s * n.x_m + c * n.y_m,
                z_m=n.z_m,
            )
            for n in nodes
        )


_TOP_KEYS = ("name", "units", "separation", "ownship", "planner", "adsb", "origin", "intruders")
_REQUIRED = ("name", "units", "separation", "ownship", "planner", "intruders")
_PLANNER_KEYS = {
    "nodes": "nodes",
    "max_climb_deg": "max_climb_deg",
    "max_descent_deg": "max_descent_deg",
    "max_lateral_deg": "max_lateral_deg",
    "floor": "floor_m",
    "ceiling": "ceiling_m",
    "corridor": "corridor_half_width_m",
    "extended": "extended",
}
"""Scenario key -> PlannerSettings field (DESIGN.md's keys and sepassured's optional ones)."""


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; :class:`ScenarioError` names file, key and problem."""
    return parse_scenario(read_text(path, ScenarioError), str(path))


def bundled_scenario_path(name: str) -> Path:
    """Path of a scenario shipped with the package (``paper_table1``, ``paper_table3``)."""
    ref = resources.files("sepassured") / "data" / "scenarios" / f"{name}.yaml"
    return Path(str(ref))


def parse_scenario(text: str, source: str) -> Scenario:
    """Validate scenario YAML ``text`` (``source`` names it in errors)."""
    top = mapping(load_yaml(text, source, ScenarioError), source, "", ScenarioError)
    reject_unknown(top, _TOP_KEYS, source, "", ScenarioError)
    for key in _REQUIRED:
        if key not in top:
            raise ScenarioError(source, key, "missing")
    name = top["name"]
    if not isinstance(name, str) or not name:
        raise ScenarioError(source, "name", f"expected a non-empty string, got {name!r}")
    plain = SectionReader(source, ScenarioError, quantity_scaled({}), units="si")
    units: Units = plain.read(Units, top["units"], "units", required=("length", "speed"))
    factors = {
        "length": LENGTH_UNITS_M[units.length],
        "speed": SPEED_UNITS_MPS[units.speed],
        "vertical speed": VERTICAL_SPEED_UNITS_MPS[units.vertical_speed],
    }
    reader = SectionReader(source, ScenarioError, quantity_scaled(factors), units=units.names)

    def read(cls: type, raw: object, prefix: str, keys: dict[str, str], **kw: Any) -> Any:
        return reader.read(cls, raw, prefix, keys=keys, **kw)

    separation = read(
        Separation,
        top["separation"],
        "separation",
        {"horizontal": "horizontal_m", "vertical": "vertical_m"},
        required=("horizontal", "vertical"),
    )
    own: OwnshipLeg = read(
        OwnshipLeg,
        top["ownship"],
        "ownship",
        {"start": "start_m", "end": "end_m", "speed": "speed_mps"},
        required=("start", "end", "speed"),
    )
    pl = mapping(top["planner"], source, "planner", ScenarioError)
    reject_unknown(pl, [*_PLANNER_KEYS, "replan_period"], source, "planner", ScenarioError)
    settings = read(
        PlannerSettings,
        {k: v for k, v in pl.items() if k != "replan_period"},
        "planner",
        _PLANNER_KEYS,
        required=("nodes",),
    )
    replan: _Replan = read(
        _Replan,
        {k: v for k, v in pl.items() if k == "replan_period"},
        "planner",
        {"replan_period": "replan_period"},
    )
    adsb = None
    if "adsb" in top:
        adsb = read(
            AdsbQuality, top["adsb"], "adsb", {"rate": "rate_hz", "nacp": "nacp", "nacv": "nacv"}
        )
    origin = None
    if "origin" in top:
        keys = {k: k for k in ("lat_deg", "lon_deg", "alt_msl_m", "course_deg")}
        origin = read(Origin, top["origin"], "origin", keys, required=list(keys))
    intruders, manoeuvres = _intruders(top["intruders"], source, read)
    return Scenario(
        name=name,
        source=source,
        units=units,
        separation=separation,
        start_m=own.start_m,
        end_m=own.end_m,
        speed_mps=own.speed_mps,
        settings=settings,
        replan_period_s=replan.replan_period,
        adsb=adsb,
        origin=origin,
        intruders=intruders,
        manoeuvres=manoeuvres,
    )


_MANOEUVRE_KEYS = {
    "start": "start_s",
    "duration": "duration_s",
    "turn_rate": "turn_rate_dps",
    "vertical_speed": "vertical_speed_mps",
}
"""Keys of one of an intruder's ``manoeuvres`` (seconds, degrees per second clockwise)."""


def _intruders(
    raw: object, source: str, read: Any
) -> tuple[tuple[IntruderState, ...], tuple[Manoeuvre, ...]]:
    if raw is None:
        return (), ()
    if not isinstance(raw, list):
        raise ScenarioError(source, "intruders", f"expected a list, got {type(raw).__name__}")
    keys = {"id": "id", "position": "position_m", "velocity": "velocity_mps"}
    out: list[IntruderState] = []
    manoeuvres: list[Manoeuvre] = []
    seen: set[str] = set()
    for k, item in enumerate(raw):
        key = f"intruders[{k}]"
        ident = item.get("id") if isinstance(item, dict) else None
        if isinstance(ident, int | float) and not isinstance(ident, bool):
            item = {**item, "id": str(ident)}  # ids may be written as numbers
        scripted: object = []
        if isinstance(item, dict):
            item = dict(item)
            scripted = item.pop("manoeuvres", [])
        intruder: IntruderState = read(IntruderState, item, key, keys, required=list(keys))
        if intruder.id in seen:
            raise ScenarioError(source, f"{key}.id", f"duplicate id {intruder.id!r}")
        seen.add(intruder.id)
        out.append(intruder)
        if not isinstance(scripted, list):
            raise ScenarioError(
                source, f"{key}.manoeuvres", f"expected a list, got {type(scripted).__name__}"
            )
        for j, m in enumerate(scripted):
            mkey = f"{key}.manoeuvres[{j}]"
            fields = mapping(m, source, mkey, ScenarioError)
            if "intruder" in fields:
                raise ScenarioError(
                    source, f"{mkey}.intruder", "unknown key (it is the intruder it is under)"
                )
            one = {"intruder": intruder.id, **fields}
            keys_m = {"intruder": "intruder", **_MANOEUVRE_KEYS}
            manoeuvres.append(read(Manoeuvre, one, mkey, keys_m, required=("start", "duration")))
    return tuple(out), tuple(manoeuvres)
