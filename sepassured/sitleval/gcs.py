"""The SITL evaluation's ground station: pymavlink over asyncio UDP, no person needed.

It listens where the autopilot sends its ground-station link (ArduPlane ``SERIAL0``
``udpclient``, PX4's normal-mode link to 14550), answers the sender, sends a GCS
HEARTBEAT every second, and does what an operator does at a ground station: sets the
message rates it wants, reads parameters, uploads and downloads the mission, arms, and
starts the mission. Meanwhile it records, each with its arrival time on ``clock``
(default: the event loop's monotonic clock), what a ground station shows: positions,
VFR_HUD, the wind estimate, MISSION_CURRENT, HEARTBEAT mode changes, HOME_POSITION,
STATUSTEXT, COLLISION, and which senders' ADSB_VEHICLE reports it received.

``GroundStation(port, *, target_system=1, clock=None)``: ``await open()``, ``close()``,
``record`` (a :class:`GcsRecord`), ``await wait_heartbeat(timeout_s)``,
``await command(cmd, params)``, ``await set_message_interval(msg_id, hz)``,
``await read_params(names, flavour)``, ``await upload_mission(items)``,
``await download_mission()``, ``set_current(seq)``, ``await arm(timeout_s)``,
``await set_mode(flavour, mode)``, ``await autopilot_version()``.
Every wait has a timeout and fails with :class:`~sepassured.errors.SitlError`.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.errors import SitlError
from sepassured.mavlink.codec import MavCodec
from sepassured.mavlink.modes import FlightMode, custom_mode
from sepassured.model.events import (
    Collision,
    GlobalPosition,
    Heartbeat,
    HomePosition,
    MavEvent,
    MissionCurrent,
    StatusText,
    TrafficReport,
    VfrHud,
    WindEstimate,
)
from sepassured.model.missions import Flavour, MissionItem
from sepassured.sitleval import wire

GCS_SYSTEM_ID = 255
"""Ground stations use system 255 by convention."""
GCS_COMPONENT_ID = mav.MAV_COMP_ID_MISSIONPLANNER
"""190; apart from the daemon's MAVSDK (195) and the injector (156)."""
HEARTBEAT_PERIOD_S = 1.0
"""A ground station's HEARTBEAT rate (autopilots time their GCS failsafes on it)."""
REPLY_TIMEOUT_S = 1.5
"""How long to wait for one reply (a command ack, a mission item) before asking again."""
TRIES = 4
"""Asks per request before giving up: loopback UDP loses nothing, so this only covers
an autopilot busy at boot."""
MISSION_TYPE = mav.MAV_MISSION_TYPE_MISSION
RECORDED = frozenset(
    {
        mav.MAVLINK_MSG_ID_HEARTBEAT,
        mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        mav.MAVLINK_MSG_ID_VFR_HUD,
        mav.MAVLINK_MSG_ID_WIND,
        mav.MAVLINK_MSG_ID_WIND_COV,
        mav.MAVLINK_MSG_ID_MISSION_CURRENT,
        mav.MAVLINK_MSG_ID_HOME_POSITION,
        mav.MAVLINK_MSG_ID_STATUSTEXT,
        mav.MAVLINK_MSG_ID_COLLISION,
        mav.MAVLINK_MSG_ID_ADSB_VEHICLE,
    }
)
"""What the ground station records (every other stream is skipped unparsed: on a busy
machine PX4's 50 Hz attitude and servo streams would cost the harness its timing)."""
ANSWERS = frozenset(
    {
        mav.MAVLINK_MSG_ID_COMMAND_ACK,
        mav.MAVLINK_MSG_ID_PARAM_VALUE,
        mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
        mav.MAVLINK_MSG_ID_MISSION_COUNT,
        mav.MAVLINK_MSG_ID_MISSION_ITEM_INT,
        mav.MAVLINK_MSG_ID_MISSION_REQUEST,
        mav.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
        mav.MAVLINK_MSG_ID_MISSION_ACK,
    }
)
"""Replies to the ground station's own requests."""


