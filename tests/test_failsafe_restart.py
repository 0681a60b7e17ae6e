"""Issue 10, restarts end to end (items 8, 9 and 10): the real daemon flies the head-on
against the simulated autopilot (real pymavlink bytes, real MAVSDK, 127.0.0.1) while
the autopilot reboots (``SimAutopilot.reboot``), the daemon gets a real SIGTERM and is
started again, or a SIGTERM comes while the autopilot will not take the restore.

What the pilot sees: an avoidance lost in an autopilot reboot is flown again within
seconds, not after 46; a daemon restart leaves the avoidance flying (no restore into the
traffic first) and resumes it; on SIGTERM the operator's mission comes back once its
route is clear, however long the autopilot stays busy within the stop timeout, and
otherwise the avoidance stays and the next start puts the mission back."""

from __future__ import annotations

import asyncio
import os
import signal
from dataclasses import dataclass
from pathlib import Path

import pytest
from failsafe import CPA_S, Figures, Rig, on_a_rig, run

from sepassured.daemon import SHUTDOWN_BUDGET_S
from sepassured.model.missions import Mission
from sepassured.reconcile import missions_match
from sepassured.statefile import StateFile

REBOOT_S = 5.0
"""How long the autopilot is silent (simulated seconds)."""
REAVOID_MAX_S = 10.0
"""After an autopilot restart that lost the avoidance, the daemon must fly one again
within this (issue 10 item 8: 46 s on the operator's route)."""
STOP_TIMEOUT_S = 30.0
"""systemd's TimeoutStopSec for the unit."""
BUSY_AFTER_SIGTERM_S = 12.0
"""How long the autopilot stays busy after the SIGTERM (the old daemon gave up in 1.5 s)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class Rebooted:
    figures: Figures
    texts_after: list[str]
    """What the daemon told the ground station after the autopilot came back."""
    reavoid_s: float
    ended_with_operator: bool
    restores: int


async def autopilot_reboot(rig: Rig) -> Rebooted:
    """Mid-avoidance the autopilot restarts and comes back with the operator's mission
    (a GCS put it back, or the autopilot's storage held that one)."""
    await rig.start_daemon()
    rig.start_traffic()
    await rig.until(rig.avoidances, 60.0, "avoidance upload")
    await rig.fly_until(30.0)
    daemon = rig.daemon
    assert daemon is not None
    if not daemon.keeper.opaque_ids:
        # ArduPilot: not while its periodic mission check is in flight: MAVSDK retries a
        # request lost in the reboot on the wall clock, 20 times longer on this one
        n = daemon.counters["downloads"]
        await rig.until(
            lambda: daemon.counters["downloads"] > n and daemon.keeper.idle, 45.0, "a check"
        )
    before = len(rig.ap.uploads)
    await rig.ap.reboot(REBOOT_S, mission=rig.encounter.autopilot.mission)
    back = rig.ap.time_s
    assert rig.holds(rig.operator)  # what the daemon must now see and act on
    await rig.until(lambda: len(rig.ap.uploads) > before, 60.0, "a new avoidance")
    reavoid_s = rig.ap.uploads[before].time_s - back
    score = await rig.fly_encounter()
    return Rebooted(
        figures=rig.figures("autopilot restart, back with the operator's mission", score,
                            reavoid_s=f"{reavoid_s:.1f}"),
        texts_after=rig.gcs.texts(since_s=back),
        reavoid_s=reavoid_s,
        ended_with_operator=rig.holds(rig.operator),
        restores=len(rig.restores()),
    )  # fmt: skip


@pytest.fixture(scope="module", params=["ardupilot", "px4"])
def rebooted(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Rebooted:
    return on_a_rig(request.param, tmp_path_factory.mktemp("reboot"), autopilot_reboot)


def test_an_autopilot_restart_that_lost_the_avoidance_is_avoided_again_at_once(
    rebooted: Rebooted,
) -> None:
    """Item 8: the daemon's record follows the autopilot, not its own last upload."""
    f = rebooted.figures
    assert rebooted.reavoid_s <= REAVOID_MAX_S, rebooted
    assert any(t.startswith("DAA: avoiding") for t in rebooted.texts_after), rebooted
    assert f.los_s == 0.0 and f.min_ratio >= 1.1, f
    assert rebooted.ended_with_operator and rebooted.restores == 1, rebooted


def test_the_ground_station_is_not_told_of_a_new_mission_that_is_the_old_one(
    rebooted: Rebooted,
) -> None:
    assert "DAA: new operator mission adopted" not in rebooted.texts_after, rebooted


async def autopilot_reboot_keeping_the_avoidance(rig: Rig) -> Figures:
    """Mid-avoidance the autopilot restarts with the mission it stored: the avoidance
    (ArduPilot starts it again from its first item)."""
    await rig.start_daemon()
    rig.start_traffic()
    await rig.until(rig.avoidances, 60.0, "avoidance upload")
    await rig.fly_until(30.0)
    avoidance = rig.avoidances()[0].mission
    await rig.ap.reboot(REBOOT_S)
    assert rig.holds(avoidance)
    score = await rig.fly_encounter()
    return rig.figures("autopilot restart, back with the avoidance", score)


def test_an_autopilot_restart_keeping_the_avoidance_carries_on_with_it(tmp_path: Path) -> None:
    async def main() -> None:
        async with Rig("ardupilot", tmp_path) as rig:
            figures = await autopilot_reboot_keeping_the_avoidance(rig)
            assert len(rig.ap.uploads) == 2, rig.log.having("upload")  # avoid, restore
            assert rig.holds(rig.operator) and len(rig.restores()) == 1
            assert figures.los_s == 0.0 and figures.min_ratio >= 1.1, figures

    run(main())


def _sigterm() -> None:
    os.kill(os.getpid(), signal.SIGTERM)


async def daemon_restart(rig: Rig) -> Figures:
    """A real SIGTERM mid-avoidance while the operator's route is in conflict, and the
    daemon started again (issue 10 item 9: it restored into the traffic first)."""
    await rig.start_daemon(signals=True)
    rig.start_traffic()
    await rig.until(rig.avoidances, 60.0, "avoidance upload")
    await rig.fly_until(40.0)
    avoidance = rig.avoidances()[0].mission
    t_stop = rig.ap.time_s
    _sigterm()
    await rig.wait_daemon(STOP_TIMEOUT_S)
    stopped_s = rig.ap.time_s - t_stop
    assert rig.holds(avoidance)
    t_start = rig.ap.time_s
    await rig.start_daemon(signals=True)
    resumed = await rig.told("avoidance resumed", 30.0, since_s=t_start)
    score = await rig.fly_encounter()
    return rig.figures(
        "daemon SIGTERM and restart mid-avoidance",
        score,
        exit_s=f"{stopped_s:.1f}",
        restart_to_resumed_s=f"{resumed - t_start:.1f}",
    )


def test_a_daemon_restart_mid_avoidance_leaves_it_flying_and_resumes_it(tmp_path: Path) -> None:
    """Item 9: no restore before the re-plan, no moment on the conflicting route."""

    async def main() -> None:
        async with Rig("px4", tmp_path) as rig:
            figures = await daemon_restart(rig)
            texts = rig.gcs.texts()
            assert texts.index("DAA: exiting, avoidance left in place") < texts.index(
                "DAA: avoidance resumed"
            )
            # the autopilot flew the avoidance until the traffic had passed: the only
            # uploads are the avoidance and the one restore after the closest approach
            assert len(rig.ap.uploads) == 2, rig.log.having("upload")
            assert rig.ap.uploads[1].time_s - (rig.t0 or 0.0) > CPA_S
            assert rig.holds(rig.operator) and len(rig.restores()) == 1
            assert figures.los_s == 0.0 and figures.min_ratio >= 1.1, figures

    run(main())


def _refusals(rig: Rig) -> int:
    """Transfers the busy autopilot refused the daemon (ArduPilot refuses the download
    the daemon makes before a restore, PX4 the upload)."""
    assert rig.daemon is not None
    c = rig.daemon.counters
    return c["downloads_failed"] + c["uploads_failed"]


async def sigterm_while_busy(rig: Rig, busy_s: float) -> tuple[Figures, float]:
    """Mid-avoidance the autopilot turns busy (another partner holds the mission
    protocol); once the traffic has passed and the daemon would restore, a real SIGTERM
    comes; the
    autopilot stays busy ``busy_s`` more. Returns the figures and the exit time."""
    await rig.start_daemon(signals=True)
    rig.start_traffic()
    await rig.until(rig.avoidances, 60.0, "avoidance upload")
    await rig.fly_until(60.0)
    rig.ap.busy = True
    daemon = rig.daemon
    assert daemon is not None

    await rig.until(
        lambda: any(r.action == "restore" for r in daemon.history), 120.0, "a restore due"
    )
    refused = _refusals(rig)
    t_term = rig.ap.time_s
    _sigterm()

    async def unbusy() -> None:
        await asyncio.sleep(busy_s)
        rig.ap.busy = False

    rig.background(unbusy(), "unbusy")
    await rig.wait_daemon(STOP_TIMEOUT_S + 10.0)
    exit_s = rig.ap.time_s - t_term
    notes: dict[str, object] = {
        "exit_s": f"{exit_s:.1f}",
        "refused_on_exit": _refusals(rig) - refused,
    }
    if rig.restores():
        notes["restored_after_sigterm_s"] = f"{rig.ap.uploads[-1].time_s - t_term:.1f}"
    return rig.figures(f"SIGTERM, autopilot busy {busy_s:g} s more", rig.score(), **notes), exit_s


def test_sigterm_during_a_stuck_restore_keeps_trying_within_the_stop_timeout(
    tmp_path: Path,
) -> None:
    """Item 10: restore-on-shutdown gave up after 3 BUSY answers in 1.5 s."""

    async def main() -> None:
        async with Rig("px4", tmp_path) as rig:
            figures, exit_s = await sigterm_while_busy(rig, BUSY_AFTER_SIGTERM_S)
            assert exit_s < STOP_TIMEOUT_S
            assert rig.holds(rig.operator)  # it got through once the autopilot was free
            restore = rig.ap.uploads[-1]
            assert restore.time_s > (rig.t0 or 0.0) + CPA_S + BUSY_AFTER_SIGTERM_S
            restored = ["DAA: clear of traffic, mission restored"]  # heard a little later
            await rig.until(lambda: rig.gcs.texts()[-1:] == restored, 5.0, "the restore told")
            assert rig.daemon is not None
            assert [c.action for c in rig.daemon.commands_sent] == ["default speed"]
            assert int(figures.notes["refused_on_exit"]) >= 2, figures  # it tried again
            assert figures.los_s == 0.0, figures

    run(main())


CLOCK_STEP_S = 0.5
"""The simulated autopilot's clock, which times the exit, moves in steps: an exit at the
end of the budget may read a hair under it (24.9997 s once)."""


def test_sigterm_with_the_autopilot_busy_past_the_stop_timeout_leaves_the_avoidance(
    tmp_path: Path,
) -> None:
    """The other side of item 10: the daemon exits inside the stop timeout, the avoidance
    (safe) stays on the autopilot, the state file keeps the operator's mission, and the
    next start puts it back."""

    async def main() -> None:
        async with Rig("ardupilot", tmp_path) as rig:
            _, exit_s = await sigterm_while_busy(rig, 2 * STOP_TIMEOUT_S)
            # kept trying for the whole budget (to the autopilot clock's step), then went
            assert SHUTDOWN_BUDGET_S - CLOCK_STEP_S <= exit_s < STOP_TIMEOUT_S
            avoidance = rig.avoidances()[0].mission
            assert rig.holds(avoidance)
            saved = StateFile.in_dir(rig.state_dir).load()
            assert saved is not None and saved.uploaded is not None
            assert missions_match(saved.operator, rig.operator)
            # the daemon's last words reach the ground station through the autopilot a
            # few loop turns after it has gone
            await rig.told("DAA: exiting, avoidance left in place", 5.0)
            await rig.until(lambda: not rig.ap.busy, 60.0, "the autopilot free")
            t = rig.ap.time_s
            await rig.start_daemon()
            await rig.until(rig.restores, 30.0, "the restore by the next start")
            assert rig.holds(rig.operator)
            await rig.told("mission restored", 10.0, since_s=t)
            held = Mission.from_wire(rig.ap.mission, "ardupilot")
            assert missions_match(held, rig.operator)

    run(main())
