"""Loading and validating the daemon config: defaults, the shipped file, units, presets,
and an error naming file, key and problem for every kind of mistake."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import pytest

from sepassured.config import (
    SECTIONS,
    SEPARATION_PRESETS,
    Config,
    GuardianConfig,
    MavlinkConfig,
    SeparationConfig,
    ServiceConfig,
    default_config,
    load_config,
    parse_config,
    parse_config_text,
    section_keys,
)
from sepassured.errors import ConfigError, InputError
from sepassured.mission import MissionAdapterSettings
from sepassured.model.plan import PlannerSettings
from sepassured.model.tracks import OwnshipConfig, TrafficConfig
from sepassured.units import FPM_MPS, FT_M, KT_MPS, NMI_M

pytestmark = pytest.mark.fast

SHIPPED = Path(__file__).resolve().parents[1] / "config" / "sepassured.yaml"


def load_text(tmp_path: Path, text: str, name: str = "sepassured.yaml") -> Config:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return load_config(path)


def error_of(text: str) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        parse_config_text(text, "sepassured.yaml")
    return info.value


# --------------------------------------------------------------------------- defaults


def assert_same_values(got: object, want: object, path: str = "config") -> None:
    """Field by field; floats to 1e-12 (``10000 ft/min`` may differ from the model's
    ``10_000 * 0.3048 / 60`` in the last bit)."""
    if dataclasses.is_dataclass(want) and not isinstance(want, type):
        assert type(got) is type(want), path
        for f in dataclasses.fields(want):
            if f.compare:
                assert_same_values(getattr(got, f.name), getattr(want, f.name), f"{path}.{f.name}")
    elif isinstance(want, float) and isinstance(got, float):
        assert math.isclose(got, want, rel_tol=1e-12), f"{path}: {got} != {want}"
    else:
        assert got == want, f"{path}: {got!r} != {want!r}"


def test_shipped_config_equals_documented_defaults() -> None:
    config = load_config(SHIPPED)
    assert_same_values(config, default_config())
    assert config.source == str(SHIPPED)


def test_defaults_are_the_documented_values() -> None:
    c = default_config()
    assert c.mavlink.url == "udpin:127.0.0.1:14551"
    assert c.mavsdk.url == "udpin://127.0.0.1:14552"
    assert c.separation.preset == "do365-dwc"
    assert c.separation.minima == SEPARATION_PRESETS["do365-dwc"]
    assert c.planner == PlannerSettings()
    assert c.guardian.replan_period_s == 1.0
    assert c.guardian.horizon_m == pytest.approx(10 * NMI_M)
    assert c.guardian.fallback == "none"
    assert c.guardian.act_when == "armed-in-mission"
    assert not c.guardian.advisory
    assert c.traffic.timeout_s == 5.0
    assert c.traffic.own_icao_addresses == frozenset()
    assert c.service.state_dir == Path("/var/lib/sepassured")
    assert c.service.log_format == "text"
    assert c.service.restore_mission_on_shutdown is True


@pytest.mark.parametrize("text", ["", "# only a comment\n", "planner:\nguardian: {}\n"])
def test_empty_file_and_empty_sections_mean_defaults(tmp_path: Path, text: str) -> None:
    assert load_text(tmp_path, text) == default_config()


def test_mavsdk_section_embeds_the_mission_adapter_settings() -> None:
    mavsdk = default_config().mavsdk
    assert mavsdk.flavour is None
    settings = mavsdk.adapter
    assert isinstance(settings, MissionAdapterSettings)
    default = MissionAdapterSettings()
    for name in ("connect_timeout_s", "call_timeout_s", "verify_timeout_s", "retries"):
        assert getattr(settings, name) == getattr(default, name), name
    assert settings.retry_backoff_s == default.retry_backoff_s
    # MAVSDK's companion-computer preset, spelled out
    assert (settings.system_id, settings.component_id) == (1, 195)


def test_sections_are_the_model_objects() -> None:
    c = default_config()
    assert c.planner == PlannerSettings()
    assert c.traffic == TrafficConfig()
    assert c.ownship == OwnshipConfig()


def _yaml_keys(path: Path) -> dict[str, set[str]]:
    """section -> keys the file spells out, commented-out example keys included."""
    out: dict[str, set[str]] = {}
    section = ""
    for line in path.read_text().splitlines():
        top = re.match(r"^([a-z_]+):\s*$", line)
        if top:
            section = top.group(1)
            out[section] = set()
            continue
        key = re.match(r"^  (?:# )?([a-z_]+): ", line)
        if key and section:
            out[section].add(key.group(1))
    return out


def test_shipped_config_spells_out_every_key_with_a_comment() -> None:
    keys = _yaml_keys(SHIPPED)
    assert set(keys) == set(SECTIONS)
    for name in SECTIONS:
        assert keys[name] == set(section_keys(name)), name
    # each key line has a comment line right above it, or a comment of its own
    lines = SHIPPED.read_text().splitlines()
    for i, line in enumerate(lines):
        if re.match(r"^  [a-z_]+: ", line):
            assert lines[i - 1].lstrip().startswith("#"), f"undocumented: {line!r}"


@pytest.mark.parametrize("section", sorted(SECTIONS))
def test_file_keys_name_real_fields(section: str) -> None:
    cls = SECTIONS[section]
    names = {f.name for f in dataclasses.fields(cls)}
    if section == "mavsdk":
        from sepassured.mission import MissionAdapterSettings

        names |= {f.name for f in dataclasses.fields(MissionAdapterSettings)}
    for key, name in section_keys(section).items():
        assert name in names, f"{section}.{key} -> missing {cls.__name__}.{name}"


def test_yaml_and_code_agree_on_ranges() -> None:
    """One declaration: what a file may not say, code may not build either."""
    with pytest.raises(ValueError, match=r"traffic\.max_tracks: expected an integer between 1"):
        TrafficConfig(max_tracks=50000)
    exc = error_of("traffic: {max_tracks: 50000}")
    assert (exc.key, exc.problem) == (
        "traffic.max_tracks",
        "expected an integer between 1 and 10000, got 50000",
    )
    with pytest.raises(ValueError, match=r"planner\.nodes: expected an integer between 3 and"):
        PlannerSettings(nodes=5000)
    assert error_of("planner: {nodes: 5000}").key == "planner.nodes"
    with pytest.raises(ValueError, match=r"ownship\.min_fix_type"):
        OwnshipConfig(min_fix_type=9)


# --------------------------------------------------------------------------- values


def test_every_section_reads_its_values(tmp_path: Path) -> None:
    key_file = tmp_path / "signing.key"
    config = load_text(
        tmp_path,
        f"""
