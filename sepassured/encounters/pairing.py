"""Encounters the way the field builds them: a small UAS leg meets model intruders.

An encounter (:func:`pair`) is drawn from one generator, in this order:

* the **ownship**: a small fixed-wing UAS on a straight mission leg due north, at one of
  ``speeds_kt`` of airspeed (the paper's 29 kt, and 40 kt) and one of ``heights_ft``
  above the ground (400 ft, 1,200 ft: inside the models' layers), in a constant wind of
  up to ``max_wind_mps`` from any direction; it flies its airspeed, so its ground speed
  along the leg is what the wind triangle gives;
* each **intruder**: a track sampled from the encounter model (mainland, "other"
  airspace, the ownship's altitude layer; :mod:`sepassured.encounters.sampler`), drifted
  by the same wind, turned so that its heading at the closest point of approach (CPA) is
  uniform, and moved so that *without avoidance* the two reach the CPA at a time drawn in
  ``cpa_window_s`` (2-5 min into the encounter), with a horizontal miss distance (HMD)
  uniform in ``[0, 1.5 x 2,000 ft]`` across the relative velocity and a vertical miss
  distance (VMD) uniform in ``[-1.5 x 250 ft, 1.5 x 250 ft]``: inside 1.5x the small-UAS
  well-clear volume. Several intruders (``min_intruders``-``max_intruders``) get one CPA
  time each in consecutive slices of the window, so their CPAs are staggered;
* a draw is made again when its intruder would start inside the configured separation
  volume (no aircraft could avoid that) or fly below the ground (the model tracks climb
  and descend; the vertical shift to the drawn VMD can take them under).

The mission leg goes on ``LEG_BEYOND_CPA_M`` past the last CPA, and the encounter ends
(the flights stop) once every intruder is well past. Each encounter keeps its **weight**: the
horizontal relative speed at the CPA (the product over intruders): in traffic of uniform
density, encounters at a miss distance below ``r`` happen at a rate proportional to the
relative speed, so weighting by it turns the uniform HMD draw into the rate the airspace
would show. Results are reported both unweighted and weighted.

Frame: the scenario's path frame with the leg along ``+y`` (north), ``x`` east, ``z``
height above the ground (the simulation puts the ground at 0 m MSL).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sepassured.airframe import ground_speed_mps
from sepassured.encounters.sampler import (
    AIRSPACE_OTHER,
    DOMAIN_MAINLAND,
    LABEL_A,
    LABEL_G,
    LABEL_L,
    Sampler,
)
from sepassured.errors import InputError
from sepassured.model import frozen
from sepassured.model.plan import IntruderState, Separation
from sepassured.model.wind import Wind
from sepassured.sim.truth import TrueTrack
from sepassured.units import FT_M, KT_MPS

NMAC = Separation(horizontal_m=500 * FT_M, vertical_m=100 * FT_M)
"""Near mid-air collision: within 500 ft horizontally and 100 ft vertically."""
SUAS_WELL_CLEAR = Separation(horizontal_m=2000 * FT_M, vertical_m=250 * FT_M)
"""Well clear for a small UAS against manned aircraft (the low-altitude sUAS proposal)."""
MISS_SCALE = 1.5
"""HMD and VMD are drawn inside 1.5x the well-clear volume: wide enough that the
no-avoidance flights lose well clear in under half of the encounters, and the system's
own induced losses (flights that were clear without it) show."""
CPA_WINDOW_S = (120.0, 300.0)
"""The CPA comes 2-5 minutes into the encounter: the long-range planner has room to act
and the reactive baseline its 30-s horizon."""
POST_CPA_S = 90.0
"""The encounter ends 90 s after the last CPA, or when each intruder has had time to
open ``CLEAR_DISTANCE_M`` at its relative speed (at most ``MAX_POST_CPA_S``)."""
CLEAR_DISTANCE_M = 2 * 1219.2
"""Twice the paper's 4,000 ft: past the CPA by this much an intruder is no threat."""
MAX_POST_CPA_S = 300.0
"""...but a slow overtaker is not followed for more than five minutes."""
LEG_BEYOND_CPA_M = 2 * 1852.0
"""The mission leg goes on 2 nmi past the last CPA point: a guardian plans to the next
waypoint, and a plan needs room beyond the conflict (sepassured's guardian plans no leg
shorter than twice the horizontal separation, 2.4 km at 4,000 ft)."""
TRACK_MARGIN_S = 60.0
"""Intruder tracks are sampled this long past the encounter's end; after that they fly
straight on."""
OWNSHIP_SPEEDS_KT = (29.0, 40.0)
"""The paper's small fixed-wing, and a faster one."""
OWNSHIP_HEIGHTS_FT = (400.0, 1200.0)
"""Heights above the ground inside the models' layers (50-500 ft and 1,200-3,000 ft)."""
MAX_WIND_MPS = 10.0
"""Strongest wind drawn: a breezy day for a 29-kt (15 m/s) aircraft."""
MAX_WIND_FRACTION = 0.75
"""Winds up to three quarters of the slowest airspeed: a headwind leaves a quarter of it as
ground speed (the closed loop refuses less than a fifth)."""
MAX_REDRAWS = 200
"""Draws of one intruder before giving up (rejections are a few per cent)."""


