"""Issue 10, the traffic picture end to end (items 2, 6, 7 and 13): the real daemon flies
the head-on against the simulated autopilot (real pymavlink bytes, real MAVSDK,
127.0.0.1) while other transponders talk: a spoofer that captures the intruder's ICAO
address and drifts away at 200 m/s, our own ADS-B out that nobody configured, a
transponder that says it is 0x000000, and a flood of 5,000 addresses at 200 reports a
second.

What the pilot sees: the real intruder is avoided every time, the avoidance is not
taken down early, the ground station is told what the traffic picture made of it, and
nothing is uploaded for a track that is not a threat."""

from __future__ import annotations

import asyncio
import dataclasses
import math
import os
from pathlib import Path

import pytest
from failsafe import CPA_S, Figures, Rig, percentile, rss_mb, run

from sepassured.mavlink.codec import MavCodec
from sepassured.model.missions import Flavour
from sepassured.sim.adsb import IntruderIdentity
from sepassured.sim.flood import Flood

SPOOF_DRIFT_MPS = 200.0
SPOOF_RATE_HZ = 5.0


async def icao_capture(rig: Rig) -> Figures:
    """Once the avoidance is up, a spoofer sends the intruder's ICAO address at 5 Hz from
    where the intruder is, drifting sideways at 200 m/s (issue 10 item 2: the real
    reports were then dropped as position jumps and the mission restored 6 s later)."""
    await rig.start_daemon()
    injector = rig.start_traffic()
    await rig.until(rig.avoidances, 60.0, "avoidance upload")
    t_spoof = rig.t
    real = rig.intruder()
    vx, vy, vz = real.velocity_mps
    x, y, z = real.position_m
    spoof = dataclasses.replace(
        real,
        id="spoof",
        position_m=(x - SPOOF_DRIFT_MPS * t_spoof, y, z),
        velocity_mps=(vx + SPOOF_DRIFT_MPS, vy, vz),
    )
    ident = IntruderIdentity(icao_address=rig.intruder_icao(), callsign="SPOOF")
    emitter = rig.emit(
        lambda t: spoof, ident, rate_hz=SPOOF_RATE_HZ, start_s=t_spoof, stop_s=CPA_S + 20.0
    )
    most = 0

    def count_tracks() -> bool:
        nonlocal most
        assert rig.daemon is not None
        most = max(most, len(rig.daemon.traffic))
        return False

    rig.background(rig.until(count_tracks, 1e9, "never"), "count-tracks")
    score = await rig.fly_encounter()
    return rig.figures(
        "ICAO capture, spoofer drifting at 200 m/s",
        score,
        spoofed=emitter.sent,
        real=injector.stats.sent,
        most_tracks=most,
    )


def avoided_once_and_restored_after_the_cpa(rig: Rig, figures: Figures) -> None:
    """The head-on flown as a pilot wants it: separation kept over the whole flight (the
    restore included), one avoidance and one restore (none taken down early and flown
    again), the operator's mission back."""
    assert figures.los_s == 0.0 and figures.min_ratio >= 1.1, figures
    assert rig.t0 is not None
    sent = rig.ap.uploads
    assert len(sent) == 2, [f"{u.time_s - rig.t0:.1f}" for u in sent]
    assert rig.holds(rig.operator)
    assert rig.gcs.texts()[-1] == "DAA: clear of traffic, mission restored"


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_a_captured_icao_keeps_the_real_intruder_avoided(tmp_path: Path, flavour: Flavour) -> None:
    """Item 2: both hypotheses are kept and avoided, the ground station is told of the
    split, the avoidance stays up until the real intruder has passed."""

    async def main() -> None:
        async with Rig(flavour, tmp_path) as rig:
            figures = await icao_capture(rig)
            avoided_once_and_restored_after_the_cpa(rig, figures)
            icao = f"{rig.intruder_icao():06X}"
            assert f"DAA: {icao} in 2 places, avoiding both" in rig.gcs.texts()
            assert int(figures.notes["most_tracks"]) >= 2  # the spoof did not replace it
            assert int(figures.notes["spoofed"]) > int(figures.notes["real"])

    run(main())


