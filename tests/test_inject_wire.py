"""``sepassured inject`` end to end: real ADSB_VEHICLE bytes over loopback UDP, decoded
with the project's codec, compared with the scenario's true intruder tracks."""

from __future__ import annotations

import asyncio
import dataclasses
import math
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from collections.abc import Sequence
from pathlib import Path
from typing import cast

import numpy as np
import pytest

from sepassured.errors import InputError, LinkError, ScenarioError
from sepassured.geo import PathFrame
from sepassured.inject import Injector, placement_from_origin, scenario_intruders
from sepassured.mavlink.codec import MavCodec
from sepassured.model.events import AdsbFlag, GlobalPosition, Heartbeat, TrafficReport
from sepassured.model.plan import IntruderState
from sepassured.scenario import bundled_scenario_path, load_scenario, parse_scenario
from sepassured.units import FT_M

ORIGIN = (40.2338, -111.6585, 1400.0, 30.0)

SCENARIO_NO_ORIGIN = textwrap.dedent(
    """
    name: inject-test
    units: {length: m, speed: m/s, vertical_speed: m/s, time: s}
    separation: {horizontal: 1200, vertical: 150}
    ownship: {start: [0, 0, 1500], end: [0, 20000, 1500], speed: 15}
    planner: {nodes: 20}
    adsb: {rate: 1, nacp: 8, nacv: 1}
    intruders:
      - {id: head-on, position: [0, 20000, 1500], velocity: [0, -30, 0]}
      - {id: crossing, position: [8000, 9000, 1600], velocity: [-40, 0, -1.5]}
      - {id: climber, position: [-3000, 2000, 1200], velocity: [10, 10, 2.5]}
    """
)
SCENARIO = SCENARIO_NO_ORIGIN + (
    f"origin: {{lat_deg: {ORIGIN[0]}, lon_deg: {ORIGIN[1]}, alt_msl_m: {ORIGIN[2]}, "
    f"course_deg: {ORIGIN[3]}}}\n"
)


@pytest.fixture
def scenario_file(tmp_path: Path) -> Path:
    path = tmp_path / "inject.yaml"
    path.write_text(SCENARIO)
    return path


def truth_frame() -> PathFrame:
    return PathFrame.from_origin(*ORIGIN)


def truth_intruders() -> dict[str, IntruderState]:
    """The test's own reading of the scenario (not the injector's)."""
    return {
        "head-on": IntruderState(
            id="head-on", position_m=(0, 20000, 1500), velocity_mps=(0, -30, 0)
        ),
        "crossing": IntruderState(
            id="crossing", position_m=(8000, 9000, 1600), velocity_mps=(-40, 0, -1.5)
        ),
        "climber": IntruderState(
            id="climber", position_m=(-3000, 2000, 1200), velocity_mps=(10, 10, 2.5)
        ),
    }


class Receiver(asyncio.DatagramProtocol):
    """A loopback UDP socket decoding everything with the project's codec."""

    def __init__(self) -> None:
        self.codec = MavCodec(system_id=200, component_id=1)
        self.reports: list[tuple[float, TrafficReport]] = []
        self.heartbeats: list[Heartbeat] = []
        self.transport: asyncio.DatagramTransport | None = None
        self.peer: tuple[str, int] | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)  # a datagram endpoint's

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.peer = addr
        now = asyncio.get_running_loop().time()
        for event in self.codec.feed(data, datagram=True):
            if isinstance(event, TrafficReport):
                self.reports.append((now, event))
            elif isinstance(event, Heartbeat):
                self.heartbeats.append(event)

    @property
    def port(self) -> int:
        assert self.transport is not None
        return int(self.transport.get_extra_info("sockname")[1])


_OPEN: list[asyncio.DatagramTransport] = []


async def receiver() -> Receiver:
    loop = asyncio.get_running_loop()
    transport, proto = await loop.create_datagram_endpoint(Receiver, local_addr=("127.0.0.1", 0))
    _OPEN.append(transport)
    return proto


async def settle() -> None:
    """Let the last datagrams arrive, then close the test's sockets."""
    await asyncio.sleep(0.05)
    while _OPEN:
        _OPEN.pop().close()
    await asyncio.sleep(0)


