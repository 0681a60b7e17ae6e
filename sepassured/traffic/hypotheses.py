"""Turn-aware prediction: an intruder's possible motions as piecewise-linear trajectories.

Pure functions from what a track knows (position, velocity, turn rate and its
uncertainty) to :class:`~sepassured.model.plan.Trajectory` hypotheses for the planner,
which keeps separation from every one of them (:attr:`IntruderState.trajectories`).

* A constant-turn-rate **arc** is drawn as chords whose knots lie on the arc; between
  knots the chord strays from the arc by at most the sagitta, at the same instant, so
  the trajectory's horizontal pad is that bound (computed, not assumed) and the volume
  the planner avoids covers the arc. The turn lasts at most ``max_turn_deg`` (an
  aircraft turning now is not assumed to circle for ever), then the arc goes straight on.
* The **envelope** mode adds the straight, constant-velocity hypothesis (the turn ends
  now) and the turn at the rate's upper bound (``rate + k * sigma``) to the measured arc.
* **Level-off**: a climbing or descending intruder may level off at any moment. Level-offs
  ``dt`` apart, each padded vertically by ``|vz| dt / 2``, cover every level-off time
  between them (two level-offs ``ds`` apart are never more than ``|vz| ds`` apart in
  height, at any instant), so a plan clear of them all is clear of the intruder however
  long it keeps climbing; only level altitudes near the ownship's (``altitude_band_m``)
  need one each, plus the first beyond it, which covers the passage through the band.
* **Rate change**: an intruder may change its vertical rate by up to ``delta`` at any
  moment, and as often as it likes. Every such motion stays, at every instant, between
  the straight hypotheses flown at ``vz - delta`` and ``vz + delta`` from now, at the same
  horizontal position. Two bounds alone would let a plan pass *between* them; a fan of
  rates in between, neighbours never more than ``gap`` apart within the horizon, closes
  that: for a vertical minimum ``V >= gap / 2`` the volumes of neighbours overlap, so a
  plan clear of every one is above them all, below them all, or horizontally clear at
  that instant, and so clear of every motion between. Against an intruder whose vertical
  rate is doubtful a vertical resolution grows costlier with the time to the encounter,
  and a horizontal one is chosen while it can still be flown.
"""

from __future__ import annotations

import itertools
import math
from typing import Literal

import numpy as np

from sepassured.model import Vec3
from sepassured.model.plan import IntruderState, Trajectory

PredictionMode = Literal["arc", "envelope"]

CHORD_ERROR_M = 25.0
"""Largest distance between an arc and its chords: knots close enough that it stays two
orders of magnitude under the horizontal minimum, without one knot per second."""
MAX_TURN_DEG = 180.0
"""A turn seen now is predicted to go on for at most half a circle: a procedure turn or
a reversal, the longest a manoeuvre usually lasts; then the aircraft flies straight."""
MIN_TURN_DPS = 0.1
"""Below a tenth of a degree per second a track is flown as straight (a 1-hour circle)."""
LEVEL_OFF_PAD_M = 30.0
"""Vertical pad of each level-off hypothesis: a fifth of the 500-ft minimum, so level-offs
every ``60 / |vz|`` seconds (12 s at 1,000 ft/min) cover the ones between."""
LEVEL_OFF_MIN_MPS = 1.0
"""Vertical speeds under 1 m/s (200 ft/min) are noise or a cruise climb: no level-off
hypothesis for them (the track table calls under 100 ft/min level)."""
RATE_FAN_GAP_M = 2 * 250 * 0.3048
"""Neighbouring rate-change hypotheses are at most 500 ft apart within the horizon: sound
(no plan passes between two of them) for every vertical minimum from 250 ft, the sUAS
well-clear, up; the default 450-500 ft minima have twice that."""
PAD_SLACK = 1.001
"""The computed chord error is padded by 0.1 % so round-off never leaves it uncovered."""


