"""MIT Lincoln Laboratory encounter-model parameter files, read into count tables.

A model is two Bayesian networks over discretised variables (the file format is described
in ``sepassured/data/encounter-models/README.md``):

* the **initial** network: geographic domain ``G``, airspace class ``A``, altitude layer
  ``L``, airspeed ``v``, acceleration, vertical rate and turn rate, each a bin index;
* the **transition** network: the same seven at time t, and the three rates at t + 1 s,
  of which only the three t + 1 variables have count tables.

Each variable ``i`` with parents has a count table ``N_i`` of ``r_i`` bins by ``q_i``
parent states (the product of the parents' arities). The file stores it column-major,
the parent state's index formed with the lowest-numbered parent varying fastest; here
:attr:`Network.counts` holds it transposed, one row per parent state, so that
``counts[i][j]`` is the distribution of variable ``i`` given parent state ``j``.

Everything is 0-based here (the file's bins are 1-based): bin ``k`` of a continuous
variable spans ``edges[k]`` to ``edges[k + 1]``.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import field
from importlib import resources
from pathlib import Path

import numpy as np

from sepassured.errors import InputError
from sepassured.model import frozen

MODEL_FILES = {
    "fwse": "uncor_1200only_fwse_v1p2.txt",
    "fwme": "uncor_1200only_fwme_v1p2.txt",
    "rotorcraft": "uncor_1200only_rotorcraft_v1p2.txt",
}
"""The bundled models (VFR 1200-code traffic, v1.2): fixed-wing single-engine,
multi-engine, rotorcraft."""

MODEL_LABELS = {
    "fwse": "fixed-wing single-engine (VFR 1200)",
    "fwme": "fixed-wing multi-engine (VFR 1200)",
    "rotorcraft": "rotorcraft (VFR 1200)",
}

SECTIONS = (
    "labels_initial",
    "G_initial",
    "r_initial",
    "N_initial",
    "labels_transition",
    "G_transition",
    "r_transition",
    "N_transition",
    "boundaries",
    "resample_rates",
)
"""The sections of a parameter file, in the order the format gives them."""


@frozen
class Network:
    """One Bayesian network: each variable's parents, arity and count table."""

    labels: tuple[str, ...]
    parents: tuple[tuple[int, ...], ...]
    """Parent indices of each variable, ascending (the file's adjacency matrix)."""
    arity: tuple[int, ...]
    counts: tuple[np.ndarray | None, ...] = field(compare=False)
    """``(q_i, r_i)`` counts per variable, one row per parent state; None for variables
    without a table (the transition network's time-t variables, which are given)."""

    def parent_state(self, var: int, bins: np.ndarray) -> np.ndarray:
        """Index of the parents' joint state of ``var`` for each row of ``bins`` (``(n,
        len(labels))`` bin indices, 0-based): the first parent varies fastest."""
        index = np.zeros(bins.shape[0], dtype=np.int64)
        stride = 1
        for p in self.parents[var]:
            index += bins[:, p] * stride
            stride *= self.arity[p]
        return index


@frozen
class EncounterModel:
    """A parsed parameter file (see the module docstring)."""

    name: str
    source: str
    initial: Network
    transition: Network
    edges: tuple[tuple[float, ...] | None, ...]
    """Bin edges of each initial variable; None for the discrete ones (``G``, ``A``)."""
    resample_rates: tuple[float, ...]
    """Per initial variable: chance per second of re-drawing a value within its bin."""
    temporal_map: tuple[tuple[int, int], ...]
    """(variable at t, the same variable at t + 1) in the transition network's indices."""

    def index(self, label: str) -> int:
        """The initial network's index of ``label`` (e.g. ``"L"`` or ``"\\dot h"``)."""
        try:
            return self.initial.labels.index(label)
        except ValueError:
            raise InputError(self.source, "labels_initial", f"no variable {label!r}") from None

    def zero_bin(self, var: int) -> int | None:
        """The bin of ``var`` that spans zero (its values are exactly 0), if any: the
        model's convention for "no acceleration", "level" and "not turning"."""
        edges = self.edges[var]
        if edges is None or len(edges) <= 2:
            return None
        for k in range(len(edges) - 1):
            if edges[k] < 0 < edges[k + 1]:
                return k
        return None


def bundled_model_path(name: str) -> Path:
    """The packaged parameter file of model ``name`` (one of :data:`MODEL_FILES`)."""
    if name not in MODEL_FILES:
        raise InputError(
            "--model", name, f"expected one of {', '.join(MODEL_FILES)} (or a model file path)"
        )
    ref = resources.files("sepassured") / "data" / "encounter-models" / MODEL_FILES[name]
    return Path(str(ref))


