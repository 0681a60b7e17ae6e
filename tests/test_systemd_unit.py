"""systemd/sepassured.service: the directives the daemon relies on, and systemd's own
checks (``systemd-analyze verify`` and ``security``) where the tool is installed."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from sepassured.config import DEFAULT_CONFIG_PATH, default_config

UNIT = Path(__file__).resolve().parents[1] / "systemd" / "sepassured.service"
SYSTEMD_ANALYZE = shutil.which("systemd-analyze")
needs_systemd_analyze = pytest.mark.skipif(
    SYSTEMD_ANALYZE is None,
    reason="systemd-analyze is not installed (apt-get install systemd provides it)",
)

SECURITY_THRESHOLD = 2.0
"""systemd-analyze's exposure score (0 best .. 10 worst): below 2 it rates a unit 'OK'."""


def directives() -> dict[str, dict[str, list[str]]]:
    """section -> key -> every value given (systemd allows repeats)."""
    out: dict[str, dict[str, list[str]]] = {}
    section = ""
    for raw in UNIT.read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        head = re.fullmatch(r"\[(\w+)\]", line)
        if head:
            section = head.group(1)
            out.setdefault(section, {})
            continue
        key, sep, value = line.partition("=")
        assert sep, f"not a directive: {raw!r}"
        out[section].setdefault(key.strip(), []).append(value.strip())
    return out


def one(section: str, key: str) -> str:
    values = directives()[section].get(key, [])
    assert len(values) == 1, f"[{section}] {key}: {values}"
    return values[0]


@pytest.mark.fast
def test_notify_service_with_watchdog_and_restart() -> None:
    assert one("Service", "Type") == "notify"
    assert one("Service", "NotifyAccess") == "main"
    assert re.fullmatch(r"\d+s", one("Service", "WatchdogSec"))
    watchdog_s = int(one("Service", "WatchdogSec").removesuffix("s"))
    # the daemon pings at half the period; it must fit several replan ticks
    assert watchdog_s / 2 >= 2 * default_config().guardian.replan_period_s
    assert one("Service", "Restart") == "on-failure"
    assert one("Install", "WantedBy") == "multi-user.target"


@pytest.mark.fast
def test_runs_the_daemon_on_the_etc_config() -> None:
    assert one("Service", "ExecStart") == f"sepassured run --config {DEFAULT_CONFIG_PATH}"
    assert one("Service", "ExecStartPre") == f"sepassured check-config {DEFAULT_CONFIG_PATH}"
    assert one("Service", "ConfigurationDirectory") == DEFAULT_CONFIG_PATH.parent.name


@pytest.mark.fast
def test_dedicated_user_and_state_directory() -> None:
    assert one("Service", "User") == "sepassured"
    assert one("Service", "SupplementaryGroups") == "dialout"
    assert one("Service", "StateDirectory") == "sepassured"
    assert Path("/var/lib") / one("Service", "StateDirectory") == default_config().service.state_dir


@pytest.mark.fast
def test_hardening() -> None:
    s = directives()["Service"]
    expected = {
        "NoNewPrivileges": "yes",
        "ProtectSystem": "strict",
        "ProtectHome": "yes",
        "PrivateTmp": "yes",
        "PrivateDevices": "no",
        "DevicePolicy": "closed",
        "RestrictAddressFamilies": "AF_UNIX AF_INET AF_INET6",
        "CapabilityBoundingSet": "",
        "RestrictNamespaces": "yes",
        "LockPersonality": "yes",
        "SystemCallArchitectures": "native",
    }
    for key, value in expected.items():
        assert s.get(key) == [value], key
    allowed = {v.split()[0] for v in s["DeviceAllow"]}
    assert {"char-ttyS", "char-ttyAMA", "char-ttyACM", "char-ttyUSB"} <= allowed
    assert all(v.endswith(" rw") for v in s["DeviceAllow"])


@pytest.mark.fast
def test_loopback_only_matches_the_default_links() -> None:
    s = directives()["Service"]
    assert s["IPAddressDeny"] == ["any"]
    assert s["IPAddressAllow"] == ["localhost"]
    config = default_config()
    for endpoint in (config.mavlink.endpoint, config.mavsdk.endpoint):
        assert endpoint.host.startswith("127.")


def _verifiable_copy(tmp_path: Path) -> Path:
    """The unit with its commands pointed at a stub executable: systemd-analyze verify
    insists that ExecStart's program exists, and sepassured is not installed here."""
    stub = tmp_path / "bin" / "sepassured"
    stub.parent.mkdir()
    stub.write_text("#!/bin/sh\nexit 0\n")
    stub.chmod(0o755)
    text = UNIT.read_text()
    text, n = re.subn(r"(?m)^(Exec\w*=)sepassured ", rf"\g<1>{stub} ", text)
    assert n == 2
    copy = tmp_path / UNIT.name
    copy.write_text(text)
    return copy


@needs_systemd_analyze
def test_systemd_analyze_verify(tmp_path: Path) -> None:
    assert SYSTEMD_ANALYZE is not None
    result = subprocess.run(
        [SYSTEMD_ANALYZE, "verify", str(_verifiable_copy(tmp_path))],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "sepassured.service" not in result.stderr, result.stderr


@needs_systemd_analyze
def test_systemd_analyze_verify_catches_a_broken_unit(tmp_path: Path) -> None:
    """The check above can fail: verify exits 0 on a bad value but reports it on stderr."""
    assert SYSTEMD_ANALYZE is not None
    copy = _verifiable_copy(tmp_path)
    copy.write_text(copy.read_text().replace("ProtectSystem=strict", "ProtectSystem=stricter"))
    result = subprocess.run(
        [SYSTEMD_ANALYZE, "verify", str(copy)],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert "protect system value, ignoring: stricter" in result.stderr


@pytest.mark.fast
@needs_systemd_analyze
def test_systemd_analyze_security_exposure(tmp_path: Path) -> None:
    assert SYSTEMD_ANALYZE is not None
    result = subprocess.run(
        [SYSTEMD_ANALYZE, "security", "--offline=yes", "--no-pager",
         str(_verifiable_copy(tmp_path))],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    if "--offline" in result.stderr and "unrecognized" in result.stderr:
        pytest.skip("systemd-analyze security --offline needs systemd >= 250")
    match = re.search(r"Overall exposure level for \S+: (\d+\.\d)", result.stdout)
    assert match, result.stdout + result.stderr
    assert float(match.group(1)) < SECURITY_THRESHOLD, result.stdout
