"""The track table: reports admitted, associated with their aircraft's track (or a new
hypothesis of it), bounded by threat, expired. Mutating, but time is passed in.

See :mod:`sepassured.traffic` for the rules; this module holds their bookkeeping.
"""

from __future__ import annotations

import heapq
import logging
import math
from collections import Counter, deque
from dataclasses import dataclass, field, replace

from sepassured.geo import local_offset
from sepassured.model import Vec3
from sepassured.model.events import TrafficReport
from sepassured.model.tracks import OwnshipState, Track, TrafficAlert, TrafficConfig
from sepassured.traffic.colocation import REPORT_TIME_SLACK_S, Streak, at_ownship, velocity_gap
from sepassured.traffic.predict import TrafficPicture, position_at, threat_score, threat_scores
from sepassured.traffic.reports import DropReason, observe
from sepassured.traffic.turn import UNKNOWN, TurnEstimator, TurnRate

log = logging.getLogger("sepassured.traffic")

TSLC_QUANTUM_S = 1.0
"""``tslc`` is whole seconds, so a report's time is uncertain by up to one second."""
ASSOCIATION_SIGMAS = 6.0
"""A report within 6 sigma of a track's prediction is that track's aircraft (a good
report falls outside once in ~10^8); farther, it starts another hypothesis."""
MANOEUVRE_ACCEL_MPS2 = 2 * 9.80665
"""Horizontal acceleration allowed between reports: a 2 g (60-degree bank) turn."""
VELOCITY_GATE_FLOOR_MPS = 25.0
"""A report whose velocity differs from its track's last one by more than this (50 kt),
plus what a 2 g manoeuvre adds over the interval, is another aircraft: far beyond the
report noise (NACv 1: 5.8 m/s per axis between two reports), and what tells a spoofer
that reports its own motion from the aircraft it shadows at once."""
VERTICAL_ACCEL_MPS2 = 0.5 * 9.80665
"""Vertical acceleration allowed between reports: half a g of push-over or pull-up."""
MAX_PENDING_ALERTS = 16
"""Alerts kept until drained; the oldest give way (the counters keep the tally)."""
SPLIT_ALERT_INTERVAL_S = 1.0
"""At most one ICAO-split alert (and log line) a second, whatever a spoofer sends."""
OWN_TRANSPONDERS_KEPT = 4
"""Addresses remembered as our own transponder (an aircraft carries one or two)."""
HEAP_SLACK = 64
"""The lazy ranking heap is rebuilt once it holds this many more entries than twice the
tracks (superseded entries are skipped when popped; rebuilding bounds the memory)."""

Key = tuple[int, int]
"""(ICAO address, hypothesis number): one track."""


@dataclass(slots=True)
class _State:
    """Per-track bookkeeping that is not part of the track's value."""

    reported_velocity: Vec3
    rank: tuple[float, float]
    """(threat score, or inf without an ownship; minus the report time): larger gives way."""
    turn: TurnEstimator = field(default_factory=TurnEstimator)
    streak: Streak = field(default_factory=Streak)
    only_with_ownship: bool = True
    """Every report of the track so far has flown with the ownship (its streak was never
    broken): it is held out of the picture until it is either found to be our own
    transponder or seen anywhere else (see ``TrackTable.prune``)."""


@dataclass(slots=True)
class _Candidate:
    """A report held until a second one confirms it (see ``TrackTable._confirm``)."""

    track: Track
    rank: tuple[float, float]


