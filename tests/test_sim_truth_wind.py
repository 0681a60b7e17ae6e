"""The closed loop's true intruders (tracks given outright or scripted) and its wind."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sepassured.errors import InputError
from sepassured.model.plan import IntruderState
from sepassured.model.wind import Wind
from sepassured.scenario import bundled_scenario_path, load_scenario
from sepassured.sim.closedloop import SimOptions, run
from sepassured.sim.truth import Manoeuvre, TrueTrack, scripted_track
from sepassured.units import KT_MPS, NMI_M

TABLE3 = load_scenario(bundled_scenario_path("paper_table3"))
LEG = replace(
    TABLE3,
    end_m=(0.0, 2 * NMI_M, TABLE3.start_m[2]),
    intruders=(),
    settings=replace(TABLE3.settings, nodes=20),
)


@pytest.mark.fast
def test_wind_parses_as_pilots_say_it() -> None:
    w = Wind.parse("10@270")
    assert w.speed_mps == 10.0 and w.from_deg == 270.0
    east, north, up = w.enu_mps  # from the west: blows toward the east
    assert east == pytest.approx(10.0) and north == pytest.approx(0.0, abs=1e-12) and up == 0
    assert Wind.parse("19.4kt@360").speed_mps == pytest.approx(19.4 * KT_MPS)
    assert Wind.parse(" 5 m/s @ 90 ").enu_mps[0] == pytest.approx(-5.0)
    assert Wind.parse("3@450").from_deg == 90.0
    for bad in ("10", "10@", "ten@270", "10mph@270", "-3@90"):
        with pytest.raises(InputError, match="--wind"):
            Wind.parse(bad)


@pytest.mark.fast
def test_scripted_track_integrates_the_manoeuvre() -> None:
    i = IntruderState(id="A", position_m=(0.0, 0.0, 100.0), velocity_mps=(0.0, 20.0, 0.0))
    turn = Manoeuvre(intruder="A", start_s=10.0, duration_s=90.0, turn_rate_dps=2.0)
    tr = scripted_track(i, [turn], 200.0, 0.5)
    v = tr.velocities()
    # straight north, then a 180 degree right turn, then straight south, at 20 m/s
    assert np.allclose(np.hypot(v[:, 0], v[:, 1]), 20.0)
    assert v[0, 1] == pytest.approx(20.0) and v[-1, 1] == pytest.approx(-20.0, abs=1e-6)
    assert tr.positions(np.array([5.0]))[0] == pytest.approx([0.0, 100.0, 100.0])
    # diameter of the turn: 2 V / omega, to the right (+x)
    assert tr.position_m[-1, 0] == pytest.approx(2 * 20.0 / math.radians(2.0), rel=0.01)
    straight = scripted_track(i, [], 100.0, 0.5)
    assert straight.time_s.size == 2
    assert straight.state(50.0).position_m == pytest.approx((0.0, 1000.0, 100.0))


@pytest.mark.fast
def test_calm_and_windy_flights_keep_their_airspeed() -> None:
    calm = run(LEG, SimOptions(avoid=False))
    head = run(LEG, SimOptions(avoid=False, wind=Wind(speed_mps=5.0, from_deg=0.0)))
    cross = run(LEG, SimOptions(avoid=False, wind=Wind(speed_mps=5.0, from_deg=90.0)))
    airspeed = LEG.speed_mps
    for r, ground in (
        (calm, airspeed),
        (head, airspeed - 5.0),
        (cross, math.sqrt(airspeed**2 - 25)),
    ):
        assert r.reached_end
        expected = (LEG.end_m[1] - 60.0) / ground  # to the end waypoint's radius
        assert r.sim_s == pytest.approx(expected, abs=2.0)
        # on the line all the way (crabbed into the crosswind from the first second)
        assert max(abs(n.x_m) for n in r.flown) < 2.0


def test_a_given_track_is_what_is_reported_and_scored() -> None:
    """An intruder flying a curved track given as samples: the flight is scored against
    the samples, and the guardian (fed ADS-B of it) avoids it."""
    t = np.arange(0.0, 400.0, 1.0)
    # a 2 deg/s left turn at 40 m/s round a centre 600 m right of the path, 1800 m along it
    w = math.radians(2.0)
    r = 40.0 / w
    ang = -w * t
    pos = np.stack(
        [600.0 + r * np.cos(ang), 1800.0 + r * np.sin(ang), np.full(t.size, LEG.start_m[2])],
        axis=1,
    )
    intruder = IntruderState(id="C", position_m=tuple(pos[0]), velocity_mps=(0.0, -40.0, 0.0))
    sc = replace(LEG, intruders=(intruder,))
    track = TrueTrack(id="C", time_s=t, position_m=pos)
    none = run(sc, SimOptions(avoid=False, tracks={"C": track}))
    flown_t = np.array([n.t_s for n in none.flown])
    assert np.allclose(none.truth["C"], track.positions(flown_t))
    assert none.los_seconds > 10  # it circles across the leg
    avoided = run(sc, SimOptions(seed=2, tracks={"C": track}))
    assert avoided.los_seconds < none.los_seconds
    with pytest.raises(ValueError, match="times must increase"):
        TrueTrack(id="X", time_s=np.array([0.0, 0.0]), position_m=np.zeros((2, 3)))


@pytest.mark.fast
def test_the_clairvoyant_table_tells_the_true_future() -> None:
    """What the guardian asks of the clairvoyant table is each true track from now on, in
    the guardian's own frame: its predicted position at any later time is the truth's."""
    from sepassured.geo import PathFrame
    from sepassured.model.tracks import TrafficConfig
    from sepassured.sim.clairvoyant import PAD_H_M, PAD_V_M, ClairvoyantTable

    truth_frame = PathFrame.from_origin(40.25, -111.65, 0.0, 0.0)
    t = np.arange(0.0, 301.0, 1.0)
    turn = np.radians(np.minimum(t, 120.0) * 1.5)  # a 180-degree turn, then straight
    heading = np.cumsum(np.concatenate([[0.0], np.diff(turn)]))
    xy = np.cumsum(np.stack([50 * np.sin(heading), 50 * np.cos(heading)], axis=1), axis=0)
    pos = np.column_stack([xy, 300.0 + 0.5 * t])
    track = TrueTrack(id="M", time_s=t, position_m=pos)
    table = ClairvoyantTable(TrafficConfig(), [track], truth_frame, 400.0)
    # the guardian plans in a frame from a point 2 km north, along a course of 30 deg
    here = truth_frame.to_geodetic(0.0, 2000.0, 300.0)
    frame = PathFrame.from_origin(float(here[0]), float(here[1]), 300.0, 30.0)
    (state,) = table.picture(60.0).intruders(frame, 60.0, time_s=60.0)
    assert state.trajectories and state.time_s == 60.0
    for when in (60.0, 100.0, 170.5, 299.0):
        want = np.array(
            truth_frame.to_path(*truth_frame.to_geodetic(*track.positions(np.array([when]))[0]))
        )
        got = np.array(truth_frame.to_path(*frame.to_geodetic(*state.position_at(when))))
        # within the pads the trajectory carries (fewer knots, a slightly wider volume)
        assert math.hypot(*(want - got)[:2]) <= PAD_H_M + 0.05
        assert abs(want[2] - got[2]) <= PAD_V_M + 0.05
    assert state.trajectories[0].pad_h_m == PAD_H_M
    # far fewer knots than samples
    assert len(state.trajectories[0].times_s) < 40


@pytest.mark.fast
def test_the_clairvoyant_flies_past_a_turning_intruder() -> None:
    """An intruder that turns into the ownship's path after the guardian's straight-line
    prediction said it would pass: the clairvoyant, told the turn, keeps separation."""
    # flying north, away from the leg, 3 km east of it; a 180-degree left turn at 30 s
    # brings it back south 700 m east of the leg, head-on
    turn = Manoeuvre(intruder="T", start_s=30.0, duration_s=90.0, turn_rate_dps=-2.0)
    intruder = IntruderState(
        id="T", position_m=(3000.0, 6000.0, LEG.start_m[2]), velocity_mps=(0.0, 40.0, 0.0)
    )
    sc = replace(LEG, intruders=(intruder,), end_m=(0.0, 3 * NMI_M, LEG.start_m[2]))
    clair = run(sc, SimOptions(clairvoyant=True, manoeuvres=(turn,)))
    none = run(sc, SimOptions(avoid=False, manoeuvres=(turn,)))
    assert none.los_seconds > 0
    assert clair.los_seconds == 0.0, clair.decisions


@pytest.mark.fast
def test_sim_cli_takes_a_wind(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from sepassured.cli import main

    minutes = []
    for extra in (["--wind", "10@180"], []):
        out = tmp_path / "sim.json"
        assert main(["sim", "paper_table3", "--no-avoidance", "--json", str(out), *extra]) == 1
        line = capsys.readouterr().out
        minutes.append(float(line.split(" simulated min")[0].rsplit(" ", 1)[1]))
    # a 10 m/s tailwind: the same leg at 25 m/s over the ground instead of 15
    assert minutes[0] == pytest.approx(minutes[1] * 14.92 / 24.92, rel=0.02)
    with pytest.raises(SystemExit) as usage:
        main(["sim", "paper_table3", "--wind", "10@north"])
    assert usage.value.code == 2
    assert "--wind: '10@north'" in capsys.readouterr().err
