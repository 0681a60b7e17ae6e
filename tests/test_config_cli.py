"""`sepassured check-config FILE`: exit 0 for a good file, 2 naming file, key and problem."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

import sepassured.commands.config  # noqa: F401  (registers check-config)
from sepassured.cli import EXIT_BAD_INPUT, EXIT_OK, main

SHIPPED = Path(__file__).resolve().parents[1] / "config" / "sepassured.yaml"


@pytest.mark.fast
def test_shipped_config_is_ok(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check-config", str(SHIPPED)]) == EXIT_OK
    out, err = capsys.readouterr()
    assert out == f"{SHIPPED}: ok\n"
    if Path("/var/lib/sepassured").is_dir():
        assert err == ""
    else:  # systemd's StateDirectory= makes it when the service starts
        assert err == (
            f"sepassured check-config: {SHIPPED}: service.state_dir: /var/lib/sepassured "
            "does not exist yet (systemd's StateDirectory= creates it)\n"
        )


def _with_state_dir(tmp_path: Path, state_dir: Path) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(f"service: {{state_dir: {state_dir}}}\n")
    return path


@pytest.mark.fast
def test_unwritable_state_directory_fails(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Without a saved operator's mission a crash loses it: refuse before the start."""
    if os.geteuid() == 0:
        locked = Path("/sys")  # root writes anywhere else; sysfs takes no new files
    else:
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o500)
    path = _with_state_dir(tmp_path, locked)
    assert main(["check-config", str(path)]) == EXIT_BAD_INPUT
    out, err = capsys.readouterr()
    assert out == ""
    assert err.startswith(f"sepassured check-config: {path}: service.state_dir: cannot write")
    assert "would not survive a restart" in err
    state = tmp_path / "state"
    state.mkdir()
    assert main(["check-config", str(_with_state_dir(tmp_path, state))]) == EXIT_OK
    assert list(state.iterdir()) == []  # the probe file is gone
    a_file = tmp_path / "file"
    a_file.write_text("x")
    assert main(["check-config", str(_with_state_dir(tmp_path, a_file))]) == EXIT_BAD_INPUT
    assert f"service.state_dir: {a_file} is not a directory" in capsys.readouterr().err


