"""Codec: every field of every message, sentinels, encoders, MAVLink 1, signing, errors.

Test inputs are packed with pymavlink's own generated encoders (not our codec), and our
encoder's output is unpacked by a plain pymavlink parser, so each side is checked
against the reference implementation."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.errors import LinkError
from sepassured.mavlink.codec import MavCodec, load_signing_key, signing_timestamp_10us
from sepassured.mavlink.messages import INT16_MAX, INT32_MAX, UINT16_MAX
from sepassured.model.events import (
    AdsbFlag,
    Collision,
    CommandAck,
    GlobalPosition,
    GnssFix,
    Heartbeat,
    HomePosition,
    MavEvent,
    MissionCurrent,
    MissionItemReached,
    StatusText,
    TrafficReport,
    VfrHud,
    WindEstimate,
)

pytestmark = pytest.mark.fast

KEY = bytes(range(32))


def ref(sysid: int = 1, compid: int = 1, key: bytes | None = None) -> mav.MAVLink:
    m = mav.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if key is not None:
        m.signing.secret_key = key
        m.signing.sign_outgoing = True
        m.signing.timestamp = signing_timestamp_10us(1.8e9)
    return m


def pack(m: mav.MAVLink, msg: Any, v1: bool = False) -> bytes:
    """``msg`` (a pymavlink message: untyped) framed by ``m``."""
    out = bytes(msg.pack(m, force_mavlink1=v1))
    m.seq = (m.seq + 1) % 256
    return out


def ref_decode(buf: bytes) -> list[Any]:
    return ref(255, 0).parse_buffer(buf) or []


def adsb_bytes(m: mav.MAVLink, **kw: object) -> bytes:
    args: dict[str, object] = dict(
        ICAO_address=0xC0FFEE,
        lat=471234567,
        lon=-85000001,
        altitude_type=1,
        altitude=1234567,
        heading=35999,
        hor_velocity=5432,
        ver_velocity=-321,
        callsign=b"SWR123\x00\x00\x00",
        emitter_type=3,
        tslc=2,
        flags=0x1FF,
        squawk=0o7700,
    )
    args.update(kw)
    return pack(m, m.adsb_vehicle_encode(**args))


def test_adsb_vehicle_every_field() -> None:
    (r,) = MavCodec().feed(adsb_bytes(ref(42, 156)))
    assert isinstance(r, TrafficReport)
    assert r.icao_address == 0xC0FFEE
    assert r.lat_deg == pytest.approx(47.1234567, abs=1e-12)
    assert r.lon_deg == pytest.approx(-8.5000001, abs=1e-12)
    assert r.altitude_type == 1 and r.altitude_m == pytest.approx(1234.567)
    assert r.heading_deg == pytest.approx(359.99)
    assert r.ground_speed_mps == pytest.approx(54.32)
    assert r.vertical_speed_mps == pytest.approx(-3.21)
    assert r.callsign == "SWR123" and r.emitter_type == 3 and r.tslc_s == 2.0
    assert r.flags == 0x1FF and r.adsb_flags & AdsbFlag.BARO_VALID
    assert r.squawk == 0o7700 and (r.system_id, r.component_id) == (42, 156)


def test_adsb_vehicle_sentinels_become_none() -> None:
    buf = adsb_bytes(
        ref(),
        lat=INT32_MAX,
        lon=INT32_MAX,
        altitude=INT32_MAX,
        heading=UINT16_MAX,
        hor_velocity=UINT16_MAX,
        ver_velocity=INT16_MAX,
        flags=0,
    )
    (r,) = MavCodec().feed(buf)
    assert isinstance(r, TrafficReport)
    assert (r.lat_deg, r.lon_deg, r.altitude_m) == (None, None, None)
    assert (r.heading_deg, r.ground_speed_mps, r.vertical_speed_mps) == (None, None, None)


def test_mavlink1_frames_are_accepted() -> None:
    m = ref(3, 1)
    (r,) = MavCodec().feed(
        pack(m, m.adsb_vehicle_encode(1, 1, 1, 0, 0, 0, 0, 0, b"A", 0, 0, 3, 0), v1=True)
    )
    assert isinstance(r, TrafficReport) and r.system_id == 3


def test_the_other_messages() -> None:
    m = ref(1, 1)
    wire = b"".join(
        [
            pack(m, m.heartbeat_encode(2, 12, 128 | 1, 0x40000, 4, 3)),
            pack(
                m,
                m.global_position_int_encode(
                    123456, 471000000, 85000000, 650500, 150250, -120, 340, 55, UINT16_MAX
                ),
            ),
            pack(m, m.global_position_int_encode(1, 0, 0, 0, 0, 0, 0, 0, 27000)),
            pack(
                m,
                m.gps_raw_int_encode(
                    0, 3, 471000000, 85000000, 651000, 87, UINT16_MAX, 1000, 9000, 14
                ),
            ),
            pack(m, m.mission_current_encode(4, 9, 2, 1)),
            pack(
                m,
                m.home_position_encode(471000001, 85000002, 500123, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0),
            ),
            pack(m, m.command_ack_encode(512, 4, 0, 0, 1, 191)),
            pack(m, m.statustext_encode(4, b"PreArm: GPS not healthy", 0, 0)),
            pack(m, m.collision_encode(0, 0xABCDEF, 1, 2, 12.5, 30.0, 400.0)),
            pack(m, m.attitude_encode(0, 0, 0, 0, 0, 0, 0)),  # decoded by nobody: ignored
        ]
    )
    codec = MavCodec()
    hb, gp, gp2, fix, mc, home, ack, text, col = codec.feed(wire)
    assert isinstance(hb, Heartbeat) and hb.autopilot == 12 and hb.vehicle_type == 2
    assert hb.armed and hb.is_autopilot and hb.custom_mode == 0x40000 and hb.system_status == 4
    assert isinstance(gp, GlobalPosition)
    assert (gp.lat_deg, gp.lon_deg) == pytest.approx((47.1, 8.5))
    assert gp.alt_msl_m == pytest.approx(650.5) and gp.relative_alt_m == pytest.approx(150.25)
    assert gp.velocity_ned_mps == pytest.approx((-1.2, 3.4, 0.55)) and gp.heading_deg is None
    assert gp.time_boot_ms == 123456
    assert isinstance(gp2, GlobalPosition) and gp2.heading_deg == pytest.approx(270.0)
    assert isinstance(fix, GnssFix) and fix.fix_type == 3 and fix.has_3d_fix
    assert fix.eph == pytest.approx(0.87) and fix.epv is None and fix.satellites_visible == 14
    assert fix.ground_speed_mps == pytest.approx(10.0) and fix.course_deg == pytest.approx(90.0)
    assert isinstance(mc, MissionCurrent) and (mc.seq, mc.total, mc.mission_state) == (4, 9, 2)
    assert isinstance(home, HomePosition) and home.alt_msl_m == pytest.approx(500.123)
    assert home.lat_deg == pytest.approx(47.1000001, abs=1e-12)
    assert (
        isinstance(ack, CommandAck) and ack.command == 512 and ack.result == 4 and not ack.accepted
    )
    assert ack.target_component == 191
    assert (
        isinstance(text, StatusText)
        and text.text == "PreArm: GPS not healthy"
        and text.severity == 4
    )
    assert isinstance(col, Collision) and col.threat_id == 0xABCDEF and col.threat_level == 2
    assert col.horizontal_minimum_delta_m == 400.0
    assert codec.counters == {"decoded": 9, "ignored": 1}


def test_mission_current_total_sentinels() -> None:
    m = ref()
    codec = MavCodec()
    (a,) = codec.feed(pack(m, m.mission_current_encode(0, 0, 0, 0)))
    (b,) = codec.feed(pack(m, m.mission_current_encode(0, UINT16_MAX, 0, 0)))
    assert isinstance(a, MissionCurrent) and a.total is None  # 0: not supported
    assert isinstance(b, MissionCurrent) and b.total == 0  # UINT16_MAX: no mission


def test_encode_adsb_vehicle_for_inject() -> None:
    codec = MavCodec(system_id=77, component_id=156)
    r = TrafficReport(
        icao_address=0x3C4D5E,
        lat_deg=-33.8688197,
        lon_deg=151.2092955,
        altitude_m=914.4,
        altitude_type=0,
        heading_deg=-90.0,
        ground_speed_mps=61.7,
        vertical_speed_mps=2.5,
        callsign="QFA1",
        emitter_type=1,
        tslc_s=3,
        squawk=0o1200,
        flags=AdsbFlag.VALID_COORDS
        | AdsbFlag.VALID_ALTITUDE
        | AdsbFlag.SIMULATED
        | AdsbFlag.VALID_SQUAWK,
    )
    (msg,) = ref_decode(codec.encode(r))
    assert msg.get_type() == "ADSB_VEHICLE"
    assert msg.get_srcSystem() == 77 and msg.get_srcComponent() == 156
    assert (msg.ICAO_address, msg.lat, msg.lon, msg.altitude) == (
        0x3C4D5E,
        -338688197,
        1512092955,
        914400,
    )
    assert (msg.heading, msg.hor_velocity, msg.ver_velocity) == (27000, 6170, 250)
    assert (msg.callsign, msg.emitter_type, msg.tslc, msg.squawk) == ("QFA1", 1, 3, 0o1200)
    assert msg.flags & mav.ADSB_FLAGS_SIMULATED and msg.altitude_type == 0
    unknown = TrafficReport(icao_address=1, lat_deg=None, lon_deg=None, altitude_m=None)
    (msg2,) = ref_decode(codec.encode(unknown))
    assert (msg2.lat, msg2.altitude, msg2.heading, msg2.hor_velocity, msg2.ver_velocity) == (
        INT32_MAX,
        INT32_MAX,
        UINT16_MAX,
        UINT16_MAX,
        INT16_MAX,
    )


def test_encode_statustext_and_collision() -> None:
    codec = MavCodec()
    wire = codec.encode(StatusText(severity=2, text="sepassured: avoiding A1B2C3")) + codec.encode(
        Collision(
            threat_id=0xA1B2C3,
            action=0,
            threat_level=2,
            time_to_minimum_delta_s=31.5,
            altitude_minimum_delta_m=-20.0,
            horizontal_minimum_delta_m=150.0,
        )
    )
    text, col = ref_decode(wire)
    assert text.get_type() == "STATUSTEXT" and text.text == "sepassured: avoiding A1B2C3"
    assert text.severity == 2 and text.get_srcComponent() == 191
    assert col.get_type() == "COLLISION" and col.id == 0xA1B2C3 and col.threat_level == 2
    assert col.time_to_minimum_delta == 31.5 and col.horizontal_minimum_delta == 150.0
    # Sequence numbers advance per frame.
    assert text.get_seq() + 1 == col.get_seq()


@pytest.mark.parametrize(
    ("event", "field"),
    [
        (TrafficReport(icao_address=1, lat_deg=91.0, lon_deg=0.0, altitude_m=0.0), "lat"),
        (TrafficReport(icao_address=1, lat_deg=math.nan, lon_deg=0.0, altitude_m=0.0), "lat"),
        (TrafficReport(icao_address=2**32, lat_deg=1.0, lon_deg=0.0, altitude_m=0.0), "ICAO"),
        (
            TrafficReport(
                icao_address=1, lat_deg=1.0, lon_deg=0.0, altitude_m=0.0, callsign="TOOLONG99"
            ),
            "callsign",
        ),
        (
            TrafficReport(icao_address=1, lat_deg=1.0, lon_deg=0.0, altitude_m=0.0, callsign="ÄÖ"),
            "callsign",
        ),
        (
            TrafficReport(icao_address=1, lat_deg=1.0, lon_deg=0.0, altitude_m=0.0, tslc_s=300),
            "tslc",
        ),
        (
            TrafficReport(
                icao_address=1, lat_deg=1.0, lon_deg=0.0, altitude_m=0.0, ground_speed_mps=700.0
            ),
            "hor_velocity",
        ),
        (StatusText(severity=1, text="x" * 51), "text"),
        (Collision(threat_id=1, time_to_minimum_delta_s=math.inf), "time_to_minimum"),
    ],
)
def test_encoder_refuses_values_the_wire_cannot_hold(event: object, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        MavCodec().encode(event)  # type: ignore[arg-type]


def test_wind_vfr_hud_and_the_mission_opaque_id_from_reference_frames() -> None:
    """ArduPilot's WIND says where the wind comes *from*; PX4's WIND_COV gives its velocity
    north/east/down; MISSION_CURRENT's mission_id is an extension pymavlink 2.4 does not
    generate, read from the frame (a short, pre-extension frame gives None)."""
    ref = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    # from the west (ArduPilot sends -90), 3-D speed 8.5 with 0.5 m/s down (NED z)
    raw = ref.wind_encode(-90.0, math.hypot(8.0, 0.5), 0.5).pack(ref)
    (wind,) = MavCodec().feed(raw)
    assert isinstance(wind, WindEstimate) and wind.source == "WIND"
    assert wind.wind_ned_mps == pytest.approx((0.0, 8.0, 0.5), abs=1e-5)
    assert wind.from_deg == pytest.approx(270.0) and wind.speed_mps == pytest.approx(8.0)
    raw = ref.wind_cov_encode(0, 1.0, -2.0, 0.0, 0.1, 0.1, 100.0, 0.5, 0.5).pack(ref)
    (cov,) = MavCodec().feed(raw)
    assert isinstance(cov, WindEstimate) and cov.wind_ned_mps == (1.0, -2.0, 0.0)
    nan = float("nan")
    raw = ref.wind_cov_encode(0, nan, nan, nan, nan, nan, nan, nan, nan).pack(ref)
    codec = MavCodec()
    assert codec.feed(raw) == [] and codec.counters["decode_error"] == 1
    raw = ref.vfr_hud_encode(17.5, 21.0, 90, 40, 300.0, 1.25).pack(ref)
    (hud,) = MavCodec().feed(raw)
    assert isinstance(hud, VfrHud) and (hud.airspeed_mps, hud.groundspeed_mps) == (17.5, 21.0)
    (short,) = MavCodec().feed(ref.mission_current_encode(4, 9, 3, 0).pack(ref))
    assert isinstance(short, MissionCurrent) and short.mission_id is None
    (ours,) = ref_decode(MavCodec().encode(MissionCurrent(seq=4, total=9, mission_id=77)))
    assert ours.get_type() == "MISSION_CURRENT" and ours.seq == 4


def test_request_message() -> None:
    (msg,) = ref_decode(MavCodec().request_message(1, 1, 242))
    assert msg.get_type() == "COMMAND_LONG" and msg.command == 512 and msg.param1 == 242.0


def test_every_decoded_type_round_trips_through_our_encoder() -> None:
    events: list[MavEvent] = [
        Heartbeat(vehicle_type=1, autopilot=3, base_mode=129, custom_mode=10, system_status=4),
        GlobalPosition(
            time_boot_ms=9,
            lat_deg=-12.5,
            lon_deg=130.25,
            alt_msl_m=99.5,
            relative_alt_m=9.5,
            velocity_ned_mps=(1.5, -2.5, 0.25),
            heading_deg=12.5,
        ),
        GnssFix(
            fix_type=6,
            satellites_visible=None,
            lat_deg=1.0,
            lon_deg=2.0,
            alt_msl_m=3.0,
            eph=0.5,
            epv=None,
            ground_speed_mps=4.0,
            course_deg=None,
        ),
        HomePosition(lat_deg=1.5, lon_deg=-2.5, alt_msl_m=120.0),
        MissionCurrent(seq=7, total=12, mission_state=3, mission_mode=1),
        CommandAck(command=176, result=0, target_system=1, target_component=191),
        StatusText(severity=6, text="hello", id=3, chunk_seq=1),
        Collision(threat_id=99, threat_level=1, horizontal_minimum_delta_m=12.0),
        MissionCurrent(seq=2, total=5, mission_id=0x8000_0001),
        VfrHud(
            airspeed_mps=18.0,
            groundspeed_mps=22.5,
            heading_deg=271.0,
            throttle_pct=55,
            alt_msl_m=512.25,
            climb_mps=-1.5,
        ),
        WindEstimate(wind_ned_mps=(3.0, -4.0, 0.5), source="WIND_COV"),
    ]
    a, b = MavCodec(system_id=9, component_id=1), MavCodec()
    got = b.feed(b"".join(a.encode(e) for e in events))
    for sent, back in zip(events, got, strict=True):
        assert back == dataclasses.replace(sent, system_id=9, component_id=1)


coord = st.one_of(st.none(), st.integers(-900_000_000, 900_000_000).map(lambda v: v / 1e7))


@settings(max_examples=200, deadline=None)
@given(
    icao=st.integers(0, 2**32 - 1),
    lat=coord,
    lon=st.one_of(st.none(), st.integers(-1_800_000_000, 1_800_000_000).map(lambda v: v / 1e7)),
    alt=st.one_of(st.none(), st.integers(-(2**31), 2**31 - 2).map(lambda v: v / 1e3)),
    hdg=st.one_of(st.none(), st.integers(0, 35999).map(lambda v: v / 100)),
    gs=st.one_of(st.none(), st.integers(0, 65534).map(lambda v: v / 100)),
    vs=st.one_of(st.none(), st.integers(-32768, 32766).map(lambda v: v / 100)),
    callsign=st.text(st.sampled_from("ABCXYZ0129 -"), max_size=8),
    emitter=st.integers(0, 255),
    tslc=st.integers(0, 255),
    flags=st.integers(0, 65535),
    squawk=st.integers(0, 65535),
    alt_type=st.integers(0, 255),
)
def test_adsb_round_trip_property(
    icao: int,
    lat: float | None,
    lon: float | None,
    alt: float | None,
    hdg: float | None,
    gs: float | None,
    vs: float | None,
    callsign: str,
    emitter: int,
    tslc: int,
    flags: int,
    squawk: int,
    alt_type: int,
) -> None:
    r = TrafficReport(
        icao_address=icao,
        lat_deg=lat,
        lon_deg=lon,
        altitude_m=alt,
        altitude_type=alt_type,
        heading_deg=hdg,
        ground_speed_mps=gs,
        vertical_speed_mps=vs,
        callsign=callsign,
        emitter_type=emitter,
        tslc_s=tslc,
        flags=flags,
        squawk=squawk,
    )
    (back,) = MavCodec().feed(MavCodec(5, 7).encode(r))
    assert isinstance(back, TrafficReport)
    for name in (
        "lat_deg",
        "lon_deg",
        "altitude_m",
        "heading_deg",
        "ground_speed_mps",
        "vertical_speed_mps",
    ):
        a, b = getattr(r, name), getattr(back, name)
        assert (a is None and b is None) or abs(a - b) < 1e-6, name
    assert back.callsign == callsign.strip()
    assert (
        back.icao_address,
        back.emitter_type,
        back.tslc_s,
        back.flags,
        back.squawk,
        back.altitude_type,
    ) == (icao, emitter, tslc, flags, squawk, alt_type)


def test_signing_drops_unsigned_and_wrongly_signed() -> None:
    codec = MavCodec(signing_key=KEY)
    good = adsb_bytes(ref(2, 1, key=KEY))
    unsigned = adsb_bytes(ref(3, 1))
    v1 = pack(ref(4, 1), ref(4, 1).heartbeat_encode(2, 3, 0, 0, 4, 3), v1=True)
    wrong = adsb_bytes(ref(5, 1, key=bytes(32)))
    events = codec.feed(good + unsigned + v1 + wrong)
    assert [e.system_id for e in events] == [2]
    assert codec.counters == {"decoded": 1, "unsigned": 2, "bad_signature": 1}
    # A replay of the good frame (same timestamp) is refused too.
    assert codec.feed(good) == [] and codec.counters["bad_signature"] == 2


def test_signed_output_verifies_with_the_key_only() -> None:
    codec = MavCodec(
        system_id=1,
        component_id=191,
        signing_key=KEY,
        link_id=3,
        signing_timestamp_10us=signing_timestamp_10us(1.8e9),
    )
    frame = codec.encode(StatusText(severity=6, text="signed"))
    assert frame[2] & mav.MAVLINK_IFLAG_SIGNED
    checker = ref(255, 0, key=KEY)
    (msg,) = checker.parse_buffer(frame) or []
    assert msg.get_type() == "STATUSTEXT" and msg._signed
    strict = MavCodec(signing_key=bytes(32))
    assert strict.feed(frame) == [] and strict.counters == {"decoded": 0, "bad_signature": 1}


def test_junk_crc_and_truncation_are_counted_never_raised() -> None:
    codec = MavCodec()
    good = adsb_bytes(ref())
    corrupt = bytearray(good)
    corrupt[15] ^= 0xFF
    events = codec.feed(b"\x00\x11\x22" + bytes(corrupt) + good)
    assert len(events) == 1
    c = codec.counters
    assert c["bad_prefix"] >= 1 and c["bad_crc"] == 1
    # A datagram ending mid-frame is dropped, not glued to the next datagram.
    assert codec.feed(good[:20], datagram=True) == []
    assert codec.counters["truncated"] == 1
    assert len(codec.feed(good, datagram=True)) == 1
    # On a stream (serial) the pieces join.
    assert codec.feed(good[:20]) == [] and len(codec.feed(good[20:])) == 1


def test_unknown_message_ids_are_counted() -> None:
    good = bytearray(adsb_bytes(ref()))
    good[7:10] = (0x77, 0x77, 0x07)  # message id 0x077777: not in the dialect
    codec = MavCodec()
    assert codec.feed(bytes(good)) == []
    assert codec.counters.get("unknown_message", 0) + codec.counters.get("bad_crc", 0) == 1


def test_load_signing_key(tmp_path: Path) -> None:
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    hexed = tmp_path / "hex.key"
    hexed.write_text(KEY.hex().upper() + "\n")
    assert load_signing_key(raw) == KEY == load_signing_key(hexed)
    bad = tmp_path / "bad.key"
    bad.write_text("not a key")
    with pytest.raises(LinkError, match=r"bad\.key.*32 raw bytes or 64 hex"):
        load_signing_key(bad)
    with pytest.raises(LinkError, match="cannot read"):
        load_signing_key(tmp_path / "missing.key")
    with pytest.raises(ValueError, match="32 bytes"):
        MavCodec(signing_key=b"short")


def test_a_forged_frame_cannot_lock_out_the_real_sender() -> None:
    """pymavlink alone would record the forged frame's timestamp before checking its HMAC."""
    codec = MavCodec(signing_key=KEY)
    forger = ref(1, 1, key=bytes(32))
    forger.signing.timestamp = signing_timestamp_10us(1.9e9)  # far in the future
    real = ref(1, 1, key=KEY)
    assert codec.feed(adsb_bytes(forger)) == []
    (r,) = codec.feed(adsb_bytes(real))
    assert isinstance(r, TrafficReport)
    assert codec.counters["bad_signature"] == 1


