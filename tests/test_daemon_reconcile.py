"""The daemon's pure helpers: what a downloaded mission means (reconcile), mission
comparison across the wire's rounding, the autopilots' mission modes, and the fallback
COMMAND_LONG bytes."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sepassured.decision import Avoidance
from sepassured.journal import Journal, fingerprint
from sepassured.mavlink.codec import MavCodec
from sepassured.mavlink.modes import in_mission_mode, loiter_command, mode_name
from sepassured.model.events import Heartbeat
from sepassured.model.missions import Flavour, Mission, Waypoint, waypoint_items
from sepassured.reconcile import missions_match, reconcile
from sepassured.statefile import SavedState

pytestmark = pytest.mark.fast


def _m(*norths: float, speed: float | None = None) -> Mission:
    return Mission.of(
        waypoint_items(
            Waypoint(lat_deg=47.0 + n / 111e3, lon_deg=8.0, alt_msl_m=500.0, speed_mps=speed)
            for n in norths
        )
    )


OP = _m(0, 5000, 9000)
AV1 = _m(0, 1000, 2000, 5000, 9000, speed=24.0)
AV2 = _m(0, 1500, 2500, 5000, 9000, speed=23.0)


def _wire_rounded(m: Mission) -> Mission:
    """What a download gives back: degE7 positions, float32 altitudes and params."""
    import struct

    def f32(x: float) -> float:
        return struct.unpack("f", struct.pack("f", x))[0] if math.isfinite(x) else x

    return Mission(
        items=tuple(
            dataclasses.replace(
                it, lat_deg=round(it.lat_deg * 1e7) / 1e7, lon_deg=round(it.lon_deg * 1e7) / 1e7,
                alt_m=f32(it.alt_m), param2=f32(it.param2),
            )
            for it in m.items
        )
    )  # fmt: skip


def test_missions_match_across_wire_rounding_but_not_across_real_changes() -> None:
    assert missions_match(_wire_rounded(AV1), AV1)
    assert not missions_match(AV1, AV2)
    assert not missions_match(OP, _m(0, 5000))
    moved = dataclasses.replace(OP.items[1], lat_deg=OP.items[1].lat_deg + 1e-6)
    assert not missions_match(OP, Mission(items=(OP.items[0], moved, OP.items[2])))
    higher = dataclasses.replace(OP.items[1], alt_m=501.0)
    assert not missions_match(OP, Mission(items=(OP.items[0], higher, OP.items[2])))
    nan = dataclasses.replace(OP.items[1], param4=math.nan)
    assert missions_match(Mission(items=(OP.items[0], nan, OP.items[2])),
                          Mission(items=(OP.items[0], nan, OP.items[2])))  # fmt: skip
    assert not missions_match(OP, Mission(items=(OP.items[0], nan, OP.items[2])))


def test_reconcile_rules_in_order() -> None:
    saved = SavedState(flavour="px4", operator=OP, uploaded=AV2, rejoin_index=1,
                       replaced=AV1, replaced_rejoin_index=2)  # fmt: skip
    # 1. what the guardian believes is there: unchanged
    assert reconcile(_wire_rounded(AV2), saved, AV2).unchanged
    # 2. our avoidance (the last uploaded, or the one it was replacing) after a restart
    r = reconcile(_wire_rounded(AV2), saved, None)
    assert r.resume is not None and r.operator is OP and r.resume.rejoin_operator_index == 1
    r = reconcile(_wire_rounded(AV1), saved, None)
    assert r.resume is not None and r.operator is OP and r.resume.rejoin_operator_index == 2
    # 3. the saved operator's mission: the saved (exact) copy
    r = reconcile(_wire_rounded(OP), saved, None)
    assert r.resume is None and r.operator.items == OP.items
    # 4. an empty autopilot does not replace anything
    r = reconcile(Mission(), saved, None)
    assert r.operator.items == () and "kept on disk" in r.note
    # 5. anything else is the operator's new mission
    new = _m(0, 3000)
    r = reconcile(new, saved, AV2)
    assert r.operator is new and r.resume is None and not r.unchanged
    assert reconcile(new, None, None).operator is new


def test_the_journal_knows_our_avoidance_whatever_became_of_the_state_file(
    tmp_path: Path,
) -> None:
    """After a crash the state file may be gone, empty or the old one: an avoidance whose
    fingerprint is in the journal is still ours, never a new operator's mission."""
    journal = Journal(tmp_path / "uploads.journal")
    avoidance = Avoidance(mission=AV1, first_index=1, count=2, rejoin_operator_index=1,
                          sides=(("ABC123", "above"),), heuristic="vertical-above")  # fmt: skip
    journal.record(OP, avoidance)
    again = Journal(tmp_path / "uploads.journal")  # a restarted daemon reads it back
    for saved in (None, SavedState(flavour="px4", operator=_m(0, 7000))):
        r = reconcile(_wire_rounded(AV1), saved, None, again)
        assert r.resume == avoidance and r.operator.items == OP.items, saved
    # the operator's own mission is not in the journal
    assert reconcile(_wire_rounded(OP), None, None, again).resume is None
    # a garbled and a truncated line cost their entries, never the daemon
    with open(tmp_path / "uploads.journal", "a") as f:
        f.write('{"fingerprint": 1e999999, "x": [[[[\n' + "[" * 100_000 + "\n" + '{"fing')
    damaged = Journal(tmp_path / "uploads.journal")
    assert damaged.lookup(_wire_rounded(AV1)) == journal.lookup(AV1)
    assert damaged.skipped == 3


