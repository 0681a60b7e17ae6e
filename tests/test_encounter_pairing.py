"""Model encounters: placed as designed, reproducible from (seed, index), inside their
ranges; the flight scores (NMAC, LoWC, LoS, CPA) and the ratio intervals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sepassured.encounters.pairing import (
    CPA_WINDOW_S,
    LEG_BEYOND_CPA_M,
    NMAC,
    SUAS_WELL_CLEAR,
    ModelEncounter,
    PairingConfig,
    cpa_times,
)
from sepassured.errors import InputError
from sepassured.model.plan import Separation
from sepassured.montecarlo import Encounter, MonteCarloConfig, fly, make_encounter
from sepassured.montecarlo.stats import mover_ratio, risk_ratio, wilson
from sepassured.sim.scoring import closest_approach, score_flight
from sepassured.units import FT_M, KT_MPS

FWSE = MonteCarloConfig(model="fwse", encounters=24, seed=4)


@pytest.fixture(scope="module")
def encounters() -> list[Encounter]:
    return [make_encounter(FWSE.seed, i, FWSE) for i in range(FWSE.encounters)]


def _design(e: Encounter) -> ModelEncounter:
    assert e.design is not None
    return e.design


def test_model_encounters_stay_inside_their_ranges(encounters: list[Encounter]) -> None:
    again = make_encounter(FWSE.seed, 7, FWSE)
    assert np.array_equal(again.tracks["I1"].position_m, encounters[7].tracks["I1"].position_m)
    assert again.adsb_seed == encounters[7].adsb_seed and again.wind == encounters[7].wind
    other = make_encounter(FWSE.seed + 1, 7, FWSE)
    assert not np.array_equal(other.tracks["I1"].position_m[:5], again.tracks["I1"].position_m[:5])
    speeds, heights = set(), set()
    sep = encounters[0].scenario.separation
    for e in encounters:
        d = _design(e)
        assert len(d.intruders) == 1
        speeds.add(round(e.scenario.speed_mps / KT_MPS))
        heights.add(round(e.scenario.start_m[2] / FT_M))
        assert e.wind.speed_mps <= 10.0
        i = d.intruders[0]
        assert CPA_WINDOW_S[0] <= i.cpa_s <= CPA_WINDOW_S[1]
        assert 0 <= i.hmd_m <= 1.5 * SUAS_WELL_CLEAR.horizontal_m
        assert abs(i.vmd_m) <= 1.5 * SUAS_WELL_CLEAR.vertical_m
        assert e.weight == pytest.approx(i.relative_speed_mps) and e.weight > 0
        track = e.tracks["I1"]
        assert np.all(track.position_m[:, 2] >= 0.0)  # never under the ground
        assert np.all(track.time_s == np.round(track.time_s))  # 1 Hz, on the step grid
        start = track.position_m[0]
        h0, v0 = math.hypot(start[0], start[1]), abs(start[2] - e.scenario.start_m[2])
        assert h0 >= sep.horizontal_m or v0 >= sep.vertical_m
        assert e.scenario.end_m[1] == pytest.approx(d.ground_speed_mps * i.cpa_s + LEG_BEYOND_CPA_M)
        assert e.until_s is not None and e.until_s >= i.cpa_s + 90.0
        assert e.scenario.settings.floor_m == pytest.approx(30.0)
    assert speeds == {29, 40} and heights == {400, 1200}


def test_without_avoidance_the_designed_closest_approach_happens(
    encounters: list[Encounter],
) -> None:
    """At the designed time the unavoided ownship and the intruder are HMD apart across
    their relative velocity and VMD apart vertically (the ownship, crabbed into the wind,
    flies its line at the ground speed the placement assumed)."""
    for e in encounters[:10]:
        r = fly(e, "none")
        d = _design(e)
        i = d.intruders[0]
        t = np.array([n.t_s for n in r.flown])
        own = np.array([n.position_m for n in r.flown])
        k = int(np.searchsorted(t, i.cpa_s)) - 1
        f = (i.cpa_s - t[k]) / (t[k + 1] - t[k])
        own_at = own[k] + f * (own[k + 1] - own[k])
        state = e.tracks["I1"].state(i.cpa_s)
        rel = np.array(state.position_m) - own_at
        assert float(np.hypot(rel[0], rel[1])) == pytest.approx(i.hmd_m, abs=8.0)
        assert rel[2] == pytest.approx(i.vmd_m, abs=0.5)
        v_rel = np.array(state.velocity_mps[:2]) - np.array([0.0, d.ground_speed_mps])
        across = float(np.linalg.norm(rel[:2]))
        cos = abs(float(rel[:2] @ v_rel)) / (float(np.linalg.norm(v_rel)) * max(across, 1.0))
        assert cos < 0.05 or i.hmd_m < 30  # across the relative velocity
        # the true closest approach is no farther than the designed one
        h, _v, _t = closest_approach(t, own, r.truth["I1"])
        assert h <= i.hmd_m + 8.0


def test_several_intruders_meet_the_leg_in_turn() -> None:
    cfg = MonteCarloConfig(
        model="rotorcraft", encounters=3, seed=2, min_intruders=2, max_intruders=5
    )
    counts = []
    for k in range(3):
        e = make_encounter(cfg.seed, k, cfg)
        d = _design(e)
        cpas = [i.cpa_s for i in d.intruders]
        counts.append(len(cpas))
        width = (CPA_WINDOW_S[1] - CPA_WINDOW_S[0]) / len(cpas)
        for j, c in enumerate(cpas):  # one CPA in each slice of the window: staggered
            assert CPA_WINDOW_S[0] + j * width <= c <= CPA_WINDOW_S[0] + (j + 1) * width
        assert set(e.tracks) == {f"I{j + 1}" for j in range(len(cpas))}
        assert e.weight == pytest.approx(
            float(np.prod([i.relative_speed_mps for i in d.intruders]))
        )
    assert all(2 <= c <= 5 for c in counts)
    rng = np.random.default_rng(0)
    assert cpa_times(rng, 1, (120.0, 120.0)) == [120.0]


@pytest.mark.fast
def test_bad_pairing_settings_are_clear_errors() -> None:
    with pytest.raises(InputError, match=r"max_wind_mps: expected 0 to 11\.2"):
        MonteCarloConfig(model="fwse", max_wind_mps=15.0)
    with pytest.raises(InputError, match="model: expected one of random, fwse"):
        MonteCarloConfig(model="glider")
    with pytest.raises(InputError, match="min_intruders/max_intruders"):
        PairingConfig(min_intruders=3, max_intruders=2)


@pytest.mark.fast
def test_scores_are_exact_on_straight_pieces() -> None:
    """Head-on at 60 m/s closing, 100 m across and 20 m below: NMAC and LoWC, for the
    closed-form spans; the CPA at the crossing."""
    t = np.arange(0.0, 201.0, 1.0)
    own = np.stack([np.zeros_like(t), 20.0 * t, np.full_like(t, 120.0)], axis=1)
    intruder = np.stack([np.full_like(t, 100.0), 6000.0 - 40.0 * t, np.full_like(t, 100.0)], axis=1)
    configured = Separation(horizontal_m=1219.2, vertical_m=152.4)
    s = score_flight(t, own, {"A": intruder}, configured, nmac=NMAC, well_clear=SUAS_WELL_CLEAR)
    assert s.nmac and s.lowc and s.los
    assert s.hmd_m == pytest.approx(100.0) and s.vmd_m == pytest.approx(-20.0)
    assert s.cpa_s == pytest.approx(100.0) and s.cpa_intruder == "A"
    half = math.sqrt(SUAS_WELL_CLEAR.horizontal_m**2 - 100.0**2) / 60.0
    assert s.lowc_s == pytest.approx(2 * half)
    assert s.los_s == pytest.approx(2 * math.sqrt(configured.horizontal_m**2 - 100.0**2) / 60.0)
    assert s.path_length_m == pytest.approx(4000.0) and s.max_lateral_m == 0.0
    # 120 m below instead: well clear in height, no event at all
    low = intruder - np.array([0.0, 0.0, 100.0])
    s2 = score_flight(t, own, {"A": low}, configured, nmac=NMAC, well_clear=SUAS_WELL_CLEAR)
    assert not (s2.nmac or s2.lowc) and s2.los and s2.vmd_m == pytest.approx(-120.0)


@pytest.mark.fast
def test_wilson_and_mover_intervals() -> None:
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson(5, 10)
    assert (lo, hi) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    # no event with the system in 2,000; 89 without: 0 with an upper bound ~ (3.8/n)/p0
    r = risk_ratio([False] * 2000, [True] * 89 + [False] * 1911)
    assert r.value == 0.0 and r.ci is not None and r.ci[0] == 0.0
    assert r.ci[1] == pytest.approx(0.044, abs=0.002)
    assert risk_ratio([True, False], [False, False]).value is None
    # MOVER-R's limits solve (p1 - L p2)^2 = (p1 - l1)^2 + L^2 (u2 - p2)^2 and the
    # same with the other ends (Donner & Zou 2012)
    lo_r, hi_r = mover_ratio(0.2, (0.1, 0.3), 0.4, (0.3, 0.5))
    assert hi_r is not None and lo_r < 0.5 < hi_r
    assert (0.2 - lo_r * 0.4) ** 2 == pytest.approx(0.1**2 + lo_r**2 * 0.1**2)
    assert (0.2 - hi_r * 0.4) ** 2 == pytest.approx(0.1**2 + hi_r**2 * 0.1**2)
    # weights: the rate is the weighted share, the interval as wide as Kish's n says
    w = [1.0, 1.0, 4.0, 4.0]
    rw = risk_ratio([True, False, False, False], [True, True, True, False], w)
    assert rw.value == pytest.approx((1 / 10) / (6 / 10))


@pytest.mark.fast
def test_the_interval_covers_the_true_ratio() -> None:
    """Coverage of the 95 % interval on paired simulated data (positively correlated, as
    real encounters are): at least 95 % of the intervals hold the true ratio."""
    rng = np.random.default_rng(9)
    n, p0, rr = 400, 0.10, 0.2
    hits = 0
    reps = 400
    for _ in range(reps):
        base = rng.random(n) < p0
        sys_ = base & (rng.random(n) < rr)  # the system's events are a subset: correlated
        r = risk_ratio(sys_.tolist(), base.tolist())
        assert r.ci is not None
        hi = math.inf if r.ci[1] is None else r.ci[1]
        hits += r.ci[0] <= rr <= hi
    assert hits / reps >= 0.95
