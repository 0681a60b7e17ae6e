"""The traffic picture's values: validated tracks, the ownship state, and their settings."""

from __future__ import annotations

import contextlib
import math
from typing import Annotated, Literal

from sepassured.model import Vec3, finite, frozen, vec3
from sepassured.model.events import HomePosition
from sepassured.schema import HEX24, LENGTH, SPEED, VERTICAL_SPEED, Meta, check

MAX_TRACKS = 10_000
"""A sanity cap on the table: far beyond what ADS-B-in hears at once (a typo, not a wish)."""
MAX_HYPOTHESES = 64
"""A sanity cap on the tracks of one address (each report looks at all of them)."""

CALLSIGN = Meta(pattern=r"^[A-Z0-9]{1,8}$", description="a callsign of 1 to 8 letters or digits")
"""ADS-B callsigns: up to 8 characters, letters and digits (compared upper-case)."""

HYPOTHESIS_SEPARATOR = "/"
"""Between the ICAO address and the hypothesis number in a track id (``"A1B2C3/1"``)."""


def icao_of(track_id: str) -> int | None:
    """The ICAO address a track id (:attr:`Track.id`) names; None if it names none."""
    head = track_id.split(HYPOTHESIS_SEPARATOR, 1)[0]
    try:
        icao = int(head, 16)
    except ValueError:
        return None
    return icao if 0 < icao <= 0xFFFFFF and len(head) == 6 else None


@frozen
class Track:
    """One validated intruder, built only by :class:`sepassured.traffic.TrackTable`.

    Position is geodetic at ``time_s`` (the daemon's clock, the report's receive time
    minus its ``tslc``), altitude above mean sea level (pressure altitudes already
    corrected). When ``velocity_known`` is False the track has *no* usable horizontal
    velocity: ``velocity_ned_mps`` is zero in its horizontal part and consumers must
    use the conservative model (``sepassured.traffic.intruder_state`` does: it grows
    the position uncertainty at ``TrafficConfig.unknown_speed_mps``).

    One ICAO address may hold several tracks at once, its *hypotheses* (``branch`` 0,
    1, ...): reports of it that no track could have flown to (a spoofer, or two aircraft
    sharing an address) start another one, and each lives until its reports stop.

    Turn rate: ``turn_rate_dps`` (positive clockwise seen from above, i.e. to the right)
    is fitted to the headings of the last reports, with its 1-sigma
    ``turn_rate_sigma_dps`` (``inf`` until there are enough); ``turning`` says the turn
    is measurable, far beyond what report noise makes of a straight flight. While
    ``turning``, ``velocity_ned_mps`` points along the fitted heading now (not the
    lagging smoothed one). Constant-velocity prediction stays the default.
    """

    icao_address: int
    callsign: str
    emitter_type: int
    squawk: int | None
    simulated: bool
    lat_deg: float
    lon_deg: float
    alt_msl_m: float
    altitude_type: int
    time_s: float
    velocity_ned_mps: Vec3
    velocity_known: bool
    vertical_known: bool
    first_seen_s: float
    reports: int = 1
    sources: tuple[int, ...] = ()
    """MAVLink system ids this ICAO arrived through (dedupe merges them)."""
    branch: int = 0
    """Which hypothesis of its ICAO address this track is (0: the first one)."""
    turn_rate_dps: float = 0.0
    turn_rate_sigma_dps: float = math.inf
    turning: bool = False

    def __post_init__(self) -> None:
        finite(
            f"track {self.icao_address:06X}",
            self.lat_deg,
            self.lon_deg,
            self.alt_msl_m,
            self.time_s,
            self.turn_rate_dps,
            *self.velocity_ned_mps,
        )
        if not 0 < self.icao_address <= 0xFFFFFF:
            raise ValueError(f"track: ICAO address {self.icao_address:#x} is not 1..0xFFFFFF")
        if not (-90 <= self.lat_deg <= 90 and -180 <= self.lon_deg <= 180):
            raise ValueError(f"track {self.icao_address:06X}: lat/lon out of range")
        if self.branch < 0 or not self.turn_rate_sigma_dps >= 0:
            raise ValueError(f"track {self.icao_address:06X}: negative branch or turn sigma")

    @property
    def id(self) -> str:
        """Six hex digits of the ICAO address, e.g. ``"A1B2C3"``, and for a later
        hypothesis of the same address its number: ``"A1B2C3/1"`` (:func:`icao_of`)."""
        if self.branch == 0:
            return f"{self.icao_address:06X}"
        return f"{self.icao_address:06X}{HYPOTHESIS_SEPARATOR}{self.branch}"

    @property
    def ground_speed_mps(self) -> float:
        return math.hypot(self.velocity_ned_mps[0], self.velocity_ned_mps[1])


