"""One encounter of a Monte Carlo run: drawn from ``(seed, index)``, flown by each variant.

Encounter ``i`` of a run with seed ``S`` is drawn from ``numpy.random.default_rng([S, i])``
alone, so every encounter, and so the whole table, is the same whichever worker (local
process or Dask worker) runs it and in whatever order. Each carries an ADS-B error seed
and a wind, the same for every variant, so they all see the same reports and air.

``model="random"``: a straight leg of ``min_length_nmi``-``max_length_nmi`` at
paper_table3's speed, altitude and separation minima, the conflicts after its first
``LEAD_IN_NMI``; ``min_intruders``-``max_intruders`` intruders from
:func:`sepassured.encounters.random_intruder` (crossing, head-on, overtaking, climbing,
descending), each manoeuvring (a turn, optionally with a climb or descent) with
probability ``manoeuvre_probability``.

An encounter model (``fwse``, ``fwme``, ``rotorcraft``): a small UAS leg paired with model
intruders by :func:`sepassured.encounters.pairing.pair`, flying their sampled tracks.

Variants (:data:`~sepassured.montecarlo.config.VARIANTS`): ``sepassured`` (the guardian
at the default k-sigma buffers), ``sepassured-k0`` (no uncertainty buffers), ``none`` (no
avoidance), the reactive ArduPilot-style baseline (:mod:`sepassured.sim.baseline`) with
its climb/descend and move-perpendicular actions, and ``clairvoyant`` (the guardian told
the true futures, :mod:`sepassured.sim.clairvoyant`).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from sepassured.encounters import random_intruder
from sepassured.encounters.pairing import (
    NMAC,
    SUAS_WELL_CLEAR,
    ModelEncounter,
    PairingConfig,
    pair,
)
from sepassured.encounters.sampler import sampler_for
from sepassured.errors import InputError
from sepassured.model.wind import CALM, Wind
from sepassured.montecarlo.config import LEAD_IN_NMI, VARIANTS, MonteCarloConfig
from sepassured.scenario import Scenario, bundled_scenario_path, load_scenario
from sepassured.sim.baseline import BaselineConfig, ReactiveBaseline
from sepassured.sim.closedloop import SimOptions, SimResult, run
from sepassured.sim.scoring import FlightScore, score_flight
from sepassured.sim.truth import Manoeuvre, TrueTrack
from sepassured.units import FPM_MPS, NMI_M

BASE_SCENARIO = "paper_table3"
"""Speed (29 kt), altitude, separation minima (4000 ft / 500 ft), replan period (10 s)
and ADS-B quality (NACp 8, NACv 1: the 91.227 minimum) of the encounters: the paper's
small-UAS closed-loop case."""

NODES_PER_NMI = 6.0
"""Planner nodes per nautical mile of leg: paper_table3 has 80 nodes over 18.6 nmi (4.3 per
nmi); a little denser keeps the short legs' nodes under 25 s apart."""
MIN_NODES = 20
"""...and never fewer than 20 on a leg."""

MANOEUVRE_TURN_DPS = 3.0
"""Largest manoeuvre turn rate: a standard-rate turn."""
MANOEUVRE_DURATION_S = (10.0, 60.0)
"""Manoeuvres last 10 s to a minute: up to a 180 degree standard-rate turn."""
MANOEUVRE_VERTICAL_FPM = 1000.0
"""Largest vertical speed a manoeuvre adds (a climb or descent half of the time)."""

GROUND_FLOOR_M = 30.0
"""Model encounters fly a few hundred feet above the ground (at 0 m MSL): no avoidance
goes below 30 m (100 ft), the guardian's default floor above home, and the reactive
baseline's descent stops there too (ArduPlane's floor is its RTL altitude)."""

MODEL_STEP_S = 1.0
"""Model encounters are integrated and scored at 1 s: their tracks are straight between
1 Hz samples (so the scoring stays exact for them), the ADS-B reports come at 1 Hz, and
the aircraft sub-steps internally; a turning ownship's chord over 1 s is under a metre
from its arc. Half the loop's work of the 0.5 s the random set keeps."""


