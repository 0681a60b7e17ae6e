"""The simulated autopilot's mission store: pure, time passed in, no I/O.

It holds the mission (the wire items), the current item and the mission's opaque id,
and runs the MISSION_* protocol with one partner at a time, as the flavour's autopilot
does (read in ArduPilot's ``MissionItemProtocol.cpp`` / ``AP_Mission.cpp`` and PX4's
``mavlink_mission.cpp`` / ``mission_base.cpp``). Every call takes the partner
``(system id, component id)`` and returns a :class:`Step`: the messages to send (values
below, encoded by the caller) and what happened to the stored mission.

Upload (MISSION_COUNT → MISSION_REQUEST_INT … → MISSION_ACK):

* **ArduPilot** writes into the live mission as the items arrive: MISSION_COUNT
  truncates the stored mission to the new count at once, each item replaces (or
  appends) its slot, seq 0 is never written (its home). A transfer that times out
  (``UPLOAD_TIMEOUT_S``, MISSION_ACK OPERATION_CANCELLED) or is cancelled leaves the
  mix it wrote. The current index is kept across an upload (clamped). MISSION_CURRENT
  carries no mission id, MISSION_ACK / MISSION_COUNT no opaque id (ArduPilot's MAVLink
  headers stop before those extensions).
* **PX4** stages the transfer and installs it on the last item; its opaque id is the
  CRC32 (PX4's ``crc32part``, no inversions) of each item's frame, command,
  autocontinue, params and x/y/z, sent in MISSION_ACK, MISSION_COUNT and
  MISSION_CURRENT. A mission with the same id as the stored one changes nothing (PX4:
  "only need to update if the mission actually changed", so even the current item
  stays). Otherwise the item flagged ``current`` is current, or, with none, the old
  index clamped to the new mission. A timed-out transfer (``UPLOAD_TIMEOUT_S``) is
  dropped without an ACK; the stored mission stays. MISSION_COUNT 0 clears.

Both resend the outstanding MISSION_REQUEST_INT after ``RESEND_S`` of silence, answer a
second MISSION_COUNT from another partner during a transfer with an error (ArduPilot
DENIED, PX4 ERROR), and refuse more items than ``capacity`` (NO_SPACE) before touching
anything. ``refuse`` answers every MISSION_COUNT with DENIED, ``busy`` every transfer
as while another partner's upload is in progress (test hooks).

Download (MISSION_REQUEST_LIST → MISSION_COUNT, MISSION_REQUEST_INT → MISSION_ITEM_INT)
is answered from the stored mission; ArduPilot reports its live ``home`` at seq 0.
"""

from __future__ import annotations

import enum
import math
import struct
import zlib
from collections.abc import Sequence

from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.mavlink.items import int_coordinates
from sepassured.model import frozen
from sepassured.model.missions import Flavour, MavCmd, MavFrame, MissionItem

Partner = tuple[int, int]
"""A MAVLink peer: (system id, component id)."""

RESEND_S: dict[Flavour, float] = {"ardupilot": 1.0, "px4": 0.25}
"""Silence after which the outstanding MISSION_REQUEST_INT is sent again (ArduPilot
``wp_recv_timeout_ms`` 1000, PX4 ``MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT`` 250 ms)."""
UPLOAD_TIMEOUT_S: dict[Flavour, float] = {"ardupilot": 8.0, "px4": 5.0}
"""Silence after which an upload is given up (ArduPilot ``upload_timeout_ms``, PX4
``MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT``)."""

MISSION_TYPE_MISSION = mav.MAV_MISSION_TYPE_MISSION


@frozen
class Ack:
    """MISSION_ACK to ``target``."""

    target: Partner
    result: int
    opaque_id: int = 0
    mission_type: int = MISSION_TYPE_MISSION


@frozen
class Request:
    """MISSION_REQUEST_INT for item ``seq``."""

    target: Partner
    seq: int
    mission_type: int = MISSION_TYPE_MISSION


@frozen
class Count:
    """MISSION_COUNT (a download's first answer)."""

    target: Partner
    count: int
    opaque_id: int = 0
    mission_type: int = MISSION_TYPE_MISSION


