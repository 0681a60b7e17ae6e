"""``sitl-eval --probe``'s observations from a recording (pure): settled airspeeds per
step, and whether a climbing leg was flown as a slope or as a capture."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sepassured.geo import PathFrame
from sepassured.model.events import GlobalPosition, MissionCurrent, VfrHud, WindEstimate
from sepassured.sitleval.probe import probe_report
from sepassured.sitleval.recording import Recording

pytestmark = pytest.mark.fast

LAT, LON, COURSE = 47.4, 8.5, 0.0
PX4 = {
    "FW_AIRSPD_TRIM": 15.0,
    "FW_AIRSPD_MIN": 10.0,
    "FW_AIRSPD_MAX": 20.0,
    "FW_T_CLMB_R_SP": 3.0,
    "FW_T_SINK_R_SP": 2.0,
}


def _climb(kind: str, speed: float = 13.0) -> tuple[tuple[float, GlobalPosition], ...]:
    """A 2 km climbing leg from y = 700 m, 60 m up: sloped, or captured at 3 m/s."""
    frame = PathFrame.from_origin(LAT, LON, 0.0, COURSE)
    out = []
    for t in np.arange(0.0, 230.0, 0.5):
        y = speed * t
        s = min(max((y - 700.0) / 2000.0, 0.0), 1.0)
        if kind == "slope":
            z = 120.0 + 60.0 * s
        else:
            since = max(t - 700.0 / speed, 0.0) if y >= 700.0 else 0.0
            z = 120.0 + min(3.0 * since, 60.0)
        lat, lon, _ = frame.to_geodetic(0.0, y, z)
        out.append(
            (
                1000.0 + float(t),
                GlobalPosition(
                    system_id=1,
                    time_boot_ms=int(t * 1000),
                    lat_deg=float(lat),
                    lon_deg=float(lon),
                    alt_msl_m=z,
                    relative_alt_m=z,
                    velocity_ned_mps=(speed, 0.0, 0.0),
                    heading_deg=0.0,
                ),
            )
        )
    return tuple(out)


def _recording(kind: str) -> Recording:
    steps = (
        {"step": "baseline", "from": 900.0, "to": 930.0},
        {
            "step": "command airspeed",
            "from": 930.0,
            "to": 960.0,
            "speed_type": 0,
            "speed_mps": 19.0,
            "result": 0,
            "sent": "command",
        },
        {
            "step": "mission: airspeed item, then a climbing leg",
            "from": 1000.0,
            "to": 1230.0,
            "sent": "mission item",
            "opaque_id": 77,
            "current_after_upload": 0,
            "climb_leg": {
                "from_m": 700.0,
                "to_m": 2700.0,
                "alt_from_m": 120.0,
                "alt_to_m": 180.0,
                "frame": [LAT, LON, COURSE],
            },
        },
    )
    vfr = tuple(
        (
            float(t),
            VfrHud(
                system_id=1,
                airspeed_mps=13.5 if t <= 930 else 18.6,
                groundspeed_mps=13.4 if t <= 930 else 18.5,
            ),
        )
        for t in range(900, 1230)
    )
    return Recording(
        flavour="px4",
        sitl="test",
        scenario_path="",
        params=PX4,
        positions=_climb(kind),
        vfr_hud=vfr,
        wind_estimates=(
            (950.0, WindEstimate(system_id=1, wind_ned_mps=(0.1, 0.0, 0.0), source="WIND_COV")),
        ),
        mission_current=((1001.0, MissionCurrent(system_id=1, seq=0, total=4, mission_id=77)),),
        phases={"probe over": 1230.0},
        probe_steps=steps,
    )


def test_a_descending_leg_is_told_apart_too() -> None:
    rec = _recording("slope")
    flipped = tuple(
        (t, dataclasses.replace(p, alt_msl_m=300.0 - p.alt_msl_m)) for t, p in rec.positions
    )
    steps = list(rec.probe_steps)
    steps[2] = {
        **steps[2],
        "climb_leg": {**steps[2]["climb_leg"], "alt_from_m": 180.0, "alt_to_m": 120.0},
    }
    doc = probe_report(dataclasses.replace(rec, positions=flipped, probe_steps=tuple(steps)))
    climb = doc["steps"][2]["climb"]
    assert climb["flies"] == "slope" and climb["max_off_slope_m"] < 1.0


@pytest.mark.parametrize("kind", ["slope", "capture"])
def test_the_climbing_leg_is_told_apart(kind: str) -> None:
    doc = probe_report(_recording(kind))
    climb = doc["steps"][2]["climb"]
    assert climb["flies"] == kind
    if kind == "capture":
        assert climb["max_off_capture_m"] < 1.0
        # 60 m at 3 m/s is 20 s, 260 m of a 13 m/s flight: within 5 m after ~195 m
        assert climb["target_within_5_m_after_m"] == pytest.approx(13.0 * 55.0 / 3.0, abs=15)
    else:
        assert climb["max_off_slope_m"] < 1.0
        assert climb["target_within_5_m_after_m"] == pytest.approx(2000.0 * 55.0 / 60.0, abs=15)


def test_settled_speeds_and_what_the_autopilot_said() -> None:
    doc = probe_report(_recording("slope"))
    base, command, upload = doc["steps"]
    assert base["airspeed_mps"] == pytest.approx(13.5) and base["from"] == 0.0
    assert command["airspeed_mps"] == pytest.approx(18.6) and command["speed_mps"] == 19.0
    assert upload["opaque_id"] == 77 and "climb_leg" not in upload
    assert doc["wind_messages"] == ["WIND_COV"] and doc["cruise_airspeed_mps"] == 15.0
    assert doc["mission_current"][0]["mission_id"] == 77
    assert doc["finished"] is True