def path_error(
    frame: PathFrame, report: TrafficReport, truth: IntruderState, t: float
) -> tuple[float, float]:
    x, y, z = frame.to_path(report.lat_deg, report.lon_deg, report.altitude_m)
    tx, ty, tz = truth.position_at(t)
    return math.hypot(x - tx, y - ty), z - tz


def check_velocity(frame: PathFrame, r: TrafficReport, truth: IntruderState, tol: float) -> None:
    assert r.heading_deg is not None and r.ground_speed_mps is not None
    assert r.vertical_speed_mps is not None
    c = math.radians(r.heading_deg)
    v_n, v_e = r.ground_speed_mps * math.cos(c), r.ground_speed_mps * math.sin(c)
    vx, vy, _ = frame.velocity_to_path(r.lat_deg, r.lon_deg, v_n, v_e, 0.0)
    assert math.hypot(vx - truth.velocity_mps[0], vy - truth.velocity_mps[1]) < tol
    assert abs(r.vertical_speed_mps - truth.velocity_mps[2]) < max(tol, 0.011)


@pytest.mark.fast
def test_perfect_reports_arrive_at_the_true_positions(scenario_file: Path) -> None:
    async def main() -> tuple[Receiver, Injector]:
        rx = await receiver()
        inj = Injector(
            load_scenario(scenario_file),
            f"udpout:127.0.0.1:{rx.port}",
            perfect=True,
            duration_s=5.0,
            time_scale=25.0,
            record=True,
        )
        await inj.run()
        await settle()
        return rx, inj

    rx, inj = asyncio.run(main())
    assert inj.stats.ticks == 6 and inj.stats.sent == 18 and inj.stats.dropped == 0
    assert len(rx.reports) == 18 == len(inj.history)
    frame, truth = truth_frame(), truth_intruders()
    callsigns = {"head-on": "HEADON", "crossing": "CROSSING", "climber": "CLIMBER"}
    for (_when, got), sent in zip(rx.reports, inj.history, strict=True):
        intruder = truth[sent.intruder_id]
        horizontal, vertical = path_error(frame, got, intruder, sent.t_s)
        assert horizontal < 0.02, (sent, horizontal)  # degE7 on the wire: ~1 cm
        assert abs(vertical) < 0.002  # mm on the wire
        check_velocity(frame, got, intruder, tol=0.02)
        assert got.callsign == callsigns[sent.intruder_id]
        assert got.system_id == 1 and got.component_id == 156
        flags = AdsbFlag(got.flags)
        assert AdsbFlag.SIMULATED in flags and AdsbFlag.VALID_COORDS in flags
        assert AdsbFlag.VALID_VELOCITY in flags and AdsbFlag.VALID_HEADING in flags
        assert got.icao_address == sent.report.icao_address
    assert sorted({r.icao_address for _, r in rx.reports}) == [0xF10000, 0xF10001, 0xF10002]
    assert [h.vehicle_type for h in rx.heartbeats[:1]] == [18]  # our onboard heartbeat


def test_noisy_reports_stay_within_the_nacp_bounds(scenario_file: Path) -> None:
    async def main() -> tuple[Receiver, Injector]:
        rx = await receiver()
        inj = Injector(
            load_scenario(scenario_file),
            f"udpout:127.0.0.1:{rx.port}",
            seed=5,
            duration_s=60.0,
            time_scale=200.0,
            record=True,
        )
        await inj.run()
        await settle()
        return rx, inj

    rx, inj = asyncio.run(main())
    assert inj.stats.ticks == 61
    assert inj.stats.sent + inj.stats.dropped == 183
    assert len(rx.reports) == inj.stats.sent
    frame, truth = truth_frame(), truth_intruders()
    errors = []
    for (_when, got), sent in zip(rx.reports, inj.history, strict=True):
        horizontal, vertical = path_error(frame, got, truth[sent.intruder_id], sent.t_s)
        errors.append(horizontal)
        assert horizontal < 2 * 92.6  # P(Rayleigh beyond 2x its 95 % radius) ~ 1e-5
        assert abs(vertical) < 25.0  # 25 ft quanta plus a few metres, plus 0.6 s of climb
        assert got.altitude_m is not None
        steps = got.altitude_m / (25 * FT_M)
        assert abs(steps - round(steps)) < 1e-3
        assert got.simulated
    assert 10.0 < float(np.median(errors)) < 80.0  # Rayleigh median 1.18 sigma = 45 m


