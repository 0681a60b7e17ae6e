"""The daemon's record of what is on the autopilot, and every mission transfer.

One worker runs every adapter call, one at a time: downloads and uploads. It follows the
autopilot, not its own last upload:

* **Downloads** at start, on arming, after the link or the autopilot came back (the
  daemon asks), when MISSION_CURRENT's opaque ``mission_id`` changes without an upload of
  ours (or differs from the one heard when the download began: an edit just after a
  download is not taken for the mission downloaded), when its item count stops
  matching, and, on an autopilot that has no opaque id,
  every ``CHECK_PERIOD_S`` and before every restore (an operator who edits the mission in
  flight, keeping the count, must never get the old one back). Each download is
  reconciled (:mod:`sepassured.reconcile`): an avoidance of ours is resumed, a new
  mission becomes the operator's (and is avoided against at the next tick).
* **Uploads** of the guardian's decisions. Before an avoidance goes up, the journal
  (:mod:`sepassured.journal`) and the state file say what it is; if either cannot be
  written the upload does not happen and the daemon turns advisory (``storage_ok``) with
  an alert: without a saved operator's mission a crash would lose it. After a restore the
  autopilot is returned to its default speed (DO_CHANGE_SPEED -2, through the daemon).
* **What the ground station hears** of it is what happened: an avoidance *uploaded*, a
  mission *restored*, an upload that *failed*.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace

from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.config import Config
from sepassured.decision import Action, Decision
from sepassured.errors import InputError, MissionError
from sepassured.guardian import Guardian
from sepassured.journal import Journal
from sepassured.mission import MissionUploader
from sepassured.model.events import MissionCurrent
from sepassured.model.missions import Flavour, Mission, neutral_index
from sepassured.reconcile import missions_match, reconcile
from sepassured.statefile import SavedState, StateFile

log = logging.getLogger("sepassured.daemon")

SYNC_RETRY_S = 5.0
"""Pause before retrying a failed mission download."""
MISSION_CHANGE_GRACE_S = 3.0
"""MISSION_CURRENT may show the old item count for a moment after an upload; only a
mismatch that lasts this long means someone else changed the mission."""
NO_ID_YET = -1
"""``_id_at_download`` when no MISSION_CURRENT.mission_id had been heard (ids are uint32)."""
CHECK_PERIOD_S = 30.0
"""Without an opaque mission id, the mission is downloaded this often to see operator
edits that keep the item count (a few hundred bytes a minute on a radio)."""
RETRY_S = 1.0
"""Pause between restore attempts on shutdown (a BUSY autopilot, lost datagrams)."""
UPLOAD_MARGIN_S = 5.0
"""Added to the adapter's own worst case (timeouts x attempts + backoff + verify)."""
TOTAL_FRESH_S = 5.0
"""A MISSION_CURRENT.total heard within this long of a download's end vouches for (or
against) the download's item count."""

Alert = Callable[[int, str], None]


@dataclass(frozen=True, slots=True, kw_only=True)
class UploadRecord:
    """One upload attempt and its outcome."""

    time_s: float
    action: str
    ok: bool
    detail: str
    items: int
    current_index: int | None
    elapsed_s: float
    mission: Mission = field(repr=False)


