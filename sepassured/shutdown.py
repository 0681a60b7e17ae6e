"""What the daemon leaves on the autopilot when it stops: the operator's mission when its
route is clear (:meth:`sepassured.guardian.Guardian.shutdown`), retried within
``SHUTDOWN_BUDGET_S``; otherwise the avoidance, and the ground station is told."""

from __future__ import annotations

import asyncio
import logging

from sepassured.command import CommandQueue
from sepassured.connect import TelemetryLink
from sepassured.groundstation import say_left_in_place
from sepassured.guardian import Guardian
from sepassured.missionkeeper import MissionKeeper
from sepassured.traffic import TrackTable
from sepassured.vehicle import Vehicle

log = logging.getLogger("sepassured.daemon")

SHUTDOWN_BUDGET_S = 25.0
"""Restore-on-shutdown keeps trying this long: systemd's TimeoutStopSec is 30 s."""


async def leave_on_shutdown(
    guardian: Guardian | None,
    keeper: MissionKeeper,
    vehicle: Vehicle,
    traffic: TrackTable,
    link: TelemetryLink,
    commands: CommandQueue,
    *,
    restore: bool,
) -> None:
    """Restore the operator's mission if its route is clear (and ``restore``: the
    config's ``service.restore_mission_on_shutdown``), retrying within the stop budget;
    otherwise leave the avoidance and say so."""
    g = guardian
    if g is None or g.operator is None or not g.operator.items:
        return
    if not (g.avoiding or keeper.upload_interrupted or keeper.pending):
        return
    loop = asyncio.get_running_loop()
    deadline = loop.time() + SHUTDOWN_BUDGET_S
    now = loop.time()
    own = vehicle.ownship.snapshot(now).state
    decision = g.shutdown(
        now,
        own,
        traffic.picture(now, own),
        keeper.current_index,
        wind_en_mps=vehicle.wind.estimate(now)[0],
        unsure=not g.avoiding,
    )
    if decision.action != "restore" or not restore:
        why = (
            decision.reason
            if decision.action != "restore"
            else "service.restore_mission_on_shutdown is false"
        )
        log.warning(
            "leaving the avoidance on the autopilot (%s); the state file keeps the "
            "operator's mission",
            why,
        )
        say_left_in_place(link)
        return
    log.info(
        "restoring the operator's mission before exit (current item %s)", decision.current_index
    )
    if await keeper.restore_within(decision, deadline):
        log.info("operator's mission restored")
        await commands.drain(max(0.1, deadline - loop.time()))  # the speed reset
    else:
        log.error(
            "operator's mission not restored on shutdown within %.0f s; the state "
            "file keeps it and the next start restores it when clear",
            SHUTDOWN_BUDGET_S,
        )
        say_left_in_place(link)
