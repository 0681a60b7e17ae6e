"""The pure fixed-wing model: limits hold, routes are flown, speed changes honoured."""

from __future__ import annotations

import itertools
import math
import time
from typing import Any

import pytest

from sepassured.sim.aircraft import (
    G_MPS2,
    Aircraft,
    AircraftLimits,
    AircraftState,
    AltitudeGuidance,
    Guidance,
    Navigation,
    RoutePoint,
    SpeedCommand,
    SpeedKind,
)

AIR = SpeedKind.AIRSPEED


def _aircraft(heading_deg: float = 0.0, alt: float = 500.0, v: float = 25.0, **kw: Any) -> Aircraft:
    state = AircraftState(
        time_s=0.0, east_m=0.0, north_m=0.0, alt_msl_m=alt, heading_deg=heading_deg, airspeed_mps=v
    )
    return Aircraft(state, **kw)


def _fly(ac: Aircraft, seconds: float, dt: float = 0.1) -> list[AircraftState]:
    out = []
    for _ in range(round(seconds / dt)):
        ac.step(dt)
        out.append(ac.state)
    return out


@pytest.mark.fast
def test_turn_respects_bank_limit_and_turn_rate() -> None:
    limits = AircraftLimits(max_bank_deg=25.0)
    ac = _aircraft(heading_deg=0.0, limits=limits)
    # A waypoint straight behind: the aircraft must turn around.
    ac.fly_route([RoutePoint(east_m=0.0, north_m=-5000.0, alt_msl_m=500.0)])
    states = _fly(ac, 120.0)
    max_bank = max(abs(s.bank_deg) for s in states)
    assert max_bank == pytest.approx(25.0, abs=1e-6)  # it uses the full bank, never more
    rates = [
        abs(math.remainder(b.heading_deg - a.heading_deg, 360.0)) / 0.1
        for a, b in itertools.pairwise(states)
    ]
    limit_rate = math.degrees(G_MPS2 * math.tan(math.radians(25.0)) / 25.0)
    assert max(rates) <= limit_rate * 1.01
    assert max(rates) >= limit_rate * 0.95  # it does turn at the limit
    # Turned around and now heads south along the line.
    assert abs(math.remainder(states[-1].course_deg - 180.0, 360.0)) < 2.0
    # Turn radius: the aircraft went no further east/west than about two turn radii.
    radius = limits.turn_radius_m()
    assert max(abs(s.east_m) for s in states) < 2.6 * radius


@pytest.mark.fast
def test_climb_is_limited_by_flight_path_angle_and_rate() -> None:
    limits = AircraftLimits(max_climb_fpa_deg=8.0, max_climb_mps=5.0, max_sink_mps=4.0)
    ac = _aircraft(limits=limits)
    # 400 m up over 1 km: far steeper than 8 degrees.
    ac.fly_route([RoutePoint(east_m=0.0, north_m=1000.0, alt_msl_m=900.0)])
    states = _fly(ac, 60.0)
    fpa = max(s.flight_path_angle_deg for s in states)
    assert fpa == pytest.approx(8.0, abs=0.01)
    assert max(s.climb_mps for s in states) <= 25.0 * math.sin(math.radians(8.0)) + 1e-9
    # A fast aircraft hits the climb-rate limit before the angle limit.
    fast = _aircraft(v=35.0, limits=limits)
    fast.set_speed(35.0)
    fast.fly_route([RoutePoint(east_m=0.0, north_m=1000.0, alt_msl_m=900.0)])
    climbs = [s.climb_mps for s in _fly(fast, 30.0)]
    assert max(climbs) == pytest.approx(min(5.0, 35.0 * math.sin(math.radians(8.0))), abs=1e-6)
    # Descent: the sink-rate limit.
    down = _aircraft(alt=900.0, limits=limits)
    down.fly_route([RoutePoint(east_m=0.0, north_m=1000.0, alt_msl_m=100.0)])
    assert min(s.climb_mps for s in _fly(down, 30.0)) >= -4.0 - 1e-9


