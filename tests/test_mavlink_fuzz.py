"""Fuzz: random, truncated and corrupted bytes and random field values never crash the
codec, the track table or the link, and no invalid track is ever admitted."""

from __future__ import annotations

import asyncio
import math
import random
import socket
from collections.abc import Sequence
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.mavlink.codec import MavCodec
from sepassured.mavlink.link import Link
from sepassured.model.events import (
    OBSTACLE_EMITTERS,
    SURFACE_EMITTERS,
    AdsbFlag,
    LinkState,
    TrafficReport,
)
from sepassured.model.tracks import Track
from sepassured.traffic import MAX_ALT_M, MIN_ALT_M, TrackTable

KEY = bytes(range(32))

u8, u16, u32 = st.integers(0, 2**8 - 1), st.integers(0, 2**16 - 1), st.integers(0, 2**32 - 1)
i16, i32 = st.integers(-(2**15), 2**15 - 1), st.integers(-(2**31), 2**31 - 1)
near = st.integers(469_000_000, 471_000_000)  # latitudes near the ownship, in degE7

adsb_fields = st.tuples(
    st.one_of(st.integers(0, 0xFFFFFF), u32),
    st.one_of(near, i32),
    st.one_of(st.integers(79_000_000, 81_000_000), i32),
    u8,
    st.one_of(st.integers(-1_000_000, 5_000_000), i32),
    u16,
    u16,
    i16,
    st.binary(max_size=9),
    st.one_of(st.integers(0, 20), u8),
    st.one_of(st.integers(0, 6), u8),
    st.one_of(st.just(0x1F), u16),
    u16,
)


def adsb_frame(fields: tuple[object, ...], sysid: int, v1: bool, key: bytes | None) -> bytes:
    m = mav.MAVLink(None, srcSystem=sysid, srcComponent=1)
    if key is not None:
        m.signing.secret_key = key
        m.signing.sign_outgoing = True
        m.signing.timestamp = 10**12
    return bytes(m.adsb_vehicle_encode(*fields).pack(m, force_mavlink1=v1))


chunk = st.one_of(
    st.binary(max_size=300).map(lambda b: ("junk", b)),
    st.tuples(adsb_fields, st.integers(1, 255), st.booleans()).map(lambda t: ("frame", t)),
    st.tuples(adsb_fields, st.integers(1, 60)).map(lambda t: ("truncated", t)),
    st.tuples(adsb_fields, st.integers(0, 60), u8).map(lambda t: ("corrupted", t)),
)


def render(item: tuple[str, Any], key: bytes | None = None) -> bytes:
    kind, value = item
    if kind == "junk":
        return bytes(value)
    if kind == "frame":
        fields, sysid, v1 = value
        return adsb_frame(fields, sysid, v1, key)
    fields, n, *rest = value
    frame = bytearray(adsb_frame(fields, 7, False, key))
    if kind == "truncated":
        return bytes(frame[: min(n, len(frame) - 1)])
    frame[n % len(frame)] ^= rest[0] or 1
    return bytes(frame)


def assert_valid(track: Track, table: TrackTable, now_s: float) -> None:
    cfg = table.config
    numbers = (track.lat_deg, track.lon_deg, track.alt_msl_m, track.time_s, *track.velocity_ned_mps)
    assert all(math.isfinite(v) for v in numbers)
    assert 0 <= track.icao_address <= 0xFFFFFF
    assert -90 <= track.lat_deg <= 90 and -180 <= track.lon_deg <= 180
    assert not (track.lat_deg == 0 and track.lon_deg == 0)
    assert MIN_ALT_M <= track.alt_msl_m <= MAX_ALT_M
    assert track.emitter_type not in SURFACE_EMITTERS | OBSTACLE_EMITTERS
    assert track.ground_speed_mps <= cfg.max_speed_mps + 1e-9
    assert abs(track.velocity_ned_mps[2]) <= cfg.max_vertical_speed_mps + 1e-9
    assert now_s - track.time_s <= cfg.timeout_s
    if not track.velocity_known:
        assert track.velocity_ned_mps[:2] == (0.0, 0.0)


def _check_reports(events: Sequence[object], table: TrackTable, now_s: float) -> None:
    for ev in events:
        if isinstance(ev, TrafficReport):
            got = table.update(ev, now_s)
            if isinstance(got, Track):
                assert ev.flags & AdsbFlag.VALID_COORDS and ev.flags & AdsbFlag.VALID_ALTITUDE
                assert_valid(got, table, now_s)
    for tr in table.prune(now_s):
        assert_valid(tr, table, now_s)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(chunk, max_size=12), st.booleans())
