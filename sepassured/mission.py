"""Mission adapter: download and upload missions through MAVSDK's MissionRaw (v4 native).

With :mod:`sepassured.mavsdkcalls` (its calls, retries and parameter reads), the only
module of the daemon that imports ``mavsdk`` (the simulated autopilot in
:mod:`sepassured.sim.autopilot` is the other). Everything it hands out is a
:mod:`sepassured.model` value in the *neutral* view (``Mission``: ArduPilot's home
item split off, index 0 the first real item), so callers never deal with flavour
differences or the wire's degE7 integers.

Upload, as each autopilot wants it
----------------------------------
* MISSION_ITEM_INT items in the global frames as given (the guardian's are
  MAV_FRAME_GLOBAL_INT, AMSL altitudes, DO_CHANGE_SPEED before a leg whose speed
  changes), exactly one flagged ``current``.
* **ArduPilot**: its home at seq 0 (the one downloaded last; ArduPilot ignores what is
  uploaded there and keeps its live home), then, after the MISSION_ACK,
  MISSION_SET_CURRENT to the wanted item: ArduPilot keeps its old index across an
  upload and ignores the ``current`` flag.
* **PX4**: the wanted item flagged ``current``; PX4 makes it current on the ACK.
* Verified: MAVSDK returns only after MISSION_ACK (MAV_MISSION_ACCEPTED); then the
  adapter waits until MISSION_CURRENT reports the wanted seq (PX4: if it does not, it
  sends MISSION_SET_CURRENT once too).

MAVSDK is used through its callback API (``*_async`` with the callback bridged into an
asyncio future, :mod:`sepassured.mavsdkcalls`), so no thread blocks while the autopilot
answers. Every call runs under
``asyncio.timeout`` (a timed-out transfer is cancelled in MAVSDK); timeouts and
transient MAVSDK results (TIMEOUT, BUSY, PROTOCOL_ERROR, ...) are retried ``retries``
times with a backoff; a refusal (DENIED, TOO_MANY_MISSION_ITEMS, unsupported, invalid)
is not retried. Every failure is a :class:`sepassured.errors.MissionError` saying what
was tried, what the autopilot answered and, for a failed transfer, that its previous
mission stays in place (the mission protocol replaces a mission only on an accepted,
complete transfer, and the adapter never clears one first).

MISSION_SET_CURRENT goes out through MAVSDK's MavlinkDirect plugin: MissionRaw's
``set_current_mission_item`` waits for MISSION_CURRENT to show exactly the requested
seq, and for a DO_ item (a DO_CHANGE_SPEED before the first avoidance leg) the autopilot
runs it and reports the next NAV item instead, so MAVSDK's call never returns (seen
live with mavsdk 4.1.0). The adapter then accepts either seq in MISSION_CURRENT.

API
---
``MissionUploader`` (a Protocol): ``MavsdkMissionAdapter`` for real autopilots,
``sepassured.testing.FakeMissionUploader`` for pure daemon tests. Downloads and uploads
missions, sets the current item, reads parameters.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from collections.abc import Callable, Sequence
from typing import Annotated, Any, Protocol

from sepassured.errors import MissionError
from sepassured.mavlink.items import int_coordinates, item_from_fields
from sepassured.mavlink.modes import FLAVOUR_OF_AUTOPILOT
from sepassured.mavlink.url import parse_url
from sepassured.mavsdkcalls import (
    Start,
    read_parameters,
    resolve,
    route_mavsdk_logs,
    with_retries,
)
from sepassured.model import frozen
from sepassured.model.missions import (
    FLAVOURS,
    Flavour,
    Mission,
    MissionItem,
    neutral_index,
    wire_seq,
)
from sepassured.schema import Meta, check

log = logging.getLogger("sepassured.mission")


AUTOPILOT_COMPONENT_ID = 1
"""MAV_COMP_ID_AUTOPILOT1: where MISSION_SET_CURRENT goes."""


@frozen
class MissionAdapterSettings:
    """Timeouts and retries of the MAVSDK adapter. Every default has its reason."""

    connect_timeout_s: Annotated[float, Meta(gt=0, le=600)] = 10.0
    """Wait for the autopilot's first HEARTBEAT (MAVSDK discovers it within ~1 s)."""
    call_timeout_s: Annotated[float, Meta(gt=0, le=600)] = 15.0
    """One MAVSDK call: a 200-item upload over UDP takes well under a second, and
    MAVSDK's own per-message timeouts and retries finish within this."""
    verify_timeout_s: Annotated[float, Meta(gt=0, le=600)] = 3.0
    """Wait for MISSION_CURRENT to show the new current item: both autopilots stream it
    at 1 Hz or more and send it at once on a change."""
    retries: Annotated[int, Meta(ge=0, le=20)] = 2
    """Further attempts after a timeout or a transient MAVSDK result."""
    retry_backoff_s: Annotated[float, Meta(ge=0, le=60)] = 0.5
    """Pause before the first retry, doubled for each further one."""
    system_id: Annotated[int, Meta(ge=1, le=255)] | None = None
    """MAVSDK's own system id; None: MAVSDK's default for a companion computer."""
    component_id: Annotated[int, Meta(ge=1, le=255)] | None = None
    """MAVSDK's own component id; None: MAVSDK's default (195, MAV_COMP_ID_PATHPLANNER)."""

    def __post_init__(self) -> None:
        check(self, "mavsdk")