def test_rate_and_time_scale(scenario_file: Path) -> None:
    async def main() -> tuple[Receiver, Injector, float]:
        rx = await receiver()
        inj = Injector(
            load_scenario(scenario_file),
            f"udpout:127.0.0.1:{rx.port}",
            rate_hz=2.0,
            perfect=True,
            duration_s=4.0,
            time_scale=5.0,
        )
        start = asyncio.get_running_loop().time()
        await inj.run()
        wall = asyncio.get_running_loop().time() - start
        await settle()
        return rx, inj, wall

    rx, inj, wall = asyncio.run(main())
    assert inj.stats.per_intruder == {"head-on": 9, "crossing": 9, "climber": 9}
    assert 0.75 < wall < 1.5  # 4 scenario seconds at x5
    bursts = sorted({round(when, 2) for when, _ in rx.reports})
    first = [when for when, r in rx.reports if r.callsign == "HEADON"]
    gaps = np.diff(first)
    assert len(first) == 9 and len(bursts) >= 9
    assert float(np.median(gaps)) == pytest.approx(0.1, abs=0.03)  # 1 / (2 Hz x 5)


@pytest.mark.fast
def test_not_simulated_clears_the_flag(scenario_file: Path) -> None:
    async def main() -> Receiver:
        rx = await receiver()
        inj = Injector(
            load_scenario(scenario_file),
            f"udpout:127.0.0.1:{rx.port}",
            simulated=False,
            duration_s=0.0,
        )
        await inj.run()
        await settle()
        return rx

    rx = asyncio.run(main())
    assert rx.reports
    assert all(not r.simulated for _, r in rx.reports)


class FakeOwnship(Receiver):
    """A tiny autopilot on loopback: HEARTBEAT and GLOBAL_POSITION_INT (real bytes from
    the project's codec) to whoever spoke to it, and it records the ADS-B it hears."""

    LAT, LON, ALT = 47.3977, 8.5456, 488.0
    COURSE = 60.0

    def __init__(self) -> None:
        super().__init__()
        self.tx = MavCodec(system_id=1, component_id=1)
        self.targets: set[tuple[str, int]] = set()
        self.no_fix_first = 0
        """Send this many 0°, 0° positions first (an autopilot before its GNSS fix)."""

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.targets.add(addr)
        super().datagram_received(data, addr)

    def position(self) -> GlobalPosition:
        c = math.radians(self.COURSE)
        return GlobalPosition(
            time_boot_ms=1000,
            lat_deg=self.LAT,
            lon_deg=self.LON,
            alt_msl_m=self.ALT,
            relative_alt_m=100.0,
            velocity_ned_mps=(20.0 * math.cos(c), 20.0 * math.sin(c), 0.0),
            heading_deg=self.COURSE + 7.0,  # crabbing: the ground track is what counts
        )

    async def stream(self, targets: list[tuple[str, int]] | None = None) -> None:
        hb = self.tx.encode(
            Heartbeat(vehicle_type=1, autopilot=3, base_mode=129, custom_mode=10, system_status=4)
        )
        while True:
            position = self.position()
            if self.no_fix_first > 0 and self.targets:
                self.no_fix_first -= 1
                position = dataclasses.replace(position, lat_deg=0.0, lon_deg=0.0)
            pos = self.tx.encode(position)
            for addr in list(self.targets) + (targets or []):
                assert self.transport is not None
                self.transport.sendto(hb + pos, addr)
            await asyncio.sleep(0.05)


async def fake_ownship() -> FakeOwnship:
    loop = asyncio.get_running_loop()
    transport, proto = await loop.create_datagram_endpoint(FakeOwnship, local_addr=("127.0.0.1", 0))
    _OPEN.append(transport)
    return proto


def check_ownship_placement(
    fake_reports: Sequence[tuple[float, TrafficReport]], inj: Injector, scenario_start_z: float
) -> None:
    # the course the wire can carry: GLOBAL_POSITION_INT velocity is in whole cm/s
    c = math.radians(FakeOwnship.COURSE)
    course = math.degrees(math.atan2(round(2000 * math.sin(c)), round(2000 * math.cos(c))))
    frame = PathFrame.from_origin(FakeOwnship.LAT, FakeOwnship.LON, FakeOwnship.ALT, course)
    truth = truth_intruders()
    offset = FakeOwnship.ALT - scenario_start_z
    assert inj.placement is not None
    assert inj.placement.frame.course_deg == pytest.approx(60.0, abs=0.01)
    assert inj.placement.z_offset_m == pytest.approx(offset)
    assert len(fake_reports) == len(inj.history) > 0
    for (_when, got), sent in zip(fake_reports, inj.history, strict=True):
        intruder = truth[sent.intruder_id]
        x, y, z = frame.to_path(got.lat_deg, got.lon_deg, got.altitude_m)
        tx, ty, tz = intruder.position_at(sent.t_s)
        assert math.hypot(x - tx, y - ty) < 0.02  # degE7 on the wire
        assert z == pytest.approx(tz + offset, abs=0.002)


