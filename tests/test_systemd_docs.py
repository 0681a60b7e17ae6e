"""docs/raspberry-pi.md: its sample mavlink-router main.conf gives the daemon exactly the
endpoints the default config listens on, in syntax mavlink-router accepts."""

from __future__ import annotations

import configparser
import re
from pathlib import Path

import pytest

from sepassured.config import default_config

pytestmark = pytest.mark.fast

DOC = Path(__file__).resolve().parents[1] / "docs" / "raspberry-pi.md"


def main_conf() -> str:
    blocks = re.findall(r"```ini\n(.*?)```", DOC.read_text(), flags=re.S)
    confs = [b for b in blocks if "/etc/mavlink-router/main.conf" in b]
    assert len(confs) == 1
    conf: str = confs[0]
    return conf


def test_sample_main_conf_feeds_the_default_endpoints() -> None:
    parser = configparser.ConfigParser(interpolation=None, comment_prefixes=("#",))
    parser.read_string(main_conf())
    udp = {
        name.split(None, 1)[1]: parser[name]
        for name in parser.sections()
        if name.lower().startswith("udpendpoint ")
    }
    config = default_config()
    for endpoint in (config.mavlink.endpoint, config.mavsdk.endpoint):
        matches = [
            s
            for s in udp.values()
            if (s["Address"], int(s["Port"])) == (endpoint.host, endpoint.port)
        ]
        assert len(matches) == 1, endpoint
        # mavlink-router's client ("Normal") mode sends to the address: the daemon listens
        assert endpoint.scheme == "udpin"
        assert matches[0]["Mode"].lower() == "normal"
    uart = [parser[n] for n in parser.sections() if n.lower().startswith("uartendpoint ")]
    assert [(u["Device"], u["Baud"]) for u in uart] == [("/dev/serial0", "921600")]
    assert parser["General"]["TcpServerPort"] == "0"


def test_sample_main_conf_has_no_inline_comments() -> None:
    """mavlink-router takes everything after '=' as the value: a trailing '# ...' breaks it."""
    for line in main_conf().splitlines():
        if "=" in line and not line.lstrip().startswith("#"):
            assert "#" not in line, line
        section = re.fullmatch(r"\[(\w+)(?: (\S+))?\]", line.strip())
        if line.startswith("["):
            assert section, f"section names must not contain blanks: {line!r}"


def test_doc_names_the_shipped_files() -> None:
    text = DOC.read_text()
    for path in ("systemd/sepassured.service", "config/sepassured.yaml"):
        assert path in text
        assert (DOC.parents[1] / path).is_file()
    assert "sepassured check-config /etc/sepassured/sepassured.yaml" in text