@pytest.mark.fast
def test_route_flown_in_order_along_straight_legs_with_speed_changes() -> None:
    ac = _aircraft(heading_deg=0.0)
    route = [
        RoutePoint(east_m=0.0, north_m=2000.0, alt_msl_m=550.0, tag=1),
        RoutePoint(
            east_m=2000.0,
            north_m=2000.0,
            alt_msl_m=550.0,
            speeds=(SpeedCommand(kind=AIR, speed_mps=32.0),),
            tag=2,
        ),
        RoutePoint(
            east_m=2000.0,
            north_m=0.0,
            alt_msl_m=450.0,
            speeds=(SpeedCommand(kind=AIR, speed_mps=20.0),),
            tag=3,
        ),
    ]
    ac.fly_route(route)
    reached: list[int] = []
    worst_cross_track_leg2 = 0.0
    speed_on_leg2 = []
    for _ in range(4000):
        ac.step(0.1)
        reached += ac.reached_tags()
        s = ac.state
        if ac.route_index == 1 and s.east_m > 800:  # settled on leg 2 (north = 2000)
            worst_cross_track_leg2 = max(worst_cross_track_leg2, abs(s.north_m - 2000.0))
            if s.east_m > 1200:
                speed_on_leg2.append(s.airspeed_mps)
        if ac.guidance is Guidance.LOITER:
            break
    assert reached == [1, 2, 3]
    assert worst_cross_track_leg2 < 5.0  # a straight line, not a curve
    assert min(speed_on_leg2) == pytest.approx(32.0, abs=0.01)
    s = ac.state
    assert s.airspeed_mps == pytest.approx(20.0, abs=0.5)
    assert s.alt_msl_m == pytest.approx(450.0, abs=5.0)
    # After the last waypoint it loiters around it.
    _fly(ac, 120.0)
    s = ac.state
    assert math.hypot(s.east_m - 2000.0, s.north_m) < ac.limits.loiter_radius_m * 1.5


@pytest.mark.fast
def test_altitude_follows_the_leg_slope() -> None:
    ac = _aircraft()
    ac.fly_route([RoutePoint(east_m=0.0, north_m=4000.0, alt_msl_m=600.0)])  # 1.4 deg
    for s in _fly(ac, 150.0):
        if 500.0 < s.north_m < 3500.0:
            expected = 500.0 + 100.0 * s.north_m / 4000.0
            assert abs(s.alt_msl_m - expected) < 3.0