@functools.lru_cache(maxsize=8)
def load_model(name_or_path: str) -> EncounterModel:
    """A bundled model by name, or a parameter file by path (cached per process)."""
    path = bundled_model_path(name_or_path) if name_or_path in MODEL_FILES else Path(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(str(path), "", f"cannot read the model file ({exc.strerror})") from exc
    name = next((k for k, v in MODEL_FILES.items() if v == path.name), path.stem)
    return parse_model(text, source=str(path), name=name)


def _sections(text: str, source: str) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    current: list[str] | None = None
    for raw in text.splitlines():
        line = raw.strip()
        if line.startswith("#"):
            key = line[1:].strip()
            if key in out:
                raise InputError(source, key, "section appears twice")
            current = out.setdefault(key, [])
        elif line:
            if current is None:
                raise InputError(source, "", "data before the first '# section' line")
            current.append(line)
    missing = [s for s in SECTIONS if s not in out]
    if missing:
        raise InputError(source, missing[0], "section missing")
    return out


def _numbers(source: str, key: str, line: str, count: int | None = None) -> np.ndarray:
    try:
        values = np.array(line.split(), dtype=float)
    except ValueError:
        raise InputError(source, key, "expected numbers separated by spaces") from None
    if count is not None and values.size != count:
        raise InputError(source, key, f"expected {count} numbers, got {values.size}")
    if not np.all(np.isfinite(values)):
        raise InputError(source, key, "expected finite numbers")
    return values


def _labels(source: str, key: str, lines: list[str]) -> tuple[str, ...]:
    labels = tuple(m.group(1) for m in re.finditer(r'"([^"]*)"', " ".join(lines)))
    if not labels:
        raise InputError(source, key, 'expected quoted labels ("G", "A", ...)')
    return labels


def _network(sec: dict[str, list[str]], source: str, suffix: str, given: int) -> Network:
    """One network from its sections; variables below ``given`` without parents have no
    table (the transition network's time-t variables)."""
    labels = _labels(source, f"labels_{suffix}", sec[f"labels_{suffix}"])
    n = len(labels)
    g_key = f"G_{suffix}"
    rows = sec[g_key]
    if len(rows) != n:
        raise InputError(source, g_key, f"expected {n} rows (one per variable), got {len(rows)}")
    adj = np.array([_numbers(source, g_key, row, n) for row in rows])
    if not np.isin(adj, (0, 1)).all():
        raise InputError(source, g_key, "expected an adjacency matrix of 0 and 1")
    r_key = f"r_{suffix}"
    arity_f = _numbers(source, r_key, " ".join(sec[r_key]), n)
    if np.any(arity_f < 1) or np.any(arity_f != np.round(arity_f)):
        raise InputError(source, r_key, "expected positive whole numbers of bins")
    arity = tuple(int(a) for a in arity_f)
    parents = tuple(tuple(int(p) for p in np.flatnonzero(adj[:, i])) for i in range(n))
    n_key = f"N_{suffix}"
    flat = _numbers(source, n_key, " ".join(sec[n_key]))
    if np.any(flat < 0):
        raise InputError(source, n_key, "expected counts >= 0")
    sizes = [
        None if i < given and not parents[i] else math.prod(arity[p] for p in parents[i])
        for i in range(n)
    ]
    need = sum(arity[i] * q for i, q in enumerate(sizes) if q is not None)
    if flat.size != need:
        raise InputError(source, n_key, f"expected {need} counts for this network, got {flat.size}")
    counts: list[np.ndarray | None] = []
    offset = 0
    for i, q in enumerate(sizes):
        if q is None:
            counts.append(None)
            continue
        size = arity[i] * q
        # column-major (r, q) in the file: reshaping to (q, r) row-major is its transpose
        counts.append(flat[offset : offset + size].reshape(q, arity[i]))
        offset += size
    return Network(labels=labels, parents=parents, arity=arity, counts=tuple(counts))


def parse_model(text: str, *, source: str = "<model>", name: str = "model") -> EncounterModel:
    """Parse a parameter file's text; errors name the file, the section and the problem."""
    sec = _sections(text, source)
    initial = _network(sec, source, "initial", 0)
    n0 = len(initial.labels)
    transition = _network(sec, source, "transition", n0)
    for i in range(n0):
        if transition.counts[i] is not None:
            raise InputError(source, "G_transition", f"time-t variable {i + 1} has parents")
    if transition.arity[:n0] != initial.arity:
        raise InputError(source, "r_transition", "the time-t arities differ from r_initial")
    temporal = []
    for i, label in enumerate(transition.labels):
        if label.endswith("(t)"):
            nxt = label[:-3] + "(t+1)"
            if nxt not in transition.labels:
                raise InputError(source, "labels_transition", f"{label!r} has no (t+1) partner")
            j = transition.labels.index(nxt)
            if transition.counts[j] is None:
                raise InputError(source, "N_transition", f"{nxt!r} has no count table")
            temporal.append((i, j))
    rows = sec["boundaries"]
    if len(rows) != n0:
        raise InputError(source, "boundaries", f"expected {n0} lines, got {len(rows)}")
    edges: list[tuple[float, ...] | None] = []
    for i, row in enumerate(rows):
        if row == "*":
            edges.append(None)
            continue
        e = _numbers(source, f"boundaries[{i + 1}]", row, initial.arity[i] + 1)
        if np.any(np.diff(e) <= 0):
            raise InputError(source, f"boundaries[{i + 1}]", "expected increasing edges")
        edges.append(tuple(float(v) for v in e))
    rates = _numbers(source, "resample_rates", " ".join(sec["resample_rates"]), n0)
    if np.any((rates < 0) | (rates > 1)):
        raise InputError(source, "resample_rates", "expected probabilities in [0, 1]")
    return EncounterModel(
        name=name,
        source=source,
        initial=initial,
        transition=transition,
        edges=tuple(edges),
        resample_rates=tuple(float(r) for r in rates),
        temporal_map=tuple(temporal),
    )
