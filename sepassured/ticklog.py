"""One replan tick as the daemon logs it, and as :class:`TickRecord` keeps it (tests,
``status``)."""

from __future__ import annotations

import logging
from dataclasses import dataclass

from sepassured.decision import Decision
from sepassured.missionkeeper import kv

log = logging.getLogger("sepassured.daemon")


@dataclass(frozen=True, slots=True, kw_only=True)
class TickRecord:
    """One replan tick, as logged."""

    time_s: float
    action: str
    reason: str
    advisory: bool
    acted: bool
    """Whether the daemon carried the decision out (queued its upload / command)."""
    tracks: int
    conflicts: int
    chosen: str | None
    solve_ms: float | None
    tick_ms: float
    current_index: int | None


def log_tick(
    decision: Decision,
    now: float,
    reason: str,
    acted: bool,
    tick_ms: float,
    current: int | None,
    wind: tuple[float, float],
) -> TickRecord:
    """One replan line in the log (INFO when it planned or saw a threat), and its record."""
    s = decision.stats
    fields = {
        "event": "replan",
        "action": decision.action,
        "advisory": decision.advisory,
        "tracks": s.tracks,
        "conflicts": s.conflicts,
        "chosen": s.chosen,
        "solve_ms": s.solve_ms,
        "tick_ms": round(tick_ms, 2),
        "note": s.note,
        "current_index": current,
        "wind": f"{wind[0]:.1f},{wind[1]:.1f}",
        "upload": "queued" if acted and decision.uploads else "none",
    }
    planned = decision.plan is not None or decision.action in ("upload", "restore", "fallback")
    level = logging.INFO if planned or decision.threats else logging.DEBUG
    log.log(
        level, "replan: %s: %s; %s", decision.action, reason, kv(fields), extra={"fields": fields}
    )
    return TickRecord(
        time_s=now,
        action=decision.action,
        reason=reason,
        advisory=decision.advisory,
        acted=acted,
        tracks=s.tracks,
        conflicts=s.conflicts,
        chosen=s.chosen,
        solve_ms=s.solve_ms,
        tick_ms=tick_ms,
        current_index=current,
    )