@frozen
class UploadReport:
    """An accepted, verified upload."""

    wire_count: int
    """Items sent (ArduPilot: its home included)."""
    current_index: int
    """Neutral index made current."""
    current_seq: int
    """The same as a wire seq (what MISSION_CURRENT shows)."""
    attempts: int
    elapsed_s: float
    verified: bool
    """MISSION_CURRENT showed ``current_seq`` (always True: otherwise upload raises)."""


class MissionUploader(Protocol):
    """What the daemon needs from a mission adapter (real or fake)."""

    @property
    def flavour(self) -> Flavour: ...

    async def connect(self) -> None: ...

    async def download(self) -> Mission: ...

    async def upload(self, mission: Mission, current_index: int = 0) -> UploadReport: ...

    async def set_current(self, index: int) -> None: ...

    async def current_index(self) -> int | None: ...

    async def read_parameters(
        self, wanted: Sequence[Sequence[str]], timeout_s: float
    ) -> dict[str, float]: ...

    async def close(self) -> None: ...


# ------------------------------------------------------------------ item conversions


def to_mavsdk_item(item: MissionItem) -> Any:
    """A model item as MAVSDK's ``MissionItem`` (degE7 integers)."""
    from mavsdk.plugins.mission_raw import MissionItem as RawItem

    x, y = int_coordinates(item)
    return RawItem(
        seq=item.seq,
        frame=int(item.frame),
        command=int(item.command),
        current=1 if item.current else 0,
        autocontinue=1 if item.autocontinue else 0,
        param1=item.param1,
        param2=item.param2,
        param3=item.param3,
        param4=item.param4,
        x=x,
        y=y,
        z=item.alt_m,
        mission_type=item.mission_type,
    )


def from_mavsdk_item(raw: Any, *, source: str = "autopilot mission") -> MissionItem:
    """MAVSDK's ``MissionItem`` as a model item; MissionError if it is not a valid one."""
    try:
        return item_from_fields(raw)
    except (ValueError, TypeError, AttributeError) as exc:
        raise MissionError(f"{source}: item {getattr(raw, 'seq', '?')}: {exc}") from exc


# --------------------------------------------------------------------------- adapter


