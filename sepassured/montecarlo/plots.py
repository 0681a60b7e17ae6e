"""Figures of a Monte Carlo run (matplotlib, Agg backend: no screen needed).

* ``hmd_vmd.png``: each encounter's horizontal and vertical miss distance at the closest
  approach, without avoidance and with each avoiding variant, over the NMAC, well-clear
  and configured-separation boxes;
* ``risk_ratio.png``: the NMAC risk ratio and the LoWC ratio with their 95 % intervals
  as the encounters accumulate (in index order): where the estimates settle;
* ``example.png``: one encounter in top and side view, flown with and without avoidance
  (the first whose no-avoidance flight had an NMAC, else a LoWC, else the closest).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Rectangle

from sepassured.encounters.pairing import NMAC, SUAS_WELL_CLEAR
from sepassured.model.plan import Separation
from sepassured.montecarlo.config import VARIANT_LABELS, MonteCarloConfig
from sepassured.montecarlo.encounter import EncounterResult, base_scenario, fly, make_encounter
from sepassured.montecarlo.stats import mover_ratio, wilson
from sepassured.plot import save_figure
from sepassured.units import FT_M

SCATTER_VARIANTS = ("none", "sepassured", "clairvoyant", "reactive-perpendicular")
"""The panels of the miss-distance figure (those flown)."""
EXAMPLE_VARIANTS = ("none", "sepassured")


def _boxes(ax: Axes, configured: Separation) -> None:
    for sep, colour, label in (
        (NMAC, "tab:red", "NMAC"),
        (SUAS_WELL_CLEAR, "tab:orange", "well clear"),
        (configured, "tab:gray", "configured"),
    ):
        h, v = sep.horizontal_m / FT_M, sep.vertical_m / FT_M
        ax.add_patch(
            Rectangle((0, -v), h, 2 * v, fill=False, edgecolor=colour, linewidth=1.2, label=label)
        )


def plot_miss_distances(
    out: Path, results: Sequence[EncounterResult], configured: Separation, title: str
) -> Path:
    variants = [v for v in SCATTER_VARIANTS if results and v in results[0].runs]
    fig, axes = plt.subplots(1, len(variants), figsize=(4.6 * len(variants), 4.4), squeeze=False)
    h_lim = 1.15 * configured.horizontal_m / FT_M
    v_lim = 1.6 * configured.vertical_m / FT_M
    for ax, v in zip(axes[0], variants, strict=True):
        runs = [r.runs[v] for r in results]
        h = np.array([m.hmd_m for m in runs]) / FT_M
        z = np.array([m.vmd_m for m in runs]) / FT_M
        colour = np.where(
            [m.nmac for m in runs],
            "tab:red",
            np.where([m.lowc for m in runs], "tab:orange", "tab:blue"),
        )
        ax.scatter(np.minimum(h, h_lim), np.clip(z, -v_lim, v_lim), s=6, c=colour, alpha=0.6)
        _boxes(ax, configured)
        nmac, lowc = sum(m.nmac for m in runs), sum(m.lowc for m in runs)
        ax.set_title(f"{VARIANT_LABELS[v]}\nNMAC {nmac}, LoWC {lowc} of {len(runs)}", fontsize=9)
        ax.set_xlim(0, h_lim)
        ax.set_ylim(-v_lim, v_lim)
        ax.set_xlabel("HMD at CPA (ft)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("VMD at CPA (ft, intruder above +)")
    axes[0][0].legend(loc="lower right", fontsize=7)
    return save_figure(fig, out, title, dpi=110, title_size=10)


def running_ratio(
    system: Sequence[bool], baseline: Sequence[bool]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ratio, low, high) after each encounter (NaN while undefined, high inf unbounded)."""
    n = np.arange(1, len(system) + 1, dtype=float)
    k1 = np.cumsum(np.asarray(system, dtype=float))
    k0 = np.cumsum(np.asarray(baseline, dtype=float))
    ratio = np.full(n.size, np.nan)
    lo = np.full(n.size, np.nan)
    hi = np.full(n.size, np.nan)
    for i in range(n.size):
        if k0[i] <= 0:
            continue
        p1, p0 = k1[i] / n[i], k0[i] / n[i]
        ratio[i] = p1 / p0
        a, b = mover_ratio(p1, wilson(k1[i], n[i]), p0, wilson(k0[i], n[i]))
        lo[i], hi[i] = a, np.inf if b is None else b
    return ratio, lo, hi