@dataclass(frozen=True, slots=True, kw_only=True)
class Encounter:
    index: int
    scenario: Scenario
    manoeuvres: tuple[Manoeuvre, ...]
    adsb_seed: int
    kinds: tuple[str, ...]
    """The random set's kind of each intruder; the model's name for a model encounter."""
    tracks: Mapping[str, TrueTrack] = field(default_factory=dict)
    """True tracks of a model encounter's intruders (the random set's are scripted)."""
    wind: Wind = CALM
    weight: float = 1.0
    """Relative-speed weight (1 for the random set)."""
    design: ModelEncounter | None = None
    step_s: float = 0.5
    until_s: float | None = None
    """When the flights stop (a model encounter is over before its leg is)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class RunMetrics:
    """One variant flown on one encounter."""

    los_seconds: float
    min_separation_ratio: float
    path_length_m: float
    reached_end: bool
    replans: int
    """Replans (guardian) or avoidance manoeuvres started (reactive baseline)."""
    uploads: int
    plan_ms: tuple[float, ...]
    """Each replan's planner time (guardian) or each tick's decision time (baseline)."""
    wall_s: float
    infeasible: int = 0
    """Guardian ticks whose replan found no safe path (it then keeps the safest mission)."""
    nmac: bool = False
    lowc: bool = False
    """Loss of sUAS well clear (2,000 ft / 250 ft) at any instant."""
    lowc_seconds: float = 0.0
    hmd_m: float = float("inf")
    """Horizontal miss distance: the smallest horizontal distance to an intruder."""
    vmd_m: float = float("inf")
    """Vertical distance to it at that instant."""
    max_lateral_m: float = 0.0
    max_vertical_m: float = 0.0


@dataclass(frozen=True, slots=True, kw_only=True)
class EncounterResult:
    index: int
    intruders: int
    manoeuvring: int
    kinds: tuple[str, ...]
    length_m: float
    runs: dict[str, RunMetrics] = field(default_factory=dict)
    weight: float = 1.0
    wind: Wind = CALM
    design: tuple[tuple[float, float, float], ...] = ()
    """Model encounters: (CPA time, HMD, VMD) designed for each intruder."""
    airspeed_mps: float = 0.0
    height_m: float = 0.0


INFEASIBLE_MARK = ": infeasible"
"""How the closed loop's decision log (``"<t>s <action>: <reason>"``) marks a replan that
found no safe path: the guardian's reasons for those start with ``infeasible``."""


@functools.lru_cache(maxsize=1)
def base_scenario() -> Scenario:
    return load_scenario(bundled_scenario_path(BASE_SCENARIO))


def _wind(rng: np.random.Generator, config: MonteCarloConfig) -> Wind:
    """The encounter's wind: the configured one, else random up to ``max_wind_mps``
    (drawn only when there is a range, so calm runs keep their draws)."""
    if config.wind is not None:
        return config.wind
    top = config.max_wind_mps or 0.0
    if top <= 0:
        return CALM
    return Wind(speed_mps=float(rng.uniform(0.0, top)), from_deg=float(rng.uniform(0.0, 360.0)))


def make_encounter(seed: int, index: int, config: MonteCarloConfig) -> Encounter:
    """Encounter ``index`` of the run with ``seed`` (pure, from its own generator)."""
    rng = np.random.default_rng([seed, index])
    if config.model == "random":
        return _random_encounter(rng, seed, index, config)
    return _model_encounter(rng, seed, index, config)


