"""Mission value objects (model.py, mission section) and the fake uploader."""

from __future__ import annotations

import asyncio
import json
import math

import pytest

from sepassured.errors import MissionError
from sepassured.mission import MissionUploader, from_mavsdk_item, to_mavsdk_item
from sepassured.model.missions import (
    Flavour,
    MavCmd,
    MavFrame,
    Mission,
    MissionItem,
    Waypoint,
    neutral_index,
    waypoint_items,
    wire_seq,
)
from sepassured.testing import FakeMissionUploader

pytestmark = pytest.mark.fast


def _wps() -> list[Waypoint]:
    return [
        Waypoint(lat_deg=47.0, lon_deg=8.0, alt_msl_m=500.0, speed_mps=25.0),
        Waypoint(lat_deg=47.01, lon_deg=8.0, alt_msl_m=520.0, speed_mps=25.0),
        Waypoint(
            lat_deg=47.02, lon_deg=8.01, alt_msl_m=540.0, speed_mps=28.0, acceptance_radius_m=15
        ),
        Waypoint(lat_deg=47.03, lon_deg=8.01, alt_msl_m=540.0),
    ]


def test_waypoint_items_are_global_int_amsl_with_speed_items_only_on_change() -> None:
    items = waypoint_items(_wps(), previous_speed_mps=20.0)
    kinds = [(i.command, i.frame) for i in items]
    assert kinds == [
        (MavCmd.DO_CHANGE_SPEED, MavFrame.MISSION),
        (MavCmd.NAV_WAYPOINT, MavFrame.GLOBAL_INT),
        (MavCmd.NAV_WAYPOINT, MavFrame.GLOBAL_INT),
        (MavCmd.DO_CHANGE_SPEED, MavFrame.MISSION),
        (MavCmd.NAV_WAYPOINT, MavFrame.GLOBAL_INT),
        (MavCmd.NAV_WAYPOINT, MavFrame.GLOBAL_INT),
    ]
    assert [i.seq for i in items] == list(range(6))
    assert (items[0].param1, items[0].param2, items[0].param3) == (1.0, 25.0, -1.0)  # ground
    assert items[3].param2 == 28.0
    assert items[4].param2 == 15.0  # acceptance radius
    assert [i.alt_msl_m() for i in items if i.has_position] == [500.0, 520.0, 540.0, 540.0]
    air = waypoint_items(_wps()[:1], speed_type="air")
    assert air[0].param1 == 0.0
    # No speed change needed: no speed item.
    assert len(waypoint_items(_wps()[:2], previous_speed_mps=25.0)) == 2


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_wire_view_has_exactly_one_current_item_and_round_trips(flavour: Flavour) -> None:
    home = MissionItem(seq=0, command=16, frame=0, lat_deg=47.0, lon_deg=8.0, alt_m=400.0)
    mission = Mission.of(waypoint_items(_wps()), home=home if flavour == "ardupilot" else None)
    wire = mission.to_wire(flavour, 2)
    assert [i.seq for i in wire] == list(range(len(wire)))
    assert sum(i.current for i in wire) == 1
    cur = next(i for i in wire if i.current)
    assert cur.seq == wire_seq(2, flavour)
    assert neutral_index(cur.seq, flavour) == 2
    if flavour == "ardupilot":
        assert len(wire) == len(mission.items) + 1 and wire[0].alt_m == 400.0
        assert neutral_index(0, flavour) is None
    back = Mission.from_wire(wire, flavour)
    assert back.items == mission.items
    assert back.home == mission.home


def test_ardupilot_without_a_known_home_gets_a_placeholder() -> None:
    mission = Mission.of(waypoint_items(_wps()))
    wire = mission.to_wire("ardupilot", None)
    assert wire[0].frame == MavFrame.GLOBAL and (wire[0].lat_deg, wire[0].lon_deg) == (47.0, 8.0)
    assert not any(i.current for i in wire)