def plot_running_ratios(out: Path, results: Sequence[EncounterResult], title: str) -> Path:
    variants = [v for v in VARIANT_LABELS if results and v in results[0].runs and v != "none"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.4))
    if "none" in (results[0].runs if results else {}):
        for ax, event, name in (
            (axes[0], "nmac", "NMAC risk ratio"),
            (axes[1], "lowc", "LoWC ratio"),
        ):
            base = [getattr(r.runs["none"], event) for r in results]
            x = np.arange(1, len(results) + 1)
            for v in variants:
                flags = [getattr(r.runs[v], event) for r in results]
                ratio, lo, hi = running_ratio(flags, base)
                (line,) = ax.plot(x, ratio, label=VARIANT_LABELS[v], linewidth=1.2)
                ax.fill_between(x, lo, np.minimum(hi, 10.0), color=line.get_color(), alpha=0.12)
            ax.set_xscale("log")
            ax.set_xlim(1, max(len(results), 2))
            ax.set_ylim(0, 1.2)
            ax.set_xlabel("encounters")
            ax.set_title(f"{name} (95 % interval shaded)", fontsize=10)
            ax.grid(alpha=0.3, which="both")
        axes[1].legend(fontsize=7, loc="upper right")
    return save_figure(fig, out, title, dpi=110, title_size=10)


def _example_index(results: Sequence[EncounterResult]) -> int:
    for key in ("nmac", "lowc"):
        for r in results:
            if "none" in r.runs and getattr(r.runs["none"], key):
                return r.index
    return min(results, key=lambda r: r.runs["none"].hmd_m if "none" in r.runs else 0.0).index


def plot_example(
    out: Path, config: MonteCarloConfig, results: Sequence[EncounterResult], title: str
) -> Path:
    """Re-fly one encounter (from its seed and index) and draw it."""
    index = _example_index(results)
    enc = make_encounter(config.seed, index, config)
    variants = [v for v in EXAMPLE_VARIANTS if v in config.variants]
    flights = {v: fly(enc, v) for v in variants}
    fig, (top, side) = plt.subplots(1, 2, figsize=(13, 5.2))
    styles = {"none": dict(linestyle="--", color="tab:gray"), "sepassured": dict(color="tab:blue")}
    first = next(iter(flights.values()))
    for ident, track in first.truth.items():
        top.plot(track[:, 0] / FT_M, track[:, 1] / FT_M, color="tab:red", linewidth=1.0)
        top.plot(track[0, 0] / FT_M, track[0, 1] / FT_M, "o", color="tab:red", markersize=4)
        top.annotate(ident, (track[0, 0] / FT_M, track[0, 1] / FT_M), fontsize=8)
    for v, r in flights.items():
        xyz = np.array([n.position_m for n in r.flown]) / FT_M
        t = np.array([n.t_s for n in r.flown])
        top.plot(xyz[:, 0], xyz[:, 1], label=VARIANT_LABELS[v], **styles.get(v, {}))
        side.plot(t, xyz[:, 2], label=f"ownship, {VARIANT_LABELS[v]}", **styles.get(v, {}))
    for ident, track in first.truth.items():
        t = np.array([n.t_s for n in first.flown])
        side.plot(t, track[:, 2] / FT_M, color="tab:red", linewidth=1.0, label=f"intruder {ident}")
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x, east of the leg (ft)")
    top.set_ylabel("y, along the leg (ft)")
    top.set_title("top view", fontsize=10)
    side.set_xlabel("time (s)")
    side.set_ylabel("altitude (ft)")
    side.set_title("side view", fontsize=10)
    for ax in (top, side):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    metrics = ", ".join(
        f"{v}: {'NMAC' if m.nmac else 'LoWC' if m.lowc else 'clear'} (HMD {m.hmd_m / FT_M:.0f} ft)"
        for v, m in next(r for r in results if r.index == index).runs.items()
        if v in flights
    )
    return save_figure(fig, out, f"{title}: encounter {index} ({metrics})", dpi=110, title_size=10)


def write_plots(
    directory: Path, config: MonteCarloConfig, results: Sequence[EncounterResult]
) -> list[Path]:
    """The three figures of a run into ``directory`` (created)."""
    directory.mkdir(parents=True, exist_ok=True)
    configured = base_scenario().separation
    title = f"montecarlo {config.model}, seed {config.seed}, {len(results)} encounters"
    out = [
        plot_miss_distances(directory / "hmd_vmd.png", results, configured, title),
        plot_running_ratios(directory / "risk_ratio.png", results, title),
    ]
    if results:
        out.append(plot_example(directory / "example.png", config, results, title))
    return out