@frozen
class TrafficAlert:
    """Something the track table found that the ground station should hear of
    (:meth:`sepassured.traffic.TrackTable.drain_alerts`); ``severity`` is MAV_SEVERITY,
    ``text`` fits a STATUSTEXT (50 characters).

    ``kind``: ``icao_split``: reports of one ICAO address come from two places at once
    (a spoofer, or two aircraft with one address); both are kept as tracks and avoided.
    ``own_transponder``: a track flew with the ownship (same position and velocity,
    sustained): taken for our own ADS-B out and ignored (set ``own_icao`` to say so).
    """

    kind: Literal["icao_split", "own_transponder"]
    icao_address: int
    time_s: float
    severity: int
    text: str


@frozen
class OwnshipState:
    """The ownship, valid (fix, home and fresh position), at daemon time ``time_s``."""

    system_id: int
    time_s: float
    lat_deg: float
    lon_deg: float
    alt_msl_m: float
    relative_alt_m: float
    velocity_ned_mps: Vec3
    heading_deg: float | None
    home: HomePosition
    fix_type: int
    armed: bool | None
    """From the autopilot's HEARTBEAT; None before one arrived."""

    def __post_init__(self) -> None:
        finite("ownship", self.lat_deg, self.lon_deg, self.alt_msl_m, self.time_s)
        velocity = vec3("ownship.velocity", self.velocity_ned_mps)
        object.__setattr__(self, "velocity_ned_mps", velocity)

    @property
    def ground_speed_mps(self) -> float:
        return math.hypot(self.velocity_ned_mps[0], self.velocity_ned_mps[1])


