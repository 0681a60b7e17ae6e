"""How an autopilot flies what the daemon uploads, measured on SITL without the daemon:
``sepassured sitl-eval --probe``.

The ground station flies the operator's mission to its leg (as the evaluation does),
then, one step at a time, does what the daemon may do and records what the aircraft
does (each step's MAVLink in the recording, its window in ``probe_steps``):

1. ``baseline``: nothing; the airspeed the autopilot flies by default;
2. DO_CHANGE_SPEED as a **command** (COMMAND_LONG), each followed by -2 ("return to
   default"): airspeed (type 0) cruise - 4; ground speed (type 1) cruise - 4, *below*
   what it flies (a minimum ground speed changes nothing, a cruise speed slows it down).
   Slower, not faster: PX4's SIH plane cannot even reach its FW_AIRSPD_TRIM;
3. **mission uploads**, the first item flagged ``current``: which item the autopilot
   flies after the upload (the ``current`` flag or its old index; then
   MISSION_SET_CURRENT), MISSION_CURRENT's ``mission_id`` against the MISSION_ACK's
   ``opaque_id``; the altitude profile of a first leg (from where the aircraft is) that
   climbs ``CLIMB_M`` over ``CLIMB_LEG_M``, and of a second leg (from a waypoint) that
   descends as much after a DO_CHANGE_SPEED airspeed item: a slope along the leg, or
   the next altitude captured at the climb or sink limit;
4. uploads starting with a DO_CHANGE_SPEED -2 item, a type 1 item (cruise - 4), -2.

:func:`probe_report` (pure) turns the recording into the observations.
"""

from __future__ import annotations

import asyncio
import time
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from sepassured.airframe import AirframeConfig, airframe_for
from sepassured.errors import SitlError
from sepassured.geo import PathFrame
from sepassured.model.missions import (
    SPEED_TYPE_AIRSPEED,
    SPEED_TYPE_GROUND_SPEED,
    MavCmd,
    MavFrame,
    Mission,
    MissionItem,
    change_speed_item,
    neutral_index,
    wire_seq,
)
from sepassured.sitleval.harness import Harness
from sepassured.sitleval.recording import Recording

STEP_S = 30.0
"""How long each speed step is watched (TECS settles a new airspeed in 10-20 s)."""
SETTLED_S = 10.0
"""The last this many seconds of a step are its settled value."""
AHEAD_M = 700.0
"""The first waypoint of the probe missions, this far ahead of the aircraft."""
CLIMB_LEG_M = 2_000.0
"""The climbing leg: this long ..."""
CLIMB_M = 60.0
"""... and this much higher at its end."""
SPEED_DELTA_MPS = 4.0
"""Speed steps: cruise plus or minus this."""
CURRENT_WATCH_S = 3.0
"""After an upload, how long to watch MISSION_CURRENT before MISSION_SET_CURRENT."""
CLIMB_TIMEOUT_S = 400.0
"""Flying the probe mission's two legs (PX4's SIH plane: 13 m/s)."""


