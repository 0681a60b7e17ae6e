"""``sepassured plan`` and ``sepassured bench``: the planner offline.

``plan SCENARIO [--json OUT] [--plot OUT.png]`` writes the plan JSON of DESIGN.md in the
scenario's own units and frame; exit 0 ok, 1 infeasible, 2 bad input.

``bench [SCENARIO ...] [--repeat N]`` prints, per scenario, the median full-plan time
(constraint building included), the PIQP time, and the same candidates solved through
CVXPY/Clarabel in the same run with the ratio; then a scaling table over random
encounters, and what the extended candidate family finds that the nine miss.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from sepassured import cli, separation
from sepassured.encounters import random_request
from sepassured.model.plan import Plan
from sepassured.planner import plan
from sepassured.scenario import Scenario, bundled_scenario_path, load_scenario
from sepassured.units import LENGTH_UNITS_M, SPEED_UNITS_MPS

DEFAULT_SCENARIO = "paper_table1"


def plan_json(scenario: Scenario, result: Plan) -> dict[str, Any]:
    """The plan contract of DESIGN.md, in the scenario's units and frame."""
    lu = scenario.units.length
    k = LENGTH_UNITS_M[lu]
    sk = SPEED_UNITS_MPS[scenario.units.speed]
    nodes = scenario.to_scenario_frame(result.nodes)

    def length(v: float | None) -> float | None:
        return None if v is None else round(v / k, 3)

    return {
        "scenario": scenario.name,
        "units": {"length": lu, "time": scenario.units.time, "speed": scenario.units.speed},
        "status": result.status,
        "chosen": result.chosen,
        "path_length": length(result.path_length_m),
        "nodes": [
            {
                "t": round(n.t_s, 4),
                "x": round(n.x_m / k, 4),
                "y": round(n.y_m / k, 4),
                "z": round(n.z_m / k, 4),
            }
            for n in nodes
        ],
        "leg_speeds": [round(v / sk, 4) for v in result.leg_speeds_mps],
        "candidates": [
            {
                "heuristic": c.heuristic,
                "axis": c.axis,
                "status": c.status,
                "path_length": length(c.path_length_m),
                "solve_ms": round(c.solve_ms, 4),
                "reason": c.reason,
            }
            for c in result.candidates
        ],
        "reason": result.reason,
        "timing_ms": {"total": round(result.total_ms, 4), "solve": round(result.solve_ms, 4)},
    }


def _add_plan(p: argparse.ArgumentParser) -> None:
    cli.add_scenario_arg(p, DEFAULT_SCENARIO)
    p.add_argument("--json", type=Path, metavar="OUT", help="write the plan JSON here")
    p.add_argument("--plot", type=Path, metavar="OUT.png", help="write top/side views here")
    p.add_argument(
        "--extended",
        action="store_true",
        help="also try the extended candidate family (every split)",
    )
    p.add_argument(
        "--three-d",
        choices=("off", "fallback", "always"),
        help="3-D candidates (each intruder on its own axis): only when no 1-D path is safe "
        "(fallback, the default), competing with the 1-D ones (always), or never (off)",
    )


