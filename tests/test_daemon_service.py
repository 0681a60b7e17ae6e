"""The daemon's life as a service, in virtual time: sd_notify READY / STATUS / WATCHDOG /
STOPPING on a real unix datagram socket (and no watchdog pings once the replan loop
hangs), STATUSTEXT rate limiting, the fallback command on both flavours, and the
periodic dropped-report counters."""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import socket
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from test_daemon_virtual import (
    HEAD_ON,
    FakeAutopilot,
    Intruder,
    Run,
    make_config,
    operator_mission,
    run_daemon,
)

from sepassured.config import Config
from sepassured.daemon import Daemon
from sepassured.model.events import LinkState, StatusText
from sepassured.model.missions import Flavour
from sepassured.notify import Notifier
from sepassured.statefile import StateFile
from sepassured.testing import FakeMissionUploader, ScriptedLink, VirtualTimeLoop, inline_offload

NO_ROOM = {"floor_msl": "495 m", "ceiling_msl": "505 m", "corridor_half_width": "20 m"}


class HangingOffload:
    """Runs the guardian inline for ``good`` ticks, then never returns (a stuck planner)."""

    def __init__(self, good: int) -> None:
        self.good = good
        self.calls = 0

    async def __call__(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Any:
        self.calls += 1
        if self.calls > self.good:
            await asyncio.Event().wait()
        return fn(*args, **kwargs)


def _run_notified(
    tmp_path: Path, config: Config, seconds: float, offload: Any
) -> tuple[list[tuple[float, str]], Daemon]:
    path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.setblocking(False)
    got: list[tuple[float, str]] = []

    async def main() -> Daemon:
        loop = asyncio.get_running_loop()
        link = ScriptedLink()
        up = FakeMissionUploader("ardupilot", operator_mission(), current_index=1)
        ap = FakeAutopilot(link, up)
        daemon = Daemon(
            config,
            link=link,
            uploader=up,
            notifier=Notifier(path, watchdog_interval_s=2.0),
            state_file=StateFile.in_dir(config.service.state_dir),
            offload=offload,
        )

        async def collect() -> None:
            while True:
                with contextlib.suppress(BlockingIOError):
                    while True:
                        got.append((loop.time(), sock.recv(4096).decode()))
                await asyncio.sleep(0.1)

        tasks = [asyncio.create_task(c) for c in (ap.run(), collect())]
        run = asyncio.create_task(daemon.run())
        await asyncio.sleep(seconds)
        daemon.stop("test over")
        await asyncio.wait_for(run, 60.0)
        await asyncio.sleep(0.2)
        for t in tasks:
            t.cancel()
        return daemon

    try:
        with asyncio.Runner(loop_factory=VirtualTimeLoop) as runner:
            daemon = runner.run(main())
    finally:
        sock.close()
    return got, daemon


@pytest.mark.fast
def test_ready_status_watchdog_stopping(tmp_path: Path) -> None:
    got, _daemon = _run_notified(tmp_path, make_config(tmp_path), 20.0, inline_offload)
    msgs = [m for _, m in got]
    ready = [i for i, m in enumerate(msgs) if m.startswith("READY=1")]
    assert len(ready) == 1
    assert "STATUS=link connected" in msgs[ready[0]] and "mission 3 items" in msgs[ready[0]]
    pings = [t for t, m in got if m == "WATCHDOG=1"]
    assert len(pings) >= 15  # every second (half of WATCHDOG_USEC = 2 s)
    assert all(b - a <= 1.01 for a, b in itertools.pairwise(pings))
    assert msgs.index("WATCHDOG=1") > ready[0]  # only after READY
    assert msgs[-1].startswith("STOPPING=1\nSTATUS=stopping: test over")
    assert any(m.startswith("STATUS=") and "armed AUTO" in m for m in msgs)


@pytest.mark.fast
def test_a_hung_replan_loop_stops_the_watchdog_pings(tmp_path: Path) -> None:
    hang = HangingOffload(good=8)
    got, daemon = _run_notified(tmp_path, make_config(tmp_path), 70.0, hang)
    pings = [t for t, m in got if m == "WATCHDOG=1"]
    hung_at = daemon.history[-1].time_s + 1.0  # the tick after the last one recorded
    assert len(daemon.history) == 8
    # Pings go on while the tick may still finish (MAX_TICK_S = 30 s), then stop, and
    # systemd (WatchdogSec) would restart the service.
    assert pings[-1] == pytest.approx(hung_at + 30.0, abs=1.5)
    assert pings[-1] < got[-1][0] - 20.0


def test_statustext_is_rate_limited_most_severe_first(tmp_path: Path) -> None:
    async def script(r: Run) -> None:
        await asyncio.sleep(15.0)

    cfg = make_config(tmp_path, planner=NO_ROOM, guardian={"statustext_min_interval_s": 3.0})
    r = run_daemon(cfg, script, intruders=(HEAD_ON,))
    sent = [(t, e) for t, e in r.link.sent if isinstance(e, StatusText)]
    # One tick raised three alerts: they go out 3 s apart, the most severe first.
    assert [(e.severity, e.text) for _, e in sent[:3]] == [
        (1, "DAA: fallback LOITER"),
        (2, "DAA: no safe avoidance path"),
        (4, sent[2][1].text),
    ]
    assert sent[2][1].text.startswith("DAA: conflict")
    times = [t for t, _ in sent]
    assert all(b - a >= 3.0 - 1e-9 for a, b in itertools.pairwise(times))


@pytest.mark.parametrize(
    ("flavour", "fallback", "command"),
    [
        ("px4", "loiter", (176, (1.0, 4.0, 3.0))),  # AUTO.LOITER
        ("ardupilot", "rtl", (20, (0.0, 0.0, 0.0))),
        ("px4", "rtl", (20, (0.0, 0.0, 0.0))),
    ],
)
def test_fallback_command_per_flavour(
    tmp_path: Path, flavour: Flavour, fallback: str, command: tuple[int, tuple[float, ...]]
) -> None:
    async def script(r: Run) -> None:
        await asyncio.sleep(10.0)

    cfg = make_config(tmp_path, planner=NO_ROOM, guardian={"fallback": fallback})
    up = FakeMissionUploader(flavour, operator_mission(), current_index=1)
    r = run_daemon(cfg, script, uploader=up, intruders=(HEAD_ON,))
    assert r.ap.commands == [command]
    assert [(c.action, c.result.ok) for c in r.daemon.commands_sent] == [(fallback, True)]
    assert r.ap.mode == ("rtl" if fallback == "rtl" else "loiter")


def test_unanswered_fallback_is_retried_and_reported(tmp_path: Path) -> None:
    async def script(r: Run) -> None:
        r.link.on_send_bytes = lambda raw: None  # the autopilot never answers
        await asyncio.sleep(20.0)

    r = run_daemon(make_config(tmp_path, planner=NO_ROOM), script, intruders=(HEAD_ON,))
    assert len(r.link.sent_bytes) == 3  # FALLBACK_ATTEMPTS COMMAND_LONGs
    assert [(c.result.ok, c.result.detail) for c in r.daemon.commands_sent] == [
        (False, "no COMMAND_ACK")
    ]
    texts = [e.text for _, e in r.link.sent if isinstance(e, StatusText)]
    assert "DAA: loiter command failed" in texts


@pytest.mark.fast
def test_dropped_reports_are_counted_and_logged_periodically(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    own = Intruder(north_m=3000.0, east_m=3000.0, icao=0xA1B2C3)

    async def script(r: Run) -> None:
        for _ in range(4):
            r.link.count_drop("bad_crc")
        await asyncio.sleep(65.0)

    caplog.set_level(logging.INFO, logger="sepassured.daemon")
    cfg = make_config(tmp_path, traffic={"own_icao": ["A1B2C3"]})
    r = run_daemon(cfg, script, intruders=(own,))
    drops = r.daemon.drop_counters()
    assert drops["link.bad_crc"] == 4 and drops["traffic.own_aircraft"] >= 60
    lines = [rec.getMessage() for rec in caplog.records if "dropped reports" in rec.getMessage()]
    assert len(lines) == 1 and "link.bad_crc=4" in lines[0]
    assert "traffic.own_aircraft=" in lines[0]
    fields = next(rec for rec in caplog.records if "dropped reports" in rec.getMessage())
    assert vars(fields)["fields"]["event"] == "counters"  # logging keeps extra= as attributes


class FailingOffload:
    """The guardian raises on ticks ``bad`` (a bug in the planner), works otherwise."""

    def __init__(self, bad: range) -> None:
        self.bad = bad
        self.calls = 0

    async def __call__(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Any:
        self.calls += 1
        if self.calls in self.bad:
            raise ValueError("planner bug")
        return fn(*args, **kwargs)


@pytest.mark.fast
def test_a_failing_tick_is_counted_and_guarding_goes_on(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    config = make_config(tmp_path)
    offload = FailingOffload(range(3, 9))

    async def main() -> Daemon:
        link = ScriptedLink()
        up = FakeMissionUploader("ardupilot", operator_mission(), current_index=1)
        ap = FakeAutopilot(link, up, intruders=(HEAD_ON,))
        daemon = Daemon(config, link=link, uploader=up, notifier=Notifier(None),
                        state_file=StateFile.in_dir(config.service.state_dir),
                        offload=offload)  # fmt: skip
        fly = asyncio.create_task(ap.run())
        run = asyncio.create_task(daemon.run())
        await asyncio.sleep(20.0)
        daemon.stop()
        await run
        fly.cancel()
        return daemon

    with asyncio.Runner(loop_factory=VirtualTimeLoop) as runner:
        daemon = runner.run(main())
    assert daemon.counters["tick_error"] == 6
    assert [u.action for u in daemon.uploads if u.ok][:1] == ["upload"]  # after the errors
    logged = [r for r in caplog.records if r.getMessage().startswith("replan tick failed")]
    assert 1 <= len(logged) <= 2 and logged[0].exc_info is not None


@pytest.mark.fast
def test_a_crashed_task_still_decides_what_to_leave_then_fails(tmp_path: Path) -> None:
    """A bug ends a task mid-avoidance with the intruder still closing: the avoidance stays
    on the autopilot (its route is the safe one) and the daemon fails for systemd."""
    config = make_config(tmp_path)

    class CrashingLink(ScriptedLink):
        async def run(self) -> None:
            self.set_state(LinkState.CONNECTED)
            await asyncio.sleep(15.0)
            raise RuntimeError("link bug")

    async def main() -> tuple[FakeMissionUploader, Daemon]:
        link = CrashingLink()
        up = FakeMissionUploader("ardupilot", operator_mission(), current_index=1)
        ap = FakeAutopilot(link, up, intruders=(HEAD_ON,))
        daemon = Daemon(config, link=link, uploader=up, notifier=Notifier(None),
                        state_file=StateFile.in_dir(config.service.state_dir),
                        offload=inline_offload)  # fmt: skip
        fly = asyncio.create_task(ap.run())
        with pytest.raises(ExceptionGroup) as info:
            await daemon.run()
        fly.cancel()
        assert isinstance(info.value.exceptions[0], RuntimeError)
        return up, daemon

    with asyncio.Runner(loop_factory=VirtualTimeLoop) as runner:
        up, daemon = runner.run(main())
    assert [u.action for u in daemon.uploads if u.ok] == ["upload"]
    assert up.mission == daemon.uploads[0].mission
