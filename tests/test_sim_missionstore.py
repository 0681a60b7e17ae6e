"""The simulated autopilot's mission store, pure: the MISSION_* protocol as each autopilot
runs it (ArduPilot writes in place, PX4 stages and ids its missions by CRC32)."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.model.missions import Flavour, Mission, MissionItem, Waypoint, waypoint_items
from sepassured.sim.missionstore import (
    RESEND_S,
    UPLOAD_TIMEOUT_S,
    Ack,
    Change,
    Count,
    Item,
    MissionStore,
    Request,
    Step,
    crc32_part,
    home_item,
    px4_mission_id,
)

pytestmark = pytest.mark.fast

GCS = (255, 190)
OTHER = (42, 191)
HOME = home_item(47.0, 8.0, 400.0)


def _wire(
    flavour: Flavour, n: int, alt: float = 500.0, current: int = 0
) -> tuple[MissionItem, ...]:
    wps = [Waypoint(lat_deg=47.0 + 0.01 * (i + 1), lon_deg=8.0, alt_msl_m=alt) for i in range(n)]
    return Mission.of(waypoint_items(wps)).to_wire(flavour, current)


def _upload(store: MissionStore, items: tuple[MissionItem, ...], t: float = 0.0) -> list[Step]:
    steps = [store.on_count(GCS, len(items), t)]
    for item in items:
        steps.append(store.on_item(GCS, item, item.seq, t))
    return steps


def _reference_crc32_part(data: bytes, crc: int) -> int:
    """PX4's lib_crc32.c crc32part, bit by bit: reflected, polynomial 0xEDB88320, the
    running value passed in and returned without inversion."""
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc


def test_px4_crc_is_crc32part_without_inversions() -> None:
    for data, seed in ((b"", 0), (b"123456789", 0), (bytes(range(40)), 0xDEADBEEF)):
        assert crc32_part(data, seed) == _reference_crc32_part(data, seed)


def test_px4_upload_is_staged_acked_with_its_crc_and_a_repeat_changes_nothing() -> None:
    store = MissionStore("px4", 2000, HOME)
    first = _wire("px4", 3, current=1)
    steps = _upload(store, first)
    assert steps[0].out == (Request(target=GCS, seq=0),)
    assert [s.out for s in steps[1:-1]] == [
        (Request(target=GCS, seq=1),),
        (Request(target=GCS, seq=2),),
    ]
    assert all(s.change is Change.NONE for s in steps[:-1])  # staged: nothing shows yet
    mission_id = px4_mission_id(first)
    assert mission_id != 0
    assert steps[-1] == Step(
        out=(Ack(target=GCS, result=mav.MAV_MISSION_ACCEPTED, opaque_id=mission_id),),
        change=Change.REPLACED,
    )
    assert store.items == first and store.opaque_id == mission_id and store.current == 1
    # The same items again, flagged elsewhere: same CRC, so PX4 changes nothing at all.
    store.current = 2
    again = _upload(store, _wire("px4", 3, current=0))
    assert again[-1].change is Change.NONE and store.current == 2
    assert again[-1].out[0] == Ack(
        target=GCS, result=mav.MAV_MISSION_ACCEPTED, opaque_id=mission_id
    )
    # A new mission with no current flag keeps the old index, clamped to its length.
    plain = tuple(it.with_seq(it.seq) for it in _wire("px4", 2, alt=600.0))
    assert _upload(store, plain)[-1].change is Change.REPLACED
    assert store.current == 1 and store.opaque_id == px4_mission_id(plain) != mission_id
    # The download says the id too.
    assert store.on_request_list(GCS, 0).out == (
        Count(target=GCS, count=2, opaque_id=store.opaque_id),
    )


def test_px4_timeout_drops_the_staging_and_keeps_the_mission() -> None:
    store = MissionStore("px4", 2000, HOME)
    store.load(_wire("px4", 3))
    before, before_id = store.items, store.opaque_id
    store.on_count(GCS, 4, 0.0)
    store.on_item(GCS, _wire("px4", 4, alt=700.0)[0], 0, 0.0)
    # The request is repeated after RESEND_S of silence ...
    assert store.tick(RESEND_S["px4"] + 0.01).out == (Request(target=GCS, seq=1),)
    # ... and the transfer given up after UPLOAD_TIMEOUT_S: no ACK, mission unchanged.
    gone = store.tick(UPLOAD_TIMEOUT_S["px4"] + 0.1)
    assert not store.receiving and gone.change is Change.NONE
    assert not [o for o in gone.out if isinstance(o, Ack)]
    assert store.items == before and store.opaque_id == before_id


def test_arduplane_writes_in_place_and_a_failed_upload_leaves_the_mix() -> None:
    store = MissionStore("ardupilot", 724, HOME)
    store.load(_wire("ardupilot", 5))
    store.current = 3
    new = _wire("ardupilot", 2, alt=800.0)  # home + 2 waypoints
    # MISSION_COUNT truncates at once (AP_Mission::truncate).
    step = store.on_count(GCS, len(new), 0.0)
    assert step.change is Change.EDITED and len(store.items) == 3
    assert store.current == 2  # clamped into the shorter mission
    store.on_item(GCS, new[0], 0, 0.0)  # seq 0 is never written: home stays
    store.on_item(GCS, new[1], 1, 0.0)  # written in place at once
    assert store.items[1].alt_m == 800.0 and store.items[2].alt_m == 500.0
    assert store.items[0] == HOME
    # Silence: after 8 s ArduPilot cancels, and the half-written mission stays.
    end = store.tick(UPLOAD_TIMEOUT_S["ardupilot"] + 0.1)
    assert Ack(target=GCS, result=mav.MAV_MISSION_OPERATION_CANCELLED) in end.out
    assert end.change is Change.EDITED and not store.receiving
    assert [it.alt_m for it in store.items[1:]] == [800.0, 500.0]
    assert store.opaque_id == 0  # ArduPilot ids no missions


def test_arduplane_keeps_its_index_and_ignores_the_current_flag() -> None:
    store = MissionStore("ardupilot", 724, HOME)
    store.load(_wire("ardupilot", 4))
    store.current = 2
    steps = _upload(store, _wire("ardupilot", 4, alt=650.0, current=3))
    assert steps[-1].change is Change.REPLACED and store.current == 2
    assert Ack(target=GCS, result=mav.MAV_MISSION_ACCEPTED) in steps[-1].out
    # A download: MISSION_COUNT without an opaque id, seq 0 the live home.
    assert store.on_request_list(GCS, 0).out == (Count(target=GCS, count=5),)
    (got,) = store.on_request_item(GCS, 0, 0).out
    assert isinstance(got, Item) and got.item == HOME


@pytest.mark.parametrize(
    ("flavour", "busy"), [("ardupilot", mav.MAV_MISSION_DENIED), ("px4", mav.MAV_MISSION_ERROR)]
)
def test_one_partner_at_a_time_and_no_space_before_anything_changes(
    flavour: Flavour, busy: int
) -> None:
    store = MissionStore(flavour, 6, HOME)
    store.load(_wire(flavour, 3))
    before = store.items
    assert store.on_count(GCS, 7, 0.0).out[-1] == Ack(target=GCS, result=mav.MAV_MISSION_NO_SPACE)
    assert store.items == before and not store.receiving
    store.on_count(GCS, 4, 0.0)
    assert store.on_count(OTHER, 2, 0.1).out == (Ack(target=OTHER, result=busy),)
    assert store.on_item(OTHER, before[0], 0, 0.1).out == (Ack(target=OTHER, result=busy),)
    store.refuse = True
    store.on_ack(GCS, mav.MAV_MISSION_OPERATION_CANCELLED)  # the uploader gives up
    assert not store.receiving
    assert store.on_count(GCS, 2, 0.2).out == (Ack(target=GCS, result=mav.MAV_MISSION_DENIED),)


@pytest.mark.parametrize(
    ("flavour", "busy"), [("ardupilot", mav.MAV_MISSION_DENIED), ("px4", mav.MAV_MISSION_ERROR)]
)
def test_busy_answers_everyone_as_during_another_upload_and_changes_nothing(
    flavour: Flavour, busy: int
) -> None:
    """The test hook the fail-safe tests hold the autopilot busy with."""
    store = MissionStore(flavour, 10, HOME)
    store.load(_wire(flavour, 3))
    before = store.items
    store.busy = True
    assert store.on_count(GCS, 2, 0.0).out == (Ack(target=GCS, result=busy),)
    assert store.items == before and not store.receiving
    listing = store.on_request_list(GCS, 0).out
    if flavour == "ardupilot":  # it refuses downloads during an upload
        assert listing == (Ack(target=GCS, result=mav.MAV_MISSION_DENIED),)
    else:
        assert listing == (Count(target=GCS, count=3, opaque_id=store.opaque_id),)
    store.busy = False
    assert store.on_count(GCS, 2, 0.0).out == (Request(target=GCS, seq=0),)


def test_set_current_and_clear() -> None:
    store = MissionStore("ardupilot", 724, HOME)
    store.load(_wire("ardupilot", 3))
    assert store.set_current(0) and store.current == 1  # never its home
    assert not store.set_current(4) and store.current == 1
    step = store.on_clear(GCS)
    assert step.change is Change.CLEARED and store.total == 0
    assert step.out == (Ack(target=GCS, result=mav.MAV_MISSION_ACCEPTED),)