def _run_plan(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    from dataclasses import replace

    if args.extended:
        scenario = replace(scenario, settings=replace(scenario.settings, extended=True))
    if args.three_d:
        scenario = replace(scenario, settings=replace(scenario.settings, three_d=args.three_d))
    request = scenario.to_request()
    result = plan(request)
    doc = plan_json(scenario, result)
    if args.json:
        cli.write_json(args.json, doc)
    lu = scenario.units.length
    print(
        f"{scenario.name}: {result.status}"
        + (f", {result.chosen}, path length {doc['path_length']:,.1f} {lu}" if result.ok else "")
        + f" ({result.total_ms:.1f} ms, PIQP {result.solve_ms:.1f} ms)"
    )
    for c in doc["candidates"]:
        length = f"{c['path_length']:>12,.1f} {lu}" if c["path_length"] is not None else " " * 15
        print(f"  {c['heuristic']:<24} {c['status']:<11} {length}  {c['reason']}")
    if not result.ok:
        print(f"  reason: {result.reason}", file=sys.stderr)
    if result.ok:
        report = separation.check(result.nodes, request.intruders, request.separation)
        print(
            f"  independent check: min separation ratio {report.min_ratio:.4f} "
            f"({report.worst_intruder} at t = {report.worst_time_s:.0f} s), "
            f"{report.los_seconds:.2f} s in loss of separation"
        )
    if args.plot:
        from sepassured.plot import plot_paths

        path = scenario.to_scenario_frame(result.nodes) if result.ok else ()
        if path:
            plot_paths(
                args.plot,
                title=f"{scenario.name}: {result.chosen}",
                path=path,
                intruders=scenario.intruders,
                separation=scenario.separation,
                length_unit=lu,
                length_m=LENGTH_UNITS_M[lu],
                nominal=(scenario.start_m, scenario.end_m),
            )
            print(f"  plot: {args.plot}")
    return cli.EXIT_OK if result.ok else cli.EXIT_NEGATIVE


# --------------------------------------------------------------------------- bench


def _median_ms(fn: Any, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


SCALAR_REPEATS = 3
"""The per-constraint CVXPY route takes seconds per plan: its median is of 3 runs."""


def _add_bench(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "scenarios",
        type=cli.scenario_arg,
        nargs="*",
        help="scenario files or bundled names (default: paper_table1 paper_table3)",
    )
    p.add_argument("--repeat", type=int, default=30, help="runs per figure (median)")
    p.add_argument("--no-cvxpy", action="store_true", help="skip the CVXPY comparison")
    p.add_argument("--no-scaling", action="store_true", help="skip the scaling table")
    p.add_argument(
        "--extended-trials",
        type=int,
        default=200,
        help="random encounters for the extended-family comparison (0: skip)",
    )
    p.add_argument("--seed", type=int, default=1, help="seed of the random encounters")


def _run_bench(args: argparse.Namespace) -> int:
    if args.repeat < 1:
        print("sepassured bench: --repeat: expected >= 1", file=sys.stderr)
        return cli.EXIT_BAD_INPUT
    paths = args.scenarios or [
        bundled_scenario_path("paper_table1"),
        bundled_scenario_path("paper_table3"),
    ]
    have_cvxpy = not args.no_cvxpy
    if have_cvxpy:
        try:
            from sepassured.planner import reference
        except ImportError:
            print("(cvxpy not installed: pip install 'sepassured[test]' for the comparison)")
            have_cvxpy = False
    print("Nine-heuristic plan, median of", args.repeat, "runs, wall ms; CVXPY/Clarabel on the")
    print("same candidates: 'vector' states each bound type as one sparse-matrix constraint,")
    print(f"'scalar' one constraint per bound as a CVX port reads (median of {SCALAR_REPEATS})")
    print(
        f"{'scenario':<16}{'nodes':>6}{'status':>8}{'plan':>9}{'PIQP':>9}"
        + (f"{'vector':>10}{'ratio':>8}{'scalar':>10}{'ratio':>8}" if have_cvxpy else "")
    )
    for path in paths:
        scenario = load_scenario(path)
        request = scenario.to_request()
        result = plan(request)
        plan_ms, piqp_ms, cvx_ms, scalar_ms = [], [], [], []
        for k in range(args.repeat):  # interleaved: all routes see the same machine load
            r = plan(request)
            plan_ms.append(r.total_ms)
            piqp_ms.append(r.solve_ms)
            if have_cvxpy:
                cvx_ms.append(reference.cvxpy_route(request)[0])
                if k < SCALAR_REPEATS:
                    scalar_ms.append(reference.cvxpy_route(request, scalar=True)[0])
        base = statistics.median(plan_ms)
        line = (
            f"{scenario.name:<16}{request.settings.nodes:>6}{result.status:>8}"
            f"{base:>9.2f}{statistics.median(piqp_ms):>9.2f}"
        )
        if have_cvxpy:
            vec, sca = statistics.median(cvx_ms), statistics.median(scalar_ms)
            line += f"{vec:>10.1f}{vec / base:>7.0f}x{sca:>10.1f}{sca / base:>7.0f}x"
        print(line)
    if not args.no_scaling:
        _scaling(args)
    if args.extended_trials > 0:
        _extended(args)
        _three_d(args)
    return cli.EXIT_OK


SCALING_INTRUDERS = (1, 10, 30, 100)
SCALING_NODES = (40, 80, 160, 320)


def _scaling(args: argparse.Namespace) -> None:
    print()
    print(
        "Scaling: median full-plan wall ms (random encounters, 15 nmi at 29 kt; "
        "ok = plans found of",
        max(3, args.repeat // 5),
        "encounters)",
    )
    print(f"{'intruders':>10}" + "".join(f"{f'{n} nodes':>16}" for n in SCALING_NODES))
    trials = max(3, args.repeat // 5)
    for m in SCALING_INTRUDERS:
        cells = []
        for n in SCALING_NODES:
            rng = np.random.default_rng(args.seed + 1000 * m + n)
            requests = [random_request(rng, m, nodes=n) for _ in range(trials)]
            times, ok = [], 0
            for req in requests:
                r = plan(req)
                times.append(r.total_ms)
                ok += r.ok
            cells.append(f"{statistics.median(times):>9.1f} ({ok}/{trials})")
        print(f"{m:>10}" + "".join(f"{c:>16}" for c in cells))


def _extended(args: argparse.Namespace) -> None:
    from dataclasses import replace

    rng = np.random.default_rng(args.seed)
    rescued = shorter = both = 0
    gain = []
    t_nine, t_ext = [], []
    for _ in range(args.extended_trials):
        m = int(rng.integers(1, 21))
        req = random_request(rng, m)
        nine = plan(req)
        ext = plan(replace(req, settings=replace(req.settings, extended=True)))
        t_nine.append(nine.total_ms)
        t_ext.append(ext.total_ms)
        if ext.ok and not nine.ok:
            rescued += 1
        if ext.ok and nine.ok:
            both += 1
            assert ext.path_length_m is not None and nine.path_length_m is not None
            if ext.path_length_m < nine.path_length_m - 0.3:
                shorter += 1
                gain.append(nine.path_length_m - ext.path_length_m)
    print()
    print(f"Extended family on {args.extended_trials} random encounters (1-20 intruders):")
    print(f"  infeasible for the nine, solved by the extended family: {rescued}")
    print(
        f"  both solved: {both}; extended strictly shorter: {shorter}"
        + (
            f" (median {statistics.median(gain):.0f} m, max {max(gain):.0f} m shorter)"
            if gain
            else ""
        )
    )
    print(
        f"  median plan ms: nine {statistics.median(t_nine):.1f}, "
        f"extended {statistics.median(t_ext):.1f}"
    )


def _three_d(args: argparse.Namespace) -> None:
    """What the 3-D candidates add on the same kind of random encounters."""
    from dataclasses import replace

    from sepassured.planner import core

    rng = np.random.default_rng(args.seed)
    rescued = nine_failed = 0
    solve_ms: list[float] = []
    for _ in range(args.extended_trials):
        req = random_request(rng, int(rng.integers(1, 21)))
        one_d = replace(req.settings, three_d="off", speed_factors=())
        if plan(replace(req, settings=one_d)).ok:
            continue
        nine_failed += 1
        rescued += plan(replace(req, settings=replace(one_d, three_d="fallback"))).ok
        shared = core.setup(req)
        solved = core.solve_3d(req, shared, shared.assignments(req))
        solve_ms += [sol.solve_ms for _, sol, _ in solved if sol.solve_ms > 0]
    print()
    print(f"3-D candidates on the same {args.extended_trials} encounters (nominal speed):")
    print(f"  no 1-D path safe: {nine_failed}; solved by a 3-D candidate: {rescued}")
    if solve_ms:
        print(
            f"  one 3-D QP: median {statistics.median(solve_ms):.2f} ms, "
            f"max {max(solve_ms):.2f} ms ({len(solve_ms)} solves)"
        )


cli.register("plan", _add_plan, _run_plan)
cli.register(
    "bench",
    _add_bench,
    _run_bench,
)
