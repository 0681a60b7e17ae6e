"""Monte Carlo of the closed loop: many encounters, each flown by several avoidance variants.

* :mod:`~sepassured.montecarlo.config`: what a run draws and flies
  (:class:`MonteCarloConfig`, the variants);
* :mod:`~sepassured.montecarlo.encounter`: encounter ``i`` of seed ``S``, from
  ``(S, i)`` alone, and one variant's flight of it, scored against the true tracks;
* :mod:`~sepassured.montecarlo.runner`: inline, a local process pool or a Dask cluster;
* :mod:`~sepassured.montecarlo.summary`: the tables, the safety ratios, the JSON;
* :mod:`~sepassured.montecarlo.stats`: Wilson and MOVER-R intervals of the risk ratios;
* :mod:`~sepassured.montecarlo.plots`: HMD/VMD at CPA, the risk ratio against the
  number of encounters, an example encounter.
"""

from __future__ import annotations

from sepassured.montecarlo.config import (
    MODELS,
    VARIANT_LABELS,
    VARIANTS,
    MonteCarloConfig,
)
from sepassured.montecarlo.encounter import (
    Encounter,
    EncounterResult,
    RunMetrics,
    fly,
    fly_variant,
    make_encounter,
    run_encounter,
)
from sepassured.montecarlo.runner import Progress, run_montecarlo
from sepassured.montecarlo.summary import (
    SAFETY_LEGEND,
    BoundShare,
    SafetySummary,
    VariantSummary,
    bound_shares,
    format_bands,
    format_bound,
    format_safety,
    format_table,
    safety,
    summarise,
    to_json,
)

__all__ = [
    "MODELS",
    "SAFETY_LEGEND",
    "VARIANTS",
    "VARIANT_LABELS",
    "BoundShare",
    "Encounter",
    "EncounterResult",
    "MonteCarloConfig",
    "Progress",
    "RunMetrics",
    "SafetySummary",
    "VariantSummary",
    "bound_shares",
    "fly",
    "fly_variant",
    "format_bands",
    "format_bound",
    "format_safety",
    "format_table",
    "make_encounter",
    "run_encounter",
    "run_montecarlo",
    "safety",
    "summarise",
    "to_json",
]
