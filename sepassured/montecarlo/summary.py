"""What a Monte Carlo run says: the tables, the safety ratios and the JSON (pure).

Two views of the same flights:

* :func:`summarise` / :func:`format_table`: loss of the configured separation (the
  minima the planner keeps: the paper's 4,000 ft / 500 ft), its seconds, the smallest
  separation ratio, path penalty, replans and planner time, per variant;
* :func:`safety` / :func:`format_safety`: the field's measures, per variant: encounters
  with an NMAC (500 ft / 100 ft), a loss of sUAS well clear (LoWC, 2,000 ft / 250 ft) and
  a LoS, the **risk ratio** (NMAC) and the **LoWC ratio** against no avoidance on the same
  encounters with their 95 % intervals (:mod:`sepassured.montecarlo.stats`), mean path
  penalty, largest deviation and uploads; unweighted, and weighted by each encounter's
  relative-speed weight.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from sepassured.montecarlo.config import VARIANT_LABELS, VARIANTS, MonteCarloConfig
from sepassured.montecarlo.encounter import EncounterResult
from sepassured.montecarlo.stats import Ratio, risk_ratio
from sepassured.units import FT_M


def _percentile(values: Sequence[float], q: float) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.percentile(finite, q)) if finite else math.inf


@dataclass(frozen=True, slots=True, kw_only=True)
class VariantSummary:
    variant: str
    encounters: int
    los_rate: float
    """Fraction of encounters with any loss of separation."""
    mean_los_s: float
    """Mean seconds in loss of separation per encounter (all encounters)."""
    min_sep_p5: float
    """5th percentile of the encounters' minimum separation ratio max(h/H, v/V)."""
    min_sep_median: float
    path_penalty_m: float
    """Mean extra distance flown over the no-avoidance (straight) flight."""
    path_penalty_pct: float
    reached_end: int
    replans_mean: float
    infeasible_pct: float
    """Share of the replans that found no safe path."""
    plan_ms_median: float
    plan_ms_p95: float


def summarise(results: Iterable[EncounterResult]) -> list[VariantSummary]:
    """One row per variant (in :data:`VARIANTS` order)."""
    res = list(results)
    variants = [v for v in VARIANTS if res and v in res[0].runs]
    rows = []
    for v in variants:
        runs = [r.runs[v] for r in res]
        pen_m, pen_pct = [], []
        for r in res:
            straight = r.runs["none"].path_length_m if "none" in r.runs else r.length_m
            pen_m.append(r.runs[v].path_length_m - straight)
            pen_pct.append(100.0 * (r.runs[v].path_length_m - straight) / straight)
        plan = [ms for m in runs for ms in m.plan_ms]
        ratios = [m.min_separation_ratio for m in runs]
        rows.append(
            VariantSummary(
                variant=v,
                encounters=len(runs),
                los_rate=sum(m.los_seconds > 0 for m in runs) / len(runs),
                mean_los_s=statistics.fmean(m.los_seconds for m in runs),
                min_sep_p5=_percentile(ratios, 5),
                min_sep_median=_percentile(ratios, 50),
                path_penalty_m=statistics.fmean(pen_m),
                path_penalty_pct=statistics.fmean(pen_pct),
                reached_end=sum(m.reached_end for m in runs),
                replans_mean=statistics.fmean(m.replans for m in runs),
                infeasible_pct=100.0 * sum(m.infeasible for m in runs) / replans
                if (replans := sum(m.replans for m in runs)) and v.startswith("sepassured")
                else 0.0,
                plan_ms_median=_percentile(plan, 50) if plan else 0.0,
                plan_ms_p95=_percentile(plan, 95) if plan else 0.0,
            )
        )
    return rows


def format_table(rows: Sequence[VariantSummary], *, timing: bool = True) -> str:
    """The results table (plain text); ``timing=False`` leaves out the wall-clock columns
    (everything else is reproducible from the seed)."""
    head = (
        f"{'variant':<38}{'LOS rate':>9}{'LOS s':>8}{'minsep p5':>10}{'median':>8}"
        f"{'+path m':>9}{'+path %':>8}{'ends':>6}{'replans':>8}{'infeas':>7}"
    )
    if timing:
        head += f"{'plan ms p50':>12}{'p95':>7}"
    lines = [head]
    for r in rows:
        line = (
            f"{VARIANT_LABELS[r.variant]:<38}{100 * r.los_rate:>8.1f}%{r.mean_los_s:>8.1f}"
            f"{r.min_sep_p5:>10.3f}{r.min_sep_median:>8.3f}{r.path_penalty_m:>9.0f}"
            f"{r.path_penalty_pct:>8.2f}{r.reached_end:>6}{r.replans_mean:>8.1f}"
            f"{r.infeasible_pct:>6.0f}%"
        )
        if timing:
            line += f"{r.plan_ms_median:>12.2f}{r.plan_ms_p95:>7.1f}"
        lines.append(line)
    return "\n".join(lines)


