"""``sepassured montecarlo``: closed-loop encounters, a table per variant.

``montecarlo [--model random|fwse|fwme|rotorcraft] [--encounters N] [--seed S]
[--workers W] [--scheduler ADDR] [--json OUT] [--plots DIR]`` flies every encounter with
sepassured (default buffers and no buffers), no avoidance, the reactive
AP_Avoidance-style baseline and the clairvoyant bound, prints a progress line on stderr
and on stdout the loss-of-separation table and the safety table (NMAC, loss of well
clear, risk ratios with 95 % intervals, unweighted and weighted), and with ``--json``
writes the configuration, both tables and every encounter's metrics (metres, seconds).
Exit 0, or 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from sepassured import cli
from sepassured.errors import InputError
from sepassured.model.wind import wind_argument
from sepassured.montecarlo import (
    MODELS,
    SAFETY_LEGEND,
    VARIANTS,
    MonteCarloConfig,
    bound_shares,
    format_bands,
    format_bound,
    format_safety,
    format_table,
    run_montecarlo,
    safety,
    summarise,
    to_json,
)


def _add(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--model",
        choices=MODELS,
        default="random",
        help="encounter source: the project's random geometry, or an MIT LL encounter "
        "model (fixed-wing single-engine, multi-engine, rotorcraft) (random)",
    )
    p.add_argument("--encounters", type=int, default=50, help="number of encounters (50)")
    p.add_argument("--seed", type=int, default=1, help="seed of the whole run (1)")
    p.add_argument(
        "--workers", type=int, default=None, help="local worker processes (default: CPU count)"
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDR",
        help="run on the Dask cluster at this scheduler address (tcp://host:8786)",
    )
    p.add_argument("--json", type=Path, metavar="OUT", help="write the results JSON here")
    p.add_argument(
        "--max-intruders",
        type=int,
        default=None,
        help="most intruders per encounter (random: 20, a model: 1)",
    )
    p.add_argument(
        "--min-intruders", type=int, default=1, help="fewest intruders per encounter (1)"
    )
    p.add_argument(
        "--wind",
        type=wind_argument,
        metavar="SPEED@FROM_DEG",
        help="one wind for every encounter, e.g. 8@270 (m/s) or 15kt@270",
    )
    p.add_argument(
        "--max-wind",
        type=float,
        metavar="MPS",
        help="random wind per encounter up to this speed, any direction (random: 0, a model: 10)",
    )
    p.add_argument("--plots", type=Path, metavar="DIR", help="write the figures here (PNG)")
    p.add_argument(
        "--length-nmi",
        type=float,
        nargs=2,
        default=(5.0, 8.0),
        metavar=("MIN", "MAX"),
        help="leg length range in nautical miles (5 8)",
    )
    p.add_argument(
        "--variants",
        default=",".join(VARIANTS),
        help=f"comma-separated subset of {','.join(VARIANTS)}",
    )


class _Progress:
    """A one-line progress bar on stderr (a line per 10 % when stderr is not a terminal)."""

    WIDTH = 30

    def __init__(self) -> None:
        self.t0 = time.perf_counter()
        self.tty = sys.stderr.isatty()
        self.shown = -1

    def __call__(self, done: int, total: int) -> None:
        decile = 10 * done // total
        if not self.tty and decile == self.shown and done != total:
            return
        self.shown = decile
        filled = self.WIDTH * done // total
        bar = "#" * filled + "." * (self.WIDTH - filled)
        line = (
            f"montecarlo [{bar}] {done}/{total} encounters, {time.perf_counter() - self.t0:.0f} s"
        )
        end = "\n" if (done == total or not self.tty) else ""
        print(("\r" if self.tty else "") + line, end=end, file=sys.stderr, flush=True)


def _run(args: argparse.Namespace) -> int:
    if args.workers is not None and args.workers < 1:
        raise InputError("command line", "--workers", f"expected >= 1, got {args.workers}")
    variants = tuple(v.strip() for v in args.variants.split(",") if v.strip())
    config = MonteCarloConfig(
        encounters=args.encounters,
        seed=args.seed,
        model=args.model,
        min_intruders=args.min_intruders,
        max_intruders=args.max_intruders,
        min_length_nmi=args.length_nmi[0],
        max_length_nmi=args.length_nmi[1],
        wind=args.wind,
        max_wind_mps=args.max_wind,
        variants=variants,
    )
    t0 = time.perf_counter()
    results = run_montecarlo(
        config, workers=args.workers, scheduler=args.scheduler, progress=_Progress()
    )
    rows = summarise(results)
    safe = safety(results)
    wall = time.perf_counter() - t0
    lo, hi = config.intruder_range
    wind = (
        f"wind {config.wind}"
        if config.wind is not None
        else f"wind up to {config.max_wind_mps:g} m/s"
        if config.max_wind_mps
        else "calm"
    )
    if config.model == "random":
        what = (
            f"{lo}-{hi} intruders, {config.min_length_nmi:g}-{config.max_length_nmi:g} nmi "
            "legs at 29 kt"
        )
    else:
        what = (
            f"MIT LL {config.model} model, {lo}-{hi} intruders, sUAS at 29/40 kt, 400/1200 ft AGL"
        )
    print(
        f"{config.encounters} encounters (seed {config.seed}; {what}, {wind}, 4000 ft / 500 ft "
        f"minima, 91.227 ADS-B), {wall:.0f} s wall"
    )
    print(format_table(rows))
    print()
    if config.model == "random":
        print("LOS rate and mean LOS seconds by number of intruders:")
        print(format_bands(results))
        print()
    print(
        "LOS rate: encounters with any loss of separation; LOS s: mean seconds in LOS; "
        "minsep: min over the flight of max(h/H, v/V) (<1 is LOS), 5th percentile and "
        "median; +path: extra distance over the no-avoidance flight; ends: flights that "
        "reached the end; replans: guardian replans (reactive: manoeuvres started); infeas: "
        "share of replans that found no safe path (the guardian then keeps the mission "
        "that stays safe longest); plan "
        "ms: planner time per replan (reactive: per decision tick)."
    )
    print()
    print("Safety (unweighted):")
    print(format_safety(safe))
    print()
    print("Safety (weighted by relative speed at CPA):")
    print(format_safety(safe, weighted=True))
    print()
    print(SAFETY_LEGEND)
    bound = bound_shares(results)
    if bound:
        print()
        print("The clairvoyant bound (losses no better prediction could have saved):")
        print(format_bound(bound))
    if args.plots:
        from sepassured.montecarlo.plots import write_plots

        for path in write_plots(args.plots, config, results):
            print(f"plot: {path}")
    if args.json:
        doc = to_json(config, results, rows, safe)
        doc["wall_s"] = round(wall, 3)
        cli.write_json(args.json, doc)
        print(f"json: {args.json}")
    return cli.EXIT_OK


cli.register(
    "montecarlo",
    _add,
    _run,
)
