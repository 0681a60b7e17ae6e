"""Planned nodes into a mission the autopilot flies as planned. Pure.

* :func:`simplify`: drop nodes within a tolerance of the straight line between kept
  neighbours (Douglas-Peucker in space; kept nodes keep their times), and nodes closer to
  the previous one than the autopilot can fly (twice its waypoint acceptance radius), as
  long as the result is no worse than the nodes it came from: safe when they were safe,
  and, for a best-effort path that is not, no smaller a separation ratio.
* :func:`avoidance_waypoints`: the nodes as waypoints, each leg with the **airspeed**
  that gives the planned ground speed in the wind (the wind triangle), inside the
  airframe's airspeed limits.
* :func:`splice`: the waypoints flown before the operator's item ``rejoin`` (DO_JUMP
  targets renumbered); after the avoidance a DO_CHANGE_SPEED -2 returns the autopilot
  to its own default speed.
* :func:`densify`: vertical legs cut into pieces, for an autopilot that captures each
  waypoint's altitude at once (PX4): with short pieces its staircase stays close to the
  planned slope.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from sepassured import separation
from sepassured.airframe import Airframe, airspeed_for_mps
from sepassured.flightpath import SPEED_DEFAULT
from sepassured.geo import PathFrame
from sepassured.model.missions import (
    SPEED_TYPE_AIRSPEED,
    Flavour,
    MavCmd,
    Mission,
    MissionItem,
    Waypoint,
    change_speed_item,
    waypoint_items,
    wire_seq,
)
from sepassured.model.plan import IntruderState, Node, Separation

SIMPLIFY_TOLERANCE_M = 15.0
"""Nodes within 15 m of the straight line between their neighbours are dropped: well
inside a fixed-wing's waypoint acceptance radius, far below the separation minima."""
MIN_TOLERANCE_M = 0.5
"""Simplification gives up (keeps every node) below this tolerance."""
SPEED_QUANTUM_MPS = 0.25
"""Airspeeds are commanded in 0.25 m/s steps (about 0.5 kt), so tiny speed differences
between legs do not each cost a DO_CHANGE_SPEED item."""
RATIO_SLACK = 1e-3
"""A best-effort simplification may not lower the smallest separation ratio by more
than this (float noise)."""


def _no_worse(
    nodes: tuple[Node, ...], intruders: Sequence[IntruderState], minima: Separation
) -> Callable[[tuple[Node, ...]], bool]:
    """A test of 'no worse than ``nodes``': safe if they are safe; else at least their
    smallest separation ratio and at most their seconds in loss of separation."""
    base = separation.check(nodes, intruders, minima)
    if base.safe:
        return lambda out: separation.check(out, intruders, minima, min_ratio=False).safe

    def test(out: tuple[Node, ...]) -> bool:
        rep = separation.check(out, intruders, minima)
        return (
            rep.min_ratio >= base.min_ratio - RATIO_SLACK
            and rep.los_seconds <= base.los_seconds + 1e-6
        )

    return test


def simplify(
    nodes: tuple[Node, ...],
    intruders: Sequence[IntruderState],
    minima: Separation,
    *,
    min_spacing_m: float = 0.0,
) -> tuple[Node, ...]:
    """The fewest nodes that fly no worse than ``nodes`` (module docstring). The
    tolerance is halved until the result passes; every node is kept if none does."""
    ok = _no_worse(nodes, intruders, minima)
    pts = np.array([n.position_m for n in nodes])
    tol = SIMPLIFY_TOLERANCE_M
    while tol > MIN_TOLERANCE_M:
        out = tuple(nodes[i] for i in _douglas_peucker(pts, tol))
        if min_spacing_m > 0:
            spaced = _spaced(out, min_spacing_m)
            if spaced != out and ok(spaced):
                return spaced
        if ok(out):
            return out
        tol /= 2
    return nodes


def _spaced(nodes: tuple[Node, ...], spacing_m: float) -> tuple[Node, ...]:
    """Drop intermediate nodes closer than ``spacing_m`` (horizontally) to the last kept
    one; the first and last nodes stay."""
    kept = [nodes[0]]
    for node in nodes[1:-1]:
        if math.dist(node.position_m[:2], kept[-1].position_m[:2]) >= spacing_m:
            kept.append(node)
    if len(kept) > 1 and math.dist(nodes[-1].position_m[:2], kept[-1].position_m[:2]) < spacing_m:
        kept.pop()
    kept.append(nodes[-1])
    return tuple(kept)


