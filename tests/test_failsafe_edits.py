"""Issue 10, operator edits in flight end to end (item 14): the real daemon flies the
head-on against the simulated autopilot (real pymavlink bytes, real MAVSDK, 127.0.0.1)
while the operator replaces the mission on the autopilot (``SimAutopilot.load_mission``,
as a ground station's upload leaves it: PX4 gives it a new opaque id, ArduPilot none):
before the conflict with the same number of items (the change the daemon used to miss),
or while the avoidance is flown.

What the pilot sees: the daemon follows the edit (PX4 by the opaque id of
MISSION_CURRENT, ArduPilot by its periodic check), avoids the intruder on the new route,
and puts back the *new* mission when clear: the old one is never restored over it."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from failsafe import CPA_S, Figures, Rig, run

from sepassured.missionkeeper import CHECK_PERIOD_S
from sepassured.model.missions import Flavour, Mission, MissionItem
from sepassured.reconcile import missions_match

EDIT_EAST_DEG = 0.004
"""The edit moves the leg's last waypoint ~340 m east: a new route, still head-on with
the intruder (the separation is 1,219 m)."""
FOLLOW_PX4_S = 10.0
"""PX4: MISSION_CURRENT carries the new opaque id within a second; then one download."""
FOLLOW_ARDUPILOT_S = CHECK_PERIOD_S + 15.0
"""ArduPilot: the periodic check (every CHECK_PERIOD_S of the loop's clock), then one
download."""


def edited(items: tuple[MissionItem, ...]) -> tuple[MissionItem, ...]:
    """The operator's mission with its last waypoint moved east (same item count)."""
    last = max(i.seq for i in items if i.command == 16)
    return tuple(
        dataclasses.replace(i, lon_deg=i.lon_deg + EDIT_EAST_DEG) if i.seq == last else i
        for i in items
    )


def follows(rig: Rig, mission: Mission) -> bool:
    """The daemon takes ``mission`` for the operator's."""
    d = rig.daemon
    return (
        d is not None
        and d.operator_mission is not None
        and missions_match(d.operator_mission, mission)
    )


def restored_old(rig: Rig) -> bool:
    """Whether the autopilot was ever given the old operator's mission back."""
    return any(
        missions_match(Mission.from_wire(u.items, rig.flavour), rig.operator)
        for u in rig.ap.uploads
    )


async def edit_before_the_conflict(rig: Rig) -> tuple[Figures, Mission]:
    """The operator moves the last waypoint (same item count) before the traffic."""
    await rig.start_daemon()
    new = edited(rig.ap.mission)
    t_edit = rig.ap.time_s
    rig.ap.load_mission(new)
    new_mission = rig.held()
    within = FOLLOW_PX4_S if rig.flavour == "px4" else FOLLOW_ARDUPILOT_S
    followed = await rig.until(lambda: follows(rig, new_mission), within, "the edit followed")
    rig.start_traffic()
    score = await rig.fly_encounter()
    return rig.figures(
        "operator edit, same item count, before the conflict",
        score,
        followed_s=f"{followed - t_edit:.1f}",
    ), new_mission


async def edit_mid_avoidance(rig: Rig) -> tuple[Figures, Mission]:
    """While the avoidance is flown, the operator uploads a new mission (the old one
    with its last waypoint moved), still in conflict with the intruder."""
    old = rig.ap.mission
    await rig.start_daemon()
    rig.start_traffic()
    await rig.until(rig.avoidances, 60.0, "avoidance upload")
    await rig.fly_until(30.0)
    before = len(rig.ap.uploads)
    t_edit = rig.ap.time_s
    rig.ap.load_mission(edited(old))
    new_mission = rig.held()
    within = FOLLOW_PX4_S if rig.flavour == "px4" else FOLLOW_ARDUPILOT_S
    followed = await rig.until(lambda: follows(rig, new_mission), within, "the edit followed")
    await rig.until(lambda: len(rig.ap.uploads) > before, 30.0, "an avoidance of the new one")
    reavoid = rig.ap.uploads[before].time_s - t_edit
    score = await rig.fly_encounter()
    return rig.figures(
        "new operator mission mid-avoidance",
        score,
        followed_s=f"{followed - t_edit:.1f}",
        reavoid_s=f"{reavoid:.1f}",
    ), new_mission


def flown_on(rig: Rig, mission: Mission) -> bool:
    """Every avoidance after the edit rejoins ``mission``: its last item is the new
    route's last waypoint."""
    last = mission.items[-1]
    return all(missions_match(Mission.of([u.mission.items[-1]]), Mission.of([last]))
               for u in rig.avoidances())  # fmt: skip


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_an_edit_keeping_the_item_count_is_followed_and_never_undone(
    tmp_path: Path, flavour: Flavour
) -> None:
    """Item 14: the operator's mission is re-read when it changes, whatever its count;
    the avoidance is spliced into the new route and the new route restored."""

    async def main() -> None:
        async with Rig(flavour, tmp_path) as rig:
            figures, new = await edit_before_the_conflict(rig)
            assert len(new.items) == len(rig.operator.items)
            assert figures.los_s == 0.0 and figures.min_ratio >= 1.1, figures
            assert rig.avoidances() and flown_on(rig, new), rig.log.having("upload")
            assert rig.holds(new) and not restored_old(rig), rig.log.having("upload")
            assert len(rig.ap.uploads) == 2  # one avoidance, one restore
            assert "DAA: new operator mission adopted" not in rig.gcs.texts()  # not avoiding

    run(main())


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_a_new_mission_mid_avoidance_becomes_the_operators_and_is_avoided_against(
    tmp_path: Path, flavour: Flavour
) -> None:
    """Item 14: a mission uploaded over the avoidance is the operator's from then on;
    the ground station is told; the intruder is avoided on the new route; the new
    mission, not the old, comes back when clear."""

    async def main() -> None:
        async with Rig(flavour, tmp_path) as rig:
            figures, new = await edit_mid_avoidance(rig)
            assert "DAA: new operator mission adopted" in rig.gcs.texts(), rig.gcs.texts()
            assert figures.los_s == 0.0 and figures.min_ratio >= 1.1, figures
            after = rig.avoidances()[1:]
            assert after and all(
                missions_match(Mission.of([u.mission.items[-1]]), Mission.of([new.items[-1]]))
                for u in after
            ), rig.log.having("upload")
            assert rig.holds(new) and not restored_old(rig), rig.log.having("upload")
            assert rig.t < CPA_S + 60.0

    run(main())
