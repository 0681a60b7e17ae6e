"""What the ground station hears from the daemon: the STATUSTEXT the alert queue lets out
(:class:`sepassured.alerts.AlertQueue`), sent while the telemetry link can carry them."""

from __future__ import annotations

import asyncio
import math
from collections import Counter

from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.alerts import AlertQueue
from sepassured.connect import TelemetryLink
from sepassured.model.events import LinkState, StatusText

LINK_WAIT_S = 0.2
"""While the telemetry link is not connected, alerts wait; it is looked at this often."""
LEFT_IN_PLACE = "DAA: exiting, avoidance left in place"


async def send_alerts(
    alerts: AlertQueue, link: TelemetryLink, wake: asyncio.Event, counters: Counter[str]
) -> None:
    """STATUSTEXT, as ``alerts`` lets them out (``wake`` is set on each push), while the
    link can carry them (before the autopilot is bound nothing can be sent: they wait in
    the queue). Runs until cancelled."""
    loop = asyncio.get_running_loop()
    while True:
        await wake.wait()
        wake.clear()
        while (due := alerts.next_due_s()) is not None:
            await asyncio.sleep(max(0.0, due - loop.time()))
            if link.state is not LinkState.CONNECTED:
                await asyncio.sleep(LINK_WAIT_S)
                continue
            picked = alerts.pop(loop.time())
            if picked is None:
                continue
            if link.send_nowait(StatusText(severity=picked[0], text=picked[1])):
                counters["statustext_sent"] += 1
            else:
                counters["statustext_unsent"] += 1


def flush_alerts(alerts: AlertQueue, link: TelemetryLink) -> None:
    """The alerts still waiting, without the rate limit (the daemon is going)."""
    while (picked := alerts.pop(math.inf)) is not None:
        link.send_nowait(StatusText(severity=picked[0], text=picked[1]))


def say_left_in_place(link: TelemetryLink) -> None:
    """The ground station hears that the daemon goes and the avoidance stays."""
    link.send_nowait(StatusText(severity=mav.MAV_SEVERITY_CRITICAL, text=LEFT_IN_PLACE))