@pytest.mark.fast
def test_wind_crab_keeps_the_track_and_ground_speed_command() -> None:
    ac = _aircraft(wind_enu_mps=(8.0, 0.0, 0.0))  # 8 m/s from the west
    ac.set_speed(25.0, ground=True)
    ac.fly_route([RoutePoint(east_m=0.0, north_m=20000.0, alt_msl_m=500.0)])
    states = _fly(ac, 300.0)
    late = states[len(states) // 2 :]
    assert max(abs(s.east_m) for s in late) < 3.0
    assert all(s.ground_speed_mps == pytest.approx(25.0, abs=0.2) for s in late)
    assert late[-1].heading_deg > 300.0  # crabbed into the wind (pointing west of north)


@pytest.mark.fast
def test_set_route_index_flies_direct_and_reports_nothing_skipped() -> None:
    ac = _aircraft()
    route = [
        RoutePoint(east_m=0.0, north_m=3000.0, alt_msl_m=500.0, tag=10),
        RoutePoint(east_m=-3000.0, north_m=3000.0, alt_msl_m=500.0, tag=11),
    ]
    ac.fly_route(route)
    _fly(ac, 10.0)
    ac.set_route_index(1)
    reached = []
    for _ in range(3000):
        ac.step(0.1)
        reached += ac.reached_tags()
        if reached:
            break
    assert reached == [11]


@pytest.mark.fast
def test_on_ground_until_launched() -> None:
    state = AircraftState(
        time_s=0.0,
        east_m=0,
        north_m=0,
        alt_msl_m=400.0,
        heading_deg=0,
        airspeed_mps=0.0,
        on_ground=True,
    )
    ac = Aircraft(state)
    ac.fly_route([RoutePoint(east_m=0.0, north_m=3000.0, alt_msl_m=500.0)])
    _fly(ac, 10.0)
    assert ac.state.north_m == 0.0 and ac.state.ground_speed_mps == 0.0
    ac.launch()
    _fly(ac, 10.0)
    assert ac.state.north_m > 150.0 and ac.state.alt_msl_m > 405.0


@pytest.mark.fast
def test_bad_input_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="max_bank_deg"):
        AircraftLimits(max_bank_deg=95.0)
    with pytest.raises(ValueError, match="cruise_airspeed_mps"):
        AircraftLimits(cruise_airspeed_mps=50.0)
    ac = _aircraft()
    with pytest.raises(ValueError, match="dt"):
        ac.step(float("nan"))
    with pytest.raises(ValueError, match="at least one"):
        ac.fly_route([])
    with pytest.raises(ValueError, match="finite"):
        RoutePoint(east_m=float("inf"), north_m=0.0, alt_msl_m=0.0)


def test_step_is_cheap_enough_for_closed_loop_runs() -> None:
    ac = _aircraft()
    ac.fly_route(
        [
            RoutePoint(east_m=3000.0 * (i % 2), north_m=3000.0 * i, alt_msl_m=500.0)
            for i in range(1, 40)
        ]
    )
    t0 = time.process_time()  # CPU time: a loaded machine does not make it fail
    for _ in range(24000):  # 40 simulated minutes at 10 Hz
        ac.step(0.1)
    cpu = time.process_time() - t0
    assert cpu < 3.0, f"40 simulated minutes took {cpu:.2f} s of CPU"


def _profile(navigation: Navigation) -> list[AircraftState]:
    """Two 4 km legs north: 100 m up, then 100 m back down."""
    ac = _aircraft(navigation=navigation)
    ac.fly_route(
        [
            RoutePoint(east_m=0.0, north_m=4000.0, alt_msl_m=600.0, tag=1),
            RoutePoint(east_m=0.0, north_m=8000.0, alt_msl_m=500.0, tag=2),
        ]
    )
    return _fly(ac, 340.0)


def _alt_at(states: list[AircraftState], north_m: float) -> float:
    return next(s.alt_msl_m for s in states if s.north_m >= north_m)


def test_altitude_capture_on_the_first_leg_then_the_slope_px4() -> None:
    px4 = _profile(
        Navigation(altitude=AltitudeGuidance.CAPTURE_FIRST, climb_rate_mps=3.0, sink_rate_mps=2.0)
    )
    slope = _profile(Navigation())
    # The planner's (and ArduPlane's) slope: a quarter up at a quarter of the leg.
    assert _alt_at(slope, 1000.0) == pytest.approx(525.0, abs=3.0)
    assert _alt_at(slope, 6000.0) == pytest.approx(550.0, abs=3.0)
    # PX4: the first leg (flown from where the aircraft is) captures the altitude at
    # once, climbing at FW_T_CLMB_R_SP: 100 m in about 35 s, 0.9 km, not 4 km.
    climbs = [s.climb_mps for s in px4 if s.north_m < 4000.0]
    assert max(climbs) == pytest.approx(3.0, abs=1e-6)
    assert _alt_at(px4, 1000.0) > 590.0
    assert _alt_at(px4, 500.0) == pytest.approx(500.0 + 3.0 * 500.0 / 25.0, abs=8.0)
    # Waypoint to waypoint PX4 slopes too, down to the altitude by the acceptance
    # radius (30 m before the waypoint), never faster than FW_T_SINK_R_SP.
    assert _alt_at(px4, 6000.0) == pytest.approx(600.0 - 100.0 * 2000.0 / 3970.0, abs=1.5)
    assert min(s.climb_mps for s in px4) >= -2.0 - 1e-9


