"""``sepassured sim-autopilot`` as a user runs it: a process serving MAVLink on UDP."""

from __future__ import annotations

import argparse
import asyncio
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sepassured.cli import main
from sepassured.commands import simautopilot
from sepassured.mission import MavsdkMissionAdapter, MissionAdapterSettings
from sepassured.sim.autopilot import FlightModel, default_flight_model

WPL = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.000000\t8.000000\t400.0\t1
1\t0\t3\t16\t0\t0\t0\t0\t47.010000\t8.000000\t100.0\t1
2\t0\t3\t16\t0\t0\t0\t0\t47.010000\t8.010000\t120.0\t1
"""


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_sim_autopilot_command_serves_mavsdk_and_prints_status(tmp_path: Path) -> None:
    mission = tmp_path / "op.waypoints"
    mission.write_text(WPL)
    port = _free_udp_port()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sepassured",
            "sim-autopilot",
            "--listen",
            f"udpin://127.0.0.1:{port}",
            "--flavour",
            "ardupilot",
            "--home",
            "47.0,8.0,400",
            "--airborne",
            "--alt",
            "500",
            "--mission",
            str(mission),
            "--time-scale",
            "5",
            "--duration",
            "3",
            "--status-every",
            "0.3",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()
        assert f"127.0.0.1:{port}" in first and "ardupilot" in first

        async def check() -> None:
            settings = MissionAdapterSettings(connect_timeout_s=5.0, call_timeout_s=5.0)
            async with MavsdkMissionAdapter(
                f"udpout://127.0.0.1:{port}", settings=settings
            ) as adapter:
                assert adapter.flavour == "ardupilot"
                got = await adapter.download()
                assert [round(i.lat_deg, 6) for i in got.items] == [47.01, 47.01]
                assert [i.alt_m for i in got.items] == [100.0, 120.0]

        asyncio.run(asyncio.wait_for(check(), 20.0))
        t0 = time.monotonic()
        out, err = proc.communicate(timeout=20)
        assert proc.returncode == 0, err
        assert time.monotonic() - t0 < 15
        lines = [ln for ln in out.splitlines() if ln.startswith("t=")]
        assert len(lines) >= 3 and " auto armed " in lines[-1]
        assert out.rstrip().endswith("sim-autopilot: stopped")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


@pytest.mark.fast
def test_bad_arguments_exit_2_with_a_message(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert main(["sim-autopilot", "--listen", "tcp://x:1"]) == 2
    assert main(["sim-autopilot", "--home", "47,8"]) == 2
    bad = tmp_path / "bad.waypoints"
    bad.write_text("QGC WPL 110\n0 1 0\n")
    assert main(["sim-autopilot", "--mission", str(bad)]) == 2
    assert main(["sim-autopilot", "--mission", str(tmp_path / "missing")]) == 2
    assert main(["sim-autopilot", "--wind", "8@west"]) == 2
    err = capsys.readouterr().err
    assert "--listen" in err and "--home" in err and "bad.waypoints: line 2" in err
    assert "missing: cannot read" in err and "--wind" in err and "SPEED@FROM_DEG" in err


@pytest.mark.fast
def test_wind_flight_model_and_parameter_names_from_the_command_line() -> None:
    parser = argparse.ArgumentParser()
    simautopilot._add(parser)
    args = parser.parse_args(
        ["--wind", "8@270", "--flight", "ideal", "--arduplane-params", "4.5", "--flavour", "px4"]
    )
    config, _, _ = simautopilot._config(args)
    assert config.wind_enu_mps == pytest.approx((8.0, 0.0, 0.0))  # from the west: to the east
    assert config.flight is FlightModel.IDEAL and config.arduplane_params == "4.5"
    config, _, _ = simautopilot._config(parser.parse_args(["--wind=-3,4"]))
    assert config.wind_enu_mps == (-3.0, 4.0, 0.0) and config.flight is default_flight_model()
