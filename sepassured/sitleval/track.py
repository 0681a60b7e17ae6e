"""The flown track and the intruders' true tracks of a recording, in the scenario's path
frame (where the injector placed it), on the run's clock. Pure.

The flown track is the autopilot's GLOBAL_POSITION_INT as the ground station received
it, timed by the autopilot's own ``time_boot_ms`` plus the link's delay at that moment:
the smallest ``arrival - boot time`` from that sample on, over ``CLOCK_WINDOW_S`` of boot
time. A busy machine does two things to the stream: the harness stalls and then takes
the queued datagrams in one burst (their arrival times are late; their boot times, and
the first on-time sample after the burst, are right), or the SITL itself stalls (its
boot clock stops while the wall clock and the traffic go on: from then on its offset is
larger, and the forward-looking window takes it up at once instead of smearing the step
over the samples before it). The true tracks are the scenario's intruders
(constant velocity, or their scripted manoeuvres) from the injector's first report on,
before the ADS-B error model touched them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import field

import numpy as np
from numpy.typing import NDArray

from sepassured.inject import Placement, scenario_intruders, scenario_truths, true_positions
from sepassured.model import frozen
from sepassured.model.events import GlobalPosition
from sepassured.model.plan import IntruderState
from sepassured.scenario import Scenario
from sepassured.sim.truth import TrueTrack
from sepassured.sitleval.recording import PlacementRecord, Recording

FloatArray = NDArray[np.float64]

MIN_SAMPLE_GAP_S = 1e-3
"""Samples closer in time than this are one sample (a datagram holding two)."""
CLOCK_WINDOW_S = 2.0
"""How far ahead (boot seconds) a sample looks for a smaller link delay: longer than a
burst takes to drain, shorter than a SITL catching up after a stall (ArduPlane SITL
runs faster until it is back on the wall clock) could mislead it by much."""


@frozen
class Tracks:
    """``t_s`` (n,), ``own_m`` (n, 3) and ``velocity_ned_mps`` (n, 3) of the flight, every
    intruder's true path-frame state at scenario time 0 = ``t0_s``."""

    t_s: FloatArray
    own_m: FloatArray
    velocity_ned_mps: FloatArray
    t0_s: float
    intruders: tuple[IntruderState, ...]
    boot_s: FloatArray
    """The autopilot's own clock at each sample (``time_boot_ms``): the aircraft's time,
    which stops when the SITL stalls."""

    scripted: Mapping[str, TrueTrack] = field(default_factory=dict, compare=False)
    """The true tracks of the intruders the scenario scripts manoeuvres for."""

    def truth(self, t_s: FloatArray) -> dict[str, FloatArray]:
        """Each intruder's true position at the run times ``t_s``: (len, 3)."""
        return {i.id: true_positions(i, self.scripted, t_s - self.t0_s) for i in self.intruders}

    def window(self, start_s: float, end_s: float) -> Tracks:
        keep = (self.t_s >= start_s) & (self.t_s <= end_s)
        return Tracks(
            t_s=self.t_s[keep],
            own_m=self.own_m[keep],
            velocity_ned_mps=self.velocity_ned_mps[keep],
            t0_s=self.t0_s,
            intruders=self.intruders,
            boot_s=self.boot_s[keep],
            scripted=self.scripted,
        )

    def own_at(self, t_s: float) -> FloatArray:
        """The flown position at ``t_s``, interpolated (clamped to the ends)."""
        return np.array([np.interp(t_s, self.t_s, self.own_m[:, k]) for k in range(3)])


def tracks(recording: Recording, scenario: Scenario) -> Tracks:
    """The recording's tracks (ValueError if it has no placement or no positions)."""
    if recording.placement is None or recording.t_inject_s is None:
        raise ValueError("the run ended before the scenario was injected: nothing to score")
    if len(recording.positions) < 2:
        raise ValueError("the ground station recorded fewer than two positions")
    p = recording.placement
    frame = p.frame
    t, lat, lon, alt, vel, boots = [], [], [], [], [], []
    arrival = np.array([ts for ts, _ in recording.positions])
    boot = np.array([pos.time_boot_ms / 1000.0 for _, pos in recording.positions])
    stamped = boot + _forward_minimum(boot, arrival - boot, CLOCK_WINDOW_S)
    last = -np.inf
    for ts, (_, pos) in zip(stamped, recording.positions, strict=True):
        if ts - last < MIN_SAMPLE_GAP_S:
            continue
        last = ts
        t.append(float(ts))
        boots.append(pos.time_boot_ms / 1000.0)
        lat.append(pos.lat_deg)
        lon.append(pos.lon_deg)
        alt.append(pos.alt_msl_m)
        vel.append(pos.velocity_ned_mps)
    x, y, z = frame.to_path(np.array(lat), np.array(lon), np.array(alt))
    intruders = scenario_intruders(
        scenario, Placement(frame=frame, z_offset_m=p.z_offset_m, how="recording")
    )
    return Tracks(
        t_s=np.array(t, dtype=float),
        own_m=np.column_stack([x, y, z]).astype(float),
        velocity_ned_mps=np.array(vel, dtype=float),
        t0_s=recording.t_inject_s,
        intruders=intruders,
        boot_s=np.array(boots, dtype=float),
        scripted=scenario_truths(scenario, intruders),
    )


def _forward_minimum(t: FloatArray, values: FloatArray, window_s: float) -> FloatArray:
    """For each ``t[i]``, the smallest of ``values[j]`` with ``t[i] <= t[j] <= t[i] +
    window_s`` (``t`` ascending, as boot times are)."""
    out = np.empty_like(values)
    hi = 0
    for i, ti in enumerate(t):
        hi = max(hi, i)
        while hi + 1 < t.size and t[hi + 1] <= ti + window_s:
            hi += 1
        out[i] = values[i : hi + 1].min()
    return out


def clear_ahead(
    scenario: Scenario,
    placement: PlacementRecord,
    t0_s: float,
    t_s: float,
    position: GlobalPosition,
    lookahead_s: float,
    ratio: float,
    far_ratio: float,
) -> bool:
    """Whether every intruder is done with at ``t_s``, the ownship flying on from
    ``position`` as it flies now and each intruder on its true track (scenario time 0 at
    ``t0_s``) over the next ``lookahead_s``: past its closest approach and beyond
    separation ratio ``ratio``, or never closer than ``far_ratio``."""
    frame = placement.frame
    x, y, z = frame.to_path(position.lat_deg, position.lon_deg, position.alt_msl_m)
    v_n, v_e, v_d = position.velocity_ned_mps
    vx, vy, vz = frame.velocity_to_path(position.lat_deg, position.lon_deg, v_n, v_e, -v_d)
    ahead = np.arange(0.0, lookahead_s, 1.0)
    own = (
        np.array([float(x), float(y), float(z)])[None, :]
        + np.array([float(vx), float(vy), float(vz)])[None, :] * ahead[:, None]
    )
    intruders = scenario_intruders(
        scenario, Placement(frame=frame, z_offset_m=placement.z_offset_m, how="recording")
    )
    sep = scenario.separation
    scripted = scenario_truths(scenario, intruders)
    for i in intruders:
        # on its scripted track: its turns and climbs still to come count
        rel = true_positions(i, scripted, t_s - t0_s + ahead) - own
        r = np.maximum(
            np.hypot(rel[:, 0], rel[:, 1]) / sep.horizontal_m, np.abs(rel[:, 2]) / sep.vertical_m
        )
        passed = int(np.argmin(r)) == 0
        if not (float(np.min(r)) >= far_ratio or (passed and float(r[0]) >= ratio)):
            return False
    return True
