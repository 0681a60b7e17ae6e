"""The true intruders of a simulation: piecewise-linear tracks in the scenario's path frame.

Every intruder the closed loop flies is a :class:`TrueTrack`: positions at increasing
times, straight at constant velocity from one sample to the next (and, outside them, on
at the first or last piece's velocity). A scenario's constant-velocity intruders with
scripted :class:`Manoeuvre` s are integrated into one (:func:`scripted_track`) at the
simulation's step; tracks sampled from an encounter model are given as they are (1 Hz).
So what the ADS-B reports, what the clairvoyant planner is told and what the separation
is scored against are one and the same motion.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import field

import numpy as np

from sepassured.model import frozen
from sepassured.model.plan import IntruderState, Manoeuvre

__all__ = ["Manoeuvre", "TrueTrack", "scripted_track"]


@frozen
class TrueTrack:
    """Where one intruder truly is: ``position_m[k]`` (path frame, z AMSL) at ``time_s[k]``."""

    id: str
    time_s: np.ndarray = field(compare=False)
    position_m: np.ndarray = field(compare=False)
    _times: list[float] = field(init=False, repr=False, compare=False)
    _rows: list[tuple[float, float, float, float, float, float]] = field(
        init=False, repr=False, compare=False
    )
    """Per piece: start position and velocity as floats (``state`` runs once per report)."""

    def __post_init__(self) -> None:
        t = np.asarray(self.time_s, dtype=float)
        p = np.asarray(self.position_m, dtype=float)
        if t.ndim != 1 or t.size < 2 or p.shape != (t.size, 3):
            raise ValueError(
                f"true track {self.id}: expected n >= 2 times and (n, 3) positions, got "
                f"{t.shape} and {p.shape}"
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
            raise ValueError(f"true track {self.id}: expected finite times and positions")
        if np.any(np.diff(t) <= 0):
            raise ValueError(f"true track {self.id}: times must increase strictly")
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "position_m", p)
        v = np.diff(p, axis=0) / np.diff(t)[:, None]
        object.__setattr__(self, "_times", t.tolist())
        object.__setattr__(self, "_rows", [tuple(r) for r in np.hstack([p[:-1], v]).tolist()])

    def _piece(self, t_s: np.ndarray) -> np.ndarray:
        out: np.ndarray = np.clip(
            np.searchsorted(self.time_s, t_s, side="right") - 1, 0, self.time_s.size - 2
        )
        return out

    def velocities(self) -> np.ndarray:
        """(n - 1, 3): each piece's constant velocity."""
        out: np.ndarray = np.diff(self.position_m, axis=0) / np.diff(self.time_s)[:, None]
        return out

    def positions(self, t_s: np.ndarray) -> np.ndarray:
        """(m, 3) positions at the times ``t_s`` (vectorised)."""
        t = np.asarray(t_s, dtype=float)
        k = self._piece(t)
        t0 = self.time_s[k]
        v = (self.position_m[k + 1] - self.position_m[k]) / (self.time_s[k + 1] - t0)[:, None]
        out: np.ndarray = self.position_m[k] + v * (t - t0)[:, None]
        return out

    def state(self, t_s: float) -> IntruderState:
        """Position and velocity at ``t_s`` (the velocity of the piece flown after it)."""
        k = min(max(bisect.bisect_right(self._times, t_s) - 1, 0), len(self._rows) - 1)
        x, y, z, vx, vy, vz = self._rows[k]
        dt = t_s - self._times[k]
        return IntruderState(
            id=self.id,
            position_m=(x + vx * dt, y + vy * dt, z + vz * dt),
            velocity_mps=(vx, vy, vz),
            time_s=t_s,
        )

    def after(self, t_s: float, until_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The knots from ``t_s`` to ``until_s``, both ends included (interpolated)."""
        inner = (self.time_s > t_s) & (self.time_s < until_s)
        times = np.concatenate([[t_s], self.time_s[inner], [until_s]])
        return times, self.positions(times)


def scripted_track(
    intruder: IntruderState,
    manoeuvres: Sequence[Manoeuvre],
    until_s: float,
    step_s: float,
) -> TrueTrack:
    """A constant-velocity intruder with scripted manoeuvres, integrated every ``step_s``
    from 0 to past ``until_s`` (the same sum of steps as the closed loop's clock)."""
    mine = [m for m in manoeuvres if m.intruder == intruder.id]
    p = np.array(intruder.position_at(0.0), dtype=float)
    v = np.array(intruder.velocity_mps, dtype=float)
    times, points = [0.0], [p.copy()]
    t = 0.0
    while t <= until_s:
        active = [m for m in mine if m.start_s <= t < m.start_s + m.duration_s]
        if active:
            m = active[0]
            a = math.radians(m.turn_rate_dps) * step_s
            c, s = math.cos(a), math.sin(a)
            vx, vy = v[0], v[1]
            # clockwise seen from above, in (x right, y ahead)
            v[0], v[1] = c * vx + s * vy, -s * vx + c * vy
            v[2] = m.vertical_speed_mps
        elif any(m.vertical_speed_mps and t >= m.start_s + m.duration_s for m in mine):
            v[2] = 0.0  # levels off after a climb or descent
        p = p + v * step_s
        t += step_s
        times.append(t)
        points.append(p.copy())
    if not mine:  # straight: two knots say it all
        times, points = [0.0, times[-1]], [points[0], points[-1]]
    return TrueTrack(id=intruder.id, time_s=np.array(times), position_m=np.array(points))
