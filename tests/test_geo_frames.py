"""Frames: geodetic ⇄ path frame round trips, axes and velocity conversions."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pymap3d.vincenty
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sepassured.geo import Geodetic, PathFrame, displace, velocity_ned
from sepassured.model.plan import PlanRequest, Separation

lat = st.floats(-89.0, 89.0)
lon = st.floats(-180.0, 180.0)
alt = st.floats(-400.0, 15_000.0)
course = st.floats(0.0, 360.0)
offset = st.floats(-100_000.0, 100_000.0)


def _ecef_distance(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    pa = np.array(pymap3d.geodetic2ecef(*a))
    pb = np.array(pymap3d.geodetic2ecef(*b))
    return float(np.linalg.norm(pa - pb))


@settings(max_examples=300, deadline=None)
@given(lat, lon, alt, course, offset, offset, alt)
def test_geodetic_path_geodetic_round_trip_below_a_millimetre(
    lat0: float, lon0: float, alt0: float, c: float, de: float, dn: float, h: float
) -> None:
    frame = PathFrame.from_origin(lat0, lon0, alt0, c)
    # A point up to ~140 km away in any direction, at any altitude.
    plat, plon, _ = pymap3d.enu2geodetic(de, dn, 0.0, lat0, lon0, alt0)
    x, y, z = frame.to_path(plat, plon, h)
    assert z == h
    back = frame.to_geodetic(x, y, z)
    assert _ecef_distance((plat, plon, h), back) < 1e-3


@settings(max_examples=100, deadline=None)
@given(lat, lon, alt, course, st.floats(-50_000, 50_000), st.floats(-50_000, 50_000), alt)
def test_path_geodetic_path_round_trip(
    lat0: float, lon0: float, alt0: float, c: float, x: float, y: float, z: float
) -> None:
    frame = PathFrame.from_origin(lat0, lon0, alt0, c)
    got = frame.to_path(*frame.to_geodetic(x, y, z))
    assert math.dist(got, (x, y, z)) < 1e-3


@pytest.mark.fast
def test_round_trip_vectorised() -> None:
    frame = PathFrame.from_origin(47.4, 8.5, 430.0, 33.0)
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-60_000, 60_000, (2, 500))
    z = rng.uniform(0, 5000, 500)
    la, lo, al = frame.to_geodetic(x, y, z)
    assert la.shape == (500,)
    x2, y2, z2 = frame.to_path(la, lo, al)
    assert np.max(np.hypot(x2 - x, y2 - y)) < 1e-3
    assert np.array_equal(z2, z)


@pytest.mark.fast
def test_axes_course_north_and_east() -> None:
    north = PathFrame.from_origin(10.0, 20.0, 100.0, 0.0)
    x, y, _z = north.to_path(*pymap3d.enu2geodetic(0.0, 1000.0, 0.0, 10.0, 20.0, 100.0))
    # (x, y) are taken at the origin's altitude, so the tangent-plane point differs
    # from its vertical projection by ~1e-5 m at 1 km.
    assert abs(x) < 1e-3 and y == pytest.approx(1000.0, abs=1e-3)
    x, y, _ = north.to_path(*pymap3d.enu2geodetic(1000.0, 0.0, 0.0, 10.0, 20.0, 100.0))
    assert x == pytest.approx(1000.0, abs=1e-3) and abs(y) < 1e-3  # east is right of north
    east = PathFrame.from_origin(10.0, 20.0, 100.0, 90.0)
    x, y, _ = east.to_path(*pymap3d.enu2geodetic(0.0, -1000.0, 0.0, 10.0, 20.0, 100.0))
    assert x == pytest.approx(1000.0, abs=1e-3) and abs(y) < 1e-3  # south is right of east


@pytest.mark.fast
def test_z_is_altitude_msl_not_enu_up() -> None:
    frame = PathFrame.from_origin(45.0, 7.0, 1000.0, 0.0)
    far = pymap3d.enu2geodetic(0.0, 80_000.0, 0.0, 45.0, 7.0, 1000.0)  # ENU up 0, lower alt
    _x, y, z = frame.to_path(far[0], far[1], 1000.0)
    assert z == 1000.0 and y == pytest.approx(80_000, rel=1e-3)
    # Same lat/lon at two altitudes: same (x, y).
    a = frame.to_path(45.5, 7.3, 100.0)
    b = frame.to_path(45.5, 7.3, 9000.0)
    assert a[:2] == pytest.approx(b[:2], abs=1e-9)


@pytest.mark.fast
def test_from_waypoints_puts_end_on_plus_y_and_feeds_plan_request() -> None:
    start = Geodetic(-33.9, 151.2, 120.0)
    end = Geodetic(-33.7, 151.0, 300.0)
    frame = PathFrame.from_waypoints(start, end)
    x, y, z = frame.to_path(*end)
    assert abs(x) < 1e-6 and y == pytest.approx(frame.length_m) and z == 300.0
    assert frame.start_m == (0.0, 0.0, 120.0)
    assert frame.end_m == (0.0, frame.length_m, 300.0)
    req = PlanRequest(
        start_m=frame.start_m,
        end_m=frame.end_m,
        speed_mps=20.0,
        separation=Separation(horizontal_m=1000, vertical_m=150),
    )
    assert req.end_m[1] > 28_000
    back = frame.to_geodetic(*frame.end_m)
    assert _ecef_distance(end, back) < 1e-3


@pytest.mark.fast
def test_bad_frames_are_refused() -> None:
    with pytest.raises(ValueError, match="same horizontal point"):
        PathFrame.from_waypoints(Geodetic(1, 2, 3), Geodetic(1, 2, 300))
    with pytest.raises(ValueError, match="latitude"):
        PathFrame.from_origin(90.0, 0, 0, 0)
    with pytest.raises(ValueError, match="finite"):
        PathFrame.from_origin(float("nan"), 0, 0, 0)
    with pytest.raises(ValueError, match="without an end"):
        _ = PathFrame.from_origin(0, 0, 0, 0).end_m


@settings(max_examples=100, deadline=None)
@given(lat, lon, course, offset, offset, st.floats(0, 360), st.floats(0, 300), st.floats(-50, 50))
def test_velocity_round_trip_and_speed_kept(
    lat0: float, lon0: float, c: float, de: float, dn: float, hdg: float, gs: float, vs: float
) -> None:
    frame = PathFrame.from_origin(lat0, lon0, 0.0, c)
    plat, plon, _ = pymap3d.enu2geodetic(de, dn, 0.0, lat0, lon0, 0.0)
    v_n, v_e, v_d = velocity_ned(hdg, gs, vs)
    vx, vy, vz = frame.velocity_to_path(plat, plon, v_n, v_e, -v_d)
    assert math.hypot(vx, vy) == pytest.approx(gs, abs=1e-9)
    assert vz == vs
    n2, e2, d2 = frame.velocity_to_ned(plat, plon, vx, vy, vz)
    assert (n2, e2, d2) == pytest.approx((v_n, v_e, v_d), abs=1e-9)


@pytest.mark.fast
def test_velocity_along_course_at_origin_is_plus_y() -> None:
    frame = PathFrame.from_origin(52.0, 4.0, 0.0, 250.0)
    v_n, v_e, _ = velocity_ned(250.0, 30.0, 0.0)
    vx, vy, _vz = frame.velocity_to_path(52.0, 4.0, v_n, v_e, 0.0)
    assert vx == pytest.approx(0.0, abs=1e-9) and vy == pytest.approx(30.0)


@pytest.mark.fast
def test_velocity_matches_finite_difference_of_positions() -> None:
    """A point moved by dead reckoning lands where the path-frame velocity says."""
    frame = PathFrame.from_origin(60.0, 10.0, 200.0, 20.0)
    p = (60.3, 10.6, 500.0)
    v_n, v_e, v_d = velocity_ned(75.0, 60.0, 2.0)
    q = displace(*p, v_n * 1.0, v_e * 1.0, -v_d * 1.0)
    a, b = np.array(frame.to_path(*p)), np.array(frame.to_path(*q))
    v = np.array(frame.velocity_to_path(p[0], p[1], v_n, v_e, -v_d))
    assert np.linalg.norm((b - a) - v) < 0.05  # 60 m/s, < 5 cm mismatch over 1 s


@pytest.mark.fast
def test_displace_small_offsets() -> None:
    # North along the meridian: matches the geodesic.
    lat2, lon2, alt2 = displace(47.0, 8.0, 0.0, 2000.0, 0.0, 30.0)
    lat_ref, lon_ref = pymap3d.vincenty.vreckon(47.0, 8.0, 2000.0, 0.0)
    assert _ecef_distance((lat2, lon2, 0.0), (float(lat_ref), float(lon_ref), 0.0)) < 0.02
    assert alt2 == 30.0
    # East along the parallel (constant heading, as an aircraft dead-reckons).
    lat3, lon3, _ = displace(47.0, 8.0, 0.0, 0.0, -2000.0, 0.0)
    assert lat3 == 47.0
    assert _ecef_distance((47.0, 8.0, 0.0), (lat3, lon3, 0.0)) == pytest.approx(2000.0, abs=0.05)
    # Across the antimeridian longitude wraps.
    _, lon4, _ = displace(0.0, 179.9999, 0.0, 0.0, 1000.0, 0.0)
    assert -180.0 <= lon4 < -179.99