INTRUDER_BANDS = ((1, 5), (6, 10), (11, 20))
"""Intruder-count bands of :func:`format_bands` (sparse, busy, dense traffic)."""


def format_bands(results: Sequence[EncounterResult]) -> str:
    """LOS rate and mean LOS seconds per variant, by number of intruders."""
    res = list(results)
    variants = [v for v in VARIANTS if res and v in res[0].runs]
    head = f"{'variant':<38}" + "".join(
        f"{f'{lo}-{hi} intruders':>22}" for lo, hi in INTRUDER_BANDS
    )
    lines = [head]
    for v in variants:
        cells = []
        for lo, hi in INTRUDER_BANDS:
            runs = [r.runs[v] for r in res if lo <= r.intruders <= hi]
            if not runs:
                cells.append(f"{'-':>22}")
                continue
            rate = 100.0 * sum(m.los_seconds > 0 for m in runs) / len(runs)
            mean = statistics.fmean(m.los_seconds for m in runs)
            cells.append(f"{f'{rate:.0f}% {mean:.0f} s (n={len(runs)})':>22}")
        lines.append(f"{VARIANT_LABELS[v]:<38}" + "".join(cells))
    return "\n".join(lines)


# --------------------------------------------------------------------------- safety


@dataclass(frozen=True, slots=True, kw_only=True)
class SafetySummary:
    """The field's measures for one variant (see the module docstring)."""

    variant: str
    encounters: int
    nmac: int
    lowc: int
    los: int
    risk_ratio: Ratio
    lowc_ratio: Ratio
    weighted_risk_ratio: Ratio
    weighted_lowc_ratio: Ratio
    mean_path_penalty_pct: float
    """Mean extra path over the no-avoidance flight of the same encounter, per cent."""
    mean_max_lateral_m: float
    """Mean over encounters of the largest horizontal distance from the leg."""
    max_lateral_m: float
    mean_max_vertical_m: float
    mean_uploads: float


_UNDEFINED = Ratio(events=0.0, baseline_events=0.0, value=None, ci=None)


def _identity(flags: Sequence[bool], weights: Sequence[float] | None) -> Ratio:
    """The baseline against itself: exactly 1 where it has events."""
    if weights is None:
        events = float(sum(flags))
    else:
        events = sum(w for w, f in zip(weights, flags, strict=True) if f) / sum(weights)
    if events <= 0:
        return Ratio(events=0.0, baseline_events=0.0, value=None, ci=None)
    return Ratio(events=events, baseline_events=events, value=1.0, ci=(1.0, 1.0))


def safety(results: Iterable[EncounterResult], baseline: str = "none") -> list[SafetySummary]:
    """One row per variant (in table order); ratios against ``baseline`` (None where it
    was not flown or had no event)."""
    res = list(results)
    variants = [v for v in VARIANTS if res and v in res[0].runs]
    weights = [r.weight for r in res]
    rows = []
    for v in variants:
        runs = [r.runs[v] for r in res]
        nmac = [m.nmac for m in runs]
        lowc = [m.lowc for m in runs]
        ratios: list[Ratio] = [_UNDEFINED] * 4
        if baseline in variants:
            base_nmac = [r.runs[baseline].nmac for r in res]
            base_lowc = [r.runs[baseline].lowc for r in res]
            if v == baseline:
                ratios = [
                    _identity(nmac, None),
                    _identity(lowc, None),
                    _identity(nmac, weights),
                    _identity(lowc, weights),
                ]
            else:
                ratios = [
                    risk_ratio(nmac, base_nmac),
                    risk_ratio(lowc, base_lowc),
                    risk_ratio(nmac, base_nmac, weights),
                    risk_ratio(lowc, base_lowc, weights),
                ]
        penalty = [
            100.0 * (r.runs[v].path_length_m - straight) / straight
            for r in res
            if (straight := (r.runs[baseline].path_length_m if baseline in r.runs else r.length_m))
            > 0
        ]
        rows.append(
            SafetySummary(
                variant=v,
                encounters=len(runs),
                nmac=sum(nmac),
                lowc=sum(lowc),
                los=sum(m.los_seconds > 0 for m in runs),
                risk_ratio=ratios[0],
                lowc_ratio=ratios[1],
                weighted_risk_ratio=ratios[2],
                weighted_lowc_ratio=ratios[3],
                mean_path_penalty_pct=statistics.fmean(penalty) if penalty else 0.0,
                mean_max_lateral_m=statistics.fmean(m.max_lateral_m for m in runs),
                max_lateral_m=max(m.max_lateral_m for m in runs),
                mean_max_vertical_m=statistics.fmean(m.max_vertical_m for m in runs),
                mean_uploads=statistics.fmean(m.uploads for m in runs),
            )
        )
    return rows