def test_receive_reports_the_signature_link_id() -> None:
    a, b = ref(1, 1, key=KEY), ref(1, 1, key=KEY)
    b.signing.link_id = 9
    signed = MavCodec(signing_key=KEY).receive(adsb_bytes(a) + adsb_bytes(b, ICAO_address=7))
    assert [(r.event.system_id, r.link_id) for r in signed] == [(1, 0), (1, 9)]
    assert isinstance(signed[1].event, TrafficReport) and signed[1].event.icao_address == 7
    # Without a key the signature is not checked, so it names nothing.
    (plain,) = MavCodec().receive(adsb_bytes(ref(1, 1, key=KEY)))
    assert plain.link_id is None


def test_streams_keep_their_own_partial_frames() -> None:
    codec = MavCodec(signing_key=KEY)
    one, two = adsb_bytes(ref(1, 1, key=KEY)), adsb_bytes(ref(2, 1, key=KEY), ICAO_address=5)
    assert codec.receive(one[:11], stream="a") == []
    (r2,) = codec.receive(two, stream="b")  # whole, between the pieces of the other
    (r1,) = codec.receive(one[11:], stream="a")
    assert (r1.event.system_id, r2.event.system_id) == (1, 2)
    # Signing state is shared: a frame replayed on another stream is still a replay.
    assert codec.receive(one, stream="b") == [] and codec.counters["bad_signature"] == 1
    # An ended stream's partial frame is gone; the default stream never mixed in.
    assert codec.receive(two[:30], stream="c") == []
    codec.end_stream("c")
    assert codec.receive(two[30:], stream="c") == []
    assert codec.feed(adsb_bytes(ref(3, 1, key=KEY)))[0].system_id == 3


def test_mission_item_reached_and_protocol_messages_with_extension_fields() -> None:
    codec = MavCodec(system_id=1, component_id=1)
    reached = codec.encode(MissionItemReached(seq=4))
    ack = codec.pack(
        mav.MAVLink_mission_ack_message(255, 190, 0, 0), extension=(77).to_bytes(4, "little")
    )
    assert ack[4] == (reached[4] + 1) % 256  # one sequence for events and packed messages
    got_reached, got_ack = ref_decode(reached + ack)
    assert got_reached.seq == 4
    assert got_ack.get_type() == "MISSION_ACK" and got_ack.target_system == 255
    # MISSION_ACK: target_system, target_component, type, mission_type, then opaque_id
    # (uint32, common.xml); MAVLink 2 drops the trailing zeros.
    payload = ack[10 : 10 + ack[1]].ljust(8, b"\0")
    assert payload[4:8] == (77).to_bytes(4, "little")
    plain = codec.pack(mav.MAVLink_mission_ack_message(255, 190, 0, 0))
    assert ref_decode(plain)[0].get_type() == "MISSION_ACK"
