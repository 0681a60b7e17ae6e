"""Random encounter geometry (pure, seeded): intruders aimed at the ownship's nominal path.

Each intruder is built backwards from a *conflict point*: a time ``t_c`` in the flight
and a point near where the ownship will be then (a random miss distance inside the
separation volume), with a random kind of encounter:

``crossing``   from either side at 30-150 degrees to the path, level;
``head-on``    from ahead, within 15 degrees of the reciprocal of the path;
``overtaking`` from behind, faster than the ownship;
``climbing`` / ``descending``  any bearing, through the ownship's altitude at 500-2000 ft/min.

Speeds are drawn from 40-250 kt. The benchmark, the property tests and the Monte Carlo
runs all draw from here, so their encounter sets are comparable.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from sepassured.model.plan import IntruderState, PlannerSettings, PlanRequest, Separation
from sepassured.units import FPM_MPS, FT_M, KT_MPS, NMI_M

KINDS = ("crossing", "head-on", "overtaking", "climbing", "descending")

PAPER_SEPARATION = Separation(horizontal_m=4000 * FT_M, vertical_m=500 * FT_M)
"""The SARP well-clear buffer the paper uses: 4000 ft horizontal, 500 ft vertical."""


def random_intruder(
    rng: np.random.Generator,
    ident: str,
    *,
    length_m: float,
    speed_mps: float,
    altitude_m: float,
    separation: Separation,
    kind: str | None = None,
) -> IntruderState:
    """One intruder in the path frame whose straight-line track meets the nominal path."""
    kind = kind or str(rng.choice(KINDS))
    duration = length_m / speed_mps
    t_c = float(rng.uniform(0.1, 0.9)) * duration
    miss_h = float(rng.uniform(0, 1.0)) * separation.horizontal_m
    miss_dir = float(rng.uniform(0, 2 * math.pi))
    point = np.array(
        [miss_h * math.cos(miss_dir), speed_mps * t_c + miss_h * math.sin(miss_dir), altitude_m]
    )
    speed = float(rng.uniform(40, 250)) * KT_MPS
    vz = 0.0
    if kind == "crossing":
        angle = math.radians(float(rng.uniform(30, 150))) * float(rng.choice([-1, 1]))
    elif kind == "head-on":
        angle = math.pi + math.radians(float(rng.uniform(-15, 15)))
    elif kind == "overtaking":
        angle = math.radians(float(rng.uniform(-10, 10)))
        speed = speed_mps + float(rng.uniform(10, 120)) * KT_MPS
    else:
        angle = float(rng.uniform(0, 2 * math.pi))
        rate = float(rng.uniform(500, 2000)) * FPM_MPS
        vz = rate if kind == "climbing" else -rate
    point[2] += float(rng.uniform(-1, 1)) * separation.vertical_m
    # track angle measured from +y (along the path) toward +x (right)
    v = np.array([speed * math.sin(angle), speed * math.cos(angle), vz])
    p0 = point - v * t_c
    return IntruderState(id=ident, position_m=tuple(p0), velocity_mps=tuple(v))


def random_request(
    rng: np.random.Generator,
    intruders: int,
    *,
    nodes: int = 80,
    length_m: float = 15 * NMI_M,
    speed_mps: float = 29 * KT_MPS,
    altitude_m: float = 8200 * FT_M,
    separation: Separation = PAPER_SEPARATION,
    settings: PlannerSettings | None = None,
) -> PlanRequest:
    """A planning problem with ``intruders`` random intruders (see the module docstring)."""
    items = tuple(
        random_intruder(
            rng,
            f"T{k + 1}",
            length_m=length_m,
            speed_mps=speed_mps,
            altitude_m=altitude_m,
            separation=separation,
        )
        for k in range(intruders)
    )
    base = settings or PlannerSettings()
    return PlanRequest(
        start_m=(0.0, 0.0, altitude_m),
        end_m=(0.0, length_m, altitude_m),
        speed_mps=speed_mps,
        separation=separation,
        intruders=items,
        settings=replace(base, nodes=nodes),
    )
