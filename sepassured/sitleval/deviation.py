"""How far the aircraft flew from the route the daemon predicted for each mission it
uploaded. Pure.

For every accepted upload the route is predicted the way the daemon's guardian predicts
it (:func:`sepassured.flightpath.route_ahead` and :func:`~sepassured.flightpath.predicted_nodes`,
the airframe from the autopilot's own parameters through
:func:`sepassured.airframe.airframe_for`), from where the aircraft was when the mission
took effect: the autopilot's MISSION_ACK, or the daemon's MISSION_SET_CURRENT if that
came later. It is then compared with the flown track at equal times until the next
upload: the largest horizontal and vertical distance, and when they happened. Equal
times on the *aircraft's* clock (``time_boot_ms``): a SITL starved of CPU stops for a
few seconds now and then while the wall clock goes on, which says nothing of how the
autopilot flies; the separation is scored on the wall clock, where the traffic flies.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sepassured.airframe import Airframe
from sepassured.flightpath import predicted_nodes, route_ahead
from sepassured.geo import Geodetic, PathFrame
from sepassured.model import frozen
from sepassured.model.events import MissionCurrent, WindEstimate
from sepassured.model.missions import Flavour, Mission, neutral_index
from sepassured.model.plan import Node
from sepassured.sitleval.tap import TapSetCurrent, TapUpload
from sepassured.sitleval.track import Tracks

SET_CURRENT_WINDOW_S = 5.0
"""A MISSION_SET_CURRENT (or the first MISSION_CURRENT) this soon after an upload's ACK
belongs to that upload."""
HORIZON_M = 1e7
"""Predict the whole mission: the comparison ends at the next upload anyway."""


@frozen
class Deviation:
    """One upload's predicted route against the flight."""

    upload_t_s: float
    from_t_s: float
    until_t_s: float
    current_index: int
    index_from: str
    """What said which item the autopilot flew first: ``MISSION_SET_CURRENT``, the
    ``current`` flag of the upload, or the autopilot's ``MISSION_CURRENT``."""
    max_horizontal_m: float
    max_horizontal_at_s: float
    max_vertical_m: float
    max_vertical_at_s: float
    max_off_route_m: float
    """The largest horizontal distance from the predicted route's line, whenever the
    aircraft got there: the part of ``max_horizontal_m`` that is not timing."""
    samples: int
    predicted: tuple[Node, ...]
    airspeed_ratio: float = 1.0


def first_index(
    upload: TapUpload,
    mission_current: Sequence[tuple[float, MissionCurrent]],
    set_current: Sequence[TapSetCurrent],
    flavour: Flavour,
) -> tuple[float, int, str]:
    """When the upload took effect, the neutral index flown first, and what said so."""
    t = upload.t_s
    for sc in set_current:
        if t <= sc.t_s <= t + SET_CURRENT_WINDOW_S:
            index = neutral_index(sc.seq, flavour)
            if index is not None:
                return sc.t_s, index, "MISSION_SET_CURRENT"
    for item in upload.items:
        if item.current:
            index = neutral_index(item.seq, flavour)
            if index is not None:
                return t, index, "the upload's current flag"
    for tc, mc in mission_current:
        if t <= tc <= t + SET_CURRENT_WINDOW_S:
            index = neutral_index(mc.seq, flavour)
            if index is not None:
                return t, index, "MISSION_CURRENT"
    return t, 0, "no word (item 0)"


def wind_at(estimates: Sequence[tuple[float, WindEstimate]], t_s: float) -> tuple[float, float]:
    """The latest wind estimate at ``t_s`` as (east, north) m/s where it blows to."""
    best = (0.0, 0.0)
    for te, w in estimates:
        if te > t_s:
            break
        best = (w.wind_ned_mps[1], w.wind_ned_mps[0])
    return best


def deviation(
    upload: TapUpload,
    until_s: float,
    flight: Tracks,
    frame: PathFrame,
    *,
    flavour: Flavour,
    home_alt_m: float,
    airframe: Airframe,
    mission_current: Sequence[tuple[float, MissionCurrent]],
    set_current: Sequence[TapSetCurrent],
    wind: Sequence[tuple[float, WindEstimate]],
    airspeed_ratio: float = 1.0,
) -> Deviation | None:
    """The upload's predicted route against ``flight`` until ``until_s`` (None when the
    flight has no samples there or the mission has no route); ``airspeed_ratio``: the
    airspeed held over the one commanded, as the daemon counted it for this upload."""
    start, index, how = first_index(upload, mission_current, set_current, flavour)
    mission = Mission.from_wire(upload.items, flavour)
    if not mission.items or start >= until_s or start > flight.t_s[-1]:
        return None
    here_m = flight.own_at(start)
    lat, lon, alt = frame.to_geodetic(float(here_m[0]), float(here_m[1]), float(here_m[2]))
    here = Geodetic(float(lat), float(lon), float(alt))
    index = min(max(index, 0), len(mission.items) - 1)
    route = route_ahead(here, mission, index, home_alt_m, airframe, flavour)
    if len(route) < 2:
        return None
    nodes = predicted_nodes(
        frame,
        route,
        start,
        HORIZON_M,
        airframe,
        wind_at(wind, start),
        airspeed_ratio=airspeed_ratio,
    )
    tn = np.array([n.t_s for n in nodes])
    end = min(until_s, float(tn[-1]))
    keep = (flight.t_s >= start) & (flight.t_s <= end)
    if not np.any(keep) or len(nodes) < 2:
        return None
    t = flight.t_s[keep]
    own = flight.own_m[keep]
    # the aircraft's own time since the upload: a SITL that stalls has flown that much less
    flown_s = flight.boot_s[keep] - float(np.interp(start, flight.t_s, flight.boot_s))
    pred = np.column_stack(
        [
            np.interp(start + flown_s, tn, np.array([getattr(n, a) for n in nodes]))
            for a in ("x_m", "y_m", "z_m")
        ]
    )
    dh = np.hypot(own[:, 0] - pred[:, 0], own[:, 1] - pred[:, 1])
    dv = np.abs(own[:, 2] - pred[:, 2])
    ih, iv = int(np.argmax(dh)), int(np.argmax(dv))
    line = np.array([[n.x_m, n.y_m] for n in nodes])
    off = _off_route(own[:, :2], line)
    shown = tuple(n for n in nodes if n.t_s < t[-1])
    shown = (*shown, Node(t_s=float(t[-1]), x_m=pred[-1, 0], y_m=pred[-1, 1], z_m=pred[-1, 2]))
    return Deviation(
        upload_t_s=upload.t_s,
        from_t_s=start,
        until_t_s=end,
        current_index=index,
        index_from=how,
        max_horizontal_m=float(dh[ih]),
        max_horizontal_at_s=float(t[ih]),
        max_vertical_m=float(dv[iv]),
        max_vertical_at_s=float(t[iv]),
        max_off_route_m=float(np.max(off)),
        samples=int(t.size),
        predicted=shown,
        airspeed_ratio=airspeed_ratio,
    )


def _off_route(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Each point's horizontal distance to the polyline ``line`` (k, 2)."""
    a, b = line[:-1], line[1:]
    ab = b - a
    length2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    rel = points[:, None, :] - a[None, :, :]
    f = np.clip(np.einsum("pij,ij->pi", rel, ab) / length2, 0.0, 1.0)
    nearest = a[None, :, :] + f[..., None] * ab[None, :, :]
    return np.asarray(np.min(np.linalg.norm(points[:, None, :] - nearest, axis=2), axis=1))
