"""``sepassured inject``: a scenario's intruders as ADSB_VEHICLE reports on a MAVLink link.

``inject SCENARIO --to URL [--rate HZ] [--seed N] [--perfect] [--duration S]
[--time-scale X] [--origin-from-ownship [--from URL] [--mission-from MAVSDK_URL]
[--wait-leg]] [--ownship-timeout S] [--not-simulated] [--system-id N]``

Sends one ADSB_VEHICLE per intruder every ``1 / rate`` scenario seconds (``--rate``,
else the scenario's ``adsb.rate``, else 1 Hz), corrupted by the ADS-B error model of
:mod:`sepassured.sim.adsb` at the scenario's ``adsb.nacp`` / ``adsb.nacv`` (default the
14 CFR 91.227 minimums, NACp 8 / NACv 1), or exact with ``--perfect``. Intruders fly the
scenario's constant velocities from scenario time 0 = the moment injection starts.

Placement on the Earth
----------------------
* by the scenario's ``origin`` (``lat_deg``, ``lon_deg``, ``alt_msl_m``, ``course_deg``):
  the path frame's origin and ``y`` direction; scenario ``z`` values are AMSL;
* or ``--origin-from-ownship``: listen on ``--from URL`` (default: the ``--to`` link)
  for the autopilot's GLOBAL_POSITION_INT; the scenario's start node is put where the
  ownship is (latitude, longitude *and* altitude: every scenario ``z`` is shifted by
  ``ownship altitude - start z``), and the path frame's ``y`` points along the mission
  leg being flown when ``--mission-from`` names a MAVSDK URL of the autopilot (the
  mission is downloaded through :mod:`sepassured.mission`; the leg runs from the
  positional item before the MISSION_CURRENT target to the target), else along the
  ownship's course over ground (its heading when it flies slower than
  ``MIN_COURSE_SPEED_MPS``). It waits up to ``--ownship-timeout`` for the ownship; a
  mission that cannot be read falls back to the course over ground, with a warning.
  With ``--wait-leg`` it first waits until the aircraft flies a leg of its mission
  (armed in its mission mode, past the take-off, level: :mod:`sepassured.leg`), so a
  script started with the autopilot does not place the encounter at the runway.

URLs are :func:`sepassured.mavlink.url.parse_url`'s: ``udpout:HOST:PORT`` sends to
a daemon, a simulated autopilot or SITL listening there (the usual choice);
``udpin:HOST:PORT`` waits for the peer to speak first. Reports come from system
``--system-id`` (default 1), component 156 (MAV_COMP_ID_ADSB), flagged SIMULATED unless
``--not-simulated``. A progress line on stderr; Ctrl-C (or SIGTERM) ends it cleanly with
exit 0; a bad scenario or URL exits 2; an ownship never heard exits 1.

The work is done by :class:`sepassured.inject.Injector`.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import signal
import sys

from sepassured import cli
from sepassured.errors import InputError
from sepassured.inject import DEFAULT_SYSTEM_ID, OWNSHIP_TIMEOUT_S, Injector, InjectStats
from sepassured.scenario import load_scenario


def _add_inject(p: argparse.ArgumentParser) -> None:

    p.add_argument(
        "scenario",
        type=cli.scenario_arg,
        metavar="SCENARIO",
        help="scenario YAML file, or a bundled name (paper_table3)",
    )
    p.add_argument(
        "--to",
        required=True,
        metavar="URL",
        help="where to send: udpout:HOST:PORT (or udpin:HOST:PORT, /dev/tty...:BAUD)",
    )
    p.add_argument(
        "--rate",
        type=float,
        default=None,
        metavar="HZ",
        help="reports per intruder per scenario second (default: scenario adsb.rate, 1)",
    )
    p.add_argument("--seed", type=int, default=None, help="seed of the ADS-B error model")
    p.add_argument(
        "--perfect",
        action="store_true",
        help="send the true states: no error, latency, dropouts or quantisation",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="stop after S scenario seconds (default: run until Ctrl-C)",
    )
    p.add_argument(
        "--time-scale",
        type=float,
        default=1.0,
        metavar="X",
        help="scenario seconds per wall second (default 1)",
    )
    p.add_argument(
        "--origin-from-ownship",
        action="store_true",
        help="put the scenario's start at the live ownship, y along its course",
    )
    p.add_argument(
        "--from",
        dest="from_url",
        default=None,
        metavar="URL",
        help="where to hear the ownship's GLOBAL_POSITION_INT (default: --to)",
    )
    p.add_argument(
        "--mission-from",
        dest="mission_url",
        default=None,
        metavar="MAVSDK_URL",
        help="with --origin-from-ownship: download the mission through MAVSDK here "
        "(e.g. udpout://127.0.0.1:14550) and point y along the leg being flown",
    )
    p.add_argument(
        "--wait-leg",
        action="store_true",
        help="with --origin-from-ownship: first wait until the aircraft flies a leg of its "
        "mission (armed, mission mode, past the take-off, level)",
    )
    p.add_argument(
        "--ownship-timeout",
        type=float,
        default=OWNSHIP_TIMEOUT_S,
        metavar="S",
        help=f"how long to wait for the ownship (default {OWNSHIP_TIMEOUT_S:g} s)",
    )
    p.add_argument(
        "--not-simulated",
        action="store_true",
        help="clear the SIMULATED flag (the daemon may be set to ignore simulated traffic)",
    )
    p.add_argument(
        "--system-id",
        type=int,
        default=DEFAULT_SYSTEM_ID,
        help=f"MAVLink system id to send from (default {DEFAULT_SYSTEM_ID})",
    )


def _run_inject(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if not 1 <= args.system_id <= 255:
        raise InputError("--system-id", "", f"expected 1..255, got {args.system_id}")
    tty = sys.stderr.isatty()

    def progress(stats: InjectStats) -> None:
        if stats.ticks == 1 and injector.placement is not None:
            f, p = injector.placement.frame, injector.placement
            quality = (
                "perfect"
                if args.perfect
                else f"NACp {injector.model.nacp} NACv {injector.model.nacv}"
            )
            print(
                f"inject {scenario.name}: start node at {f.origin.lat_deg:.7f}, "
                f"{f.origin.lon_deg:.7f}, {f.origin.alt_msl_m:.1f} m AMSL, course "
                f"{f.course_deg:.1f} deg (from {p.how}); sending to {args.to} at "
                f"{injector.rate_hz:g} Hz x{injector.time_scale:g}, {quality}",
                file=sys.stderr,
                flush=True,
            )
        if tty:
            print(f"\rinject {scenario.name}: {stats.line()}   ", end="", file=sys.stderr)
        elif stats.ticks == 1 or stats.ticks % max(1, round(10 * injector.rate_hz)) == 0:
            print(f"inject {scenario.name}: {stats.line()}", file=sys.stderr, flush=True)

    injector = Injector(
        scenario,
        args.to,
        origin_from_ownship=args.origin_from_ownship,
        from_url=args.from_url,
        mission_url=args.mission_url,
        rate_hz=args.rate,
        seed=args.seed,
        perfect=args.perfect,
        duration_s=args.duration,
        time_scale=args.time_scale,
        simulated=not args.not_simulated,
        system_id=args.system_id,
        ownship_timeout_s=args.ownship_timeout,
        wait_leg=args.wait_leg,
        on_progress=progress,
        progress_period_s=0.5 if tty else 0.0,
    )
    if injector.origin_from_ownship:
        print(
            f"inject {scenario.name}: waiting for the ownship on {injector.from_url} ...",
            file=sys.stderr,
            flush=True,
        )

    async def main() -> InjectStats:
        loop = asyncio.get_running_loop()
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(signal.SIGTERM, injector.stop)
        return await injector.run()

    interrupted = False
    try:
        asyncio.run(main())
    except KeyboardInterrupt:
        interrupted = True
    end = "\n" if tty else ""
    how = "interrupted" if interrupted else "done"
    print(f"{end}inject {scenario.name}: {how}: {injector.stats.line()}", file=sys.stderr)
    return cli.EXIT_OK


cli.register(
    "inject",
    _add_inject,
    _run_inject,
)
