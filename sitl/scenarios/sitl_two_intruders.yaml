# Two intruders for a SITL fixed-wing, the second in the way of the obvious answer to the
# first; no `origin` (inject it with --origin-from-ownship, see sitl_head_on.yaml, or let
# `sepassured sitl-eval` place it at the live aircraft).
# * head-on: 6 km ahead at the aircraft's altitude, flying straight at it at 25 m/s: a
#   22 m/s aircraft meets it about 128 s after injection starts, 2.8 km down the leg.
# * crossing-high: 2.7 km to the right and 30 m above, flying right-to-left at 18 m/s: it
#   crosses the leg 3.3 km down it about 150 s after injection, where the 22 m/s aircraft
#   is at that moment. 30 m is inside the 76 m vertical minimum, so a climb over the
#   head-on intruder must clear this one too (or go round, or under both).
name: sitl-two-intruders
units: {length: m, speed: m/s, vertical_speed: m/s, time: s}
separation: {horizontal: 610, vertical: 76}   # ASTM F3442 well clear (2000 ft / 250 ft)
ownship:
  start: [0, 0, 100]
  end: [0, 6000, 100]
  speed: 22
planner:
  nodes: 40
  replan_period: 1
adsb:
  rate: 1
  nacp: 8
  nacv: 1
intruders:
  - {id: head-on, position: [0, 6000, 100], velocity: [0, -25, 0]}
  - {id: crossing-high, position: [2700, 3300, 130], velocity: [-18, 0, 0]}
