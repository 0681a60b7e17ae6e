"""How the evaluation starts each SITL headless and wires it up: the command line, the
environment, the boot parameters, and (PX4) the shell commands that add its links.

Links, all on 127.0.0.1 inside the run's own network namespace (:class:`Ports`):

=============  ===========================================  ==============================
port           ArduPlane SITL (the binary, no MAVProxy)     PX4 SIH (``px4 -d``)
=============  ===========================================  ==============================
14550          ``SERIAL0`` udpclient: the ground station    its GCS link (18570 -> 14550)
14591          ``SERIAL2`` udpclient: daemon telemetry      ``mavlink start -u 14691 -o``
14592          ``SERIAL5`` udpclient: daemon MAVSDK         ``mavlink start -u 14692 -o``
14593          ``SERIAL1`` udpclient: the injector          ``mavlink start -u 14693 -o``
=============  ===========================================  ==============================

14591 and 14592 are the taps (:mod:`sepassured.sitleval.tap`), which relay to the daemon
listening on 14601 and 14602. The injector's reports reach the daemon the way an ADS-B
receiver's would on a companion computer: into the autopilot, which forwards them
(ArduPilot with ``ADSB_TYPE 0``) or re-streams them (PX4) on its other links.

The ``sitl/`` kit of the repository holds the parameter files used here
(``sitl/ardupilot.parm`` or, for ArduPilot 4.7 and later, ``sitl/ardupilot-4.7.parm``;
``sitl/px4-params.txt``) and the daemon configs the run's config starts from.
"""

from __future__ import annotations

import math
import mmap
import os
import re
from pathlib import Path

from sepassured.errors import InputError, SitlError
from sepassured.model import frozen
from sepassured.model.missions import Flavour

KIT_DIR = Path(__file__).resolve().parents[2] / "sitl"
"""The repository's ``sitl/`` directory (the evaluation runs from a source checkout)."""
SITL_ENV = {"ardupilot": "SEPASSURED_SITL_ARDUPILOT", "px4": "SEPASSURED_SITL_PX4"}
"""Environment variables naming the SITL binary when ``--sitl`` does not."""
PX4_READY_LINE = "Startup script returned successfully"
"""What PX4 logs once its startup script has started every module and link."""
PX4_LINK_RATE = 2_000_000
"""Bytes/s each added PX4 link may use (loopback; PX4's own SITL links use 4,000,000)."""
PX4_UNUSED_LINKS = (14280, 13030, 19450)
"""SITL's camera, gimbal and SIH-display links: PX4 runs at most 6 MAVLink instances,
so these make room for the three the evaluation adds."""
PX4_LOCAL_PORTS = (14691, 14692, 14693)
"""PX4's own ends of the three added links (telemetry, MAVSDK, injector)."""


@frozen
class Ports:
    """UDP ports of one run (module docstring)."""

    gcs: int = 14550
    telemetry: int = 14591
    mavsdk: int = 14592
    inject: int = 14593
    daemon_telemetry: int = 14601
    daemon_mavsdk: int = 14602


@frozen
class Home:
    """Where the SITL aircraft starts, and which way it faces."""

    lat_deg: float
    lon_deg: float
    alt_msl_m: float
    heading_deg: float = 0.0


ARDUPLANE_HOME = Home(lat_deg=-35.363261, lon_deg=149.165230, alt_msl_m=584.0)
"""Canberra Model Aircraft Club, ``sim_vehicle.py``'s default location."""
PX4_HOME = Home(lat_deg=47.397742, lon_deg=8.545594, alt_msl_m=0.0)
"""PX4's default home (Zurich) at 0 m: with its default 489 m the SIH plane stalls after
its take-off item."""
HOMES: dict[Flavour, Home] = {"ardupilot": ARDUPLANE_HOME, "px4": PX4_HOME}


@frozen
class Wind:
    """A steady simulated wind: its speed and the direction it blows *from*."""

    speed_mps: float
    from_deg: float

    @classmethod
    def parse(cls, text: str) -> Wind:
        """``SPEED@FROM_DEG`` (``8@90``: 8 m/s from the east); InputError otherwise."""
        m = re.fullmatch(r"\s*([0-9.]+)\s*@\s*(-?[0-9.]+)\s*", text)
        if m is None:
            raise InputError("--wind", "", f"expected SPEED@FROM_DEG (e.g. 8@90), got {text!r}")
        speed, direction = float(m.group(1)), float(m.group(2))
        if not (math.isfinite(speed) and 0 <= speed <= 50):
            raise InputError("--wind", "", f"expected a speed of 0..50 m/s, got {speed:g}")
        return cls(speed_mps=speed, from_deg=direction % 360.0)

    def text(self) -> str:
        return f"{self.speed_mps:g}@{self.from_deg:g}"


@frozen
class Launch:
    """How to start one SITL: ``argv`` in ``cwd`` with ``env`` added; once its log shows
    ``ready`` (empty: at once) run each of ``setup``."""

    argv: tuple[str, ...]
    cwd: Path
    env: dict[str, str]
    ready: str = ""
    setup: tuple[tuple[str, ...], ...] = ()


def sitl_binary(flavour: Flavour, given: str | None) -> Path:
    """The SITL binary: ``--sitl`` or the flavour's environment variable (InputError when
    neither names an executable file)."""
    text = given or os.environ.get(SITL_ENV[flavour], "")
    key = "--sitl" if given else SITL_ENV[flavour]
    if not text:
        raise InputError(
            "--sitl",
            "",
            f"give the {flavour} SITL binary (--sitl PATH or {SITL_ENV[flavour]}): "
            + (
                "build/sitl/bin/arduplane"
                if flavour == "ardupilot"
                else "build/px4_sitl_default/bin/px4"
            )
            + " of a built checkout",
        )
    path = Path(text).expanduser()
    if not path.is_file() or not os.access(path, os.X_OK):
        raise InputError(key, "", f"{path}: not an executable file")
    return path.resolve()


