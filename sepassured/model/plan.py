"""The planner's values, in the local path frame (see :mod:`sepassured.model`). Each
field's type, range and unit is declared once, in its annotation (:mod:`sepassured.schema`).
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import field, replace
from typing import Annotated, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from sepassured.model import Vec3, frozen
from sepassured.schema import LENGTH, SPEED, VELOCITY, VERTICAL_SPEED, FieldError, Meta, check

MAX_PLANNER_NODES = 1000
"""A sanity cap: beyond ~1000 nodes one QP takes seconds even on a desktop (a typo, not a wish)."""

Angle = Annotated[float, Meta(gt=0, lt=90)]
"""A flight-path or lateral angle limit, degrees: a leg can neither stand still nor turn back."""


@frozen
class Separation:
    """Separation minima: a cylinder of radius ``horizontal_m`` and half-height ``vertical_m``.

    Two aircraft are separated when ``horizontal >= horizontal_m`` *or*
    ``vertical >= vertical_m``; a loss of separation (LOS) is when both are below.
    """

    horizontal_m: Annotated[float, Meta(gt=0), LENGTH("4000 ft")]
    vertical_m: Annotated[float, Meta(gt=0), LENGTH("450 ft")]

    def __post_init__(self) -> None:
        check(self, "separation")


@frozen
class Trajectory:
    """One predicted motion of an intruder, piecewise linear in the path frame.

    The intruder is at ``positions_m[k]`` at ``times_s[k]`` and flies straight, at constant
    velocity, from each knot to the next; before the first knot and after the last it
    keeps the velocity of the first / last piece. ``pad_h_m`` and ``pad_v_m`` say how far
    the motion it stands for may stray from this polyline (e.g. the chord error of an
    arc drawn as chords): the planner and the checker widen the separation volume of the
    trajectory by them.
    """

    times_s: tuple[float, ...]
    positions_m: tuple[Annotated[Vec3, LENGTH], ...]
    pad_h_m: Annotated[float, Meta(ge=0), LENGTH] = 0.0
    pad_v_m: Annotated[float, Meta(ge=0), LENGTH] = 0.0

    def __post_init__(self) -> None:
        # numpy values to plain floats first (the schema is strict about types)
        object.__setattr__(self, "times_s", tuple(float(t) for t in self.times_s))
        object.__setattr__(
            self,
            "positions_m",
            tuple(tuple(float(c) for c in p) for p in self.positions_m),
        )
        check(self, "trajectory")
        times = self.times_s
        if len(times) < 2:
            raise FieldError(
                "trajectory", "times_s", f"expected at least 2 knots, got {len(times)}"
            )
        if len(self.positions_m) != len(times):
            raise FieldError(
                "trajectory",
                "positions_m",
                f"{len(times)} times but {len(self.positions_m)} positions",
            )
        if any(b <= a for a, b in itertools.pairwise(times)):
            raise FieldError("trajectory", "times_s", "knot times must increase strictly")

    def _piece(self, t_s: float) -> int:
        """Index of the piece flown at ``t_s`` (at a knot: the piece after it)."""
        return min(max(bisect.bisect_right(self.times_s, t_s) - 1, 0), len(self.times_s) - 2)

    def velocity_at(self, t_s: float) -> Vec3:
        k = self._piece(t_s)
        dt = self.times_s[k + 1] - self.times_s[k]
        a, b = self.positions_m[k], self.positions_m[k + 1]
        return ((b[0] - a[0]) / dt, (b[1] - a[1]) / dt, (b[2] - a[2]) / dt)

    def position_at(self, t_s: float) -> Vec3:
        k = self._piece(t_s)
        v = self.velocity_at(t_s)
        p, dt = self.positions_m[k], t_s - self.times_s[k]
        return (p[0] + v[0] * dt, p[1] + v[1] * dt, p[2] + v[2] * dt)


TRAJECTORY_MATCH_M = 1.0
"""An intruder's ``position_m`` must lie within 1 m of its first trajectory at ``time_s``:
a state that contradicts its own prediction is a caller's bug, caught where it is built."""


