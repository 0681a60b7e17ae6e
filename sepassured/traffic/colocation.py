"""Our own ADS-B out seen as traffic: a track that flies *with* the ownship. Pure.

A transponder whose address is not configured (``own_icao``) shows up as an intruder
at zero range, and nothing is then safe. A track is taken for it when, over
``OWN_SUSTAIN_S`` and at least ``OWN_MIN_REPORTS`` reports in a row, every report:

* is within ``OWN_MATCH_SIGMAS`` report sigmas of where the ownship was during the
  report's time uncertainty (the whole-second ``tslc`` plus 0.6 s of uncompensated
  latency, which the ownship flies through: the report may show it that much earlier),
  horizontally and vertically (pressure altitudes with their baro doubt), and
* has a known velocity within ``OWN_REPORT_DV_MPS`` of the ownship's,

and the mean velocity difference over the run is below ``OWN_MEAN_DV_MPS``. A real
aircraft passing close is not taken for it: it differs in velocity (a 10 m/s overtake
stands 6 standard errors of the 10-report mean away at the 91.227 minimum, NACv 1: 1.3
m/s per axis), and one report out of the gates starts the count again. Measured on
100 seeds of the simulator's 91.227-minimum reports (tests/test_traffic_own.py flies a
few): our own transponder is found after 10 s (95 % within 15 s, at worst 28 s); an
aircraft crawling *through* the ownship's position was taken for it in none of 100
passes at 7 m/s, 3 at 5 m/s and 44 at 3 m/s. One that flies in formation inside the
gates (some 175 m and 60 m: a near-midair-collision volume) is taken for it: that is
the limit of what ADS-B can tell apart, and it was avoided long before it got there.

While the run lasts, a track *every* report of which has flown with the ownship is held
out of the guardian's picture (``TrackTable.prune``): before it is recognised our own
transponder would otherwise be planned against ('no safe path', a best-effort climb),
and an aircraft never heard anywhere but inside the gates is already a near-midair
collision that no replan undoes. Its first report elsewhere makes it traffic for good.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sepassured.geo import local_offset
from sepassured.model.events import AltitudeType
from sepassured.model.tracks import OwnshipState, Track, TrafficConfig

REPORT_TIME_SLACK_S = 1.0 + 0.6
"""How much earlier than its stamp a report may show an aircraft: ``tslc`` counts whole
seconds, and 14 CFR 91.227(c) allows 0.6 s of uncompensated latency."""
OWN_LEAD_S = 0.5
"""How much later: the ownship's own position message is itself a little late."""
OWN_MATCH_SIGMAS = 3.5
"""Gates in report sigmas: 3.5 sigma per axis misses one good report in ~450 (a miss
only restarts the count)."""
OWN_REPORT_DV_MPS = 16.0
"""A single report's velocity may differ by 4 sigma of NACv 1 (4.09 m/s per axis)."""
OWN_MEAN_DV_MPS = 2.5
"""The run's mean velocity difference: NACv 1 noise averaged over 10 reports is 1.3 m/s
per axis, so our own transponder passes ~85 % of runs, a 7-m/s overtake ~never."""
OWN_SUSTAIN_S = 10.0
"""The match must hold this long (and for ``OWN_MIN_REPORTS``): ten seconds of ADS-B,
long enough for the velocity mean to tell 0 from 5-7 m/s at NACv 1."""
OWN_MIN_REPORTS = 10
"""Reports in the run (at 1 Hz, the ``OWN_SUSTAIN_S``)."""


@dataclass(slots=True)
class Streak:
    """A run of reports that matched the ownship (mutable; one per track)."""

    since_s: float | None = None
    reports: int = 0
    dv_n_sum: float = 0.0
    dv_e_sum: float = 0.0

    def reset(self) -> None:
        self.since_s, self.reports, self.dv_n_sum, self.dv_e_sum = None, 0, 0.0, 0.0

    def add(self, t_s: float, dv_n: float, dv_e: float) -> bool:
        """Count one matching report; True once the run is long and steady enough."""
        if self.since_s is None:
            self.since_s = t_s
        self.reports += 1
        self.dv_n_sum += dv_n
        self.dv_e_sum += dv_e
        mean_dv = math.hypot(self.dv_n_sum, self.dv_e_sum) / self.reports
        return (
            t_s - self.since_s >= OWN_SUSTAIN_S
            and self.reports >= OWN_MIN_REPORTS
            and mean_dv <= OWN_MEAN_DV_MPS
        )


def at_ownship(obs: Track, own: OwnshipState, cfg: TrafficConfig) -> bool:
    """Is ``obs`` where the ownship was (position only, within the time uncertainty)?"""
    v_n, v_e, v_d = own.velocity_ned_mps
    lo = obs.time_s - REPORT_TIME_SLACK_S - own.time_s
    hi = obs.time_s + OWN_LEAD_S - own.time_s
    d_n, d_e = local_offset(own.lat_deg, own.lon_deg, own.alt_msl_m, obs.lat_deg, obs.lon_deg)
    speed2 = v_n * v_n + v_e * v_e
    tau = (d_n * v_n + d_e * v_e) / speed2 if speed2 > 0 else lo
    tau = min(max(tau, lo), hi)  # the closest moment of the ownship's stretch
    if math.hypot(d_n - v_n * tau, d_e - v_e * tau) > OWN_MATCH_SIGMAS * cfg.position_sigma_h_m:
        return False
    sigma_v = cfg.position_sigma_v_m
    if obs.altitude_type != AltitudeType.GEOMETRIC:
        sigma_v = math.hypot(sigma_v, cfg.baro_sigma_m)
    dz = obs.alt_msl_m - own.alt_msl_m
    dz_lo, dz_hi = sorted((-v_d * lo, -v_d * hi))
    gap = max(dz_lo - dz, dz - dz_hi, 0.0)
    return gap <= OWN_MATCH_SIGMAS * sigma_v


def velocity_gap(obs: Track, own: OwnshipState) -> tuple[float, float] | None:
    """Report minus ownship horizontal velocity (north, east), or None when it is unknown
    or beyond ``OWN_REPORT_DV_MPS``."""
    if not obs.velocity_known:
        return None
    dv_n = obs.velocity_ned_mps[0] - own.velocity_ned_mps[0]
    dv_e = obs.velocity_ned_mps[1] - own.velocity_ned_mps[1]
    return (dv_n, dv_e) if math.hypot(dv_n, dv_e) <= OWN_REPORT_DV_MPS else None