@frozen
class Item:
    """One stored item for a download: MISSION_ITEM_INT, or MISSION_ITEM when asked so."""

    target: Partner
    item: MissionItem
    as_int: bool = True


@frozen
class Note:
    """A STATUSTEXT the autopilot says about the transfer."""

    severity: int
    text: str


Outgoing = Ack | Request | Count | Item | Note


class Change(enum.Enum):
    """What a step did to the stored mission."""

    NONE = "none"
    REPLACED = "replaced"
    """A complete upload is in place."""
    EDITED = "edited"
    """ArduPilot: the mission truncated by a new MISSION_COUNT, or left half written by
    a transfer given up (items written in place during a transfer are reported when it
    ends)."""
    CLEARED = "cleared"


@frozen
class Step:
    out: tuple[Outgoing, ...] = ()
    change: Change = Change.NONE


def crc32_part(data: bytes, crc: int) -> int:
    """PX4's ``crc32part``: the reflected CRC-32 (0xEDB88320) without zlib's inversions."""
    return zlib.crc32(data, crc ^ 0xFFFFFFFF) ^ 0xFFFFFFFF


def _float_bits(value: int) -> float:
    """An int32 read as the float with the same bits (PX4 decodes MISSION_ITEM_INT into
    the float MISSION_ITEM struct before it takes the CRC)."""
    return float(struct.unpack("<f", struct.pack("<i", value))[0])


def px4_item_crc(item: MissionItem, crc: int, *, as_int: bool = True) -> int:
    """One item folded into PX4's mission CRC (``crc32_for_mission_item``)."""
    if as_int:
        lat, lon = int_coordinates(item)
        x, y = _float_bits(lat), _float_bits(lon)
    else:
        x, y = item.lat_deg, item.lon_deg
    raw = struct.pack(
        "<BHB7f",
        item.frame,
        item.command,
        int(item.autocontinue),
        item.param1,
        item.param2,
        item.param3,
        item.param4,
        x,
        y,
        item.alt_m,
    )
    return crc32_part(raw, crc)


def px4_mission_id(items: Sequence[MissionItem]) -> int:
    """The opaque id PX4 gives ``items`` uploaded as MISSION_ITEM_INT."""
    crc = 0
    for item in items:
        crc = px4_item_crc(item, crc)
    return crc


class _Transfer:
    """An upload in progress."""

    __slots__ = (
        "as_int",
        "count",
        "crc",
        "flagged",
        "items",
        "last_rx_s",
        "last_tx_s",
        "next_seq",
        "partner",
    )

    def __init__(self, partner: Partner, count: int, now_s: float) -> None:
        self.partner = partner
        self.count = count
        self.next_seq = 0
        self.items: list[MissionItem] = []
        self.crc = 0
        self.flagged: int | None = None
        self.last_rx_s = now_s
        self.last_tx_s = now_s
        self.as_int = True