@frozen
class IntruderState:
    """One intruder's predicted state in the path frame, valid at frame time ``time_s``.

    It flies ``position_m + velocity_mps * (t - time_s)``, unless ``trajectories`` are
    given: then it may fly any of them (hypotheses of its motion, e.g. straight on and
    turning), and a plan must keep separation from every one; ``position_m`` and
    ``velocity_mps`` are then the first trajectory's state at ``time_s`` (build it with
    :meth:`following`). The sigmas are 1-sigma uncertainties of that estimate (0 for a
    perfect report); the planner widens the separation volume by
    ``k * (sigma_pos + sigma_vel * look_ahead)`` when asked to.
    """

    id: str
    position_m: Annotated[Vec3, LENGTH]
    velocity_mps: Annotated[Vec3, VELOCITY]
    time_s: float = 0.0
    pos_sigma_h_m: Annotated[float, Meta(ge=0), LENGTH] = 0.0
    pos_sigma_v_m: Annotated[float, Meta(ge=0), LENGTH] = 0.0
    vel_sigma_h_mps: Annotated[float, Meta(ge=0), SPEED] = 0.0
    vel_sigma_v_mps: Annotated[float, Meta(ge=0), SPEED] = 0.0
    trajectories: tuple[Trajectory, ...] = ()
    """Hypotheses of its motion (value objects that checked themselves)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "trajectories", tuple(self.trajectories))
        check(self, f"intruder {self.id}")
        if self.trajectories:
            there = self.trajectories[0].position_at(self.time_s)
            off = math.dist(there, self.position_m)
            if off > TRAJECTORY_MATCH_M:
                raise FieldError(
                    f"intruder {self.id}",
                    "position_m",
                    f"{off:.1f} m from its first trajectory at t = {self.time_s} s",
                )

    @classmethod
    def following(
        cls,
        id: str,
        trajectories: Sequence[Trajectory],
        time_s: float,
        **sigmas: float,
    ) -> IntruderState:
        """An intruder flying ``trajectories``, its state taken from the first at ``time_s``."""
        if not trajectories:
            raise ValueError(f"intruder {id}: expected at least one trajectory")
        first = trajectories[0]
        return cls(
            id=id,
            position_m=first.position_at(time_s),
            velocity_mps=first.velocity_at(time_s),
            time_s=time_s,
            trajectories=tuple(trajectories),
            **sigmas,
        )

    @property
    def hedged(self) -> bool:
        """Whether it has hypotheses of its motion (more than one trajectory; one alone,
        e.g. a true future, is its prediction)."""
        return len(self.trajectories) > 1

    def nominal(self) -> IntruderState:
        """This intruder on its first trajectory alone, the likeliest (the prediction puts
        it first: straight on, or the measured turn): the other hypotheses dropped."""
        return replace(self, trajectories=self.trajectories[:1]) if self.hedged else self

    def position_at(self, t_s: float) -> Vec3:
        """Where it is at ``t_s`` (on its first trajectory, if it has several)."""
        if self.trajectories:
            return self.trajectories[0].position_at(t_s)
        dt = t_s - self.time_s
        p, v = self.position_m, self.velocity_mps
        return (p[0] + v[0] * dt, p[1] + v[1] * dt, p[2] + v[2] * dt)


@frozen
class Manoeuvre:
    """From ``start_s`` for ``duration_s``: turn at ``turn_rate_dps`` (clockwise, seen from
    above) and climb at ``vertical_speed_mps`` (0: level); afterwards the intruder flies
    straight, and level after a climb or descent (a scripted intruder of a scenario or of
    the random Monte Carlo set: :func:`sepassured.sim.truth.scripted_track`)."""

    intruder: str
    start_s: Annotated[float, Meta(ge=0)]
    duration_s: Annotated[float, Meta(gt=0)]
    turn_rate_dps: Annotated[float, Meta(ge=-30, le=30)] = 0.0
    vertical_speed_mps: Annotated[float, VERTICAL_SPEED] = 0.0

    def __post_init__(self) -> None:
        check(self, f"manoeuvre of {self.intruder}")


class Pieces(NamedTuple):
    """Every intruder's motion as straight, constant-velocity pieces (arrays over pieces).

    Piece ``k`` belongs to intruder ``owner[k]`` (its index in the request) and holds from
    ``start_s[k]`` to ``end_s[k]`` (``-inf`` / ``inf`` at the open ends), flying
    ``position_m[k] + velocity_mps[k] * (t - ref_s[k])``, its volume widened by
    ``pad_h_m[k]`` / ``pad_v_m[k]``. Pieces are grouped by owner, in time order.
    """

    owner: NDArray[np.int64]
    start_s: NDArray[np.float64]
    end_s: NDArray[np.float64]
    ref_s: NDArray[np.float64]
    position_m: NDArray[np.float64]  # (k, 3)
    velocity_mps: NDArray[np.float64]  # (k, 3)
    pad_h_m: NDArray[np.float64]
    pad_v_m: NDArray[np.float64]


def motion_pieces(intruders: Sequence[IntruderState]) -> Pieces:
    """The pieces of ``intruders``: one, unbounded, per constant-velocity intruder."""
    if not any(i.trajectories for i in intruders):  # the common case, vectorised
        m = len(intruders)
        inf = np.full(m, np.inf)
        return Pieces(
            np.arange(m, dtype=np.int64),
            -inf,
            inf,
            np.array([i.time_s for i in intruders], dtype=float),
            np.array([i.position_m for i in intruders], dtype=float).reshape(m, 3),
            np.array([i.velocity_mps for i in intruders], dtype=float).reshape(m, 3),
            np.zeros(m),
            np.zeros(m),
        )
    owner: list[NDArray[np.int64]] = []
    cols: list[list[NDArray[np.float64]]] = [[] for _ in range(7)]
    for j, intr in enumerate(intruders):
        if not intr.trajectories:
            parts = [
                np.array([-np.inf]),
                np.array([np.inf]),
                np.array([intr.time_s]),
                np.array([intr.position_m], dtype=float),
                np.array([intr.velocity_mps], dtype=float),
                np.zeros(1),
                np.zeros(1),
            ]
            owner.append(np.array([j], dtype=np.int64))
            for c, part in zip(cols, parts, strict=True):
                c.append(part)
            continue
        for traj in intr.trajectories:
            t = np.array(traj.times_s)
            p = np.array(traj.positions_m, dtype=float)
            k = t.size - 1
            start, end = t[:-1].copy(), t[1:].copy()
            start[0], end[-1] = -np.inf, np.inf
            parts = [
                start,
                end,
                t[:-1],
                p[:-1],
                np.diff(p, axis=0) / np.diff(t)[:, None],
                np.full(k, traj.pad_h_m),
                np.full(k, traj.pad_v_m),
            ]
            owner.append(np.full(k, j, dtype=np.int64))
            for c, part in zip(cols, parts, strict=True):
                c.append(part)
    if not owner:
        e = np.zeros(0)
        return Pieces(
            np.zeros(0, dtype=np.int64), e, e, e, np.zeros((0, 3)), np.zeros((0, 3)), e, e
        )
    flat = [np.concatenate(c) for c in cols]
    return Pieces(np.concatenate(owner), *flat)


ThreeD = Literal["off", "fallback", "always"]


@frozen
class PlannerSettings:
    """Tuning of one planning run. Every default has its reason beside it."""

    nodes: Annotated[int, Meta(ge=3, le=MAX_PLANNER_NODES)] = 80
    """Path nodes, start and end included (the paper: 78 intermediate nodes)."""
    max_climb_deg: Angle = 8.0
    """Largest flight-path angle up; a small fixed-wing climbs comfortably at 8 degrees."""
    max_descent_deg: Angle = 8.0
    """Largest flight-path angle down."""
    max_lateral_deg: Angle = 45.0
    """The paper's Eq. 3 threshold as an angle: how far a leg may turn off the nominal path."""
    floor_m: Annotated[float, LENGTH("120 m")] | None = None
    """Lowest altitude (path-frame z) any point of the path may take; None: no floor."""
    ceiling_m: Annotated[float, LENGTH("400 ft")] | None = None
    """Highest altitude any point of the path may take; None: no ceiling."""
    corridor_half_width_m: Annotated[float, Meta(gt=0), LENGTH("1 nmi")] | None = None
    """How far right or left of the nominal path (|x|) the path may go; None: unbounded."""
    horizontal_subintervals: Annotated[int, Meta(ge=1, le=100)] = 4
    """Pieces each conflicting leg is cut into in a horizontal run (see planner.constraints)."""
    speed_tolerance: Annotated[float, Meta(gt=0, lt=1)] = 0.10
    """How much faster than the nominal speed a leg may be flown (10 %): node times follow
    the straight line, so a leg that bends is flown faster (see planner.constraints)."""
    sigma_k: Annotated[float, Meta(ge=0, le=10)] = 2.0
    """k of the k-sigma uncertainty buffer: each intruder's volume grows by
    ``k * (sigma_pos + sigma_vel * look_ahead)``. 2 sigma covers ~95 % of ADS-B error per
    axis; intruders with zero sigmas (scenario files) are unaffected. 0: nominal volumes."""
    sigma_horizon_s: Annotated[float, Meta(ge=0, le=3600)] = 30.0
    """The buffers grow with look-ahead only up to 30 s: an error that shows later is
    seen by a later replan (every second) while there is still time to turn away, so
    growing them over a 30-minute plan would only close every gap."""
    extended: bool = False
    """Also try every split of the intruders sorted by offset (beyond the paper's nine)."""
    three_d: ThreeD = "fallback"
    """3-D candidates (each intruder passed vertically or horizontally, both x and z free;
    planner.threed): ``fallback`` tries them only when none of the others is safe, so
    the paper's scenarios plan as the paper does and dense traffic gets them; ``always``
    also lets them beat a safe 1-D path on length; ``off`` never."""
    margins: tuple[Annotated[float, Meta(gt=1, le=3)], ...] = ()
    """A ladder of wider volumes to plan against first: with ``(1.2,)`` every candidate is
    tried with both minima 1.2x larger, and only if none of them is safe at the request's
    own minima (heuristic names then end in ``*1.2``). Margins cover what the minima do
    not: tracking and prediction error. Empty: the request's minima only (the paper)."""
    speed_factors: tuple[Annotated[float, Meta(ge=0.2, le=5)], ...] = (0.8, 1.2)
    """When no candidate at the nominal speed is safe, try them all again with node times
    at these multiples of it (20 % slower, 20 % faster: an arrival a minute or two
    earlier or later on a 10-minute leg, inside a small fixed-wing's airspeed range),
    and fly the shortest safe one; each leg's commanded speed follows. A fixed start,
    end waypoint and arrival time leave dense traffic no way through most of the time
    (the Monte Carlo's infeasible replans fall from 38 % to 3 % with them). Empty: the
    nominal speed only (the paper)."""
    switch_penalty_m: Annotated[float, Meta(ge=0), LENGTH("500 m")] = 500.0
    """Successive replanning: a candidate that passes an intruder on the other side than
    ``PlanRequest.keep_sides`` says counts 500 m longer, so noise that changes path
    lengths by metres cannot flip a climb into a descent halfway through it."""

    def __post_init__(self) -> None:
        check(self, "planner")
        if (
            self.floor_m is not None
            and self.ceiling_m is not None
            and self.floor_m >= self.ceiling_m
        ):
            raise FieldError(
                "planner",
                "ceiling_m",
                f"floor {self.floor_m:g} m must be below ceiling {self.ceiling_m:g} m",
            )


