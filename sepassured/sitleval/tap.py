"""A MAVLink tap: a UDP relay between the autopilot and one of the daemon's links that
records what the daemon asks of the autopilot and what it answers.

The autopilot sends its link to the tap's port (ArduPlane ``udpclient``, PX4 ``mavlink
start -o``); the tap forwards every datagram unchanged to the daemon's port and every
reply back to the autopilot, so the daemon works as if it were wired directly (one
loopback hop more). On the way it reads both directions and keeps, with their times:

* every mission upload: the items as the daemon sent them (MISSION_COUNT, then
  MISSION_ITEM_INT per seq, resends replaced), ended by the autopilot's accepting
  MISSION_ACK and its ``opaque_id`` (the mission's identity on current PX4), or by the
  daemon giving up on it (its next MISSION_COUNT, or the end of the run) with the
  autopilot's refusals on the way;
* every MISSION_SET_CURRENT and every COMMAND_LONG / COMMAND_INT with its COMMAND_ACK
  (a DO_CHANGE_SPEED sent as a command, MAV_CMD_DO_SET_MISSION_CURRENT, a fallback);
* the mission downloads the daemon starts, the parameters the autopilot told it, and
  the changes of MISSION_CURRENT (seq and ``mission_id``) the daemon heard.

``Tap(name, listen_port, forward_port, *, flavour, clock=None)``: ``await open()``,
``close()``, ``record`` (:class:`TapRecord`).
"""

from __future__ import annotations

import asyncio
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.errors import SitlError
from sepassured.mavlink.codec import MavCodec
from sepassured.model import frozen
from sepassured.model.events import MissionCurrent
from sepassured.model.missions import Flavour, MissionItem
from sepassured.sitleval import wire

TAP_SYSTEM_ID = 254
"""Only used for pymavlink's parser objects: the tap never sends a message of its own."""
WATCHED = frozenset(
    {
        mav.MAVLINK_MSG_ID_MISSION_COUNT,
        mav.MAVLINK_MSG_ID_MISSION_ITEM_INT,
        mav.MAVLINK_MSG_ID_MISSION_ACK,
        mav.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
        mav.MAVLINK_MSG_ID_MISSION_SET_CURRENT,
        mav.MAVLINK_MSG_ID_MISSION_CURRENT,
        mav.MAVLINK_MSG_ID_COMMAND_LONG,
        mav.MAVLINK_MSG_ID_COMMAND_INT,
        mav.MAVLINK_MSG_ID_COMMAND_ACK,
        mav.MAVLINK_MSG_ID_PARAM_VALUE,
    }
)
"""The messages the tap reads; everything else is relayed unread (cheap: the daemon's
telemetry runs at 50 Hz on PX4)."""


@frozen
class TapUpload:
    """One mission transfer from the daemon to the autopilot."""

    link: str
    started_s: float
    """When the daemon's MISSION_COUNT passed."""
    t_s: float
    """When the autopilot's MISSION_ACK passed: the mission is in force from here."""
    items: tuple[MissionItem, ...]
    """Wire items by seq, as the daemon last sent each."""
    count: int
    result: int
    """MAV_MISSION_RESULT of the ACK that ended it (0: accepted), or of the last refusal
    when the daemon gave up on it (started another, or stopped)."""
    opaque_id: int | None = None
    refusals: tuple[int, ...] = ()
    """Every non-zero MISSION_ACK during the transfer (ArduPilot answers an item it did not
    ask for with MAV_MISSION_INVALID_SEQUENCE (13) and goes on waiting for the right one)."""


@frozen
class TapCommand:
    """A COMMAND_LONG / COMMAND_INT from the daemon and the autopilot's COMMAND_ACK."""

    link: str
    t_s: float
    command: int
    params: tuple[float, ...]
    via: str
    result: int | None = None


@frozen
class TapSetCurrent:
    """A MISSION_SET_CURRENT from the daemon."""

    link: str
    t_s: float
    seq: int


@dataclass(slots=True)
class TapRecord:
    uploads: list[TapUpload] = field(default_factory=list)
    commands: list[TapCommand] = field(default_factory=list)
    set_current: list[TapSetCurrent] = field(default_factory=list)
    downloads: list[float] = field(default_factory=list)
    """Times of the daemon's MISSION_REQUEST_LIST."""
    mission_current: list[tuple[float, MissionCurrent]] = field(default_factory=list)
    params: dict[str, float] = field(default_factory=dict)
    """PARAM_VALUE the autopilot sent the daemon, last value by name."""
    frames: Counter[str] = field(default_factory=Counter)
    """Datagrams relayed holding each message id, by ``up:ID`` (autopilot to daemon)
    and ``down:ID``."""


@dataclass(slots=True)
class _Pending:
    started_s: float
    count: int
    items: dict[int, MissionItem] = field(default_factory=dict)
    refusals: list[tuple[float, int]] = field(default_factory=list)


class _Side(asyncio.DatagramProtocol):
    def __init__(self, on_datagram: Callable[[bytes, tuple[str, int]], None]) -> None:
        self.on_datagram = on_datagram

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:
        """The daemon not listening yet (ICMP port unreachable): the datagram is lost,
        as it would be without the tap."""