def kit_file(name: str) -> Path:
    """A file of the repository's ``sitl/`` kit (SitlError when the kit is not there)."""
    path = KIT_DIR / name
    if not path.is_file():
        raise SitlError(f"{path}: missing: sitl-eval runs from a source checkout with its sitl/")
    return path


def ardupilot_param_names(binary: Path) -> str:
    """``4.7`` when the binary knows ``MAV_SYSID`` and not ``SYSID_THISMAV`` (ArduPilot 4.7
    moved the MAVLink parameters into the GCS library), else ``4.6``. Parameter names are
    strings in the binary's parameter tables."""
    with binary.open("rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as data:
        old = data.find(b"SYSID_THISMAV\0") >= 0
        new = data.find(b"MAV_SYSID\0") >= 0
    return "4.7" if new and not old else "4.6"


def read_params(path: Path) -> list[tuple[str, str]]:
    """``NAME VALUE`` lines of a parameter file (``#`` starts a comment)."""
    out = []
    for line in path.read_text(encoding="utf-8").splitlines():
        words = line.split("#", 1)[0].split()
        if len(words) >= 2:
            out.append((words[0], words[1]))
    return out


def ardupilot_launch(
    binary: Path, run_dir: Path, ports: Ports, home: Home, wind: Wind | None
) -> Launch:
    """ArduPlane SITL, the binary itself (no ``sim_vehicle.py``, no MAVProxy): the
    autotest ``plane`` model and its defaults, then the kit's parameters (and the wind),
    written to ``run_dir/boot.parm``; ``-w`` wipes what an earlier run stored."""
    tree = binary.parents[3]  # TREE/build/sitl/bin/arduplane
    model_parm = tree / "Tools" / "autotest" / "models" / "plane.parm"
    if not model_parm.is_file():
        raise SitlError(
            f"{model_parm}: missing: --sitl should be build/sitl/bin/arduplane inside an "
            "ArduPilot tree"
        )
    kit = "ardupilot-4.7.parm" if ardupilot_param_names(binary) == "4.7" else "ardupilot.parm"
    lines = [f"# {kit_file(kit)}", kit_file(kit).read_text(encoding="utf-8")]
    if wind is not None:
        lines += [
            "# sitl-eval --wind",
            f"SIM_WIND_SPD {wind.speed_mps:g}",
            f"SIM_WIND_DIR {wind.from_deg:g}",
        ]
    boot = run_dir / "boot.parm"
    boot.write_text("\n".join(lines) + "\n", encoding="utf-8")
    udp = "udpclient:127.0.0.1:"
    argv = (
        str(binary),
        "--model",
        "plane",
        "--speedup",
        "1",
        "-w",
        "-I0",
        "--defaults",
        f"{model_parm},{boot}",
        "--home",
        f"{home.lat_deg},{home.lon_deg},{home.alt_msl_m:g},{home.heading_deg:g}",
        "--serial0",
        f"{udp}{ports.gcs}",
        "--serial1",
        f"{udp}{ports.inject}",
        "--serial2",
        f"{udp}{ports.telemetry}",
        "--serial5",
        f"{udp}{ports.mavsdk}",
    )
    return Launch(argv=argv, cwd=run_dir, env={})


def px4_launch(binary: Path, run_dir: Path, ports: Ports, home: Home) -> Launch:
    """PX4 SITL with the SIH airplane, ``px4 -d`` (no ``pxh>`` shell), working in
    ``run_dir`` (so its ``parameters.bson`` and ``dataman`` start empty), then the kit's
    parameters and the three links, through PX4's client commands."""
    etc = binary.parent.parent / "etc"  # build/px4_sitl_default/{bin,etc}
    if not (etc / "init.d-posix" / "rcS").is_file():
        raise SitlError(
            f"{etc}/init.d-posix/rcS: missing: --sitl should be "
            "build/px4_sitl_default/bin/px4 of a PX4 build"
        )
    client = binary.parent

    def cmd(module: str, *args: object) -> tuple[str, ...]:
        return (str(client / f"px4-{module}"), "--instance", "0", *(str(a) for a in args))

    setup = [cmd("param", "set", n, v) for n, v in read_params(kit_file("px4-params.txt"))]
    setup += [cmd("mavlink", "stop", "-u", port) for port in PX4_UNUSED_LINKS]
    remote = (ports.telemetry, ports.mavsdk, ports.inject)
    forward = (True, False, True)  # -f: pass the injector's reports on, as they are
    for local, port, fwd in zip(PX4_LOCAL_PORTS, remote, forward, strict=True):
        args: list[object] = ["start", "-x", "-u", local, "-o", port, "-t", "127.0.0.1"]
        args += ["-m", "onboard", "-r", PX4_LINK_RATE] + (["-f"] if fwd else [])
        setup.append(cmd("mavlink", *args))
    env = {
        "PX4_SIM_MODEL": "sihsim_airplane",
        "PX4_SIMULATOR": "sihsim",
        "PX4_HOME_LAT": f"{home.lat_deg}",
        "PX4_HOME_LON": f"{home.lon_deg}",
        "PX4_HOME_ALT": f"{home.alt_msl_m:g}",
    }
    return Launch(
        argv=(str(binary), "-d", str(etc), "-w", str(run_dir)),
        cwd=run_dir,
        env=env,
        ready=PX4_READY_LINE,
        setup=tuple(setup),
    )