def _ratio_text(r: Ratio) -> str:
    if r.value is None or r.ci is None:
        return f"{'-':<22}"
    hi = "inf" if r.ci[1] is None else f"{r.ci[1]:.3f}"
    return f"{f'{r.value:.3f} [{r.ci[0]:.3f}, {hi}]':<22}"


def format_safety(rows: Sequence[SafetySummary], *, weighted: bool = False) -> str:
    """The safety table: counts, ratios with their 95 % intervals, cost of avoiding."""
    head = (
        f"{'variant':<38}{'enc':>6}{'NMAC':>6}{'LoWC':>6}{'LoS':>6}  "
        f"{'risk ratio [95% CI]':<22}{'LoWC ratio [95% CI]':<22}"
        f"{'+path %':>8}{'dev ft':>8}{'max':>7}{'dz ft':>7}{'upl':>6}"
    )
    lines = [head]
    for r in rows:
        rr = r.weighted_risk_ratio if weighted else r.risk_ratio
        lr = r.weighted_lowc_ratio if weighted else r.lowc_ratio
        lines.append(
            f"{VARIANT_LABELS[r.variant]:<38}{r.encounters:>6}{r.nmac:>6}{r.lowc:>6}{r.los:>6}  "
            f"{_ratio_text(rr)}{_ratio_text(lr)}{r.mean_path_penalty_pct:>8.2f}"
            f"{r.mean_max_lateral_m / FT_M:>8.0f}{r.max_lateral_m / FT_M:>7.0f}"
            f"{r.mean_max_vertical_m / FT_M:>7.0f}{r.mean_uploads:>6.1f}"
        )
    return "\n".join(lines)


SAFETY_LEGEND = (
    "NMAC: encounters within 500 ft / 100 ft; LoWC: within 2,000 ft / 250 ft (sUAS well "
    "clear); LoS: within the configured minima; ratios: P(event) with the variant / P(event) "
    "with no avoidance on the same encounters, 95 % MOVER-R interval of Wilson intervals "
    "(conservative: it ignores the pairing); +path: extra path over the no-avoidance "
    "flight; dev: mean (and max) largest distance off the leg; dz: mean largest height "
    "change; upl: uploads (reactive: commands) per encounter."
)


# --------------------------------------------------------------------------- JSON


def _num(x: float | None, digits: int = 6) -> float | None:
    return round(x, digits) if x is not None and math.isfinite(x) else None


def _ci(r: Ratio) -> list[float | None] | None:
    return None if r.ci is None else [_num(r.ci[0]), _num(r.ci[1])]


def variants_json(rows: Sequence[SafetySummary], *, weighted: bool = False) -> dict[str, Any]:
    """``variants.V`` of the montecarlo JSON contract (DESIGN.md), one entry per variant."""
    out: dict[str, Any] = {}
    for r in rows:
        rr = r.weighted_risk_ratio if weighted else r.risk_ratio
        lr = r.weighted_lowc_ratio if weighted else r.lowc_ratio
        out[r.variant] = {
            "encounters": r.encounters,
            "nmac": _num(rr.events) if weighted else r.nmac,
            "lowc": _num(lr.events) if weighted else r.lowc,
            "los": r.los,
            "risk_ratio": _num(rr.value),
            "risk_ratio_ci": _ci(rr),
            "lowc_ratio": _num(lr.value),
            "lowc_ratio_ci": _ci(lr),
            "mean_path_penalty": _num(r.mean_path_penalty_pct, 4),
        }
    return out