def test_relative_altitudes_need_the_home_altitude() -> None:
    item = MissionItem(seq=1, command=16, frame=MavFrame.GLOBAL_RELATIVE_ALT_INT, alt_m=100.0)
    assert item.alt_msl_m(400.0) == 500.0
    with pytest.raises(ValueError, match="relative to home"):
        item.alt_msl_m()
    terrain = MissionItem(seq=1, command=16, frame=MavFrame.GLOBAL_TERRAIN_ALT_INT, alt_m=100.0)
    with pytest.raises(ValueError, match="no altitude above mean sea level"):
        terrain.alt_msl_m(400.0)


def test_items_survive_json_and_mavsdk_conversion() -> None:
    item = MissionItem(
        seq=3,
        command=16,
        frame=5,
        current=True,
        param4=math.nan,
        lat_deg=47.1234567,
        lon_deg=-122.7654321,
        alt_m=512.25,
    )
    data = json.loads(json.dumps(item.as_dict()))
    assert data["param4"] is None
    back = MissionItem.from_dict(data)
    assert math.isnan(back.param4)
    assert back.with_seq(3, current=True).lat_deg == item.lat_deg
    raw = to_mavsdk_item(item)
    assert (raw.x, raw.y) == (471234567, -1227654321)
    again = from_mavsdk_item(raw)
    assert (again.lat_deg, again.lon_deg, again.alt_m, again.current) == (
        47.1234567,
        -122.7654321,
        512.25,
        True,
    )


def test_bad_items_are_clear_errors() -> None:
    with pytest.raises(ValueError, match="lat_deg: expected a number between -90 and 90, got 91"):
        MissionItem(seq=0, command=16, lat_deg=91.0)
    with pytest.raises(ValueError, match="finite"):
        MissionItem(seq=0, command=16, alt_m=math.inf)
    with pytest.raises(ValueError, match="seq"):
        MissionItem(seq=-1, command=16)
    with pytest.raises(ValueError, match=r"state\.json\.seq: expected an integer"):
        MissionItem.from_dict({"seq": "one", "command": 16}, source="state.json")
    with pytest.raises(ValueError, match="unknown keys"):
        MissionItem.from_dict({"seq": 0, "command": 16, "speed": 3}, source="state.json")
    with pytest.raises(ValueError, match="item 1 has seq 2"):
        Mission(items=(MissionItem(seq=0, command=16), MissionItem(seq=2, command=16)))
    with pytest.raises(ValueError, match="current index 9"):
        Mission.of(waypoint_items(_wps())).to_wire("px4", 9)
    with pytest.raises(ValueError, match="speed"):
        Waypoint(lat_deg=0, lon_deg=0, alt_msl_m=0, speed_mps=-1)
    with pytest.raises(MissionError, match="item 7"):

        class Raw:
            seq, frame, command, current, autocontinue = 7, 5, 16, 0, 1
            param1 = param2 = param3 = param4 = 0.0
            x, y, z, mission_type = 950000000, 0, 0.0, 0

        from_mavsdk_item(Raw())


def test_fake_uploader_behaves_like_the_adapter() -> None:
    async def main() -> None:
        operator = Mission.of(waypoint_items(_wps()[:2]))
        fake = FakeMissionUploader("ardupilot", operator)
        uploader: MissionUploader = fake  # it satisfies the Protocol
        with pytest.raises(MissionError, match="not connected"):
            await uploader.download()
        await uploader.connect()
        assert await uploader.download() == operator
        avoid = Mission.of(waypoint_items(_wps()))
        report = await uploader.upload(avoid, 1)
        assert report.current_seq == 2 and report.wire_count == len(avoid.items) + 1
        assert fake.uploads == [(avoid, 1)] and await uploader.current_index() == 1
        fake.refuse_next = 1
        with pytest.raises(MissionError, match="keeps its previous mission"):
            await uploader.upload(operator, 0)
        assert fake.mission == avoid and fake.refused == [operator]
        await uploader.set_current(3)
        assert await uploader.current_index() == 3
        with pytest.raises(MissionError):
            await uploader.set_current(99)
        with pytest.raises(MissionError, match="empty"):
            await uploader.upload(Mission(), 0)
        await uploader.close()
        assert fake.calls[:3] == ["download", "connect", "download"] and not fake.connected

    asyncio.run(main())