def _bad(key: str, problem: str) -> InputError:
    return InputError("PairingConfig", key, problem)


@frozen
class PairingConfig:
    """What :func:`pair` draws from (see the module docstring)."""

    model: str = "fwse"
    min_intruders: int = 1
    max_intruders: int = 1
    speeds_kt: tuple[float, ...] = OWNSHIP_SPEEDS_KT
    heights_ft: tuple[float, ...] = OWNSHIP_HEIGHTS_FT
    max_wind_mps: float = MAX_WIND_MPS
    wind: Wind | None = None
    """One wind for every encounter instead of a random one up to ``max_wind_mps``."""
    cpa_window_s: tuple[float, float] = CPA_WINDOW_S

    def __post_init__(self) -> None:
        if not 1 <= self.min_intruders <= self.max_intruders:
            raise _bad(
                "min_intruders/max_intruders",
                f"expected 1 <= min <= max, got {self.min_intruders}..{self.max_intruders}",
            )
        if not self.speeds_kt or min(self.speeds_kt) <= 0:
            raise _bad("speeds_kt", f"expected positive airspeeds, got {self.speeds_kt}")
        if not self.heights_ft or min(self.heights_ft) <= 0:
            raise _bad("heights_ft", f"expected positive heights, got {self.heights_ft}")
        slowest = min(self.speeds_kt) * KT_MPS
        strongest = self.max_wind_mps if self.wind is None else self.wind.speed_mps
        if not 0 <= strongest < MAX_WIND_FRACTION * slowest:
            raise _bad(
                "max_wind_mps" if self.wind is None else "wind",
                f"expected 0 to {MAX_WIND_FRACTION * slowest:.1f} m/s "
                f"({MAX_WIND_FRACTION:g} of the slowest airspeed), got {strongest:g}",
            )
        lo, hi = self.cpa_window_s
        if not 0 < lo <= hi:
            raise _bad("cpa_window_s", f"expected 0 < first <= last, got {lo}..{hi}")


@frozen
class PlacedIntruder:
    """One model intruder of an encounter and how it was placed."""

    id: str
    track: TrueTrack
    cpa_s: float
    """Designed time of the closest approach without avoidance."""
    hmd_m: float
    """Designed horizontal miss distance (across the relative velocity)."""
    vmd_m: float
    """Designed vertical miss distance, intruder above ownship positive."""
    relative_speed_mps: float
    """Horizontal relative speed at the CPA: this intruder's weight."""
    approach_deg: float
    """The intruder's ground track at the CPA relative to the ownship's (0: same way)."""

    def initial_state(self) -> IntruderState:
        return self.track.state(0.0)


@frozen
class ModelEncounter:
    """An ownship leg and its intruders (see the module docstring)."""

    model: str
    airspeed_mps: float
    height_m: float
    ground_speed_mps: float
    """Along the leg, in the wind."""
    wind: Wind
    length_m: float
    """Of the mission leg (it goes on past the encounter)."""
    end_s: float
    """When the encounter is over (the flights stop there)."""
    intruders: tuple[PlacedIntruder, ...]

    @property
    def weight(self) -> float:
        """The relative-speed weight (product over intruders: independent rates)."""
        return math.prod(i.relative_speed_mps for i in self.intruders)


