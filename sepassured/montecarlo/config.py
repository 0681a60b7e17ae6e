"""What a Monte Carlo run draws and flies: :class:`MonteCarloConfig` and the variants."""

from __future__ import annotations

from dataclasses import dataclass

from sepassured.encounters.bayes import MODEL_FILES
from sepassured.encounters.pairing import PairingConfig
from sepassured.errors import InputError
from sepassured.model.wind import Wind

VARIANTS: tuple[str, ...] = (
    "sepassured",
    "sepassured-k0",
    "none",
    "reactive-vertical",
    "reactive-perpendicular",
    "clairvoyant",
)
"""Every avoidance variant flown on each encounter, in table order."""

VARIANT_LABELS = {
    "sepassured": "sepassured (2-sigma buffers)",
    "sepassured-k0": "sepassured, no buffers (k=0)",
    "none": "no avoidance",
    "reactive-vertical": "reactive AP_Avoidance: climb/descend",
    "reactive-perpendicular": "reactive AP_Avoidance: perpendicular",
    "clairvoyant": "clairvoyant sepassured (true futures)",
}

MODELS: tuple[str, ...] = ("random", *MODEL_FILES)
"""``random``: the project's own geometry (:mod:`sepassured.encounters.synthetic`); the
others: the MIT LL encounter models (:mod:`sepassured.encounters.pairing`)."""

LEAD_IN_NMI = 1.0
"""The random set's conflicts are drawn on the leg after its first nautical mile (about
two minutes at 29 kt), so every encounter starts with room to avoid: a conflict drawn in
the first seconds of a flight is one no aircraft limited to 8 degrees of climb and 45
degrees off track can avoid, and would only measure the geometry."""

RANDOM_MAX_INTRUDERS = 20
"""The random set's traffic: 1-20 intruders (dense traffic is what it measures)."""
MODEL_MAX_INTRUDERS = 1
"""A model encounter has one intruder unless asked for more (the field's pairwise set)."""
MODEL_MAX_WIND_MPS = 10.0
"""Model encounters get a random wind of up to 10 m/s; the random set flies in calm air
unless asked (so its figures stay comparable with the earlier ones)."""


def _bad(key: str, problem: str) -> InputError:
    return InputError("MonteCarloConfig", key, problem)


@dataclass(frozen=True, slots=True, kw_only=True)
class MonteCarloConfig:
    encounters: int = 50
    seed: int = 1
    model: str = "random"
    """``random`` or an encounter model (:data:`MODELS`)."""
    min_intruders: int = 1
    max_intruders: int | None = None
    """None: :data:`RANDOM_MAX_INTRUDERS` for ``random``, :data:`MODEL_MAX_INTRUDERS` for
    a model."""
    min_length_nmi: float = 5.0
    """Leg lengths of the random set (model legs follow from their CPA times)."""
    max_length_nmi: float = 8.0
    manoeuvre_probability: float = 0.3
    """Chance that a random-set intruder manoeuvres (turns, maybe climbs); model intruders
    manoeuvre as their model says."""
    wind: Wind | None = None
    """One wind for every encounter; None: a random one per encounter (below)."""
    max_wind_mps: float | None = None
    """Random winds up to this speed from any direction; None: 0 for ``random``,
    :data:`MODEL_MAX_WIND_MPS` for a model."""
    variants: tuple[str, ...] = VARIANTS

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise _bad("model", f"expected one of {', '.join(MODELS)}, got {self.model!r}")
        random = self.model == "random"
        if self.max_intruders is None:
            top = RANDOM_MAX_INTRUDERS if random else MODEL_MAX_INTRUDERS
            object.__setattr__(self, "max_intruders", max(top, self.min_intruders))
        if self.max_wind_mps is None:
            object.__setattr__(self, "max_wind_mps", 0.0 if random else MODEL_MAX_WIND_MPS)
        if self.encounters < 1:
            raise _bad("encounters", f"expected >= 1, got {self.encounters}")
        assert self.max_intruders is not None and self.max_wind_mps is not None
        if not 1 <= self.min_intruders <= self.max_intruders:
            raise _bad(
                "min_intruders/max_intruders",
                f"expected 1 <= min <= max, got {self.min_intruders}..{self.max_intruders}",
            )
        if not LEAD_IN_NMI < self.min_length_nmi <= self.max_length_nmi:
            raise _bad(
                "min_length_nmi/max_length_nmi",
                f"expected {LEAD_IN_NMI:g} (the lead-in) < min <= max, got "
                f"{self.min_length_nmi}..{self.max_length_nmi}",
            )
        if not 0 <= self.manoeuvre_probability <= 1:
            raise _bad("manoeuvre_probability", f"expected 0..1, got {self.manoeuvre_probability}")
        if not 0 <= self.max_wind_mps <= 20:
            raise _bad("max_wind_mps", f"expected 0..20 m/s, got {self.max_wind_mps}")
        if not random:  # the pairing's own limits, checked before any worker starts
            PairingConfig(
                model=self.model,
                min_intruders=self.min_intruders,
                max_intruders=self.max_intruders,
                max_wind_mps=self.max_wind_mps,
                wind=self.wind,
            )
        unknown = [v for v in self.variants if v not in VARIANTS]
        if unknown or not self.variants:
            raise _bad(
                "variants", f"expected some of {', '.join(VARIANTS)}, got {list(self.variants)}"
            )

    @property
    def intruder_range(self) -> tuple[int, int]:
        assert self.max_intruders is not None
        return self.min_intruders, self.max_intruders
