"""The one URL parser: every accepted form, the loopback default, the MAVSDK rendering,
and refusals that say what is wrong; the MAVSDK URL is checked against real MAVSDK."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest

from sepassured.mavlink.url import DEFAULT_SERIAL_BAUD, Endpoint, parse_url

pytestmark = pytest.mark.fast


@pytest.mark.parametrize(
    ("text", "want"),
    [
        ("udpin:127.0.0.1:14551", Endpoint(scheme="udpin", host="127.0.0.1", port=14551)),
        ("udpin://0.0.0.0:14540", Endpoint(scheme="udpin", host="0.0.0.0", port=14540)),
        ("udpout:10.0.0.2:14555", Endpoint(scheme="udpout", host="10.0.0.2", port=14555)),
        ("udpout://localhost:14600", Endpoint(scheme="udpout", host="localhost", port=14600)),
        ("tcp:127.0.0.1:5760", Endpoint(scheme="tcpout", host="127.0.0.1", port=5760)),
        ("tcp://sitl.local:5762", Endpoint(scheme="tcpout", host="sitl.local", port=5762)),
        ("tcpout://10.0.0.9:5760", Endpoint(scheme="tcpout", host="10.0.0.9", port=5760)),
        ("tcpin:0.0.0.0:5760", Endpoint(scheme="tcpin", host="0.0.0.0", port=5760)),
        ("tcpin://127.0.0.1:5761", Endpoint(scheme="tcpin", host="127.0.0.1", port=5761)),
        ("/dev/ttyAMA0", Endpoint(scheme="serial", device="/dev/ttyAMA0", baud=57600)),
        ("/dev/ttyAMA0:921600", Endpoint(scheme="serial", device="/dev/ttyAMA0", baud=921600)),
        ("/dev/ttyAMA0,921600", Endpoint(scheme="serial", device="/dev/ttyAMA0", baud=921600)),
        ("serial:/dev/ttyAMA0:921600", Endpoint(scheme="serial", device="/dev/ttyAMA0", baud=921600)),  # noqa: E501
        ("serial:///dev/ttyS0:115200", Endpoint(scheme="serial", device="/dev/ttyS0", baud=115200)),
        ("serial:/dev/ttyUSB0", Endpoint(scheme="serial", device="/dev/ttyUSB0", baud=57600)),
        ("  udpin:127.0.0.1:1  ", Endpoint(scheme="udpin", host="127.0.0.1", port=1)),
    ],
)  # fmt: skip
def test_every_accepted_form(text: str, want: Endpoint) -> None:
    assert parse_url(text) == want


def test_the_comma_form_agrees_with_the_link_and_config() -> None:
    """The disagreement of issue 10 item 15: one answer everywhere now."""
    from sepassured.config import parse_config

    comma = parse_url("/dev/ttyAMA0,921600")
    assert (comma.device, comma.baud) == ("/dev/ttyAMA0", 921600)
    config = parse_config({"mavlink": {"url": "/dev/ttyAMA0,921600"}}, "x.yaml")
    assert config.mavlink.endpoint == comma
    assert parse_config({"mavlink": {"url": "serial:/dev/ttyAMA0"}}, "x").mavlink.endpoint == (
        Endpoint(scheme="serial", device="/dev/ttyAMA0", baud=DEFAULT_SERIAL_BAUD)
    )


def test_a_colon_inside_a_device_name_is_kept() -> None:
    name = "/dev/serial/by-path/platform-3f980000.usb-usb-0:1.3:1.0-port0"
    assert parse_url(name) == Endpoint(scheme="serial", device=name, baud=57600)
    assert parse_url(f"{name}:230400").baud == 230400
    with pytest.raises(ValueError, match="path holds a ':'"):
        parse_url(name).mavsdk_url()


def test_listening_without_a_host_binds_loopback_not_every_interface() -> None:
    for text in ("udpin://:14550", "udpin::14550", "tcpin://:5760"):
        endpoint = parse_url(text)
        assert endpoint.host == "127.0.0.1" and endpoint.loopback, text
    assert not parse_url("udpin:0.0.0.0:14550").loopback
    assert parse_url("udpout:localhost:1").loopback
    assert not parse_url("/dev/ttyS0").loopback


def test_bare_udp_needs_a_meaning_from_the_caller() -> None:
    with pytest.raises(ValueError, match="udp: does not say which way"):
        parse_url("udp:127.0.0.1:14550")
    assert parse_url("udp://:14600", udp="udpin") == Endpoint(
        scheme="udpin", host="127.0.0.1", port=14600
    )
    assert parse_url("udp:127.0.0.1:14550", udp="udpout").scheme == "udpout"


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("", "got an empty string"),
        ("COM3", "expected udpin:HOST:PORT"),
        ("http://x:1", "expected udpin:HOST:PORT"),
        ("udpin:14550", "expected udpin:HOST:PORT"),
        ("udpin:127.0.0.1:99999", "a port between 1 and 65535, got '99999'"),
        ("udpin:127.0.0.1:x", "a port between 1 and 65535, got 'x'"),
        ("udpout:10.0.0.2:0", "a port between 1 and 65535, got '0'"),
        ("udpin:localhost:14550", "a local IPv4 address to listen on"),
        ("udpin:::1:14550", "a local IPv4 address to listen on"),
        ("udpout::14550", "a host to send to"),
        ("udpout:0.0.0.0:14550", "0.0.0.0 is not an address to send to"),
        ("tcp:bad_host:5760", "a host name or IPv4 address, got 'bad_host'"),
        ("/dev/ttyS0:12345", "expected a baud rate (9600, "),
        ("/dev/ttyS0:", "expected a baud rate"),
        ("serial:ttyS0:57600", "an absolute serial device path, got 'ttyS0'"),
        ("/dev/", "an absolute serial device path"),
        ("/dev/my port", "an absolute serial device path"),
    ],
)
def test_refusals_name_the_url_and_the_problem(text: str, problem: str) -> None:
    with pytest.raises(ValueError) as info:
        parse_url(text)
    assert problem in str(info.value)
    if text:
        assert repr(text) in str(info.value)


def test_rendering_round_trips() -> None:
    for text in ("udpin:127.0.0.1:14551", "udpout:10.0.0.2:14555", "tcp:127.0.0.1:5760",
                 "tcpin:0.0.0.0:5760", "/dev/ttyAMA0:921600"):  # fmt: skip
        assert str(parse_url(text)) == text
        assert parse_url(str(parse_url(text))) == parse_url(text)
        assert parse_url(parse_url(text).mavsdk_url()) == parse_url(text)
    assert parse_url("/dev/ttyAMA0,921600").mavsdk_url() == "serial:///dev/ttyAMA0:921600"
    assert parse_url("tcp:127.0.0.1:5760").mavsdk_url() == "tcpout://127.0.0.1:5760"
    assert parse_url("udpin:127.0.0.1:14551").mavsdk_url() == "udpin://127.0.0.1:14551"
    with pytest.raises(ValueError, match="MAVSDK needs a port"):
        parse_url("udpin:127.0.0.1:0").mavsdk_url()


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


_MAVSDK_PROBE = """
import sys, time
from mavsdk import ComponentType, Configuration, Mavsdk
sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
sdk.add_any_connection_with_handle(sys.argv[1])
print("added", flush=True)
time.sleep(30)
"""


@pytest.mark.parametrize("text", ["udpin://:{udp}", "udpin:127.0.0.1:{udp}", "tcpin::{tcp}"])
def test_mavsdk_listens_where_the_rendered_url_says(text: str) -> None:
    """Real MAVSDK, given ``mavsdk_url()``, binds loopback only (seen in /proc/net)."""
    port = _free_port(socket.SOCK_DGRAM if "udp" in text else socket.SOCK_STREAM)
    endpoint = parse_url(text.format(udp=port, tcp=port))
    with subprocess.Popen(
        [sys.executable, "-c", _MAVSDK_PROBE, endpoint.mavsdk_url()],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    ) as proc:
        try:
            assert proc.stdout is not None
            assert proc.stdout.readline().strip() == "added"
            table = "/proc/net/udp" if endpoint.transport == "udp" else "/proc/net/tcp"
            local = f"0100007F:{port:04X}"  # 127.0.0.1, little-endian hex as the kernel has it
            with open(table, encoding="ascii") as f:
                bound = [line.split()[1] for line in f.readlines()[1:]]
            assert local in bound
            assert f"00000000:{port:04X}" not in bound
        finally:
            proc.kill()