async def own_transponder(rig: Rig) -> Figures:
    """Our own ADS-B out heard as traffic (``own_icao`` not set), 1 Hz with the 91.227
    errors, through the whole head-on (issue 10 item 7: 'no safe path' and an 87-item
    upload every 6 s)."""
    await rig.start_daemon()
    ident = IntruderIdentity(icao_address=0xC0FFEE, callsign="OWNSHIP")
    emitter = rig.emit(rig.ownship_truth, ident, rate_hz=1.0, start_s=-math.inf)
    rig.start_traffic()
    score = await rig.fly_encounter()
    return rig.figures("own ADS-B out, not configured", score, own_reports=emitter.sent)


OWN_ICAO = "C0FFEE"
OWN_FOUND_WITHIN_S = 30.0
"""tests/test_traffic_own.py: found after 10 s, 95 % within 15 s, at worst 28 s."""
OWN_FORGOTTEN_S = 3.0
"""After it is found: a report interval and a replan tick for the picture to follow."""


def acted_on(rig: Rig, icao: str) -> list[float]:
    """When an upload made for ``icao`` was accepted by the autopilot (from the log)."""
    return [
        float(line.split()[0])
        for line in rig.log.having("result=ok")
        if f"intruder {icao}" in line or f"vs {icao}" in line
    ]


@pytest.fixture(scope="module")
def own(tmp_path_factory: pytest.TempPathFactory) -> tuple[Figures, list[str], list[float]]:
    async def main() -> tuple[Figures, list[str], list[float]]:
        async with Rig("ardupilot", tmp_path_factory.mktemp("own")) as rig:
            figures = await own_transponder(rig)
            assert rig.t0 is not None
            found = rig.gcs.first(f"DAA: {OWN_ICAO} flies with us: own ADS-B? ignored")
            assert found is not None, rig.gcs.texts()
            avoided_f10000 = figures.los_s == 0.0 and figures.min_ratio >= 1.1
            assert avoided_f10000 and rig.holds(rig.operator), figures
            acts = [t - found for t in acted_on(rig, OWN_ICAO)]
            return figures, rig.gcs.texts(), [found - rig.t0, *acts]

    result: tuple[Figures, list[str], list[float]] = run(main())
    return result


def test_our_own_transponder_is_recognised_and_ignored(
    own: tuple[Figures, list[str], list[float]],
) -> None:
    """Item 7 (the ownship's own ADS-B out, ``own_icao`` not set: 'no safe path' and an
    87-item upload every 6 s): found, the ground station told, nothing more flown for
    it, the real head-on avoided."""
    _, texts, (found_s, *acts) = own
    assert found_s <= OWN_FOUND_WITHIN_S, (found_s, texts)
    assert all(t <= OWN_FORGOTTEN_S for t in acts), (acts, texts)


def test_nothing_is_flown_for_our_own_transponder_before_it_is_recognised(
    own: tuple[Figures, list[str], list[float]],
) -> None:
    _, texts, (_, *acts) = own
    assert acts == [], (acts, texts)
    assert not any(OWN_ICAO in t and "flies with us" not in t for t in texts), texts


async def icao_zero(rig: Rig) -> Figures:
    """A transponder that says it is 0x000000 flies 1 km to the side of the head-on
    (issue 10 item 13: accepted as a track)."""
    await rig.start_daemon()
    real = rig.intruder()
    x, y, z = real.position_m
    beside = dataclasses.replace(real, id="zero", position_m=(x + 1000.0, y, z))
    zero = IntruderIdentity(icao_address=0, callsign="ZERO")
    emitter = rig.emit(lambda t: beside, zero, rate_hz=1.0, start_s=0.0, stop_s=CPA_S + 20.0)
    rig.start_traffic()
    seen_zero = False

    def look() -> bool:
        nonlocal seen_zero
        assert rig.daemon is not None
        seen_zero = seen_zero or rig.daemon.traffic.get(0) is not None
        return False

    rig.background(rig.until(look, 1e9, "never"), "look")
    score = await rig.fly_encounter()
    return rig.figures("ICAO 0x000000", score, zero_reports=emitter.sent, tracked=seen_zero)