mavlink:
  url: /dev/serial0:921600
  system_id: 2
  component_id: 192
  signing_key_file: {key_file}
  autopilot_system_id: 7
  heartbeat_timeout_s: 5
mavsdk:
  url: tcpout://192.168.1.5:5760
  autopilot: px4
  system_id: 2
  component_id: 196
  connect_timeout_s: 20
  call_timeout_s: 4
  verify_timeout_s: 2
  retries: 0
  retry_backoff_s: 1
separation: {{preset: f3442}}
planner:
  nodes: 40
  max_climb_deg: 10
  max_descent_deg: 6.5
  max_lateral_deg: 30
  floor_msl: 1200 ft
  ceiling_msl: 0.6 km
  corridor_half_width: 1 nmi
  horizontal_subintervals: 2
  speed_tolerance: 0.05
  sigma_k: 2
  extended: true
guardian:
  replan_period_s: 2
  horizon: 3 nmi
  latency_allowance_s: 1.5
  min_upload_interval_s: 10
  fallback: rtl
  act_when: never
  statustext_min_interval_s: 0
traffic:
  own_icao: ["A1B2C3", "0x00ff01", "abc"]
  own_callsigns: [n123ab, SEP1]
  track_timeout_s: 8
  max_range: 10 km
  max_relative_altitude: null
  max_tracks: 16
  max_speed: 300 m/s
  max_vertical_speed: 6000 ft/min
  position_jump_margin: 0 m
  vertical_jump_margin: 50 ft
  accept_surface_emitters: true
  accept_obstacles: true
  accept_simulated: false
  baro_to_geometric_offset: -120 ft
  baro_sigma: 10 m
  position_sigma_h: 0.1 km
  position_sigma_v: 50 ft
  velocity_sigma_h: 2 kt
  velocity_sigma_v: 100 ft/min
  unknown_speed: 200 kt
  unknown_vertical_speed: 5 m/s
  threat_horizon_s: 60
