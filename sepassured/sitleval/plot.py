"""The evaluation's figure (matplotlib, Agg: no screen): a top view and a side view of
the flight in the scenario's path frame (the track flown, the route the daemon predicted
for each upload, the intruders' true tracks with their separation volume at the closest
approach), and each intruder's separation ratio over time with the uploads marked.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle, Rectangle

from sepassured.model.plan import Node, Separation
from sepassured.plot import save_figure
from sepassured.sitleval.track import Tracks

KIND_COLOURS = {"avoid": "tab:blue", "restore": "tab:green"}
"""Predicted routes: avoidance missions blue, the restored operator's mission green."""


def plot_run(
    out: Path,
    *,
    title: str,
    flight: Tracks,
    predicted: Sequence[tuple[str, float, tuple[Node, ...]]],
    separation: Separation,
) -> Path:
    """Write the figure; ``predicted`` is ``(kind, upload time, nodes)`` per upload."""
    t0 = flight.t0_s
    own = flight.own_m
    truth = flight.truth(flight.t_s)
    fig = plt.figure(figsize=(14, 11))
    grid = fig.add_gridspec(2, 2, height_ratios=(3, 2))
    top = fig.add_subplot(grid[0, 0])
    side = fig.add_subplot(grid[0, 1])
    ratio_ax = fig.add_subplot(grid[1, :])
    colours = ["tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan"]
    top.plot(own[:, 0], own[:, 1], "r-", lw=1.6, label="flown")
    side.plot(own[:, 1], own[:, 2], "r-", lw=1.6)
    shown: set[str] = set()
    for kind, t_up, nodes in predicted:
        xs = [n.x_m for n in nodes]
        ys = [n.y_m for n in nodes]
        zs = [n.z_m for n in nodes]
        c = KIND_COLOURS.get(kind, "0.4")
        label = None if kind in shown else f"predicted ({kind})"
        shown.add(kind)
        top.plot(xs, ys, "--", color=c, lw=1.0, label=label)
        side.plot(ys, zs, "--", color=c, lw=1.0)
        top.plot(xs[0], ys[0], "o", color=c, ms=4)
        top.annotate(f"{t_up - t0:.0f}s", (xs[0], ys[0]), fontsize=7, color=c)
    for j, (ident, track) in enumerate(truth.items()):
        c = colours[j % len(colours)]
        rel = track - own
        ratio = np.maximum(
            np.hypot(rel[:, 0], rel[:, 1]) / separation.horizontal_m,
            np.abs(rel[:, 2]) / separation.vertical_m,
        )
        cpa = int(np.argmin(ratio))
        top.plot(track[:, 0], track[:, 1], color=c, lw=1.0, label=ident)
        side.plot(track[:, 1], track[:, 2], color=c, lw=1.0)
        top.add_patch(
            Circle((track[cpa, 0], track[cpa, 1]), separation.horizontal_m, fill=False, color=c)
        )
        side.add_patch(
            Rectangle(
                (track[cpa, 1] - separation.horizontal_m, track[cpa, 2] - separation.vertical_m),
                2 * separation.horizontal_m,
                2 * separation.vertical_m,
                fill=False,
                color=c,
            )
        )
        top.plot(own[cpa, 0], own[cpa, 1], "^", color=c, ms=7)
        side.plot(own[cpa, 1], own[cpa, 2], "^", color=c, ms=7)
        ratio_ax.plot(
            flight.t_s - t0, ratio, color=c, lw=1.2, label=f"{ident} (min {ratio[cpa]:.2f})"
        )
    for kind, t_up, _ in predicted:
        ratio_ax.axvline(t_up - t0, color=KIND_COLOURS.get(kind, "0.4"), lw=0.8, ls="--")
    ratio_ax.axhline(1.0, color="k", lw=0.8)
    ratio_ax.axhline(1.1, color="k", lw=0.6, ls=":")
    ratio_ax.set_ylim(0, 6)
    ratio_ax.set_xlabel("time from injection [s] (dashed: uploads, blue avoid, green restore)")
    ratio_ax.set_ylabel("max(h/H, v/V)")
    ratio_ax.legend(loc="upper right", fontsize=8)
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x, right of the leg [m]")
    top.set_ylabel("y, along the leg [m]")
    side.set_xlabel("y, along the leg [m]")
    side.set_ylabel("altitude AMSL [m]")
    top.set_title("top view")
    side.set_title("side view")
    for ax in (top, side, ratio_ax):
        ax.grid(True, alpha=0.3)
    top.legend(loc="upper left", fontsize=8)
    return save_figure(fig, out, title)
