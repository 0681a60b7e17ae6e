"""Command line: ``main(argv) -> int``. The only place that sets up logging.

Each sub-command lives in a module of :mod:`sepassured.commands` that declares its
arguments (``add(parser)``) and runs it (``run(args) -> int``), and hands both to
:func:`register` when imported; :data:`COMMANDS` says which module holds which command.
Only the command being run is imported and given its full parser, so a one-shot
``sepassured plan`` pays for nothing else.

Exit codes: 0 success, 1 a negative result (an infeasible plan, a failed check), 2 bad
input (one line naming the file, key and problem on stderr), 141 when the reader of
stdout went away (``sepassured plan | head -3``), quietly, as a process SIGPIPE stopped.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from sepassured import __version__
from sepassured.errors import InputError, SepAssuredError

log = logging.getLogger("sepassured")

EXIT_OK = 0
EXIT_NEGATIVE = 1
EXIT_BAD_INPUT = 2
EXIT_BROKEN_PIPE = 128 + 13
"""What a shell reports for a process stopped by SIGPIPE (128 + signal 13)."""

Runner = Callable[[argparse.Namespace], int]
Adder = Callable[[argparse.ArgumentParser], None]

COMMANDS: dict[str, tuple[str, str]] = {
    "plan": ("sepassured.commands.plan", "plan one scenario offline; write plan JSON and a plot"),
    "bench": (
        "sepassured.commands.plan",
        "benchmark the planner (PIQP vs CVXPY/Clarabel, scaling, extended)",
    ),
    "sim": (
        "sepassured.commands.sim",
        "closed-loop simulation of a scenario (virtual clock, no sockets)",
    ),
    "demo": (
        "sepassured.commands.demo",
        "the daemon against the simulated autopilot and injected traffic",
    ),
    "montecarlo": (
        "sepassured.commands.montecarlo",
        "closed-loop encounters (random or MIT LL encounter models): sepassured, no "
        "avoidance, a reactive baseline and the clairvoyant bound, with risk ratios",
    ),
    "inject": (
        "sepassured.commands.inject",
        "send a scenario's intruders as ADS-B (ADSB_VEHICLE) on a MAVLink link",
    ),
    "sim-autopilot": (
        "sepassured.commands.simautopilot",
        "a simulated ArduPilot / PX4 fixed-wing autopilot speaking MAVLink on UDP",
    ),
    "run": (
        "sepassured.commands.run",
        "run the separation-assurance daemon (until SIGTERM / SIGINT)",
    ),
    "check-config": (
        "sepassured.commands.config",
        "check a daemon config file (exit 0 ok, 2 bad) without starting anything",
    ),
    "sitl-eval": (
        "sepassured.commands.sitleval",
        "one encounter against a real ArduPlane / PX4 SITL, unattended; report and figure",
    ),
}
"""Sub-command -> (the module that registers it, its one-line help)."""

_REGISTERED: dict[str, tuple[Adder, Runner]] = {}


def register(name: str, add: Adder, run: Runner) -> None:
    """Register a sub-command; each ``sepassured.commands.*`` module calls this on import."""
    if name not in COMMANDS:
        raise ValueError(f"sub-command {name!r} is not listed in cli.COMMANDS")
    if name in _REGISTERED and _REGISTERED[name] != (add, run):
        raise ValueError(f"sub-command {name!r} registered twice")
    _REGISTERED[name] = (add, run)


def scenario_arg(text: str) -> Path:
    """A scenario path, or the name of a bundled one (``paper_table1``, ``paper_table3``)."""
    path = Path(text)
    if path.exists() or path.suffix in (".yaml", ".yml"):
        return path
    from sepassured.scenario import bundled_scenario_path

    return bundled_scenario_path(text)


def add_scenario_arg(p: argparse.ArgumentParser, default: str) -> None:
    """The optional positional scenario argument: a file, or a bundled one's name."""
    p.add_argument(
        "scenario",
        type=scenario_arg,
        nargs="?",
        default=default,
        help=f"scenario YAML file or bundled name (default: {default})",
    )


def write_json(path: Path, doc: object) -> None:
    """Write a command's JSON document as the contracts of ``DESIGN.md`` are written
    (indent 1, a final newline), making its folder if need be."""
    import json

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")


def _wanted(argv: Sequence[str]) -> str | None:
    """The sub-command ``argv`` names (the first word that is not a global option)."""
    for word in argv:
        if word in COMMANDS:
            return word
        if word == "--" or not word.startswith("-"):
            return None
    return None


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser. When ``argv`` names a command, only that command is declared (its
    module imported, its arguments added): argparse spends milliseconds per sub-parser.
    Otherwise (``sepassured --help``, a typo) every command is listed with its help."""
    wanted = None if argv is None else _wanted(argv)
    parser = argparse.ArgumentParser(
        prog="sepassured", description="Separation assurance for small unmanned aircraft."
    )
    parser.add_argument("--version", action="version", version=f"sepassured {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        if wanted is not None and name != wanted:
            continue
        p = sub.add_parser(name, help=help_text, description=help_text)
        if argv is None or name == wanted:
            importlib.import_module(module)
            add, run = _REGISTERED[name]
            add(p)
            p.set_defaults(_run=run)
    return parser


def _setup_logging(verbose: int) -> None:
    level = logging.WARNING - 10 * verbose
    logging.basicConfig(
        level=max(level, logging.DEBUG),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(argv).parse_args(argv)
    _setup_logging(args.verbose)
    run: Runner = args._run
    try:
        code = run(args)
        sys.stdout.flush()  # a closed pipe shows here, not at exit
        return code
    except BrokenPipeError:
        # Whoever read stdout has gone (``| head``): stop quietly, and point stdout at
        # /dev/null so that the interpreter's last flush does not complain either.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        return EXIT_BROKEN_PIPE
    except InputError as exc:
        print(f"sepassured {args.command}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SepAssuredError as exc:
        print(f"sepassured {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_NEGATIVE


def entry() -> None:
    sys.exit(main())
