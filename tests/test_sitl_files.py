"""The ``sitl/`` kit: daemon configs, parameter files, launch scripts, scenarios, missions.

Real ArduPilot / PX4 SITL cannot run here, so these check what can be checked without
them: the configs pass the real ``sepassured check-config``; the scenario and mission
files load and place; the scripts parse (bash -n, shellcheck when installed), print the
commands the README documents, rename parameters for ArduPilot 4.7, and stop every child
they started; the parameter files have no duplicate names and the settings the README
relies on; and every port in the scripts, configs and README agrees and stays clear of
the ground station's 14550 and the autopilots' own ports.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from sepassured.commands.simautopilot import DEFAULT_LISTEN
from sepassured.config import load_config
from sepassured.inject import placement_from_ownship, scenario_intruders
from sepassured.model.events import GlobalPosition
from sepassured.scenario import load_scenario
from sepassured.sim.autopilot import read_wpl

SITL = Path(__file__).resolve().parent.parent / "sitl"
CONFIGS = ("ardupilot.yaml", "px4.yaml", "sim-autopilot.yaml")
SCRIPTS = ("run-ardupilot.sh", "run-px4.sh")
SCENARIOS = ("sitl_head_on.yaml", "sitl_crossing.yaml", "sitl_two_intruders.yaml")
PARAM_FILES = ("ardupilot.parm", "ardupilot-4.7.parm", "ardupilot-simadsb.parm", "px4-params.txt")

GCS_PORT = 14550
"""Where ground stations listen; nothing of ours may take it."""
MAVPROXY_EXTRA_PORTS = {14550, 14551}
"""sim_vehicle.py's MAVProxy outputs unless --no-extra-ports."""
PX4_SITL_PORTS = {14540, 14580, 18570, 14280, 14030, 13030, 13280, 19410, 19450, 4560}
"""PX4 SITL's own MAVLink ends (px4-rc.mavlink) and the simulator port."""
ARDUPILOT_SITL_TCP_PORTS = {5760, 5762, 5763}
"""ArduPilot SITL's SERIAL0-2 TCP ports."""


def _port(url: str) -> int:
    m = re.search(r":(\d+)$", url)
    assert m, url
    return int(m.group(1))


def _readonly_ports(script: Path) -> dict[str, int]:
    return {
        m.group(1): int(m.group(2))
        for m in re.finditer(r"^readonly (\w+_PORT)=(\d+)$", script.read_text(), re.M)
    }


def _params(path: Path) -> list[tuple[str, str]]:
    out = []
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, value = line.split()[:2]
            out.append((name, value))
    return out


# --------------------------------------------------------------------------- configs


@pytest.mark.parametrize("name", CONFIGS)
def test_config_passes_check_config(name: str) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "sepassured", "check-config", str(SITL / name)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().endswith(": ok")


@pytest.mark.fast
@pytest.mark.parametrize("name,flavour", [("ardupilot.yaml", "ardupilot"), ("px4.yaml", "px4")])
def test_sitl_configs_listen_for_the_autopilot(name: str, flavour: str) -> None:
    cfg = load_config(SITL / name)
    # SITL / PX4 send first (udpclient / mavlink -o), the daemon answers the sender.
    assert cfg.mavlink.url.startswith("udpin:127.0.0.1:")
    assert cfg.mavsdk.url.startswith("udpin://127.0.0.1:")
    assert cfg.mavsdk.autopilot == flavour
    assert cfg.mavlink.autopilot_system_id == 1
    assert cfg.traffic.accept_simulated
    assert _port(cfg.mavlink.url) != _port(cfg.mavsdk.url)


@pytest.mark.fast
def test_try_it_config_matches_the_sim_autopilot_default_port() -> None:
    cfg = load_config(SITL / "sim-autopilot.yaml")
    assert _port(cfg.mavlink.url) == _port(DEFAULT_LISTEN)
    assert cfg.mavlink.url.startswith("udpout:")
    # MAVSDK listens on loopback (a udpout:// link binds every interface), and the
    # README's simulated autopilot sends there
    mission = cfg.mavsdk.endpoint
    assert (mission.scheme, mission.host) == ("udpin", "127.0.0.1")
    readme = (SITL / "README.md").read_text()
    assert f"--out udpout://127.0.0.1:{mission.port}" in readme


# --------------------------------------------------------------------------- ports