@pytest.mark.fast
def test_show_lists_effective_values(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("separation: {preset: paper}\ntraffic: {own_icao: ['a1b2c3', '00ABCD']}\n")
    assert main(["check-config", str(path), "--show"]) == EXIT_OK
    out = capsys.readouterr().out
    assert "  separation.preset = paper\n" in out
    assert "  separation.vertical_m = 152.4\n" in out
    assert "  planner.nodes = 80\n" in out
    assert "  traffic.own_icao_addresses = [00ABCD, A1B2C3]\n" in out
    assert "  service.state_dir = /var/lib/sepassured\n" in out
    assert "  planner.floor_m = null\n" in out


@pytest.mark.fast
def test_bad_file_exits_2_naming_file_key_problem(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "sepassured.yaml"
    path.write_text("planner:\n  nodes: x\n")
    assert main(["check-config", str(path)]) == EXIT_BAD_INPUT
    out, err = capsys.readouterr()
    assert out == ""
    assert err == (
        f"sepassured check-config: {path}: planner.nodes: "
        "expected an integer between 3 and 1000, got 'x'\n"
    )


@pytest.mark.fast
def test_missing_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check-config", str(tmp_path / "nope.yaml")]) == EXIT_BAD_INPUT
    assert "nope.yaml: no such file" in capsys.readouterr().err


@pytest.mark.fast
def test_signing_key_is_read(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    key = tmp_path / "signing.key"
    path = tmp_path / "s.yaml"
    path.write_text(f"mavlink: {{signing_key_file: {key}}}\n")
    # missing key file
    assert main(["check-config", str(path)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert f"{path}: mavlink.signing_key_file: {key}: cannot read the MAVLink signing key" in err
    # wrong length
    key.write_bytes(b"too short")
    assert main(["check-config", str(path)]) == EXIT_BAD_INPUT
    assert "32 raw bytes or 64 hex digits, got 9 bytes" in capsys.readouterr().err
    # 64 hex digits and a newline; then 32 raw bytes
    key.write_text("ab" * 32 + "\n")
    assert main(["check-config", str(path)]) == EXIT_OK
    key.write_bytes(os.urandom(32))
    assert main(["check-config", str(path)]) == EXIT_OK


@pytest.mark.fast
def test_read_signing_key_values(tmp_path: Path) -> None:
    from sepassured.mavlink.codec import load_signing_key as read_signing_key

    key = tmp_path / "k"
    key.write_text("  " + "0f" * 32 + "\n")
    assert read_signing_key(key) == bytes([0x0F]) * 32
    raw = bytes(range(32))
    key.write_bytes(raw)
    assert read_signing_key(key) == raw


@pytest.mark.skipif(
    importlib.util.find_spec("sepassured.commands.plan") is None,
    reason="the CLI's command list names sepassured.commands.plan, not written yet",
)
def test_check_config_in_a_fresh_process(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("guardian: {fallback: land}\n")
    code = "import sys; from sepassured.cli import main; sys.exit(main(sys.argv[1:]))"
    ok = subprocess.run(
        [sys.executable, "-c", code, "check-config", str(SHIPPED)],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert (ok.returncode, ok.stdout) == (0, f"{SHIPPED}: ok\n")
    no = subprocess.run(
        [sys.executable, "-c", code, "check-config", str(bad)],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert no.returncode == 2
    assert f"{bad}: guardian.fallback: expected one of none, loiter, rtl, got 'land'" in no.stderr


def _deep(levels: int, style: str) -> str:
    if style == "flow":
        return "planner: " + "[" * levels + "]" * levels + "\n"
    return "".join("  " * i + "k:\n" for i in range(levels))


@pytest.mark.parametrize("command", ["check-config", "run"])
@pytest.mark.parametrize(("levels", "style"), [(1000, "block"), (5000, "flow"), (100_000, "flow")])
def test_deeply_nested_config_is_one_line_exit_2(
    tmp_path: Path, command: str, levels: int, style: str
) -> None:
    """Issue 10 item 5, over the real CLI: a RecursionError traceback and exit 1 before."""
    path = tmp_path / "deep.yaml"
    path.write_text(_deep(levels, style))
    args = [command, str(path)] if command == "check-config" else [command, "--config", str(path)]
    proc = subprocess.run(
        [sys.executable, "-m", "sepassured", *args],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-300:]
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr[-300:]
    assert lines[0].startswith(f"sepassured {command}: {path}: not valid YAML: line ")
    assert lines[0].endswith("nested deeper than 64 levels")


@pytest.mark.fast
def test_duplicate_keys_anywhere_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "twice.yaml"
    path.write_text("traffic:\n  own_icao: ['A1B2C3']\n  max_tracks: 8\n  max_tracks: 9\n")
    assert main(["check-config", str(path)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert f"{path}: not valid YAML: line 4 column 3: duplicate key 'max_tracks'" in err


@pytest.mark.fast
@pytest.mark.parametrize(
    "shipped",
    [SHIPPED, *(SHIPPED.parents[1] / "sitl" / n for n in ("ardupilot.yaml", "px4.yaml",
                                                          "sim-autopilot.yaml"))],
    ids=lambda p: p.name,
)  # fmt: skip
def test_shipped_configs_stay_on_loopback(shipped: Path) -> None:
    """Issue 10 item 12: no shipped config opens a socket beyond loopback."""
    from sepassured.config import exposure_notes, load_config

    config = load_config(shipped)
    assert exposure_notes(config) == []
    for endpoint in (config.mavlink.endpoint, config.mavsdk.endpoint):
        assert endpoint.loopback, endpoint


@pytest.mark.fast
def test_exposed_links_get_a_note(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "open.yaml"
    path.write_text(
        f"mavlink: {{url: 'udpin:0.0.0.0:14550'}}\nmavsdk: {{url: 'udpout://127.0.0.1:14600'}}\n"
        f"service: {{state_dir: {tmp_path}}}\n"
    )
    assert main(["check-config", str(path)]) == EXIT_OK
    err = capsys.readouterr().err.splitlines()
    assert err == [
        f"sepassured check-config: {path}: mavlink.url: note: listens on every interface "
        "(udpin:0.0.0.0:14550), not only loopback",
        f"sepassured check-config: {path}: mavsdk.url: note: MAVSDK binds a udpout link's own "
        "end on every interface (an ephemeral port); to keep the mission link on loopback, "
        "listen (udpin://127.0.0.1:PORT) and have the router send there",
    ]
