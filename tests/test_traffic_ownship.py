"""Ownship validity: fix, home and freshness; a reason until then."""

from __future__ import annotations

import pytest

from sepassured.mavlink.codec import MavCodec
from sepassured.model.events import GlobalPosition, GnssFix, Heartbeat, HomePosition, StatusText
from sepassured.model.tracks import OwnshipConfig
from sepassured.ownship import OwnshipTracker

pytestmark = pytest.mark.fast


def pos(lat: float = 47.0, lon: float = 8.0, sysid: int = 1) -> GlobalPosition:
    return GlobalPosition(
        system_id=sysid,
        component_id=1,
        time_boot_ms=1000,
        lat_deg=lat,
        lon_deg=lon,
        alt_msl_m=650.0,
        relative_alt_m=150.0,
        velocity_ned_mps=(10.0, 1.0, -0.5),
        heading_deg=5.0,
    )


def fix(fix_type: int = 3) -> GnssFix:
    return GnssFix(
        system_id=1,
        component_id=1,
        fix_type=fix_type,
        satellites_visible=12,
        lat_deg=47.0,
        lon_deg=8.0,
        alt_msl_m=650.0,
        eph=0.8,
        epv=1.2,
        ground_speed_mps=10.0,
        course_deg=5.0,
    )


HOME = HomePosition(system_id=1, component_id=1, lat_deg=47.0, lon_deg=8.0, alt_msl_m=500.0)


def test_reasons_in_order_until_valid() -> None:
    own = OwnshipTracker(system_id=1)
    snap = own.snapshot(0.0)
    assert not snap.ok and "GPS_RAW_INT" in snap.reason
    own.update(pos(0.0, 0.0), 0.0)  # SITL before its fix: position at 0°, 0°
    own.update(fix(1), 0.0)
    assert "fix type 1 (NO_FIX)" in own.snapshot(0.1).reason
    own.update(fix(3), 0.2)
    assert own.snapshot(0.2).reason == "no HOME_POSITION yet"
    own.update(HOME, 0.3)
    assert "0°, 0°" in own.snapshot(0.3).reason
    own.update(pos(), 0.4)
    snap = own.snapshot(0.5)
    assert snap.ok and snap.reason == ""
    st = snap.state
    assert st is not None
    assert (st.lat_deg, st.lon_deg, st.alt_msl_m, st.time_s) == (47.0, 8.0, 650.0, 0.4)
    assert st.home == HOME and st.fix_type == 3 and st.armed is None
    assert st.velocity_ned_mps == (10.0, 1.0, -0.5)


def test_freshness_timeouts() -> None:
    own = OwnshipTracker(OwnshipConfig(position_timeout_s=1.0, fix_timeout_s=3.0))
    own.update(fix(), 0.0)
    own.update(HOME, 0.0)
    own.update(pos(), 0.0)
    assert own.snapshot(0.9).ok
    assert "position (GLOBAL_POSITION_INT) is 1.5 s old" in own.snapshot(1.5).reason
    own.update(pos(), 2.9)
    assert own.snapshot(3.0).ok
    assert "GNSS fix report is 3.5 s old" in own.snapshot(3.5).reason


def test_other_systems_and_other_messages_are_ignored() -> None:
    own = OwnshipTracker(system_id=1)
    assert not own.update(pos(sysid=2), 0.0)
    assert not own.update(StatusText(system_id=1, severity=6, text="hi"), 0.0)
    gcs = Heartbeat(
        system_id=1,
        component_id=190,
        vehicle_type=6,
        autopilot=8,
        base_mode=0,
        custom_mode=0,
        system_status=0,
    )
    assert not own.update(gcs, 0.0)
    ap = Heartbeat(
        system_id=1,
        component_id=1,
        vehicle_type=1,
        autopilot=3,
        base_mode=128 | 1,
        custom_mode=10,
        system_status=4,
    )
    assert own.update(ap, 0.0) and own.armed is True


def test_through_real_bytes() -> None:
    ap, me = MavCodec(system_id=1, component_id=1), MavCodec()
    own = OwnshipTracker(system_id=1)
    wire = ap.encode(fix()) + ap.encode(HOME) + ap.encode(pos())
    for ev in me.feed(wire):
        own.update(ev, 10.0)
    snap = own.snapshot(10.5)
    assert snap.ok and snap.state is not None
    assert abs(snap.state.lat_deg - 47.0) < 1e-7 and snap.state.home.alt_msl_m == 500.0