def _random_encounter(
    rng: np.random.Generator, seed: int, index: int, config: MonteCarloConfig
) -> Encounter:
    base = base_scenario()
    lo, hi = config.intruder_range
    length = float(rng.uniform(config.min_length_nmi, config.max_length_nmi)) * NMI_M
    count = int(rng.integers(lo, hi + 1))
    alt = base.start_m[2]
    duration = length / base.speed_mps
    section = length - LEAD_IN_NMI * NMI_M  # where the conflicts are
    lead_s = LEAD_IN_NMI * NMI_M / base.speed_mps
    intruders = []
    manoeuvres = []
    kinds = []
    for k in range(count):
        ident = f"T{k + 1}"
        kind = str(rng.choice(("crossing", "head-on", "overtaking", "climbing", "descending")))
        kinds.append(kind)
        drawn = random_intruder(
            rng,
            ident,
            length_m=section,
            speed_mps=base.speed_mps,
            altitude_m=alt,
            separation=base.separation,
            kind=kind,
        )
        # the section starts LEAD_IN_NMI down the leg: the same geometry, lead_s later
        p = np.array(drawn.position_m) - lead_s * np.array(drawn.velocity_mps)
        p[1] += LEAD_IN_NMI * NMI_M
        intruders.append(replace(drawn, position_m=(float(p[0]), float(p[1]), float(p[2]))))
        if rng.uniform() < config.manoeuvre_probability:
            vs = 0.0
            if rng.uniform() < 0.5:
                vs = float(rng.uniform(-1, 1)) * MANOEUVRE_VERTICAL_FPM * FPM_MPS
            manoeuvres.append(
                Manoeuvre(
                    intruder=ident,
                    start_s=float(rng.uniform(0.0, 0.8 * duration)),
                    duration_s=float(rng.uniform(*MANOEUVRE_DURATION_S)),
                    turn_rate_dps=float(rng.uniform(-1, 1)) * MANOEUVRE_TURN_DPS,
                    vertical_speed_mps=vs,
                )
            )
    nodes = max(MIN_NODES, round(NODES_PER_NMI * length / NMI_M))
    scenario = replace(
        base,
        name=f"mc-{seed}-{index}",
        source=f"montecarlo seed {seed} encounter {index}",
        end_m=(0.0, length, alt),
        intruders=tuple(intruders),
        settings=replace(base.settings, nodes=nodes),
    )
    adsb_seed = int(rng.integers(0, 2**31 - 1))
    return Encounter(
        index=index,
        scenario=scenario,
        manoeuvres=tuple(manoeuvres),
        adsb_seed=adsb_seed,
        kinds=tuple(kinds),
        wind=_wind(rng, config),
    )


def _model_encounter(
    rng: np.random.Generator, seed: int, index: int, config: MonteCarloConfig
) -> Encounter:
    base = base_scenario()
    lo, hi = config.intruder_range
    pairing = PairingConfig(
        model=config.model,
        min_intruders=lo,
        max_intruders=hi,
        max_wind_mps=config.max_wind_mps or 0.0,
        wind=config.wind,
    )
    enc = pair(rng, pairing, sampler_for(config.model), base.separation)
    length = enc.length_m
    nodes = max(MIN_NODES, round(NODES_PER_NMI * length / NMI_M))
    scenario = replace(
        base,
        name=f"mc-{config.model}-{seed}-{index}",
        source=f"montecarlo {config.model} seed {seed} encounter {index}",
        start_m=(0.0, 0.0, enc.height_m),
        end_m=(0.0, length, enc.height_m),
        speed_mps=enc.airspeed_mps,
        intruders=tuple(i.initial_state() for i in enc.intruders),
        settings=replace(base.settings, nodes=nodes, floor_m=GROUND_FLOOR_M),
    )
    return Encounter(
        index=index,
        scenario=scenario,
        manoeuvres=(),
        adsb_seed=int(rng.integers(0, 2**31 - 1)),
        kinds=(config.model,) * len(enc.intruders),
        tracks={i.id: i.track for i in enc.intruders},
        wind=enc.wind,
        weight=enc.weight,
        design=enc,
        step_s=MODEL_STEP_S,
        until_s=enc.end_s,
    )


