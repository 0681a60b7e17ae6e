"""Run the evaluation inside a network namespace of its own, so that no two runs (nor a
SITL someone else started) hear each other on 127.0.0.1: two SITLs on shared loopback
ports cross-talk.

``run_inside(argv, name)`` makes the namespace (``ip netns add``, loopback up), runs
``argv`` in it with :data:`MARKER` set to the name (so the program knows it is inside),
passes SIGTERM and SIGINT on, and on every way out ends whatever is still running in the
namespace (``ip netns pids``: SIGTERM, then SIGKILL) and deletes it. Making namespaces
needs root (CAP_SYS_ADMIN).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import time
from collections.abc import Sequence
from types import FrameType

from sepassured.errors import SitlError

MARKER = "SEPASSURED_SITLEVAL_NETNS"
"""Set to the namespace's name in the program run inside it."""
GRACE_S = 5.0
"""Leftover processes get this long after SIGTERM before SIGKILL."""


def inside() -> str | None:
    """The namespace this process was started in by :func:`run_inside`, if any."""
    return os.environ.get(MARKER) or None


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    r = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)
    if check and r.returncode != 0:
        raise SitlError(f"ip {' '.join(args)}: {r.stderr.strip() or f'exit {r.returncode}'}")
    return r


def _pids(name: str) -> list[int]:
    r = _ip("netns", "pids", name, check=False)
    return [int(p) for p in r.stdout.split() if p.isdigit()]


def _end_all(name: str) -> None:
    pids = _pids(name)
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGTERM)
    deadline = time.monotonic() + GRACE_S
    while pids and time.monotonic() < deadline:
        time.sleep(0.1)
        pids = _pids(name)
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


def run_inside(argv: Sequence[str], name: str) -> int:
    """``argv``'s exit code, run in a new namespace ``name`` (SitlError when it cannot
    be made: not root, no ``ip``, the name taken)."""
    if shutil.which("ip") is None:
        raise SitlError("network namespaces need the 'ip' command (iproute2); or use --no-netns")
    if os.geteuid() != 0:
        raise SitlError(
            "network namespaces need root (ip netns add): run as root, or use --no-netns on a "
            "machine where nothing else uses UDP 14550-14693"
        )
    _ip("netns", "add", name)
    try:
        _ip("netns", "exec", name, "ip", "link", "set", "lo", "up")
        child = subprocess.Popen(
            ["ip", "netns", "exec", name, *argv], env={**os.environ, MARKER: name}
        )

        def forward(signum: int, _frame: FrameType | None) -> None:
            with contextlib.suppress(ProcessLookupError):
                child.send_signal(signum)

        old = {s: signal.signal(s, forward) for s in (signal.SIGTERM, signal.SIGINT)}
        try:
            return child.wait()
        finally:
            for s, handler in old.items():
                signal.signal(s, handler)
            if child.poll() is None:
                child.terminate()
                with contextlib.suppress(subprocess.TimeoutExpired):
                    child.wait(timeout=60)
    finally:
        _end_all(name)
        _ip("netns", "del", name, check=False)
