"""The predicted flight: PX4's altitude capture (a knee) against ArduPlane's slope, rate
limits carried across legs, speed items as each autopilot reads them, the wind triangle
in the leg times, and the horizon cut."""

from __future__ import annotations

import itertools
import math

import pytest

from sepassured.airframe import Airframe
from sepassured.flightpath import (
    RoutePoint,
    airspeed_in_force,
    predicted_nodes,
    route_ahead,
)
from sepassured.geo import Geodetic, PathFrame
from sepassured.model.missions import (
    MavCmd,
    MavFrame,
    Mission,
    MissionItem,
    Waypoint,
    waypoint_items,
)

pytestmark = pytest.mark.fast

ORIGIN = Geodetic(47.0, 8.0, 500.0)
FRAME = PathFrame.from_origin(47.0, 8.0, 500.0, 0.0)
SLOPE = Airframe(cruise_airspeed_mps=20.0, min_airspeed_mps=12.0, max_airspeed_mps=30.0,
                 max_climb_mps=4.0, max_sink_mps=2.0)  # fmt: skip
CAPTURE = Airframe(**{**{f: getattr(SLOPE, f) for f in SLOPE.__dataclass_fields__},
                      "vertical": "capture"})  # fmt: skip


def _at(north_m: float, alt_m: float) -> Geodetic:
    lat, lon, alt = FRAME.to_geodetic(0.0, north_m, alt_m)
    return Geodetic(float(lat), float(lon), float(alt))


def _route(*points: tuple[float, float], airspeed: float = 20.0) -> list[RoutePoint]:
    return [RoutePoint(_at(n, a), airspeed) for n, a in points]


def test_arduplane_slopes_px4_captures_at_its_climb_rate() -> None:
    # 2 km at 20 m/s: 100 s to climb 100 m (1 m/s, well inside the 4 m/s limit)
    route = _route((0.0, 500.0), (2000.0, 600.0))
    slope = predicted_nodes(FRAME, route, 0.0, 10_000, SLOPE)
    assert len(slope) == 2 and slope[-1].t_s == pytest.approx(100.0)
    assert slope[-1].z_m == pytest.approx(600.0)
    knee, end = predicted_nodes(FRAME, route, 0.0, 10_000, CAPTURE)[1:]
    assert knee.t_s == pytest.approx(25.0) and knee.z_m == pytest.approx(600.0)  # 100 m at 4
    assert knee.y_m == pytest.approx(500.0, abs=0.5)
    assert end.t_s == pytest.approx(100.0) and end.z_m == pytest.approx(600.0)


def test_px4_captures_only_the_first_leg_after_a_new_current_item() -> None:
    route = _route((0.0, 500.0), (2000.0, 600.0), (4000.0, 700.0))
    fresh = predicted_nodes(FRAME, route, 0.0, 10_000, CAPTURE)
    assert [round(n.z_m) for n in fresh] == [500, 600, 600, 700]  # knee, then a slope
    later = predicted_nodes(FRAME, route, 0.0, 10_000, CAPTURE, captured_first=False)
    assert [round(n.z_m) for n in later] == [500, 600, 700]  # mid-mission: sloped legs


def test_a_climb_too_steep_for_the_limit_is_carried_into_the_next_leg() -> None:
    # 200 m down over 20 s needs 10 m/s of sink; the limit is 2 m/s: 40 m on this leg
    route = _route((0.0, 700.0), (400.0, 500.0), (4400.0, 500.0))
    for airframe in (SLOPE, CAPTURE):
        nodes = predicted_nodes(FRAME, route, 0.0, 10_000, airframe)
        assert nodes[1].t_s == pytest.approx(20.0) and nodes[1].z_m == pytest.approx(660.0)
        # then on down at 2 m/s (80 s for the remaining 160 m), level after that
        assert nodes[-1].z_m == pytest.approx(500.0)
        assert max(abs(b.z_m - a.z_m) / (b.t_s - a.t_s)
                   for a, b in itertools.pairwise(nodes)) <= 2.0 + 1e-9  # fmt: skip


