"""The one validation system: declarations checked where values are built, the same
ranges for code and files, errors that carry the field, and the file readers."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import numpy as np
import pytest

from sepassured import documents
from sepassured.config import GuardianConfig, ServiceConfig, parse_config
from sepassured.errors import ConfigError, InputError
from sepassured.mission import MissionAdapterSettings
from sepassured.model import frozen
from sepassured.model.plan import IntruderState, PlannerSettings, PlanRequest, Separation
from sepassured.model.tracks import TrafficConfig
from sepassured.schema import LENGTH, FieldError, Meta, check, describe, field_specs

pytestmark = pytest.mark.fast


@frozen
class _Sample:
    count: Annotated[int, Meta(ge=1, le=10)] = 1
    ratio: Annotated[float, Meta(gt=0, lt=1)] = 0.5
    offset_m: Annotated[float, LENGTH] = 0.0
    where_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    name: str = "x"

    def __post_init__(self) -> None:
        check(self, "sample")


def test_values_are_normalised_in_place() -> None:
    s = _Sample(count=np.int64(3), ratio=np.float32(0.25), offset_m=2, where_m=np.array([1, 2, 3]))  # type: ignore[arg-type]
    assert (type(s.count), type(s.ratio), type(s.offset_m)) == (int, float, float)
    assert s.where_m == (1.0, 2.0, 3.0) and all(type(v) is float for v in s.where_m)
    i = IntruderState(id="A", position_m=[1, 2, 3], velocity_mps=np.zeros(3))  # type: ignore[arg-type]
    assert i.position_m == (1.0, 2.0, 3.0) and i.velocity_mps == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"count": 0}, "sample.count: expected an integer between 1 and 10, got 0"),
        ({"count": True}, "sample.count: expected an integer between 1 and 10, got true"),
        ({"count": 2.0}, "sample.count: expected an integer between 1 and 10, got 2"),
        ({"ratio": 1.0}, "sample.ratio: expected a number > 0 and < 1, got 1"),
        ({"ratio": math.nan}, "sample.ratio: expected a number > 0 and < 1, got nan"),
        ({"offset_m": math.inf}, "sample.offset_m: expected a length, got inf"),
        ({"offset_m": "3 m"}, "sample.offset_m: expected a length, got '3 m'"),
        ({"where_m": (1.0, 2.0)}, "sample.where_m: expected 3 numbers, got (1.0, 2.0)"),
        ({"where_m": (1.0, math.nan, 3.0)}, "sample.where_m[1]: expected a finite number, got nan"),
        ({"name": 5}, "sample.name: expected a string, got 5"),
    ],
)
def test_a_broken_declaration_names_the_field(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(FieldError) as info:
        _Sample(**kwargs)  # type: ignore[arg-type]
    assert str(info.value) == message
    assert info.value.where == "sample"
    assert info.value.field == next(iter(kwargs))


def test_infinity_is_refused_even_with_one_bound() -> None:
    """msgspec lets inf through a ``ge=0``; every declared float is finite here."""
    with pytest.raises(FieldError, match="baro_sigma_m: expected a length >= 0, got inf"):
        TrafficConfig(baro_sigma_m=math.inf)
    with pytest.raises(FieldError, match="time_s: expected a finite number, got inf"):
        IntruderState(id="A", position_m=(0, 0, 0), velocity_mps=(0, 0, 0), time_s=math.inf)


def test_cross_field_rules_name_their_field() -> None:
    with pytest.raises(FieldError) as info:
        PlannerSettings(floor_m=500.0, ceiling_m=400.0)
    assert (info.value.field, info.value.problem) == (
        "ceiling_m",
        "floor 500 m must be below ceiling 400 m",
    )
    minima = Separation(horizontal_m=1, vertical_m=1)
    with pytest.raises(FieldError, match=r"ownship\.end: must lie on the"):
        PlanRequest(start_m=(0, 0, 0), end_m=(5, 10, 0), speed_mps=15.0, separation=minima)


def test_every_model_value_declares_every_field() -> None:
    """No field without a declared type (the checker cannot skip one)."""
    for cls in (PlannerSettings, TrafficConfig, MissionAdapterSettings, GuardianConfig,
                ServiceConfig, IntruderState, Separation):  # fmt: skip
        for spec in field_specs(cls):
            assert spec.base is not None, (cls.__name__, spec.name)


def test_descriptions() -> None:
    specs = {s.name: s for s in field_specs(GuardianConfig)}
    assert describe(specs["horizon_m"]) == "a length > 0"
    assert describe(specs["horizon_m"], units="text") == (
        "a length > 0 with a unit (m, km, ft, nmi), e.g. '10 nmi'"
    )
    assert describe(specs["replan_period_s"]) == "a number between 0.05 and 600"
    assert describe(specs["fallback"]) == "one of none, loiter, rtl"
    assert describe({s.name: s for s in field_specs(ServiceConfig)}["state_dir"]) == (
        "an absolute path"
    )


# --------------------------------------------------------------------------- documents


def test_yaml_uses_libyaml_and_refuses_what_pyyaml_lets_through() -> None:
    assert documents.LIBYAML  # the wheels ship libyaml
    assert documents.load_yaml("a: [1, {b: 2}]\n", "f", InputError) == {"a": [1, {"b": 2}]}
    assert documents.load_yaml("", "f", InputError) is None
    for text, problem in (
        ("a: 1\nb: 2\na: 3\n", "line 3 column 1: duplicate key 'a'"),
        ("x: &a {k: 1}\ny: {<<: *a, k: 2}\n", None),  # merge keys still work
        ("a: " + "[" * 65 + "]" * 65, "nested deeper than 64 levels"),
        ("a: \x07", "control characters are not allowed"),
    ):
        if problem is None:
            assert documents.load_yaml(text, "f", InputError)["y"] == {"k": 2}
            continue
        with pytest.raises(InputError) as info:
            documents.load_yaml(text, "f.yaml", InputError)
        assert info.value.source == "f.yaml" and problem in info.value.problem
        assert "\n" not in str(info.value)


def test_json_refuses_hostile_documents() -> None:
    assert documents.load_json('{"a": [1, 2.5, null, "x[[["]}', "s", InputError) == {
        "a": [1, 2.5, None, "x[[["]
    }
    for text, problem in (
        ('{"a": 1, "a": 2}', "duplicate key 'a'"),
        ('{"a": ' + "1" * 21 + "}", "an integer of 21 digits"),
        ('{"a": -1e999}', "out of range"),
        ('{"a": Infinity}', "Infinity is not a number JSON allows"),
        ("[" * 65 + "]" * 65, "nested deeper than 64 levels"),
        ("{", "line 1 column 2"),
    ):
        with pytest.raises(InputError, match="not valid JSON") as info:
            documents.load_json(text, "s.json", InputError)
        assert problem in info.value.problem


def test_sections_read_quantities_as_the_file_writes_them(tmp_path: Path) -> None:
    config = parse_config({"guardian": {"horizon": "2 nmi", "floor_agl": "100 ft"}}, "c.yaml")
    assert config.guardian.horizon_m == pytest.approx(3704.0)
    assert config.guardian.floor_agl_m == pytest.approx(30.48)
    with pytest.raises(ConfigError) as info:
        parse_config({"guardian": {"floor_agl": "-5 m"}}, "c.yaml")
    assert str(info.value) == (
        "c.yaml: guardian.floor_agl: expected a length >= 0 with a unit (m, km, ft, nmi), "
        "e.g. '30 m', got '-5 m'"
    )
