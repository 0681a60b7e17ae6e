"""Tracks survive spoofing (issue 10, item 2): reports of one ICAO address from two places
keep both as tracks, the real intruder is never lost, and the guardian avoids it.

All reports come from the simulator's ADS-B generator at the 14 CFR 91.227 minimums
(NACp 8, NACv 1, 2 % dropouts, up to 0.6 s latency) on a virtual clock.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sepassured import separation
from sepassured.airframe import AirframeConfig, airframe_for
from sepassured.config import GuardianConfig
from sepassured.flightpath import predicted_nodes, route_ahead
from sepassured.geo import Geodetic, PathFrame
from sepassured.guardian import Guardian
from sepassured.model.events import TrafficReport
from sepassured.model.plan import IntruderState, PlannerSettings, Separation
from sepassured.model.tracks import OwnshipState, TrafficConfig
from sepassured.sim.adsb import AdsbErrorModel, AdsbGenerator, IntruderIdentity
from sepassured.sim.flood import leg_along, ownship_at
from sepassured.traffic import TrackTable, intruders
from sepassured.units import FT_M, KT_MPS

ALT_M = 1000.0
FRAME = PathFrame.from_origin(47.0, 8.0, ALT_M, 0.0)  # y north, x east
ICAO = 0xABC001
IDENT = IntruderIdentity(icao_address=ICAO, callsign="REAL")
SPEED = 29 * KT_MPS
SEP = Separation(horizontal_m=4000 * FT_M, vertical_m=500 * FT_M)
AIRFRAME = airframe_for("ardupilot", AirframeConfig(cruise_airspeed_mps=SPEED))


def ownship(t_s: float) -> OwnshipState:
    return ownship_at(FRAME, t_s, SPEED)


def head_on(t_s: float, start_m: float = 9000.0) -> IntruderState:
    """The real intruder, head-on along the ownship's track at 60 m/s."""
    position = (0.0, start_m - 60.0 * t_s, ALT_M)
    return IntruderState(id="R", position_m=position, velocity_mps=(0.0, -60.0, 0.0), time_s=t_s)


def spoof(t_s: float, claims_real_velocity: bool, start_m: float = 9000.0) -> IntruderState:
    """Sent with the real one's address from where it is, drifting east at 200 m/s."""
    velocity = (0.0, -60.0, 0.0) if claims_real_velocity else (200.0, -60.0, 0.0)
    position = (200.0 * t_s, start_m - 60.0 * t_s, ALT_M)
    return IntruderState(id="S", position_m=position, velocity_mps=velocity, time_s=t_s)


class Air:
    """The real intruder at 1 Hz and the spoofer at 5 Hz, both with ICAO ``ICAO``."""

    def __init__(self, seed: int, claims_real_velocity: bool, start_m: float = 9000.0) -> None:
        self.real = AdsbGenerator(FRAME, AdsbErrorModel(), seed=seed, identities={"R": IDENT})
        self.fake = AdsbGenerator(
            FRAME,
            AdsbErrorModel(dropout_probability=0.0),
            seed=seed + 1000,
            identities={"S": IDENT},
        )
        self.claims = claims_real_velocity
        self.start_m = start_m

    def reports(self, step: int) -> tuple[float, list[TrafficReport]]:
        """The reports received at the ``step``-th fifth of a second."""
        t = step * 0.2
        out = self.fake.reports([spoof(t, self.claims, self.start_m)], t)
        if step % 5 == 0:
            out = self.real.reports([head_on(t, self.start_m)], t) + out
        return t, out


def nearest_m(intr: tuple[IntruderState, ...], truth: IntruderState, t_s: float) -> float:
    p = np.array(truth.position_at(t_s))
    return min((float(np.linalg.norm(np.array(i.position_m) - p)) for i in intr), default=math.inf)


