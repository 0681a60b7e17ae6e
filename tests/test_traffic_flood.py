"""Bounded work under load (issue 10, item 6): under a flood of addresses the table keeps
the tracks that matter, not the first to arrive, and the planner gets a bounded number
of the most threatening. Times are measured by ``python3 -m sepassured.sim.flood``
(a benchmark), not here."""

from __future__ import annotations

import pytest

from sepassured.geo import PathFrame
from sepassured.model.tracks import TrafficConfig
from sepassured.sim import flood
from sepassured.sim.flood import HEAD_ON_ICAO, Flood, head_on, ownship_at, real_reporter
from sepassured.traffic import TrackTable, intruders, rank

pytestmark = pytest.mark.fast

FRAME = PathFrame.from_origin(47.0, 8.0, flood.ALT_M, 0.0)
REAL_ID = f"{HEAD_ON_ICAO:06X}"


def _fly(table: TrackTable, seconds: int, *, real_from_s: float = 0.0, seed: int = 0) -> list[str]:
    """Flood and head-on into ``table`` as the daemon would; the planner's first id at
    every tick once the real intruder is on the air."""
    cfg = table.config
    storm = Flood(FRAME, seed=seed)
    real = real_reporter(FRAME, seed=seed + 1)
    firsts = []
    for second in range(seconds):
        t0 = float(second)
        arrivals = storm.reports(t0, t0 + 1.0)
        if t0 >= real_from_s:
            arrivals += [(t0 + 0.5, r) for r in real.reports([head_on(t0 + 0.5)], t0 + 0.5)]
        for t, report in sorted(arrivals, key=lambda tr: tr[0]):
            table.update(report, t, ownship_at(FRAME, t))
        now = t0 + 0.999
        own = ownship_at(FRAME, now)
        planned = intruders(table.prune(now, own), FRAME, cfg, now, own)
        assert len(table) <= cfg.max_tracks and len(planned) <= cfg.max_planner_intruders
        if t0 >= real_from_s + 1.0:  # one dropped report of the real one is allowed
            assert REAL_ID in [i.id for i in planned], second
            firsts.append(planned[0].id)
    return firsts


def test_the_real_threat_is_kept_under_a_flood_of_5000_addresses() -> None:
    table = TrackTable(TrafficConfig())
    firsts = _fly(table, 20)
    assert firsts.count(REAL_ID) == len(firsts)
    counters = table.counters
    # the table was full: newcomers were refused or pushed out less threatening tracks
    assert counters["table_full"] > 1000 and counters["evicted"] > 100
    assert len(table) == table.config.max_tracks


def test_a_real_threat_that_appears_in_a_full_table_gets_in_at_once() -> None:
    """The first 64 flood tracks fill the table 0.3 s into the flood; the real intruder
    first transmits 10 s later and is admitted on its first report."""
    table = TrackTable(TrafficConfig())
    _fly(table, 14, real_from_s=10.0, seed=3)
    real = table.get(HEAD_ON_ICAO)
    assert real is not None and real.first_seen_s < 11.0


def test_the_planner_gets_the_most_threatening_few() -> None:
    cfg = TrafficConfig(max_planner_intruders=5, max_tracks=200)
    table = TrackTable(cfg)
    storm = Flood(FRAME, icaos=150, rate_hz=150.0, seed=7)
    for t, report in storm.reports(0.0, 1.0):
        table.update(report, t, ownship_at(FRAME, t))
    own = ownship_at(FRAME, 1.0)
    live = table.prune(1.0, own)
    assert len(live) > 100
    planned = intruders(live, FRAME, cfg, 1.0, own)
    assert [i.id for i in planned] == [t.id for t in rank(live, own, 1.0, cfg)[:5]]
    assert [t.id for t in live[:5]] == [i.id for i in planned]  # prune ranks the same way
    # Without the ownship nothing can be ranked: the first five given.
    assert [i.id for i in intruders(live[::-1], FRAME, cfg, 1.0)] == [t.id for t in live[::-1][:5]]


def test_without_an_ownship_the_stalest_report_gives_way() -> None:
    cfg = TrafficConfig(max_tracks=10)
    table = TrackTable(cfg)
    storm = Flood(FRAME, icaos=30, rate_hz=10.0, seed=2)
    for t, report in storm.reports(0.0, 3.0):
        table.update(report, t)
    held = sorted(t.icao_address for t in table.tracks)
    assert held == [flood.FLOOD_ICAO_BASE + i for i in range(20, 30)]
    assert table.counters["evicted"] == 20


def test_the_benchmark_runs_and_keeps_the_real_threat(capsys: pytest.CaptureFixture[str]) -> None:
    assert flood.main(["--seconds", "3", "--icaos", "500", "--rate", "100"]) == 0
    out = capsys.readouterr().out
    assert "per report (update), us:" in out and "per tick (picture + intruders), ms:" in out
    assert "real head-on among the planner's intruders at 3 of 3 ticks" in out
