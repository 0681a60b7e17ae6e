"""``sepassured sitl-eval`` without a SITL: bad input is one line and exit 2 before
anything starts; the launch of each autopilot (command line, boot parameters, PX4's
link commands) from fake build trees; the operator's mission and its leg."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from sepassured.errors import InputError, SitlError
from sepassured.geo import PathFrame
from sepassured.model.events import GlobalPosition
from sepassured.model.missions import MavCmd, Mission
from sepassured.sitleval import autopilots
from sepassured.sitleval.autopilots import (
    ARDUPLANE_HOME,
    PX4_HOME,
    Ports,
    Wind,
    ardupilot_launch,
    ardupilot_param_names,
    px4_launch,
    sitl_binary,
)
from sepassured.sitleval.operator import CLIMB_OUT_M, LEG_INDEX, LEG_M, operator_mission

SITL = Path(__file__).resolve().parent.parent / "sitl"


def _cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    clean = {k: v for k, v in os.environ.items() if not k.startswith("SEPASSURED_SITL")}
    return subprocess.run(
        [sys.executable, "-m", "sepassured", "sitl-eval", *args],
        capture_output=True,
        text=True,
        timeout=60,
        env={**clean, **(env or {})},
    )


def _fake_arduplane(root: Path, names: bytes) -> Path:
    tree = root / "ardupilot"
    (tree / "Tools" / "autotest" / "models").mkdir(parents=True)
    (tree / "Tools" / "autotest" / "models" / "plane.parm").write_text("ARSPD_USE 1\n")
    binary = tree / "build" / "sitl" / "bin" / "arduplane"
    binary.parent.mkdir(parents=True)
    binary.write_bytes(b"\x7fELF..." + names + b"...")
    binary.chmod(0o755)
    return binary


def _fake_px4(root: Path) -> Path:
    build = root / "build" / "px4_sitl_default"
    (build / "etc" / "init.d-posix").mkdir(parents=True)
    (build / "etc" / "init.d-posix" / "rcS").write_text("")
    binary = build / "bin" / "px4"
    binary.parent.mkdir(parents=True)
    binary.write_text("#!/bin/sh\n")
    binary.chmod(0o755)
    return binary


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "args,env,wanted",
    [
        ([], {}, "sitl-eval: --sitl: give the ardupilot SITL binary"),
        (["--autopilot", "px4"], {}, "SEPASSURED_SITL_PX4"),
        (["--sitl", "/no/such/arduplane"], {}, "--sitl: /no/such/arduplane: not an executable"),
        ([], {"SEPASSURED_SITL_ARDUPILOT": "/no/such"}, "SEPASSURED_SITL_ARDUPILOT: /no/such:"),
        (["--sitl", sys.executable, "--wind", "8"], {}, "--wind: expected SPEED@FROM_DEG"),
        (["--sitl", sys.executable, "--wind", "80@90"], {}, "--wind: expected a speed of 0..50"),
        (["--sitl", sys.executable, "--autopilot", "px4", "--wind", "8@90"], {},
         "--wind: only ArduPlane SITL simulates wind"),
        (["--sitl", sys.executable, "--timeout", "0"], {}, "--timeout: expected seconds > 0"),
        (["--sitl", sys.executable, "--scenario", "/no/such.yaml"], {}, "/no/such.yaml"),
        (["--rescore", "/no/such/recording.json"], {}, "/no/such/recording.json: cannot read"),
    ],
)  # fmt: skip
def test_bad_input_is_one_line_and_exit_2(
    args: list[str], env: dict[str, str], wanted: str
) -> None:
    r = _cli(*args, env=env)
    assert r.returncode == 2, r.stderr
    assert wanted in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.fast
def test_a_scenario_with_a_bad_key_names_file_and_key(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text((SITL / "scenarios" / "sitl_head_on.yaml").read_text() + "colour: red\n")
    r = _cli("--sitl", sys.executable, "--scenario", str(bad))
    assert r.returncode == 2 and f"{bad}: colour" in r.stderr


# --------------------------------------------------------------------------- launches


@pytest.mark.fast
def test_wind_parses_speed_and_the_direction_it_blows_from() -> None:
    assert Wind.parse("8@90") == Wind(speed_mps=8.0, from_deg=90.0)
    assert Wind.parse(" 5.5 @ -90 ").from_deg == 270.0
    assert Wind.parse("8@90").text() == "8@90"
    with pytest.raises(InputError):
        Wind.parse("fast")


@pytest.mark.fast
@pytest.mark.parametrize(
    "names,kit",
    [(b"MAV_SYSID\0", "ardupilot-4.7.parm"), (b"SYSID_THISMAV\0MAV_SYSID\0", "ardupilot.parm")],
)
def test_arduplane_launch_starts_the_binary_with_the_kit_for_its_version(
    tmp_path: Path, names: bytes, kit: str
) -> None:
    binary = _fake_arduplane(tmp_path, names)
    assert ardupilot_param_names(binary) == ("4.7" if kit.endswith("4.7.parm") else "4.6")
    run = tmp_path / "run"
    run.mkdir()
    launch = ardupilot_launch(binary, run, Ports(), ARDUPLANE_HOME, Wind.parse("8@270"))
    argv = list(launch.argv)
    assert argv[0] == str(binary) and launch.cwd == run and not launch.ready
    model = binary.parents[3] / "Tools" / "autotest" / "models" / "plane.parm"
    assert argv[argv.index("--defaults") + 1] == f"{model},{run / 'boot.parm'}"
    assert "-w" in argv and argv[argv.index("--speedup") + 1] == "1"
    serial = {argv[i]: argv[i + 1] for i in range(len(argv) - 1) if argv[i].startswith("--serial")}
    assert serial == {
        "--serial0": "udpclient:127.0.0.1:14550",
        "--serial1": "udpclient:127.0.0.1:14593",
        "--serial2": "udpclient:127.0.0.1:14591",
        "--serial5": "udpclient:127.0.0.1:14592",
    }
    boot = (run / "boot.parm").read_text()
    assert (SITL / kit).read_text() in boot
    assert "SIM_WIND_SPD 8\nSIM_WIND_DIR 270\n" in boot


@pytest.mark.fast
def test_px4_launch_is_px4_d_in_the_run_directory_then_the_links(tmp_path: Path) -> None:
    binary = _fake_px4(tmp_path)
    run = tmp_path / "run"
    launch = px4_launch(binary, run, Ports(), PX4_HOME)
    assert launch.argv == (str(binary), "-d", str(binary.parent.parent / "etc"), "-w", str(run))
    assert launch.env["PX4_HOME_ALT"] == "0" and launch.env["PX4_SIM_MODEL"] == "sihsim_airplane"
    assert launch.ready == autopilots.PX4_READY_LINE
    setup = [" ".join(c[1:]) for c in launch.setup]
    params = [ln for ln in setup if ln.startswith("--instance 0 set ")]
    assert len(params) == len(autopilots.read_params(SITL / "px4-params.txt"))
    assert setup[len(params) :] == [
        "--instance 0 stop -u 14280",
        "--instance 0 stop -u 13030",
        "--instance 0 stop -u 19450",
        "--instance 0 start -x -u 14691 -o 14591 -t 127.0.0.1 -m onboard -r 2000000 -f",
        "--instance 0 start -x -u 14692 -o 14592 -t 127.0.0.1 -m onboard -r 2000000",
        "--instance 0 start -x -u 14693 -o 14593 -t 127.0.0.1 -m onboard -r 2000000 -f",
    ]
    assert {Path(c[0]).name for c in launch.setup} == {"px4-param", "px4-mavlink"}


@pytest.mark.fast
def test_launches_refuse_a_binary_outside_a_build_tree(tmp_path: Path) -> None:
    lone = tmp_path / "arduplane"
    lone.write_bytes(b"MAV_SYSID\0")
    lone.chmod(0o755)
    with pytest.raises(SitlError, match=r"plane\.parm: missing"):
        ardupilot_launch(lone, tmp_path, Ports(), ARDUPLANE_HOME, None)
    with pytest.raises(SitlError, match="rcS: missing"):
        px4_launch(lone, tmp_path, Ports(), PX4_HOME)
    assert sitl_binary("ardupilot", str(lone)) == lone.resolve()


# --------------------------------------------------------------------------- the mission


def _at(leg_frame: PathFrame, x: float, y: float, alt: float, vd: float = 0.0) -> GlobalPosition:
    lat, lon, _ = leg_frame.to_geodetic(x, y, alt)
    return GlobalPosition(system_id=1, time_boot_ms=0, lat_deg=float(lat), lon_deg=float(lon),
                          alt_msl_m=alt, relative_alt_m=120.0, velocity_ned_mps=(20.0, 0.0, vd),
                          heading_deg=0.0)  # fmt: skip


@pytest.mark.fast
def test_the_operators_mission_and_its_leg() -> None:
    mission, leg = operator_mission(ARDUPLANE_HOME)
    assert [it.command for it in mission.items] == [MavCmd.NAV_TAKEOFF] + [MavCmd.NAV_WAYPOINT] * 4
    assert mission.home is not None and mission.home.alt_m == ARDUPLANE_HOME.alt_msl_m
    assert leg.frame.length_m == pytest.approx(LEG_M, rel=1e-4)  # tangent planes apart
    assert leg.alt_msl_m == ARDUPLANE_HOME.alt_msl_m + 120.0
    # ArduPilot's wire view keeps the home at seq 0; the leg's end is LEG_INDEX + 1 there
    wire = Mission.to_wire(mission, "ardupilot")
    assert wire[LEG_INDEX + 1].lat_deg == mission.items[LEG_INDEX].lat_deg
    y_start = leg.frame.to_path(mission.items[1].lat_deg, mission.items[1].lon_deg, 0.0)[1]
    assert float(y_start) == pytest.approx(0.0, abs=1e-3)
    assert CLIMB_OUT_M < LEG_M
    f, alt = leg.frame, leg.alt_msl_m
    assert leg.flying(_at(f, 5.0, 1000.0, alt + 3.0))
    assert not leg.flying(_at(f, 5.0, 100.0, alt))  # still at the turn onto the leg
    assert not leg.flying(_at(f, 5.0, 1000.0, alt - 30.0))  # climbing out
    assert not leg.flying(_at(f, 5.0, 1000.0, alt, vd=-4.0))
    assert not leg.flying(_at(f, 200.0, 1000.0, alt))  # off the line
    assert not leg.flying(_at(f, 0.0, LEG_M + 100.0, alt))  # past its end
