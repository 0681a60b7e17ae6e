"""The guardian: keep, replan, splice, restore or fall back. Pure: time is passed in.

The daemon (real clock) and the closed-loop simulator (virtual clock) call the same
:meth:`Guardian.tick` with the ownship state, the traffic, the index of the mission item
the autopilot is flying to and the wind; it answers with a :class:`Decision`.

Each tick:

1. **Check the flight ahead** (the paper's validity check): the mission on the autopilot
   from where the aircraft is, *as this autopilot flies it* (:mod:`sepassured.flightpath`:
   PX4 captures each waypoint's altitude at its climb/sink rate, ArduPlane slopes; leg
   ground speeds from the airspeeds in the wind), for ``horizon_m``, against every track
   predicted at constant velocity, with the independent continuous-time checker. Safe at
   every instant: keep it, upload nothing.
2. **Replan** otherwise: from where the aircraft will be when a new mission can take
   effect (``latency_allowance_s`` along the flight) to the *rejoin point* (the operator's
   waypoint being flown to, or the point ``horizon_m`` along the way to it), never below
   home + ``floor_agl`` (nor above ``ceiling_agl``), at the ground speed the cruise
   airspeed gives in the wind. The nodes, simplified to what a fixed-wing flies
   (:mod:`sepassured.splice`), are spliced into the operator's mission with the airspeed of
   each leg. The spliced mission is then flown in prediction, as the autopilot flies it,
   and checked again at 1x the minima; for an autopilot that captures altitudes its
   vertical legs are cut into pieces until that check passes (:mod:`sepassured.replan`).
3. **Restore**: while an avoidance is flown, once the operator's own route from here
   (direct to the rejoin waypoint, then on, as the autopilot will fly it) is clear over
   the horizon with ``RESTORE_MARGIN`` and the uncertainty buffers to spare, and has
   stayed clear for ``RESTORE_HOLD_S``, the operator's mission is uploaded again.
4. **Infeasible**: no candidate is safe. The least-bad path (a best effort) when that
   is predicted safer than what is flown, else keep whichever mission stays safe longest,
   alert, and take the configured fallback once per conflict.

Every tick also says how close each intruder of the encounter comes (its closest
approach over the look-ahead, on the flight ahead and on the operator's route): the
daemon's COLLISION messages. An intruder stays watched until it is past its closest
approach and clear, then is reported clear once.

Uploads are rate-limited (``min_upload_interval_s``); a mission identical to the one on
the autopilot is never uploaded again, and an "avoidance" identical to the operator's
mission is no avoidance. Unless ``act`` is true, a decision is advisory.
"""

from __future__ import annotations

import math
from dataclasses import replace

from sepassured import separation
from sepassured.airframe import Airframe
from sepassured.config import GuardianConfig
from sepassured.decision import Alert, Avoidance, Decision, Threat, TickStats, Traffic
from sepassured.flightpath import RoutePoint, route_ahead
from sepassured.geo import Geodetic, PathFrame
from sepassured.model.missions import Flavour, Mission
from sepassured.model.plan import Node, PlannerSettings, Separation
from sepassured.model.tracks import OwnshipState
from sepassured.replan import Now, Replanner, check, nominal, safer
from sepassured.threats import Watcher

RESTORE_MARGIN = 1.2
"""The operator's route must clear 1.2x the minima (plus the buffers) before it is
restored: hysteresis, so ADS-B noise near the boundary cannot flip the mission back."""
RESTORE_HOLD_S = 5.0
"""... and stay clear that long (five ADS-B reports): one lucky report is not enough."""
MIN_AIRSPEED_RATIO, MAX_AIRSPEED_RATIO = 0.7, 1.2
"""How far the airspeed an autopilot holds may be from the one commanded and still be
believed (beyond it: a bad airspeed sensor, not an airframe that cannot keep up)."""


