"""Reading the files people and programs write (config and scenario YAML, the state
file's JSON) into the values of :mod:`sepassured.schema`, whatever the files hold.

* **YAML** through libyaml's C parser when PyYAML has it (a 30-line scenario parses in
  ~1 ms instead of ~7 ms), with a Python composer that refuses duplicate keys (plain
  PyYAML keeps the last one silently) and nesting deeper than :data:`MAX_DEPTH` (libyaml's
  own composer recurses in C and crashes the process on a 100,000-level document).
* **JSON** with duplicate keys, NaN/Infinity, numbers out of a float's range, integers of
  more than :data:`MAX_INT_DIGITS` digits and nesting deeper than :data:`MAX_DEPTH`
  refused.
* **Sections**: :meth:`SectionReader.read` turns one mapping of a file into a declared
  dataclass: unknown keys refused (with the closest known one), required keys, the
  file's spelling of quantities (``"4000 ft"`` in config files, numbers in the stated
  unit in scenarios) turned into SI, and every check left to the class itself, so its
  :class:`~sepassured.schema.FieldError` comes back as ``FILE: KEY: PROBLEM``.

Every problem is an :class:`~sepassured.errors.InputError` (the reader's subclass) naming
the file, the dotted key and the problem, never another exception.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import re
from collections.abc import Callable, Collection, Mapping
from pathlib import Path
from typing import Any, get_origin

import yaml
from yaml.composer import Composer
from yaml.constructor import ConstructorError, SafeConstructor
from yaml.nodes import MappingNode, Node
from yaml.parser import Parser
from yaml.reader import Reader
from yaml.resolver import Resolver
from yaml.scanner import Scanner

from sepassured.errors import InputError
from sepassured.schema import FieldError, FieldSpec, PerAxis, Unit, describe, field_specs, show

MAX_DEPTH = 64
"""Deepest nesting of lists and mappings a file may have: ours need 4; a deeper one is
an accident or an attack, refused before anything recurses over it."""

MAX_INT_DIGITS = 20
"""Longest integer a JSON file may spell: 64-bit values need 20 digits; Python would
build a 5,000-digit number or refuse one with a ValueError of its own."""

ErrorType = type[InputError]


# --------------------------------------------------------------------------- YAML

try:
    from yaml._yaml import CParser  # the libyaml parser yaml.cyaml's loaders are built on

    LIBYAML = True
    """Whether YAML is parsed by libyaml (PyYAML's wheels on PyPI have it) or in Python."""
except ImportError:  # pragma: no cover - PyYAML built without libyaml
    LIBYAML = False


class _DepthError(yaml.YAMLError):
    def __init__(self, mark: Any) -> None:
        super().__init__(f"nested deeper than {MAX_DEPTH} levels")
        self.problem = f"nested deeper than {MAX_DEPTH} levels"
        self.problem_mark = mark


class _Composer(Composer):
    """PyYAML's composer (Python, so its recursion is bounded) with a depth count."""

    _depth = 0
    peek_event: Callable[[], Any]
    """The parser's, in the loader this is mixed into (declared, not defined here)."""

    def compose_node(self, parent: Node | None, index: Any) -> Node | None:
        # ``index``: the stubs say int; PyYAML passes the key node of a mapping's value
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise _DepthError(self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


class _Constructor(SafeConstructor):
    """SafeConstructor that refuses a key written twice in one mapping."""

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # keys merged in (<<: *anchor) may be overridden, as YAML says
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
                seen.add(key)
            except TypeError:
                continue  # unhashable: the base class reports it
            if duplicate:
                raise ConstructorError(
                    "while reading a mapping",
                    node.start_mark,
                    f"duplicate key {key!r}",
                    key_node.start_mark,
                )
        mapping: dict[Any, Any] = super().construct_mapping(node, deep=deep)
        return mapping


if LIBYAML:

    class _Loader(_Composer, _Constructor, Resolver, CParser):
        def __init__(self, stream: str) -> None:
            CParser.__init__(self, stream)
            _Composer.__init__(self)
            _Constructor.__init__(self)
            Resolver.__init__(self)

else:  # pragma: no cover - PyYAML built without libyaml

    class _Loader(Reader, Scanner, Parser, _Composer, _Constructor, Resolver):  # type: ignore[no-redef]
        def __init__(self, stream: str) -> None:
            Reader.__init__(self, stream)
            Scanner.__init__(self)
            Parser.__init__(self)
            _Composer.__init__(self)
            _Constructor.__init__(self)
            Resolver.__init__(self)


def load_yaml(text: str, source: str, error: ErrorType) -> Any:
    """The one YAML document in ``text`` (None for an empty one); ``error(source, "",
    "not valid YAML: line L column C: PROBLEM")`` when it is not valid, nests too deep
    or repeats a key."""
    loader = None
    try:
        loader = _Loader(text)
        return loader.get_single_data()
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        where = f"line {mark.line + 1} column {mark.column + 1}: " if mark is not None else ""
        if "nesting depth" in problem:
            # libyaml's own limit (PyYAML 6.0.4+: 1,000 levels) met before ours: the
            # same fault, said the same way whichever PyYAML is installed
            problem = f"nested deeper than {MAX_DEPTH} levels"
        raise error(source, "", f"not valid YAML: {where}{problem}") from None
    except RecursionError:  # pragma: no cover - MAX_DEPTH stops it first
        raise error(source, "", f"not valid YAML: nested deeper than {MAX_DEPTH} levels") from None
    finally:
        if loader is not None:
            loader.dispose()


def read_text(path: str | Path, error: ErrorType) -> str:
    """The UTF-8 text of ``path``; ``error(path, "", problem)`` when it cannot be read."""
    source = str(path)
    try:
        return Path(source).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(source, "", "no such file") from None
    except IsADirectoryError:
        raise error(source, "", "is a directory, not a file") from None
    except UnicodeDecodeError as exc:
        raise error(source, "", f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise error(source, "", f"cannot read: {exc.strerror or exc}") from None


# --------------------------------------------------------------------------- JSON


def _pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"duplicate key {key!r}")
        out[key] = value
    return out


def _integer(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise ValueError(f"an integer of {len(text)} digits")
    return int(text)


def _float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"the number {text[:30]} is out of range")
    return value


def _constant(text: str) -> Any:
    raise ValueError(f"{text} is not a number JSON allows")


def _depth(text: str) -> int:
    """Deepest bracket nesting of JSON ``text``, strings skipped."""
    depth = deepest = 0
    for token in re.finditer(r'"(?:[^"\\]|\\.)*"|[\[\]{}]', text):
        t = token.group()
        if t in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif t in "]}":
            depth -= 1
    return deepest


def load_json(text: str, source: str, error: ErrorType) -> Any:
    """The JSON value in ``text``; ``error(source, "", "not valid JSON: ...")`` for any
    problem, hostile ones included (see the module docstring)."""
    if _depth(text) > MAX_DEPTH:
        raise error(source, "", f"not valid JSON: nested deeper than {MAX_DEPTH} levels")
    try:
        return json.loads(
            text,
            object_pairs_hook=_pairs,
            parse_int=_integer,
            parse_float=_float,
            parse_constant=_constant,
        )
    except json.JSONDecodeError as exc:
        raise error(
            source, "", f"not valid JSON: line {exc.lineno} column {exc.colno}: {exc.msg}"
        ) from None
    except (ValueError, RecursionError, OverflowError) as exc:
        raise error(source, "", f"not valid JSON: {exc}") from None


# --------------------------------------------------------------------------- sections


class Bad(Exception):
    """A value's problem, before the caller adds where it is."""

    def __init__(self, problem: str) -> None:
        super().__init__(problem)
        self.problem = problem


QuantityReader = Callable[[Unit, object], object]
"""How a file writes a quantity: (unit, raw value) -> the SI value, or the raw value left
for the class's check to refuse, or :class:`Bad`."""

_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?)\s*([A-Za-z/]+)\s*$")


def quantity_text(unit: Unit, raw: object) -> object:
    """Config files: a number with its unit in one string (``"4000 ft"``, ``"29 kt"``). A
    bare number is refused: a foot taken for a metre is the classic altitude mistake."""
    expect = f"expected a {unit.name} with a unit ({', '.join(unit.units)}), e.g. '{unit.example}'"
    if isinstance(raw, bool) or not isinstance(raw, str):
        hint = " (a bare number has no unit)" if isinstance(raw, int | float) else ""
        raise Bad(f"{expect}, got {show(raw)}{hint}")
    match = _QUANTITY.match(raw)
    if match is None:
        raise Bad(f"{expect}, got {show(raw)}")
    number, name = match.groups()
    factor = unit.units.get(name)
    if factor is None:
        raise Bad(f"{expect}, got unknown unit {name!r} in {show(raw)}")
    return float(number) * factor


def quantity_scaled(factors: Mapping[str, float]) -> QuantityReader:
    """Scenario files: plain numbers in the unit the file states (``factors``: unit name
    -> factor to SI, e.g. ``{"length": 0.3048}``)."""

    def read(unit: Unit, raw: object) -> object:
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            return raw
        return raw * factors[unit.name]

    return read


def mapping(raw: object, source: str, key: str, error: ErrorType) -> Mapping[Any, Any]:
    """``raw`` as a mapping (None: empty), or ``error`` naming ``key``."""
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        where = key or "top level"
        raise error(source, key, f"expected a mapping of keys ({where}), got {show(raw)}")
    return raw


def reject_unknown(
    data: Mapping[Any, Any], known: Collection[str], source: str, prefix: str, error: ErrorType
) -> None:
    """``error`` for the first key of ``data`` not in ``known``, with the closest one."""
    for key in data:
        if key not in known:
            plain = isinstance(key, str) and re.fullmatch(r"[A-Za-z0-9_-]+", key)
            name = key if plain else show(key)
            path = f"{prefix}.{name}" if prefix else str(name)
            close = difflib.get_close_matches(str(key), list(known), n=1)
            hint = f"did you mean {close[0]}? " if close else ""
            raise error(source, path, f"unknown key ({hint}known: {', '.join(known)})")


def default_keys(cls: type) -> dict[str, str]:
    """File key -> field for ``cls``: the field's name, without the unit suffix for a
    quantity (``horizon_m`` is written ``horizon: 10 nmi``)."""
    out: dict[str, str] = {}
    for spec in field_specs(cls):
        key = spec.name
        if isinstance(spec.unit, Unit):
            key = re.sub(r"_(m|mps)$", "", key)
        out[key] = spec.name
    return out


def _value(spec: FieldSpec, raw: object, quantity: QuantityReader) -> object:
    """A file's value of ``spec`` as the class takes it (the class checks it)."""
    if raw is None and spec.optional:
        return None
    if spec.spelling is not None:
        try:
            return spec.spelling.read(raw)
        except ValueError as exc:
            raise Bad(str(exc)) from None
    if isinstance(spec.unit, Unit) and spec.base is float:
        return quantity(spec.unit, raw)
    if spec.base is Path:
        return Path(raw) if isinstance(raw, str) and raw.strip() else raw
    if spec.length is not None:
        if not isinstance(raw, list):
            return raw
        units: tuple[Unit | None, ...] = (None,) * spec.length
        if isinstance(spec.unit, PerAxis):
            units = spec.unit.units
        elif isinstance(spec.unit, Unit):
            units = (spec.unit,) * spec.length
        if len(raw) != spec.length:
            return tuple(raw)
        return tuple(x if u is None else quantity(u, x) for u, x in zip(units, raw, strict=True))
    if spec.item is not None:
        if raw is None:
            return get_origin(spec.base)()
        if not isinstance(raw, list):
            raise Bad(f"expected a list, got {show(raw)}")
        items = []
        for i, entry in enumerate(raw):
            try:
                items.append(_value(spec.item, entry, quantity))
            except Bad as exc:
                raise Bad(f"item {i}: {exc.problem}") from None
            if isinstance(items[-1], list | dict):
                raise Bad(f"item {i}: expected {describe(spec.item)}, got {show(entry)}")
        if len(set(items)) != len(items):
            raise Bad("expected no repeated items")
        return get_origin(spec.base)(items)
    return raw


@dataclasses.dataclass(frozen=True, slots=True)
class SectionReader:
    """How one file is read: ``source`` names it in errors, ``error`` is its error type,
    ``quantity`` how it writes quantities, ``units`` how expectations are phrased (see
    :func:`sepassured.schema.describe`)."""

    source: str
    error: ErrorType
    quantity: QuantityReader
    units: str | Mapping[str, str] = "text"

    def read(
        self,
        cls: type,
        raw: object,
        prefix: str,
        *,
        keys: Mapping[str, str] | None = None,
        required: Collection[str] = (),
        extra: Mapping[str, object] | None = None,
    ) -> Any:
        """Build ``cls`` from the mapping ``raw`` found at ``prefix``: ``keys`` maps the
        file's keys to fields (default :func:`default_keys`), ``required`` are file keys
        that must be there, ``extra`` fields are passed as given."""
        source, error = self.source, self.error
        data = mapping(raw, source, prefix, error)
        keys = dict(keys) if keys is not None else default_keys(cls)
        reject_unknown(data, list(keys), source, prefix, error)
        for key in required:
            if key not in data:
                raise error(source, f"{prefix}.{key}" if prefix else key, "missing")
        specs = {s.name: s for s in field_specs(cls)}
        kwargs: dict[str, object] = dict(extra or {})
        for key, name in keys.items():
            if key in data:
                try:
                    kwargs[name] = _value(specs[name], data[key], self.quantity)
                except Bad as exc:
                    raise error(source, f"{prefix}.{key}" if prefix else key, exc.problem) from None
        try:
            return cls(**kwargs)
        except FieldError as exc:
            raise section_error(exc, data, keys, specs, self, prefix) from None


def section_error(
    exc: FieldError,
    data: Mapping[Any, Any],
    keys: Mapping[str, str],
    specs: Mapping[str, FieldSpec],
    reader: SectionReader,
    prefix: str,
) -> InputError:
    """``exc`` of a class built from ``data`` as ``error`` naming the file's key and
    showing the value as the file wrote it."""
    by_field = {name: key for key, name in keys.items()}
    key = by_field.get(exc.field, exc.field)
    problem = exc.problem
    raw: object = data.get(key, exc.value)
    spec = specs.get(exc.field)
    if exc.expected and spec is not None:
        if exc.item and spec.item is not None:
            spec = spec.item
            raw = exc.value
            if exc.index and isinstance(data.get(key), list) and exc.index[0] < len(data[key]):
                raw = data[key][exc.index[0]]
        got = f", got {show(raw)}" if key in data else ""
        if spec.length is not None and isinstance(raw, list):
            got = f", got {len(raw)}"
        problem = f"expected {describe(spec, units=reader.units)}{got}"
    full = key + "".join(f"[{k}]" for k in exc.index)
    return reader.error(reader.source, f"{prefix}.{full}" if prefix else full, problem)
