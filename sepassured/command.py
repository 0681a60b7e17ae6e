"""COMMAND_LONG to the autopilot over the telemetry link, and its COMMAND_ACK.

The MAVSDK mission adapter has no command API the daemon uses, so the few commands it
sends go over the telemetry link with the link's own ids and signing: the fallback (RTL,
or DO_SET_MODE to the autopilot's loiter/hold mode) and DO_CHANGE_SPEED -2 (back to the
autopilot's default speed after a restore). Each is sent, and repeated with the
confirmation field incremented (as the protocol asks), until a COMMAND_ACK for it comes
back or the attempts run out.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.mavlink.codec import MavCodec
from sepassured.model import frozen
from sepassured.model.events import CommandAck

log = logging.getLogger("sepassured.daemon")

ACK_TIMEOUT_S = 3.0
"""Wait for the autopilot's COMMAND_ACK; both autopilots answer within a few 100 ms."""
ATTEMPTS = 3
"""COMMAND_LONG attempts (the confirmation field increments)."""


class CommandLink(Protocol):
    """What the exchange needs of the telemetry link."""

    autopilot_system_id: int | None
    autopilot_component_id: int
    codec: MavCodec

    def send_bytes(self, raw: bytes) -> bool: ...


@frozen
class CommandResult:
    command: int
    ok: bool
    detail: str
    """``accepted``, ``refused (MAV_RESULT n)``, ``no COMMAND_ACK``, ..."""


class CommandExchange:
    """Sends COMMAND_LONGs and matches the COMMAND_ACKs the daemon hands to :meth:`ack`."""

    def __init__(self, link: CommandLink, *, ack_timeout_s: float = ACK_TIMEOUT_S) -> None:
        self.link = link
        self.ack_timeout_s = ack_timeout_s
        self._waiting: dict[int, asyncio.Future[CommandAck]] = {}

    def ack(self, event: CommandAck) -> None:
        """A COMMAND_ACK from the autopilot."""
        fut = self._waiting.get(event.command)
        if fut is not None and not fut.done():
            fut.set_result(event)

    async def send(self, command: int, params: tuple[float, ...] = ()) -> CommandResult:
        """Send ``command`` until the autopilot answers or ``ATTEMPTS`` have gone unanswered."""
        target = self.link.autopilot_system_id
        if target is None:
            return CommandResult(command=command, ok=False, detail="no autopilot on the link")
        loop = asyncio.get_running_loop()
        detail = "no COMMAND_ACK"
        for attempt in range(ATTEMPTS):
            fut: asyncio.Future[CommandAck] = loop.create_future()
            self._waiting[command] = fut
            try:
                raw = self.link.codec.command_long(
                    target,
                    self.link.autopilot_component_id,
                    command,
                    params,
                    confirmation=attempt,
                )
                if not self.link.send_bytes(raw):
                    detail = "the telemetry link cannot send"
                    await asyncio.sleep(self.ack_timeout_s)
                    continue
                try:
                    async with asyncio.timeout(self.ack_timeout_s):
                        answer = await fut
                except TimeoutError:
                    continue
            finally:
                self._waiting.pop(command, None)
            ok = answer.accepted
            return CommandResult(
                command=command,
                ok=ok,
                detail="accepted" if ok else f"refused (MAV_RESULT {answer.result})",
            )
        return CommandResult(command=command, ok=False, detail=detail)


def default_speed_command() -> tuple[int, tuple[float, ...]]:
    """DO_CHANGE_SPEED back to the autopilot's default airspeed (param2 -2, MAVLink)."""
    return mav.MAV_CMD_DO_CHANGE_SPEED, (0.0, -2.0, -1.0)


@dataclass(frozen=True, slots=True, kw_only=True)
class CommandRecord:
    """A COMMAND_LONG the daemon sent (fallback, speed reset) and its answer."""

    time_s: float
    action: str
    result: CommandResult


class CommandQueue:
    """The daemon's commands, one at a time, each logged, recorded and, when it fails,
    alerted (``alert(severity, text)``)."""

    QUEUE_LEN = 8
    """Commands waiting at most (a fallback and a speed reset are one each per encounter)."""

    def __init__(
        self, exchange: CommandExchange, counters: Counter[str], alert: Callable[[int, str], None]
    ) -> None:
        self.exchange = exchange
        self.counters = counters
        self._alert = alert
        self.sent: list[CommandRecord] = []
        self._queue: asyncio.Queue[tuple[str, int, tuple[float, ...]]] = asyncio.Queue(
            self.QUEUE_LEN
        )

    def put(self, action: str, command: int, params: tuple[float, ...] = ()) -> bool:
        try:
            self._queue.put_nowait((action, command, params))
        except asyncio.QueueFull:
            self.counters["command_dropped"] += 1
            return False
        return True

    async def run(self) -> None:
        while True:
            item = await self._queue.get()
            try:
                await self.send(*item)
            finally:
                self._queue.task_done()

    async def drain(self, timeout_s: float) -> None:
        """Wait (at most ``timeout_s``) until every queued command has been sent."""
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(timeout_s):
                await self._queue.join()

    async def send(self, action: str, command: int, params: tuple[float, ...] = ()) -> bool:
        result = await self.exchange.send(command, params)
        now = asyncio.get_running_loop().time()
        self.sent.append(CommandRecord(time_s=now, action=action, result=result))
        fields = {"event": "command", "action": action, "command": command, "result": result.detail}
        self.counters["commands_ok" if result.ok else "commands_failed"] += 1
        log.log(
            logging.WARNING if result.ok else logging.ERROR,
            "%s %s (COMMAND_LONG %d): %s",
            action,
            "commanded" if result.ok else "failed",
            command,
            result.detail,
            extra={"fields": fields},
        )
        if not result.ok:
            self._alert(mav.MAV_SEVERITY_CRITICAL, f"DAA: {action} command failed")
        return result.ok
