"""``sepassured sim SCENARIO [--seed N] [--json OUT] [--plot OUT.png]``: the closed loop.

Writes the sim JSON of DESIGN.md in the scenario's units: ``los_seconds`` (against the
true tracks, continuous time), ``min_separation_ratio`` (< 1 is a loss of separation),
``max_elevation_change``, ``max_climb_angle_deg``, ``path_length``, ``replans``,
``uploads``, ``wall_s``. Exit 0 when the flight kept separation, 1 when it lost it.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any

from sepassured import cli
from sepassured.model.wind import CALM, wind_argument
from sepassured.scenario import Scenario, load_scenario
from sepassured.sim.closedloop import SimOptions, SimResult, run
from sepassured.units import LENGTH_UNITS_M


def sim_json(scenario: Scenario, result: SimResult) -> dict[str, Any]:
    k = LENGTH_UNITS_M[scenario.units.length]
    return {
        "scenario": scenario.name,
        "units": {"length": scenario.units.length, "time": scenario.units.time, "angle": "deg"},
        "los_seconds": round(result.los_seconds, 3),
        "min_separation_ratio": round(result.min_separation_ratio, 4),
        "max_elevation_change": round(result.max_elevation_change_m / k, 2),
        "max_climb_angle_deg": round(result.max_climb_angle_deg, 3),
        "path_length": round(result.path_length_m / k, 1),
        "replans": result.replans,
        "uploads": result.uploads,
        "wall_s": round(result.wall_s, 3),
    }


def _add(p: argparse.ArgumentParser) -> None:
    cli.add_scenario_arg(p, "paper_table3")
    p.add_argument("--seed", type=int, default=0, help="seed of the ADS-B error model")
    p.add_argument("--json", type=Path, metavar="OUT", help="write the sim JSON here")
    p.add_argument("--plot", type=Path, metavar="OUT.png", help="write top/side views here")
    p.add_argument("--perfect", action="store_true", help="exact ADS-B reports, no buffers")
    p.add_argument(
        "--replan-period",
        type=float,
        metavar="S",
        help="seconds between guardian ticks (default: the scenario's)",
    )
    p.add_argument(
        "--sigma-k",
        type=float,
        metavar="K",
        help="k-sigma uncertainty buffer of the planner (default 2)",
    )
    p.add_argument(
        "--max-climb-deg",
        type=float,
        metavar="DEG",
        help="flight-path angle limit up and down, for the planner and the aircraft "
        "(default: the scenario's, else 8)",
    )
    p.add_argument(
        "--no-avoidance", action="store_true", help="fly the operator's mission and only measure"
    )
    p.add_argument(
        "--wind",
        type=wind_argument,
        metavar="SPEED@FROM_DEG",
        help="constant wind, e.g. 8@270 (m/s) or 15kt@270; the aircraft flies its airspeed",
    )
    p.add_argument("--log", action="store_true", help="print every guardian decision")


def _run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if args.max_climb_deg is not None:
        if not 0 < args.max_climb_deg < 90:
            print("sepassured sim: --max-climb-deg: expected 0 < angle < 90")
            return cli.EXIT_BAD_INPUT
        limit = args.max_climb_deg
        scenario = replace(
            scenario,
            settings=replace(scenario.settings, max_climb_deg=limit, max_descent_deg=limit),
        )
    if args.replan_period is not None and args.replan_period <= 0:
        print("sepassured sim: --replan-period: expected > 0")
        return cli.EXIT_BAD_INPUT
    if args.sigma_k is not None and args.sigma_k < 0:
        print("sepassured sim: --sigma-k: expected >= 0")
        return cli.EXIT_BAD_INPUT
    result = run(
        scenario,
        SimOptions(
            seed=args.seed,
            perfect=args.perfect,
            replan_period_s=args.replan_period,
            sigma_k=args.sigma_k,
            avoid=not args.no_avoidance,
            wind=args.wind or CALM,
        ),
    )
    doc = sim_json(scenario, result)
    if args.json:
        cli.write_json(args.json, doc)
    lu = scenario.units.length
    print(
        f"{scenario.name}: {doc['los_seconds']:.2f} s in loss of separation, "
        f"min separation ratio {doc['min_separation_ratio']:.3f}, "
        f"max elevation change {doc['max_elevation_change']:,.1f} {lu}, "
        f"max climb angle {doc['max_climb_angle_deg']:.2f} deg, "
        f"path {doc['path_length']:,.0f} {lu}, {doc['replans']} replans, "
        f"{doc['uploads']} uploads, {result.sim_s / 60:.1f} simulated min in "
        f"{doc['wall_s']:.1f} s"
    )
    if args.log:
        for line in result.decisions:
            print(f"  {line}")
    if args.plot:
        from sepassured.plot import plot_flight

        plot_flight(args.plot, f"{scenario.name}: closed loop, seed {args.seed}", result, scenario)
        print(f"  plot: {args.plot}")
    return cli.EXIT_OK if result.los_seconds == 0 else cli.EXIT_NEGATIVE


cli.register("sim", _add, _run)