class TrackTable:
    """Intruder tracks keyed by ICAO address and hypothesis (see :mod:`sepassured.traffic`)."""

    def __init__(self, config: TrafficConfig | None = None) -> None:
        self.config = config or TrafficConfig()
        self._tracks: dict[Key, Track] = {}
        self._state: dict[Key, _State] = {}
        self._branches: dict[int, list[int]] = {}
        self._candidates: dict[int, list[_Candidate]] = {}
        self._expiry: list[tuple[float, Key]] = []
        self._ranking: list[tuple[float, float, Key]] = []
        self._counters: Counter[str] = Counter()
        self._alerts: deque[TrafficAlert] = deque(maxlen=MAX_PENDING_ALERTS)
        self._own: dict[int, float] = {}
        self._split_alert_s = -math.inf

    # -- views -------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self._tracks)

    def get(self, icao_address: int) -> Track | None:
        """The first hypothesis of ``icao_address`` (the lowest number), if any."""
        branches = self._branches.get(icao_address)
        return self._tracks[(icao_address, min(branches))] if branches else None

    def hypotheses(self, icao_address: int) -> tuple[Track, ...]:
        """Every track of ``icao_address``, by hypothesis number."""
        return tuple(
            self._tracks[(icao_address, b)] for b in sorted(self._branches.get(icao_address, ()))
        )

    @property
    def tracks(self) -> tuple[Track, ...]:
        """Every track held (none expired or gated here: see :meth:`prune`), by id."""
        return tuple(self._tracks[k] for k in sorted(self._tracks))

    @property
    def counters(self) -> dict[str, int]:
        return dict(self._counters)

    @property
    def own_transponders(self) -> frozenset[int]:
        """ICAO addresses found flying with the ownship (our own ADS-B out)."""
        return frozenset(self._own)

    def drain_alerts(self) -> tuple[TrafficAlert, ...]:
        """The alerts raised since the last call, oldest first (for the ground station)."""
        out = tuple(self._alerts)
        self._alerts.clear()
        return out

    # -- admission ---------------------------------------------------------------------

    def update(
        self, report: TrafficReport, now_s: float, ownship: OwnshipState | None = None
    ) -> Track | DropReason:
        """Validate ``report`` (received at ``now_s``) and admit or merge it, or say why not."""
        cfg = self.config
        self.expire(now_s)
        obs = observe(report, now_s, cfg, self._counters)
        if isinstance(obs, DropReason):
            return self._drop(obs)
        if ownship is not None:
            gate = self._gate(obs.lat_deg, obs.lon_deg, obs.alt_msl_m, ownship)
            if gate is not None:
                return self._drop(gate)
            if obs.icao_address in self._own and at_ownship(obs, ownship, cfg):
                self._own[obs.icao_address] = obs.time_s
                key = self._associate(obs)
                if key is not None:  # built while the ownship was unknown
                    self._remove(key, DropReason.OWN_TRANSPONDER)
                return self._drop(DropReason.OWN_TRANSPONDER)
        key = self._associate(obs)
        if key is not None:
            old = self._tracks[key]
            if obs.time_s < old.time_s:
                return self._drop(DropReason.OUT_OF_ORDER)
            track = self._admit(key, obs, old, now_s, ownship)
        else:
            if obs.icao_address in self._branches:  # a jump: a track once confirmed
                made = self._confirm(obs, now_s, ownship)
            else:
                made = self._new_track(obs, now_s, ownship)
            if isinstance(made, DropReason):
                return self._drop(made)
            key, track = made
        self._counters["accepted"] += 1
        if ownship is not None and self._flies_with_ownship(key, obs, ownship):
            return DropReason.OWN_TRANSPONDER
        return track

    def _drop(self, reason: DropReason) -> DropReason:
        self._counters[reason.value] += 1
        return reason

    def _gate(self, lat: float, lon: float, alt: float, own: OwnshipState) -> DropReason | None:
        cfg = self.config
        if cfg.max_relative_alt_m is not None and abs(alt - own.alt_msl_m) > cfg.max_relative_alt_m:
            return DropReason.RELATIVE_ALTITUDE
        if cfg.max_range_m is not None:
            d_n, d_e = local_offset(own.lat_deg, own.lon_deg, own.alt_msl_m, lat, lon)
            if math.hypot(d_n, d_e) > cfg.max_range_m:
                return DropReason.OUT_OF_RANGE
        return None

    def _associate(self, obs: Track) -> Key | None:
        """The hypothesis of ``obs``'s address whose prediction it fits best, if any."""
        best: tuple[float, Key] | None = None
        for branch in self._branches.get(obs.icao_address, ()):
            key = (obs.icao_address, branch)
            miss = self._miss(self._tracks[key], self._state[key].reported_velocity, obs)
            if miss <= 1.0 and (best is None or miss < best[0]):
                best = (miss, key)
        return best[1] if best is not None else None

    def _miss(self, track: Track, reported_velocity: Vec3, obs: Track) -> float:
        """How far ``obs`` is from ``track``'s prediction, in units of the association
        gate (<= 1: it can be this track's aircraft). The prediction uses the last
        *reported* velocity (the smoothed one lags a manoeuvre); the gate holds two
        reports' position errors, the velocity error over the interval, a manoeuvre,
        and the report-time uncertainty along the velocity, and never exceeds what the
        maximum plausible speeds allow (the ``position_jump`` margins). Reported
        velocities must agree too (``VELOCITY_GATE_FLOOR_MPS``)."""
        cfg = self.config
        dt = obs.time_s - track.time_s
        adt = abs(dt)
        d_n, d_e = local_offset(
            track.lat_deg, track.lon_deg, track.alt_msl_m, obs.lat_deg, obs.lon_deg
        )
        plausible_h = cfg.max_speed_mps * (adt + TSLC_QUANTUM_S) + cfg.position_jump_margin_m
        plausible_v = (
            cfg.max_vertical_speed_mps * (adt + TSLC_QUANTUM_S) + cfg.vertical_jump_margin_m
        )
        v_n, v_e, v_d = reported_velocity
        k = ASSOCIATION_SIGMAS
        gate_h = plausible_h
        if track.velocity_known:
            d_n, d_e = d_n - v_n * dt, d_e - v_e * dt
            gate_h = min(
                plausible_h,
                k * math.sqrt(2.0) * cfg.position_sigma_h_m
                + k * cfg.velocity_sigma_h_mps * adt
                + 0.5 * MANOEUVRE_ACCEL_MPS2 * adt * adt
                + math.hypot(v_n, v_e) * REPORT_TIME_SLACK_S,
            )
        dz = obs.alt_msl_m - track.alt_msl_m
        gate_v = plausible_v
        if track.vertical_known:
            dz += v_d * dt
            sigma_z = cfg.position_sigma_v_m
            if obs.altitude_type != track.altitude_type:  # two sources: baro vs GNSS
                sigma_z = math.hypot(sigma_z, cfg.baro_sigma_m)
            gate_v = min(
                plausible_v,
                k * math.sqrt(2.0) * sigma_z
                + k * cfg.velocity_sigma_v_mps * adt
                + 0.5 * VERTICAL_ACCEL_MPS2 * adt * adt
                + abs(v_d) * REPORT_TIME_SLACK_S,
            )
        miss = max(math.hypot(d_n, d_e) / max(gate_h, 1e-9), abs(dz) / max(gate_v, 1e-9))
        if track.velocity_known and obs.velocity_known:
            o_n, o_e, _ = obs.velocity_ned_mps
            gate_dv = (
                max(VELOCITY_GATE_FLOOR_MPS, k * math.sqrt(2.0) * cfg.velocity_sigma_h_mps)
                + MANOEUVRE_ACCEL_MPS2 * adt
            )
            miss = max(miss, math.hypot(o_n - v_n, o_e - v_e) / gate_dv)
        return miss

    def _admit(
        self, key: Key, obs: Track, old: Track | None, now_s: float, own: OwnshipState | None
    ) -> Track:
        """Store the track ``obs`` makes of ``old`` (None: a new one) under ``key``."""
        cfg = self.config
        state = self._state.get(key)
        if state is None:
            state = self._state[key] = _State(
                reported_velocity=obs.velocity_ned_mps, rank=(math.inf, 0.0)
            )
        state.reported_velocity = obs.velocity_ned_mps
        velocity = obs.velocity_ned_mps
        if old is not None:
            velocity = self._smoothed(old, obs)
        if abs(velocity[2]) < cfg.level_deadband_mps:
            velocity = (velocity[0], velocity[1], 0.0)
        turn: TurnRate = UNKNOWN
        if obs.velocity_known:
            v_n, v_e, _ = obs.velocity_ned_mps
            turn = state.turn.update(obs.time_s, v_n, v_e, cfg.velocity_sigma_h_mps)
            if turn.turning and turn.heading_deg is not None:
                speed = math.hypot(velocity[0], velocity[1])
                course = math.radians(turn.heading_deg)
                velocity = (speed * math.cos(course), speed * math.sin(course), velocity[2])
        sources = obs.sources
        if old is not None:
            sources = old.sources
            if obs.sources[0] not in sources:
                sources = (*sources, obs.sources[0])
                self._counters["merged_source"] += 1
        track = replace(
            obs,
            velocity_ned_mps=velocity,
            first_seen_s=old.first_seen_s if old is not None else obs.time_s,
            reports=old.reports + 1 if old is not None else 1,
            sources=sources,
            branch=key[1],
            turn_rate_dps=turn.rate_dps,
            turn_rate_sigma_dps=turn.sigma_dps,
            turning=turn.turning,
        )
        self._tracks[key] = track
        if old is None:
            self._branches.setdefault(key[0], []).append(key[1])
        heapq.heappush(self._expiry, (track.time_s, key))
        score = threat_score(track, own, now_s, cfg) if own is not None else state.rank[0]
        self._set_rank(key, (score, -track.time_s))
        return track

    def _smoothed(self, old: Track, obs: Track) -> Vec3:
        """``TrafficConfig.velocity_smoothing_s`` applied, per part that both the track and
        the report know (a part newly known starts from the report)."""
        tau = self.config.velocity_smoothing_s
        dt = obs.time_s - old.time_s
        if tau <= 0 or dt <= 0:
            return obs.velocity_ned_mps
        a = min(1.0, dt / tau)
        o = old.velocity_ned_mps
        v_n, v_e, v_d = obs.velocity_ned_mps
        if obs.velocity_known and old.velocity_known:
            v_n, v_e = o[0] + a * (v_n - o[0]), o[1] + a * (v_e - o[1])
        if obs.vertical_known and old.vertical_known:
            v_d = o[2] + a * (v_d - o[2])
        return (v_n, v_e, v_d)

    def _confirm(
        self, obs: Track, now_s: float, own: OwnshipState | None
    ) -> tuple[Key, Track] | DropReason:
        """A report that fits none of its address's tracks: if it fits a report held
        before (a candidate), the two make a new hypothesis of the address; else it is
        held as a candidate itself (``position_jump``). One report alone is no aircraft
        (a receiver's bad decode, a stale copy); two that fit each other are one."""
        cfg = self.config
        icao = obs.icao_address
        pool = [
            c
            for c in self._candidates.get(icao, [])
            if 0.0 <= obs.time_s - c.track.time_s <= cfg.timeout_s
        ]
        fits = [(self._miss(c.track, c.track.velocity_ned_mps, obs), i) for i, c in enumerate(pool)]
        best = min(fits, default=(math.inf, -1))
        if best[0] <= 1.0:
            held = pool.pop(best[1])
            self._candidates[icao] = pool
            made = self._new_track(held.track, now_s, own)
            if isinstance(made, DropReason):
                return made
            key, first = made
            return key, self._admit(key, obs, first, now_s, own)
        rank = (math.inf, -obs.time_s)
        if own is not None:
            rank = (threat_score(obs, own, now_s, cfg), -obs.time_s)
        if len(pool) >= cfg.max_hypotheses:
            worst = max(range(len(pool)), key=lambda i: pool[i].rank)
            if rank >= pool[worst].rank:
                self._candidates[icao] = pool
                return DropReason.POSITION_JUMP
            pool.pop(worst)
        pool.append(_Candidate(track=obs, rank=rank))
        self._candidates[icao] = pool
        return DropReason.POSITION_JUMP

    def _new_track(
        self, obs: Track, now_s: float, own: OwnshipState | None
    ) -> tuple[Key, Track] | DropReason:
        """A new track (or hypothesis) for ``obs``, if there is room: a full table (or an
        address with ``max_hypotheses``) gives way only to a more threatening newcomer."""
        cfg = self.config
        icao = obs.icao_address
        branches = self._branches.get(icao, [])
        rank = (math.inf, -obs.time_s)
        if own is not None:
            rank = (threat_score(obs, own, now_s, cfg), -obs.time_s)
        if len(branches) >= cfg.max_hypotheses:
            worst = max(branches, key=lambda b: self._state[(icao, b)].rank)
            if rank >= self._state[(icao, worst)].rank:
                return DropReason.POSITION_JUMP
            self._remove((icao, worst), DropReason.EVICTED)
        elif len(self._tracks) >= cfg.max_tracks:
            victim = self._least_threatening()
            if victim is None or rank >= self._state[victim].rank:
                return DropReason.TABLE_FULL
            self._remove(victim, DropReason.EVICTED)
        branches = self._branches.get(icao, [])
        key = (icao, max(branches) + 1 if branches else 0)
        if branches:
            self._counters["new_hypothesis"] += 1
            if len(branches) == 1:
                self._split_alert(obs, self._tracks[(icao, branches[0])])
        else:
            self._counters["new_track"] += 1
        return key, self._admit(key, obs, None, now_s, own)

    def _split_alert(self, obs: Track, other: Track) -> None:
        if obs.time_s - self._split_alert_s < SPLIT_ALERT_INTERVAL_S:
            return
        self._split_alert_s = obs.time_s
        state = self._state[(other.icao_address, other.branch)]
        miss = self._miss(other, state.reported_velocity, obs)
        self._alerts.append(_split(obs, other, miss))

    def _flies_with_ownship(self, key: Key, obs: Track, own: OwnshipState) -> bool:
        """Count ``obs`` towards taking track ``key`` for our own transponder; True (and
        the track removed, an alert raised) when it has flown with us long enough."""
        streak = self._state[key].streak
        gap = velocity_gap(obs, own) if at_ownship(obs, own, self.config) else None
        if gap is None:
            streak.reset()
            self._state[key].only_with_ownship = False
            return False
        if not streak.add(obs.time_s, *gap):
            return False
        self._remove(key, DropReason.OWN_TRANSPONDER)
        icao = obs.icao_address
        if len(self._own) >= OWN_TRANSPONDERS_KEPT:
            del self._own[min(self._own, key=self._own.__getitem__)]
        self._own[icao] = obs.time_s
        self._alerts.append(_own_transponder(obs, streak.reports))
        return True

    # -- bookkeeping -------------------------------------------------------------------

    def _remove(self, key: Key, reason: DropReason) -> None:
        del self._tracks[key]
        del self._state[key]
        branches = self._branches[key[0]]
        branches.remove(key[1])
        if not branches:
            del self._branches[key[0]]
            self._candidates.pop(key[0], None)
        self._counters[reason.value] += 1

    def _set_rank(self, key: Key, rank: tuple[float, float]) -> None:
        self._state[key].rank = rank
        heapq.heappush(self._ranking, (-rank[0], -rank[1], key))
        if len(self._ranking) > 2 * len(self._state) + HEAP_SLACK:
            self._ranking = [(-st.rank[0], -st.rank[1], k) for k, st in self._state.items()]
            heapq.heapify(self._ranking)

    def _least_threatening(self) -> Key | None:
        """The track that gives way first (lazy heap: superseded entries are dropped)."""
        while self._ranking:
            neg_score, neg_age, key = self._ranking[0]
            state = self._state.get(key)
            if state is not None and state.rank == (-neg_score, -neg_age):
                return key
            heapq.heappop(self._ranking)
        return None

    # -- upkeep and output -------------------------------------------------------------

    def expire(self, now_s: float) -> int:
        """Drop tracks whose last report is older than the timeout; how many went."""
        limit = self.config.timeout_s
        gone = 0
        while self._expiry and now_s - self._expiry[0][0] > limit:
            t_s, key = heapq.heappop(self._expiry)
            track = self._tracks.get(key)
            if track is not None and track.time_s == t_s:
                self._remove(key, DropReason.TIMEOUT)
                gone += 1
        return gone

    def picture(self, now_s: float, ownship: OwnshipState | None = None) -> TrafficPicture:
        """:meth:`prune`, and the live tracks as an immutable :class:`TrafficPicture` (with
        this table's settings): what the daemon hands the guardian each tick."""
        return TrafficPicture(tracks=self.prune(now_s, ownship), config=self.config)

    def prune(self, now_s: float, ownship: OwnshipState | None = None) -> tuple[Track, ...]:
        """The live tracks at ``now_s`` (expired ones removed and counted), most
        threatening first with ``ownship`` (tracks that have left its range gates are
        removed and counted, and every track is ranked afresh), else by id. What the
        guardian is handed each tick."""
        self.expire(now_s)
        if ownship is None:
            return self.tracks
        for key, track in list(self._tracks.items()):
            lat, lon, alt = position_at(track, now_s)
            gate = self._gate(lat, lon, alt, ownship)
            if gate is not None:
                self._remove(key, gate)
        keys = sorted(self._tracks)
        tracks = [self._tracks[k] for k in keys]
        scores = threat_scores(tracks, ownship, now_s, self.config)
        for key, track, score in zip(keys, tracks, scores, strict=True):
            self._state[key].rank = (float(score), -track.time_s)
        self._ranking = [(-st.rank[0], -st.rank[1], k) for k, st in self._state.items()]
        heapq.heapify(self._ranking)
        order = sorted(range(len(keys)), key=lambda i: (scores[i], keys[i]))
        return tuple(tracks[i] for i in order if not self._with_ownship_so_far(keys[i]))

    def _with_ownship_so_far(self, key: Key) -> bool:
        """A track heard only ever where the ownship is, flying with it: our own
        transponder until the co-location check (``OWN_SUSTAIN_S``) says so, or a
        report elsewhere says otherwise. It is not handed to the guardian meanwhile:
        a plan against it is a plan against ourselves ('no safe path', a best effort),
        and an aircraft that was never anywhere but inside those gates (some 175 m and
        60 m) is already a near-midair collision that no replan can undo."""
        state = self._state[key]
        return state.only_with_ownship and state.streak.reports > 0


