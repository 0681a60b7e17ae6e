"""The evaluation's child processes: a process group stopped whole, a log line waited
for, a JSON log read as it grows (half-written lines left for later)."""

from __future__ import annotations

import asyncio
import os
import sys
import time
from pathlib import Path

import pytest

from sepassured.errors import SitlError
from sepassured.sitleval import processes
from sepassured.sitleval.processes import JsonLog, run_command, spawn, stop, wait_log


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_a_process_group_is_stopped_whole(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A child that ignores SIGTERM and has a grandchild: both end (SIGKILL after the
    grace), and the wait for a line ends when the line shows."""
    script = tmp_path / "child.sh"
    script.write_text("trap '' TERM\nsleep 300 &\necho $! > grandchild\necho ready\nwait\n")

    async def main() -> None:
        proc = spawn(tmp_path, "child", ["bash", str(script)], tmp_path, {})
        await wait_log(proc, "ready", 10)
        grandchild = int((tmp_path / "grandchild").read_text())
        assert _alive(grandchild)
        monkeypatch.setattr(processes, "STOP_TIMEOUT_S", 0.5)
        assert await stop(proc) != 0
        deadline = time.monotonic() + 5
        while _alive(grandchild) and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        assert not _alive(grandchild)

    asyncio.run(main())


def test_waiting_for_a_line_of_a_process_that_exits_says_so(tmp_path: Path) -> None:
    async def main() -> None:
        proc = spawn(tmp_path, "quick", [sys.executable, "-c", "print('bye')"], tmp_path, {})
        with pytest.raises(SitlError, match="exited"):
            await wait_log(proc, "never", 10)
        await stop(proc)
        assert (tmp_path / "quick.log").read_text() == "bye\n"
        assert await run_command(("false",), tmp_path, tmp_path / "cmd.log") == 1
        assert (tmp_path / "cmd.log").read_text() == "+ false\n"

    asyncio.run(main())


@pytest.mark.fast
def test_json_log_reads_complete_lines_as_they_come(tmp_path: Path) -> None:
    path = tmp_path / "daemon.log"
    log = JsonLog(path)
    log.read()  # no file yet
    path.write_text('{"msg": "one"}\nnot json\n{"msg": "tw')
    log.read()
    assert [ln["msg"] for ln in log.lines] == ["one"]
    with path.open("a") as f:
        f.write('o"}\n[1, 2]\n')
    log.read()
    assert [ln["msg"] for ln in log.lines] == ["one", "two"]
