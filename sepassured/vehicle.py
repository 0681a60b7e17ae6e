"""The autopilot as its telemetry shows it: the ownship state, armed and mode, its flavour,
its wind, and whether it has just restarted. Pure: time is passed in.

The daemon hands every autopilot event to :meth:`Vehicle.update`, which says what changed
that the daemon must act on: ``armed`` (an arming edge: the operator's mission may be
new) and ``restarted`` (the autopilot's boot time went back: its mission must be read
again, whatever the daemon last uploaded).
"""

from __future__ import annotations

import logging
import math
from typing import Literal

from sepassured.airframe import THRUST_LIMITED_RATIO
from sepassured.mavlink.modes import flavour_of, in_mission_mode, mode_name
from sepassured.model.events import (
    GlobalPosition,
    GnssFix,
    Heartbeat,
    HomePosition,
    MavEvent,
    VfrHud,
    WindEstimate,
)
from sepassured.model.missions import Flavour
from sepassured.model.tracks import OwnshipConfig
from sepassured.ownship import OwnshipTracker
from sepassured.wind import WindTracker

log = logging.getLogger("sepassured.daemon")

AIRSPEED_SMOOTHING_S = 10.0
"""Time constant of the airspeed the autopilot holds (VFR_HUD): gusts and turns average
out."""
AIRSPEED_STALE_S = 5.0
"""VFR_HUD comes at 1-4 Hz; older than this, the airspeed is not known."""
SPEED_SETTLE_S = 20.0
"""An airspeed command takes the aircraft ~10 s to follow (1 m/s^2 for a few m/s, then
the smoothing): only then does the airspeed held say how well it holds its commands."""
START_SETTLE_S = 2.0
"""A daemon started while the autopilot flies its mission finds a command that has stood
for as long as the aircraft has flown it: the airspeed held counts once it has been
measured this long, not ``SPEED_SETTLE_S`` after the start (PX4 SIH, a conflict 2 s after
the start: planned at FW_AIRSPD_TRIM 15 m/s while the plane, at full throttle, held 13.7,
and 274 m behind its node times 150 s later)."""
REBOOT_BACKSTEP_S = 2.0
"""The autopilot's boot time going back by more than this: it restarted."""

Change = Literal["armed", "restarted"]


