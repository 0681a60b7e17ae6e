"""The figures of several evaluation reports as one Markdown table (``sitl-eval --table
REPORT.json ...``), as ``sitl/RESULTS.md`` shows them. Pure."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


def _num(value: Any, fmt: str = "{:g}") -> str:
    return "–" if value is None else fmt.format(value)


def _speeds(doc: dict[str, Any]) -> str:
    items = doc["speed_items"]
    if not items:
        return "none"
    bad = sum(1 for s in items if not s["within_limits"])
    shown = ", ".join(
        f"{s['speed_mps']:g}" + ("c" if s["as"].startswith("COMMAND") else "") for s in items
    )
    return shown + (f" ({bad} outside)" if bad else " (all inside)")


def row(name: str, doc: dict[str, Any]) -> str:
    """One run's table row."""
    alt, dev, rest = doc["waypoint_altitude"], doc["deviation"], doc["mission_restored"]
    stalls = doc.get("stalls", {})
    cells = [
        name,
        _num(doc["los_seconds"], "{:.2f}"),
        _num(doc["min_separation_ratio"], "{:.2f}"),
        f"{doc['uploads']} ({doc['restores']})"
        + (f" + {doc['refused_uploads']} refused" if doc.get("refused_uploads") else ""),
        str(doc["flaps"]),
        f"{_num(alt['lowest_agl_m'], '{:.0f}')} / {_num(alt['highest_agl_m'], '{:.0f}')}",
        _speeds(doc),
        "yes" if rest["item_for_item"] else "no",
        f"{_num(rest['airspeed_before_mps'], '{:.1f}')} → "
        f"{_num(rest['airspeed_after_restore_mps'], '{:.1f}')}",
        f"{_num(dev['max_horizontal_m'], '{:.0f}')} / {_num(dev['max_off_route_m'], '{:.0f}')}"
        f" / {_num(dev['max_vertical_m'], '{:.0f}')}",
        f"{_num(stalls.get('max_gap_s'), '{:.1f}')} ({_num(stalls.get('gaps_over_1_s'))})",
        str(sum(1 for ok in doc["checks"].values() if ok)) + f"/{len(doc['checks'])}",
    ]
    return "| " + " | ".join(cells) + " |"


HEADER = (
    "| run | LOS s | min ratio | uploads (restores) | flaps | waypoints agl m low / high "
    "| speed items m/s (c: command) | restored item for item | airspeed before → after "
    "restore m/s | deviation m: at equal times / off route / vertical | longest stall s "
    "(> 1 s) | checks |\n|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def table(runs: Sequence[tuple[str, dict[str, Any]]]) -> str:
    """The Markdown table of ``(name, report)`` runs."""
    return "\n".join([HEADER, *(row(name, doc) for name, doc in runs)])


def timeline(name: str, doc: dict[str, Any]) -> str:
    """What the ground station was told during one run, from the injection on: each
    ``DAA:`` STATUSTEXT, each change of a COLLISION's (intruder, action, threat level),
    and each upload."""
    events: list[tuple[float, str]] = []
    for s in doc["statustext"]:
        if s["t"] is not None and s["t"] >= 0 and s["text"].startswith("DAA"):
            events.append((s["t"], f"STATUSTEXT {s['text']!r}"))
    last: dict[str, tuple[int, int]] = {}
    for c in doc["collisions"]:
        key = (c["action"], c["threat_level"])
        if last.get(c["id"]) != key:
            last[c["id"]] = key
            events.append(
                (
                    c["t"],
                    f"COLLISION {c['id']} action {c['action']} threat {c['threat_level']}"
                    f" (CPA in {c['time_to_minimum_delta_s']} s, "
                    f"{c['horizontal_minimum_delta_m']} m / {c['altitude_minimum_delta_m']} m)",
                )
            )
    for u in doc["upload_log"]:
        events.append(
            (u["t"], f"upload {u['kind'] or 'refused'}: {u['items']} items, result {u['result']}")
        )
    lines = [f"{name}:"]
    lines += [f"  {t:7.1f} s  {text}" for t, text in sorted(events)]
    return "\n".join(lines)
