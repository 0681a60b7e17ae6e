"""The airspeed the autopilot holds against the one it is told (Vehicle.airspeed_ratio),
from HEARTBEAT and VFR_HUD as the autopilots send them.

PX4's SIH plane at full throttle holds 13.7 m/s against its FW_AIRSPD_TRIM of 15: the
node times must follow 13.7 from the first replan, also when the daemon starts (or
restarts) while the plane is already on its leg (PX4 SIH: a conflict 2 s after the start
was planned at 15 m/s, and the plane was 274 m behind its node times 150 s later).
"""

from __future__ import annotations

import dataclasses

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.mavlink.modes import FlightMode, custom_mode
from sepassured.model.events import (
    GlobalPosition,
    GnssFix,
    Heartbeat,
    HomePosition,
    VfrHud,
    WindEstimate,
)
from sepassured.model.tracks import OwnshipConfig
from sepassured.sim import telemetry
from sepassured.sim.aircraft import Aircraft, AircraftLimits, AircraftState
from sepassured.vehicle import SPEED_SETTLE_S, START_SETTLE_S, Vehicle

TRIM_MPS = 15.0
HELD_MPS = 13.7


def _heartbeat(mode: FlightMode) -> Heartbeat:
    return Heartbeat(
        system_id=1,
        component_id=1,
        vehicle_type=mav.MAV_TYPE_FIXED_WING,
        autopilot=mav.MAV_AUTOPILOT_PX4,
        base_mode=mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_SAFETY_ARMED,
        custom_mode=custom_mode("px4", mode),
        system_status=mav.MAV_STATE_ACTIVE,
    )


def _fly(
    vehicle: Vehicle, mode: FlightMode, t0_s: float, t1_s: float, airspeed_mps: float
) -> list[tuple[float, float]]:
    """HEARTBEAT at 1 Hz and VFR_HUD at 4 Hz from t0 to t1; the ratio at each VFR_HUD."""
    out = []
    t = t0_s
    while t < t1_s:
        if abs(t - round(t)) < 1e-9:
            vehicle.update(_heartbeat(mode), t)
        vehicle.update(
            VfrHud(system_id=1, component_id=1, airspeed_mps=airspeed_mps, groundspeed_mps=0.0), t
        )
        out.append((t, vehicle.airspeed_ratio(TRIM_MPS, t)))
        t += 0.25
    return out


def test_a_daemon_started_on_the_leg_times_nodes_at_the_held_airspeed_at_once() -> None:
    vehicle = Vehicle(OwnshipConfig(), system_id=1)
    ratios = _fly(vehicle, FlightMode.AUTO, 0.0, 10.0, HELD_MPS)
    # After START_SETTLE_S of VFR_HUD, not SPEED_SETTLE_S: the command stood before.
    early = [r for t, r in ratios if t < START_SETTLE_S]
    later = [r for t, r in ratios if t >= START_SETTLE_S + 0.25]
    assert early and all(r == 1.0 for r in early)
    assert later and all(r == pytest.approx(HELD_MPS / TRIM_MPS) for r in later)


def test_a_new_command_or_a_new_entry_into_the_mission_waits_for_the_aircraft() -> None:
    vehicle = Vehicle(OwnshipConfig(), system_id=1)
    # Started on the ground, out of the mission mode: the entry into it is a change ...
    _fly(vehicle, FlightMode.LOITER, 0.0, 5.0, HELD_MPS)
    ratios = _fly(vehicle, FlightMode.AUTO, 5.0, 40.0, HELD_MPS)
    unsettled = [r for t, r in ratios if t < 5.0 + SPEED_SETTLE_S - 0.25]
    settled = [r for t, r in ratios if t >= 5.0 + SPEED_SETTLE_S + 0.25]
    assert unsettled and all(r == 1.0 for r in unsettled)
    assert settled and all(r == pytest.approx(HELD_MPS / TRIM_MPS) for r in settled)
    # ... and so is a new command after it, until it has stood SPEED_SETTLE_S: a slower
    # one is taken as told, a faster one is held at the thrust limit seen (13.7 m/s)
    t = 40.0
    vehicle.update(_heartbeat(FlightMode.AUTO), t)
    assert vehicle.airspeed_ratio(12.0, t) == 1.0
    assert vehicle.airspeed_ratio(18.0, t + 1.0) == pytest.approx(HELD_MPS / 18.0)
    assert vehicle.airspeed_ratio(18.0, t + SPEED_SETTLE_S - 1.0) == pytest.approx(HELD_MPS / 18.0)
    # an aircraft that was never short of its command: 1 until the new one has stood
    free = Vehicle(OwnshipConfig(), system_id=1)
    _fly(free, FlightMode.LOITER, 0.0, 5.0, TRIM_MPS)
    _fly(free, FlightMode.AUTO, 5.0, 40.0, TRIM_MPS)
    free.update(_heartbeat(FlightMode.AUTO), t)
    assert free.airspeed_ratio(18.0, t + 1.0) == 1.0


def test_started_in_the_mission_mode_but_then_left_it_the_start_rule_is_spent() -> None:
    vehicle = Vehicle(OwnshipConfig(), system_id=1)
    _fly(vehicle, FlightMode.AUTO, 0.0, 1.0, HELD_MPS)  # not yet measured long enough
    _fly(vehicle, FlightMode.LOITER, 1.0, 3.0, HELD_MPS)
    ratios = _fly(vehicle, FlightMode.AUTO, 3.0, 10.0, HELD_MPS)
    assert all(r == 1.0 for _t, r in ratios)