@frozen
class TrafficConfig:
    """Tuning of the track table (:class:`sepassured.traffic.TrackTable`); SI units, each
    field's range and unit declared once (:mod:`sepassured.schema`).

    Altitudes: a report with ``altitude_type`` PRESSURE_QNH is a barometric altitude. It
    becomes AMSL as ``alt_msl = alt + baro_to_geometric_offset_m``. The offset between
    barometric and geometric altitude depends on the day's pressure and temperature and
    can exceed 500 ft (150 m) in cold or strong weather: set it from the local QNH /
    METAR (or the ownship's own GNSS-minus-baro difference) for flights where it
    matters; ``baro_sigma_m`` adds the remaining doubt to the track's vertical sigma.
    """

    own_icao_addresses: frozenset[Annotated[int, Meta(ge=0, le=0xFFFFFF), HEX24]] = frozenset()
    """Our own aircraft's transponder address(es); reports of them are not traffic."""
    own_callsigns: frozenset[Annotated[str, CALLSIGN]] = frozenset()
    """Our own callsign(s); compared stripped and upper-cased."""
    timeout_s: Annotated[float, Meta(gt=0, le=600)] = 5.0
    """A track not refreshed for this long is dropped (ArduPilot's AP_ADSB uses 5 s)."""
    max_range_m: Annotated[float, Meta(gt=0), LENGTH("20 nmi")] | None = 20 * 1852.0
    """Horizontal gate around the ownship, 20 NM: beyond typical ADS-B-in planning range."""
    max_relative_alt_m: Annotated[float, Meta(gt=0), LENGTH("10000 ft")] | None = 5_000 * 0.3048
    """Vertical gate around the ownship, 5,000 ft (as ``sepassured.config``): 10x the
    largest vertical minimum; a 2,000 ft/min descent needs 2.5 min to close it."""
    max_tracks: Annotated[int, Meta(ge=1, le=MAX_TRACKS)] = 64
    """Table bound; when full the least threatening track gives way to a more threatening
    newcomer (or the newcomer is refused: ``table_full``)."""
    max_speed_mps: Annotated[float, Meta(gt=0), SPEED("600 kt")] = 600 * 1852.0 / 3600.0
    """Ground speeds above 600 kt are implausible for traffic below FL180."""
    max_vertical_speed_mps: Annotated[float, Meta(gt=0), VERTICAL_SPEED("10000 ft/min")] = (
        10_000 * 0.3048 / 60.0
    )
    """Climb or descent rates above 10,000 ft/min are implausible."""
    position_jump_margin_m: Annotated[float, Meta(ge=0), LENGTH("300 m")] = 300.0
    """Slack on top of max speed x (elapsed + 1 s tslc quantum): farther from a track than
    that, a report cannot be its aircraft (it starts another hypothesis of the address)."""
    vertical_jump_margin_m: Annotated[float, Meta(ge=0), LENGTH("100 m")] = 100.0
    """Vertical slack on top of max vertical speed x (elapsed + 1 s)."""
    accept_surface_emitters: bool = False
    """Keep EMERGENCY_SURFACE / SERVICE_SURFACE vehicles (off: ground vehicles)."""
    accept_obstacles: bool = False
    """Keep POINT_OBSTACLE reports (off: fixed obstacles are not traffic)."""
    accept_simulated: bool = True
    """Keep reports flagged SIMULATED (``sepassured inject``, simulators); on, to avoid them."""
    baro_to_geometric_offset_m: Annotated[float, LENGTH("0 m")] = 0.0
    """Added to pressure altitudes to get AMSL (see the class docstring)."""
    baro_sigma_m: Annotated[float, Meta(ge=0), LENGTH("30 m")] = 30.0
    """Extra 1-sigma vertical doubt of a pressure altitude after the offset (100 ft)."""
    position_sigma_h_m: Annotated[float, Meta(ge=0), LENGTH("50 m")] = 50.0
    """1-sigma horizontal position error of a report (ADS-B NACp 8: 95 % within 93 m)."""
    position_sigma_v_m: Annotated[float, Meta(ge=0), LENGTH("15 m")] = 15.0
    """1-sigma vertical error of a report (25 ft altitude quantisation plus source error)."""
    velocity_sigma_h_mps: Annotated[float, Meta(ge=0), SPEED("1.5 m/s")] = 1.5
    """1-sigma horizontal velocity error (NACv 2: 95 % within 3 m/s)."""
    velocity_sigma_v_mps: Annotated[float, Meta(ge=0), VERTICAL_SPEED("1 m/s")] = 1.0
    """1-sigma vertical rate error (64 ft/min quantisation plus source error)."""
    unknown_speed_mps: Annotated[float, Meta(gt=0), SPEED("250 kt")] = 250 * 1852.0 / 3600.0
    """Speed assumed for a track without valid velocity: 250 kt, the US limit below
    10,000 ft (14 CFR 91.117); it grows the track's position uncertainty with time."""
    unknown_vertical_speed_mps: Annotated[float, Meta(gt=0), VERTICAL_SPEED("2000 ft/min")] = (
        2_000 * 0.3048 / 60.0
    )
    """Vertical rate assumed when none is reported: 2,000 ft/min, a brisk climb."""
    velocity_smoothing_s: Annotated[float, Meta(ge=0, le=600)] = 10.0
    """Time constant of the exponential smoothing of each track's reported velocity: a
    report moves the estimate by ``dt / 10 s`` of its difference. Single reports at the
    91.227 minimum (NACv 1: 4 m/s, 100 ft/min) extrapolated minutes ahead make the
    predictions wander; this cuts their noise about four-fold for a 10-s lag on a
    manoeuvre. 0: use every report's velocity as is."""
    level_deadband_mps: Annotated[float, Meta(ge=0), VERTICAL_SPEED("100 ft/min")] = (
        100 * 0.3048 / 60.0
    )
    """A (smoothed) vertical rate below 100 ft/min counts as level flight: ADS-B rates come
    in 64 ft/min steps with noise of that order, and a level aircraft's wandering rate,
    extrapolated minutes ahead, moves its predicted altitude by hundreds of feet."""
    threat_horizon_s: Annotated[float, Meta(gt=0, le=3600)] = 120.0
    """How far ahead the table looks when ranking tracks by threat."""
    max_planner_intruders: Annotated[int, Meta(ge=1, le=MAX_TRACKS)] = 32
    """At most this many of the most threatening tracks go to the planner: the planner's
    cost grows with them (30 intruders plan in ~4 ms), and a 33rd track in one sUAS
    encounter is a flood, not traffic; the table itself holds ``max_tracks``."""
    turn_prediction: Literal["straight", "arc", "envelope"] = "envelope"
    """How a measurably turning track is predicted (:mod:`sepassured.traffic.hypotheses`):
    ``straight`` at its current velocity; ``arc`` on its constant-turn-rate arc;
    ``envelope`` straight, on the arc and on the arc tightened by two sigmas, all avoided."""
    level_off_prediction: bool = False
    """A climbing or descending track may level off at any moment: its level-offs near
    the ownship's altitude are avoided too. Off by default: against a track descending
    towards the ownship they leave only a horizontal escape, which PX4's thrust-limited
    SIH plane did not fly as predicted (``sitl/RESULTS.md``)."""
    vertical_rate_change_mps: Annotated[float, Meta(ge=0), VERTICAL_SPEED("500 ft/min")] = 0.0
    """A track may change its vertical rate by this much at any moment: the two straight
    hypotheses at its rate plus and minus this bound every such change and are avoided
    (so a vertical resolution grows costlier with the time to the encounter, and the
    horizontal one is taken while it can be flown). 0: the reported rate only."""
    prediction_horizon_s: Annotated[float, Meta(gt=0, le=3600)] = 300.0
    """How far ahead the turn, level-off and rate-change hypotheses reach (beyond it each
    goes on at its last velocity)."""
    max_hypotheses: Annotated[int, Meta(ge=1, le=MAX_HYPOTHESES)] = 4
    """Tracks one ICAO address may hold at once. A report that fits none of them (a
    position jump: a spoofer, or two aircraft with one address) starts another instead
    of being dropped; this bounds what one address can cost."""

    def __post_init__(self) -> None:
        calls = self.own_callsigns
        if isinstance(calls, frozenset | set | list | tuple):
            with contextlib.suppress(TypeError):  # unhashable items: check() names them
                calls = frozenset(c.strip().upper() if isinstance(c, str) else c for c in calls)
                object.__setattr__(self, "own_callsigns", calls)
        check(self, "traffic")


@frozen
class OwnshipConfig:
    """When the ownship state counts as valid (:class:`sepassured.ownship.OwnshipTracker`)."""

    position_timeout_s: Annotated[float, Meta(gt=0, le=600)] = 2.0
    """GLOBAL_POSITION_INT older than this is stale (autopilots stream it at 2-50 Hz)."""
    fix_timeout_s: Annotated[float, Meta(gt=0, le=600)] = 5.0
    """GPS_RAW_INT older than this no longer vouches for a fix (streamed at 1-10 Hz)."""
    min_fix_type: Annotated[int, Meta(ge=2, le=8)] = 3
    """Weakest GNSS fix accepted: 3D (GPS_FIX_TYPE_3D_FIX)."""

    def __post_init__(self) -> None:
        check(self, "ownship")
