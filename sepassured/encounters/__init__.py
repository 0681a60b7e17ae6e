"""Encounters to fly: where the intruders come from.

* :mod:`sepassured.encounters.synthetic`: the project's own random geometry (intruders
  aimed at the nominal path: crossing, head-on, overtaking, climbing, descending), used
  by the benchmark, the property tests and ``montecarlo --model random``;
* :mod:`sepassured.encounters.bayes`: the MIT Lincoln Laboratory uncorrelated encounter
  models (Bayesian networks trained on ADS-B data), read from their parameter files;
* :mod:`sepassured.encounters.sampler`: tracks sampled from such a model (pure NumPy,
  seeded);
* :mod:`sepassured.encounters.pairing`: a small UAS mission leg paired with model
  intruders placed to meet it, the way the field builds encounters for DAA studies.
"""

from __future__ import annotations

from sepassured.encounters.synthetic import (
    KINDS,
    PAPER_SEPARATION,
    random_intruder,
    random_request,
)

__all__ = ["KINDS", "PAPER_SEPARATION", "random_intruder", "random_request"]
