"""``sepassured demo``: the daemon against the simulated autopilot and injected traffic.

One command, all on 127.0.0.1: the simulated autopilot flies the operator's mission of a
scenario (default ``paper_table3``), the real daemon guards it through real MAVLink and
MAVSDK, and the scenario's intruders are injected as ADSB_VEHICLE with the 91.227 error
model, on an accelerated clock (``--time-scale``, default 20: the paper's 40-minute
flight in about two minutes). It ends with a summary scored against the true tracks and,
with ``--plot``, the flight's top and side views. Exit 0 when separation was kept.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from sepassured import cli
from sepassured.model.wind import CALM, wind_argument
from sepassured.scenario import load_scenario
from sepassured.units import LENGTH_UNITS_M

DEFAULT_TIME_SCALE = 20.0
"""40 simulated minutes in 2 wall minutes; planning (milliseconds of wall time) and
MAVSDK uploads (tenths of a second) stay a few loop seconds at most."""


def _add(p: argparse.ArgumentParser) -> None:
    cli.add_scenario_arg(p, "paper_table3")
    p.add_argument("--flavour", choices=("ardupilot", "px4"), default="ardupilot")
    p.add_argument(
        "--time-scale",
        type=float,
        default=DEFAULT_TIME_SCALE,
        help="simulated seconds per wall second (default 20)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the ADS-B error model")
    p.add_argument(
        "--replan-period",
        type=float,
        metavar="S",
        help="daemon replan period (default: the scenario's)",
    )
    p.add_argument("--plot", type=Path, metavar="OUT.png", help="write top/side views here")
    p.add_argument(
        "--wind",
        type=wind_argument,
        metavar="SPEED@FROM_DEG",
        help="constant wind on the simulated autopilot, e.g. 8@270 (m/s) or 15kt@270",
    )


def _run(args: argparse.Namespace) -> int:
    from sepassured.demo import run_demo
    from sepassured.sim.clock import run_scaled

    if not args.time_scale > 0:
        print("sepassured demo: --time-scale: expected > 0", file=sys.stderr)
        return cli.EXIT_BAD_INPUT
    scenario = load_scenario(args.scenario)
    logging.getLogger("sepassured").setLevel(max(logging.getLogger().level, logging.WARNING))
    print(f"sepassured demo: {scenario.name}, {args.flavour} flavour, time x{args.time_scale:g}")
    result = run_scaled(
        run_demo(
            scenario,
            flavour=args.flavour,
            seed=args.seed,
            replan_period_s=args.replan_period,
            wind=args.wind or CALM,
            progress=lambda s: print(f"  {s}"),
        ),
        args.time_scale,
    )
    lu = scenario.units.length
    k = LENGTH_UNITS_M[lu]
    print(
        f"summary: {result.los_seconds:.2f} s in loss of separation (true tracks), "
        f"min separation ratio {result.min_separation_ratio:.3f}, max elevation change "
        f"{result.max_elevation_change_m / k:,.0f} {lu}; {result.replans} replans, "
        f"{result.uploads} uploads ({result.restores} restores), operator's mission "
        f"{'restored' if result.operator_restored else 'NOT restored'}; "
        f"{result.reports_sent} ADS-B reports; {result.sim_s / 60:.1f} simulated min in "
        f"{result.wall_s:.0f} s"
    )
    if args.plot:
        from sepassured.plot import plot_flight

        title = f"{scenario.name}: demo ({args.flavour}), seed {args.seed}"
        plot_flight(args.plot, title, result, scenario)
        print(f"  plot: {args.plot}")
    ok = result.los_seconds == 0 and result.operator_restored
    return cli.EXIT_OK if ok else cli.EXIT_NEGATIVE


cli.register("demo", _add, _run)