def test_origin_from_ownship_on_the_same_link(scenario_file: Path) -> None:
    async def main() -> tuple[FakeOwnship, Injector]:
        fake = await fake_ownship()
        fake.no_fix_first = 5
        streamer = asyncio.create_task(fake.stream())
        inj = Injector(
            parse_scenario(SCENARIO_NO_ORIGIN, "no-origin.yaml"),
            f"udpout:127.0.0.1:{fake.port}",
            origin_from_ownship=True,
            perfect=True,
            duration_s=3.0,
            time_scale=20.0,
            record=True,
            ownship_timeout_s=5.0,
        )
        await inj.run()
        await settle()
        streamer.cancel()
        return fake, inj

    fake, inj = asyncio.run(main())
    assert inj.stats.sent == 12
    check_ownship_placement(fake.reports, inj, 1500.0)


@pytest.mark.fast
def test_origin_from_ownship_on_a_separate_link(scenario_file: Path) -> None:
    async def main() -> tuple[Receiver, Injector]:
        rx = await receiver()
        fake = await fake_ownship()
        streamer = asyncio.create_task(fake.stream())
        inj = Injector(
            load_scenario(scenario_file),  # its origin is ignored in this mode
            f"udpout:127.0.0.1:{rx.port}",
            origin_from_ownship=True,
            from_url=f"udpout:127.0.0.1:{fake.port}",
            perfect=True,
            duration_s=2.0,
            time_scale=20.0,
            record=True,
            ownship_timeout_s=5.0,
        )
        await inj.run()
        await settle()
        streamer.cancel()
        assert fake.reports == []  # the ADS-B went to --to only
        return rx, inj

    rx, inj = asyncio.run(main())
    assert inj.stats.sent == 9
    check_ownship_placement(rx.reports, inj, 1500.0)


@pytest.mark.fast
def test_ownship_never_heard_is_a_link_error(scenario_file: Path) -> None:
    async def main() -> None:
        silent = await receiver()  # hears our heartbeats, never answers
        inj = Injector(
            load_scenario(scenario_file),
            f"udpout:127.0.0.1:{silent.port}",
            origin_from_ownship=True,
            ownship_timeout_s=0.3,
        )
        with pytest.raises(LinkError, match="no GLOBAL_POSITION_INT"):
            await inj.run()
        assert inj.stats.sent == 0
        await settle()

    asyncio.run(main())


@pytest.mark.fast
def test_bad_inputs_are_input_errors(scenario_file: Path) -> None:
    table3 = load_scenario(bundled_scenario_path("paper_table3"))
    with pytest.raises(ScenarioError, match="origin: missing"):
        Injector(table3, "udpout:127.0.0.1:9")
    with pytest.raises(InputError, match="--to"):
        Injector(load_scenario(scenario_file), "tcp:1.2.3.4")
    with pytest.raises(InputError, match="--rate"):
        Injector(load_scenario(scenario_file), "udpout:127.0.0.1:9", rate_hz=0.0)
    with pytest.raises(InputError, match="--time-scale"):
        Injector(load_scenario(scenario_file), "udpout:127.0.0.1:9", time_scale=-1.0)


