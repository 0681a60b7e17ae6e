"""The clairvoyant bound: a guardian told every intruder's *true future*.

:class:`ClairvoyantTable` is the track table of a perfect surveillance and a perfect
predictor: it is fed (perfect) reports like any table, but what the guardian asks of it,
:meth:`~sepassured.traffic.TrackTable.picture`, answers with each true track's actual
motion from now on, as the planner's piecewise-linear
:class:`~sepassured.model.plan.Trajectory` in the frame the guardian plans in. A
guardian that still loses separation with it lost to geometry, the aircraft's limits or
its own replanning rules, not to prediction or surveillance error: the gap between it and
the real guardian is what better prediction can still win.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from sepassured.geo import PathFrame
from sepassured.model.plan import IntruderState, Trajectory
from sepassured.model.tracks import OwnshipState, TrafficConfig
from sepassured.sim.truth import TrueTrack
from sepassured.traffic import TrackTable

PAD_H_M = 5.0
"""The true future is handed over as fewer knots, none farther than 5 m horizontally from
the truth at the same instant, and the trajectory's volume is widened by that much (the
planner's pads): still sound, and a model track's 1 Hz turns cost the planner a handful
of pieces instead of hundreds."""
PAD_V_M = 1.0
"""...and 1 m vertically."""


def _knots(times: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """Indices of the knots to keep (first and last always): a time-synchronous
    Douglas-Peucker, each dropped sample within the pads of the chord at its own time."""
    keep = {0, times.size - 1}
    stack = [(0, times.size - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        f = (times[a + 1 : b] - times[a]) / (times[b] - times[a])
        chord = positions[a] + f[:, None] * (positions[b] - positions[a])
        err = positions[a + 1 : b] - chord
        excess = np.maximum(np.hypot(err[:, 0], err[:, 1]) / PAD_H_M, np.abs(err[:, 2]) / PAD_V_M)
        k = int(np.argmax(excess))
        if excess[k] > 1.0:
            mid = a + 1 + k
            keep.add(mid)
            stack += [(a, mid), (mid, b)]
    return np.array(sorted(keep))


@dataclasses.dataclass(frozen=True, slots=True)
class TrueFutures:
    """The guardian's ``Traffic`` of a :class:`ClairvoyantTable`: each true track's
    knots, simplified once and put on the Earth once (a call only cuts them to the
    look-ahead and puts them in the asked frame). The true tracks are fixed, so this is
    as immutable as a ``TrafficPicture``."""

    ids: tuple[str, ...]
    knots: tuple[tuple[np.ndarray, np.ndarray], ...]
    """Per track: the knot times and their (lat_deg, lon_deg, alt_msl_m) rows."""
    horizon_s: float
    """How far ahead the futures are given (past it: straight on)."""

    def __len__(self) -> int:
        return len(self.ids)

    def intruders(
        self,
        frame: PathFrame,
        now_s: float,
        ownship: OwnshipState | None = None,
        *,
        time_s: float = 0.0,
    ) -> tuple[IntruderState, ...]:
        """Every true intruder flying its true future, in ``frame``, at planner time
        ``time_s`` (which is ``now_s`` there)."""
        out = []
        for ident, (times, geo) in zip(self.ids, self.knots, strict=True):
            # the simplified polyline from now (its point now interpolated in latitude and
            # longitude: centimetres off the straight line over a few kilometres)
            k = int(np.clip(np.searchsorted(times, now_s, side="right") - 1, 0, times.size - 2))
            f = (now_s - times[k]) / (times[k + 1] - times[k])
            start = geo[k] + f * (geo[k + 1] - geo[k])
            ahead = (times > now_s) & (times < now_s + self.horizon_s)
            t = np.concatenate([[now_s], times[ahead]])
            g = np.vstack([start, geo[ahead]])
            if t.size < 2:  # past the last knot: straight on along the last piece
                t = np.array([now_s, now_s + 1.0])
                step = (geo[-1] - geo[-2]) / (times[-1] - times[-2])
                g = np.vstack([start, start + step])
            x, y, z = frame.to_path(g[:, 0], g[:, 1], g[:, 2])
            knots = tuple(
                (float(a), float(b), float(c))
                for a, b, c in zip(
                    np.atleast_1d(x), np.atleast_1d(y), np.atleast_1d(z), strict=True
                )
            )
            trajectory = Trajectory(
                times_s=tuple(float(v - now_s + time_s) for v in t),
                positions_m=knots,
                pad_h_m=PAD_H_M,
                pad_v_m=PAD_V_M,
            )
            out.append(IntruderState.following(ident, [trajectory], time_s))
        return tuple(out)


class ClairvoyantTable(TrackTable):
    """A track table whose :meth:`picture` is the true futures (module docstring)."""

    def __init__(
        self,
        config: TrafficConfig,
        truths: Sequence[TrueTrack],
        truth_frame: PathFrame,
        horizon_s: float,
    ) -> None:
        super().__init__(config)
        knots = []
        for truth in truths:
            keep = _knots(truth.time_s, truth.position_m)
            pos = truth.position_m[keep]
            lat, lon, alt = truth_frame.to_geodetic(pos[:, 0], pos[:, 1], pos[:, 2])
            geo = np.column_stack([np.atleast_1d(lat), np.atleast_1d(lon), np.atleast_1d(alt)])
            knots.append((truth.time_s[keep], geo))
        self.futures = TrueFutures(tuple(t.id for t in truths), tuple(knots), horizon_s)
        """The true futures (``truths`` in ``truth_frame``, the scenario's path frame on
        the Earth), ``horizon_s`` ahead."""

    def picture(self, now_s: float, ownship: OwnshipState | None = None) -> TrueFutures:  # type: ignore[override]
        """The true futures as the guardian's traffic (the reports fed in are not used)."""
        return self.futures
