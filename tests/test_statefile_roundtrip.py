"""The state file: the operator's mission survives restarts, is written atomically, and a
bad file is reported (file, key, problem) and moved aside, never overwritten."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest

from sepassured.errors import InputError
from sepassured.model.missions import (
    MavCmd,
    MavFrame,
    Mission,
    MissionItem,
    Waypoint,
    waypoint_items,
)
from sepassured.statefile import STATE_FILE_NAME, SavedState, StateFile


def _mission(n: int = 3) -> Mission:
    wps = [
        Waypoint(lat_deg=47.0 + 0.01 * i, lon_deg=8.0123456789, alt_msl_m=500.25, speed_mps=22.5)
        for i in range(n)
    ]
    home = MissionItem(seq=0, command=MavCmd.NAV_WAYPOINT, frame=MavFrame.GLOBAL,
                       lat_deg=47.0, lon_deg=8.0, alt_m=400.0)  # fmt: skip
    loiter = MissionItem(seq=0, command=MavCmd.NAV_LOITER_UNLIM, param1=math.nan,
                         param4=math.nan, lat_deg=47.1, lon_deg=8.1, alt_m=450.0)  # fmt: skip
    return Mission.of([*waypoint_items(wps), loiter], home=home)


def _same(a: Mission, b: Mission) -> bool:
    def key(m: Mission) -> list[dict[str, float | int | bool | None]]:
        out = [it.as_dict() for it in m.items]
        return out + ([m.home.as_dict()] if m.home else [])

    return key(a) == key(b)


@pytest.mark.fast
def test_round_trip_keeps_every_value_exactly(tmp_path: Path) -> None:
    f = StateFile.in_dir(tmp_path)
    assert f.path == tmp_path / STATE_FILE_NAME
    assert f.load() is None  # no file yet
    op, avoid = _mission(3), _mission(5)
    f.save(SavedState(flavour="ardupilot", operator=op, uploaded=avoid, rejoin_index=2,
                      replaced=_mission(4), replaced_rejoin_index=1,
                      saved_unix_s=1765600000.5))  # fmt: skip
    back = f.load()
    assert back is not None
    assert back.flavour == "ardupilot" and back.rejoin_index == 2
    assert back.replaced is not None and _same(back.replaced, _mission(4))
    assert back.replaced_rejoin_index == 1
    assert back.saved_unix_s == 1765600000.5
    assert _same(back.operator, op) and back.uploaded is not None and _same(back.uploaded, avoid)
    assert math.isnan(back.operator.items[-1].param1)  # NaN params survive (as null)
    doc = json.loads(f.path.read_text())
    assert doc["format"] == "sepassured-state" and doc["version"] == 1
    assert doc["operator"]["items"][-1]["param1"] is None
    f.save(SavedState(flavour="px4", operator=op))
    again = f.load()
    assert again is not None and again.uploaded is None and again.rejoin_index is None
    assert again.replaced is None and again.replaced_rejoin_index is None


@pytest.mark.fast
def test_save_is_atomic_and_leaves_no_temporary_files(tmp_path: Path) -> None:
    f = StateFile(tmp_path / "deep" / "dir" / "state.json")  # directories are created
    f.save(SavedState(flavour="px4", operator=_mission(2)))
    first = f.path.read_bytes()
    f.save(SavedState(flavour="px4", operator=_mission(4)))
    assert f.path.read_bytes() != first
    assert sorted(p.name for p in f.path.parent.iterdir()) == ["state.json"]


@pytest.mark.fast
def test_a_failed_save_keeps_the_old_file_and_names_the_path(tmp_path: Path) -> None:
    f = StateFile(tmp_path / "state.json")
    f.save(SavedState(flavour="px4", operator=_mission(2)))
    before = f.path.read_bytes()
    blocked = StateFile(tmp_path / "state.json" / "inside.json")  # parent is a file
    with pytest.raises(InputError, match="cannot write") as info:
        blocked.save(SavedState(flavour="px4", operator=_mission(3)))
    assert str(blocked.path) in str(info.value)
    assert f.path.read_bytes() == before


@pytest.mark.fast
@pytest.mark.parametrize(
    ("text", "key", "problem"),
    [
        ('{"format": "sepassured-state", "vers', "", "not valid JSON: line 1"),
        ("[1, 2]", "", "expected a JSON object"),
        ('{"format": "other", "version": 1}', "format", "expected 'sepassured-state'"),
        ('{"format": "sepassured-state", "version": 7}', "version", "expected 1"),
        ('{"format": "sepassured-state", "version": 1, "flavour": "inav", "operator": '
         '{"items": []}}', "flavour", "expected one of ardupilot, px4, got 'inav'"),
        ('{"format": "sepassured-state", "version": 1, "flavour": "px4"}', "operator",
         "missing"),
        ('{"format": "sepassured-state", "version": 1, "flavour": "px4", "operator": '
         '{"items": [{"seq": 0, "command": 16, "lat_deg": 95.0}]}}',
         "operator.items[0].lat_deg", "expected a number between -90 and 90, got 95"),
        ('{"format": "sepassured-state", "version": 1, "flavour": "px4", "operator": '
         '{"items": [{"seq": 1, "command": 16}]}}', "operator.items", "expected 0"),
        ('{"format": "sepassured-state", "version": 1, "flavour": "px4", "operator": '
         '{"items": []}, "rejoin_index": "2"}', "rejoin_index", "expected an integer"),
        ('{"format": "sepassured-state", "version": 1, "flavour": "px4", "operator": '
         '{"items": []}, "extra": 1}', "extra", "unknown key (known: format, version"),
        ('{"format": "sepassured-state", "version": 1, "version": 1}', "",
         "not valid JSON: duplicate key 'version'"),
    ],
)  # fmt: skip
def test_bad_files_are_errors_naming_file_key_and_problem(
    tmp_path: Path, text: str, key: str, problem: str
) -> None:
    f = StateFile(tmp_path / "state.json")
    f.path.write_text(text)
    with pytest.raises(InputError) as info:
        f.load()
    err = info.value
    assert err.source == str(f.path) and err.key == key and problem in err.problem


@pytest.mark.fast
def test_binary_garbage_is_an_error_and_quarantine_keeps_it(tmp_path: Path) -> None:
    f = StateFile(tmp_path / "state.json")
    f.path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(InputError, match="not UTF-8"):
        f.load()
    moved = f.quarantine()
    assert moved is not None and moved.read_bytes() == b"\xff\xfe\x00garbage"
    assert moved.name.startswith("state.json.bad-") and not f.path.exists()
    assert f.quarantine() is None
    f.save(SavedState(flavour="px4", operator=_mission(1)))
    f.path.write_text("{}")
    second = f.quarantine()
    assert second is not None and second != moved and moved.exists()  # both kept


@pytest.mark.fast
def test_unreadable_path_is_an_input_error(tmp_path: Path) -> None:
    (tmp_path / "state.json").mkdir()
    with pytest.raises(InputError, match="cannot read"):
        StateFile(tmp_path / "state.json").load()
    assert os.path.isdir(tmp_path / "state.json")


@pytest.mark.fast
def test_rejoin_index_outside_the_operators_mission_is_named(tmp_path: Path) -> None:
    f = StateFile(tmp_path / "state.json")
    f.save(SavedState(flavour="px4", operator=_mission(2)))
    doc = json.loads(f.path.read_text())
    doc["replaced_rejoin_index"] = 9
    f.path.write_text(json.dumps(doc))
    with pytest.raises(InputError) as info:
        f.load()
    assert info.value.key == "replaced_rejoin_index" and "outside" in info.value.problem


HOSTILE = {
    "a 10^400 integer": '{"format": "sepassured-state", "version": 1, "saved_unix_s": 1'
    + "0" * 400
    + "}",
    "a 5,001-digit integer": '{"rejoin_index": ' + "9" * 5001 + "}",
    "100,000 nested brackets": "[" * 100_000 + "]" * 100_000,
    "a number out of range": '{"saved_unix_s": 1e400}',
    "NaN": '{"saved_unix_s": NaN}',
    "a repeated key": '{"format": "sepassured-state", "format": "sepassured-state"}',
    "an item nested deep": '{"format": "sepassured-state", "version": 1, "flavour": "px4", '
    '"operator": {"items": [' + "[" * 60 + "]" * 60 + "]}}",
}


@pytest.mark.parametrize("what", sorted(HOSTILE))
def test_a_hostile_file_is_an_input_error_and_can_be_quarantined(tmp_path: Path, what: str) -> None:
    """Issue 10 item 3: OverflowError, ValueError and RecursionError escaped the daemon's
    handler, which quarantines only InputError; now any parse failure is one."""
    f = StateFile(tmp_path / "state.json")
    f.path.write_text(HOSTILE[what])
    with pytest.raises(InputError) as info:
        f.load()
    assert info.value.source == str(f.path)
    assert "\n" not in str(info.value) and len(str(info.value)) < 400
    moved = f.quarantine()
    assert moved is not None and moved.read_text() == HOSTILE[what]
    assert f.load() is None  # the daemon starts afresh


@pytest.mark.fast
def test_the_big_integer_no_longer_overflows_in_float(tmp_path: Path) -> None:
    f = StateFile(tmp_path / "state.json")
    f.path.write_text(HOSTILE["a 10^400 integer"])
    with pytest.raises(InputError, match="not valid JSON: an integer of 401 digits"):
        f.load()