@pytest.mark.fast
def test_placement_from_an_origin_off_the_start(tmp_path: Path) -> None:
    """A scenario whose start is not at its origin and whose path is not along y."""
    text = SCENARIO.replace(
        "start: [0, 0, 1500], end: [0, 20000, 1500]",
        "start: [1000, -500, 1500], end: [15142.1, 13642.1, 1500]",
    )
    scn = parse_scenario(text, "offset.yaml")
    placement = placement_from_origin(scn)
    base = truth_frame()
    lat, lon, _ = base.to_geodetic(1000.0, -500.0, 1400.0)
    assert placement.frame.origin.lat_deg == pytest.approx(lat, abs=1e-9)
    assert placement.frame.origin.lon_deg == pytest.approx(lon, abs=1e-9)
    assert placement.frame.course_deg == pytest.approx(30.0 + 45.0, abs=0.01)
    # every intruder lands where the scenario's own frame puts it
    for i, p in zip(scn.intruders, scenario_intruders(scn, placement), strict=True):
        want = base.to_geodetic(i.position_m[0], i.position_m[1], i.position_m[2])
        got = placement.frame.to_geodetic(*p.position_m)
        assert got[0] == pytest.approx(want[0], abs=2e-7)  # a couple of cm
        assert got[1] == pytest.approx(want[1], abs=2e-7)
        assert got[2] == pytest.approx(want[2])


# --------------------------------------------------------------------------- the CLI


def _udp_socket() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.2)
    return s


def _drain(sock: socket.socket, codec: MavCodec, until: float) -> list[TrafficReport]:
    out = []
    while time.monotonic() < until:
        try:
            data = sock.recv(65536)
        except TimeoutError:
            continue
        out += [e for e in codec.feed(data, datagram=True) if isinstance(e, TrafficReport)]
    return out


def _cli(*args: str) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "sepassured", "inject", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def test_cli_runs_for_a_duration(scenario_file: Path) -> None:
    with _udp_socket() as sock:
        port = sock.getsockname()[1]
        proc = _cli(
            str(scenario_file),
            "--to",
            f"udpout:127.0.0.1:{port}",
            "--perfect",
            "--duration",
            "3",
            "--time-scale",
            "10",
            "--seed",
            "1",
        )
        codec = MavCodec(system_id=200)
        reports = []
        deadline = time.monotonic() + 30
        while proc.poll() is None and time.monotonic() < deadline:
            reports += _drain(sock, codec, time.monotonic() + 0.2)
        reports += _drain(sock, codec, time.monotonic() + 0.3)
        _out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert len(reports) == 12
    assert "12 reports sent" in err and "done" in err
    assert "start node at 40.2338000, -111.6585000" in err


def test_cli_ctrl_c_is_a_clean_exit(scenario_file: Path) -> None:
    with _udp_socket() as sock:
        port = sock.getsockname()[1]
        proc = _cli(str(scenario_file), "--to", f"udpout:127.0.0.1:{port}", "--time-scale", "5")
        codec = MavCodec(system_id=200)
        reports: list[TrafficReport] = []
        deadline = time.monotonic() + 30
        while not reports and time.monotonic() < deadline:
            reports += _drain(sock, codec, time.monotonic() + 0.2)
        proc.send_signal(signal.SIGINT)
        _out, err = proc.communicate(timeout=10)
    assert reports
    assert proc.returncode == 0, err
    assert "interrupted" in err and "reports sent" in err
    assert "Traceback" not in err


@pytest.mark.fast
def test_cli_bad_input_exits_2() -> None:
    proc = _cli("paper_table3", "--to", "udpout:127.0.0.1:9", "--duration", "1")
    _out, err = proc.communicate(timeout=30)
    assert proc.returncode == 2
    assert "origin: missing" in err and "--origin-from-ownship" in err
    proc = _cli("paper_table3", "--to", "carrier-pigeon", "--origin-from-ownship")
    _out, err = proc.communicate(timeout=30)
    assert proc.returncode == 2 and "--to" in err


@pytest.mark.fast
def test_a_seed_reproduces_the_noisy_stream(scenario_file: Path) -> None:
    async def once(seed: int) -> list[TrafficReport]:
        rx = await receiver()
        inj = Injector(
            load_scenario(scenario_file),
            f"udpout:127.0.0.1:{rx.port}",
            seed=seed,
            duration_s=10.0,
            time_scale=200.0,
        )
        await inj.run()
        await settle()
        return [r for _, r in rx.reports]

    async def main() -> tuple[list[TrafficReport], ...]:
        return await once(3), await once(3), await once(4)

    a, b, c = asyncio.run(main())
    assert a and a == b
    assert a != c