class Vehicle:
    """What the daemon knows of the autopilot from its telemetry (module docstring)."""

    def __init__(self, config: OwnshipConfig, *, system_id: int | None) -> None:
        self.ownship = OwnshipTracker(config, system_id=system_id)
        self.wind = WindTracker()
        self.heartbeat: Heartbeat | None = None
        self.heard_flavour: Flavour | None = None
        """The flavour of the first autopilot HEARTBEAT (None: none heard yet)."""
        self.flavour: Flavour | None = None
        """The flavour the daemon settled on (the mission adapter's)."""
        self.armed = False
        self.mission_mode = False
        self._boot_ms: int | None = None
        self._airspeed: tuple[float, float] | None = None  # (smoothed m/s, time)
        self._commanded: tuple[float, float] | None = None  # (airspeed commanded, since)
        self._airspeed_since_s = 0.0  # the airspeed measured without a gap since then
        self._first_airspeed_s: float | None = None  # the first airspeed ever measured
        self._ceiling_mps: float | None = None  # the airspeed held at its thrust limit
        self._wind_source = "none"  # the wind estimate it was measured against
        self._at_start = True  # no mission-mode change seen yet: the command in force stood

    @property
    def heard(self) -> bool:
        return self.heartbeat is not None

    def mode_name(self) -> str | None:
        if self.heartbeat is None or self.flavour is None:
            return None
        return mode_name(self.heartbeat, self.flavour)

    def lost(self) -> None:
        """The telemetry link went quiet: nothing it said before counts."""
        self.armed = False
        self.mission_mode = False

    def update(self, event: MavEvent, now_s: float) -> Change | None:
        """One autopilot event; what changed that the daemon must act on, if anything."""
        if isinstance(event, GlobalPosition):
            self.ownship.update(event, now_s)
            boot, self._boot_ms = self._boot_ms, event.time_boot_ms
            if boot is not None and event.time_boot_ms < boot - REBOOT_BACKSTEP_S * 1000:
                log.warning("the autopilot restarted (boot time %d ms, was %d ms)",
                            event.time_boot_ms, boot)  # fmt: skip
                return "restarted"
        elif isinstance(event, GnssFix | HomePosition):
            self.ownship.update(event, now_s)
        elif isinstance(event, Heartbeat):
            return self._heartbeat(event, now_s)
        elif isinstance(event, WindEstimate):
            self.wind.on_estimate(event, now_s)
        elif isinstance(event, VfrHud):
            own = self.ownship.snapshot(now_s).state
            through_air = event.airspeed_mps
            if own is not None:
                self.wind.on_airspeed(event, own.heading_deg, own.velocity_ned_mps, now_s)
                (wind_e, wind_n), source = self.wind.estimate(now_s)
                if source != self._wind_source:  # measured against another wind: void
                    self._wind_source, self._airspeed = source, None
                north, east, _down = own.velocity_ned_mps
                through_air = math.hypot(east - wind_e, north - wind_n)
            self._smooth_airspeed(through_air, now_s)
        return None

    def _smooth_airspeed(self, airspeed_mps: float, now_s: float) -> None:
        if not math.isfinite(airspeed_mps):
            return
        old = self._airspeed
        if self._first_airspeed_s is None:
            self._first_airspeed_s = now_s
        if old is None or now_s - old[1] > AIRSPEED_STALE_S:
            self._airspeed = (airspeed_mps, now_s)
            self._airspeed_since_s = now_s
            return
        dt = now_s - old[1]  # a running mean at first, then the time constant
        a = min(1.0, dt / min(AIRSPEED_SMOOTHING_S, now_s - self._airspeed_since_s + dt))
        self._airspeed = (old[0] + a * (airspeed_mps - old[0]), now_s)

    def airspeed_mps(self, now_s: float) -> float | None:
        """The airspeed the aircraft holds, smoothed, as the node times use it: its ground
        velocity less the wind estimate, at each VFR_HUD (VFR_HUD's own airspeed without
        a ground velocity). Not VFR_HUD's: ArduPlane SITL reports 22.0 m/s, an equivalent
        airspeed, while it flies 23.5 over the ground in still air and WIND says 0.9 of
        it is wind; node times at 22 + 0.9 m/s were 97 m behind after 117 s. None: not
        known."""
        if self._airspeed is None or now_s - self._airspeed[1] > AIRSPEED_STALE_S:
            return None
        return self._airspeed[0]

    def airspeed_ratio(self, commanded_mps: float | None, now_s: float) -> float:
        """The airspeed the autopilot holds over ``commanded_mps``, the one its mission
        commands (a SITL plane that cannot reach its trim), once the command has stood
        ``SPEED_SETTLE_S`` in the mission mode (the first, found in force at the start in
        the mission mode, once the airspeed has been measured ``START_SETTLE_S``); before
        that 1, or for an aircraft seen at its thrust limit its ceiling over a faster
        command (:meth:`_unsettled`)."""
        if commanded_mps is None or not self.mission_mode:
            if self.heartbeat is not None and not self.mission_mode:
                self._at_start = False  # its next entry into the mission mode is a change
            self._commanded = None
            return 1.0
        if self._commanded is None or self._commanded[0] != commanded_mps:
            since = now_s - SPEED_SETTLE_S if self._at_start else now_s
            self._commanded = (commanded_mps, since)
            self._at_start = False
        measured = self.airspeed_mps(now_s)
        # settled once the command has stood and the airspeed has been measured that long
        # at all: a mean started again on a new wind source (PX4's first WIND_COV, a
        # second in) is already closer than 1 (PX4's SIH plane holds 0.91 of its trim)
        first = self._first_airspeed_s
        if (
            measured is None
            or now_s - self._commanded[1] < SPEED_SETTLE_S
            or first is None
            or now_s - first < START_SETTLE_S
        ):
            return self._unsettled(commanded_mps)
        ratio = measured / commanded_mps
        if ratio < THRUST_LIMITED_RATIO:
            self._ceiling_mps = measured
        elif self._ceiling_mps is not None and measured > self._ceiling_mps:
            self._ceiling_mps = None  # it holds more than that now: no ceiling known
        return ratio

    def _unsettled(self, commanded_mps: float) -> float:
        """Before a command has stood: 1, unless the aircraft was seen at its thrust
        limit; then a faster command is held at that ceiling (PX4 SIH told 16-19.5 m/s in
        an avoidance holds 13.7, and node times at 1 were hundreds of metres ahead)."""
        if self._ceiling_mps is not None and commanded_mps > self._ceiling_mps:
            return self._ceiling_mps / commanded_mps
        return 1.0

    def _heartbeat(self, hb: Heartbeat, now_s: float) -> Change | None:
        self.ownship.update(hb, now_s)
        if not hb.is_autopilot:
            return None
        if self.heartbeat is None:
            self.heard_flavour = flavour_of(hb)
        self.heartbeat = hb
        flavour = self.flavour or flavour_of(hb)
        mission_mode = flavour is not None and in_mission_mode(hb, flavour)
        change: Change | None = None
        if hb.armed and not self.armed:
            log.info("autopilot armed")
            change = "armed"
        elif self.armed and not hb.armed:
            log.info("autopilot disarmed")
        if mission_mode != self.mission_mode and flavour is not None:
            log.info("autopilot mode %s (%s)", mode_name(hb, flavour),
                     "mission mode" if mission_mode else "not the mission mode")  # fmt: skip
        self.armed = hb.armed
        self.mission_mode = mission_mode
        return change