class MissionKeeper:
    """The mission worker and the record of the autopilot's mission (module docstring)."""

    def __init__(
        self,
        config: Config,
        *,
        state_file: StateFile,
        journal: Journal,
        alert: Alert,
        counters: Counter[str],
        after_restore: Callable[[], None],
    ) -> None:
        self.config = config
        self.state_file = state_file
        self.journal = journal
        self._alert = alert
        self.counters = counters
        self._after_restore = after_restore
        self.uploader: MissionUploader | None = None
        self.guardian: Guardian | None = None
        self.flavour: Flavour | None = None
        self.lock = asyncio.Lock()
        """Held while the guardian's beliefs change (and while it ticks)."""
        self.uploads: list[UploadRecord] = []
        self.saved: SavedState | None = None
        self.storage_ok = True
        self.current_index: int | None = None
        """The neutral index MISSION_CURRENT shows (None: unknown for the mission believed)."""
        self.busy = False
        self.pending: Decision | None = None
        self.want_sync: str | None = None
        self.upload_interrupted = False
        self.last_sync_s = -math.inf
        self._wake = asyncio.Event()
        self._mismatch_since: float | None = None
        self._counts_home: bool | None = None
        self._mission_id: int | None = None
        self._expect_new_id = True
        self._last_seen_id: int | None = None
        """The latest MISSION_CURRENT.mission_id heard."""
        self._last_total: tuple[int, float] | None = None
        """The latest MISSION_CURRENT.total (from the bound autopilot) and when."""
        self._id_at_download: int | None = None
        """The id heard when the download now believed began (``NO_ID_YET``: none was
        heard; None: the belief comes from an upload of ours)."""
        self.opaque_ids = False
        self._failed_attempt: Mission | None = None
        """Whether this autopilot sends MISSION_CURRENT.mission_id."""

    # ---------------------------------------------------------------- state file

    def load_state(self) -> None:
        try:
            self.saved = self.state_file.load()
        except InputError as exc:
            log.error("state file unreadable: %s", exc)
            try:
                moved = self.state_file.quarantine()
                log.error("state file moved aside to %s (kept for inspection)", moved)
            except InputError as exc2:
                log.error("%s", exc2)
            self.saved = None
            return
        if self.saved is not None:
            log.info(
                "state file %s: operator's mission of %d items%s",
                self.state_file.path,
                len(self.saved.operator.items),
                "; an avoidance was on the autopilot" if self.saved.uploaded else "",
            )

    def save_state(self, uploaded: Mission | None, rejoin_index: int | None) -> bool:
        g = self.guardian
        if g is None or g.operator is None or not g.operator.items or self.flavour is None:
            return True
        state = SavedState(
            flavour=self.flavour,
            operator=g.operator,
            uploaded=uploaded,
            rejoin_index=rejoin_index,
            saved_unix_s=time.time(),
        )
        try:
            self.state_file.save(state)
        except InputError as exc:
            self._storage_failed(f"state file not saved: {exc}")
            return False
        self.saved = state
        return True

    def _storage_failed(self, why: str) -> None:
        self.counters["state_save_failed"] += 1
        log.error("%s; advisory only until it can be written", why)
        if self.storage_ok:
            self._alert(mav.MAV_SEVERITY_CRITICAL, "DAA: state not saved, advisory only")
        self.storage_ok = False

    # ---------------------------------------------------------------- requests

    def request_sync(self, reason: str) -> None:
        if self.want_sync is None:
            self.want_sync = reason
        self._wake.set()

    def submit(self, decision: Decision) -> None:
        self.pending = decision
        self._wake.set()

    @property
    def idle(self) -> bool:
        return not (self.busy or self.pending is not None or self.want_sync)

    def budget_s(self) -> float:
        """The longest one upload may take (the adapter's retries and verification)."""
        s = self.config.mavsdk.adapter
        attempts = s.retries + 1
        backoff = s.retry_backoff_s * (2**s.retries - 1)
        total = 2 * attempts * s.call_timeout_s + backoff * 2 + 2 * s.verify_timeout_s
        return float(total + UPLOAD_MARGIN_S)

    # ---------------------------------------------------------------- MISSION_CURRENT

    def on_mission_current(self, mc: MissionCurrent, now_s: float) -> None:
        g = self.guardian
        if mc.mission_id is not None:
            self._last_seen_id = mc.mission_id
        if mc.total is not None:
            self._last_total = (mc.total, now_s)
        if self.flavour is None or g is None:
            return
        if mc.mission_id is not None:
            self.opaque_ids = True
            if self._expect_new_id or self._mission_id is None:
                if self.idle:
                    at_download, self._id_at_download = self._id_at_download, None
                    self._mission_id, self._expect_new_id = mc.mission_id, False
                    if at_download is not None and at_download != mc.mission_id:
                        # an edit between the download and this MISSION_CURRENT would
                        # otherwise be taken for the mission downloaded, and undone
                        log.info(
                            "opaque id %08x after the download (%s before it): downloading "
                            "again to be sure it is the mission believed",
                            mc.mission_id,
                            "none" if at_download == NO_ID_YET else f"{at_download:08x}",
                        )
                        self.request_sync("opaque id changed around the download")
                        return
            elif mc.mission_id != self._mission_id and self.idle:
                log.warning(
                    "the autopilot's mission changed (opaque id %08x -> %08x): downloading it",
                    self._mission_id,
                    mc.mission_id,
                )
                self.request_sync("mission changed on the autopilot (opaque id)")
                return
        believed = g.on_autopilot
        expected = set() if believed is None else self._expected_totals(believed)
        if mc.total is not None and expected and mc.total not in expected:
            if self._mismatch_since is None:
                self._mismatch_since = now_s
            elif now_s - self._mismatch_since > MISSION_CHANGE_GRACE_S and self.idle:
                self._mismatch_since = None
                log.warning(
                    "MISSION_CURRENT shows %d items, the daemon expects %s: the mission "
                    "was changed; downloading it",
                    mc.total,
                    " or ".join(str(n) for n in sorted(expected)),
                )
                self.request_sync("mission changed on the autopilot")
            return
        self._mismatch_since = None
        if self._counts_home is None and mc.total is not None and believed is not None:
            self._counts_home = mc.total == len(believed.items) + 1
        self.current_index = neutral_index(mc.seq, self.flavour)

    def _count_vouched_for(self, downloaded: Mission, now_s: float) -> bool:
        """Whether the count agrees with the bound autopilot's fresh MISSION_CURRENT.total
        (MAVSDK takes any sender: a spoofed MISSION_COUNT(0) empties a download)."""
        if self._last_total is None or now_s - self._last_total[1] > TOTAL_FRESH_S:
            return True
        return self._last_total[0] in self._expected_totals(downloaded)

    def _expected_totals(self, mission: Mission) -> set[int]:
        return expected_totals(len(mission.items), self.flavour, self._counts_home)

    # ---------------------------------------------------------------- the worker

    async def run(self) -> None:
        """Every adapter call, one at a time."""
        while True:
            try:
                async with asyncio.timeout(CHECK_PERIOD_S):
                    await self._wake.wait()
            except TimeoutError:
                if not self.opaque_ids and self.guardian is not None and self.idle:
                    self.request_sync("periodic check")
            self._wake.clear()
            if self.guardian is None:
                continue  # startup does the first sync itself
            if self.want_sync is not None:
                reason, self.want_sync = self.want_sync, None
                await self.sync(reason)
            decision, self.pending = self.pending, None
            if decision is not None:
                await self.upload(decision)

    async def sync(self, reason: str) -> bool:
        """Download the autopilot's mission and reconcile it; False if the download
        failed (retried later) or showed a mission other than the one believed."""
        loop = asyncio.get_running_loop()
        g, up = self.guardian, self.uploader
        assert g is not None and up is not None
        self.busy = True
        seen = NO_ID_YET if self._last_seen_id is None else self._last_seen_id
        try:
            try:
                async with asyncio.timeout(self.budget_s()):
                    downloaded = await up.download()
            except (MissionError, TimeoutError) as exc:
                self.counters["downloads_failed"] += 1
                log.warning(
                    "mission download (%s) failed: %s; retrying in %g s",
                    reason,
                    exc or "timed out",
                    SYNC_RETRY_S,
                )
                loop.call_later(SYNC_RETRY_S, self.request_sync, reason)
                return False
            self.counters["downloads"] += 1
            if not self._count_vouched_for(downloaded, loop.time()):
                self.counters["downloads_inconsistent"] += 1
                log.warning(
                    "mission download (%s): %d items, but the autopilot's MISSION_CURRENT "
                    "shows %d: not believed (a transfer crossed by another sender, or an "
                    "edit under way); retrying in %g s",
                    reason,
                    len(downloaded.items),
                    self._last_total[0] if self._last_total else -1,
                    SYNC_RETRY_S,
                )
                loop.call_later(SYNC_RETRY_S, self.request_sync, reason)
                return False
            self._expect_new_id, self._id_at_download = True, seen
            rec = reconcile(downloaded, self.saved, g.on_autopilot, self.journal)
            flying = g.avoidance
            if (
                rec.resume is not None
                and flying is not None
                and rec.resume.mission == flying.mission
            ):
                rec = replace(rec, unchanged=True)  # the avoidance already being flown
            if rec.unchanged:
                log.debug("mission downloaded (%s): unchanged", reason)
                self._failed_attempt = None
                return True
            if self._half_written(downloaded):
                self._repair(reason)
                return False
            log.info(
                "mission downloaded (%s): %d items: %s", reason, len(downloaded.items), rec.note
            )
            was_avoiding = g.avoiding
            previous = g.operator
            async with self.lock:
                if rec.resume is not None:
                    g.resume(rec.operator, rec.resume)
                else:
                    g.set_operator_mission(rec.operator)
            self.current_index = None  # wait for a MISSION_CURRENT of this mission
            self._mismatch_since = None
            if rec.resume is not None:
                log.warning(
                    "the autopilot flies an avoidance of ours (%s): carrying on with it "
                    "until the operator's route is clear",
                    rec.resume.heuristic or "?",
                )
                self._alert(mav.MAV_SEVERITY_NOTICE, "DAA: avoidance resumed")
                self.save_state(rec.resume.mission, rec.resume.rejoin_operator_index)
            elif rec.operator.items:
                if was_avoiding and (
                    previous is None or not missions_match(previous, rec.operator)
                ):
                    self._alert(mav.MAV_SEVERITY_WARNING, "DAA: new operator mission adopted")
                self.save_state(None, None)
            return False
        finally:
            self.busy = False
            self.last_sync_s = loop.time()

    def _half_written(self, downloaded: Mission) -> bool:
        """Whether ``downloaded`` is the start of an upload of ours that failed: ArduPilot
        truncates its mission at MISSION_COUNT and writes the items as they come, so a
        transfer cut short leaves the first part of the new mission, not the old one."""
        attempt, self._failed_attempt = self._failed_attempt, None
        if attempt is None or len(downloaded.items) >= len(attempt.items):
            return False
        head = Mission(items=attempt.items[: len(downloaded.items)], home=downloaded.home)
        return missions_match(downloaded, head)

    def _repair(self, reason: str) -> None:
        """Put back what the autopilot held before a transfer that failed half-way."""
        g = self.guardian
        assert g is not None and g.on_autopilot is not None
        log.error(
            "the autopilot holds a half-written mission (%s): putting back the one it had", reason
        )
        self._alert(mav.MAV_SEVERITY_CRITICAL, "DAA: half-written mission, repairing")
        believed = g.on_autopilot
        index = min(self.current_index or 0, len(believed.items) - 1)
        if g.avoidance is not None:
            index = max(index, g.avoidance.first_index)
        action: Action = "restore" if believed == g.operator else "upload"
        self.pending = Decision(
            action=action,
            reason="repair after a failed upload",
            mission=believed,
            current_index=index,
            avoidance=g.avoidance if action == "upload" else None,
        )
        self._wake.set()

    async def upload(self, decision: Decision) -> UploadRecord | None:
        """Carry out an ``upload`` or ``restore`` decision; the outcome to the guardian."""
        loop = asyncio.get_running_loop()
        g, up = self.guardian, self.uploader
        assert g is not None and up is not None and decision.mission is not None
        # without an opaque id to tell an operator's edit, look before putting anything back
        if (
            decision.action == "restore"
            and not self.opaque_ids
            and not await self.sync("before a restore")
        ):
            log.info("restore not uploaded: the autopilot's mission was not the one believed")
            async with self.lock:
                g.confirm(decision, False, loop.time())  # try again after the interval
            return None
        avoidance = decision.avoidance if decision.action == "upload" else None
        if avoidance is not None:
            assert g.operator is not None
            try:
                self.journal.record(g.operator, avoidance)
            except InputError as exc:
                self._storage_failed(f"journal not written: {exc}")
                return None
            if not self.save_state(decision.mission, avoidance.rejoin_operator_index):
                return None
        index = decision.current_index if decision.current_index is not None else 0
        self.busy = True
        t0 = loop.time()
        ok, detail = False, ""
        try:
            try:
                async with asyncio.timeout(self.budget_s()):
                    report = await up.upload(decision.mission, index)
                ok = True
                detail = f"ok ({report.wire_count} wire items, {report.attempts} attempt(s))"
            except asyncio.CancelledError:
                self.upload_interrupted = True  # shutdown decides what to leave
                raise
            except MissionError as exc:
                detail = f"failed: {exc}"
            except TimeoutError:
                detail = f"failed: no result within {self.budget_s():.0f} s"
            async with self.lock:
                g.confirm(decision, ok, loop.time())
        finally:
            self.busy = False
        return self._record(decision, ok, detail, index, loop.time() - t0)

    async def restore_within(self, decision: Decision, deadline_s: float) -> bool:
        """Upload the restore ``decision`` again and again until it is accepted or the loop
        clock reaches ``deadline_s`` (shutdown: inside systemd's stop timeout)."""
        loop = asyncio.get_running_loop()
        while (left := deadline_s - loop.time()) > 0:
            try:
                async with asyncio.timeout(left):
                    record = await self.upload(decision)
            except TimeoutError:
                return False
            if record is not None and record.ok:
                return True
            await asyncio.sleep(min(RETRY_S, max(0.0, deadline_s - loop.time())))
        return False

    def _record(
        self, decision: Decision, ok: bool, detail: str, index: int, elapsed_s: float
    ) -> UploadRecord:
        g = self.guardian
        assert g is not None and decision.mission is not None
        now = asyncio.get_running_loop().time()
        record = UploadRecord(
            time_s=now,
            action=decision.action,
            ok=ok,
            detail=detail,
            items=len(decision.mission.items),
            current_index=index,
            elapsed_s=elapsed_s,
            mission=decision.mission,
        )
        self.uploads.append(record)
        fields = {
            "event": "upload",
            "action": decision.action,
            "result": "ok" if ok else "failed",
            "items": record.items,
            "current_index": index,
            "upload_s": round(elapsed_s, 3),
            "chosen": decision.stats.chosen,
        }
        if not ok:
            self.counters["uploads_failed"] += 1
            fields["error"] = detail
            log.warning(
                "%s refused or failed, the autopilot keeps its previous mission "
                "(retried after the upload interval): %s; %s",
                decision.action,
                detail,
                kv(fields),
                extra={"fields": fields},
            )
            what = "avoidance" if decision.action == "upload" else decision.action
            self._alert(mav.MAV_SEVERITY_WARNING, f"DAA: {what} upload failed")
            if self.flavour == "ardupilot":  # it writes in place: look at what it holds now
                self._failed_attempt = decision.mission
                self.request_sync("after a failed upload")
            if decision.action == "upload":  # the autopilot holds what it held: say so again
                held = g.avoidance
                self.save_state(
                    held.mission if held else None, held.rejoin_operator_index if held else None
                )
            return record
        self.counters["uploads_ok"] += 1
        self.current_index = index
        self._mismatch_since = None
        self._expect_new_id, self._id_at_download = True, None
        log.info(
            "%s: %s; %s", decision.action, decision.reason, kv(fields), extra={"fields": fields}
        )
        if decision.action == "restore":
            self.save_state(None, None)
            self._alert(mav.MAV_SEVERITY_NOTICE, "DAA: clear of traffic, mission restored")
            self._after_restore()
        elif decision.avoidance is not None:
            self.save_state(decision.mission, decision.avoidance.rejoin_operator_index)
            who = ",".join(sorted({t.intruder for t in decision.threats})) or "traffic"
            verb = "best effort vs" if decision.best_effort else "avoiding"
            self._alert(mav.MAV_SEVERITY_WARNING, f"DAA: {verb} {who}")
        return record


def kv(fields: Mapping[str, object]) -> str:
    """``key=value`` pairs for a text log line (the JSON formatter writes the fields)."""
    return " ".join(f"{k}={v}" for k, v in fields.items() if k != "event" and v is not None)


def expected_totals(items: int, flavour: Flavour | None, counts_home: bool | None) -> set[int]:
    """MISSION_CURRENT.total values that mean a mission of ``items`` items is on the
    autopilot.

    The MAVLink definition excludes a home item from ``total`` and ArduPilot does so
    (GCS_Common.cpp ``send_mission_current``), as does PX4 (it has none); a sender that
    counts ArduPilot's home too (older firmware) is accepted as well until
    ``counts_home`` is known: the first MISSION_CURRENT after the first download says
    which convention this autopilot follows, and from then on only that one is accepted.
    """
    if flavour != "ardupilot":
        return {items}
    if counts_home is None:
        return {items, items + 1}
    return {items + 1} if counts_home else {items}
