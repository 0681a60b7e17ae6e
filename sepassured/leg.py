"""When the aircraft flies a leg of its mission: armed, in the mission mode, past the
mission's first item (the take-off), level and moving, for a while. ``sepassured
inject --wait-leg`` waits for it, so that an encounter is not placed at an aircraft still
on the runway or in its climb-out.

:class:`LegWatch` is pure (times passed in): feed it the autopilot's HEARTBEAT,
MISSION_CURRENT and GLOBAL_POSITION_INT and ask :meth:`LegWatch.on_leg`.
:func:`wait_for_leg` reads them from a :class:`~sepassured.mavlink.link.Link`.
"""

from __future__ import annotations

import asyncio
import math
import time

from sepassured.errors import LinkError
from sepassured.mavlink.link import Link
from sepassured.mavlink.modes import flavour_of, in_mission_mode
from sepassured.model.events import GlobalPosition, Heartbeat, MavEvent, MissionCurrent
from sepassured.model.missions import neutral_index

LEVEL_CLIMB_MPS = 1.5
"""Level: climbing or sinking no faster than this (a climb-out is 3-10 m/s)."""
MIN_GROUND_SPEED_MPS = 5.0
"""Moving: at least this fast over the ground (not on the runway)."""
HOLD_S = 10.0
"""Level, moving and past the take-off this long without a break."""
MAV_MODE_FLAG_SAFETY_ARMED = 128


class LegWatch:
    """The leg test over time (module docstring)."""

    def __init__(self, hold_s: float = HOLD_S) -> None:
        self.hold_s = hold_s
        self.heartbeat: Heartbeat | None = None
        self.current: MissionCurrent | None = None
        self._since: float | None = None

    def feed(self, event: MavEvent, now_s: float) -> None:
        if isinstance(event, Heartbeat) and event.is_autopilot:
            self.heartbeat = event
        elif isinstance(event, MissionCurrent):
            self.current = event
        elif isinstance(event, GlobalPosition):
            if self._flying(event):
                self._since = now_s if self._since is None else self._since
            else:
                self._since = None

    def _flying(self, pos: GlobalPosition) -> bool:
        hb, mc = self.heartbeat, self.current
        if hb is None or mc is None or not hb.base_mode & MAV_MODE_FLAG_SAFETY_ARMED:
            return False
        flavour = flavour_of(hb)
        if flavour is None or not in_mission_mode(hb, flavour):
            return False
        index = neutral_index(mc.seq, flavour)
        v_n, v_e, v_d = pos.velocity_ned_mps
        return (
            index is not None
            and index >= 1
            and abs(v_d) <= LEVEL_CLIMB_MPS
            and math.hypot(v_n, v_e) >= MIN_GROUND_SPEED_MPS
        )

    def on_leg(self, now_s: float) -> bool:
        """Whether the aircraft has flown a leg for ``hold_s`` by ``now_s``."""
        return self._since is not None and now_s - self._since >= self.hold_s


async def wait_for_leg(link: Link, timeout_s: float, hold_s: float = HOLD_S) -> None:
    """Return once the autopilot on ``link`` flies a leg of its mission (LinkError after
    ``timeout_s``)."""
    watch = LegWatch(hold_s)
    try:
        async with asyncio.timeout(timeout_s):
            while True:
                event = await link.recv()
                now = time.monotonic()
                watch.feed(event, now)
                if watch.on_leg(now):
                    return
    except TimeoutError:
        raise LinkError(
            f"{link.url_text}: the aircraft did not fly a mission leg (armed, in its mission "
            f"mode, past the take-off, level) within {timeout_s:g} s"
        ) from None