def arc(
    position_m: Vec3,
    velocity_mps: Vec3,
    time_s: float,
    turn_rate_dps: float,
    horizon_s: float,
    *,
    max_turn_deg: float = MAX_TURN_DEG,
    chord_error_m: float = CHORD_ERROR_M,
) -> Trajectory:
    """A constant-turn-rate arc from ``position_m`` at ``time_s``: the horizontal velocity
    turns at ``turn_rate_dps`` (positive clockwise seen from above, as a heading rate)
    for at most ``max_turn_deg``, the vertical speed stays; then straight on. Knots reach
    ``horizon_s`` past ``time_s``; ``pad_h_m`` covers the chords' error."""
    if horizon_s <= 0:
        raise ValueError(f"prediction: horizon must be > 0 s, got {horizon_s}")
    p = np.array(position_m, dtype=float)
    v = np.array(velocity_mps, dtype=float)
    speed = math.hypot(v[0], v[1])
    omega = math.radians(turn_rate_dps)
    if abs(turn_rate_dps) < MIN_TURN_DPS or speed < 1e-6:
        end = p + v * horizon_s
        return Trajectory(times_s=(time_s, time_s + horizon_s), positions_m=(tuple(p), tuple(end)))
    radius = speed / abs(omega)
    turn_s = min(horizon_s, math.radians(max_turn_deg) / abs(omega))
    # chord angle whose sagitta is the allowed error
    step = 2.0 * math.acos(max(1.0 - chord_error_m / radius, -1.0))
    pieces = max(1, math.ceil(abs(omega) * turn_s / step))
    tau = np.linspace(0.0, turn_s, pieces + 1)
    pts = _turned(p, v, omega, tau)
    times = list(time_s + tau)
    positions = [tuple(q) for q in pts]
    if turn_s < horizon_s:
        v_end = _velocity(v, omega, turn_s)
        times.append(time_s + horizon_s)
        positions.append(tuple(pts[-1] + v_end * (horizon_s - turn_s)))
    pad = _chord_error(p, v, omega, tau) * PAD_SLACK
    return Trajectory(times_s=tuple(times), positions_m=tuple(positions), pad_h_m=pad)


def _velocity(v: np.ndarray, omega: float, tau: float) -> np.ndarray:
    """The velocity after turning for ``tau`` seconds (clockwise positive, x right, y ahead)."""
    a = omega * tau
    c, s = math.cos(a), math.sin(a)
    return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]])


def _turned(p: np.ndarray, v: np.ndarray, omega: float, tau: np.ndarray) -> np.ndarray:
    """Positions on the arc at times ``tau`` after ``p`` (closed form)."""
    a = omega * tau
    sin_a, one_minus_cos = np.sin(a), 1.0 - np.cos(a)
    # integral of the rotated velocity: x' = c vx + s vy, y' = -s vx + c vy
    dx = (sin_a * v[0] + one_minus_cos * v[1]) / omega
    dy = (-one_minus_cos * v[0] + sin_a * v[1]) / omega
    return np.stack([p[0] + dx, p[1] + dy, p[2] + v[2] * tau], axis=1)


def _chord_error(p: np.ndarray, v: np.ndarray, omega: float, knots: np.ndarray) -> float:
    """Largest horizontal distance, at equal times, between the arc and its chords."""
    worst = 0.0
    f = np.linspace(0.0, 1.0, 65)
    for a, b in itertools.pairwise(knots):
        tau = a + f * (b - a)
        on_arc = _turned(p, v, omega, tau)
        ends = _turned(p, v, omega, np.array([a, b]))
        chord = ends[0] + f[:, None] * (ends[1] - ends[0])
        worst = max(worst, float(np.max(np.hypot(*(on_arc - chord)[:, :2].T))))
    return worst


def level_offs(
    position_m: Vec3,
    velocity_mps: Vec3,
    time_s: float,
    horizon_s: float,
    *,
    altitude_band_m: tuple[float, float] | None = None,
    pad_m: float = LEVEL_OFF_PAD_M,
) -> list[Trajectory]:
    """Straight-flight hypotheses of a climbing or descending intruder that levels off at
    any time within ``horizon_s`` (see the module docstring); empty when it is level
    (under ``LEVEL_OFF_MIN_MPS``) or its level-offs all lie outside ``altitude_band_m``."""
    p = np.array(position_m, dtype=float)
    v = np.array(velocity_mps, dtype=float)
    vz = float(v[2])
    if abs(vz) < LEVEL_OFF_MIN_MPS or horizon_s <= 0:
        return []
    step = 2.0 * pad_m / abs(vz)
    count = max(1, math.ceil(horizon_s / step))
    level_s = (np.arange(count) + 0.5) * step
    if altitude_band_m is not None:
        lo, hi = altitude_band_m
        z = p[2] + vz * level_s
        inside = (z >= lo - pad_m) & (z <= hi + pad_m)
        beyond = (z > hi + pad_m) if vz > 0 else (z < lo - pad_m)
        keep = inside.copy()
        first_beyond = np.flatnonzero(beyond)
        if first_beyond.size:
            keep[first_beyond[0]] = True
        level_s = level_s[keep]
    out = []
    for s_level in level_s:
        turn = p + v * s_level
        end_s = max(horizon_s, s_level + 1.0)
        end = turn + np.array([v[0], v[1], 0.0]) * (end_s - s_level)
        out.append(
            Trajectory(
                times_s=(time_s, time_s + s_level, time_s + end_s),
                positions_m=(tuple(p), tuple(turn), tuple(end)),
                pad_v_m=pad_m,
            )
        )
    return out


