"""Our own transponder, not configured (issue 10, item 7): a track that flies with the
ownship is recognised and ignored, once and with a warning; aircraft passing close, or
flying alongside outside the reports' accuracy, are never taken for it.

Reports come from the simulator's ADS-B generator at the 91.227 minimums (NACp 8,
NACv 1, 2 % dropouts, up to 0.6 s latency); the ownship's positions at 10 Hz.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

import pytest

from sepassured.geo import PathFrame
from sepassured.model.events import AltitudeType
from sepassured.model.plan import IntruderState
from sepassured.model.tracks import OwnshipState, TrafficConfig
from sepassured.sim.adsb import AdsbErrorModel, AdsbGenerator, IntruderIdentity
from sepassured.sim.flood import ownship_from
from sepassured.traffic import DropReason, TrackTable

ALT_M = 400.0
FRAME = PathFrame.from_origin(47.0, 8.0, ALT_M, 0.0)
SPEED = 15.0
TURN_START_S, TURN_S, RATE = 40.0, 30.0, math.radians(3.0)
RADIUS = SPEED / RATE
OWN_ICAO = 0xC0FFEE
Truth = Callable[[float], IntruderState]


def own_truth(t: float) -> IntruderState:
    """North at 15 m/s, a 90-degree right turn at 3 deg/s from 40 s, then east."""
    if t < TURN_START_S:
        p, heading = (0.0, SPEED * t), 0.0
    elif t < TURN_START_S + TURN_S:
        heading = RATE * (t - TURN_START_S)
        p = (RADIUS * (1 - math.cos(heading)), SPEED * TURN_START_S + RADIUS * math.sin(heading))
    else:
        heading = math.pi / 2
        p = (RADIUS + SPEED * (t - TURN_START_S - TURN_S), SPEED * TURN_START_S + RADIUS)
    v = (SPEED * math.sin(heading), SPEED * math.cos(heading), 0.0)
    return IntruderState(id="X", position_m=(*p, ALT_M), velocity_mps=v, time_s=t)


def ownship(t: float) -> OwnshipState:
    """The latest GLOBAL_POSITION_INT (10 Hz) at ``t``."""
    return ownship_from(FRAME, own_truth(math.floor(t * 10) / 10))


def fly(
    truth: Truth,
    seed: int,
    seconds: int = 120,
    altitude_type: int = AltitudeType.GEOMETRIC,
    pictured: list[bool] | None = None,
) -> tuple[TrackTable, list[bool]]:
    """``truth``'s reports into a table beside the ownship; per second, whether the
    table held a track of it (and, into ``pictured``, whether the picture handed to the
    guardian had it)."""
    table = TrackTable(TrafficConfig())
    ident = {"X": IntruderIdentity(icao_address=OWN_ICAO, callsign="")}
    gen = AdsbGenerator(
        FRAME, AdsbErrorModel(), seed=seed, identities=ident, altitude_type=altitude_type
    )
    held = []
    for k in range(seconds):
        t = float(k)
        for r in gen.reports([truth(t)], t):
            table.update(r, t, ownship(t))
        shown = table.prune(t + 0.5, ownship(t))
        held.append(table.get(OWN_ICAO) is not None)
        if pictured is not None:
            pictured.append(any(tr.icao_address == OWN_ICAO for tr in shown))
    return table, held


@pytest.mark.parametrize("seed", range(8))
def test_our_own_transponder_is_found_and_ignored_once(
    seed: int, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.WARNING, logger="sepassured.traffic")
    pictured: list[bool] = []
    table, held = fly(own_truth, seed, pictured=pictured)
    found_at = held.index(False)
    assert 10 <= found_at <= 30, held  # 10 s of reports in a row at the least
    assert not any(held[found_at:])  # ignored from then on, through the turn
    # never handed to the guardian, not even before it was found: every report of it
    # so far flew with us
    assert not any(pictured), pictured
    assert table.own_transponders == {OWN_ICAO}
    alerts = table.drain_alerts()
    assert [(a.kind, a.icao_address) for a in alerts] == [("own_transponder", OWN_ICAO)]
    assert len(alerts[0].text) <= 50
    lines = [r.getMessage() for r in caplog.records if "C0FFEE" in r.getMessage()]
    assert len(lines) == 1 and "own_icao" in lines[0]
    assert table.counters[DropReason.OWN_TRANSPONDER] > 90


@pytest.mark.fast
def test_a_pressure_altitude_transponder_is_found_too() -> None:
    table, held = fly(own_truth, 3, seconds=40, altitude_type=AltitudeType.PRESSURE_QNH)
    assert not held[-1] and table.own_transponders == {OWN_ICAO}


def _offset(
    dx: float, dy: float, dz: float = 0.0, dvx: float = 0.0, dvy: float = 0.0, t0: float = 60.0
) -> Truth:
    """An aircraft at ``(dx, dy, dz)`` from the ownship at ``t0`` (path frame), flying the
    ownship's velocity plus ``(dvx, dvy)`` in a straight line (the ownship flies straight
    from 70 s on: these pass it then)."""
    base = own_truth(t0)

    def truth(t: float) -> IntruderState:
        own = own_truth(t0)
        vx, vy = own.velocity_mps[0] + dvx, own.velocity_mps[1] + dvy
        x = base.position_m[0] + dx + vx * (t - t0)
        y = base.position_m[1] + dy + vy * (t - t0)
        return IntruderState(
            id="X", position_m=(x, y, ALT_M + dz), velocity_mps=(vx, vy, 0.0), time_s=t
        )

    return truth


PASSING = {
    # (dx, dy, dz, dvx, dvy), the ownship flying east (+x) at 15 m/s from 70 s
    "overtaking at 10 m/s, 50 m abeam": (-600.0, 50.0, 0.0, 10.0, 0.0),
    "overtaken at 10 m/s, 30 m above": (600.0, -40.0, 30.0, -10.0, 0.0),
    "crossing at right angles": (350.0, -700.0, 0.0, -SPEED, 20.0),
    "head-on, 100 m to the side": (1500.0, 100.0, 0.0, -2 * SPEED - 20.0, 0.0),
    "alongside, 400 m abeam": (0.0, 400.0, 0.0, 0.0, 0.0),
    "alongside, 100 m above": (0.0, 0.0, 100.0, 0.0, 0.0),
}


@pytest.mark.parametrize("case", sorted(PASSING))
@pytest.mark.parametrize("seed", range(4))
def test_aircraft_passing_close_are_never_taken_for_the_ownship(case: str, seed: int) -> None:
    dx, dy, dz, dvx, dvy = PASSING[case]
    truth = _offset(dx, dy, dz, dvx, dvy, t0=80.0)
    # from 70 s (straight flight) until well past the closest approach
    table = TrackTable(TrafficConfig())
    ident = {"X": IntruderIdentity(icao_address=OWN_ICAO, callsign="")}
    gen = AdsbGenerator(FRAME, AdsbErrorModel(), seed=seed, identities=ident)
    for k in range(70, 200):
        t = float(k)
        for r in gen.reports([truth(t)], t):
            assert table.update(r, t, ownship(t)) != DropReason.OWN_TRANSPONDER, (case, t)
        assert any(tr.icao_address == OWN_ICAO for tr in table.prune(t + 0.5, ownship(t)))
    assert table.own_transponders == frozenset() and table.drain_alerts() == ()
    assert "own_transponder" not in table.counters


@pytest.mark.fast
def test_a_track_of_our_transponder_built_without_ownship_goes_once_it_is_back() -> None:
    table, _held = fly(own_truth, 1, seconds=30)
    assert table.own_transponders == {OWN_ICAO}
    ident = {"X": IntruderIdentity(icao_address=OWN_ICAO, callsign="")}
    gen = AdsbGenerator(FRAME, AdsbErrorModel(dropout_probability=0.0), seed=9, identities=ident)
    (r,) = gen.reports([own_truth(30.0)], 30.0)
    assert table.update(r, 30.0) is not DropReason.OWN_TRANSPONDER  # no ownship: traffic
    assert table.get(OWN_ICAO) is not None
    (r,) = gen.reports([own_truth(31.0)], 31.0)
    assert table.update(r, 31.0, ownship(31.0)) == DropReason.OWN_TRANSPONDER
    assert table.get(OWN_ICAO) is None
    # the same address far from us is traffic: whoever uses it there is not us
    far = IntruderState(
        id="X", position_m=(5000.0, 9000.0, ALT_M), velocity_mps=(0, -50, 0), time_s=32.0
    )
    (r,) = gen.reports([far], 32.0)
    assert table.update(r, 32.0, ownship(32.0)) is not DropReason.OWN_TRANSPONDER


@pytest.mark.fast
@pytest.mark.parametrize("seed", range(3))
def test_a_track_first_heard_at_the_ownship_is_shown_once_it_is_seen_elsewhere(
    seed: int,
) -> None:
    """Held out of the picture while every report flies with us (our transponder until
    proven otherwise), handed to the guardian from the first report outside the gates:
    an aircraft that leaves us at 20 m/s is traffic within seconds, and stays traffic."""
    truth = _offset(0.0, 0.0, 0.0, dvx=0.0, dvy=20.0, t0=75.0)
    table = TrackTable(TrafficConfig())
    ident = {"X": IntruderIdentity(icao_address=OWN_ICAO, callsign="")}
    gen = AdsbGenerator(FRAME, AdsbErrorModel(), seed=seed, identities=ident)
    pictured = []
    for k in range(75, 120):
        t = float(k)
        for r in gen.reports([truth(t)], t):
            table.update(r, t, ownship(t))
        pictured.append(any(tr.icao_address == OWN_ICAO for tr in table.prune(t + 0.5, ownship(t))))
    shown_at = pictured.index(True)
    assert shown_at <= 15, pictured  # 20 m/s: out of the ~175 m gates within 9 s
    assert all(pictured[shown_at:]), pictured
    assert table.own_transponders == frozenset()
