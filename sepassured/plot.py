"""Plots of plans and flights (matplotlib, Agg backend: no screen needed).

``plot_plan`` draws the paper's Fig. 4: top and side views of the planned path and its
nodes at a few node times, each intruder where it is at that time with its separation
volume (a circle of radius R_h from above, an R_h by R_v box from the side).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import matplotlib

matplotlib.use("Agg")
import itertools

import matplotlib.pyplot as plt
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

from sepassured.model.plan import IntruderState, Node, Separation

if TYPE_CHECKING:
    from sepassured.scenario import Scenario

SNAPSHOTS = 4
"""Rows of the figure: the ownship at the first node, two in between, and the last."""


def save_figure(
    fig: Figure, out: Path, title: str, *, dpi: int = 90, title_size: float | None = None
) -> Path:
    """Title ``fig``, lay it out, write it to ``out`` (its folder made if need be) and
    close it; returns ``out``."""
    fig.suptitle(title, fontsize=title_size)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def _at(nodes: Sequence[Node], t: float) -> tuple[float, float, float]:
    for a, b in itertools.pairwise(nodes):
        if a.t_s <= t <= b.t_s:
            f = (t - a.t_s) / (b.t_s - a.t_s)
            return (
                a.x_m + f * (b.x_m - a.x_m),
                a.y_m + f * (b.y_m - a.y_m),
                a.z_m + f * (b.z_m - a.z_m),
            )
    last = nodes[-1]
    return last.position_m


def plot_paths(
    out: str | Path,
    *,
    title: str,
    path: Sequence[Node],
    intruders: Sequence[IntruderState],
    separation: Separation,
    length_unit: str,
    length_m: float,
    nominal: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None,
    snapshots: int = SNAPSHOTS,
    label: str = "path",
) -> Path:
    """Top and side views at ``snapshots`` instants of ``path``; writes a PNG."""
    out = Path(out)
    k = length_m
    if len(path) < 2:
        raise ValueError("plot needs a path of at least two nodes")
    times = [path[round(i * (len(path) - 1) / (snapshots - 1))].t_s for i in range(snapshots)]
    fig, axes = plt.subplots(snapshots, 2, figsize=(13, 3.6 * snapshots), squeeze=False)
    xs = [n.x_m / k for n in path]
    ys = [n.y_m / k for n in path]
    zs = [n.z_m / k for n in path]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    t_first, t_last = path[0].t_s, path[-1].t_s
    for row, t in enumerate(times):
        top, side = axes[row]
        own = _at(path, t)
        for ax in (top, side):
            ax.grid(True, alpha=0.3)
        if nominal is not None:
            (sx, sy, sz), (ex, ey, ez) = nominal
            top.plot([sx / k, ex / k], [sy / k, ey / k], color="0.6", lw=0.8, ls="--")
            side.plot([sy / k, ey / k], [sz / k, ez / k], color="0.6", lw=0.8, ls="--")
        top.plot(xs, ys, "k-", lw=1.2, label=label)
        top.plot(xs, ys, "k+", ms=4)
        side.plot(ys, zs, "k-", lw=1.2)
        side.plot(ys, zs, "k+", ms=4)
        top.plot(own[0] / k, own[1] / k, "r^", ms=9, label="ownship")
        side.plot(own[1] / k, own[2] / k, "r^", ms=9)
        for j, intr in enumerate(intruders):
            c = colors[j % len(colors)]
            p0 = intr.position_at(t_first)
            p1 = intr.position_at(t_last)
            p = intr.position_at(t)
            top.plot([p0[0] / k, p1[0] / k], [p0[1] / k, p1[1] / k], color=c, lw=0.6, alpha=0.5)
            side.plot([p0[1] / k, p1[1] / k], [p0[2] / k, p1[2] / k], color=c, lw=0.6, alpha=0.5)
            top.add_patch(
                Circle((p[0] / k, p[1] / k), separation.horizontal_m / k, fill=False, color=c)
            )
            side.add_patch(
                Rectangle(
                    ((p[1] - separation.horizontal_m) / k, (p[2] - separation.vertical_m) / k),
                    2 * separation.horizontal_m / k,
                    2 * separation.vertical_m / k,
                    fill=False,
                    color=c,
                )
            )
            top.plot(p[0] / k, p[1] / k, "o", color=c, ms=3)
            top.annotate(intr.id, (p[0] / k, p[1] / k), fontsize=7, color=c)
            side.plot(p[1] / k, p[2] / k, "o", color=c, ms=3)
        top.set_aspect("equal", adjustable="box")
        top.set_xlabel(f"x, right of the nominal path [{length_unit}]")
        top.set_ylabel(f"y, along the path [{length_unit}]")
        side.set_xlabel(f"y [{length_unit}]")
        side.set_ylabel(f"altitude z [{length_unit}]")
        top.set_title(f"top view, t = {t:.0f} s")
        side.set_title(f"side view, t = {t:.0f} s")
        y_lo, y_hi = min(ys), max(ys)
        margin = 0.15 * (y_hi - y_lo)
        top.set_ylim(y_lo - margin, y_hi + margin)
        half_width = 0.5 * (y_hi - y_lo) + margin
        top.set_xlim(-half_width, half_width)
        side.set_xlim(y_lo - margin, y_hi + margin)
        z_mid = 0.5 * (min(zs) + max(zs))
        z_half = max(0.5 * (max(zs) - min(zs)), 6 * separation.vertical_m / k)
        side.set_ylim(z_mid - z_half, z_mid + z_half)
        if row == 0:
            top.legend(loc="upper right", fontsize=8)
    return save_figure(fig, out, title)


class Flight(Protocol):
    """A flight to draw (the closed loop's and the demo's results)."""

    @property
    def flown(self) -> Sequence[Node]:
        """The ownship's path, in the scenario's path frame."""

    @property
    def truth(self) -> dict[str, Any]:
        """Each intruder's true track, (k, 3) positions in the path frame."""