def variant_options(
    encounter: Encounter, variant: str
) -> tuple[SimOptions, ReactiveBaseline | None]:
    """The closed loop's options for one variant on ``encounter`` (and the reactive
    controller, when it is one)."""
    sc = encounter.scenario
    base = SimOptions(
        seed=encounter.adsb_seed,
        manoeuvres=encounter.manoeuvres,
        tracks=encounter.tracks,
        wind=encounter.wind,
        step_s=encounter.step_s,
        until_s=encounter.until_s,
    )
    if variant == "sepassured":
        return base, None
    if variant == "sepassured-k0":
        return replace(base, sigma_k=0.0), None
    if variant == "none":
        return replace(base, avoid=False), None
    if variant == "clairvoyant":
        return replace(base, clairvoyant=True), None
    if variant in ("reactive-vertical", "reactive-perpendicular"):
        action = "ascend_or_descend" if variant == "reactive-vertical" else "move_perpendicular"
        floor = GROUND_FLOOR_M if encounter.design is not None else None
        baseline = ReactiveBaseline(
            BaselineConfig.from_separation(sc.separation, action=action, min_alt_msl_m=floor)
        )
        return replace(base, controller=baseline), baseline
    raise InputError("MonteCarloConfig", "variant", f"expected one of {VARIANTS}, got {variant!r}")


def fly(encounter: Encounter, variant: str) -> SimResult:
    """The closed-loop flight of one variant on ``encounter`` (for plots and tests)."""
    opt, _ = variant_options(encounter, variant)
    return run(encounter.scenario, opt)


def score(encounter: Encounter, result: SimResult) -> FlightScore:
    """A flight's safety measures against the true tracks (:mod:`sepassured.sim.scoring`)."""
    t = np.array([n.t_s for n in result.flown])
    own = np.array([n.position_m for n in result.flown])
    return score_flight(
        t,
        own,
        result.truth,
        encounter.scenario.separation,
        nmac=NMAC,
        well_clear=SUAS_WELL_CLEAR,
    )


def fly_variant(encounter: Encounter, variant: str) -> RunMetrics:
    """Fly one encounter with one avoidance variant in the closed loop, and score it."""
    opt, baseline = variant_options(encounter, variant)
    r = run(encounter.scenario, opt)
    s = score(encounter, r)
    return RunMetrics(
        los_seconds=r.los_seconds,
        min_separation_ratio=r.min_separation_ratio,
        # a flight stopped early goes on straight to the end waypoint
        path_length_m=r.path_length_m + (r.remaining_m if encounter.until_s is not None else 0.0),
        reached_end=r.reached_end or encounter.until_s is not None,
        replans=baseline.engagements if baseline is not None else r.replans,
        uploads=r.uploads,
        plan_ms=r.plan_ms,
        wall_s=r.wall_s,
        infeasible=sum(INFEASIBLE_MARK in d for d in r.decisions) if baseline is None else 0,
        nmac=s.nmac,
        lowc=s.lowc,
        lowc_seconds=s.lowc_s,
        hmd_m=s.hmd_m,
        vmd_m=s.vmd_m,
        max_lateral_m=s.max_lateral_m,
        max_vertical_m=s.max_vertical_m,
    )


def run_encounter(seed: int, index: int, config: MonteCarloConfig) -> EncounterResult:
    """Build encounter ``index`` and fly every variant of ``config`` on it (the unit of
    parallel work; picklable arguments and result)."""
    enc = make_encounter(seed, index, config)
    runs = {v: fly_variant(enc, v) for v in config.variants}
    design = (
        tuple((i.cpa_s, i.hmd_m, i.vmd_m) for i in enc.design.intruders)
        if enc.design is not None
        else ()
    )
    return EncounterResult(
        index=index,
        intruders=len(enc.scenario.intruders),
        manoeuvring=len({m.intruder for m in enc.manoeuvres}),
        kinds=enc.kinds,
        length_m=enc.scenario.end_m[1],
        runs=runs,
        weight=enc.weight,
        wind=enc.wind,
        design=design,
        airspeed_mps=enc.scenario.speed_mps,
        height_m=enc.scenario.start_m[2],
    )