class Guardian:
    """Decision logic over the operator's mission (see the module docstring)."""

    def __init__(
        self,
        *,
        config: GuardianConfig,
        separation_minima: Separation,
        planner: PlannerSettings,
        airframe: Airframe,
        flavour: Flavour = "ardupilot",
    ) -> None:
        self.config = config
        self.flavour: Flavour = flavour
        self.separation = separation_minima
        self.settings = planner
        self.airframe = airframe
        self.replanner = Replanner(config, separation_minima, planner, airframe, flavour)
        self.operator: Mission | None = None
        self.on_autopilot: Mission | None = None
        self._avoidance: Avoidance | None = None
        self._last_upload_s = -math.inf
        self._fallback_taken = False
        self._clear_since_s: float | None = None
        self._watcher = Watcher()
        self._made_current: int | None = None
        """The item the last upload made current (its first positional one)."""

    # ---------------------------------------------------------------- mission state
    def set_operator_mission(self, mission: Mission) -> None:
        """The operator's mission (downloaded, or restored from the state file), which the
        autopilot now holds; any avoidance is over."""
        self.operator = mission
        self.on_autopilot = mission
        self._end_avoidance()
        self._last_upload_s = -math.inf  # the autopilot's mission changed: act at once
        self._made_current = None

    def resume(self, operator: Mission, avoidance: Avoidance) -> None:
        """The autopilot flies ``avoidance``, one of ours (after a restart): carry on with
        it as if it had just been uploaded (no restore before the route is clear)."""
        self.operator = operator
        self.on_autopilot = avoidance.mission
        self._avoidance = avoidance
        self._clear_since_s = None

    @property
    def avoidance(self) -> Avoidance | None:
        """The avoidance on the autopilot, if any."""
        return self._avoidance

    @property
    def avoiding(self) -> bool:
        return self._avoidance is not None

    def operator_index(self, current: int | None) -> int:
        """The operator's item that the autopilot's item ``current`` leads to."""
        n_op = len(self.operator.items) if self.operator else 1
        if self._avoidance is None:
            index = 0 if current is None else current
        elif current is None:
            index = self._avoidance.rejoin_operator_index
        else:
            index = self._avoidance.operator_index(current)
        return min(max(index, 0), n_op - 1)

    def _end_avoidance(self) -> None:
        self._avoidance = None
        self._fallback_taken = False
        self._clear_since_s = None

    def confirm(self, decision: Decision, ok: bool, now_s: float) -> None:
        """The outcome of an upload the decision asked for. A failed or refused upload
        leaves the autopilot's previous mission: it is still believed, and retried later."""
        if decision.mission is None:
            return
        self._last_upload_s = now_s
        if not ok:
            return
        self.on_autopilot = decision.mission
        self._made_current = _positional_from(decision.mission, decision.current_index or 0)
        if decision.action == "restore":
            self._end_avoidance()
        elif decision.action == "upload":
            self._avoidance = decision.avoidance
            self._clear_since_s = None

    # ---------------------------------------------------------------- the tick
    def tick(
        self,
        now_s: float,
        ownship: OwnshipState | None,
        traffic: Traffic,
        current_index: int | None,
        *,
        act: bool = True,
        wind_en_mps: tuple[float, float] = (0.0, 0.0),
        airspeed_ratio: float = 1.0,
    ) -> Decision:
        """One decision; ``current_index`` is the neutral index the autopilot flies to;
        ``wind_en_mps`` the wind (east, north); ``airspeed_ratio`` the airspeed the
        autopilot holds over the one it is commanded."""
        ready = self._now(now_s, ownship, traffic, current_index, act, wind_en_mps, airspeed_ratio)
        if isinstance(ready, Decision):
            return ready
        n = ready
        flown, flown_nodes, ahead = self._flown(n)
        threats = tuple(
            Threat(intruder=x.intruder, start_s=x.start_s, end_s=x.end_s) for x in ahead.losses
        )
        conflicts = {t.intruder for t in threats}
        stats = TickStats(tracks=len(traffic), conflicts=len(conflicts), avoiding=self.avoiding)
        operator_nodes: tuple[Node, ...] | None = None
        if self._avoidance is not None:
            operator_nodes = self.replanner.nodes(n, self._operator_route(n))
        on_operator: set[str] = set()
        if operator_nodes is not None:
            losses = check(operator_nodes, n.intruders, self.separation).losses
            on_operator = {x.intruder for x in losses}
        watch = self._watcher.update(
            n.now_s, flown_nodes, n.intruders, self.separation, conflicts, on_operator
        )

        def finish(decision: Decision) -> Decision:
            return self._gate(
                replace(decision, threats=threats, advisory=n.advisory, watch=watch), now_s
            )

        if self._avoidance is not None and self.on_autopilot == self.operator:
            # the autopilot holds the operator's mission (an avoidance that changed
            # nothing, or what a download found): there is nothing to restore
            self._end_avoidance()
        if self._avoidance is not None and operator_nodes is not None:
            restore = self._restore_if_clear(n, operator_nodes, stats)
            if restore is not None:
                return finish(restore)
        if ahead.safe:
            return finish(Decision(action="keep", reason="route ahead is clear", stats=stats))
        first = min(threats, key=lambda t: t.start_s)
        alert = Alert(
            severity=4, text=f"DAA: conflict {first.intruder} in {first.start_s - now_s:.0f}s"
        )
        assert self.operator is not None
        # a conflict with a hypothesis only (a turn, a level-off, a change of vertical
        # rate): worth an upload only if a path clears every one; else keep flying
        hedge = any(i.hedged for i in n.intruders)
        hedge = hedge and check(flown_nodes, nominal(n.intruders), self.separation).safe
        attempt = self.replanner.replan(
            n,
            flown,
            flown_nodes,
            stats,
            self.operator,
            self.operator_index(n.current_index),
            self._avoidance,
            hedge_only=hedge,
        )
        if hedge and attempt.decision is None:
            reason = (
                "clear of the tracks flying straight on; no path clears their hypotheses"
                f" ({attempt.why})"
            )
            return finish(
                Decision(action="keep", reason=reason, stats=attempt.stats, plan=attempt.plan)
            )
        decision = attempt.decision or replace(
            self._infeasible(n, flown_nodes, attempt.stats, attempt.why), plan=attempt.plan
        )
        return finish(replace(decision, alerts=(alert, *decision.alerts)))

    def conflicts(
        self,
        now_s: float,
        ownship: OwnshipState | None,
        traffic: Traffic,
        current_index: int | None,
        *,
        wind_en_mps: tuple[float, float] = (0.0, 0.0),
        airspeed_ratio: float = 1.0,
        within_s: float = math.inf,
    ) -> frozenset[str]:
        """The intruders predicted to lose separation with the route being flown, starting
        within ``within_s`` from now: the check that opens :meth:`tick`, alone (no
        planning, no state change, about a millisecond), so a caller can tick at once when
        one appears that the last tick's ``threats`` did not hold, instead of waiting for
        the replan period."""
        ready = self._now(now_s, ownship, traffic, current_index, True, wind_en_mps, airspeed_ratio)
        if isinstance(ready, Decision):
            return frozenset()
        _, _, ahead = self._flown(ready)
        return frozenset(x.intruder for x in ahead.losses if x.start_s - now_s <= within_s)

    def shutdown(
        self,
        now_s: float,
        ownship: OwnshipState | None,
        traffic: Traffic,
        current_index: int | None,
        *,
        wind_en_mps: tuple[float, float] = (0.0, 0.0),
        airspeed_ratio: float = 1.0,
        unsure: bool = False,
    ) -> Decision:
        """What to leave on the autopilot when the daemon stops: the operator's mission if
        its route is clear (as a restore would need), else the avoidance, with an alert.
        ``unsure``: an upload was cut short, so the autopilot may hold an avoidance the
        guardian does not know of; the operator's mission goes back if its route is clear."""
        if self.operator is None or (self._avoidance is None and not unsure):
            return Decision(action="keep", reason="no avoidance on the autopilot")
        ready = self._now(now_s, ownship, traffic, current_index, True, wind_en_mps, airspeed_ratio)
        if not isinstance(ready, Decision):
            route = self.replanner.nodes(ready, self._operator_route(ready))
            if self._restore_clear(ready, route):
                return self._restore_decision(
                    "operator's route is clear: restored on exit", ready.current_index
                )
        return Decision(
            action="keep",
            reason="the operator's route is not clear: the avoidance stays on the autopilot",
            alerts=(Alert(severity=2, text="DAA: exiting, avoidance left in place"),),
        )

    # ---------------------------------------------------------------- pieces
    def _now(
        self,
        now_s: float,
        ownship: OwnshipState | None,
        traffic: Traffic,
        current_index: int | None,
        act: bool,
        wind_en_mps: tuple[float, float],
        airspeed_ratio: float,
    ) -> Now | Decision:
        if self.operator is None or self.on_autopilot is None:
            return Decision(action="idle", reason="no operator mission yet")
        if ownship is None:
            return Decision(action="idle", reason="no valid ownship state")
        if current_index is None or not 0 <= current_index < len(self.on_autopilot.items):
            return Decision(action="idle", reason=f"current mission item {current_index} unknown")
        here = Geodetic(ownship.lat_deg, ownship.lon_deg, ownship.alt_msl_m)
        frame = PathFrame.from_origin(here.lat_deg, here.lon_deg, here.alt_msl_m, 0.0)
        return Now(
            now_s=now_s,
            ownship=ownship,
            traffic=traffic,
            current_index=current_index,
            wind_en_mps=wind_en_mps,
            airspeed_ratio=min(max(airspeed_ratio, MIN_AIRSPEED_RATIO), MAX_AIRSPEED_RATIO),
            here=here,
            home_alt_m=ownship.home.alt_msl_m,
            frame=frame,
            intruders=traffic.intruders(frame, now_s, ownship, time_s=now_s),
            advisory=not act or self.config.advisory,
            fresh=self._made_current is not None and current_index == self._made_current,
        )

    def _flown(
        self, n: Now
    ) -> tuple[list[RoutePoint], tuple[Node, ...], separation.SeparationReport]:
        """The route being flown, as the autopilot flies it, and its check at 1x the minima."""
        assert self.on_autopilot is not None
        flown = route_ahead(
            n.here, self.on_autopilot, n.current_index, n.home_alt_m, self.airframe, self.flavour
        )
        flown_nodes = self.replanner.nodes(n, flown, fresh=n.fresh)
        report = separation.check(flown_nodes, n.intruders, self.separation, min_ratio=False)
        return flown, flown_nodes, report

    def _rejoin(self, current: int | None) -> int:
        """The operator's item the aircraft rejoins (flies to) on a restore."""
        if self._avoidance is not None:
            return self._avoidance.rejoin_operator_index
        return self.operator_index(current)

    def _operator_route(self, n: Now) -> list[RoutePoint]:
        assert self.operator is not None
        return route_ahead(
            n.here,
            self.operator,
            self._rejoin(n.current_index),
            n.home_alt_m,
            self.airframe,
            self.flavour,
        )

    def _restore_clear(self, n: Now, route: tuple[Node, ...]) -> bool:
        minima = self.replanner.minima(RESTORE_MARGIN, n.intruders)
        return check(route, n.intruders, minima).safe

    def _restore_if_clear(
        self, n: Now, route: tuple[Node, ...], stats: TickStats
    ) -> Decision | None:
        if not self._restore_clear(n, route):
            self._clear_since_s = None
            return None
        if self._clear_since_s is None:
            self._clear_since_s = n.now_s
        if n.now_s - self._clear_since_s < RESTORE_HOLD_S:
            return None
        return replace(self._restore_decision("operator's route is clear again"), stats=stats)

    def _restore_decision(self, reason: str, current: int | None = None) -> Decision:
        assert self.operator is not None
        return Decision(
            action="restore",
            reason=reason,
            mission=self.operator,
            current_index=self._rejoin(current),
        )

    def _infeasible(
        self, n: Now, flown_nodes: tuple[Node, ...], stats: TickStats, why: str
    ) -> Decision:
        """Keep the mission that stays safe longest; alert; the fallback once."""
        assert self.operator is not None
        alerts = [Alert(severity=2, text="DAA: no safe avoidance path")]
        likeliest = nominal(n.intruders)  # the least bad against the likeliest motions
        own = check(flown_nodes, likeliest, self.separation, True)
        choice: Decision | None = None
        if self._avoidance is not None:
            op = check(
                self.replanner.nodes(n, self._operator_route(n)), likeliest, self.separation, True
            )
            if safer(op, own):
                choice = self._restore_decision(
                    f"infeasible ({why}); the operator's mission stays safe longer"
                )
        fallback = self.config.fallback
        if choice is None and fallback != "none" and not self._fallback_taken:
            self._fallback_taken = True
            alerts.append(Alert(severity=1, text=f"DAA: fallback {fallback.upper()}"))
            choice = Decision(action="fallback", reason=f"infeasible: {why}", fallback=fallback)
        if choice is None:
            choice = Decision(
                action="keep",
                reason=f"infeasible: {why}; keeping the mission that stays safe longest",
            )
        return replace(choice, alerts=tuple(alerts), stats=stats)

    def _gate(self, decision: Decision, now_s: float) -> Decision:
        """Rate limit and never the same mission twice."""
        if decision.mission is None:
            return decision
        if decision.mission == self.on_autopilot:
            return replace(
                decision,
                action="keep",
                reason="identical mission already uploaded",
                mission=None,
                current_index=None,
            )
        wait = self.config.min_upload_interval_s - (now_s - self._last_upload_s)
        if wait > 0:
            return replace(
                decision,
                action="keep",
                mission=None,
                current_index=None,
                reason=f"{decision.reason}; upload rate-limited ({wait:.1f} s)",
            )
        return decision


def _positional_from(mission: Mission, index: int) -> int:
    """The first positional item at or after ``index`` (what MISSION_CURRENT shows once the
    autopilot has run the DO_ items before it)."""
    for k in range(index, len(mission.items)):
        if mission.items[k].has_position:
            return k
    return index