@pytest.mark.fast
def test_ports_agree_between_scripts_configs_and_readme() -> None:
    readme = (SITL / "README.md").read_text()
    theirs = {"PX4_API_PORT", "PX4_CAMERA_LOCAL_PORT", "PX4_GIMBAL_LOCAL_PORT",
              "PX4_SIH_DISPLAY_LOCAL_PORT"}  # fmt: skip
    for script, config in (("run-ardupilot.sh", "ardupilot.yaml"), ("run-px4.sh", "px4.yaml")):
        ports = _readonly_ports(SITL / script)
        cfg = load_config(SITL / config)
        assert ports["DAEMON_TELEMETRY_PORT"] == _port(cfg.mavlink.url), script
        assert ports["DAEMON_MAVSDK_PORT"] == _port(cfg.mavsdk.url), script
        assert {ports[k] for k in theirs & ports.keys()} <= PX4_SITL_PORTS
        ours = [v for k, v in ports.items() if k not in theirs]
        assert len(ours) == len(set(ours)) >= 3, script
        forbidden = {GCS_PORT} | MAVPROXY_EXTRA_PORTS | PX4_SITL_PORTS | ARDUPILOT_SITL_TCP_PORTS
        assert not set(ours) & forbidden, script
        for port in ours:
            assert str(port) in readme, f"{script}: port {port} not in sitl/README.md"
    # The ArduPilot SITL serial ports point where the daemon listens.
    ap = (SITL / "run-ardupilot.sh").read_text()
    assert "telemetry_port=$((DAEMON_TELEMETRY_PORT + port_offset))" in ap
    assert "mavsdk_port=$((DAEMON_MAVSDK_PORT + port_offset))" in ap
    assert "--serial2=udpclient:127.0.0.1:$telemetry_port" in ap
    assert "--serial5=udpclient:127.0.0.1:$mavsdk_port" in ap


# --------------------------------------------------------------------------- scenarios


@pytest.mark.fast
@pytest.mark.parametrize("name", SCENARIOS)
def test_scenario_loads_and_places_at_the_ownship(name: str) -> None:
    scenario = load_scenario(SITL / "scenarios" / name)
    assert scenario.origin is None  # placed with --origin-from-ownship
    pos = GlobalPosition(
        system_id=1,
        time_boot_ms=1000,
        lat_deg=-35.36,
        lon_deg=149.17,
        alt_msl_m=704.0,
        relative_alt_m=120.0,
        velocity_ned_mps=(22.0, 0.0, 0.0),
        heading_deg=0.0,
    )
    placement = placement_from_ownship(scenario, pos, 0.0)
    assert placement.z_offset_m == pytest.approx(704.0 - scenario.start_m[2])
    raw = scenario.to_request().intruders
    placed = scenario_intruders(scenario, placement)
    assert len(placed) == len(raw) >= 1
    for r, i in zip(raw, placed, strict=True):
        # Altitudes move with the ownship (the start node is at its 704 m AMSL) ...
        assert i.position_m[2] == pytest.approx(r.position_m[2] + 704.0 - scenario.start_m[2])
        # ... and every intruder starts within a few km, where a SITL plane meets it.
        assert math.hypot(i.position_m[0], i.position_m[1]) < 8_000.0
        assert i.velocity_mps == r.velocity_mps


@pytest.mark.parametrize("name", SCENARIOS)
def test_scenario_is_a_conflict_that_the_planner_solves(name: str) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "sepassured", "plan", str(SITL / "scenarios" / name)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0.00 s in loss of separation" in r.stdout


@pytest.mark.fast
@pytest.mark.parametrize("name", ["zurich-north.waypoints", "cmac-north.waypoints"])
def test_missions_load(name: str) -> None:
    items = read_wpl((SITL / "missions" / name).read_text(), source=name)
    assert items[0].seq == 0 and items[0].command == 16  # ArduPilot-style home at seq 0
    assert [it.seq for it in items] == list(range(len(items)))
    assert len(items) >= 5


# --------------------------------------------------------------------------- parameters


@pytest.mark.fast
@pytest.mark.parametrize("name", PARAM_FILES)
def test_parameter_files_have_no_duplicates(name: str) -> None:
    params = _params(SITL / name)
    names = [n for n, _ in params]
    assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)
    for n, v in params:
        assert re.fullmatch(r"[A-Z][A-Z0-9_]{0,15}", n), n  # 16-character MAVLink param ids
        float(v)


