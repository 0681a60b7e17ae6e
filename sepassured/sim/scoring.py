"""How a flight went against the true tracks, in continuous time: the field's measures.

The flown path and every true intruder are sampled at the same times and straight
between samples (the closed loop logs them so; the model tracks are straight between
their 1 Hz samples), so every measure here is exact on those pieces:

* **NMAC**, **loss of well clear** (LoWC) and **loss of separation** (LoS, the configured
  minima the planner keeps): was there an instant inside the cylinder, and for how long
  (:func:`sepassured.separation.check_tracks`);
* the **closest point of approach**: the smallest horizontal distance to any intruder
  (HMD) and the vertical distance at that instant (VMD, intruder above positive);
* how far the flight strayed: the largest horizontal and vertical distance from the
  straight leg, and the path length.
"""

from __future__ import annotations

import math

import numpy as np

from sepassured import separation
from sepassured.model import frozen
from sepassured.model.plan import Separation


@frozen
class FlightScore:
    nmac: bool
    lowc: bool
    los: bool
    lowc_s: float
    """Seconds in loss of well clear."""
    los_s: float
    """Seconds in loss of the configured separation."""
    min_separation_ratio: float
    """Smallest ``max(h/H, v/V)`` against the configured separation (< 1 is a LoS)."""
    hmd_m: float
    """Horizontal miss distance: the smallest horizontal distance to any intruder."""
    vmd_m: float
    """Vertical distance to that intruder then (intruder above positive)."""
    cpa_s: float
    cpa_intruder: str | None
    max_lateral_m: float
    """Largest horizontal distance from the straight leg."""
    max_vertical_m: float
    """Largest height change from the leg's altitude."""
    path_length_m: float


def closest_approach(
    t_s: np.ndarray, own_m: np.ndarray, track_m: np.ndarray
) -> tuple[float, float, float]:
    """(HMD, VMD, time) of one intruder: the smallest horizontal distance over the pieces
    (each piece's relative motion is linear, its closest point in closed form)."""
    rel = track_m - own_m
    dt = np.diff(t_s)
    r0 = rel[:-1]
    rv = np.diff(rel, axis=0) / dt[:, None]
    vv = rv[:, 0] ** 2 + rv[:, 1] ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = np.where(vv > 0, -(r0[:, 0] * rv[:, 0] + r0[:, 1] * rv[:, 1]) / vv, 0.0)
    tau = np.clip(tau, 0.0, dt)
    at = r0 + rv * tau[:, None]
    h = np.hypot(at[:, 0], at[:, 1])
    k = int(np.argmin(h))
    return float(h[k]), float(at[k, 2]), float(t_s[k] + tau[k])


def score_flight(
    t_s: np.ndarray,
    own_m: np.ndarray,
    truth: dict[str, np.ndarray],
    configured: Separation,
    *,
    nmac: Separation,
    well_clear: Separation,
) -> FlightScore:
    """Score a flight: ``own_m`` (n, 3) and each ``truth`` track (n, 3) at times ``t_s``,
    in one frame whose ``y`` runs along the straight leg from ``own_m[0]``."""
    t = np.asarray(t_s, dtype=float)
    own = np.asarray(own_m, dtype=float)
    length = float(np.sum(np.linalg.norm(np.diff(own, axis=0), axis=1)))
    lateral = float(np.max(np.abs(own[:, 0] - own[0, 0])))
    vertical = float(np.max(np.abs(own[:, 2] - own[0, 2])))
    if not truth or t.size < 2:
        return FlightScore(
            nmac=False,
            lowc=False,
            los=False,
            lowc_s=0.0,
            los_s=0.0,
            min_separation_ratio=math.inf,
            hmd_m=math.inf,
            vmd_m=math.inf,
            cpa_s=math.nan,
            cpa_intruder=None,
            max_lateral_m=lateral,
            max_vertical_m=vertical,
            path_length_m=length,
        )
    near = separation.check_tracks(t, own, truth, nmac)
    clear = separation.check_tracks(t, own, truth, well_clear)
    sep = separation.check_tracks(t, own, truth, configured)
    best: tuple[float, float, float, str] | None = None
    for ident, track in truth.items():
        h, v, when = closest_approach(t, own, np.asarray(track, dtype=float))
        if best is None or h < best[0]:
            best = (h, v, when, ident)
    assert best is not None
    return FlightScore(
        nmac=not near.safe,
        lowc=not clear.safe,
        los=not sep.safe,
        lowc_s=clear.los_seconds,
        los_s=sep.los_seconds,
        min_separation_ratio=sep.min_ratio,
        hmd_m=best[0],
        vmd_m=best[1],
        cpa_s=best[2],
        cpa_intruder=best[3],
        max_lateral_m=lateral,
        max_vertical_m=vertical,
        path_length_m=length,
    )