@frozen
class PlanRequest:
    """Everything one planning run needs, in the path frame.

    ``start_m`` must be ``(0, 0, z)`` and ``end_m`` ``(0, L, z')`` with ``L > 0``:
    :mod:`sepassured.geo` puts any start and end there.
    """

    start_m: Annotated[Vec3, LENGTH]
    end_m: Annotated[Vec3, LENGTH]
    speed_mps: Annotated[float, Meta(gt=0), SPEED]
    separation: Separation
    intruders: tuple[IntruderState, ...] = ()
    depart_s: float = 0.0
    settings: PlannerSettings = field(default_factory=PlannerSettings)
    keep_sides: tuple[tuple[str, str], ...] = ()
    """(intruder id, side) pairs of the plan being flown (``Plan.sides``): see
    ``PlannerSettings.switch_penalty_m``."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "intruders", tuple(self.intruders))
        check(self, "request")
        start, end = self.start_m, self.end_m
        if start[0] != 0 or start[1] != 0:
            raise FieldError(
                "ownship", "start", f"must be at the path-frame origin (x=y=0), got {start}"
            )
        if end[0] != 0 or end[1] <= 0:
            raise FieldError("ownship", "end", f"must lie on the +y axis (x=0, y>0), got {end}")
        ids = [i.id for i in self.intruders]
        if len(set(ids)) != len(ids):
            raise FieldError("", "intruders", f"ids must be unique, got {ids}")


Axis = Literal["horizontal", "vertical"]
CandidateAxis = Literal["horizontal", "vertical", "3d"]
"""How a candidate passes the intruders: all on one axis, or each on its own (``3d``)."""


@frozen
class Node:
    """One path node: the ownship is at (x, y, z) at time ``t_s``."""

    t_s: float
    x_m: float
    y_m: float
    z_m: float

    @property
    def position_m(self) -> Vec3:
        return (self.x_m, self.y_m, self.z_m)


@frozen
class Candidate:
    """The outcome of one heuristic's QP. ``status`` is ``ok``, ``infeasible`` or the
    solver's own status word; ``reason`` says, for a person, why it is not ``ok``."""

    heuristic: str
    axis: CandidateAxis
    status: str
    path_length_m: float | None
    solve_ms: float
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.status == "ok"


@frozen
class Plan:
    """A planning result: ``ok`` with the chosen nodes, or ``infeasible`` and why.

    Between consecutive nodes the ownship flies a straight line at constant velocity;
    ``leg_speeds_mps[i]`` is the ground speed of the leg from node i to i+1.
    """

    status: Literal["ok", "infeasible"]
    chosen: str | None
    nodes: tuple[Node, ...]
    candidates: tuple[Candidate, ...]
    total_ms: float
    solve_ms: float
    reason: str = ""
    sides: tuple[tuple[str, str], ...] = ()
    """How the chosen path passes each intruder it had to avoid: (id, above|below|right|left)."""

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def path_length_m(self) -> float | None:
        if not self.nodes:
            return None
        return path_length_m(self.nodes)

    @property
    def leg_speeds_mps(self) -> tuple[float, ...]:
        out = []
        for a, b in itertools.pairwise(self.nodes):
            d = math.dist(a.position_m, b.position_m)
            out.append(d / (b.t_s - a.t_s))
        return tuple(out)


def path_length_m(nodes: Iterable[Node]) -> float:
    """Length of the polyline through ``nodes``."""
    pts = [n.position_m for n in nodes]
    return sum(math.dist(a, b) for a, b in itertools.pairwise(pts))