def test_codec_and_table_never_crash_nor_admit_junk(
    items: list[tuple[str, object]], datagram: bool
) -> None:
    codec, table = MavCodec(), TrackTable()
    now = 1000.0
    for item in items:
        events = codec.feed(render(item), datagram=datagram)
        _check_reports(events, table, now)
        now += 0.5
    # The parser is still in sync afterwards: a clean frame decodes.
    codec.feed(b"", datagram=True)
    tail = codec.feed(
        adsb_frame((1, 1, 1, 0, 0, 0, 0, 0, b"", 0, 0, 0, 0), 1, False, None), datagram=True
    )
    assert datagram is False or len(tail) == 1


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(chunk, max_size=8))
def test_signed_codec_never_crashes(items: list[tuple[str, object]]) -> None:
    codec = MavCodec(signing_key=KEY)
    for i, item in enumerate(items):
        events = codec.feed(render(item, key=KEY if i % 2 else None), datagram=True)
        for ev in events:
            assert isinstance(ev, TrafficReport)


anything = st.one_of(
    st.none(), st.floats(allow_nan=True, allow_infinity=True), st.integers(-(10**12), 10**12)
)


@settings(max_examples=400, deadline=None)
@given(
    icao=st.integers(-10, 2**32),
    lat=anything,
    lon=anything,
    alt=anything,
    hdg=anything,
    gs=anything,
    vs=anything,
    tslc=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 300)),
    flags=st.integers(0, 2**16 - 1),
    emitter=st.integers(0, 255),
    alt_type=st.integers(0, 3),
    callsign=st.text(max_size=12),
)
def test_random_report_values_never_admit_an_invalid_track(
    icao: int,
    lat: Any,
    lon: Any,
    alt: Any,
    hdg: Any,
    gs: Any,
    vs: Any,
    tslc: float,
    flags: int,
    emitter: int,
    alt_type: int,
    callsign: str,
) -> None:
    table = TrackTable()
    report = TrafficReport(
        icao_address=icao,
        lat_deg=lat,
        lon_deg=lon,
        altitude_m=alt,
        heading_deg=hdg,
        ground_speed_mps=gs,
        vertical_speed_mps=vs,
        tslc_s=tslc,
        flags=flags,
        emitter_type=emitter,
        altitude_type=alt_type,
        callsign=callsign,
    )
    _check_reports([report], table, 50.0)
    assert sum(table.counters.values()) >= 1


@pytest.mark.fast
def test_link_survives_a_storm_of_garbage_datagrams() -> None:
    rng = random.Random(1234)
    good = mav.MAVLink(None, srcSystem=42, srcComponent=156)
    valid = bytes(
        good.adsb_vehicle_encode(
            0x111111, 470000000, 80000000, 1, 500000, 0, 0, 0, b"OK", 1, 0, 0x1F, 0
        ).pack(good)
    )
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))

    async def main() -> Link:
        link = Link("udpin:127.0.0.1:0", heartbeat_period_s=0.05)
        task = asyncio.create_task(link.run())
        await link.wait_state(LinkState.WAITING, timeout_s=2.0)
        assert link.local_address is not None
        for i in range(400):
            if i % 20 == 0:  # let the loop drain the socket (its buffer holds ~200 datagrams)
                await asyncio.sleep(0.005)
            choice = rng.random()
            if choice < 0.4:
                data = rng.randbytes(rng.randint(0, 400))
            elif choice < 0.7:
                data = valid[: rng.randint(0, len(valid) - 1)]
            else:
                buf = bytearray(valid)
                for _ in range(rng.randint(1, 4)):
                    buf[rng.randrange(len(buf))] = rng.randrange(256)
                data = bytes(buf)
            sock.sendto(data, link.local_address)
        sock.sendto(valid, link.local_address)
        async with asyncio.timeout(3.0):
            while True:
                ev = await link.recv()
                if (
                    isinstance(ev, TrafficReport)
                    and ev.icao_address == 0x111111
                    and ev.callsign == "OK"
                ):
                    break
        assert link.state is LinkState.WAITING
        link.close()
        await asyncio.wait_for(task, 2.0)
        return link

    try:
        link = asyncio.run(main())
    finally:
        sock.close()
    c = link.counters
    assert c.get("internal_error", 0) == 0 and c.get("parser_error", 0) == 0
    assert c.get("truncated", 0) + c.get("bad_crc", 0) + c.get("bad_prefix", 0) > 100
