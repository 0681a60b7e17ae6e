"""``sepassured sitl-eval``: one encounter against a real ArduPlane or PX4 SITL, unattended.

``sitl-eval [--autopilot ardupilot|px4] [--sitl PATH] [--scenario FILE] [--wind S@DEG]
[--seed N] [--json OUT] [--plot OUT.png] [--keep-logs DIR] [--timeout S] [--no-netns]``;
``sitl-eval --rescore RECORDING.json [--json OUT] [--plot OUT.png]`` scores a kept run
again without flying; ``sitl-eval --table REPORT.json ...`` prints reports as one
Markdown table; ``sitl-eval --probe`` measures how the autopilot flies speed items,
commands and uploads, without the daemon (:mod:`sepassured.sitleval.probe`).

The SITL binary comes from ``--sitl`` or ``SEPASSURED_SITL_ARDUPILOT`` /
``SEPASSURED_SITL_PX4`` (``build/sitl/bin/arduplane``, ``build/px4_sitl_default/bin/px4``).
The run (:mod:`sepassured.sitleval.harness`) takes 5-10 minutes of real time in a network
namespace of its own (root needed; ``--no-netns`` uses the host's loopback). It prints a
line per milestone on stderr and the figures on stdout, writes the report JSON
(:mod:`sepassured.sitleval.report`) and the figure, and keeps the run's logs and its
``recording.json`` in ``--keep-logs DIR``. Exit 0 when every check of the report passes,
1 when one fails or the run could not finish, 2 for bad input.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import shutil
import signal
import sys
import tempfile
from pathlib import Path
from typing import Any

from sepassured import cli
from sepassured.errors import InputError

DEFAULT_SCENARIO = "sitl_head_on.yaml"
"""In ``sitl/scenarios/``: one intruder head-on."""
DEFAULT_TIMEOUT_S = 1200.0
"""A whole run, boot to shutdown: 5-10 minutes on a quiet machine."""


def _add(p: argparse.ArgumentParser) -> None:
    p.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot")
    p.add_argument("--sitl", metavar="PATH", help="the SITL binary (default: the env var)")
    p.add_argument(
        "--scenario",
        type=Path,
        metavar="FILE",
        help="scenario YAML, placed at the live aircraft "
        f"(default sitl/scenarios/{DEFAULT_SCENARIO})",
    )
    p.add_argument("--wind", metavar="SPEED@FROM_DEG", help="ArduPlane SITL wind, e.g. 8@90")
    p.add_argument("--seed", type=int, default=1, help="seed of the ADS-B error model")
    p.add_argument("--json", type=Path, metavar="OUT", help="write the report JSON here")
    p.add_argument("--plot", type=Path, metavar="OUT.png", help="write the figure here")
    p.add_argument("--keep-logs", type=Path, metavar="DIR", help="keep the run's files here")
    p.add_argument(
        "--timeout",
        type=float,
        default=DEFAULT_TIMEOUT_S,
        metavar="S",
        help=f"give up after S seconds (default {DEFAULT_TIMEOUT_S:g})",
    )
    p.add_argument(
        "--no-netns", action="store_true", help="run on the host's loopback (no namespace)"
    )
    p.add_argument(
        "--rescore", type=Path, metavar="RECORDING", help="score a kept recording.json again"
    )
    p.add_argument(
        "--table",
        nargs="+",
        type=Path,
        metavar="REPORT",
        help="print the figures of report JSON files as one Markdown table",
    )
    p.add_argument(
        "--probe",
        action="store_true",
        help="no daemon, no traffic: measure how the autopilot flies speed items, commands "
        "and uploads (sepassured.sitleval.probe)",
    )


def _inner_argv(args: argparse.Namespace, sitl: Path, scenario: Path, run_dir: Path) -> list[str]:
    argv = ["-m", "sepassured", "sitl-eval", "--autopilot", args.autopilot, "--sitl", str(sitl)]
    argv += ["--scenario", str(scenario), "--seed", str(args.seed), "--timeout", str(args.timeout)]
    argv += ["--keep-logs", str(run_dir)] + (["--probe"] if args.probe else [])
    for flag, value in (("--wind", args.wind), ("--json", args.json), ("--plot", args.plot)):
        if value is not None:
            argv += [flag, str(Path(value).resolve()) if flag != "--wind" else str(value)]
    return [sys.executable, *argv]


def _run(args: argparse.Namespace) -> int:
    from sepassured.scenario import load_scenario
    from sepassured.sitleval import autopilots, netns

    if args.table:
        return _table(args.table)
    if args.rescore is not None:
        return _score(args, args.rescore)
    if not args.timeout > 0:
        raise InputError("--timeout", "", f"expected seconds > 0, got {args.timeout:g}")
    sitl = autopilots.sitl_binary(args.autopilot, args.sitl)
    scenario = (args.scenario or autopilots.KIT_DIR / "scenarios" / DEFAULT_SCENARIO).resolve()
    load_scenario(scenario)  # bad input fails here, before anything starts
    wind = autopilots.Wind.parse(args.wind) if args.wind else None
    if wind is not None and args.autopilot != "ardupilot":
        raise InputError("--wind", "", "only ArduPlane SITL simulates wind (SIM_WIND_SPD)")
    keep = args.keep_logs is not None
    run_dir = args.keep_logs.resolve() if keep else Path(tempfile.mkdtemp(prefix="sitl-eval-"))
    run_dir.mkdir(parents=True, exist_ok=True)
    try:
        if netns.inside() or args.no_netns:
            return _fly(args, sitl, scenario, wind, run_dir)
        root = str(Path(__file__).resolve().parents[2])  # this checkout's package, inside too
        os.environ["PYTHONPATH"] = os.pathsep.join(
            [root, *filter(None, [os.environ.get("PYTHONPATH")])]
        )
        name = f"sepassured-{os.getpid()}"
        print(
            f"sitl-eval: {args.autopilot} in network namespace {name}; files in {run_dir}",
            file=sys.stderr,
            flush=True,
        )
        return netns.run_inside(_inner_argv(args, sitl, scenario, run_dir), name)
    finally:
        if not keep and not netns.inside():
            shutil.rmtree(run_dir, ignore_errors=True)


def _fly(args: argparse.Namespace, sitl: Path, scenario: Path, wind: Any, run_dir: Path) -> int:
    from sepassured.sitleval import recording
    from sepassured.sitleval.harness import EvalOptions, Harness
    from sepassured.sitleval.probe import Probe

    opts = EvalOptions(
        flavour=args.autopilot,
        sitl=sitl,
        scenario=scenario,
        run_dir=run_dir,
        wind=wind,
        seed=args.seed,
        timeout_s=args.timeout,
    )

    def say(text: str) -> None:
        print(f"sitl-eval: {text}", file=sys.stderr, flush=True)

    async def main() -> recording.Recording:
        harness = (Probe if args.probe else Harness)(opts, say)
        task = asyncio.current_task()
        loop = asyncio.get_running_loop()
        stopping = False

        def stop() -> None:
            nonlocal stopping
            if not stopping and task is not None:
                stopping = True
                task.cancel()

        for sig in (signal.SIGTERM, signal.SIGINT):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(sig, stop)
        return await harness.run()

    try:
        rec = asyncio.run(main())
    except asyncio.CancelledError:
        print("sitl-eval: interrupted", file=sys.stderr)
        return cli.EXIT_NEGATIVE
    path = run_dir / "recording.json"
    recording.save(rec, path)
    return _score(args, path)


def _score(args: argparse.Namespace, path: Path) -> int:
    from sepassured.scenario import load_scenario
    from sepassured.sitleval import recording
    from sepassured.sitleval.plot import plot_run
    from sepassured.sitleval.report import build

    rec = recording.load(path)
    if rec.probe_steps:
        return _probe_result(args, rec)
    scenario = load_scenario(rec.scenario_path)
    built = build(rec, scenario)
    doc = built.report
    if args.json is not None:
        cli.write_json(args.json, doc)
    if args.plot is not None and built.flight is not None and built.flight.t_s.size >= 2:
        title = f"{scenario.name} on {rec.flavour} SITL" + (
            f", wind {rec.wind}" if rec.wind else ""
        )
        plot_run(
            args.plot,
            title=title,
            flight=built.flight,
            predicted=built.predicted,
            separation=scenario.separation,
        )
    print(summary(doc))
    finished = "encounter over" in rec.phases
    return cli.EXIT_OK if finished and all(doc["checks"].values()) else cli.EXIT_NEGATIVE


def _table(paths: list[Path]) -> int:
    from sepassured.sitleval.table import table, timeline

    runs = []
    for path in paths:
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
            runs.append((path.stem, doc))
        except (OSError, ValueError) as exc:
            raise InputError(str(path), "", f"cannot read: {exc}") from exc
        if not isinstance(doc, dict) or "checks" not in doc:
            raise InputError(str(path), "", "not a sitl-eval report")
    print(table(runs))
    for name, doc in runs:
        print()
        print(timeline(name, doc))
    return cli.EXIT_OK


def _probe_result(args: argparse.Namespace, rec: Any) -> int:
    from sepassured.sitleval.probe import probe_report

    doc = probe_report(rec)
    if args.json is not None:
        cli.write_json(args.json, doc)
    print(
        f"probe of {doc['autopilot']} {doc['autopilot_version']}: cruise "
        f"{doc['cruise_airspeed_mps']} m/s, wind from {doc['wind_messages']}"
    )
    for step in doc["steps"]:
        extra = {k: v for k, v in step.items() if k not in ("step", "from", "to")}
        print(f"  {step['from']:6.1f}-{step['to']:6.1f} s  {step['step']}: {extra}")
    return cli.EXIT_OK if doc["finished"] else cli.EXIT_NEGATIVE


def summary(doc: dict[str, Any]) -> str:
    """The report's figures in a few lines."""
    dev, alt, rest = doc["deviation"], doc["waypoint_altitude"], doc["mission_restored"]
    lines = [
        f"{doc['scenario']} on {doc['autopilot']} {doc['autopilot_version']}"
        + (f", wind {doc['wind']}" if doc["wind"] else ""),
        f"  LOS {doc['los_seconds']} s, min separation ratio {doc['min_separation_ratio']}"
        f" ({doc.get('worst_intruder')} at t = {doc.get('worst_time')} s)",
        f"  uploads {doc['uploads']} (restores {doc['restores']}, flaps {doc['flaps']}), "
        f"replans {doc['replans']}",
        f"  waypoints {alt['lowest_agl_m']}..{alt['highest_agl_m']} m above home "
        f"(floor {alt['floor_agl_m']} m)",
        "  speed items: "
        + (
            ", ".join(
                f"{s['speed_mps']} ({s['as']}, type {s['speed_type']})" for s in doc["speed_items"]
            )
            or "none"
        ),
        f"  mission restored item for item: {rest['item_for_item']}, airspeed after the restore"
        f" {rest['airspeed_after_restore_mps']} m/s (cruise {rest['cruise_airspeed_mps']})",
        f"  predicted vs flown: {dev['max_horizontal_m']} m horizontal, {dev['max_vertical_m']} m"
        f" vertical (margin {dev['margin_horizontal_m']} / {dev['margin_vertical_m']} m)",
        "  checks: " + ", ".join(f"{k} {'ok' if v else 'FAIL'}" for k, v in doc["checks"].items()),
    ]
    lines += [f"  note: {n}" for n in doc["notes"]]
    return "\n".join(lines)


cli.register("sitl-eval", _add, _run)