def plot_flight(out: str | Path, title: str, flight: Flight, scenario: Scenario) -> Path:
    """The paper's Fig. 5: top and side views of the flown path and the true intruder
    tracks, each intruder's separation volume drawn where it starts, in the scenario's
    length unit."""
    out = Path(out)
    flown, truth, separation = flight.flown, flight.truth, scenario.separation
    length_unit = scenario.units.length
    k = scenario.units.length_m
    fig, (top, side) = plt.subplots(1, 2, figsize=(14, 6))
    xs = [n.x_m / k for n in flown]
    ys = [n.y_m / k for n in flown]
    zs = [n.z_m / k for n in flown]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    top.plot(xs, ys, "r-", lw=1.5, label="flown")
    side.plot(ys, zs, "r-", lw=1.5)
    top.plot(xs[0], ys[0], "r^", ms=9)
    side.plot(ys[0], zs[0], "r^", ms=9)
    for j, (ident, track) in enumerate(truth.items()):
        c = colors[j % len(colors)]
        tx, ty, tz = track[:, 0] / k, track[:, 1] / k, track[:, 2] / k
        top.plot(tx, ty, color=c, lw=0.8, label=ident)
        side.plot(ty, tz, color=c, lw=0.8)
        top.add_patch(Circle((tx[0], ty[0]), separation.horizontal_m / k, fill=False, color=c))
        side.add_patch(
            Rectangle(
                (ty[0] - separation.horizontal_m / k, tz[0] - separation.vertical_m / k),
                2 * separation.horizontal_m / k,
                2 * separation.vertical_m / k,
                fill=False,
                color=c,
            )
        )
    for ax in (top, side):
        ax.grid(True, alpha=0.3)
    span = max(ys) - min(ys)
    top.set_xlim(-0.6 * span, 0.6 * span)
    top.set_ylim(min(ys) - 0.1 * span, max(ys) + 0.1 * span)
    top.set_aspect("equal", adjustable="box")
    z_mid = 0.5 * (min(zs) + max(zs))
    z_half = max(0.6 * (max(zs) - min(zs)), 4 * separation.vertical_m / k)
    side.set_ylim(z_mid - z_half, z_mid + z_half)
    side.set_xlim(min(ys) - 0.1 * span, max(ys) + 0.1 * span)
    top.set_xlabel(f"x [{length_unit}]")
    top.set_ylabel(f"y [{length_unit}]")
    side.set_xlabel(f"y [{length_unit}]")
    side.set_ylabel(f"altitude [{length_unit}]")
    top.set_title("top view")
    side.set_title("side view")
    top.legend(loc="upper right", fontsize=8)
    return save_figure(fig, out, title)
