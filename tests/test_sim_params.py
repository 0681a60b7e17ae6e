"""The simulated autopilot's parameter table, pure: names, types, wire encodings."""

from __future__ import annotations

import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.model.missions import Flavour
from sepassured.sim.apconfig import SimAutopilotConfig
from sepassured.sim.params import ArduPlaneNames, ParamStore, param_specs

pytestmark = pytest.mark.fast


def _store(flavour: Flavour, names: ArduPlaneNames = "4.7") -> ParamStore:
    cfg = SimAutopilotConfig(flavour=flavour, arduplane_params=names)
    return ParamStore(cfg.flavour, param_specs(cfg.flavour, cfg.arduplane_params), cfg.tuning())


def test_arduplane_sends_every_value_as_a_float_and_truncates_integer_sets() -> None:
    store = _store("ardupilot")
    pv = store.read("WP_RADIUS", -1)
    assert pv is not None and pv.wire == 30.0 and pv.type == mav.MAV_PARAM_TYPE_INT16
    assert pv.index == 0xFFFF  # a read by name is answered with index -1
    cruise = store.read("AIRSPEED_CRUISE", -1)
    assert cruise is not None and cruise.type == mav.MAV_PARAM_TYPE_REAL32
    got = store.set("AIRSPEED_MIN", 12.9)
    assert got is not None and got.wire == 12.0 and store.tuning()["min_mps"] == 12.0  # a C cast
    assert store.set("NO_SUCH_PARAM", 1.0) is None and store.read("NO_SUCH_PARAM", -1) is None
    assert store.set("AIRSPEED_MAX", float("nan")) is None and store.get("AIRSPEED_MAX") == 35.0
    every = store.read_all()
    assert [p.index for p in every] == list(range(len(every))) and {p.count for p in every} == {
        len(every)
    }


def test_px4_sends_int32_bits_in_the_float() -> None:
    store = _store("px4")
    pv = store.read("MAV_SYS_ID", -1)
    assert pv is not None and pv.type == mav.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", pv.wire))[0] == 1  # bytewise, not 1.0
    seven = struct.unpack("<f", struct.pack("<i", 7))[0]
    assert store.set("NAV_TRAFF_AVOID", seven) is not None and store.get("NAV_TRAFF_AVOID") == 7.0
    climb = store.set("FW_T_CLMB_R_SP", 2.5)
    assert climb is not None and climb.wire == 2.5
    assert store.tuning()["climb_rate_mps"] == 2.5


@pytest.mark.parametrize(
    ("names", "name", "value"),
    [
        ("4.7", "MAV_SYSID", 1.0),
        ("4.5", "SYSID_THISMAV", 1.0),
        ("4.4", "TRIM_ARSPD_CM", 2500.0),
        ("4.4", "LIM_ROLL_CD", 3000.0),
    ],
)
def test_arduplane_name_sets(names: ArduPlaneNames, name: str, value: float) -> None:
    store = _store("ardupilot", names)
    assert store.get(name) == value
    assert store.tuning()["cruise_mps"] == 25.0 and store.tuning()["bank_deg"] == 30.0
