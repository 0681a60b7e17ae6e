"""Dense-time separation oracle for the tests. Shares no code with sepassured.

Samples every leg of a path at fine, fixed time steps (plus both ends) and evaluates
the separation ratio max(horizontal / H, vertical / V) against each intruder. Brute
force on purpose: it is slow, simple and independent.

An intruder is one of:

* ``(position xyz, velocity xyz, report time)``: constant velocity;
* ``{"t": knot times, "p": knot positions (k, 3), "pad_h": m, "pad_v": m}``: straight
  between the knots and beyond both ends (the first / last piece's velocity), its volume
  widened by the pads (both optional);
* a callable ``f(times) -> positions (k, 3)``: any motion (e.g. a true circular arc).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, NotRequired, TypedDict

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from sepassured.model.plan import IntruderState, Plan, PlanRequest

Array = npt.NDArray[np.float64]
Motion = Callable[[Array], Array]
"""Positions (k, 3) at times (k,)."""


class Knots(TypedDict):
    """A piecewise-linear intruder: knot times, knot positions (k, 3), optional pads."""

    t: Sequence[float]
    p: Sequence[Sequence[float]]
    pad_h: NotRequired[float]
    pad_v: NotRequired[float]


Intruder = tuple[Sequence[float], Sequence[float], float] | Knots | Motion
"""One intruder description (see the module docstring)."""

SAMPLE_STEP_S = 0.25


def _knots_at(
    t: Array, knot_times: Sequence[float], knot_positions: Sequence[Sequence[float]]
) -> Array:
    knot_t = np.asarray(knot_times, dtype=float)
    knot_p = np.asarray(knot_positions, dtype=float)
    out = np.empty((t.size, 3))
    for c in range(3):
        out[:, c] = np.interp(t, knot_t, knot_p[:, c])
    v0 = (knot_p[1] - knot_p[0]) / (knot_t[1] - knot_t[0])
    v1 = (knot_p[-1] - knot_p[-2]) / (knot_t[-1] - knot_t[-2])
    early, late = t < knot_t[0], t > knot_t[-1]
    out[early] = knot_p[0] + np.outer(t[early] - knot_t[0], v0)
    out[late] = knot_p[-1] + np.outer(t[late] - knot_t[-1], v1)
    return out


def _motion(intruder: Intruder) -> tuple[Motion, float, float]:
    """(positions(t), pad_h, pad_v) of one intruder description."""
    if callable(intruder):
        return intruder, 0.0, 0.0
    if isinstance(intruder, dict):
        knots = intruder
        return (
            lambda t: _knots_at(t, knots["t"], knots["p"]),
            intruder.get("pad_h", 0.0),
            intruder.get("pad_v", 0.0),
        )
    position, velocity, t_ref = intruder
    p = np.asarray(position, dtype=float)
    v = np.asarray(velocity, dtype=float)

    def straight(t: Array) -> Array:
        out: Array = p[None, :] + v[None, :] * (t - t_ref)[:, None]
        return out

    return straight, 0.0, 0.0


def min_ratio(
    nodes: Sequence[Sequence[float]],
    intruders: Sequence[Intruder],
    horizontal_m: float,
    vertical_m: float,
    step_s: float = SAMPLE_STEP_S,
) -> tuple[float, float | None, int | None]:
    """Smallest ratio over the flight; ``nodes``: (t, x, y, z) rows, ``intruders``: see
    the module docstring. Returns (ratio, time, index)."""
    pts = np.asarray(nodes, dtype=float)
    motions = [_motion(i) for i in intruders]
    best: tuple[float, float | None, int | None] = (math.inf, None, None)
    for a, b in itertools.pairwise(pts):
        count = max(2, math.ceil((b[0] - a[0]) / step_s) + 1)
        f = np.linspace(0.0, 1.0, count)[:, None]
        own = a[None, :] + f * (b - a)[None, :]
        t = own[:, 0]
        for j, (at, pad_h, pad_v) in enumerate(motions):
            it = at(t)
            dh = np.hypot(it[:, 0] - own[:, 1], it[:, 1] - own[:, 2])
            dv = np.abs(it[:, 2] - own[:, 3])
            r = np.maximum(dh / (horizontal_m + pad_h), dv / (vertical_m + pad_v))
            k = int(np.argmin(r))
            if r[k] < best[0]:
                best = (float(r[k]), float(t[k]), j)
    return best


def describe(intruder: IntruderState) -> list[Intruder]:
    """The oracle's descriptions of a sepassured IntruderState: one per trajectory (or
    its constant velocity)."""
    if not intruder.trajectories:
        return [(intruder.position_m, intruder.velocity_mps, intruder.time_s)]
    return [
        {"t": tr.times_s, "p": tr.positions_m, "pad_h": tr.pad_h_m, "pad_v": tr.pad_v_m}
        for tr in intruder.trajectories
    ]


def plan_min_ratio(
    plan: Plan,
    request: PlanRequest,
    step_s: float = SAMPLE_STEP_S,
    truth: Sequence[Intruder] | None = None,
) -> tuple[float, float | None, int | None]:
    """The oracle applied to a sepassured Plan and its PlanRequest; ``truth`` (a list of
    intruder descriptions, one per request intruder) replaces what the request predicts.
    Returns (ratio, time, index of the request's intruder)."""
    nodes = [(n.t_s, n.x_m, n.y_m, n.z_m) for n in plan.nodes]
    if truth is not None:
        described: list[list[Intruder]] = [[d] for d in truth]
    else:
        described = [describe(i) for i in request.intruders]
    flat = [d for ds in described for d in ds]
    owner = [j for j, ds in enumerate(described) for _ in ds]
    ratio, t, k = min_ratio(
        nodes, flat, request.separation.horizontal_m, request.separation.vertical_m, step_s
    )
    return ratio, t, None if k is None else owner[k]
