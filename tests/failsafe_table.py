"""The table of issue 10's attacks with the figures measured: every attack of the
fail-safe tests (``tests/test_failsafe_*.py``) run once more, on the same rig, and
printed as one Markdown table (ticks p50/p99, RSS growth, uploads, messages to the
ground station, recovery times).

Run from the repository root, under ``nice`` (about five minutes on two cores)::

    nice -n 19 python3 tests/failsafe_table.py [--only TEXT] [--flood-scale X]

``--only`` keeps the attacks whose name contains TEXT; ``--flood-scale 1`` runs the
flood at the issue's real rate (200 reports a second of wall time: slower, and the
tick times are then those the issue's target is about).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import test_failsafe_traffic as traffic
from failsafe import TIME_SCALE, Figures, Rig, on_a_rig, table
from test_failsafe_edits import edit_before_the_conflict, edit_mid_avoidance
from test_failsafe_link import heartbeat_spoof, restore_under_mission_spoof
from test_failsafe_restart import (
    BUSY_AFTER_SIGTERM_S,
    STOP_TIMEOUT_S,
    autopilot_reboot,
    autopilot_reboot_keeping_the_avoidance,
    daemon_restart,
    sigterm_while_busy,
)
from test_failsafe_state import (
    crash_with_damaged_state,
    deep_yaml_config,
    locked_dir,
    unwritable_state_directory,
)
from test_failsafe_tcp import over_tcp

from sepassured.model.missions import Flavour


@dataclass(frozen=True, slots=True)
class Attack:
    name: str
    flavour: Flavour
    fly: Callable[[Rig], Awaitable[Any]]
    """The attack on a fresh rig; its :class:`Figures` (or something holding them)."""
    scale: float = TIME_SCALE
    locked: bool = False
    """Run on a state directory that cannot be written."""


def _figures(result: Any) -> Figures:
    if isinstance(result, Figures):
        return result
    if isinstance(result, tuple):
        return next(r for r in result if isinstance(r, Figures))
    figures: Figures = result.figures
    return figures


def attacks(flood_scale: float) -> list[Attack]:
    both: tuple[Flavour, ...] = ("ardupilot", "px4")
    out = [
        *(Attack("1 HEARTBEAT spoof", f, heartbeat_spoof) for f in both),
        *(Attack("2 ICAO capture", f, traffic.icao_capture) for f in both),
        *(Attack("3-4 crash, state file damaged 7 ways", f, crash_with_damaged_state)
          for f in both),
        Attack("5 deep YAML config", "ardupilot", deep_yaml_config, scale=1.0),
        Attack("6 flood", "ardupilot", traffic.flood, scale=flood_scale),
        Attack("7 own transponder", "ardupilot", traffic.own_transponder),
        *(Attack("8 autopilot restart (operator's mission)", f, autopilot_reboot) for f in both),
        Attack("8 autopilot restart (avoidance)", "ardupilot",
               autopilot_reboot_keeping_the_avoidance),
        Attack("9 daemon SIGTERM + restart", "px4", daemon_restart),
        Attack("10 SIGTERM, busy 12 s", "px4",
               lambda rig: sigterm_while_busy(rig, BUSY_AFTER_SIGTERM_S)),
        Attack("10 SIGTERM, busy past the stop timeout", "ardupilot",
               lambda rig: sigterm_while_busy(rig, 2 * STOP_TIMEOUT_S)),
        Attack("11 unwritable state directory", "px4", unwritable_state_directory, locked=True),
        *(Attack("12 mission-protocol spoof", f, restore_under_mission_spoof) for f in both),
        Attack("13 ICAO 0", "px4", traffic.icao_zero),
        *(Attack("14 edit, same count", f, edit_before_the_conflict) for f in both),
        *(Attack("14 new mission mid-avoidance", f, edit_mid_avoidance) for f in both),
        Attack("15 tcp: (one drop)", "ardupilot", lambda rig: over_tcp(rig, "tcp")),
        Attack("15 tcpin:", "px4", lambda rig: over_tcp(rig, "tcpin")),
    ]  # fmt: skip
    return out


def measure(attack: Attack) -> Figures:
    with tempfile.TemporaryDirectory() as tmp:
        state_dir = locked_dir(Path(tmp)) if attack.locked else Path(tmp)

        t = time.monotonic()
        figures = _figures(on_a_rig(attack.flavour, state_dir, attack.fly, attack.scale))
        wall = time.monotonic() - t
        if attack.locked:
            state_dir.chmod(0o700)
    notes = {**figures.notes, "wall_s": f"{wall:.0f}"}
    name = f"{attack.name}: {figures.attack} (x{attack.scale:g} clock)"
    return replace(figures, attack=name, notes=notes)


def first_line(exc: BaseException) -> str:
    """An exception's first line, fit for a table cell."""
    text = str(exc).strip().splitlines()
    return (text[0] if text else "")[:120].replace("|", "/")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="", help="attacks whose name contains this")
    parser.add_argument("--flood-scale", type=float, default=traffic.FLOOD_SCALE)
    args = parser.parse_args(argv)
    rows = []
    for attack in attacks(args.flood_scale):
        if args.only not in attack.name:
            continue
        try:
            rows.append(measure(attack))
        except Exception as exc:  # one attack's failure is a row, not the end of the table
            rows.append(
                Figures(
                    attack=f"{attack.name}: FAILED: {type(exc).__name__}: {first_line(exc)}",
                    flavour=attack.flavour,
                    los_s=math.nan,
                    min_ratio=math.nan,
                    ticks=0,
                    tick_p50_ms=math.nan,
                    tick_p99_ms=math.nan,
                    rss_growth_mb=math.nan,
                    uploads=0,
                    gcs_texts=0,
                    collisions=0,
                )
            )
        print(f"measured: {rows[-1].attack} ({rows[-1].flavour})", file=sys.stderr, flush=True)
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