def to_json(
    config: MonteCarloConfig,
    results: Sequence[EncounterResult],
    rows: Sequence[VariantSummary],
    safe: Sequence[SafetySummary] | None = None,
) -> dict[str, Any]:
    """A JSON-able document: configuration, summary rows, the per-variant safety measures
    (``variants``; ``weighted``: the same with relative-speed weights, whose ``nmac`` and
    ``lowc`` are weighted shares of the encounters) and every encounter's metrics."""
    safe = list(safe) if safe is not None else safety(results)

    def finite(x: float) -> float | None:
        return round(x, 6) if math.isfinite(x) else None

    return {
        "config": {**asdict(config), "variants": list(config.variants)},
        "units": {
            "length": "m",
            "time": "s",
            "min_separation": "ratio max(h/H, v/V)",
            "mean_path_penalty": "per cent of the no-avoidance flight's path",
        },
        "summary": [
            {k: (finite(v) if isinstance(v, float) else v) for k, v in asdict(r).items()}
            for r in rows
        ],
        "variants": variants_json(safe),
        "weighted": variants_json(safe, weighted=True),
        "clairvoyant_bound": {
            b.event: {"sepassured": b.encounters, "also_clairvoyant": b.also_clairvoyant}
            for b in bound_shares(results)
        },
        "ratio_ci": "95 % MOVER-R of Wilson score intervals (independent proportions: "
        "conservative); weighted: Wilson at Kish's effective sample size",
        "encounters": [
            {
                "index": r.index,
                "intruders": r.intruders,
                "manoeuvring": r.manoeuvring,
                "kinds": list(r.kinds),
                "length_m": round(r.length_m, 3),
                "weight": round(r.weight, 6),
                "wind": {
                    "speed_mps": round(r.wind.speed_mps, 3),
                    "from_deg": round(r.wind.from_deg, 2),
                },
                "airspeed_mps": round(r.airspeed_mps, 3),
                "height_m": round(r.height_m, 2),
                "design": [
                    {"cpa_s": round(c, 3), "hmd_m": round(h, 3), "vmd_m": round(z, 3)}
                    for c, h, z in r.design
                ],
                "runs": {
                    v: {
                        "los_seconds": round(m.los_seconds, 4),
                        "min_separation_ratio": finite(m.min_separation_ratio),
                        "nmac": m.nmac,
                        "lowc": m.lowc,
                        "lowc_seconds": round(m.lowc_seconds, 4),
                        "hmd_m": finite(m.hmd_m),
                        "vmd_m": finite(m.vmd_m),
                        "max_lateral_m": round(m.max_lateral_m, 3),
                        "max_vertical_m": round(m.max_vertical_m, 3),
                        "path_length_m": round(m.path_length_m, 3),
                        "reached_end": m.reached_end,
                        "replans": m.replans,
                        "infeasible_replans": m.infeasible,
                        "uploads": m.uploads,
                        "plan_ms_median": round(statistics.median(m.plan_ms), 4)
                        if m.plan_ms
                        else None,
                        "wall_s": round(m.wall_s, 4),
                    }
                    for v, m in r.runs.items()
                },
            }
            for r in results
        ],
    }


# --------------------------------------------------------------------------- the bound


@dataclass(frozen=True, slots=True, kw_only=True)
class BoundShare:
    """Of the encounters where ``variant`` had an event, how many the clairvoyant had too
    (losses that no better prediction could have saved, with this guardian and aircraft)."""

    event: str
    variant: str
    encounters: int
    also_clairvoyant: int

    @property
    def share(self) -> float | None:
        return self.also_clairvoyant / self.encounters if self.encounters else None


def _event(m: Any, event: str) -> bool:
    return bool(m.los_seconds > 0) if event == "los" else bool(getattr(m, event))


def bound_shares(
    results: Sequence[EncounterResult], variant: str = "sepassured"
) -> list[BoundShare]:
    """For LoS, LoWC and NMAC: :class:`BoundShare` of ``variant`` (empty when either
    it or the clairvoyant was not flown)."""
    if not results or variant not in results[0].runs or "clairvoyant" not in results[0].runs:
        return []
    out = []
    for event in ("los", "lowc", "nmac"):
        hit = [r for r in results if _event(r.runs[variant], event)]
        both = sum(_event(r.runs["clairvoyant"], event) for r in hit)
        out.append(
            BoundShare(event=event, variant=variant, encounters=len(hit), also_clairvoyant=both)
        )
    return out


def format_bound(shares: Sequence[BoundShare]) -> str:
    names = {"los": "lost separation", "lowc": "lost well clear", "nmac": "had an NMAC"}
    lines = []
    for b in shares:
        share = "" if b.share is None else f" ({100 * b.share:.0f} %)"
        lines.append(
            f"{b.variant} {names[b.event]} in {b.encounters} encounters; the clairvoyant "
            f"too in {b.also_clairvoyant} of them{share}"
        )
    return "\n".join(lines)