TURNING = textwrap.dedent(
    f"""
    name: inject-turn
    units: {{length: m, speed: m/s, vertical_speed: ft/min, time: s}}
    separation: {{horizontal: 1200, vertical: 150}}
    ownship: {{start: [0, 0, 1500], end: [0, 20000, 1500], speed: 15}}
    planner: {{nodes: 20}}
    origin: {{lat_deg: {ORIGIN[0]}, lon_deg: {ORIGIN[1]}, alt_msl_m: {ORIGIN[2]},
              course_deg: {ORIGIN[3]}}}
    intruders:
      - id: turner
        position: [0, 5000, 1500]
        velocity: [0, 30, 0]
        manoeuvres:
          - {{start: 1, duration: 4, turn_rate: -10, vertical_speed: 600}}
    """
)


def _turner_truth(t: float) -> tuple[float, float, float]:
    """The test's own closed form of the scripted turn: north at 30 m/s, from 1 s to 5 s
    turning left at 10 deg/s climbing 600 ft/min, then straight and level."""
    w, v, vz = math.radians(-10.0), 30.0, 600 * FT_M / 60.0
    turn = min(max(t - 1.0, 0.0), 4.0)
    a = w * turn
    # heading psi(t) = w t (clockwise from north): x = v (1 - cos a) / w, y = v sin a / w
    x, y = v * (1.0 - math.cos(a)) / w, v * math.sin(a) / w
    after = max(t - 5.0, 0.0)
    x += v * math.sin(w * 4.0) * after
    y += v * math.cos(w * 4.0) * after
    return x, 5000.0 + 30.0 * min(t, 1.0) + y, 1500.0 + vz * turn


@pytest.mark.fast
def test_a_scripted_turn_is_flown_as_the_scenario_says(tmp_path: Path) -> None:
    path = tmp_path / "turn.yaml"
    path.write_text(TURNING)
    scenario = load_scenario(path)
    (m,) = scenario.manoeuvres
    assert (m.intruder, m.start_s, m.duration_s, m.turn_rate_dps) == ("turner", 1.0, 4.0, -10.0)
    assert m.vertical_speed_mps == pytest.approx(600 * FT_M / 60.0)

    async def main() -> tuple[Receiver, Injector]:
        rx = await receiver()
        inj = Injector(
            scenario, f"udpout:127.0.0.1:{rx.port}", perfect=True, duration_s=8.0,
            time_scale=40.0, record=True,
        )  # fmt: skip
        await inj.run()
        await settle()
        return rx, inj

    rx, inj = asyncio.run(main())
    assert len(rx.reports) == 9 == len(inj.history)
    frame = truth_frame()
    for (_when, got), sent in zip(rx.reports, inj.history, strict=True):
        x, y, z = frame.to_path(got.lat_deg, got.lon_deg, got.altitude_m)
        tx, ty, tz = _turner_truth(sent.t_s)
        # within what the 0.1-s integration step of a 10 deg/s turn at 30 m/s leaves
        assert math.hypot(x - tx, y - ty) < 1.5, (sent.t_s, x - tx, y - ty)
        assert abs(z - tz) < 0.35  # one 0.1-s integration step of the 3 m/s climb
    last = rx.reports[-1][1]
    assert last.heading_deg == pytest.approx((ORIGIN[3] - 40.0) % 360, abs=0.5)
    assert last.vertical_speed_mps == pytest.approx(0.0, abs=0.01)  # level after it


@pytest.mark.fast
@pytest.mark.parametrize(
    ("manoeuvres", "key", "problem"),
    [
        ("[{start: 1}]", "intruders[0].manoeuvres[0].duration", "missing"),
        ("[{start: 1, duration: 4, bank: 3}]", "intruders[0].manoeuvres[0].bank", "unknown"),
        (
            "[{start: 1, duration: 4, intruder: x}]",
            "intruders[0].manoeuvres[0].intruder",
            "unknown",
        ),
        ("[{start: 1, duration: 4, turn_rate: 90}]", "turn_rate", "30"),
        ("{start: 1}", "intruders[0].manoeuvres", "expected a list"),
    ],
)
def test_a_bad_manoeuvre_names_its_key(manoeuvres: str, key: str, problem: str) -> None:
    text = TURNING.replace(
        "    manoeuvres:\n      - {start: 1, duration: 4, turn_rate: -10, vertical_speed: 600}\n",
        f"    manoeuvres: {manoeuvres}\n",
    )
    assert text != TURNING
    with pytest.raises(ScenarioError) as err:
        parse_scenario(text, "turn.yaml")
    assert key in str(err.value) and problem in str(err.value), str(err.value)
