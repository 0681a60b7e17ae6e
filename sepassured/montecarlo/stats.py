"""Risk ratios and their 95 % confidence intervals (pure).

The risk ratio of a system is ``P(event | system) / P(event | no system)``, both
estimated on the same encounters. Its interval here is **MOVER-R** (the method of
variance estimates recovery for a ratio, Donner & Zou 2012) built on each proportion's
**Wilson score interval**, treating the two proportions as independent.

Why this and not a bootstrap: a good system has *no* NMAC in a few thousand encounters,
and then every bootstrap resample has none either, so a percentile bootstrap says
``[0, 0]``, which claims a certainty the data do not have; the Wilson interval of 0 events
in n has a proper upper bound (about 3.8/n), and MOVER carries it into the ratio in
closed form, reproducibly, with no resampling noise. Why independent: the two flights of
an encounter are positively correlated (an encounter that is close without avoidance is
harder with it), and leaving out a positive correlation can only widen a ratio's
interval, so the interval is conservative.

Weighted proportions (e.g. by relative speed) use the same intervals at Kish's effective
sample size ``(sum w)^2 / sum w^2``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from sepassured.model import frozen

Z95 = 1.959963984540054
"""The standard normal quantile of a two-sided 95 % interval."""


def wilson(successes: float, trials: float, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a proportion (``successes`` may be fractional: weighted)."""
    if trials <= 0:
        return (0.0, 1.0)
    p = min(max(successes / trials, 0.0), 1.0)
    z2 = z * z
    centre = (p + z2 / (2 * trials)) / (1 + z2 / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z2 / (4 * trials * trials)) / (1 + z2 / trials)
    return (max(0.0, centre - half), min(1.0, centre + half))


def mover_ratio(
    p1: float, ci1: tuple[float, float], p2: float, ci2: tuple[float, float]
) -> tuple[float, float | None]:
    """MOVER-R interval of ``p1 / p2`` (``p2 > 0``) from each estimate's interval,
    independent. The lower end is 0 when the denominator's interval reaches twice its
    estimate (so few baseline events that the ratio could be anything small); the upper
    end is None (unbounded) when the denominator's interval reaches 0."""
    l1, u1 = ci1
    l2, u2 = ci2
    if p2 <= 0:
        raise ValueError(f"ratio interval: denominator {p2}: expected > 0")
    prod = p1 * p2
    lo = 0.0
    if u2 < 2 * p2:
        disc = prod * prod - l1 * u2 * (2 * p1 - l1) * (2 * p2 - u2)
        lo = max(0.0, (prod - math.sqrt(max(disc, 0.0))) / (u2 * (2 * p2 - u2)))
    hi: float | None = None
    if l2 > 0:
        disc = prod * prod - u1 * l2 * (2 * p1 - u1) * (2 * p2 - l2)
        hi = (prod + math.sqrt(max(disc, 0.0))) / (l2 * (2 * p2 - l2))
    return (lo, hi)


@frozen
class Ratio:
    """A ratio of two event rates on the same encounters, with its 95 % interval; the
    fields are None where undefined (no event without the system)."""

    events: float
    """Events with the system (a weighted sum when weighted)."""
    baseline_events: float
    value: float | None
    ci: tuple[float, float | None] | None
    """(low, high); high None when unbounded."""


def _weighted(flags: Sequence[bool], weights: Sequence[float] | None) -> tuple[float, float]:
    """(weighted event rate, effective sample size)."""
    if weights is None:
        n = len(flags)
        return (sum(flags) / n if n else 0.0, float(n))
    total = sum(weights)
    if total <= 0:
        return (0.0, 0.0)
    rate = sum(w for w, f in zip(weights, flags, strict=True) if f) / total
    return rate, total * total / sum(w * w for w in weights)


def risk_ratio(
    system: Sequence[bool], baseline: Sequence[bool], weights: Sequence[float] | None = None
) -> Ratio:
    """``P(event | system) / P(event | baseline)`` with its interval (module docstring);
    ``system[i]`` and ``baseline[i]`` are the same encounter flown both ways."""
    if len(system) != len(baseline):
        raise ValueError(f"risk ratio: {len(system)} flights against {len(baseline)}")
    p1, n1 = _weighted(system, weights)
    p2, n2 = _weighted(baseline, weights)
    if p2 <= 0:
        return Ratio(events=p1 * n1, baseline_events=0.0, value=None, ci=None)
    ci = mover_ratio(p1, wilson(p1 * n1, n1), p2, wilson(p2 * n2, n2))
    return Ratio(events=p1 * n1, baseline_events=p2 * n2, value=p1 / p2, ci=ci)