@dataclass(slots=True)
class GcsRecord:
    """What the ground station saw, each entry ``(time_s, event)`` on its clock."""

    positions: list[tuple[float, GlobalPosition]] = field(default_factory=list)
    vfr_hud: list[tuple[float, VfrHud]] = field(default_factory=list)
    wind: list[tuple[float, WindEstimate]] = field(default_factory=list)
    mission_current: list[tuple[float, MissionCurrent]] = field(default_factory=list)
    """Only the changes (seq, total, state or mission_id)."""
    modes: list[tuple[float, Heartbeat]] = field(default_factory=list)
    """The autopilot's HEARTBEATs where its mode or armed state changed."""
    statustext: list[tuple[float, StatusText]] = field(default_factory=list)
    collisions: list[tuple[float, Collision]] = field(default_factory=list)
    home: list[tuple[float, HomePosition]] = field(default_factory=list)
    """Only the changes."""
    adsb_senders: Counter[str] = field(default_factory=Counter)
    """ADSB_VEHICLE reports received, by ``system/component``."""
    adsb_icao: Counter[str] = field(default_factory=Counter)
    """ADSB_VEHICLE reports received, by ICAO address (6 hex digits)."""


Predicate = Callable[[Any], bool]


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, gcs: GroundStation) -> None:
        self.gcs = gcs

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.gcs._datagram(data, addr)


