"""``sepassured run``: bad configs are refused with the key and the problem (exit 2) before
anything starts; the real command against the simulated autopilot logs JSON lines (one
per replan, the upload result), and on SIGTERM restores the operator's mission and exits 0.
Also the JSON log line format itself."""

from __future__ import annotations

import asyncio
import json
import logging
import os
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from sepassured import cli
from sepassured.commands.run import JsonLineFormatter
from sepassured.geo import displace
from sepassured.mavlink.codec import MavCodec
from sepassured.mavlink.modes import FlightMode
from sepassured.model.missions import Mission, Waypoint, waypoint_items
from sepassured.reconcile import missions_match
from sepassured.sim.autopilot import SimAutopilot, SimAutopilotConfig
from sepassured.statefile import StateFile
from sepassured.traffic import report_from_state


@pytest.mark.fast
@pytest.mark.parametrize(
    ("text", "expect"),
    [
        ("guardian:\n  replan_period_s: fast\n", "guardian.replan_period_s: expected a number"),
        ("separation:\n  preset: paper\n  horizontal: 1 nmi\n", "separation.horizontal"),
        ("mavlink:\n  url: udp:1.2.3.4:5\n", "mavlink.url: 'udp:1.2.3.4:5': udp: does not say"),
        ("planner:\n  nodez: 3\n", "planner.nodez: unknown key (did you mean nodes?"),
        ("service:\n  state_dir: relative/dir\n", "service.state_dir: expected an absolute"),
        ("mavlink:\n  signing_key_file: /nonexistent/key\n", "mavlink.signing_key_file"),
    ],
)
def test_bad_config_exits_2_naming_the_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, expect: str
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    assert cli.main(["run", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"sepassured run: {path}: ") and expect in err


@pytest.mark.fast
def test_missing_config_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["run", "--config", str(tmp_path / "none.yaml")]) == 2
    assert "none.yaml: no such file" in capsys.readouterr().err


@pytest.mark.fast
def test_json_log_lines_carry_the_structured_fields() -> None:
    record = logging.LogRecord("sepassured.daemon", logging.INFO, __file__, 1,
                               "replan: %s", ("upload",), None)  # fmt: skip
    record.fields = {"event": "replan", "tracks": 2, "solve_ms": 1.5, "chosen": None,
                     "bad": float("nan")}  # fmt: skip
    line = JsonLineFormatter().format(record)
    doc = json.loads(line)
    assert doc["msg"] == "replan: upload" and doc["level"] == "info"
    assert doc["event"] == "replan" and doc["tracks"] == 2 and doc["bad"] is None
    assert doc["logger"] == "sepassured.daemon" and doc["ts"].endswith("Z")
    assert "\n" not in line


HOME = (47.0, 8.0, 400.0)


def _north(n_m: float) -> Waypoint:
    lat, lon, alt = displace(HOME[0], HOME[1], 500.0, n_m, 0.0, 0.0)
    return Waypoint(lat_deg=lat, lon_deg=lon, alt_msl_m=alt)


def test_run_command_against_the_sim_autopilot_then_sigterm(tmp_path: Path) -> None:
    operator = Mission.of(waypoint_items([_north(6000.0), _north(12000.0)]))

    async def main() -> None:
        cfg = SimAutopilotConfig(
            flavour="ardupilot", home_lat_deg=HOME[0], home_lon_deg=HOME[1],
            home_alt_msl_m=HOME[2], airborne=True, start_alt_msl_m=500.0, mode=FlightMode.AUTO,
            mission=operator.to_wire("ardupilot", 0),
        )  # fmt: skip
        async with SimAutopilot(cfg) as ap:
            port = ap.ports[0]
            conf = tmp_path / "sepassured.yaml"
            conf.write_text(
                f"mavlink: {{url: 'udpout:127.0.0.1:{port}'}}\n"
                f"mavsdk: {{url: 'udpout://127.0.0.1:{port}', call_timeout_s: 5.0}}\n"
                "separation: {preset: f3442}\n"
                "planner: {nodes: 30}\n"
                f"service: {{state_dir: '{tmp_path / 'state'}', log_level: info}}\n"
            )
            env = {
                k: v for k, v in os.environ.items() if not k.startswith(("NOTIFY_", "WATCHDOG_"))
            }
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "sepassured", "run", "--config", str(conf),
                "--log-format", "json",
                stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE, env=env,
            )  # fmt: skip
            assert proc.stdout is not None
            lines: list[dict[str, object]] = []

            async def read() -> None:
                assert proc.stdout is not None
                async for raw in proc.stdout:
                    lines.append(json.loads(raw))  # every line is one JSON object

            reader = asyncio.create_task(read())

            async def until(pred: Callable[[], bool], timeout_s: float, what: str) -> None:
                deadline = time.monotonic() + timeout_s
                while not pred():
                    if time.monotonic() > deadline or proc.returncode is not None:
                        err = b"" if proc.stderr is None else await proc.stderr.read()
                        raise AssertionError(f"no {what}: {lines[-5:]} {err[-2000:]!r}")
                    await asyncio.sleep(0.05)

            await until(lambda: any(str(d["msg"]).startswith("ready") for d in lines), 20.0,
                        "ready line")  # fmt: skip
            loop = asyncio.get_running_loop()
            tx, _ = await loop.create_datagram_endpoint(
                asyncio.DatagramProtocol, remote_addr=("127.0.0.1", port)
            )
            codec = MavCodec(system_id=42, component_id=156)
            t0 = time.monotonic()

            def uploaded() -> bool:
                return any(d.get("event") == "upload" and d.get("result") == "ok" for d in lines)

            try:
                while not uploaded():
                    s = ap.state
                    lat, lon, alt = displace(HOME[0], HOME[1], 500.0,
                                             s.north_m + 4000.0 - 30.0 * (time.monotonic() - t0),
                                             0.0, 0.0)  # fmt: skip
                    tx.sendto(codec.encode(report_from_state(
                        icao_address=0xC0FFEE, lat_deg=lat, lon_deg=lon, alt_msl_m=alt,
                        velocity_ned_mps=(-30.0, 0.0, 0.0))))  # fmt: skip
                    await until(lambda: True, 1.0, "")
                    await asyncio.sleep(1.0)
                    assert time.monotonic() - t0 < 20.0, lines[-5:]
            finally:
                tx.close()
            replans = [d for d in lines if d.get("event") == "replan" and d.get("chosen")]
            assert replans and replans[0]["tracks"] == 1 and replans[0]["conflicts"] == 1
            assert isinstance(replans[0]["solve_ms"], float)
            up = next(d for d in lines if d.get("event") == "upload")
            assert up["action"] == "upload" and up["chosen"] == replans[0]["chosen"]
            proc.send_signal(signal.SIGTERM)
            code = await asyncio.wait_for(proc.wait(), 30.0)
            await reader
            assert code == 0
            msgs = [str(d["msg"]) for d in lines]
            assert any(m.startswith("shutting down (signal SIGTERM)") for m in msgs)
            # the intruder's track is still closing in: the avoidance stays, it is said
            assert any(m.startswith("leaving the avoidance on the autopilot") for m in msgs)
            assert not any(d.get("event") == "upload" and d.get("action") == "restore"
                           for d in lines)  # fmt: skip
            saved = StateFile.in_dir(tmp_path / "state").load()
            assert saved is not None and saved.uploaded is not None
            assert missions_match(Mission.from_wire(ap.mission, "ardupilot"), saved.uploaded)

    asyncio.run(asyncio.wait_for(main(), 90.0))
