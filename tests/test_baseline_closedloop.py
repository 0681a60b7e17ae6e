"""The reactive AP_Avoidance-style baseline: its pure threat test, and in the closed loop."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sepassured.model.plan import IntruderState, Separation
from sepassured.scenario import Scenario, bundled_scenario_path, load_scenario
from sepassured.sim.baseline import (
    BaselineConfig,
    ReactiveBaseline,
    ThreatLevel,
    assess,
    closest_approach_xy,
    closest_approach_z,
    escape_direction,
)
from sepassured.sim.closedloop import SimOptions, run
from sepassured.units import NMI_M

pytestmark = pytest.mark.fast

SEP = Separation(horizontal_m=1219.2, vertical_m=152.4)
CFG = BaselineConfig.from_separation(SEP)


def test_closest_approach_is_the_minimum_over_the_horizon() -> None:
    # head-on 2 km apart closing at 40 m/s, 30 m off: passes at 30 m after 50 s
    assert closest_approach_xy((30.0, 2000.0), (0.0, -40.0), 60.0) == pytest.approx(30.0)
    # ... but in 30 s it only closes to 800 m
    assert closest_approach_xy((30.0, 2000.0), (0.0, -40.0), 30.0) == pytest.approx(
        math.hypot(30.0, 800.0)
    )
    # diverging: the closest is now
    assert closest_approach_xy((0.0, 500.0), (0.0, 10.0), 30.0) == pytest.approx(500.0)
    assert closest_approach_z(100.0, -5.0, 30.0) == 0.0  # crosses through
    assert closest_approach_z(100.0, -2.0, 30.0) == pytest.approx(40.0)
    assert closest_approach_z(-100.0, -2.0, 30.0) == pytest.approx(100.0)


def test_threat_levels_follow_the_fail_and_warn_thresholds() -> None:
    own_p, own_v = (0.0, 0.0, 1000.0), (0.0, 15.0, 0.0)

    def level(pos: tuple[float, float, float], vel: tuple[float, float, float]) -> ThreatLevel:
        return assess(1, own_p, own_v, pos, vel, 0.0, CFG).level

    assert level((30.0, 2000.0, 1000.0), (0.0, -25.0, 0.0)) == ThreatLevel.HIGH
    assert level((30.0, 4500.0, 1000.0), (0.0, -25.0, 0.0)) == ThreatLevel.LOW  # warn only
    assert level((30.0, 9000.0, 1000.0), (0.0, -25.0, 0.0)) == ThreatLevel.NONE
    assert level((30.0, 2000.0, 1300.0), (0.0, -25.0, 0.0)) == ThreatLevel.LOW  # 300 m above
    assert level((30.0, 2000.0, 1600.0), (0.0, -25.0, 0.0)) == ThreatLevel.NONE
    # an old report is no threat
    old = assess(1, own_p, own_v, (30.0, 2000.0, 1000.0), (0.0, -25.0, 0.0), 6.0, CFG)
    assert old.level == ThreatLevel.NONE


def test_escape_is_perpendicular_to_the_threat_on_the_aircraft_side() -> None:
    th = assess(
        1, (0.0, 0.0, 0.0), (0.0, 15.0, 0.0), (30.0, 2000.0, 0.0), (0.0, -25.0, 0.0), 0.0, CFG
    )
    away = escape_direction(th, (0.0, 0.0, 0.0), 1.0)
    assert away is not None
    assert away[0] == pytest.approx(-1.0) and away[1] == pytest.approx(0.0, abs=1e-9)


def _head_on() -> tuple[Scenario, float]:
    base = load_scenario(bundled_scenario_path("paper_table3"))
    length, z = 4 * NMI_M, base.start_m[2]
    intruder = IntruderState(
        id="head-on", position_m=(30.0, length, z - 40.0), velocity_mps=(0.0, -25.0, 0.0)
    )
    return replace(base, name="head-on", end_m=(0.0, length, z), intruders=(intruder,)), z


def test_baseline_climbs_away_from_a_head_on_intruder_and_recovers() -> None:
    scenario, z = _head_on()
    none = run(scenario, SimOptions(perfect=True, avoid=False))
    baseline = ReactiveBaseline(replace(CFG, action="ascend_or_descend"))
    r = run(scenario, SimOptions(perfect=True, controller=baseline))
    zs = np.array([n.z_m for n in r.flown])
    ts = np.array([n.t_s for n in r.flown])
    assert none.los_seconds > 30 and none.min_separation_ratio < 0.3
    # the intruder is 40 m below: the baseline climbs (never descends), about 30 s out
    assert baseline.engagements >= 1
    first = float(ts[np.argmax(zs > z + 5)])
    assert 60 < first < 150
    assert zs.max() > z + 100 and zs.min() > z - 1
    assert r.min_separation_ratio > 2.5 * none.min_separation_ratio
    assert r.los_seconds < 0.6 * none.los_seconds
    # ...and goes back to its mission: reaches the end at the mission altitude
    assert baseline.recoveries >= 1 and any("recover" in d for d in r.decisions)
    assert r.reached_end and abs(zs[-1] - z) < 10
    assert max(abs(n.x_m) for n in r.flown) < 1.0  # a purely vertical manoeuvre


def test_baseline_move_perpendicular_goes_sideways_and_up() -> None:
    scenario, z = _head_on()
    baseline = ReactiveBaseline(replace(CFG, action="move_perpendicular"))
    r = run(scenario, SimOptions(perfect=True, controller=baseline))
    xs = np.array([n.x_m for n in r.flown])
    zs = np.array([n.z_m for n in r.flown])
    # the intruder's track is 30 m to the right: escape to the left, and climb
    assert xs.min() < -500 and xs.max() < 1.0
    assert zs.max() > z + 50
    assert r.reached_end and abs(xs[-1]) < 50 and abs(zs[-1] - z) < 10