class GroundStation:
    """See the module docstring."""

    def __init__(
        self,
        port: int,
        *,
        host: str = "127.0.0.1",
        target_system: int = 1,
        target_component: int = 1,
        clock: Callable[[], float] | None = None,
    ) -> None:
        self.host = host
        self.port = port
        self.target_system = target_system
        self.target_component = target_component
        self.clock = clock or time.monotonic
        self.record = GcsRecord()
        self.last_heartbeat: Heartbeat | None = None
        self._mav = wire.parser(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
        self._codec = MavCodec(system_id=GCS_SYSTEM_ID, component_id=GCS_COMPONENT_ID)
        self._transport: asyncio.DatagramTransport | None = None
        self._peer: tuple[str, int] | None = None
        self._waiters: list[tuple[Predicate, asyncio.Future[Any]]] = []
        self._heartbeat_task: asyncio.Task[None] | None = None
        self._last_current: MissionCurrent | None = None
        self.last_opaque_id: int | None = None
        """The ``opaque_id`` of the last MISSION_ACK that ended an upload (None: absent)."""

    # ----------------------------------------------------------------------- socket

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        try:
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _Protocol(self), local_addr=(self.host, self.port)
            )
        except OSError as exc:
            raise SitlError(f"ground station: cannot listen on UDP {self.port}: {exc}") from exc
        self._transport = transport
        self._heartbeat_task = asyncio.create_task(self._heartbeats(), name="gcs-heartbeat")

    def close(self) -> None:
        if self._heartbeat_task is not None:
            self._heartbeat_task.cancel()
        if self._transport is not None:
            self._transport.close()
        for _, fut in self._waiters:
            if not fut.done():
                fut.cancel()
        self._waiters.clear()

    def send(self, msg: Any) -> bool:
        """Send one message to the autopilot (False until it has been heard)."""
        if self._transport is None or self._peer is None:
            return False
        self._transport.sendto(msg.pack(self._mav), self._peer)
        return True

    async def _heartbeats(self) -> None:
        beat = mav.MAVLink_heartbeat_message(
            mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE, 3
        )
        while True:
            self.send(beat)
            await asyncio.sleep(HEARTBEAT_PERIOD_S)

    def _datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        self._peer = addr
        ids = wire.message_ids(data)
        if not ids & RECORDED and not (self._waiters and ids & ANSWERS):
            return  # attitude, servo and other streams a ground station shows: not ours
        t = self.clock()
        for msg in wire.parse(self._mav, data) if self._waiters else ():
            if (msg.get_srcSystem(), msg.get_srcComponent()) != (
                self.target_system,
                self.target_component,
            ):
                continue
            for pred, fut in list(self._waiters):
                if not fut.done() and _matches(pred, msg):
                    fut.set_result(msg)
        for event in self._codec.feed(data, datagram=True):
            self._event(t, event)

    def _event(self, t: float, event: MavEvent) -> None:
        ours = event.system_id == self.target_system
        r = self.record
        if isinstance(event, TrafficReport):
            r.adsb_senders[f"{event.system_id}/{event.component_id}"] += 1
            r.adsb_icao[f"{event.icao_address:06X}"] += 1
        elif not ours:
            return
        elif isinstance(event, GlobalPosition):
            r.positions.append((t, event))
        elif isinstance(event, VfrHud):
            r.vfr_hud.append((t, event))
        elif isinstance(event, WindEstimate):
            r.wind.append((t, event))
        elif isinstance(event, StatusText):
            r.statustext.append((t, event))
        elif isinstance(event, Collision):
            r.collisions.append((t, event))
        elif isinstance(event, MissionCurrent):
            if self._last_current != event:
                r.mission_current.append((t, event))
            self._last_current = event
        elif isinstance(event, HomePosition):
            if not r.home or r.home[-1][1] != event:
                r.home.append((t, event))
        elif isinstance(event, Heartbeat) and event.component_id == self.target_component:
            last = self.last_heartbeat
            if last is None or (last.base_mode, last.custom_mode) != (
                event.base_mode,
                event.custom_mode,
            ):
                r.modes.append((t, event))
            self.last_heartbeat = event

    # ----------------------------------------------------------------------- waiting

    async def expect(self, predicate: Predicate, timeout_s: float) -> Any | None:
        """The next raw message for which ``predicate`` holds, or None after ``timeout_s``."""
        fut: asyncio.Future[Any] = asyncio.get_running_loop().create_future()
        entry = (predicate, fut)
        self._waiters.append(entry)
        try:
            async with asyncio.timeout(timeout_s):
                return await fut
        except TimeoutError:
            return None
        finally:
            with contextlib.suppress(ValueError):
                self._waiters.remove(entry)

    async def _ask(self, msg: Any, predicate: Predicate, what: str) -> Any:
        """Send ``msg`` until a reply satisfying ``predicate`` comes (TRIES times)."""
        for _ in range(TRIES):
            waiting = asyncio.ensure_future(self.expect(predicate, REPLY_TIMEOUT_S))
            await asyncio.sleep(0)  # the waiter is registered before the request leaves
            self.send(msg)
            reply = await waiting
            if reply is not None:
                return reply
        raise SitlError(f"ground station: no reply to {what} after {TRIES} tries")

    async def wait_heartbeat(self, timeout_s: float) -> Heartbeat:
        """The autopilot's first HEARTBEAT (SitlError if none within ``timeout_s``)."""
        deadline = self.clock() + timeout_s
        while self.last_heartbeat is None:
            if self.clock() > deadline:
                raise SitlError(
                    f"ground station: no HEARTBEAT from system {self.target_system} on UDP "
                    f"{self.port} within {timeout_s:g} s"
                )
            await asyncio.sleep(0.1)
        return self.last_heartbeat

    # ----------------------------------------------------------------------- commands

    async def command(self, command: int, params: Sequence[float] = ()) -> int:
        """COMMAND_LONG until its COMMAND_ACK; the MAV_RESULT."""
        p = [*params, *([0.0] * (7 - len(params)))]
        msg = mav.MAVLink_command_long_message(
            self.target_system, self.target_component, command, 0, *p
        )
        ack = await self._ask(
            msg,
            lambda m: (
                m.get_type() == "COMMAND_ACK"
                and m.command == command
                and m.result != mav.MAV_RESULT_IN_PROGRESS
            ),
            f"command {command}",
        )
        return int(ack.result)

    async def set_message_interval(self, message_id: int, rate_hz: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: stream ``message_id`` at ``rate_hz``."""
        return await self.command(
            mav.MAV_CMD_SET_MESSAGE_INTERVAL, (float(message_id), 1e6 / rate_hz)
        )

    async def arm(self, timeout_s: float) -> None:
        """Arm, asking again each second until the autopilot's pre-arm checks pass."""
        deadline = self.clock() + timeout_s
        result = -1
        while self.clock() < deadline:
            result = await self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))
            if result == mav.MAV_RESULT_ACCEPTED:
                return
            await asyncio.sleep(1.0)
        raise SitlError(
            f"the autopilot refused to arm for {timeout_s:g} s (last MAV_RESULT {result}); "
            "its STATUSTEXT says why"
        )

    async def set_mode(self, flavour: Flavour, mode: FlightMode) -> None:
        """MAV_CMD_DO_SET_MODE to ``mode`` (ArduPlane's number, PX4's main and sub mode)."""
        custom = custom_mode(flavour, mode)
        params: tuple[float, ...]
        if flavour == "px4":
            params = (1.0, float((custom >> 16) & 0xFF), float((custom >> 24) & 0xFF))
        else:
            params = (1.0, float(custom))
        result = await self.command(mav.MAV_CMD_DO_SET_MODE, params)
        if result != mav.MAV_RESULT_ACCEPTED:
            raise SitlError(f"the autopilot refused mode {mode.value} (MAV_RESULT {result})")

    async def autopilot_version(self) -> str:
        """AUTOPILOT_VERSION's flight software version and git hash (``4.7.0 (2598e9d4)``),
        empty when the autopilot does not answer."""
        waiting = asyncio.ensure_future(
            self.expect(lambda m: m.get_type() == "AUTOPILOT_VERSION", 3 * REPLY_TIMEOUT_S)
        )
        await asyncio.sleep(0)
        with contextlib.suppress(SitlError):
            await self.command(
                mav.MAV_CMD_REQUEST_MESSAGE, (float(mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION),)
            )
        msg = await waiting
        if msg is None:
            return ""
        v = int(msg.flight_sw_version)
        custom = bytes(msg.flight_custom_version).rstrip(b"\0")
        # ArduPilot sends the git hash's first 8 characters; PX4 its first 8 bytes, binary,
        # as a little-endian 64-bit number.
        printable = custom.isascii() and custom.decode("ascii").isprintable()
        git = custom.decode("ascii") if printable else bytes(reversed(custom)).hex()
        text = f"{v >> 24 & 0xFF}.{v >> 16 & 0xFF}.{v >> 8 & 0xFF}"
        return f"{text} ({git})" if git else text

    # ----------------------------------------------------------------------- params

    async def read_params(self, names: Iterable[str], flavour: Flavour) -> dict[str, float]:
        """Each named parameter the autopilot has (absent ones are left out)."""
        out: dict[str, float] = {}
        for name in names:
            msg = mav.MAVLink_param_request_read_message(
                self.target_system, self.target_component, name.encode("ascii"), -1
            )
            try:
                reply = await self._ask(
                    msg,
                    lambda m, name=name: (
                        m.get_type() == "PARAM_VALUE"  # type: ignore[misc]
                        and wire.param_name(m) == name
                    ),
                    f"PARAM_REQUEST_READ {name}",
                )
            except SitlError:
                continue  # the autopilot has no such parameter
            out[name] = wire.param_value(reply, flavour)
        return out

    # ----------------------------------------------------------------------- missions

    async def upload_mission(self, items: Sequence[MissionItem]) -> int:
        """Upload wire ``items`` (seq 0..n-1); the MISSION_ACK type (0: accepted)."""
        count = mav.MAVLink_mission_count_message(
            self.target_system, self.target_component, len(items), MISSION_TYPE
        )

        def from_autopilot(m: Any) -> bool:
            return m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")

        reply = await self._ask(count, from_autopilot, "MISSION_COUNT")
        while reply.get_type() != "MISSION_ACK":
            seq = int(reply.seq)
            if not 0 <= seq < len(items):
                raise SitlError(f"mission upload: the autopilot asked for item {seq}")
            msg = wire.item_to_msg(items[seq], self.target_system, self.target_component)
            reply = await self._ask(
                msg,
                lambda m, seq=seq: (
                    from_autopilot(m)  # type: ignore[misc]
                    and (m.get_type() == "MISSION_ACK" or int(m.seq) != seq)
                ),
                f"MISSION_ITEM_INT {seq}",
            )
        self.last_opaque_id = wire.opaque_id(reply)
        return int(reply.type)

    def set_current(self, seq: int) -> None:
        """MISSION_SET_CURRENT to wire ``seq`` (answered by MISSION_CURRENT, not an ack)."""
        self.send(
            mav.MAVLink_mission_set_current_message(self.target_system, self.target_component, seq)
        )

    async def download_mission(self) -> tuple[MissionItem, ...]:
        """Every item the autopilot holds (wire view)."""
        request = mav.MAVLink_mission_request_list_message(
            self.target_system, self.target_component, MISSION_TYPE
        )
        reply = await self._ask(
            request, lambda m: m.get_type() == "MISSION_COUNT", "MISSION_REQUEST_LIST"
        )
        items: list[MissionItem] = []
        for seq in range(int(reply.count)):
            ask = mav.MAVLink_mission_request_int_message(
                self.target_system, self.target_component, seq, MISSION_TYPE
            )
            item = await self._ask(
                ask,
                lambda m, seq=seq: (
                    m.get_type() == "MISSION_ITEM_INT"  # type: ignore[misc]
                    and int(m.seq) == seq
                ),
                f"MISSION_REQUEST_INT {seq}",
            )
            items.append(wire.item_from_msg(item))
        self.send(
            mav.MAVLink_mission_ack_message(
                self.target_system,
                self.target_component,
                mav.MAV_MISSION_ACCEPTED,
                MISSION_TYPE,
            )
        )
        return tuple(items)


def _matches(predicate: Predicate, msg: Any) -> bool:
    try:
        return bool(predicate(msg))
    except (AttributeError, TypeError, ValueError):
        return False
