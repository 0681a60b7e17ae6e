"""The evaluation's child processes (the SITL, the daemon, PX4's client commands): each
started in a process group of its own with its output in a log file of the run, waited
for by a line in that log, and stopped as a group (SIGTERM, then SIGKILL); and the
daemon's JSON log read as it grows.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from sepassured.errors import SitlError

STOP_TIMEOUT_S = 30.0
"""SIGTERM to a process, then this long before SIGKILL (the daemon may restore on exit)."""
COMMAND_TIMEOUT_S = 30.0
"""A PX4 client command answers in well under a second."""
POLL_S = 0.5


@dataclass
class Proc:
    """One child: its name, the process, its log file."""

    name: str
    popen: subprocess.Popen[bytes]
    log: IO[bytes]

    @property
    def log_path(self) -> Path:
        return Path(self.log.name)


def spawn(run_dir: Path, name: str, argv: list[str], cwd: Path, env: dict[str, str]) -> Proc:
    """Start ``argv`` in ``cwd`` with ``env`` added, output to ``run_dir/NAME.log``."""
    log = (run_dir / f"{name}.log").open("wb")
    try:
        popen = subprocess.Popen(
            argv,
            cwd=cwd,
            env={**os.environ, **env},
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # its own process group: stopped with its children
        )
    except OSError as exc:
        log.close()
        raise SitlError(f"cannot start {argv[0]}: {exc}") from exc
    return Proc(name=name, popen=popen, log=log)


async def wait_log(proc: Proc, line: str, timeout_s: float) -> None:
    """Until ``line`` shows in the process's log (SitlError if it exits or times out)."""
    deadline = time.monotonic() + timeout_s
    while line.encode() not in proc.log_path.read_bytes():
        code = proc.popen.poll()
        if code is not None:
            raise SitlError(f"{proc.name} exited (code {code}); see {proc.log_path}")
        if time.monotonic() > deadline:
            raise SitlError(f"{proc.name}: no {line!r} in {proc.log_path} within {timeout_s:g} s")
        await asyncio.sleep(POLL_S)


async def stop(proc: Proc) -> int:
    """SIGTERM the process group, SIGKILL what is left after STOP_TIMEOUT_S; the exit code."""
    if proc.popen.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.popen.pid, signal.SIGTERM)
        deadline = time.monotonic() + STOP_TIMEOUT_S
        while proc.popen.poll() is None and time.monotonic() < deadline:
            await asyncio.sleep(0.2)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.popen.pid, signal.SIGKILL)  # whatever of its group is left
    code = proc.popen.wait()
    proc.log.close()
    return code


async def run_command(argv: tuple[str, ...], cwd: Path, log_path: Path) -> int:
    """Run one short command to its end, appending its output to ``log_path``."""
    with log_path.open("ab") as log:
        log.write(("+ " + " ".join(argv) + "\n").encode())
        log.flush()
        proc = await asyncio.create_subprocess_exec(
            *argv, cwd=cwd, stdout=log, stderr=log, stdin=subprocess.DEVNULL
        )
        try:
            async with asyncio.timeout(COMMAND_TIMEOUT_S):
                return await proc.wait()
        except TimeoutError:
            proc.kill()
            raise SitlError(f"{' '.join(argv[:4])}: no answer in {COMMAND_TIMEOUT_S:g} s") from None


@dataclass
class JsonLog:
    """A JSON-lines log file read as it grows: ``read()`` adds the complete new lines."""

    path: Path
    lines: list[dict[str, Any]] = field(default_factory=list)
    _pos: int = 0

    def read(self) -> None:
        if not self.path.exists():
            return
        with self.path.open("rb") as f:
            f.seek(self._pos)
            data = f.read()
        end = data.rfind(b"\n") + 1
        self._pos += end
        for raw in data[:end].splitlines():
            with contextlib.suppress(ValueError):
                line = json.loads(raw)
                if isinstance(line, dict):
                    self.lines.append(line)