@pytest.mark.parametrize("wind_after_s", [0.0, 1.0, 1.75])
def test_the_airspeed_held_is_the_ground_velocity_less_the_wind_the_nodes_use(
    wind_after_s: float,
) -> None:
    # ArduPlane SITL in still air at 700 m: VFR_HUD says 22.0 m/s (an equivalent
    # airspeed, AIRSPEED_CRUISE), the plane makes 23.5 m/s over the ground, and its WIND
    # estimate puts 0.9 m/s of that down to a tailwind. Node times at 22 + 0.9 ran 97 m
    # behind in 117 s; at ratio x 22 + 0.9 with the ratio from the ground velocity less
    # the wind, they run on time.
    cruise, ground_north, wind_north = 22.0, 23.5, 0.9
    vehicle = Vehicle(OwnshipConfig(), system_id=1)
    fix = GnssFix(
        system_id=1,
        component_id=1,
        fix_type=3,
        satellites_visible=10,
        lat_deg=-35.36,
        lon_deg=149.16,
        alt_msl_m=704.0,
        eph=1.0,
        epv=1.0,
        ground_speed_mps=ground_north,
        course_deg=0.0,
    )
    t = 0.0
    vehicle.update(HomePosition(system_id=1, component_id=1, lat_deg=-35.36, lon_deg=149.16,
                                alt_msl_m=584.0), t)  # fmt: skip
    # The first WIND may come a second after the start (it is sent at 1 Hz): what was
    # measured against the wind derived from VFR_HUD until then does not count, and the
    # ratio is right from the next VFR_HUD on once START_SETTLE_S have passed since the
    # first (the first upload came 2-3 s after start; on PX4 SITL, waiting another
    # START_SETTLE_S after its first WIND_COV timed the first avoidance at ratio 1: 273 m)
    until_s = max(wind_after_s + 0.5, START_SETTLE_S + 0.25)
    while t < until_s:
        vehicle.update(fix, t)
        vehicle.update(
            GlobalPosition(
                system_id=1,
                component_id=1,
                time_boot_ms=int(1000 * (100.0 + t)),
                lat_deg=-35.36,
                lon_deg=149.16,
                alt_msl_m=704.0,
                relative_alt_m=120.0,
                velocity_ned_mps=(ground_north, 0.0, 0.0),
                heading_deg=0.0,
            ),
            t,
        )
        if t >= wind_after_s:
            vehicle.update(WindEstimate(system_id=1, component_id=1,
                                        wind_ned_mps=(wind_north, 0.0, 0.0)), t)  # fmt: skip
        vehicle.update(_heartbeat(FlightMode.AUTO), t)
        vehicle.update(
            VfrHud(system_id=1, component_id=1, airspeed_mps=cruise, groundspeed_mps=ground_north),
            t,
        )
        t += 0.25
    ratio = vehicle.airspeed_ratio(cruise, t)
    assert ratio == pytest.approx((ground_north - wind_north) / cruise, rel=1e-3)
    assert cruise * ratio + wind_north == pytest.approx(ground_north)


@pytest.mark.parametrize(
    ("case", "limits"),
    [
        # PX4's SIH plane: trim 15 m/s, full throttle gives 13.7
        ("px4-sih", AircraftLimits(cruise_airspeed_mps=15.0, min_airspeed_mps=10.0,
                                   max_airspeed_mps=20.0, thrust_airspeed_mps=13.7)),
        # ArduPlane SITL at 704 m: told and reporting 22.0, it flies 23.5 through the air
        ("arduplane-sitl", AircraftLimits(cruise_airspeed_mps=22.0, min_airspeed_mps=10.0,
                                          max_airspeed_mps=30.0, eas2tas=1.068)),
    ],
)  # fmt: skip
def test_fed_the_sim_autopilots_telemetry_the_node_speed_is_the_speed_flown(
    case: str, limits: AircraftLimits
) -> None:
    wind_enu = (0.0, 2.0, 0.0)  # a 2 m/s tailwind on the northbound leg
    start = AircraftState(time_s=0.0, east_m=0.0, north_m=0.0, alt_msl_m=704.0,
                          heading_deg=0.0, airspeed_mps=limits.cruise_airspeed_mps)  # fmt: skip
    ac = Aircraft(start, limits, wind_enu_mps=wind_enu)
    ac.hold_heading(0.0, 704.0)
    vehicle = Vehicle(OwnshipConfig(), system_id=1)
    home = telemetry.home(-35.36, 149.16, 584.0)
    vehicle.update(dataclasses.replace(home, system_id=1, component_id=1), 0.0)
    t = 0.0
    while t < 60.0:
        ac.step(0.25)
        t += 0.25
        s = ac.state
        for event in (
            telemetry.heartbeat("px4", FlightMode.AUTO, True),
            telemetry.gps(s, -35.36, 149.16),
            telemetry.position(s, -35.36, 149.16, 584.0, int(1000 * t)),
            telemetry.wind("px4", wind_enu),
            telemetry.vfr_hud(s, True, limits.eas2tas),
        ):
            # as the codec stamps them: from the autopilot, system 1 component 1
            vehicle.update(dataclasses.replace(event, system_id=1, component_id=1), t)
    s = ac.state
    hud = telemetry.vfr_hud(s, True, limits.eas2tas)
    ratio = vehicle.airspeed_ratio(limits.cruise_airspeed_mps, t)
    # the ground speed the node times assume: the command x the ratio, plus the wind
    assert limits.cruise_airspeed_mps * ratio + wind_enu[1] == pytest.approx(
        s.ground_north_mps, rel=0.005
    )
    # ... which neither the trim (PX4) nor VFR_HUD's airspeed (ArduPlane) gives
    naive = limits.cruise_airspeed_mps if case == "px4-sih" else hud.airspeed_mps
    assert abs(naive + wind_enu[1] - s.ground_north_mps) > 1.0