@pytest.mark.fast
def test_parameter_values_the_readme_relies_on() -> None:
    ap = dict(_params(SITL / "ardupilot.parm"))
    assert ap["AVD_ENABLE"] == "0" and ap["ADSB_TYPE"] == "0" and ap["SYSID_THISMAV"] == "1"
    assert all(ap[f"SERIAL{n}_PROTOCOL"] == "2" for n in (1, 2, 5))
    assert float(ap["SR2_POSITION"]) >= 2  # the daemon calls a position older than 2 s stale
    sim = dict(_params(SITL / "ardupilot-simadsb.parm"))
    assert sim["ADSB_TYPE"] == "1" and int(sim["SIM_ADSB_COUNT"]) >= 0
    px4 = dict(_params(SITL / "px4-params.txt"))
    assert px4["NAV_TRAFF_AVOID"] == "0" and px4["MIS_TKO_LAND_REQ"] == "0"


# --------------------------------------------------------------------------- scripts


@pytest.mark.fast
@pytest.mark.parametrize("name", SCRIPTS)
def test_script_parses(name: str) -> None:
    r = subprocess.run(["bash", "-n", str(SITL / name)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert os.access(SITL / name, os.X_OK)
    text = (SITL / name).read_text()
    assert text.startswith("#!/usr/bin/env bash\n")
    assert "\nset -euo pipefail\n" in text


@pytest.mark.fast
@pytest.mark.parametrize("name", SCRIPTS)
def test_script_is_shellcheck_clean(name: str) -> None:
    shellcheck = shutil.which("shellcheck")
    if shellcheck is None:
        pytest.skip("shellcheck is not installed (apt-get install shellcheck)")
    # -x follows the shared functions the script sources (sitl/common.sh)
    r = subprocess.run([shellcheck, "-x", str(SITL / name)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout


def _fake_ardupilot(root: Path, *, v47: bool) -> Path:
    ap = root / "ardupilot"
    (ap / "Tools" / "autotest").mkdir(parents=True)
    (ap / "ArduPlane").mkdir()
    (ap / "Tools" / "autotest" / "sim_vehicle.py").write_text("")
    name = "MAV_SYSID" if v47 else "SYSID_THISMAV"
    (ap / "ArduPlane" / "Parameters.cpp").write_text(f'GSCALAR(sysid, "{name}", 1),\n')
    return ap


def _run(cmd: list[str], env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        cmd, capture_output=True, text=True, timeout=60, env={**os.environ, **(env or {})}
    )


@pytest.mark.fast
@pytest.mark.parametrize("v47", [False, True])
def test_ardupilot_dry_run_prints_the_documented_commands(tmp_path: Path, v47: bool) -> None:
    ap = _fake_ardupilot(tmp_path, v47=v47)
    logs = tmp_path / "logs"
    r = _run(
        [
            str(SITL / "run-ardupilot.sh"),
            str(ap),
            "--dry-run",
            "--traffic",
            "sim",
            "--inject-delay",
            "0",
        ],
        {"SITL_LOG_DIR": str(logs)},
    )
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "-v ArduPlane -N -w --add-param-file" in out
    assert "--serial2=udpclient:127.0.0.1:14591" in out
    assert "--serial5=udpclient:127.0.0.1:14592" in out
    assert "--out 127.0.0.1:14593 --out 127.0.0.1:14594" in out
    assert f"run --config {SITL / 'ardupilot.yaml'}" in out
    boot = dict(_params(logs / "sepassured-boot.parm"))
    # --traffic sim: the overlay's values replace the base file's, once each.
    assert boot["ADSB_TYPE"] == "1" and boot["SIM_ADSB_COUNT"] == "5" and boot["AVD_ENABLE"] == "0"
    names = [n for n, _ in _params(logs / "sepassured-boot.parm")]
    assert len(names) == len(set(names))
    if v47:
        assert "parameter names 4.7" in out
        assert (
            boot["MAV_SYSID"] == "1" and boot["MAV3_POSITION"] == "5" and boot["MAV4_ADSB"] == "0"
        )
        assert not any(n.startswith("SR") or n == "SYSID_THISMAV" for n in names)
    else:
        assert boot["SYSID_THISMAV"] == "1" and boot["SR2_POSITION"] == "5"


@pytest.mark.fast
def test_ardupilot_inject_dry_run(tmp_path: Path) -> None:
    ap = _fake_ardupilot(tmp_path, v47=False)
    r = _run(
        [str(SITL / "run-ardupilot.sh"), "--dry-run", "--inject-delay", "0", "--seed", "3"],
        {"SITL_LOG_DIR": str(tmp_path / "logs"), "ARDUPILOT_DIR": str(ap)},
    )
    assert r.returncode == 0, r.stderr
    assert (
        f"inject {SITL / 'scenarios' / 'sitl_head_on.yaml'} --to udpin:127.0.0.1:14593"
        " --origin-from-ownship --mission-from udpin://127.0.0.1:14594 --seed 3" in r.stdout
    )
    boot = dict(_params(tmp_path / "logs" / "sepassured-boot.parm"))
    assert boot["ADSB_TYPE"] == "0" and "SIM_ADSB_COUNT" not in boot


@pytest.mark.fast
def test_px4_dry_run_prints_the_documented_commands(tmp_path: Path) -> None:
    px4 = tmp_path / "PX4-Autopilot"
    px4.mkdir()
    (px4 / "Makefile").write_text("")
    r = _run(
        [str(SITL / "run-px4.sh"), str(px4), "--dry-run", "--inject-delay", "0"],
        {"SITL_LOG_DIR": str(tmp_path / "logs")},
    )
    assert r.returncode == 0, r.stderr
    out = r.stdout
    build = f"{px4}/build/px4_sitl_default"
    client = f"{build}/bin"
    # not built yet: make px4_sitl_default; then px4 -d (no pxh> shell), home at 0 m
    assert f"make -C {px4} px4_sitl_default" in out
    assert (
        f"env PX4_SIM_MODEL=sihsim_airplane PX4_SIMULATOR=sihsim PX4_HOME_ALT=0 "
        f"{build}/bin/px4 -d {build}/etc -w {tmp_path / 'logs' / 'px4'}" in out
    )
    for gone in ("NO_PXH", "sitl_run.sh", "px4_sitl_sih", "HEADLESS"):
        assert gone not in out and gone not in (SITL / "run-px4.sh").read_text()
    for name, value in _params(SITL / "px4-params.txt"):
        assert f"{client}/px4-param --instance 0 set {name} {value}" in out
    for port in (14280, 13030, 19450):
        assert f"px4-mavlink --instance 0 stop -u {port}" in out
    for local, remote in ((14691, 14591), (14692, 14592), (14693, 14593)):
        assert (
            f"px4-mavlink --instance 0 start -x -u {local} -o {remote} -t 127.0.0.1 -m onboard"
            in out
        )
    assert f"run --config {SITL / 'px4.yaml'}" in out
    assert (
        "--to udpin:127.0.0.1:14593 --origin-from-ownship --mission-from udpin://127.0.0.1:14540"
        in out
    )


@pytest.mark.fast
@pytest.mark.parametrize(
    "bad", [["--traffic", "sometimes"], ["--param-names", "4.2"], ["--frobnicate"]]
)
def test_ardupilot_script_rejects_bad_options(tmp_path: Path, bad: list[str]) -> None:
    r = _run([str(SITL / "run-ardupilot.sh"), str(tmp_path), "--dry-run", *bad])
    assert r.returncode == 2
    assert "run-ardupilot.sh:" in r.stderr


@pytest.mark.fast
def test_scripts_need_a_checkout(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("ARDUPILOT_DIR", "PX4_DIR")}
    for script in SCRIPTS:
        r = subprocess.run(
            [str(SITL / script)], capture_output=True, text=True, env=env, timeout=30
        )
        assert r.returncode == 2 and "checkout" in r.stderr, script
        r = subprocess.run(
            [str(SITL / script), str(tmp_path / "nothing")],
            capture_output=True,
            text=True,
            env=env,
            timeout=30,
        )
        assert r.returncode == 2 and "not found" in r.stderr, script


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_ardupilot_script_stops_every_child(tmp_path: Path) -> None:
    """A fake sim_vehicle.py (which starts a grandchild, as sim_vehicle starts SITL and
    MAVProxy) and a fake sepassured stand in; SIGTERM to the script must end them all."""
    ap = _fake_ardupilot(tmp_path, v47=False)
    pids = tmp_path / "pids"
    pids.mkdir()
    (ap / "Tools" / "autotest" / "sim_vehicle.py").write_text(
        textwrap.dedent(f"""\
            #!/usr/bin/env bash
            sleep 300 &
            echo $! > {pids}/grandchild
            echo $$ > {pids}/sim_vehicle
            echo "Detected vehicle 1:1 on link 0"
            wait
            """)
    )
    (ap / "Tools" / "autotest" / "sim_vehicle.py").chmod(0o755)
    fake = tmp_path / "fake-sepassured"
    fake.write_text(f"#!/usr/bin/env bash\necho $$ > {pids}/$1\nexec sleep 300\n")
    fake.chmod(0o755)
    proc = subprocess.Popen(
        [str(SITL / "run-ardupilot.sh"), str(ap), "--inject-delay", "0"],
        env={**os.environ, "SITL_LOG_DIR": str(tmp_path / "logs"), "SEPASSURED": str(fake)},
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    wanted = {"grandchild", "sim_vehicle", "run", "inject"}
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not wanted <= {p.name for p in pids.iterdir()}:
            time.sleep(0.1)
        assert wanted <= {p.name for p in pids.iterdir()}, list(pids.iterdir())
        children = {name: int((pids / name).read_text()) for name in wanted}
        assert all(_pid_alive(p) for p in children.values())
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143, out
    assert "stopping process group" in out
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and any(_pid_alive(p) for p in children.values()):
        time.sleep(0.05)
    assert not [n for n, p in children.items() if _pid_alive(p)], out


# --------------------------------------------------------------------------- README


@pytest.mark.fast
def test_readme_mentions_only_files_that_exist() -> None:
    readme = (SITL / "README.md").read_text()
    # repository paths: sitl/... not inside another path (build/sitl/bin/arduplane)
    paths = set(re.findall(r"(?<![\w/])sitl/[\w./-]+\w", readme))
    assert paths
    missing = [p for p in sorted(paths) if not (SITL.parent / p).exists()]
    assert not missing
    for needed in (
        "SIM_ADSB_COUNT",
        "SIM_ADSB_ALT",
        "AVD_ENABLE",
        "MAV_SYSID",
        "SYSID_THISMAV",
        "NAV_TRAFF_AVOID",
        "MIS_TKO_LAND_REQ",
        "sepassured sim-autopilot",
        "sepassured demo",
        "STATUSTEXT",
        "COLLISION",
    ):
        assert needed in readme, needed


def test_px4_script_configures_px4_once_it_answers_then_stops_everything(tmp_path: Path) -> None:
    """A fake ``bin/px4`` (PX4 SITL: logs its startup line and stays up) and fake
    ``px4-param`` / ``px4-mavlink`` clients record what the script asks of PX4: the
    parameters and links come after the startup script, in the README's order; the
    injector waits for the leg (no terminal, no --inject-delay); SIGTERM then ends every
    child."""
    px4 = tmp_path / "PX4-Autopilot"
    build = px4 / "build" / "px4_sitl_default"
    (build / "bin").mkdir(parents=True)
    (build / "etc").mkdir()
    (px4 / "Makefile").write_text("")
    calls = tmp_path / "calls"
    pids = tmp_path / "pids"
    pids.mkdir()
    scripts = {
        build / "bin" / "px4": f"""\
            #!/usr/bin/env bash
            echo "px4 $* SIM=$PX4_SIM_MODEL ALT=$PX4_HOME_ALT PWD=$PWD" >> {calls}
            echo $$ > {pids}/px4
            echo "INFO  [px4] Startup script returned successfully"
            exec sleep 300
            """,
        build / "bin" / "px4-param": f"""\
            #!/usr/bin/env bash
            [ -f {pids}/px4 ] || exit 1  # like PX4's client before the server runs
            echo "px4-param $*" >> {calls}
            """,
        build / "bin" / "px4-mavlink": f"""\
            #!/usr/bin/env bash
            echo "px4-mavlink $*" >> {calls}
            """,
        tmp_path / "fake-sepassured": f"""\
            #!/usr/bin/env bash
            echo $$ > {pids}/$1
            echo "sepassured $*" >> {calls}
            exec sleep 300
            """,
    }
    for path, text in scripts.items():
        path.write_text(textwrap.dedent(text))
        path.chmod(0o755)
    logs = tmp_path / "logs"
    proc = subprocess.Popen(
        [str(SITL / "run-px4.sh"), str(px4)],
        env={
            **os.environ,
            "SITL_LOG_DIR": str(logs),
            "SEPASSURED": str(tmp_path / "fake-sepassured"),
        },
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    wanted = {"px4", "run", "inject"}
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not wanted <= {p.name for p in pids.iterdir()}:
            time.sleep(0.1)
        assert wanted <= {p.name for p in pids.iterdir()}, list(pids.iterdir())
        children = {name: int((pids / name).read_text()) for name in wanted}
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143, out
    lines = calls.read_text().splitlines()
    # px4 -d in a fresh working directory of the run (no stored parameters or dataman)
    assert lines[0] == (
        f"px4 -d {build}/etc -w {logs}/px4 SIM=sihsim_airplane ALT=0 PWD={logs}/px4"
    )
    sets = [i for i, ln in enumerate(lines) if ln.startswith("px4-param --instance 0 set ")]
    links = [i for i, ln in enumerate(lines) if ln.startswith("px4-mavlink")]
    daemon = next(i for i, ln in enumerate(lines) if ln.startswith("sepassured run "))
    inject = next(ln for ln in lines if ln.startswith("sepassured inject "))
    assert "--wait-leg" in inject.split()
    assert min(sets) > 0 and max(sets) < min(links) and max(links) < daemon
    assert out.index(f"run --config {SITL / 'px4.yaml'}") < out.index(" inject ")
    assert len(sets) == len(_params(SITL / "px4-params.txt"))
    assert [ln.split()[3] for ln in lines if ln.startswith("px4-mavlink")] == [
        "stop", "stop", "stop", "start", "start", "start"
    ]  # fmt: skip
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and any(_pid_alive(p) for p in children.values()):
        time.sleep(0.05)
    assert not [n for n, p in children.items() if _pid_alive(p)], out


@pytest.mark.fast
@pytest.mark.parametrize("script", SCRIPTS)
def test_port_offset_moves_every_port_of_ours_and_the_daemon_config(
    tmp_path: Path, script: str
) -> None:
    if script == "run-ardupilot.sh":
        checkout = _fake_ardupilot(tmp_path, v47=True)
    else:
        checkout = tmp_path / "PX4-Autopilot"
        checkout.mkdir()
        (checkout / "Makefile").write_text("")
    logs = tmp_path / "logs"
    r = _run(
        [str(SITL / script), str(checkout), "--dry-run", "--port-offset", "100"],
        {"SITL_LOG_DIR": str(logs)},
    )
    assert r.returncode == 0, r.stderr
    out = r.stdout
    for port in (14591, 14592, 14593):
        assert f"127.0.0.1:{port}" not in out and f"-o {port} " not in out
        assert str(port + 100) in out
    name = "ardupilot.yaml" if script == "run-ardupilot.sh" else "px4.yaml"
    cfg = load_config(logs / name)
    assert _port(cfg.mavlink.url) == 14691 and _port(cfg.mavsdk.url) == 14692
    assert f"run --config {logs / name}" in out
    if script == "run-px4.sh":
        for local in (14791, 14792, 14793):
            assert f"-u {local} " in out
    r = _run([str(SITL / script), str(checkout), "--dry-run", "--port-offset", "x"])
    assert r.returncode == 2 and "--port-offset" in r.stderr


def test_ardupilot_script_fails_loudly_when_sitl_does_not_come_up(tmp_path: Path) -> None:
    ap = _fake_ardupilot(tmp_path, v47=False)
    fake = ap / "Tools" / "autotest" / "sim_vehicle.py"
    fake.write_text("#!/usr/bin/env bash\necho 'building ...'\nexec sleep 300\n")
    fake.chmod(0o755)
    r = _run(
        [str(SITL / "run-ardupilot.sh"), str(ap), "--traffic", "none"],
        {"SITL_LOG_DIR": str(tmp_path / "logs"), "SITL_BOOT_WAIT_S": "1",
         "SEPASSURED": "/bin/false"},
    )  # fmt: skip
    assert r.returncode == 1
    assert "did not come up in 1 s" in r.stderr and "building ..." in r.stderr
    assert "run --config" not in r.stdout  # the daemon never started


@pytest.mark.fast
def test_the_47_parameter_file_is_the_46_one_renamed() -> None:
    """sitl/ardupilot-4.7.parm holds the settings of sitl/ardupilot.parm under the 4.7
    names (SYSID_THISMAV -> MAV_SYSID, SRn_* -> MAV<n+1>_*), nothing more or less."""

    def renamed(name: str) -> str:
        if name == "SYSID_THISMAV":
            return "MAV_SYSID"
        m = re.fullmatch(r"SR(\d+)_(\w+)", name)
        return f"MAV{int(m.group(1)) + 1}_{m.group(2)}" if m else name

    old = [(renamed(n), v) for n, v in _params(SITL / "ardupilot.parm")]
    assert old == _params(SITL / "ardupilot-4.7.parm")