def test_icao_zero_is_never_a_track(tmp_path: Path) -> None:
    """Item 13: every report of 0x000000 refused, the real head-on flown as without it."""

    async def main() -> None:
        async with Rig("px4", tmp_path) as rig:
            figures = await icao_zero(rig)
            assert rig.daemon is not None
            assert figures.notes["tracked"] == "False"
            refused = rig.daemon.drop_counters().get("traffic.zero_icao", 0)
            assert refused >= int(figures.notes["zero_reports"]) - 2, rig.daemon.drop_counters()
            avoided_once_and_restored_after_the_cpa(rig, figures)
            assert not any("000000" in t for t in rig.gcs.texts())

    run(main())


FLOOD_ICAOS = 5000
FLOOD_RATE_HZ = 200.0
FLOOD_SCALE = float(os.environ.get("SEPASSURED_FAILSAFE_FLOOD_SCALE", "4"))
"""The flood's clock: 200 reports a simulated second are FLOOD_SCALE x 200 a wall second
for the machine (4 x the issue's load by default), so the tick times are an upper bound."""
FLOOD_RSS_MAX_MB = 50.0
"""The table is bounded (``max_tracks``): the flood's memory is a few MB (+5 measured)."""


async def flood(rig: Rig) -> Figures:
    """5,000 distinct addresses at 200 reports a second within 20 NM, from the start of
    the head-on until after its closest approach (issue 10 item 6: ticks of 204-654 ms,
    the first 64 tracks kept whoever they were, six 86-item best-effort uploads)."""
    daemon = await rig.start_daemon()
    rss0 = rss_mb()
    crowd = Flood(rig.encounter.frame, icaos=FLOOD_ICAOS, rate_hz=FLOOD_RATE_HZ, seed=3)
    codec = MavCodec(system_id=88, component_id=156)
    loop = asyncio.get_running_loop()
    tx, _ = await loop.create_datagram_endpoint(
        asyncio.DatagramProtocol, remote_addr=("127.0.0.1", rig.ap.ports[0])
    )
    sent = 0
    kept = 0
    looks = 0
    real = rig.intruder_icao()

    async def send() -> None:
        nonlocal sent, kept, looks
        t_prev = 0.0
        while rig.t < CPA_S + 10.0:
            await asyncio.sleep(0.1)
            t = rig.t
            for _, report in crowd.reports(t_prev, t):
                tx.sendto(codec.encode(report))
                sent += 1
            t_prev = t
            if t > 10.0:  # the real intruder, once heard, is never pushed out
                looks += 1
                kept += daemon.traffic.get(real) is not None

    ticks0 = len(daemon.history)
    rig.start_traffic()
    flooding = rig.background(send(), "flood")
    score = await rig.fly_encounter()
    await flooding
    tx.close()
    ticks = [r.tick_ms for r in list(daemon.history)[ticks0:]]
    return rig.figures(
        f"flood: {FLOOD_ICAOS} ICAOs at {FLOOD_RATE_HZ:g}/s",
        score,
        flood_reports=sent,
        flood_tick_p50_p99_ms=f"{percentile(ticks, 50):.1f} / {percentile(ticks, 99):.1f}",
        rss_growth_in_flood_mb=f"{rss_mb() - rss0:+.1f}",
        real_kept=f"{kept}/{looks}",
        table_full=daemon.traffic.counters.get("table_full", 0),
    )


@pytest.mark.slow
def test_a_flood_of_5000_addresses_keeps_the_real_head_on_avoided(tmp_path: Path) -> None:
    async def main() -> None:
        async with Rig("ardupilot", tmp_path) as rig:
            figures = await flood(rig)
            assert rig.daemon is not None
            kept, looks = map(int, figures.notes["real_kept"].split("/"))
            assert looks > 0 and kept == looks, figures  # never pushed out of the table
            assert int(figures.notes["table_full"]) > 0  # the table was full, and bounded
            assert figures.los_s == 0.0 and figures.min_ratio >= 1.1, figures
            icao = f"{rig.intruder_icao():06X}"
            assert f"DAA: avoiding {icao}" in rig.gcs.texts()
            assert float(figures.notes["rss_growth_in_flood_mb"]) < FLOOD_RSS_MAX_MB, figures
            assert rig.holds(rig.operator)

    run(main(), FLOOD_SCALE)
