"""The journal of uploaded avoidances: how the daemon knows its own missions again after
any crash, whatever became of the state file.

Before an avoidance is uploaded, one line goes into ``uploads.journal`` in the state
directory (appended, flushed, fsync'd): the avoidance's **fingerprint** and what resuming
it needs (the operator's mission it was spliced into, where it was spliced, which item it
rejoins, how it passes each intruder). A mission downloaded from the autopilot whose
fingerprint is in the journal is the daemon's own avoidance: never the operator's.

The fingerprint is a SHA-256 of what an autopilot stores of the mission exactly: the
commands, the degE7 positions and the commanded speeds (not the ``current`` flag nor
ArduPilot's home), so a mission uploaded and downloaded again has the same one. The
avoidance's computed waypoint positions make it the daemon's alone.

The file is kept apart from the state file and written differently (appended lines, not
a replaced file): a truncated last line loses one entry, a garbled line is skipped and
counted, and no content of it can stop the daemon. It is bounded: past ``MAX_ENTRIES``
it is rewritten (atomically) with the newest ``KEEP_ENTRIES``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import struct
import tempfile
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from sepassured.decision import Avoidance
from sepassured.errors import InputError
from sepassured.mavlink.items import int_coordinates
from sepassured.model import frozen
from sepassured.model.missions import MavCmd, Mission, MissionItem
from sepassured.statefile import mission_from_json, mission_to_json

JOURNAL_NAME = "uploads.journal"
MAX_ENTRIES = 256
KEEP_ENTRIES = 64
"""An encounter uploads a handful of avoidances: 64 cover many flights, 256 lines of a
few kB each keep the file small."""
MAX_LINE_BYTES = 4 * 1024 * 1024
"""A line longer than this is not ours (a 2,000-item mission is well under 1 MB)."""
MAX_FILE_BYTES = 64 * 1024 * 1024


def _item_bytes(item: MissionItem) -> bytes:
    """What an autopilot keeps exactly of an item: its command, the degE7 position of a
    positional item, the speed type and speed (to 0.25 m/s) of a DO_CHANGE_SPEED.
    Altitudes (ArduPilot stores centimetres, in a frame of its choosing) and the other
    params (packed into ArduPilot's own storage) do not come back bit for bit."""
    out = struct.pack("<H", item.command & 0xFFFF)
    if item.has_position and math.isfinite(item.lat_deg) and math.isfinite(item.lon_deg):
        out += struct.pack("<ii", *int_coordinates(item))
    if item.command == MavCmd.DO_CHANGE_SPEED:
        speed = round(item.param2 * 4) if math.isfinite(item.param2) else 0
        kind = int(item.param1) if math.isfinite(item.param1) else 0
        out += struct.pack("<ii", kind, speed)
    return out


def fingerprint(mission: Mission) -> str:
    """The mission's wire fingerprint (module docstring)."""
    digest = hashlib.sha256()
    for item in mission.items:
        digest.update(_item_bytes(item))
    return digest.hexdigest()


@frozen
class Entry:
    """One uploaded avoidance."""

    fingerprint: str
    operator: Mission
    avoidance: Avoidance
    unix_s: float


class Journal:
    """The journal file at ``path`` (module docstring)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.skipped = 0
        """Lines that could not be read (counted, never fatal)."""
        self._entries: dict[str, Entry] | None = None

    @classmethod
    def in_dir(cls, state_dir: str | os.PathLike[str]) -> Journal:
        return cls(Path(state_dir) / JOURNAL_NAME)

    def entries(self) -> dict[str, Entry]:
        """Fingerprint -> entry (the newest wins), read once."""
        if self._entries is None:
            self._entries = {e.fingerprint: e for e in self._read()}
        return self._entries

    def lookup(self, mission: Mission) -> Entry | None:
        """The entry of ``mission`` if the daemon uploaded it."""
        if not mission.items:
            return None
        return self.entries().get(fingerprint(mission))

    def record(self, operator: Mission, avoidance: Avoidance) -> None:
        """Append ``avoidance`` (spliced into ``operator``) before it is uploaded;
        InputError when the line cannot be written."""
        entry = Entry(
            fingerprint=fingerprint(avoidance.mission),
            operator=operator,
            avoidance=avoidance,
            unix_s=time.time(),
        )
        line = json.dumps(_entry_json(entry), allow_nan=False, separators=(",", ":")) + "\n"
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.path, "a", encoding="utf-8") as f:
                f.write(line)
                f.flush()
                os.fsync(f.fileno())
        except OSError as exc:
            raise InputError(str(self.path), "", f"cannot write: {exc.strerror or exc}") from exc
        entries = self.entries()
        entries[entry.fingerprint] = entry
        if len(entries) > MAX_ENTRIES:
            self._compact(list(entries.values())[-KEEP_ENTRIES:])

    def _compact(self, keep: list[Entry]) -> None:
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=".journal-")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                for e in keep:
                    f.write(json.dumps(_entry_json(e), separators=(",", ":")) + "\n")
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except OSError as exc:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise InputError(str(self.path), "", f"cannot rewrite: {exc.strerror}") from exc
        self._entries = {e.fingerprint: e for e in keep}

    def _read(self) -> Iterable[Entry]:
        try:
            size = self.path.stat().st_size
            if size > MAX_FILE_BYTES:
                self.skipped += 1
                return []
            raw = self.path.read_bytes()
        except FileNotFoundError:
            return []
        except OSError:
            self.skipped += 1
            return []
        out = []
        for line in raw.split(b"\n"):
            if not line.strip():
                continue
            try:
                if len(line) > MAX_LINE_BYTES:
                    raise ValueError("line too long")
                out.append(_entry_from_json(json.loads(line)))
            except (ValueError, TypeError, KeyError, RecursionError, OverflowError, InputError):
                self.skipped += 1  # a truncated or garbled line: that entry is lost
        return out


def _entry_json(e: Entry) -> dict[str, Any]:
    a = e.avoidance
    return {
        "fingerprint": e.fingerprint,
        "unix_s": e.unix_s,
        "operator": mission_to_json(e.operator),
        "avoidance": mission_to_json(a.mission),
        "first_index": a.first_index,
        "count": a.count,
        "rejoin_index": a.rejoin_operator_index,
        "sides": [list(s) for s in a.sides],
        "heuristic": a.heuristic,
    }


def _int(value: object, lo: int, hi: int) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not lo <= value <= hi:
        raise ValueError(f"expected an integer in {lo}..{hi}, got {value!r}")
    return value


def _entry_from_json(data: Any) -> Entry:
    source = "journal"
    operator = mission_from_json(data["operator"], source, "operator")
    mission = mission_from_json(data["avoidance"], source, "avoidance")
    n = len(mission.items)
    sides = tuple((str(s[0]), str(s[1])) for s in data["sides"])
    avoidance = Avoidance(
        mission=mission,
        first_index=_int(data["first_index"], 0, n),
        count=_int(data["count"], 0, n),
        rejoin_operator_index=_int(data["rejoin_index"], 0, max(len(operator.items) - 1, 0)),
        sides=sides,
        heuristic=str(data["heuristic"]),
    )
    fp = str(data["fingerprint"])
    if fp != fingerprint(mission):
        raise ValueError("fingerprint does not match the mission")
    unix_s = float(data["unix_s"])
    return Entry(fingerprint=fp, operator=operator, avoidance=avoidance, unix_s=unix_s)