def test_fingerprint_survives_what_the_autopilots_store() -> None:
    """Altitudes come back in centimetres or another frame, params packed: the
    fingerprint keeps only what survives (command, degE7 position, commanded speed)."""
    stored = Mission.of(
        dataclasses.replace(it, alt_m=round(it.alt_m, 2) + 0.004, param3=0.0, frame=0)
        for it in AV1.items
    )
    assert fingerprint(stored) == fingerprint(AV1)
    assert fingerprint(AV2) != fingerprint(AV1)


def _hb(autopilot: int, custom_mode: int, vehicle_type: int = 1, base: int = 129) -> Heartbeat:
    return Heartbeat(system_id=1, component_id=1, vehicle_type=vehicle_type,
                     autopilot=autopilot, base_mode=base, custom_mode=custom_mode,
                     system_status=4)  # fmt: skip


@pytest.mark.parametrize(
    ("hb", "flavour", "mission", "name"),
    [
        (_hb(3, 10), "ardupilot", True, "AUTO"),
        (_hb(3, 12), "ardupilot", False, "LOITER"),
        (_hb(3, 10, base=128), "ardupilot", False, "AUTO"),  # custom mode flag not set
        (_hb(3, 3, vehicle_type=2), "ardupilot", True, "AUTO"),  # ArduCopter AUTO is 3
        (_hb(3, 10, vehicle_type=2), "ardupilot", False, "mode 10"),
        (_hb(12, 4 << 16 | 4 << 24), "px4", True, "AUTO.MISSION"),
        (_hb(12, 4 << 16 | 3 << 24), "px4", False, "AUTO.LOITER"),
        (_hb(12, 3 << 16), "px4", False, "POSCTL"),
    ],
)
def test_mission_mode_per_autopilot(
    hb: Heartbeat, flavour: Flavour, mission: bool, name: str
) -> None:
    assert in_mission_mode(hb, flavour) is mission
    assert mode_name(hb, flavour) == name


def test_fallback_command_long_is_real_mavlink_from_the_link_codec() -> None:
    codec = MavCodec(1, 191)
    cmd, params = loiter_command("px4", 1)
    raw = codec.command_long(1, 1, cmd, params, confirmation=2)
    parser = mavlink.MAVLink(None)
    (msg,) = parser.parse_buffer(raw)
    assert msg.get_type() == "COMMAND_LONG"
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 191)
    assert (msg.target_system, msg.target_component, msg.command) == (1, 1, 176)
    assert (msg.param1, msg.param2, msg.param3, msg.confirmation) == (1.0, 4.0, 3.0, 2)
    assert loiter_command("ardupilot", 1) == (176, (1.0, 12.0))
    assert loiter_command("ardupilot", 2) == (176, (1.0, 5.0))  # ArduCopter LOITER


def test_missions_match_what_arduplane_gives_back() -> None:
    """ArduPlane answers MAV_FRAME_GLOBAL for an item uploaded as GLOBAL_INT, a DO_ item's
    frame as it likes, and altitudes in centimetres: the same mission (else the daemon
    takes its own avoidance for an operator's edit, and never restores)."""
    stored = Mission.of(
        dataclasses.replace(
            it,
            frame=0,
            alt_m=round(it.alt_m, 2) if it.has_position else it.alt_m,
        )
        for it in AV1.items
    )
    assert missions_match(stored, AV1)
    relative = Mission.of(dataclasses.replace(it, frame=6) if it.has_position else it
                          for it in AV1.items)  # fmt: skip
    assert not missions_match(relative, AV1)  # another datum: another mission
