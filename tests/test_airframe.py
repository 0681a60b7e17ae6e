"""The airframe from the autopilot's parameters (both flavours, old and new names), the
configured fallbacks, and the wind triangle."""

from __future__ import annotations

import math

import pytest

from sepassured.airframe import (
    AirframeConfig,
    airframe_for,
    airspeed_for_mps,
    ground_speed_mps,
    parameter_names,
)

pytestmark = pytest.mark.fast

CONFIG = AirframeConfig(cruise_airspeed_mps=15.0, min_airspeed_mps=10.0, max_airspeed_mps=25.0)


def test_arduplane_parameters_new_and_old_names() -> None:
    params = {"AIRSPEED_CRUISE": 22.0, "AIRSPEED_MIN": 12.0, "AIRSPEED_MAX": 28.0,
              "TECS_CLMB_MAX": 4.0}  # fmt: skip
    new = airframe_for("ardupilot", CONFIG, params)
    assert (new.cruise_airspeed_mps, new.min_airspeed_mps, new.max_airspeed_mps) == (22, 12, 28)
    assert new.max_climb_mps == 4.0 and new.max_sink_mps == 5.0  # the sink from the config
    assert new.vertical == "slope" and "AIRSPEED_CRUISE" in new.source
    old = airframe_for("ardupilot", CONFIG, {"TRIM_ARSPD_CM": 1800.0, "ARSPD_FBW_MIN": 9.0})
    assert old.cruise_airspeed_mps == pytest.approx(18.0) and old.min_airspeed_mps == 9.0
    assert {"AIRSPEED_CRUISE", "TRIM_ARSPD_CM", "TECS_SINK_MAX"} <= set(
        parameter_names("ardupilot")
    )


def test_px4_parameters_and_its_altitude_capture() -> None:
    px4 = airframe_for("px4", CONFIG, {"FW_AIRSPD_TRIM": 15.0, "FW_AIRSPD_MIN": 10.0,
                                       "FW_AIRSPD_MAX": 20.0, "FW_T_CLMB_R_SP": 3.0,
                                       "FW_T_CLMB_MAX": 5.0, "FW_T_SINK_MAX": 5.0})  # fmt: skip
    assert px4.vertical == "capture"
    assert px4.max_climb_mps == 3.0  # the auto-mode rate setpoint wins over the maximum
    assert px4.max_sink_mps == 5.0  # no FW_T_SINK_R_SP: the older parameter


def test_missing_or_implausible_parameters_fall_back_to_the_config() -> None:
    assert airframe_for("px4", CONFIG).source == "config"
    bad = airframe_for("px4", CONFIG, {"FW_AIRSPD_TRIM": math.nan, "FW_AIRSPD_MIN": -1.0,
                                       "FW_AIRSPD_MAX": 8.0})  # fmt: skip
    # max 8 < the configured min 10: an inconsistent envelope is not used
    assert (bad.min_airspeed_mps, bad.max_airspeed_mps) == (10.0, 25.0)
    cruise = airframe_for("px4", CONFIG, {"FW_AIRSPD_TRIM": 40.0})
    assert cruise.cruise_airspeed_mps == 25.0  # clamped into the envelope


def test_config_refuses_an_inconsistent_envelope() -> None:
    with pytest.raises(ValueError, match="min_airspeed <= cruise_airspeed <= max_airspeed"):
        AirframeConfig(cruise_airspeed_mps=30.0)


def test_wind_triangle() -> None:
    north = 0.0
    assert ground_speed_mps(15.0, north, (0.0, 5.0)) == pytest.approx(20.0)  # tail wind
    assert ground_speed_mps(15.0, north, (0.0, -5.0)) == pytest.approx(10.0)  # head wind
    # 9 m/s across: crab, sqrt(15^2 - 9^2) = 12 along the course
    assert ground_speed_mps(15.0, north, (9.0, 0.0)) == pytest.approx(12.0)
    assert ground_speed_mps(15.0, north, (16.0, 0.0)) == 0.0  # cannot hold the course
    # and back: the airspeed that gives 12 m/s north in 9 m/s from the west
    assert airspeed_for_mps((0.0, 12.0), (9.0, 0.0)) == pytest.approx(15.0)
