"""sd_notify against real unix datagram sockets, as systemd's manager listens on them."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import shutil
import socket
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from sepassured.notify import (
    MAX_STATUS_CHARS,
    Notifier,
    socket_address,
    watchdog_interval_s,
)

linux_only = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="abstract unix sockets are Linux-only"
)


@pytest.fixture
def path_listener(tmp_path: Path) -> Iterator[tuple[str, socket.socket]]:
    path = str(tmp_path / "notify")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(2.0)
    yield path, sock
    sock.close()


@pytest.fixture
def abstract_listener() -> Iterator[tuple[str, socket.socket]]:
    name = f"sepassured-test-{uuid.uuid4().hex}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(b"\0" + name.encode())
    sock.settimeout(2.0)
    yield "@" + name, sock
    sock.close()


@pytest.mark.fast
def test_ready_status_watchdog_stopping_arrive_as_datagrams(
    path_listener: tuple[str, socket.socket],
) -> None:
    address, listener = path_listener
    with Notifier.from_environ({"NOTIFY_SOCKET": address}) as notifier:
        assert notifier.enabled
        assert notifier.ready("tracking 0 aircraft")
        assert notifier.watchdog()
        assert notifier.status("replanning: 2 conflicts")
        assert notifier.stopping()
        assert notifier.extend_timeout(2.5)
    got = [listener.recv(4096) for _ in range(5)]
    assert got == [
        b"READY=1\nSTATUS=tracking 0 aircraft",
        b"WATCHDOG=1",
        b"STATUS=replanning: 2 conflicts",
        b"STOPPING=1",
        b"EXTEND_TIMEOUT_USEC=2500000",
    ]


@pytest.mark.fast
@linux_only
def test_abstract_namespace_socket(abstract_listener: tuple[str, socket.socket]) -> None:
    address, listener = abstract_listener
    notifier = Notifier(address)
    assert notifier.ready()
    assert notifier.watchdog()
    assert listener.recv(4096) == b"READY=1"
    assert listener.recv(4096) == b"WATCHDOG=1"
    notifier.close()


@pytest.mark.fast
def test_sender_is_this_process(path_listener: tuple[str, socket.socket]) -> None:
    """systemd attributes a message by the sender's credentials (NotifyAccess=main)."""
    address, listener = path_listener
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_PASSCRED, 1)
    notifier = Notifier(address)
    assert notifier.watchdog()
    data, ancdata, _flags, _addr = listener.recvmsg(4096, socket.CMSG_SPACE(12))
    assert data == b"WATCHDOG=1"
    creds = [d for level, kind, d in ancdata if kind == socket.SCM_CREDENTIALS]
    assert creds, "kernel attached no credentials"
    pid = int.from_bytes(creds[0][:4], sys.byteorder)
    assert pid == os.getpid()
    notifier.close()


@pytest.mark.fast
def test_status_is_one_bounded_line(path_listener: tuple[str, socket.socket]) -> None:
    address, listener = path_listener
    notifier = Notifier(address)
    assert notifier.status("line one\nREADY=1\n  line two")
    assert listener.recv(4096) == b"STATUS=line one READY=1 line two"
    assert notifier.status("x" * 5000)
    data = listener.recv(8192)
    assert len(data) == len("STATUS=") + MAX_STATUS_CHARS
    assert data.endswith(b"...")
    notifier.close()


@pytest.mark.fast
def test_unset_notify_socket_is_a_noop() -> None:
    notifier = Notifier.from_environ({})
    assert not notifier.enabled
    assert notifier.watchdog_interval_s is None
    assert not notifier.ready()
    assert not notifier.watchdog()
    assert not notifier.status("x")
    assert not notifier.stopping()
    notifier.close()


@pytest.mark.fast
def test_empty_notify_socket_is_a_noop() -> None:
    assert not Notifier.from_environ({"NOTIFY_SOCKET": ""}).ready()


@pytest.mark.fast
def test_unsupported_address_disables_with_a_warning(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.WARNING, logger="sepassured.notify"):
        notifier = Notifier("vsock:2:1234")
    assert not notifier.enabled
    assert not notifier.ready()
    assert "absolute path or @abstract-name" in caplog.text