def rate_changes(
    position_m: Vec3,
    velocity_mps: Vec3,
    time_s: float,
    horizon_s: float,
    delta_mps: float,
    *,
    gap_m: float = RATE_FAN_GAP_M,
) -> list[Trajectory]:
    """Straight hypotheses at the rates ``vz + k delta / m`` (``k = +-1 .. +-m``) that, with
    the straight one, bound every change of the vertical rate by up to ``delta_mps`` from
    ``time_s`` on; ``m`` keeps neighbours at most ``gap_m`` apart within ``horizon_s``
    (see the module docstring). Empty for ``delta_mps`` 0."""
    if delta_mps <= 0 or horizon_s <= 0:
        return []
    p = np.array(position_m, dtype=float)
    m = max(1, math.ceil(delta_mps * horizon_s / gap_m))
    out = []
    for k in (*range(-m, 0), *range(1, m + 1)):
        v = np.array(velocity_mps, dtype=float)
        v[2] += k * delta_mps / m
        out.append(
            Trajectory(
                times_s=(time_s, time_s + horizon_s),
                positions_m=(tuple(p), tuple(p + v * horizon_s)),
            )
        )
    return out


def predict(
    intruder: IntruderState,
    turn_rate_dps: float,
    horizon_s: float,
    *,
    turn_rate_sigma_dps: float = 0.0,
    sigma_k: float = 2.0,
    mode: PredictionMode = "envelope",
    level_off: bool = False,
    altitude_band_m: tuple[float, float] | None = None,
    rate_change_mps: float = 0.0,
) -> IntruderState:
    """``intruder`` (its constant-velocity state) with turn-aware trajectories.

    ``arc``: the measured constant-turn-rate arc alone. ``envelope``: the straight
    hypothesis, the measured arc and the arc at ``turn_rate + sigma_k * sigma`` in the
    turn's direction (a turn that tightens), all to be avoided. ``level_off`` adds the
    level-offs of a climbing or descending intruder (:func:`level_offs`, in
    ``altitude_band_m``) to the straight hypothesis, ``rate_change_mps`` the two that
    bound a change of its vertical rate by that much (:func:`rate_changes`). With nothing
    to add (a turn rate under ``MIN_TURN_DPS``, no level-off, no rate change) the
    intruder is returned as it is.
    """
    p, v, t = intruder.position_m, intruder.velocity_mps, intruder.time_s
    paths: list[Trajectory] = []
    if abs(turn_rate_dps) >= MIN_TURN_DPS:
        measured = arc(p, v, t, turn_rate_dps, horizon_s)
        paths = [measured]
        if mode == "envelope":
            tighter = turn_rate_dps + math.copysign(sigma_k * turn_rate_sigma_dps, turn_rate_dps)
            paths = [arc(p, v, t, 0.0, horizon_s), measured]
            if sigma_k * turn_rate_sigma_dps >= MIN_TURN_DPS:
                paths.append(arc(p, v, t, tighter, horizon_s))
    levels = level_offs(p, v, t, horizon_s, altitude_band_m=altitude_band_m) if level_off else []
    changes = rate_changes(p, v, t, horizon_s, rate_change_mps)
    if levels or changes:
        paths = (paths or [arc(p, v, t, 0.0, horizon_s)]) + levels + changes
    if not paths:
        return intruder
    sigmas = {
        "pos_sigma_h_m": intruder.pos_sigma_h_m,
        "pos_sigma_v_m": intruder.pos_sigma_v_m,
        "vel_sigma_h_mps": intruder.vel_sigma_h_mps,
        "vel_sigma_v_mps": intruder.vel_sigma_v_mps,
    }
    return IntruderState.following(intruder.id, paths, t, **sigmas)