class Tap:
    """See the module docstring."""

    def __init__(
        self,
        name: str,
        listen_port: int,
        forward_port: int,
        *,
        flavour: Flavour,
        host: str = "127.0.0.1",
        clock: Callable[[], float] | None = None,
    ) -> None:
        self.name = name
        self.listen_port = listen_port
        self.forward_port = forward_port
        self.flavour: Flavour = flavour
        self.host = host
        self.clock = clock or time.monotonic
        self.record = TapRecord()
        self._outer: asyncio.DatagramTransport | None = None
        self._inner: asyncio.DatagramTransport | None = None
        self._autopilot: tuple[str, int] | None = None
        self._up = wire.parser(TAP_SYSTEM_ID, 0)
        self._down = wire.parser(TAP_SYSTEM_ID, 0)
        self._codec = MavCodec(system_id=TAP_SYSTEM_ID, component_id=0)
        self._pending: _Pending | None = None
        self._last_current: MissionCurrent | None = None

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        try:
            self._outer, _ = await loop.create_datagram_endpoint(
                lambda: _Side(self._from_autopilot), local_addr=(self.host, self.listen_port)
            )
            self._inner, _ = await loop.create_datagram_endpoint(
                lambda: _Side(self._from_daemon), local_addr=(self.host, 0)
            )
        except OSError as exc:
            self.close()
            raise SitlError(
                f"tap {self.name}: cannot listen on UDP {self.listen_port}: {exc}"
            ) from exc

    def close(self) -> None:
        self.finish()
        for transport in (self._outer, self._inner):
            if transport is not None:
                transport.close()

    # ----------------------------------------------------------------------- relay

    def _from_autopilot(self, data: bytes, addr: tuple[str, int]) -> None:
        self._autopilot = addr
        if self._inner is not None:
            self._inner.sendto(data, (self.host, self.forward_port))
        ids = wire.message_ids(data)
        for i in ids:
            self.record.frames[f"up:{i}"] += 1
        if not ids & WATCHED:
            return  # telemetry streams: relayed, not read
        t = self.clock()
        for msg in wire.parse(self._up, data):
            self._upward(t, msg)
        for event in self._codec.feed(data, datagram=True):
            if isinstance(event, MissionCurrent) and event != self._last_current:
                self.record.mission_current.append((t, event))
                self._last_current = event

    def _from_daemon(self, data: bytes, addr: tuple[str, int]) -> None:
        if addr[1] != self.forward_port:
            return
        if self._outer is not None and self._autopilot is not None:
            self._outer.sendto(data, self._autopilot)
        ids = wire.message_ids(data)
        for i in ids:
            self.record.frames[f"down:{i}"] += 1
        if not ids & WATCHED:
            return
        t = self.clock()
        for msg in wire.parse(self._down, data):
            self._downward(t, msg)

    # ----------------------------------------------------------------------- reading

    def finish(self) -> None:
        """Record a transfer the daemon gave up on (refused, or abandoned unanswered)."""
        p = self._pending
        if p is not None:
            t, result = p.refusals[-1] if p.refusals else (p.started_s, -1)
            self._finish(t, result, None)

    def _finish(self, t: float, result: int, opaque_id: int | None) -> None:
        p = self._pending
        assert p is not None
        self._pending = None
        self.record.uploads.append(
            TapUpload(
                link=self.name,
                started_s=p.started_s,
                t_s=t,
                items=tuple(p.items[s] for s in sorted(p.items)),
                count=p.count,
                result=result,
                opaque_id=opaque_id,
                refusals=tuple(r for _, r in p.refusals),
            )
        )

    def _upward(self, t: float, msg: Any) -> None:
        kind = msg.get_type()
        r = self.record
        if kind == "MISSION_ACK" and self._pending is not None:
            if int(msg.type) == 0:
                self._finish(t, 0, wire.opaque_id(msg))
            else:
                self._pending.refusals.append((t, int(msg.type)))
        elif kind == "COMMAND_ACK":
            for i in range(len(r.commands) - 1, -1, -1):
                c = r.commands[i]
                if c.command == int(msg.command) and c.result is None:
                    r.commands[i] = replace(c, result=int(msg.result))
                    break
        elif kind == "PARAM_VALUE":
            r.params[wire.param_name(msg)] = wire.param_value(msg, self.flavour)

    def _downward(self, t: float, msg: Any) -> None:
        kind = msg.get_type()
        r = self.record
        mission = int(getattr(msg, "mission_type", 0) or 0) == 0
        if kind == "MISSION_COUNT" and mission:
            self.finish()
            self._pending = _Pending(started_s=t, count=int(msg.count))
        elif kind == "MISSION_ITEM_INT" and mission and self._pending is not None:
            self._pending.items[int(msg.seq)] = wire.item_from_msg(msg)
        elif kind == "MISSION_REQUEST_LIST" and mission:
            r.downloads.append(t)
        elif kind == "MISSION_SET_CURRENT":
            r.set_current.append(TapSetCurrent(link=self.name, t_s=t, seq=int(msg.seq)))
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            r.commands.append(
                TapCommand(
                    link=self.name,
                    t_s=t,
                    command=int(msg.command),
                    params=wire.command_params(msg),
                    via=kind,
                )
            )
