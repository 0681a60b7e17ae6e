"""Whatever a config file holds, loading it gives a Config or a ConfigError naming a key:
never another exception."""

from __future__ import annotations

from collections.abc import Callable

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sepassured.config import SECTIONS, Config, parse_config, parse_config_text, section_keys
from sepassured.errors import ConfigError

KNOWN = {name: list(section_keys(name)) for name in SECTIONS}

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**6), max_value=10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(
        ["4000 ft", "-1 m", "29 kt", "1e400 m", "0x10", "A1B2C3", "udpin:127.0.0.1:1",
         "udpin://0.0.0.0:5", "/dev/ttyS0:921600", "serial:///dev/x:57600", "paper",
         "custom", "none", "rtl", "json", "/abs", "5 km", "10000 ft/min", ".nan m"]
    ),
)  # fmt: skip
values = st.recursive(
    scalars,
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=6,
)


@st.composite
def documents(draw: st.DrawFn) -> object:
    if draw(st.integers(0, 9)) == 0:
        return draw(values)  # not even a mapping
    doc: dict[object, object] = {}
    for section in draw(st.lists(st.sampled_from([*KNOWN, "bogus"]), max_size=4, unique=True)):
        if draw(st.integers(0, 9)) == 0:
            doc[section] = draw(values)
            continue
        keys = [*KNOWN.get(section, ["x"]), "unknown_key"]
        doc[section] = {
            key: draw(values)
            for key in draw(st.lists(st.sampled_from(keys), max_size=4, unique=True))
        }
    return doc


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(documents())
def test_any_document_gives_a_config_or_a_named_error(doc: object) -> None:
    try:
        config = parse_config(doc, "fuzz.yaml")
    except ConfigError as exc:
        assert exc.source == "fuzz.yaml"
        assert exc.problem
        if isinstance(doc, dict) and doc:
            assert exc.key, f"no key named for {doc!r}: {exc}"
            # the key path starts with the offending top-level key (itself maybe dotted)
            assert any(
                exc.key == name or exc.key.startswith(f"{name}.")
                for name in {str(k) for k in doc} | {repr(k) for k in doc}
            ), exc.key
    else:
        assert isinstance(config, Config)


@pytest.mark.fast
@settings(max_examples=200, deadline=None)
@given(st.text(max_size=200))
def test_any_text_gives_a_config_or_an_error(text: str) -> None:
    try:
        parse_config_text(text, "fuzz.yaml")
    except ConfigError as exc:
        assert str(exc).startswith("fuzz.yaml")


@settings(max_examples=100, deadline=None)
@given(documents())
def test_yaml_round_trip_agrees_with_parsed_mapping(doc: object) -> None:
    """Text and mapping paths reach the same verdict."""
    try:
        text = yaml.safe_dump(doc)
    except yaml.YAMLError:
        return
    outcomes: list[Config | str] = []
    calls: tuple[Callable[[], Config], ...] = (
        lambda: parse_config(yaml.safe_load(text), "f"),
        lambda: parse_config_text(text, "f"),
    )
    for call in calls:
        try:
            outcomes.append(call())
        except ConfigError as exc:
            outcomes.append(str(exc))
    assert outcomes[0] == outcomes[1]