class Probe(Harness):
    """The probe run (module docstring); ``run`` returns its recording."""

    async def _on_the_leg(self) -> None:
        await self._probe()

    def _step(self, name: str, start: float, **what: Any) -> None:
        self.probe_steps.append({"step": name, "from": start, "to": time.monotonic(), **what})
        self.say(f"{time.monotonic() - self.loop_t0:7.1f} s  probe: {name}")

    async def _wait(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self._check_alive()
            await asyncio.sleep(0.5)

    async def _command_speed(self, name: str, kind: int, speed: float) -> None:
        t = time.monotonic()
        result = await self.gcs.command(mav.MAV_CMD_DO_CHANGE_SPEED, (float(kind), speed, -1.0))
        await self._wait(STEP_S)
        self._step(name, t, speed_type=kind, speed_mps=speed, result=result, sent="command")

    async def _upload(self, name: str, items: list[MissionItem], **what: Any) -> dict[str, Any]:
        """Upload ``items`` (neutral, the first flagged current), watch MISSION_CURRENT,
        then MISSION_SET_CURRENT to the first item; the step's facts."""
        o, g = self.opts, self.gcs
        mission = Mission.of(items, home=None)
        wire = mission.to_wire(o.flavour, current_index=0)
        before = g.record.mission_current[-1][1] if g.record.mission_current else None
        t = time.monotonic()
        result = await g.upload_mission(wire)
        if result != 0:
            raise SitlError(f"probe: {name}: upload refused (MAV_MISSION_RESULT {result})")
        await self._wait(CURRENT_WATCH_S)
        after = g.record.mission_current[-1][1] if g.record.mission_current else None
        g.set_current(wire_seq(0, o.flavour))
        await self._wait(1.0)
        now = g.record.mission_current[-1][1] if g.record.mission_current else None
        facts = {
            "sent": "mission item",
            "result": result,
            "opaque_id": g.last_opaque_id,
            "current_before": None if before is None else before.seq,
            "current_after_upload": None if after is None else after.seq,
            "mission_id_after_upload": None if after is None else after.mission_id,
            "current_after_set_current": None if now is None else now.seq,
            "flagged_current_seq": wire_seq(0, o.flavour),
            "upload_t": t,
            **what,
        }
        return facts

    async def _probe(self) -> None:
        o = self.opts
        assert self.leg is not None
        airframe = airframe_for(o.flavour, AirframeConfig(), self.params)
        slower = airframe.cruise_airspeed_mps - SPEED_DELTA_MPS
        t = time.monotonic()
        await self._wait(STEP_S / 2)
        self._step("baseline", t)
        for name, kind, speed in (
            ("command airspeed", SPEED_TYPE_AIRSPEED, slower),
            ("command default", SPEED_TYPE_AIRSPEED, -2.0),
            ("command ground speed", SPEED_TYPE_GROUND_SPEED, slower),
            ("command default again", SPEED_TYPE_AIRSPEED, -2.0),
        ):
            await self._command_speed(name, kind, speed)
        alt = self.leg.alt_msl_m
        # the first leg after an upload climbs: is it sloped from where the aircraft is?
        await self._legs("mission: the first leg climbs", alt, alt + CLIMB_M, first=True)
        # then a speed item and a descending second leg
        await self._legs(
            "mission: airspeed item, then a descending leg",
            alt + CLIMB_M,
            alt,
            first=False,
            speed=(SPEED_TYPE_AIRSPEED, slower),
        )
        for name, kind, speed in (
            ("mission: default-speed item", SPEED_TYPE_AIRSPEED, -2.0),
            ("mission: ground-speed item", SPEED_TYPE_GROUND_SPEED, slower),
            ("mission: default-speed item again", SPEED_TYPE_AIRSPEED, -2.0),
        ):
            level = [self._ahead(5_000.0, alt), self._ahead(12_000.0, alt)]
            facts = await self._upload(
                name, [change_speed_item(kind, speed), *level], speed_type=kind, speed_mps=speed
            )
            await self._wait(STEP_S)
            self._step(name, facts.pop("upload_t"), **facts)
        self._phase("probe over")

    def _ahead(self, y_m: float, alt_m: float) -> MissionItem:
        """A waypoint ``y_m`` ahead of the aircraft along the leg's course."""
        assert self.leg is not None
        pos = self.gcs.record.positions[-1][1]
        frame = PathFrame.from_origin(pos.lat_deg, pos.lon_deg, 0.0, self.leg.frame.course_deg)
        lat, lon, _ = frame.to_geodetic(0.0, y_m, 0.0)
        return MissionItem(
            seq=0,
            command=MavCmd.NAV_WAYPOINT,
            frame=MavFrame.GLOBAL_INT,
            lat_deg=float(lat),
            lon_deg=float(lon),
            alt_m=alt_m,
        )

    async def _legs(
        self,
        name: str,
        alt_from: float,
        alt_to: float,
        *,
        first: bool,
        speed: tuple[int, float] | None = None,
    ) -> None:
        """Upload a mission whose first (``first``) or second leg changes altitude from
        ``alt_from`` to ``alt_to`` over CLIMB_LEG_M, and fly it."""
        o, g = self.opts, self.gcs
        assert self.leg is not None
        pos = g.record.positions[-1][1]
        start = 0.0 if first else AHEAD_M
        end = start + CLIMB_LEG_M
        items = [] if first else [self._ahead(AHEAD_M, alt_from)]
        items += [self._ahead(end, alt_to), self._ahead(end + 6_000.0, alt_to)]
        if speed is not None:
            items.insert(0, change_speed_item(*speed))
        leg = {
            "from_m": start,
            "to_m": end,
            "alt_from_m": pos.alt_msl_m if first else alt_from,
            "alt_to_m": alt_to,
            "frame": [pos.lat_deg, pos.lon_deg, self.leg.frame.course_deg],
            "first": first,
        }
        what: dict[str, Any] = {"climb_leg": leg}
        if speed is not None:
            what |= {"speed_type": speed[0], "speed_mps": speed[1]}
        facts = await self._upload(name, items, **what)
        last = wire_seq(len(items) - 1, o.flavour)  # the leg is done when this is current
        deadline = time.monotonic() + CLIMB_TIMEOUT_S
        while not g.record.mission_current or g.record.mission_current[-1][1].seq < last:
            if time.monotonic() > deadline:
                raise SitlError(f"probe: {name}: the leg was not flown in time")
            await self._wait(1.0)
        await self._wait(5.0)
        self._step(name, facts.pop("upload_t"), **facts)


# --------------------------------------------------------------------------- report


def _window(rec: Recording, step: dict[str, Any]) -> dict[str, float | None]:
    end = float(step["to"])
    air = [v.airspeed_mps for t, v in rec.vfr_hud if end - SETTLED_S <= t <= end]
    ground = [v.groundspeed_mps for t, v in rec.vfr_hud if end - SETTLED_S <= t <= end]
    return {
        "airspeed_mps": round(float(np.mean(air)), 2) if air else None,
        "groundspeed_mps": round(float(np.mean(ground)), 2) if ground else None,
    }


def _climb_profile(
    rec: Recording, step: dict[str, Any], max_climb: float, max_sink: float
) -> dict[str, Any]:
    """The flown altitude along the leg against a slope and a capture."""
    leg = step["climb_leg"]
    lat, lon, course = leg["frame"]
    frame = PathFrame.from_origin(lat, lon, 0.0, course)
    t0, t1 = float(step["from"]), float(step["to"])
    pts = [(t, p) for t, p in rec.positions if t0 <= t <= t1]
    if not pts:
        return {}
    ys = np.array([float(frame.to_path(p.lat_deg, p.lon_deg, 0.0)[1]) for _, p in pts])
    zs = np.array([p.alt_msl_m for _, p in pts])
    ts = np.array([t for t, _ in pts])
    on = (ys >= leg["from_m"]) & (ys <= leg["to_m"])
    if on.sum() < 3:
        return {}
    y, z, t = ys[on], zs[on], ts[on]
    frac = (y - leg["from_m"]) / (leg["to_m"] - leg["from_m"])
    slope = leg["alt_from_m"] + frac * (leg["alt_to_m"] - leg["alt_from_m"])
    up = leg["alt_to_m"] >= leg["alt_from_m"]
    if up:
        capture = np.minimum(leg["alt_from_m"] + max_climb * (t - t[0]), leg["alt_to_m"])
        reached = y[z >= leg["alt_to_m"] - 5.0]
    else:
        capture = np.maximum(leg["alt_from_m"] - max_sink * (t - t[0]), leg["alt_to_m"])
        reached = y[z <= leg["alt_to_m"] + 5.0]
    return {
        "max_off_slope_m": round(float(np.max(np.abs(z - slope))), 1),
        "max_off_capture_m": round(float(np.max(np.abs(z - capture))), 1),
        "target_within_5_m_after_m": None
        if reached.size == 0
        else round(float(reached[0] - leg["from_m"]), 0),
        "leg_m": leg["to_m"] - leg["from_m"],
        "flies": "slope" if np.max(np.abs(z - slope)) < np.max(np.abs(z - capture)) else "capture",
    }


def probe_report(rec: Recording) -> dict[str, Any]:
    """The probe's observations (module docstring), one entry per step."""
    airframe = airframe_for(rec.flavour, AirframeConfig(), rec.params)
    steps = []
    t0 = rec.probe_steps[0]["from"] if rec.probe_steps else 0.0
    for step in rec.probe_steps:
        entry = {k: v for k, v in step.items() if k not in ("from", "to", "climb_leg")}
        entry["from"] = round(float(step["from"]) - t0, 1)
        entry["to"] = round(float(step["to"]) - t0, 1)
        entry |= _window(rec, step)
        if "climb_leg" in step:
            entry["climb"] = _climb_profile(
                rec, step, airframe.max_climb_mps, airframe.max_sink_mps
            )
        steps.append(entry)
    winds = {w.source for _, w in rec.wind_estimates}
    return {
        "autopilot": rec.flavour,
        "autopilot_version": rec.autopilot_version,
        "params": rec.params,
        "cruise_airspeed_mps": airframe.cruise_airspeed_mps,
        "max_climb_mps": airframe.max_climb_mps,
        "wind_messages": sorted(winds),
        "wind_estimates": len(rec.wind_estimates),
        "mission_current": [
            {
                "t": round(t - t0, 1),
                "seq": m.seq,
                "total": m.total,
                "mission_id": m.mission_id,
                "neutral": neutral_index(m.seq, rec.flavour),
            }
            for t, m in rec.mission_current
            if t >= t0
        ],
        "steps": steps,
        "notes": list(rec.notes),
        "finished": "probe over" in rec.phases,
    }