def _rotate(east: np.ndarray, north: np.ndarray, deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Turn points clockwise (seen from above) by ``deg`` about the origin."""
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    return east * c + north * s, -east * s + north * c


def _place(
    rng: np.random.Generator,
    sampler: Sampler,
    ident: str,
    cpa_s: float,
    *,
    height_m: float,
    ground_speed: float,
    wind: Wind,
    duration_s: int,
    separation: Separation,
) -> PlacedIntruder | None:
    """One draw of an intruder (None when it must be drawn again)."""
    layer = int(sampler.bin_of(sampler.i_l, np.array([height_m / FT_M]))[0])
    fixed = {LABEL_G: DOMAIN_MAINLAND, LABEL_A: AIRSPACE_OTHER, LABEL_L: layer}
    track = sampler.tracks(rng, 1, duration_s, fixed=fixed, alt_m=height_m)[0]
    heading_at_cpa = float(rng.uniform(0.0, 360.0))
    hmd = float(rng.uniform(0.0, MISS_SCALE * SUAS_WELL_CLEAR.horizontal_m))
    vmd = float(rng.uniform(-1.0, 1.0)) * MISS_SCALE * SUAS_WELL_CLEAR.vertical_m
    side = 1.0 if rng.uniform() < 0.5 else -1.0
    t = track.time_s
    k = min(int(cpa_s), t.size - 2)
    turn = heading_at_cpa - float(track.heading_deg[k])
    east, north = _rotate(track.east_m, track.north_m, turn)
    we, wn, _ = wind.enu_mps
    east, north = east + we * t, north + wn * t
    pos = np.stack([east, north, track.alt_m], axis=1)
    raw = TrueTrack(id=ident, time_s=t, position_m=pos)
    at_cpa = raw.state(cpa_s)
    v_rel = np.array(at_cpa.velocity_mps[:2]) - np.array([0.0, ground_speed])
    speed_rel = float(np.hypot(*v_rel))
    if speed_rel < 1e-6:
        return None  # no relative motion: no closest approach to place
    across = side * np.array([-v_rel[1], v_rel[0]]) / speed_rel
    target = np.array([hmd * across[0], ground_speed * cpa_s + hmd * across[1], height_m + vmd])
    placed = pos + (target - np.array(at_cpa.position_m))
    if float(placed[:, 2].min()) < 0.0:
        return None  # under the ground
    dh = math.hypot(placed[0, 0], placed[0, 1])
    if dh < separation.horizontal_m and abs(placed[0, 2] - height_m) < separation.vertical_m:
        return None  # starts inside the separation volume
    # the ownship flies due north: the intruder's ground track is the approach angle
    approach = math.degrees(math.atan2(at_cpa.velocity_mps[0], at_cpa.velocity_mps[1])) % 360.0
    return PlacedIntruder(
        id=ident,
        track=TrueTrack(id=ident, time_s=t, position_m=placed),
        cpa_s=cpa_s,
        hmd_m=hmd,
        vmd_m=vmd,
        relative_speed_mps=speed_rel,
        approach_deg=approach,
    )


def cpa_times(rng: np.random.Generator, count: int, window_s: Sequence[float]) -> list[float]:
    """``count`` CPA times, one uniform in each of ``count`` equal slices of the window."""
    lo, hi = float(window_s[0]), float(window_s[1])
    width = (hi - lo) / count
    return [lo + width * (k + float(rng.uniform())) for k in range(count)]


def pair(
    rng: np.random.Generator,
    config: PairingConfig,
    sampler: Sampler,
    separation: Separation,
) -> ModelEncounter:
    """One encounter (see the module docstring); ``separation`` is the configured minima
    an intruder must not start inside."""
    airspeed = float(rng.choice(config.speeds_kt)) * KT_MPS
    height = float(rng.choice(config.heights_ft)) * FT_M
    wind = config.wind or Wind(
        speed_mps=float(rng.uniform(0.0, config.max_wind_mps)),
        from_deg=float(rng.uniform(0.0, 360.0)),
    )
    ground = ground_speed_mps(airspeed, 0.0, wind.enu_mps[:2])
    count = int(rng.integers(config.min_intruders, config.max_intruders + 1))
    cpas = cpa_times(rng, count, config.cpa_window_s)
    # the encounter's end depends on the relative speeds: known once placed
    horizon = max(cpas) + MAX_POST_CPA_S
    duration = math.ceil(horizon + TRACK_MARGIN_S)
    placed = []
    for k, cpa in enumerate(cpas):
        for _ in range(MAX_REDRAWS):
            one = _place(
                rng,
                sampler,
                f"I{k + 1}",
                cpa,
                height_m=height,
                ground_speed=ground,
                wind=wind,
                duration_s=duration,
                separation=separation,
            )
            if one is not None:
                placed.append(one)
                break
        else:
            raise InputError(
                sampler.model.source,
                "encounter",
                f"no intruder could be placed in {MAX_REDRAWS} draws",
            )
    end = max(
        i.cpa_s + min(MAX_POST_CPA_S, max(POST_CPA_S, CLEAR_DISTANCE_M / i.relative_speed_mps))
        for i in placed
    )
    return ModelEncounter(
        model=sampler.model.name,
        airspeed_mps=airspeed,
        height_m=height,
        ground_speed_mps=ground,
        wind=wind,
        length_m=ground * max(cpas) + LEG_BEYOND_CPA_M,
        end_s=end,
        intruders=tuple(placed),
    )