def _douglas_peucker(pts: np.ndarray, tol: float) -> list[int]:
    keep = {0, len(pts) - 1}
    stack = [(0, len(pts) - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        seg = pts[b] - pts[a]
        rel = pts[a + 1 : b] - pts[a]
        length2 = float(seg @ seg)
        if length2 == 0:
            dist = np.linalg.norm(rel, axis=1)
        else:
            f = np.clip(rel @ seg / length2, 0, 1)
            dist = np.linalg.norm(rel - f[:, None] * seg, axis=1)
        k = int(np.argmax(dist))
        if dist[k] > tol:
            mid = a + 1 + k
            keep.add(mid)
            stack += [(a, mid), (mid, b)]
    return sorted(keep)


def densify(nodes: tuple[Node, ...], max_step_m: float) -> tuple[Node, ...]:
    """Legs that change altitude by more than ``max_step_m`` cut into equal pieces
    (interpolated in space and time) that each change it by at most that much."""
    out = [nodes[0]]
    for a, b in itertools.pairwise(nodes):
        pieces = max(1, math.ceil(abs(b.z_m - a.z_m) / max_step_m - 1e-9))
        for k in range(1, pieces):
            f = k / pieces
            out.append(
                Node(
                    t_s=a.t_s + f * (b.t_s - a.t_s),
                    x_m=a.x_m + f * (b.x_m - a.x_m),
                    y_m=a.y_m + f * (b.y_m - a.y_m),
                    z_m=a.z_m + f * (b.z_m - a.z_m),
                )
            )
        out.append(b)
    return tuple(out)


def leg_airspeeds_mps(
    nodes: Sequence[Node],
    frame: PathFrame,
    airframe: Airframe,
    wind_en_mps: tuple[float, float],
    airspeed_ratio: float = 1.0,
) -> list[float]:
    """The airspeed to command on each leg so that its ground speed is the planned one
    (the autopilot holding ``airspeed_ratio`` of what it is told)."""
    out = []
    for a, b in itertools.pairwise(nodes):
        dt = b.t_s - a.t_s
        e, n = frame.to_enu(b.x_m - a.x_m, b.y_m - a.y_m)
        ground = (float(e) / dt, float(n) / dt)
        wanted = airspeed_for_mps(ground, wind_en_mps) / airspeed_ratio
        out.append(quantized_airspeed(wanted, airframe))
    return out


def quantized_airspeed(airspeed_mps: float, airframe: Airframe) -> float:
    """``airspeed_mps`` in ``SPEED_QUANTUM_MPS`` steps, inside the airframe's limits after
    the rounding too (ArduPlane ignores a DO_CHANGE_SPEED outside AIRSPEED_MIN..MAX)."""
    q = SPEED_QUANTUM_MPS
    value = round(airframe.clamp_airspeed(airspeed_mps) / q) * q
    if value < airframe.min_airspeed_mps:
        value = math.ceil(airframe.min_airspeed_mps / q - 1e-9) * q
    if value > airframe.max_airspeed_mps:
        value = math.floor(airframe.max_airspeed_mps / q + 1e-9) * q
    return value


def avoidance_waypoints(
    nodes: tuple[Node, ...],
    frame: PathFrame,
    airframe: Airframe,
    wind_en_mps: tuple[float, float],
    airspeed_ratio: float = 1.0,
) -> list[Waypoint]:
    """Every node after the first as a waypoint with the airspeed of the leg to it."""
    speeds = leg_airspeeds_mps(nodes, frame, airframe, wind_en_mps, airspeed_ratio)
    points = (frame.to_geodetic(n.x_m, n.y_m, n.z_m) for n in nodes[1:])
    return [
        Waypoint(lat_deg=float(lat), lon_deg=float(lon), alt_msl_m=float(alt), speed_mps=v)
        for (lat, lon, alt), v in zip(points, speeds, strict=True)
    ]


def splice(
    operator: Mission,
    rejoin: int,
    waypoints: Sequence[Waypoint],
    airspeed_in_force_mps: float,
    flavour: Flavour,
) -> tuple[Mission, int]:
    """The operator's mission with ``waypoints`` flown before item ``rejoin``.

    Returns the spliced mission and the index of its first avoidance item. Speeds are
    airspeeds (DO_CHANGE_SPEED speed type 0) on both autopilots: ArduPlane's ground-speed
    type sets only a minimum ground speed, and PX4 takes either as its cruise airspeed.
    After the avoidance a DO_CHANGE_SPEED -2 returns the autopilot to its default speed.
    Items from ``rejoin`` on move down; DO_JUMP targets (wire seqs) follow them.
    """
    inserted = list(
        waypoint_items(waypoints, speed_type="air", previous_speed_mps=airspeed_in_force_mps)
    )
    if any(it.command == MavCmd.DO_CHANGE_SPEED for it in inserted):
        inserted.append(change_speed_item(SPEED_TYPE_AIRSPEED, SPEED_DEFAULT))
    k = len(inserted)
    first_moved = wire_seq(rejoin, flavour)

    def moved(item: MissionItem) -> MissionItem:
        if item.command == MavCmd.DO_JUMP and item.param1 >= first_moved:
            return replace(item, param1=item.param1 + k)
        return item

    items = [moved(it) for it in operator.items]
    mission = Mission.of([*items[:rejoin], *inserted, *items[rejoin:]], home=operator.home)
    return mission, rejoin
