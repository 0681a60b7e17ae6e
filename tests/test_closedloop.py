"""The closed loop on the paper's Table 3 scenario: real pieces, virtual clock."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sepassured.cli import main
from sepassured.scenario import Scenario, bundled_scenario_path, load_scenario
from sepassured.sim.closedloop import Manoeuvre, SimOptions, SimResult, run
from sepassured.units import FT_M

TABLE3 = load_scenario(bundled_scenario_path("paper_table3"))


@pytest.fixture(scope="module")
def noisy() -> SimResult:
    return run(TABLE3, SimOptions(seed=0))


def test_no_loss_of_separation_with_adsb_error(noisy: SimResult) -> None:
    assert noisy.reached_end
    assert noisy.los_seconds == 0.0
    assert noisy.min_separation_ratio >= 1.0
    assert noisy.replans >= 1 and noisy.uploads >= 1
    assert noisy.sim_s > 35 * 60  # about 40 simulated minutes
    assert noisy.wall_s < 60  # the 20 s target is measured by `sepassured sim`


@pytest.mark.fast
def test_no_avoidance_loses_separation() -> None:
    result = run(TABLE3, SimOptions(seed=0, avoid=False))
    assert result.los_seconds > 60
    assert result.uploads == 0


def test_perfect_reports_meet_the_elevation_target() -> None:
    result = run(TABLE3, SimOptions(perfect=True))
    assert result.los_seconds == 0.0
    assert result.max_elevation_change_m / FT_M <= 600


def test_manoeuvring_intruder_is_still_avoided() -> None:
    turn = Manoeuvre(
        intruder="crossing",
        start_s=900.0,
        duration_s=60.0,
        turn_rate_dps=1.0,
        vertical_speed_mps=-2.0,
    )
    result = run(TABLE3, SimOptions(seed=3, manoeuvres=(turn,)))
    assert result.min_separation_ratio >= 1.0, result.decisions


def test_sim_cli_writes_the_contract_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sim.json"
    png = tmp_path / "sim.png"
    assert main(["sim", "paper_table3", "--seed", "1", "--json", str(out), "--plot", str(png)]) == 0
    doc = json.loads(out.read_text())
    assert set(doc) >= {
        "scenario",
        "units",
        "los_seconds",
        "min_separation_ratio",
        "max_elevation_change",
        "max_climb_angle_deg",
        "path_length",
        "replans",
        "uploads",
        "wall_s",
    }
    assert doc["scenario"] == "paper-table3" and doc["units"]["length"] == "ft"
    assert doc["los_seconds"] == 0
    assert png.stat().st_size > 10_000


def test_paper_flight_regime_meets_every_table3_target(tmp_path: Path) -> None:
    """With the paper's gentle flight-path angles (1 degree), the planner avoids the
    overtaking intruder sideways: no LOS, <= 600 ft, <= 1.0 deg, all within 20 s."""
    out = tmp_path / "sim.json"
    code = main(["sim", "paper_table3", "--seed", "2", "--max-climb-deg", "1", "--json", str(out)])
    doc = json.loads(out.read_text())
    assert code == 0 and doc["los_seconds"] == 0
    assert doc["min_separation_ratio"] >= 1.0
    assert doc["max_elevation_change"] <= 600
    assert doc["max_climb_angle_deg"] <= 1.0 + 1e-3
    assert doc["wall_s"] <= 20


def _turner_scenario() -> tuple[Scenario, Manoeuvre]:
    """An intruder coming the other way 3 km to the ownship's right, that turns across
    its path at t = 60 s: no conflict is predicted before the turn, and the one after
    it is a minute away."""
    from dataclasses import replace

    from sepassured.model.plan import IntruderState

    z = TABLE3.start_m[2]
    coming = IntruderState(id="turner", position_m=(3000.0, 6000.0, z), velocity_mps=(0, -25.0, 0))
    scenario = replace(
        TABLE3,
        end_m=(TABLE3.start_m[0], TABLE3.start_m[1] + 12_000.0, z),
        intruders=(coming,),
        settings=replace(TABLE3.settings, nodes=40),
    )
    turn = Manoeuvre(intruder="turner", start_s=60.0, duration_s=30.0, turn_rate_dps=3.0)
    return scenario, turn


def _first_replan_s(result: SimResult) -> float:
    return min(float(d.split("s ", 1)[0]) for d in result.decisions if " upload: " in d)


@pytest.mark.fast
def test_a_new_conflict_is_replanned_at_once() -> None:
    scenario, turn = _turner_scenario()
    base = SimOptions(perfect=True, manoeuvres=(turn,), replan_period_s=60.0)
    from dataclasses import replace

    timer = run(scenario, replace(base, watch=False))
    watched = run(scenario, base)
    assert _first_replan_s(timer) == 120.0  # the timer's next tick after the turn
    # the first report whose constant-velocity prediction shows the conflict, in the
    # turn, not the next tick
    assert 60.0 < _first_replan_s(watched) < 100.0
    assert watched.los_seconds == 0.0
