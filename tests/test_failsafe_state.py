"""Issue 10, the daemon's own files, end to end (items 3, 4, 5 and 11): the real daemon
flies the head-on against the simulated autopilot (real pymavlink bytes, real MAVSDK,
127.0.0.1) while its state file is made hostile or damaged under it, its state
directory cannot be written, or its config is a YAML bomb.

What the pilot sees: the avoidance stays on the autopilot across every crash and is
resumed (never adopted as the operator's mission), the ground station is told, the
operator's mission comes back once the traffic has passed, and the intruder is avoided;
a daemon that cannot save says so before it would have to act, and flies nothing."""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from failsafe import CPA_S, Figures, Rig, run
from test_statefile_roundtrip import HOSTILE

from sepassured.model.missions import Flavour
from sepassured.reconcile import missions_match
from sepassured.statefile import StateFile


def _hostile(what: str) -> Callable[[bytes], bytes | None]:
    return lambda raw: HOSTILE[what].encode()


DAMAGE: dict[str, Callable[[bytes], bytes | None]] = {
    # what a crash mid-write, a bad SD card or a careless operator leaves (None: deleted)
    "truncated": lambda raw: raw[: len(raw) // 2],
    "garbled": lambda raw: bytes(b ^ 0x5A for b in raw),
    "empty": lambda raw: b"",
    "deleted": lambda raw: None,
    # issue 10 item 3's hostile files (they stopped the daemon for good)
    **{w: _hostile(w) for w in ("a 10^400 integer", "a 5,001-digit integer",
                                "100,000 nested brackets")},
}  # fmt: skip


async def crash_with_damaged_state(rig: Rig) -> Figures:
    """A crash mid-avoidance, the state file damaged (each way in turn) before the
    restart, seven times during one avoidance."""
    await rig.start_daemon()
    rig.start_traffic()
    await rig.until(rig.avoidances, 60.0, "avoidance upload")
    avoidance = rig.avoidances()[0].mission
    state = StateFile.in_dir(rig.state_dir)
    restart_s: list[float] = []
    for what, damage in DAMAGE.items():
        # the previous daemon's 'avoidance resumed' can be heard in the very step of the
        # autopilot's clock that this restart starts in: only what is heard after counts
        mark = rig.gcs.mark()
        await rig.crash_daemon()
        assert rig.holds(avoidance), f"{what}: the crash changed the autopilot's mission"
        raw = state.path.read_bytes() if state.path.exists() else b""
        damaged = damage(raw)
        if damaged is None:
            state.path.unlink(missing_ok=True)
        else:
            state.path.write_bytes(damaged)
        t = rig.ap.time_s
        daemon = await rig.start_daemon()
        resumed = await rig.told("avoidance resumed", 30.0, after=mark)
        restart_s.append(resumed - t)
        g = daemon.guardian
        assert g is not None and daemon.operator_mission is not None
        # recognised as ours: the operator's mission is the operator's, the avoidance flown
        assert missions_match(daemon.operator_mission, rig.operator), what
        assert g.avoiding and g.avoidance is not None, what
        assert missions_match(g.avoidance.mission, avoidance), what
        assert rig.holds(avoidance), what
        if damaged:  # kept for inspection, not overwritten
            kept = [
                p for p in rig.state_dir.iterdir() if p.name.startswith(f"{state.path.name}.bad-")
            ]
            assert any(p.read_bytes() == damaged for p in kept), what
        # the state file describes the truth again
        saved = state.load()
        assert saved is not None and saved.uploaded is not None, what
        assert missions_match(saved.operator, rig.operator), what
        assert missions_match(saved.uploaded, avoidance), what
    assert rig.t < CPA_S - 10.0, "the restarts took too long to be mid-avoidance"
    score = await rig.fly_encounter()
    return rig.figures(
        "crash mid-avoidance, state file damaged 7 ways",
        score,
        restart_to_resumed_s=f"{min(restart_s):.1f}-{max(restart_s):.1f}",
    )


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_a_crash_mid_avoidance_resumes_it_whatever_became_of_the_state_file(
    tmp_path: Path, flavour: Flavour
) -> None:
    """Items 3 and 4: truncated, garbled, empty, deleted, and the three hostile files
    that stopped the daemon for good: each time it starts, recognises its avoidance by
    the journal, resumes it, tells the ground station, and restores once, when clear."""

    async def main() -> None:
        async with Rig(flavour, tmp_path) as rig:
            figures = await crash_with_damaged_state(rig)
            # the autopilot held the avoidance until the traffic had passed, then the
            # operator's mission, which was never uploaded before that
            sent = [u.items for u in rig.ap.uploads]
            assert len(sent) == 2, f"{len(sent)} uploads: {rig.log.having('upload')}"
            assert rig.holds(rig.operator)
            assert len(rig.restores()) == 1
            assert rig.gcs.texts().count("DAA: avoidance resumed") == len(DAMAGE)
            assert "DAA: new operator mission adopted" not in rig.gcs.texts()
            assert figures.los_s == 0.0 and figures.min_ratio >= 1.1, figures

    run(main())


async def unwritable_state_directory(rig: Rig) -> Figures:
    """The daemon started on a state directory that cannot be written (check-config
    refuses it): it says so and stays advisory through a head-on."""
    await rig.start_daemon()
    rig.start_traffic()
    await rig.fly_until(CPA_S + 20.0)
    score = rig.score()
    assert rig.daemon is not None
    return rig.figures(
        "unwritable state directory",
        score,
        state_save_failed=rig.daemon.counters["state_save_failed"],
    )


def locked_dir(tmp_path: Path) -> Path:
    """A directory that cannot take a new file (root writes anywhere but sysfs)."""
    if os.geteuid() == 0:
        return Path("/sys")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    return locked


def test_an_unwritable_state_directory_fails_check_config_and_keeps_the_daemon_advisory(
    tmp_path: Path,
) -> None:
    """Item 11: check-config said ok, and the daemon kept uploading avoidances that a
    crash would have lost the operator's mission under."""
    locked = locked_dir(tmp_path)
    conf = tmp_path / "sepassured.yaml"
    conf.write_text(f"service: {{state_dir: '{locked}'}}\n")
    proc = subprocess.run(
        [sys.executable, "-m", "sepassured", "check-config", str(conf)],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith(f"sepassured check-config: {conf}: service.state_dir: cannot")

    async def main() -> None:
        async with Rig("px4", locked) as rig:
            figures = await unwritable_state_directory(rig)
            said = rig.gcs.first("state not saved, advisory only")
            conflict = rig.gcs.first("DAA: conflict")
            assert said is not None and conflict is not None and said <= conflict
            assert rig.ap.uploads == ()  # nothing was flown that a crash could lose
            assert rig.holds(rig.operator)
            assert not any(t.startswith("DAA: avoiding") for t in rig.gcs.texts())
            assert "DAA: advisory: would avoid" in rig.gcs.texts()
            assert figures.los_s > 0.0  # not avoided: the pilot was told it would not be

    run(main())


async def deep_yaml_config(rig: Rig) -> Figures:
    """``sepassured run`` with a 5,000-level YAML config, aimed at the flying autopilot."""
    assert rig.daemon_ports is not None
    conf = rig.state_dir / "deep.yaml"
    conf.write_text(
        f"mavlink: {{url: 'udpin:127.0.0.1:{rig.daemon_ports[0]}'}}\n"
        "planner: " + "[" * 5000 + "]" * 5000 + "\n"
    )
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "sepassured", "run", "--config", str(conf),
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE,
    )  # fmt: skip
    out, err = await proc.communicate()
    assert out == b""
    lines = err.decode().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, err[-500:]
    assert lines[0].startswith(f"sepassured run: {conf}: not valid YAML: line "), lines
    return rig.figures("deep YAML config (5,000 levels)", exit=proc.returncode)


def test_a_deep_yaml_config_is_one_line_exit_2_and_touches_nothing(tmp_path: Path) -> None:
    """Item 5, while the autopilot flies: the daemon refuses its config before it opens
    a socket (check-config and the other depths: tests/test_config_cli.py)."""

    async def main() -> None:
        async with Rig("ardupilot", tmp_path) as rig:
            figures = await deep_yaml_config(rig)
            assert rig.ap.uploads == () and rig.holds(rig.operator)
            assert rig.ap.counters["downloads"] == 0
            assert figures.gcs_texts == 0

    run(main(), 1.0)