def test_wind_times_each_leg_at_its_ground_speed() -> None:
    route = _route((0.0, 500.0), (2000.0, 500.0))
    head = predicted_nodes(FRAME, route, 0.0, 10_000, SLOPE, wind_en_mps=(0.0, -8.0))
    tail = predicted_nodes(FRAME, route, 0.0, 10_000, SLOPE, wind_en_mps=(0.0, 8.0))
    assert head[-1].t_s == pytest.approx(2000.0 / 12.0)
    assert tail[-1].t_s == pytest.approx(2000.0 / 28.0)
    cross = predicted_nodes(FRAME, route, 0.0, 10_000, SLOPE, wind_en_mps=(12.0, 0.0))
    assert cross[-1].t_s == pytest.approx(2000.0 / 16.0)  # crabbing: sqrt(20^2 - 12^2)


def test_horizon_cut_keeps_the_profile() -> None:
    route = _route((0.0, 500.0), (2000.0, 600.0))
    cut = predicted_nodes(FRAME, route, 0.0, 1000.0, SLOPE)
    assert cut[-1].y_m == pytest.approx(1000.0, abs=0.5) and cut[-1].z_m == pytest.approx(550.0)
    cut = predicted_nodes(FRAME, route, 0.0, 1000.0, CAPTURE)
    assert cut[-1].z_m == pytest.approx(600.0)  # PX4 is there already


def _speed(param1: float, param2: float) -> MissionItem:
    return MissionItem(seq=0, command=MavCmd.DO_CHANGE_SPEED, frame=MavFrame.MISSION,
                       param1=param1, param2=param2, param3=-1.0)  # fmt: skip


def test_speed_items_as_each_autopilot_reads_them() -> None:
    wps = waypoint_items([Waypoint(lat_deg=47.01, lon_deg=8.0, alt_msl_m=500.0)] * 2)
    for p1, p2, ardupilot, px4 in (
        (0.0, 25.0, 25.0, 25.0),  # airspeed
        (1.0, 25.0, 20.0, 25.0),  # ground speed: a minimum on ArduPlane, cruise on PX4
        (0.0, 45.0, 20.0, 30.0),  # outside the limits: ignored by ArduPlane, clamped by PX4
        (0.0, -1.0, 20.0, 20.0),  # no change (ArduPlane), the default (PX4)
    ):
        mission = Mission.of([wps[0], _speed(p1, p2), wps[1]])
        assert airspeed_in_force(mission, 2, SLOPE, "ardupilot") == ardupilot
        assert airspeed_in_force(mission, 2, SLOPE, "px4") == px4
    unchanged = Mission.of([_speed(0.0, 25.0), wps[0], _speed(0.0, -1.0), wps[1]])
    assert airspeed_in_force(unchanged, 3, SLOPE, "ardupilot") == 25.0
    assert airspeed_in_force(unchanged, 3, SLOPE, "px4") == 20.0  # PX4: any value <= 0 resets
    back = Mission.of([_speed(0.0, 25.0), wps[0], _speed(0.0, -2.0), wps[1]])
    assert airspeed_in_force(back, 2, SLOPE, "px4") == 25.0
    assert airspeed_in_force(back, 3, SLOPE, "px4") == 20.0  # -2: the default again
    route = route_ahead(ORIGIN, back, 0, 400.0, SLOPE, "ardupilot")
    assert [p.airspeed_mps for p in route] == [20.0, 25.0, 20.0]
    assert not math.isnan(route[-1].position.alt_msl_m)


def test_commanded_airspeeds_stay_inside_the_limits_after_rounding() -> None:
    """ArduPlane ignores a DO_CHANGE_SPEED outside AIRSPEED_MIN..MAX: a quantized speed
    must not round out of the envelope."""
    from sepassured.splice import quantized_airspeed

    odd = Airframe(cruise_airspeed_mps=15.0, min_airspeed_mps=12.1, max_airspeed_mps=17.9,
                   max_climb_mps=4.0, max_sink_mps=2.0)  # fmt: skip
    assert quantized_airspeed(12.0, odd) == 12.25
    assert quantized_airspeed(18.4, odd) == 17.75
    assert quantized_airspeed(15.1, odd) == 15.0