def _split(obs: Track, other: Track, miss: float) -> TrafficAlert:
    """The alert (and log line, with what a reader needs to judge it) of an address
    reported in two places: ``obs`` confirmed far from its track ``other``."""
    ident = f"{obs.icao_address:06X}"
    d_n, d_e = local_offset(other.lat_deg, other.lon_deg, other.alt_msl_m, obs.lat_deg, obs.lon_deg)
    log.warning(
        "traffic %s is reported in two places at once (a spoofer, or two aircraft with one "
        "address): both are kept as tracks and avoided (a report %.0f m and %.0f m in height "
        "from its track's last one, %.1f s later, %.1f times the gate; from system %d, the "
        "track's from %s)",
        ident,
        math.hypot(d_n, d_e),
        obs.alt_msl_m - other.alt_msl_m,
        obs.time_s - other.time_s,
        miss,
        obs.sources[0],
        ",".join(str(sid) for sid in other.sources),
    )
    return TrafficAlert(
        kind="icao_split",
        icao_address=obs.icao_address,
        time_s=obs.time_s,
        severity=4,
        text=f"DAA: {ident} in 2 places, avoiding both",
    )


def _own_transponder(obs: Track, reports: int) -> TrafficAlert:
    """The alert (and the one log line) of a track taken for our own transponder."""
    ident = f"{obs.icao_address:06X}"
    log.warning(
        "traffic %s flies with the ownship (same position and velocity for %d reports): "
        "taken for our own ADS-B out and ignored; set traffic.own_icao to %s",
        ident,
        reports,
        ident,
    )
    return TrafficAlert(
        kind="own_transponder",
        icao_address=obs.icao_address,
        time_s=obs.time_s,
        severity=4,
        text=f"DAA: {ident} flies with us: own ADS-B? ignored",
    )