@pytest.mark.parametrize("claims_real_velocity", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_a_spoofer_with_the_real_address_never_hides_the_real_intruder(
    seed: int, claims_real_velocity: bool
) -> None:
    cfg = TrafficConfig()
    table = TrackTable(cfg)
    air = Air(seed, claims_real_velocity)
    worst_after_split = 0.0
    for step in range(60 * 5):
        t, reports = air.reports(step)
        for r in reports:
            table.update(r, t, ownship(t))
        if step % 5 == 4:  # a tick, between the real reports
            now = t + 0.1
            intr = intruders(table.prune(now, ownship(now)), FRAME, cfg, now, ownship(now))
            real_m = nearest_m(intr, head_on(now), now)
            fake_m = nearest_m(intr, spoof(now, claims_real_velocity), now)
            # While the two are close they share one track (it is near both); from the
            # split on each has its own, and the planner gets both.
            assert real_m < 1000.0 and fake_m < 1000.0, (now, real_m, fake_m)
            if now > 5.0:
                worst_after_split = max(worst_after_split, real_m)
                assert len(intr) == 2 and {i.id for i in intr} == {"ABC001", "ABC001/1"}
    assert worst_after_split < 400.0
    alerts = table.drain_alerts()
    assert [a.kind for a in alerts] == ["icao_split"] and alerts[0].icao_address == ICAO
    # the real one's first report off the shared track was held, its next one confirmed it
    assert table.counters["new_hypothesis"] == 1 and table.counters["position_jump"] == 1
    assert "out_of_order" not in table.counters


@pytest.mark.fast
def test_two_real_aircraft_with_one_address_are_both_tracked() -> None:
    """A genuine clash: two aircraft 5 km apart transmit the same ICAO address."""
    cfg = TrafficConfig()
    table = TrackTable(cfg)
    east = IntruderIdentity(icao_address=ICAO, callsign="ONE")
    west = IntruderIdentity(icao_address=ICAO, callsign="TWO")
    gen = AdsbGenerator(FRAME, AdsbErrorModel(), seed=5, identities={"E": east, "W": west})

    def truths(t: float) -> list[IntruderState]:
        return [
            IntruderState(
                id="E",
                position_m=(2500.0, 9000.0 - 50 * t, 900.0),
                velocity_mps=(0, -50, 0),
                time_s=t,
            ),
            IntruderState(
                id="W",
                position_m=(-2500.0 + 40 * t, 6000.0, 1100.0),
                velocity_mps=(40, 0, 0),
                time_s=t,
            ),
        ]

    for k in range(120):
        t = float(k)
        for r in gen.reports(truths(t), t):
            table.update(r, t, ownship(t))
        now = t + 0.5
        intr = intruders(table.prune(now, ownship(now)), FRAME, cfg, now, ownship(now))
        # the second aircraft's first report is held, its next one (here the third: both
        # of the second second's reports are lost) confirms it
        if k >= 2:
            assert len(intr) == 2, (k, [i.id for i in intr])
            for truth in truths(now):
                assert nearest_m(intr, truth, now) < 400.0
    assert table.counters["new_hypothesis"] == 1 and len(table.drain_alerts()) == 1


def test_the_guardian_keeps_avoiding_the_real_intruder_under_the_spoofer() -> None:
    """The attack of issue 10: the avoidance was restored 6 s after it was uploaded and
    the real intruder never avoided again. Now the planner gets the real intruder's own
    track beside the spoofer's, each upload clears it, and nothing is restored while it
    is still coming."""
    cfg = TrafficConfig()
    g = Guardian(
        config=GuardianConfig(horizon_m=30_000, min_upload_interval_s=0),
        separation_minima=SEP,
        planner=PlannerSettings(nodes=40),
        airframe=AIRFRAME,
    )
    g.set_operator_mission(leg_along(FRAME, 20_000.0))
    table = TrackTable(cfg)
    air = Air(seed=3, claims_real_velocity=True, start_m=15_000.0)
    actions: list[str] = []
    uploads_checked = 0
    for step in range(40 * 5):
        t, reports = air.reports(step)
        for r in reports:
            table.update(r, t, ownship(t))
        if step % 5 != 4:
            continue
        now = t + 0.1
        own = ownship(now)
        d = g.tick(now, own, table.picture(now, own), 1)
        actions.append(d.action)
        if d.action == "upload":
            assert d.mission is not None and d.current_index is not None
            here = Geodetic(own.lat_deg, own.lon_deg, own.alt_msl_m)
            route = route_ahead(here, d.mission, d.current_index, ALT_M, AIRFRAME, "ardupilot")
            nodes = predicted_nodes(FRAME, route, now, 30_000, AIRFRAME)
            # the tracks the planner got: the real one is among them, and avoided
            seen = intruders(table.prune(now, own), FRAME, cfg, now, own, time_s=now)
            truth = head_on(now, 15_000.0)
            real = min(seen, key=lambda i: nearest_m((i,), truth, now))
            assert nearest_m((real,), truth, now) < 1000.0
            assert separation.check(nodes, [real], SEP).safe, now
            uploads_checked += 1
            g.confirm(d, True, now)
    assert uploads_checked >= 1 and "restore" not in actions, actions