class MavsdkMissionAdapter:
    """The MAVSDK MissionRaw adapter for one autopilot at ``url`` (any form of
    :mod:`sepassured.mavlink.url`, e.g. ``udpin://127.0.0.1:14552`` or
    ``udpout://127.0.0.1:14600``; handed to MAVSDK as :meth:`Endpoint.mavsdk_url`).

    ``flavour`` None detects it from the autopilot's HEARTBEAT (MAV_AUTOPILOT).

    It uses MAVSDK's callback API (``*_async`` with a callback bridged into an asyncio
    future), so no thread is blocked while the autopilot answers and a timed-out call
    leaves nothing behind. MISSION_SET_CURRENT is sent through MAVSDK's MavlinkDirect
    plugin, because MissionRaw's ``set_current_mission_item`` waits for MISSION_CURRENT
    to show exactly the requested seq, which never happens for a DO_ item (both
    autopilots run it and report the next NAV item), and then never returns.
    """

    def __init__(
        self,
        url: str,
        *,
        flavour: Flavour | None = None,
        settings: MissionAdapterSettings | None = None,
    ) -> None:
        if flavour is not None and flavour not in FLAVOURS:
            raise ValueError(f"mission: flavour: expected one of {FLAVOURS}, got {flavour!r}")
        self.url = url
        self.settings = settings or MissionAdapterSettings()
        self._wanted_flavour = flavour
        self._flavour: Flavour | None = flavour
        self._sdk: Any = None
        self._system: Any = None
        self._param: Any = None
        self._raw: Any = None
        self._direct: Any = None
        self._target: tuple[int, int] = (1, 1)
        self._progress: tuple[int, int] = (-1, 0)
        self._progress_changed = asyncio.Event()
        self._progress_handle: Any = None
        self._mission: Mission | None = None
        self._home: MissionItem | None = None
        self._lock = asyncio.Lock()
        self._loop: asyncio.AbstractEventLoop | None = None

    @property
    def flavour(self) -> Flavour:
        if self._flavour is None:
            raise MissionError("mission adapter: not connected yet (flavour unknown)")
        return self._flavour

    @property
    def connected(self) -> bool:
        return self._raw is not None

    async def __aenter__(self) -> MavsdkMissionAdapter:
        await self.connect()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    # ------------------------------------------------------------------ connection

    async def connect(self) -> None:
        """Open the MAVSDK connection and wait for the autopilot. Idempotent."""
        if self._raw is not None:
            return
        from mavsdk import Autopilot, ComponentType, Configuration, Mavsdk
        from mavsdk.plugins.mavlink_direct import MavlinkDirect
        from mavsdk.plugins.mission_raw import MissionRaw

        route_mavsdk_logs()
        self._loop = loop = asyncio.get_running_loop()
        s = self.settings
        cfg = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
        if s.system_id is not None:
            cfg.system_id = s.system_id
        if s.component_id is not None:
            cfg.component_id = s.component_id
        try:
            url = parse_url(self.url).mavsdk_url()
        except ValueError as exc:
            raise MissionError(f"mission adapter: {exc}") from exc
        sdk = Mavsdk(cfg)
        try:
            async with asyncio.timeout(s.call_timeout_s):
                await loop.run_in_executor(None, sdk.add_any_connection_with_handle, url)
            found: asyncio.Future[Any] = loop.create_future()

            def on_autopilot(system: Any) -> None:
                with contextlib.suppress(RuntimeError):
                    loop.call_soon_threadsafe(resolve, found, system)

            handle = sdk.first_autopilot_async(s.connect_timeout_s, on_autopilot)
            try:
                async with asyncio.timeout(s.connect_timeout_s + 1.0):
                    system = await found
            finally:
                sdk.cancel_first_autopilot(handle)
            if system is None:
                raise MissionError(
                    f"mission adapter: no autopilot heard on {self.url} within "
                    f"{s.connect_timeout_s:g} s"
                )
            kind = system.autopilot_type()
            detected: Flavour | None = (
                "ardupilot"
                if kind == Autopilot.ARDUPILOT
                else "px4"
                if kind == Autopilot.PX4
                else None
            )
            self._target = (system.get_system_id(), AUTOPILOT_COMPONENT_ID)
            self._system = system
            raw = MissionRaw(system)
            self._direct = MavlinkDirect(system)
            if self._wanted_flavour is None and detected is None:
                # MAVSDK says GENERIC when it heard another component of the autopilot's
                # system first (the daemon's own telemetry link, forwarded by the
                # autopilot or mavlink-router): ask the autopilot component's HEARTBEAT.
                detected = await self._flavour_from_heartbeat(s.connect_timeout_s)
                log.info(
                    "mission adapter: MAVSDK says autopilot type %s; the HEARTBEAT says %s",
                    getattr(kind, "name", kind),
                    detected,
                )
            if self._wanted_flavour is None and detected is None:
                raise MissionError(
                    f"mission adapter: the autopilot on {self.url} reports autopilot type "
                    f"{getattr(kind, 'name', kind)}; set the flavour (ardupilot or px4)"
                )
            if self._wanted_flavour is not None and detected not in (None, self._wanted_flavour):
                log.warning(
                    "mission adapter: configured flavour %s, but the autopilot says %s; using %s",
                    self._wanted_flavour,
                    detected,
                    self._wanted_flavour,
                )
            self._flavour = self._wanted_flavour or detected

            def on_progress(progress: Any, _ud: Any) -> None:
                with contextlib.suppress(RuntimeError):
                    loop.call_soon_threadsafe(
                        self._on_progress, int(progress.current), int(progress.total)
                    )

            self._progress_handle = raw.subscribe_mission_progress(on_progress)
            self._raw = raw
            self._sdk = sdk
        except MissionError:
            self._release(sdk)
            raise
        except TimeoutError as exc:
            self._release(sdk)
            raise MissionError(f"mission adapter: connecting to {self.url} timed out") from exc
        except Exception as exc:  # MAVSDK's connection errors, bad URLs
            self._release(sdk)
            raise MissionError(f"mission adapter: cannot connect to {self.url}: {exc}") from exc
        log.info("mission adapter: connected to %s autopilot on %s", self._flavour, self.url)

    async def _flavour_from_heartbeat(self, timeout_s: float) -> Flavour | None:
        """The flavour in the HEARTBEAT of the autopilot component (MAV_AUTOPILOT)."""
        loop = self._loop
        assert loop is not None and self._direct is not None
        found: asyncio.Future[Flavour] = loop.create_future()
        sysid, compid = self._target

        def on_heartbeat(msg: Any, _ud: Any) -> None:
            if msg.system_id != sysid or msg.component_id != compid:
                return
            try:
                autopilot = json.loads(msg.fields_json).get("autopilot")
            except (ValueError, AttributeError):
                return
            flavour = FLAVOUR_OF_AUTOPILOT.get(autopilot)
            if flavour is not None:
                with contextlib.suppress(RuntimeError):
                    loop.call_soon_threadsafe(resolve, found, flavour)

        handle = self._direct.subscribe_message("HEARTBEAT", on_heartbeat)
        try:
            async with asyncio.timeout(timeout_s):
                return await found
        except TimeoutError:
            return None
        finally:
            self._direct.unsubscribe_message(handle)

    def _release(self, sdk: Any) -> None:
        for plugin in (self._direct, self._raw, self._param):
            if plugin is not None:
                plugin.destroy()
        self._direct = self._raw = self._param = None
        self._progress_handle = None
        sdk.destroy()

    async def close(self) -> None:
        """Release MAVSDK. Idempotent."""
        sdk, self._sdk = self._sdk, None
        if sdk is not None:
            self._release(sdk)

    def _on_progress(self, current: int, total: int) -> None:
        self._progress = (current, total)
        self._progress_changed.set()

    # ------------------------------------------------------------------ calls

    def _require(self) -> Any:
        if self._raw is None:
            raise MissionError("mission adapter: not connected")
        return self._raw

    async def _with_retries(
        self,
        what: str,
        start: Start,
        cancel: Callable[[], object] | None = None,
        *,
        accept: frozenset[str] = frozenset(),
    ) -> tuple[tuple[Any, ...], int]:
        """One MAVSDK call under this adapter's timeout, retries and backoff."""
        assert self._loop is not None
        s = self.settings
        return await with_retries(
            self._loop,
            what,
            start,
            cancel,
            timeout_s=s.call_timeout_s,
            retries=s.retries,
            backoff_s=s.retry_backoff_s,
            accept=accept,
        )

    # ------------------------------------------------------------------ operations

    async def read_parameters(
        self, wanted: Sequence[Sequence[str]], timeout_s: float
    ) -> dict[str, float]:
        """Read autopilot parameters through MAVSDK's Param plugin: for each group of
        ``wanted`` names the first the autopilot has (older firmware has older names).
        Parameters it lacks, refuses or does not answer within the time left of
        ``timeout_s`` are simply not in the result."""
        self._require()
        from mavsdk.plugins.param import Param

        if self._param is None:
            self._param = Param(self._system)
        assert self._loop is not None
        out = await read_parameters(self._param, self._loop, wanted, timeout_s)
        log.info("mission adapter: parameters %s", out)
        return out

    async def download(self) -> Mission:
        """The autopilot's mission (neutral view; ArduPilot's home in ``Mission.home``)."""
        raw = self._require()
        async with self._lock:
            data, _ = await self._with_retries(
                "mission download",
                raw.download_mission_async,
                raw.cancel_mission_download,
                accept=frozenset({"NO_MISSION_AVAILABLE"}),
            )
        items = list(data[0]) if data else []
        wire = [from_mavsdk_item(it) for it in items if int(it.mission_type) == 0]
        try:
            mission = Mission.from_wire(wire, self.flavour)
        except ValueError as exc:
            raise MissionError(f"mission download: {exc}") from exc
        if mission.home is not None:
            self._home = mission.home
        self._mission = mission
        log.info("mission adapter: downloaded %d items", len(mission.items))
        return mission

    async def upload(self, mission: Mission, current_index: int = 0) -> UploadReport:
        """Replace the autopilot's mission and make ``mission.items[current_index]`` current.

        ``current_index`` may be a DO_ item (a DO_CHANGE_SPEED before the first leg):
        the autopilot runs it and flies on to the next positional item, which is what
        MISSION_CURRENT then shows. Raises MissionError if the autopilot refuses, the
        transfer fails after the retries, or MISSION_CURRENT never shows the new item
        (the message says which: after a failed transfer the autopilot keeps the
        mission it had).
        """
        raw = self._require()
        flavour = self.flavour
        if not mission.items:
            raise MissionError("mission upload: refusing to upload an empty mission")
        if not 0 <= current_index < len(mission.items):
            raise MissionError(
                f"mission upload: current index {current_index} outside 0..{len(mission.items) - 1}"
            )
        if flavour == "ardupilot" and mission.home is None and self._home is not None:
            mission = Mission(items=mission.items, home=self._home)
        wire = mission.to_wire(flavour, current_index)
        target = wire_seq(current_index, flavour)
        accept = _accepted_current(mission, current_index, flavour)
        sdk_items = [to_mavsdk_item(it) for it in wire]
        t0 = time.monotonic()
        async with self._lock:
            try:
                _, attempts = await self._with_retries(
                    f"mission upload ({len(wire)} items)",
                    lambda cb: raw.upload_mission_async(sdk_items, cb),
                    raw.cancel_mission_upload,
                )
            except MissionError as exc:
                raise MissionError(f"{exc}; the autopilot keeps its previous mission") from None
            self._mission = mission
            verified = await self._make_current(target, accept, send_first=flavour == "ardupilot")
        if not verified:
            raise MissionError(
                f"mission upload: {len(wire)} items accepted, but MISSION_CURRENT did not show "
                f"seq {target} within {self.settings.verify_timeout_s:g} s (it shows "
                f"{self._progress[0]})"
            )
        elapsed = time.monotonic() - t0
        log.info(
            "mission adapter: uploaded %d items, current seq %d, %.3f s, %d attempt(s)",
            len(wire),
            target,
            elapsed,
            attempts,
        )
        return UploadReport(
            wire_count=len(wire),
            current_index=current_index,
            current_seq=target,
            attempts=attempts,
            elapsed_s=elapsed,
            verified=True,
        )

    async def set_current(self, index: int) -> None:
        """Make neutral item ``index`` current (MISSION_SET_CURRENT) and verify it.

        Downloads the mission first if this adapter has not transferred one yet (it
        checks ``index`` against it).
        """
        self._require()
        if self._mission is None:
            await self.download()
        mission = self._mission
        assert mission is not None
        if not 0 <= index < len(mission.items):
            raise MissionError(
                f"mission set-current: index {index} outside 0..{len(mission.items) - 1}"
            )
        target = wire_seq(index, self.flavour)
        async with self._lock:
            ok = await self._make_current(
                target, _accepted_current(mission, index, self.flavour), send_first=True
            )
        if not ok:
            raise MissionError(
                f"mission set-current: MISSION_CURRENT did not show seq {target} "
                f"(it shows {self._progress[0]})"
            )

    async def current_index(self) -> int | None:
        """The neutral index MISSION_CURRENT last showed (None: unknown or home)."""
        self._require()
        seq = self._progress[0]
        if seq < 0:
            return None
        return neutral_index(seq, self.flavour)

    async def _make_current(self, target: int, accept: frozenset[int], *, send_first: bool) -> bool:
        """Send MISSION_SET_CURRENT (if ``send_first``, and again on each retry) until
        MISSION_CURRENT shows a seq in ``accept``."""
        s = self.settings
        for attempt in range(s.retries + 1):
            if send_first or attempt > 0:
                self._send_set_current(target)
            if await self._wait_current(accept, s.verify_timeout_s / (s.retries + 1)):
                return True
        return False

    def _send_set_current(self, seq: int) -> None:
        from mavsdk.plugins.mavlink_direct import MavlinkMessage

        sysid, compid = self._target
        fields = json.dumps({"target_system": sysid, "target_component": compid, "seq": seq})
        message = MavlinkMessage(
            message_name="MISSION_SET_CURRENT",
            target_system_id=sysid,
            target_component_id=compid,
            fields_json=fields,
        )
        try:
            self._direct.send_message(message)
        except Exception as exc:
            raise MissionError(f"mission set-current (seq {seq}): cannot send: {exc}") from exc

    async def _wait_current(self, accept: frozenset[int], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while self._progress[0] not in accept:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self._progress_changed.clear()
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(remaining):
                    await self._progress_changed.wait()
        return True


def _accepted_current(mission: Mission, index: int, flavour: Flavour) -> frozenset[int]:
    """Wire seqs MISSION_CURRENT may show once neutral item ``index`` is current: the item
    itself, or, for a DO_ item, the positional item the autopilot runs on to."""
    seqs = {wire_seq(index, flavour)}
    for item in mission.items[index:]:
        if item.has_position:
            seqs.add(wire_seq(item.seq, flavour))
            break
    return frozenset(seqs)