@pytest.mark.fast
def test_small_altitude_changes_are_captured_not_sloped_arduplane() -> None:
    ac = _aircraft(navigation=Navigation(slope_min_m=15.0))
    ac.fly_route([RoutePoint(east_m=0.0, north_m=4000.0, alt_msl_m=510.0)])  # under 15 m
    states = _fly(ac, 60.0)
    assert _alt_at(states, 1000.0) > 509.0  # at the new altitude long before the waypoint
    big = _aircraft(navigation=Navigation(slope_min_m=15.0))
    big.fly_route([RoutePoint(east_m=0.0, north_m=4000.0, alt_msl_m=540.0)])
    assert _alt_at(_fly(big, 60.0), 1000.0) == pytest.approx(510.0, abs=3.0)  # sloped


@pytest.mark.fast
def test_speed_commands_minimum_ground_speed_and_default() -> None:
    # A 10 m/s headwind (the air moves south) on a leg north.
    ac = _aircraft(wind_enu_mps=(0.0, -10.0, 0.0))
    ac.fly_route([RoutePoint(east_m=0.0, north_m=50000.0, alt_msl_m=500.0)])
    _fly(ac, 60.0)
    assert ac.state.airspeed_mps == pytest.approx(25.0, abs=0.1)  # the cruise airspeed
    assert ac.state.ground_speed_mps == pytest.approx(15.0, abs=0.2)
    # ArduPlane's ground-speed item: only a minimum; 20 m/s over the ground needs 30.
    ac.command_speed(SpeedCommand(kind=SpeedKind.MIN_GROUND, speed_mps=20.0))
    _fly(ac, 20.0)
    assert ac.state.ground_speed_mps == pytest.approx(20.0, abs=0.2)
    assert ac.state.airspeed_mps == pytest.approx(30.0, abs=0.2)
    ac.command_speed(SpeedCommand(kind=SpeedKind.MIN_GROUND, speed_mps=0.0))  # no minimum
    ac.command_speed(SpeedCommand(kind=SpeedKind.AIRSPEED, speed_mps=60.0))  # above max
    _fly(ac, 20.0)
    assert ac.state.airspeed_mps == pytest.approx(ac.limits.max_airspeed_mps, abs=0.01)
    ac.command_speed(SpeedCommand(kind=SpeedKind.DEFAULT))  # speed -2
    _fly(ac, 20.0)
    assert ac.state.airspeed_mps == pytest.approx(25.0, abs=0.01)
    assert ac.commanded_speed_mps == 25.0 and not ac.speed_is_ground
    with pytest.raises(ValueError, match="speed command"):
        SpeedCommand(kind=SpeedKind.AIRSPEED, speed_mps=-2.0)


@pytest.mark.fast
def test_continue_route_keeps_the_leg_in_progress() -> None:
    ac = _aircraft()
    old = RoutePoint(east_m=0.0, north_m=3000.0, alt_msl_m=500.0, tag=1)
    ac.fly_route([old, RoutePoint(east_m=3000.0, north_m=3000.0, alt_msl_m=500.0, tag=2)])
    _fly(ac, 20.0)
    new_next = RoutePoint(east_m=-3000.0, north_m=3000.0, alt_msl_m=500.0, tag=2)
    ac.continue_route([old, new_next], 0)  # a new mission: on to the loaded item first
    reached: list[int] = []
    for _ in range(4000):
        ac.step(0.1)
        reached += ac.reached_tags()
        if len(reached) == 2:
            break
    assert reached == [1, 2]
    assert ac.state.east_m < -2900.0  # then the new mission's next waypoint
