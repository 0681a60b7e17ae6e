"""Tracks as the planner sees them: dead reckoning, uncertainty, threat ranking. Pure:
functions of immutable :class:`~sepassured.model.tracks.Track` values, the settings and
the time; nothing here changes a table.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sepassured.geo import PathFrame, displace, local_offset
from sepassured.model import frozen
from sepassured.model.events import AltitudeType
from sepassured.model.plan import IntruderState
from sepassured.model.tracks import OwnshipState, Track, TrafficConfig
from sepassured.traffic.hypotheses import predict

NOMINAL_REPORT_INTERVAL_S = 1.0
"""ADS-B position/velocity reports arrive about once a second."""
SMOOTHING_SETTLE_REPORTS = 10
"""Reports a track needs before its smoothed velocity earns the smaller sigma."""
_THREAT_SAMPLES = 25
"""Time samples over the threat horizon when ranking tracks (5 s apart for 120 s)."""
_DEFAULT_H_SCALE_M = 5 * 1852.0
"""Horizontal scale of the threat score when no range gate is set (5 NM)."""
_DEFAULT_V_SCALE_M = 1_000 * 0.3048
"""Vertical scale of the threat score when no altitude gate is set (1,000 ft)."""
LEVEL_OFF_BAND_M = 1_500 * 0.3048
"""Level-offs are drawn one by one within 1,500 ft of the ownship's altitude (its own
climb or descent plus the vertical minimum); one more beyond covers the passage."""
TURN_SIGMA_K = 2.0
"""The ``envelope`` turn prediction tightens the measured turn by two sigmas."""


def position_at(track: Track, now_s: float) -> tuple[float, float, float]:
    """The track dead-reckoned to ``now_s``: (lat, lon, alt MSL)."""
    dt = now_s - track.time_s
    v_n, v_e, v_d = track.velocity_ned_mps
    return displace(track.lat_deg, track.lon_deg, track.alt_msl_m, v_n * dt, v_e * dt, -v_d * dt)


def smoothing_factor(cfg: TrafficConfig, track: Track) -> float:
    """How much the velocity smoothing shrinks a steady track's velocity error: an
    exponential filter with gain ``a`` leaves ``sqrt(a / (2 - a))`` of white noise."""
    tau = cfg.velocity_smoothing_s
    if tau <= 0 or track.reports < SMOOTHING_SETTLE_REPORTS:
        return 1.0
    a = min(1.0, NOMINAL_REPORT_INTERVAL_S / tau)
    return math.sqrt(a / (2.0 - a))


def intruder_state(
    track: Track, frame: PathFrame, config: TrafficConfig, now_s: float, *, time_s: float = 0.0
) -> IntruderState:
    """``track`` dead-reckoned to ``now_s`` in ``frame``, valid at planner time ``time_s``,
    with its uncertainty (a track without velocity: the conservative model) and the
    hypotheses of its motion the configuration asks for (:func:`hypotheses`)."""
    return _states((track,), frame, config, now_s, time_s)[0]


def intruders(
    tracks: Sequence[Track],
    frame: PathFrame,
    config: TrafficConfig,
    now_s: float,
    ownship: OwnshipState | None = None,
    *,
    time_s: float = 0.0,
) -> tuple[IntruderState, ...]:
    """The planner's intruders: at most ``config.max_planner_intruders`` of ``tracks``,
    the most threatening first (with ``ownship``; without, in the order given, as
    :meth:`~sepassured.traffic.TrackTable.prune` returns them), each as
    :func:`intruder_state` makes it (all frame conversions in one array call)."""
    ranked = rank(tracks, ownship, now_s, config) if ownship is not None else tuple(tracks)
    own_alt = ownship.alt_msl_m if ownship is not None else None
    return _states(ranked[: config.max_planner_intruders], frame, config, now_s, time_s, own_alt)


def hypotheses(
    state: IntruderState, track: Track, cfg: TrafficConfig, own_alt_m: float | None = None
) -> IntruderState:
    """``state`` (dead-reckoned ``track``) with the hypotheses of its motion ``cfg`` asks
    for: a measurably turning track's arcs (``turn_prediction``), a climbing or descending
    track's level-offs (``level_off_prediction``, within ``LEVEL_OFF_BAND_M`` of
    ``own_alt_m`` when given) and its fan of vertical-rate changes
    (``vertical_rate_change_mps``); the likeliest first (straight on, or in ``arc`` mode the
    measured turn). A track without velocity keeps the conservative model."""
    if not track.velocity_known:
        return state
    turning = track.turning and cfg.turn_prediction != "straight"
    # the table calls a rate under level_deadband level (0): only a climbing or
    # descending track is doubted to change it (a level one is believed to stay level)
    climbing = track.vertical_known and track.velocity_ned_mps[2] != 0.0
    band = None
    if own_alt_m is not None:
        band = (own_alt_m - LEVEL_OFF_BAND_M, own_alt_m + LEVEL_OFF_BAND_M)
    return predict(
        state,
        track.turn_rate_dps if turning else 0.0,
        cfg.prediction_horizon_s,
        turn_rate_sigma_dps=track.turn_rate_sigma_dps if turning else 0.0,
        sigma_k=TURN_SIGMA_K,
        mode="arc" if cfg.turn_prediction == "arc" else "envelope",
        level_off=cfg.level_off_prediction and track.vertical_known,
        altitude_band_m=band,
        rate_change_mps=cfg.vertical_rate_change_mps if climbing else 0.0,
    )


def _states(
    tracks: Sequence[Track],
    frame: PathFrame,
    cfg: TrafficConfig,
    now_s: float,
    time_s: float,
    own_alt_m: float | None = None,
) -> tuple[IntruderState, ...]:
    if not tracks:
        return ()
    lat, lon, alt = np.array([position_at(tr, now_s) for tr in tracks]).T
    vel = np.array([tr.velocity_ned_mps for tr in tracks])
    xs, ys, zs = frame.to_path(lat, lon, alt)
    vxs, vys, vzs = frame.velocity_to_path(lat, lon, vel[:, 0], vel[:, 1], -vel[:, 2])
    out = []
    for i, track in enumerate(tracks):
        age = max(now_s - track.time_s, 0.0)
        smooth = smoothing_factor(cfg, track)
        vx, vy = float(vxs[i]), float(vys[i])
        if track.velocity_known:
            vel_h = cfg.velocity_sigma_h_mps * smooth
        else:
            vel_h = cfg.unknown_speed_mps
            vx = vy = 0.0
        vel_v = cfg.unknown_vertical_speed_mps
        if track.vertical_known:
            vel_v = cfg.velocity_sigma_v_mps * smooth
        pos_v = cfg.position_sigma_v_m
        if track.altitude_type != AltitudeType.GEOMETRIC:
            pos_v += cfg.baro_sigma_m
        state = IntruderState(
            id=track.id,
            position_m=(float(xs[i]), float(ys[i]), float(zs[i])),
            velocity_mps=(vx, vy, float(vzs[i])),
            time_s=time_s,
            pos_sigma_h_m=cfg.position_sigma_h_m + vel_h * age,
            pos_sigma_v_m=pos_v + vel_v * age,
            vel_sigma_h_mps=vel_h,
            vel_sigma_v_mps=vel_v,
        )
        out.append(hypotheses(state, track, cfg, own_alt_m))
    return tuple(out)


@frozen
class TrafficPicture:
    """The live tracks at one instant with the settings that predict them: immutable, so
    a worker thread may read it while the table goes on (what the guardian is handed:
    :meth:`sepassured.traffic.TrackTable.picture`; it is the guardian's ``Traffic``)."""

    tracks: tuple[Track, ...]
    """Most threatening first (when pruned with an ownship), else by id."""
    config: TrafficConfig

    def __len__(self) -> int:
        return len(self.tracks)

    def intruders(
        self,
        frame: PathFrame,
        now_s: float,
        ownship: OwnshipState | None = None,
        *,
        time_s: float = 0.0,
    ) -> tuple[IntruderState, ...]:
        """:func:`intruders` of these tracks."""
        return intruders(self.tracks, frame, self.config, now_s, ownship, time_s=time_s)


def rank(
    tracks: Sequence[Track], ownship: OwnshipState, now_s: float, config: TrafficConfig
) -> tuple[Track, ...]:
    """``tracks`` most threatening first (ties by id)."""
    scores = threat_scores(tracks, ownship, now_s, config)
    order = sorted(
        range(len(tracks)), key=lambda i: (scores[i], tracks[i].icao_address, tracks[i].branch)
    )
    return tuple(tracks[i] for i in order)


def threat_score(track: Track, ownship: OwnshipState, now_s: float, config: TrafficConfig) -> float:
    """Smallest normalised separation ``max(dh / H, dv / V)`` over the threat horizon,
    both aircraft flying straight on (unknown velocities: as if standing). Lower is more
    threatening; ``H``, ``V`` are the range gates (or 5 NM / 1,000 ft without gates).

    In plain floats (a report costs ~25 us this way, a third of the NumPy way), on the
    same samples as :func:`threat_scores`."""
    h_scale = config.max_range_m or _DEFAULT_H_SCALE_M
    v_scale = config.max_relative_alt_m or _DEFAULT_V_SCALE_M
    d_n, d_e = local_offset(
        ownship.lat_deg, ownship.lon_deg, ownship.alt_msl_m, track.lat_deg, track.lon_deg
    )
    dz = track.alt_msl_m - ownship.alt_msl_m
    tn, te, td = track.velocity_ned_mps
    on, oe, od = ownship.velocity_ned_mps
    age = max(now_s - track.time_s, 0.0)
    own_age = max(now_s - ownship.time_s, 0.0)
    step = config.threat_horizon_s / (_THREAT_SAMPLES - 1)
    best = math.inf
    for i in range(_THREAT_SAMPLES):
        ahead = i * step
        t, own_t = ahead + age, ahead + own_age
        h = math.hypot(d_e + te * t - oe * own_t, d_n + tn * t - on * own_t)
        best = min(best, max(h / h_scale, abs(dz - td * t + od * own_t) / v_scale))
    return best


def threat_scores(
    tracks: Sequence[Track], ownship: OwnshipState, now_s: float, config: TrafficConfig
) -> np.ndarray:
    """:func:`threat_score` of every track at once (one array, in the order given)."""
    return scores_of(
        np.array([tr.lat_deg for tr in tracks]),
        np.array([tr.lon_deg for tr in tracks]),
        np.array([tr.alt_msl_m for tr in tracks]),
        np.array([tr.time_s for tr in tracks]),
        np.array([tr.velocity_ned_mps for tr in tracks]).reshape(len(tracks), 3),
        ownship,
        now_s,
        config,
    )


def scores_of(
    lat_deg: np.ndarray,
    lon_deg: np.ndarray,
    alt_msl_m: np.ndarray,
    time_s: np.ndarray,
    velocity_ned_mps: np.ndarray,
    ownship: OwnshipState,
    now_s: float,
    config: TrafficConfig,
) -> np.ndarray:
    """:func:`threat_score` of aircraft given as arrays (``velocity_ned_mps`` n x 3)."""
    if len(lat_deg) == 0:
        return np.zeros(0)
    h_scale = config.max_range_m or _DEFAULT_H_SCALE_M
    v_scale = config.max_relative_alt_m or _DEFAULT_V_SCALE_M
    d_n, d_e = local_offset(ownship.lat_deg, ownship.lon_deg, ownship.alt_msl_m, lat_deg, lon_deg)
    dz = alt_msl_m - ownship.alt_msl_m
    vel = velocity_ned_mps
    age = np.maximum(now_s - time_s, 0.0)
    ahead = np.linspace(0.0, config.threat_horizon_s, _THREAT_SAMPLES)
    t = ahead[None, :] + age[:, None]
    own_t = ahead + max(now_s - ownship.time_s, 0.0)
    on, oe, od = ownship.velocity_ned_mps
    rel_e = d_e[:, None] + vel[:, 1:2] * t - oe * own_t
    rel_n = d_n[:, None] + vel[:, 0:1] * t - on * own_t
    rel_z = dz[:, None] - vel[:, 2:3] * t + od * own_t
    score = np.maximum(np.hypot(rel_e, rel_n) / h_scale, np.abs(rel_z) / v_scale)
    out: np.ndarray = np.min(score, axis=1)
    return out