class MissionStore:
    """The stored mission and the mission protocol (see the module docstring)."""

    def __init__(self, flavour: Flavour, capacity: int, home: MissionItem) -> None:
        self.flavour = flavour
        self.capacity = capacity
        self.home = home
        """ArduPilot's home item (its seq 0 as reported)."""
        self.refuse = False
        self.busy = False
        """Test hook: answer every partner as while another partner's upload is in
        progress (a ground station holding the mission protocol): MISSION_COUNT gets
        ArduPilot's DENIED / PX4's ERROR, and so does a download on ArduPilot."""
        self.resends = 0
        """MISSION_REQUEST_INTs sent again after a silence."""
        self._items: tuple[MissionItem, ...] = ()
        self.current = 0
        self.opaque_id = 0
        self._rx: _Transfer | None = None
        self._done: tuple[Partner, int] | None = None
        """PX4: the last completed transfer (partner, count), to re-ACK a repeated item."""

    # ------------------------------------------------------------------ the mission

    @property
    def first_seq(self) -> int:
        """The first flyable wire seq (ArduPilot: 1, after its home)."""
        return 1 if self.flavour == "ardupilot" else 0

    @property
    def items(self) -> tuple[MissionItem, ...]:
        """The wire items as a download returns them (ArduPilot: the live home at 0)."""
        if self.flavour != "ardupilot":
            return self._items
        return (self.home.with_seq(0), *self._items[1:])

    @property
    def total(self) -> int:
        """MISSION_CURRENT.total: the items, less ArduPilot's home."""
        return max(0, len(self._items) - self.first_seq)

    @property
    def receiving(self) -> bool:
        return self._rx is not None

    def load(self, items: Sequence[MissionItem], current_seq: int | None = None) -> None:
        """Install ``items`` (wire seqs 0..n-1) as if uploaded; ``current_seq`` None: the
        flavour's rule (ArduPilot keeps its index, PX4 takes the flagged item)."""
        ordered = tuple(sorted(items, key=lambda it: it.seq))
        for i, item in enumerate(ordered):
            if item.seq != i:
                raise ValueError(f"sim-autopilot: mission: expected seq 0..{len(ordered) - 1}")
        flagged = next((it.seq for it in ordered if it.current), None)
        if self.flavour == "ardupilot":
            flagged = None  # ArduPilot ignores the current flag
        self._install(ordered, current_seq if current_seq is not None else flagged)

    def _install(self, items: tuple[MissionItem, ...], flagged: int | None) -> None:
        self._items = tuple(items)  # as received (their current flags too)
        count = len(items)
        if self.flavour == "px4":
            self.opaque_id = px4_mission_id(items) if items else 0
            cur = flagged if flagged is not None else self.current
            self.current = min(max(cur, 0), count - 1) if count else 0
        else:
            cur = self.current if flagged is None else flagged
            self.current = min(max(cur, 1), count - 1) if count > 1 else 0

    def reset_transfer(self) -> None:
        """Forget a transfer in progress (a reboot): ArduPilot keeps what it wrote."""
        self._rx = None
        self._done = None

    def clear(self) -> None:
        self._items = ()
        self.current = 0
        self.opaque_id = 0

    def set_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT; False when out of range."""
        if self.flavour == "ardupilot" and seq == 0:
            seq = 1  # ArduPilot never flies to its home item
        if not self.first_seq <= seq < len(self._items):
            return False
        self.current = seq
        return True

    # ------------------------------------------------------------------ protocol

    def on_count(self, partner: Partner, count: int, now_s: float) -> Step:
        """MISSION_COUNT (mission type 0)."""
        rx = self._rx
        if self.busy or (rx is not None and rx.partner != partner):
            result = (
                mav.MAV_MISSION_DENIED if self.flavour == "ardupilot" else mav.MAV_MISSION_ERROR
            )
            return Step(out=(Ack(target=partner, result=result),))
        if rx is not None and self.flavour == "px4":
            if rx.next_seq == 0:  # our request was lost: ask again
                rx.last_rx_s = rx.last_tx_s = now_s
                return Step(out=(Request(target=partner, seq=0),))
            return Step(
                out=(
                    Note(severity=mav.MAV_SEVERITY_CRITICAL, text="WPM: REJ. CMD: Busy"),
                    Ack(target=partner, result=mav.MAV_MISSION_ERROR),
                )
            )
        self._rx = None  # ArduPilot: the same partner may restart
        if self.refuse:
            return Step(out=(Ack(target=partner, result=mav.MAV_MISSION_DENIED),))
        if count > self.capacity:
            return Step(
                out=(
                    Note(
                        severity=mav.MAV_SEVERITY_WARNING,
                        text=f"Only {self.capacity} items are supported",
                    ),
                    Ack(target=partner, result=mav.MAV_MISSION_NO_SPACE),
                )
            )
        change = Change.NONE
        if self.flavour == "ardupilot" and len(self._items) > count:
            self._items = self._items[: max(count, 1)]  # truncated at once; home stays
            self.current = min(self.current, max(len(self._items) - 1, 0))
            change = Change.EDITED
        if count == 0:
            self.clear()
            return Step(
                out=(Ack(target=partner, result=mav.MAV_MISSION_ACCEPTED),), change=Change.CLEARED
            )
        self._rx = _Transfer(partner, count, now_s)
        self._done = None
        return Step(out=(Request(target=partner, seq=0),), change=change)

    def on_item(
        self,
        partner: Partner,
        item: MissionItem | None,
        seq: int,
        now_s: float,
        *,
        as_int: bool = True,
    ) -> Step:
        """MISSION_ITEM_INT (or MISSION_ITEM) ``seq``; ``item`` None: an item that could
        not be read (refused as MAV_MISSION_INVALID)."""
        rx = self._rx
        if rx is None:
            if self._done == (partner, seq + 1) and self.flavour == "px4":
                # the ACK was lost and the last item came again
                return Step(
                    out=(
                        Ack(
                            target=partner,
                            result=mav.MAV_MISSION_ACCEPTED,
                            opaque_id=self.opaque_id,
                        ),
                    )
                )
            result = mav.MAV_MISSION_ERROR
            return Step(out=(Ack(target=partner, result=result),))
        if partner != rx.partner:
            result = (
                mav.MAV_MISSION_DENIED if self.flavour == "ardupilot" else mav.MAV_MISSION_ERROR
            )
            return Step(out=(Ack(target=partner, result=result),))
        rx.last_rx_s = now_s
        if seq != rx.next_seq:
            if self.flavour == "ardupilot":
                return Step(out=(Ack(target=partner, result=mav.MAV_MISSION_INVALID_SEQUENCE),))
            return Step()  # PX4 ignores it and re-requests on its timer
        if item is None:
            return self._abort(
                partner, Ack(target=partner, result=mav.MAV_MISSION_INVALID), notify=True
            )
        item = item.with_seq(seq, current=item.current)
        if item.current:
            rx.flagged = seq
        change = Change.NONE
        if self.flavour == "ardupilot":
            change = self._write_in_place(item)
        else:
            rx.items.append(item)
            rx.crc = px4_item_crc(item, rx.crc, as_int=as_int)
        rx.next_seq += 1
        if rx.next_seq < rx.count:
            rx.last_tx_s = now_s
            return Step(out=(Request(target=partner, seq=rx.next_seq),), change=change)
        return self._complete(rx)

    def _write_in_place(self, item: MissionItem) -> Change:
        """ArduPilot's replace_cmd / append_cmd: the slot is written as it arrives."""
        items = list(self._items) or [self.home.with_seq(0)]
        if item.seq == 0:
            return Change.NONE  # "writing index zero is not allowed, it must be home"
        if item.seq < len(items):
            items[item.seq] = item
        else:
            items.append(item)
        self._items = tuple(items)
        return Change.NONE  # written, but only reported when the transfer ends

    def _complete(self, rx: _Transfer) -> Step:
        self._rx = None
        self._done = (rx.partner, rx.count)
        if self.flavour == "ardupilot":
            self._install(self._items, None)  # ArduPilot ignores the current flag
            return Step(
                out=(
                    Note(severity=mav.MAV_SEVERITY_INFO, text="Flight plan received"),
                    Ack(target=rx.partner, result=mav.MAV_MISSION_ACCEPTED),
                ),
                change=Change.REPLACED,
            )
        ack = Ack(target=rx.partner, result=mav.MAV_MISSION_ACCEPTED, opaque_id=rx.crc)
        if rx.crc == self.opaque_id and self._items:
            return Step(out=(ack,))  # the same mission: PX4 changes nothing
        self._install(tuple(rx.items), rx.flagged)
        self.opaque_id = rx.crc  # as received (MISSION_ITEM floats included)
        return Step(out=(ack,), change=Change.REPLACED)

    def _abort(self, partner: Partner, ack: Ack | None, *, notify: bool = False) -> Step:
        """Give the upload up: ArduPilot keeps what it wrote, PX4 drops the staging."""
        self._rx = None
        out: list[Outgoing] = []
        if notify:
            out.append(Note(severity=mav.MAV_SEVERITY_WARNING, text="Mission upload failed"))
        if ack is not None:
            out.append(ack)
        change = Change.EDITED if self.flavour == "ardupilot" else Change.NONE
        if change is Change.EDITED:
            self._install(self._items, None)
        return Step(out=tuple(out), change=change)

    def on_ack(self, partner: Partner, result: int) -> Step:
        """MISSION_ACK from a partner: the end of a download, or a cancelled upload."""
        rx = self._rx
        if rx is not None and rx.partner == partner:
            return self._abort(partner, None)
        return Step()

    def on_clear(self, partner: Partner) -> Step:
        """MISSION_CLEAR_ALL."""
        rx = self._rx
        if rx is not None and rx.partner != partner:
            return Step(out=(Ack(target=partner, result=mav.MAV_MISSION_DENIED),))
        self._rx = None
        self.clear()
        return Step(
            out=(Ack(target=partner, result=mav.MAV_MISSION_ACCEPTED),), change=Change.CLEARED
        )

    def on_request_list(self, partner: Partner, mission_type: int) -> Step:
        """MISSION_REQUEST_LIST: the count (other mission types: none stored)."""
        busy = self._busy(partner)
        if busy is not None:
            return busy
        if mission_type != MISSION_TYPE_MISSION:
            return Step(out=(Count(target=partner, count=0, mission_type=mission_type),))
        opaque = self.opaque_id if self.flavour == "px4" else 0
        return Step(out=(Count(target=partner, count=len(self.items), opaque_id=opaque),))

    def on_request_item(
        self, partner: Partner, seq: int, mission_type: int, *, as_int: bool = True
    ) -> Step:
        """MISSION_REQUEST_INT / MISSION_REQUEST for item ``seq``."""
        busy = self._busy(partner)
        if busy is not None:
            return busy
        items = self.items if mission_type == MISSION_TYPE_MISSION else ()
        if not 0 <= seq < len(items):
            return Step(
                out=(
                    Ack(
                        target=partner,
                        result=mav.MAV_MISSION_INVALID_SEQUENCE,
                        mission_type=mission_type,
                    ),
                )
            )
        item = items[seq].with_seq(seq, current=seq == self.current)
        return Step(out=(Item(target=partner, item=item, as_int=as_int),))

    def _busy(self, partner: Partner) -> Step | None:
        """A download during an upload: ArduPilot denies it, PX4 denies other partners."""
        rx = self._rx
        if self.busy and self.flavour == "ardupilot":
            return Step(out=(Ack(target=partner, result=mav.MAV_MISSION_DENIED),))
        if rx is None or (self.flavour == "px4" and rx.partner == partner):
            return None
        result = mav.MAV_MISSION_DENIED if self.flavour == "ardupilot" else mav.MAV_MISSION_ERROR
        return Step(out=(Ack(target=partner, result=result),))

    def tick(self, now_s: float) -> Step:
        """Resend the outstanding request, or give a silent upload up."""
        rx = self._rx
        if rx is None:
            return Step()
        if now_s - rx.last_rx_s > UPLOAD_TIMEOUT_S[self.flavour]:
            if self.flavour == "ardupilot":
                note = Note(severity=mav.MAV_SEVERITY_WARNING, text="Mission upload timeout")
                step = self._abort(
                    rx.partner, Ack(target=rx.partner, result=mav.MAV_MISSION_OPERATION_CANCELLED)
                )
                return Step(out=(note, *step.out), change=step.change)
            self._abort(rx.partner, None)
            return Step(out=(Note(severity=mav.MAV_SEVERITY_CRITICAL, text="Operation timeout"),))
        if now_s - rx.last_tx_s > RESEND_S[self.flavour]:
            rx.last_tx_s = now_s
            self.resends += 1
            return Step(out=(Request(target=rx.partner, seq=rx.next_seq),))
        return Step()


def home_item(lat_deg: float, lon_deg: float, alt_msl_m: float) -> MissionItem:
    """ArduPilot's seq-0 home item."""
    if not all(math.isfinite(v) for v in (lat_deg, lon_deg, alt_msl_m)):
        raise ValueError("sim-autopilot: home: expected finite numbers")
    return MissionItem(
        seq=0,
        command=MavCmd.NAV_WAYPOINT,
        frame=MavFrame.GLOBAL,
        lat_deg=lat_deg,
        lon_deg=lon_deg,
        alt_m=alt_msl_m,
    )