@pytest.mark.fast
def test_missing_socket_returns_false_and_warns_once(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    notifier = Notifier(str(tmp_path / "gone"))
    with caplog.at_level(logging.WARNING, logger="sepassured.notify"):
        assert not notifier.watchdog()
        assert not notifier.watchdog()
    assert len(caplog.records) == 1
    assert "sd_notify" in caplog.text
    notifier.close()


@pytest.mark.fast
def test_full_socket_never_blocks(tmp_path: Path) -> None:
    """A manager that stops reading must not hang the event loop."""
    path = str(tmp_path / "full")
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    listener.bind(path)
    notifier = Notifier(path)
    results = [notifier.status("s" * 200) for _ in range(5000)]
    assert results[0] is True
    assert False in results  # the queue filled up; the call returned instead of blocking
    listener.close()
    notifier.close()


@pytest.mark.fast
def test_unset_removes_the_variables(path_listener: tuple[str, socket.socket]) -> None:
    address, listener = path_listener
    env = {"NOTIFY_SOCKET": address, "WATCHDOG_USEC": "4000000", "KEEP": "1"}
    notifier = Notifier.from_environ(env, unset=True)
    assert env == {"KEEP": "1"}
    assert notifier.watchdog_interval_s == 4.0
    assert notifier.ready()
    assert listener.recv(4096) == b"READY=1"
    notifier.close()


@pytest.mark.fast
def test_socket_address_forms() -> None:
    assert socket_address("/run/systemd/notify") == "/run/systemd/notify"
    assert socket_address("@abc") == b"\0abc"
    for bad in ("@", "relative/path", "vsock:1:2"):
        with pytest.raises(ValueError, match="NOTIFY_SOCKET"):
            socket_address(bad)


@pytest.mark.fast
@pytest.mark.parametrize(
    ("env", "expected"),
    [
        ({}, None),
        ({"WATCHDOG_USEC": "10000000"}, 10.0),
        ({"WATCHDOG_USEC": "500000", "WATCHDOG_PID": "4242"}, 0.5),
        ({"WATCHDOG_USEC": "500000", "WATCHDOG_PID": "999"}, None),
        ({"WATCHDOG_USEC": "0"}, None),
        ({"WATCHDOG_USEC": "-5"}, None),
        ({"WATCHDOG_USEC": "ten"}, None),
        ({"WATCHDOG_USEC": ""}, None),
        ({"WATCHDOG_USEC": "100", "WATCHDOG_PID": "x"}, None),
    ],
)
def test_watchdog_usec_parsing(env: dict[str, str], expected: float | None) -> None:
    assert watchdog_interval_s(env, pid=4242) == expected


@pytest.mark.fast
def test_watchdog_pid_defaults_to_this_process() -> None:
    env = {"WATCHDOG_USEC": "3000000", "WATCHDOG_PID": str(os.getpid())}
    assert watchdog_interval_s(env) == 3.0
    notifier = Notifier.from_environ(env)
    assert notifier.watchdog_ping_interval_s == 1.5


def test_run_watchdog_pings_while_healthy(path_listener: tuple[str, socket.socket]) -> None:
    address, listener = path_listener
    env = {"NOTIFY_SOCKET": address, "WATCHDOG_USEC": "40000"}  # ping every 20 ms
    notifier = Notifier.from_environ(env)
    healthy = True
    seen: dict[str, list[bytes]] = {}

    async def scenario() -> None:
        nonlocal healthy
        task = asyncio.create_task(notifier.run_watchdog(lambda: healthy))
        await asyncio.sleep(0.3)
        seen["healthy"] = drain(listener)
        healthy = False
        await asyncio.sleep(0.05)  # a ping already sent may still be queued
        drain(listener)
        await asyncio.sleep(0.3)
        seen["unhealthy"] = drain(listener)
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task

    asyncio.run(scenario())
    # ~15 pings in 0.3 s; at least 3 even on a loaded machine
    assert len(seen["healthy"]) >= 3
    assert set(seen["healthy"]) == {b"WATCHDOG=1"}
    assert seen["unhealthy"] == []
    notifier.close()


def drain(sock: socket.socket) -> list[bytes]:
    out = []
    sock.setblocking(False)
    try:
        while True:
            out.append(sock.recv(4096))
    except BlockingIOError:
        pass
    finally:
        sock.setblocking(True)
        sock.settimeout(2.0)
    return out


@pytest.mark.fast
def test_run_watchdog_returns_without_a_watchdog() -> None:
    asyncio.run(asyncio.wait_for(Notifier("@x").run_watchdog(), timeout=1.0))
    asyncio.run(asyncio.wait_for(Notifier(None, watchdog_interval_s=1.0).run_watchdog(), 1.0))


@pytest.mark.fast
@linux_only
@pytest.mark.skipif(shutil.which("systemd-notify") is None, reason="systemd-notify not installed")
def test_same_datagram_as_systemd_notify(abstract_listener: tuple[str, socket.socket]) -> None:
    """systemd's own client, given the same '@' address, sends what we send."""
    address, listener = abstract_listener
    subprocess.run(
        ["systemd-notify", "--no-block", "--ready", "--status=tracking 3 aircraft"],
        env={**os.environ, "NOTIFY_SOCKET": address},
        capture_output=True, timeout=30, check=False,
    )  # fmt: skip
    reference = listener.recv(4096)
    drain(listener)  # a BARRIER=1 too, from versions that wait for the manager
    notifier = Notifier(address)
    assert notifier.ready("tracking 3 aircraft")
    assert listener.recv(4096) == reference == b"READY=1\nSTATUS=tracking 3 aircraft"
    notifier.close()