ownship:
  position_timeout_s: 1
  fix_timeout_s: 3
  min_fix_type: 6
service:
  state_dir: /srv/sep
  log_format: json
  log_level: debug
  restore_mission_on_shutdown: false
""",
    )
    assert config.mavlink.endpoint.scheme == "serial"
    assert config.mavlink.endpoint.device == "/dev/serial0"
    assert config.mavlink.endpoint.baud == 921600
    assert (config.mavlink.system_id, config.mavlink.component_id) == (2, 192)
    assert config.mavlink.signing_key_file == key_file
    assert (config.mavlink.autopilot_system_id, config.mavlink.heartbeat_timeout_s) == (7, 5.0)
    assert config.mavsdk.endpoint.scheme == "tcpout"
    assert config.mavsdk.endpoint.host == "192.168.1.5"
    assert config.mavsdk.endpoint.port == 5760
    assert config.mavsdk.flavour == "px4"
    assert config.mavsdk.adapter == MissionAdapterSettings(
        connect_timeout_s=20.0, call_timeout_s=4.0, verify_timeout_s=2.0,
        retries=0, retry_backoff_s=1.0, system_id=2, component_id=196,
    )  # fmt: skip
    assert config.separation.minima.horizontal_m == pytest.approx(2000 * FT_M)
    assert config.separation.minima.vertical_m == pytest.approx(250 * FT_M)
    p = config.planner
    assert (p.nodes, p.max_climb_deg, p.max_descent_deg, p.max_lateral_deg) == (40, 10, 6.5, 30)
    assert p.floor_m == pytest.approx(1200 * FT_M)
    assert p.ceiling_m == pytest.approx(600.0)
    assert p.corridor_half_width_m == pytest.approx(NMI_M)
    assert (p.horizontal_subintervals, p.speed_tolerance) == (2, 0.05)
    assert (p.sigma_k, p.extended) == (2.0, True)
    g = config.guardian
    assert (g.replan_period_s, g.latency_allowance_s, g.min_upload_interval_s) == (2, 1.5, 10)
    assert g.horizon_m == pytest.approx(3 * NMI_M)
    assert (g.fallback, g.act_when, g.advisory) == ("rtl", "never", True)
    t = config.traffic
    assert t.own_icao_addresses == {0xA1B2C3, 0x00FF01, 0xABC}
    assert t.own_callsigns == {"N123AB", "SEP1"}
    assert (t.timeout_s, t.max_range_m, t.max_relative_alt_m, t.max_tracks) == (8, 1e4, None, 16)
    assert t.max_speed_mps == 300.0
    assert t.max_vertical_speed_mps == pytest.approx(6000 * FPM_MPS)
    assert t.position_jump_margin_m == 0.0
    assert t.vertical_jump_margin_m == pytest.approx(50 * FT_M)
    assert (t.accept_surface_emitters, t.accept_obstacles, t.accept_simulated) == (
        True, True, False,
    )  # fmt: skip
    assert t.baro_to_geometric_offset_m == pytest.approx(-120 * FT_M)
    assert (t.baro_sigma_m, t.position_sigma_h_m) == (10.0, 100.0)
    assert t.position_sigma_v_m == pytest.approx(50 * FT_M)
    assert t.velocity_sigma_h_mps == pytest.approx(2 * KT_MPS)
    assert t.velocity_sigma_v_mps == pytest.approx(100 * FPM_MPS)
    assert t.unknown_speed_mps == pytest.approx(200 * KT_MPS)
    assert (t.unknown_vertical_speed_mps, t.threat_horizon_s) == (5.0, 60.0)
    assert config.ownship == OwnshipConfig(position_timeout_s=1, fix_timeout_s=3, min_fix_type=6)
    s = config.service
    assert (s.state_dir, s.log_format, s.log_level) == (Path("/srv/sep"), "json", "debug")
    assert s.restore_mission_on_shutdown is False


@pytest.mark.parametrize(
    ("text", "metres"),
    [("4000 ft", 4000 * FT_M), ("1.2 km", 1200.0), ("2 nmi", 2 * NMI_M), ("1219.2m", 1219.2),
     ("1e3 m", 1000.0), (".5 km", 500.0)],
)  # fmt: skip
def test_length_units(text: str, metres: float) -> None:
    config = parse_config({"guardian": {"horizon": text}}, "x.yaml")
    assert config.guardian.horizon_m == pytest.approx(metres)


@pytest.mark.parametrize(
    ("text", "mps"), [("29 kt", 29 * KT_MPS), ("54 km/h", 15.0), ("15 m/s", 15.0)]
)
def test_speed_units(text: str, mps: float) -> None:
    config = parse_config({"traffic": {"max_speed": text}}, "x.yaml")
    assert config.traffic.max_speed_mps == pytest.approx(mps)


@pytest.mark.parametrize(
    ("preset", "h_ft", "v_ft"),
    [("paper", 4000, 500), ("do365-dwc", 4000, 450), ("f3442", 2000, 250)],
)
def test_separation_presets(preset: str, h_ft: float, v_ft: float) -> None:
    sep = parse_config({"separation": {"preset": preset}}, "x.yaml").separation
    assert sep.preset == preset
    assert sep.minima.horizontal_m == pytest.approx(h_ft * FT_M)
    assert sep.minima.vertical_m == pytest.approx(v_ft * FT_M)


def test_custom_separation() -> None:
    for data in (
        {"horizontal": "1 km", "vertical": "100 m"},
        {"preset": "custom", "horizontal": "1 km", "vertical": "100 m"},
    ):
        sep = parse_config({"separation": data}, "x.yaml").separation
        assert sep.preset == "custom"
        assert (sep.horizontal_m, sep.vertical_m) == (1000.0, 100.0)


@pytest.mark.parametrize(
    "url",
    ["udpin:0.0.0.0:14550", "udpout:10.0.0.2:14550", "udpout:companion.local:14550",
     "/dev/ttyACM0", "/dev/serial/by-id/usb-ArduPilot_Pixhawk1-if00:115200"],
)  # fmt: skip
def test_telemetry_urls_accepted(url: str) -> None:
    config = parse_config({"mavlink": {"url": url}}, "x.yaml")
    assert config.mavlink.url == url
    if url == "/dev/ttyACM0":
        assert config.mavlink.endpoint.baud == 57600


@pytest.mark.parametrize(
    "url",
    ["udpin://0.0.0.0:14540", "udpout://127.0.0.1:14550", "tcpin://0.0.0.0:5760",
     "tcpout://localhost:5760", "serial:///dev/ttyAMA0:921600"],
)  # fmt: skip
def test_mavsdk_urls_accepted(url: str) -> None:
    mavsdk = parse_config({"mavsdk": {"url": url}}, "x.yaml").mavsdk
    assert mavsdk.url == url
    assert mavsdk.endpoint.mavsdk_url() == url


def test_direct_construction_checks_invariants() -> None:
    with pytest.raises(ValueError, match=r"guardian\.replan_period_s: expected a number"):
        GuardianConfig(replan_period_s=-1.0)
    with pytest.raises(ValueError, match=r"mavlink\.url: 'udp:1.2.3.4:5': udp: does not say"):
        MavlinkConfig(url="udp:1.2.3.4:5")
    with pytest.raises(ValueError, match=r"service\.state_dir: expected an absolute path"):
        ServiceConfig(state_dir=Path("relative"))
    with pytest.raises(ValueError, match=r"separation\.preset: preset paper is"):
        SeparationConfig(preset="paper")
    assert SeparationConfig.from_preset("paper").vertical_m == pytest.approx(500 * FT_M)


# --------------------------------------------------------------------------- errors


def test_error_example_from_the_issue() -> None:
    exc = error_of("planner:\n  nodes: x\n")
    assert (
        str(exc)
        == "sepassured.yaml: planner.nodes: expected an integer between 3 and 1000, got 'x'"
    )
    assert isinstance(exc, InputError)
    assert (exc.source, exc.key) == ("sepassured.yaml", "planner.nodes")


@pytest.mark.parametrize(
    ("text", "key", "problem"),
    [
        # unknown keys, with a hint
        ("plannr: {}", "plannr", "unknown key (did you mean planner?"),
        ("planner: {node: 3}", "planner.node", "unknown key (did you mean nodes?"),
        ("guardian: {replan_period: 1}", "guardian.replan_period", "did you mean replan_period_s"),
        ("separation: {horizontal_ft: 4000}", "separation.horizontal_ft", "unknown key"),
        ("'': 1", "''", "unknown key"),
        ("planner: {3: x}", "planner.3", "unknown key"),
        ("planner: {max climb: 3}", "planner.'max climb'", "unknown key"),
        # shapes
        ("- a\n- b\n", "", "expected a mapping of keys (top level), got a list"),
        ("planner: 3", "planner", "expected a mapping of keys (planner), got 3"),
        # numbers
        ("planner: {nodes: 2}", "planner.nodes", "expected an integer between 3 and 1000, got 2"),
        ("planner: {nodes: 80.5}", "planner.nodes", "got 80.5"),
        ("planner: {nodes: true}", "planner.nodes", "got true"),
        ("planner: {max_climb_deg: 90}", "planner.max_climb_deg", "> 0 and < 90, got 90"),
        ("planner: {max_climb_deg: '8'}", "planner.max_climb_deg", "expected a number"),
        ("planner: {sigma_k: .nan}", "planner.sigma_k", "got nan"),
        ("guardian: {replan_period_s: 0}", "guardian.replan_period_s", "between 0.05 and 600"),
        ("traffic: {track_timeout_s: 0}", "traffic.track_timeout_s", "> 0 and <= 600, got 0"),
        ("traffic: {max_vertical_speed: 100 kt}", "traffic.max_vertical_speed", "(m/s, ft/min)"),
        ("traffic: {max_tracks: 0}", "traffic.max_tracks", "between 1 and 10000, got 0"),
        ("ownship: {min_fix_type: 1}", "ownship.min_fix_type", "between 2 and 8, got 1"),
        ("ownship: {fix_timeout: 1}", "ownship.fix_timeout", "did you mean fix_timeout_s?"),
        ("mavlink: {system_id: 0}", "mavlink.system_id", "between 1 and 255, got 0"),
        ("planner: {extended: 1}", "planner.extended", "expected true or false, got 1"),
        # quantities
        ("guardian: {horizon: 5000}", "guardian.horizon", "a bare number has no unit"),
        ("guardian: {horizon: 5 miles}", "guardian.horizon", "unknown unit 'miles'"),
        ("guardian: {horizon: -1 km}", "guardian.horizon", "expected a length > 0"),
        ("guardian: {horizon: far}", "guardian.horizon", "e.g. '10 nmi', got 'far'"),
        ("traffic: {max_speed: 600 ft}", "traffic.max_speed", "unknown unit 'ft'"),
        ("planner: {floor_msl: 400}", "planner.floor_msl", "with a unit (m, km, ft, nmi)"),
        # choices
        ("guardian: {fallback: land}", "guardian.fallback", "one of none, loiter, rtl, got 'land'"),
        ("guardian: {act_when: armed}", "guardian.act_when", "one of armed-in-mission"),
        ("service: {log_format: xml}", "service.log_format", "one of text, json, got 'xml'"),
        # cross-field
        ("planner: {floor_msl: 500 m, ceiling_msl: 400 m}", "planner.ceiling_msl", "below ceiling"),
        # separation
        ("separation: {preset: do365}", "separation.preset", "one of paper, do365-dwc, f3442"),
        (
            "separation: {preset: paper, vertical: 300 ft, horizontal: 1 nmi}",
            "separation.horizontal",
            "either preset paper or explicit minima",
        ),
        ("separation: {horizontal: 4000 ft}", "separation.vertical", "missing"),
        ("separation: {preset: custom}", "separation.horizontal", "missing"),
        ("separation: {horizontal: 0 ft, vertical: 1 ft}", "separation.horizontal", "length > 0"),
        # traffic lists
        ("traffic: {own_icao: A1B2C3}", "traffic.own_icao", "expected a list, got 'A1B2C3'"),
        ("traffic: {own_icao: [123456]}", "traffic.own_icao", "item 0: expected a 24-bit ICAO"),
        ("traffic: {own_icao: ['G12345']}", "traffic.own_icao", "item 0:"),
        ("traffic: {own_icao: ['A1B2C3', 'a1b2c3']}", "traffic.own_icao", "no repeated items"),
        ("traffic: {own_callsigns: [TOOLONGCALL]}", "traffic.own_callsigns", "1 to 8 letters"),
        # paths
        ("service: {state_dir: var/lib}", "service.state_dir", "expected an absolute path"),
        ("mavlink: {signing_key_file: key.bin}", "mavlink.signing_key_file", "absolute path"),
    ],
)
def test_errors_name_key_and_problem(text: str, key: str, problem: str) -> None:
    exc = error_of(text)
    assert exc.source == "sepassured.yaml"
    assert exc.key == key
    assert problem in exc.problem
    assert str(exc).startswith(f"sepassured.yaml: {key}: " if key else "sepassured.yaml: ")


def test_unknown_key_lists_the_known_ones() -> None:
    exc = error_of("service: {colour: red}")
    assert "known: state_dir, log_format, log_level, restore_mission_on_shutdown" in exc.problem


@pytest.mark.parametrize(
    ("section", "url", "problem"),
    [
        ("mavlink", "udp:127.0.0.1:14550", "udp: does not say which way"),
        ("mavlink", "udpin:localhost:14550", "local IPv4 address"),
        ("mavlink", "udpin:127.0.0.1:70000", "port between 1 and 65535"),
        ("mavlink", "udpin:127.0.0.1", "expected udpin:HOST:PORT"),
        ("mavlink", "udpin:127.0.0.1:0", "port between 1 and 65535, got '0'"),
        ("mavlink", "/dev/serial0:12345", "expected a baud rate"),
        ("mavlink", "COM3", "expected udpin:HOST:PORT, udpout:HOST:PORT"),
        ("mavsdk", "udp://:14540", "udp: does not say which way"),
        ("mavsdk", "udpin://localhost:14540", "local IPv4 address"),
        ("mavsdk", "/dev/serial/by-path/usb-0:1.3", "MAVSDK cannot open"),
        ("mavsdk", "udpout://0.0.0.0:14540", "not an address to send to"),
    ],
)
def test_bad_urls(section: str, url: str, problem: str) -> None:
    exc = error_of(f"{section}: {{url: '{url}'}}")
    assert exc.key == f"{section}.url"
    assert problem in exc.problem


def test_two_links_on_one_serial_port() -> None:
    exc = error_of(
        "mavlink: {url: '/dev/serial0:921600'}\nmavsdk: {url: 'serial:///dev/serial0:921600'}"
    )
    assert exc.key == "mavsdk.url"
    assert "a serial port has one reader" in exc.problem


def test_two_links_on_one_udp_port() -> None:
    exc = error_of(
        "mavlink: {url: 'udpin:0.0.0.0:14550'}\nmavsdk: {url: 'udpin://127.0.0.1:14550'}"
    )
    assert exc.key == "mavsdk.url"
    assert "already the telemetry link" in exc.problem
    # different ports, or different addresses, are fine
    parse_config_text("mavlink: {url: 'udpin:127.0.0.1:14550'}\n", "x")
    parse_config_text(
        "mavlink: {url: 'udpin:127.0.0.1:14550'}\nmavsdk: {url: 'udpin://127.0.0.2:14550'}", "x"
    )


def test_yaml_syntax_error_names_line() -> None:
    exc = error_of("planner:\n  nodes: [80\nguardian: {}\n")
    assert exc.key == ""
    assert exc.problem.startswith("not valid YAML: line ")


def test_duplicate_keys_are_refused() -> None:
    exc = error_of("planner:\n  nodes: 80\n  nodes: 40\n")
    assert "duplicate key 'nodes'" in exc.problem
    assert "line 3" in exc.problem


def test_file_problems(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"missing\.yaml: no such file"):
        load_config(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match="is a directory"):
        load_config(tmp_path)
    bad = tmp_path / "latin1.yaml"
    bad.write_bytes(b"service: {log_format: \xe9}\n")
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_config(bad)


def test_error_names_the_file_as_given(tmp_path: Path) -> None:
    path = tmp_path / "etc" / "sepassured.yaml"
    path.parent.mkdir()
    path.write_text("guardian: {fallback: land}\n")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(info.value).startswith(f"{path}: guardian.fallback: ")
